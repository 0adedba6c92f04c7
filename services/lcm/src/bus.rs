//! The LCM handle: publish and subscribe over any provider, from any number of threads.

use crate::codec::{DecodeError, EncodeError, Message};
use crate::eventlog::{EventLogReader, EventLogWriter, LogError};
use crate::packet::{self, Reject};
use crate::url::{FileMode, Url, UrlError};
use crate::Channel;
use regex::Regex;
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Default per-subscription queue capacity (messages), as liblcm's default.
pub const DEFAULT_QUEUE_CAPACITY: usize = 30;

#[derive(Debug, thiserror::Error)]
pub enum LcmError {
    #[error(transparent)]
    Url(#[from] UrlError),
    #[error("invalid channel name '{0}' (1 to 63 bytes, no NUL)")]
    BadChannel(String),
    #[error("invalid subscription pattern '{pattern}': {reason}")]
    BadPattern { pattern: String, reason: String },
    #[error("message of {size} bytes is too large for LCM (max {max})")]
    TooLarge { size: usize, max: usize },
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error("socket error ({what}): {source}")]
    Socket {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("this file:// bus was opened for {0}")]
    WrongMode(&'static str),
    #[error(
        "refusing to open a UDP multicast bus in a network namespace with real interfaces ({0}); \
         run inside tools/netns-run, or set APPRENTICE_ALLOW_NETWORK_BUS=1 to talk to a real robot network"
    )]
    NotIsolated(String),
}

/// Why `recv` returned without a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RecvError {
    #[error("timed out")]
    Timeout,
    /// A `file://` log in read mode has no more events.
    #[error("end of log")]
    Closed,
}

/// A received message, not yet decoded.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub channel: String,
    pub data: Arc<Vec<u8>>,
    /// Receive time (microseconds since the epoch); for log playback, the logged time.
    pub recv_utime: i64,
    /// The UDP address the datagram came from (udpm; each publishing process has its own
    /// socket, so distinct addresses are distinct senders); `None` for memq and file buses.
    pub sender: Option<std::net::SocketAddr>,
}

/// A received, decoded message.
#[derive(Debug, Clone)]
pub struct Received<T> {
    pub channel: String,
    pub msg: T,
    pub recv_utime: i64,
}

/// Counters of what the bus did; rejects are per reason.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Stats {
    pub published: u64,
    pub received: u64,
    pub rejected: Vec<(&'static str, u64)>,
}

impl Stats {
    pub fn rejected(&self, reason: Reject) -> u64 {
        self.rejected
            .iter()
            .find(|(n, _)| *n == reason.name())
            .map_or(0, |(_, c)| *c)
    }
}

pub(crate) fn now_utime() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere must not make the bus unusable: take the data anyway.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct SubShared {
    regex: Regex,
    capacity: usize,
    queue: Mutex<VecDeque<RawMessage>>,
    ready: Condvar,
    dropped: AtomicU64,
}

/// Routes received messages to matching subscriptions. Shared with receive threads.
#[derive(Default)]
pub(crate) struct Dispatcher {
    subs: Mutex<Subs>,
    received: AtomicU64,
    rejected: [AtomicU64; Reject::ALL.len()],
    closed: AtomicBool,
}

/// The subscriptions, and per channel name the ones whose pattern matches it (so each pattern
/// runs once per channel, not once per message; cleared whenever subscriptions change).
#[derive(Default)]
struct Subs {
    all: Vec<Arc<SubShared>>,
    by_channel: HashMap<String, Arc<[Arc<SubShared>]>>,
}

/// Channels remembered in the match cache before it is cleared (bounds memory when a peer
/// publishes on ever-new channel names).
const MATCH_CACHE_CHANNELS: usize = 4096;

impl Subs {
    fn matching(&mut self, channel: &str) -> Arc<[Arc<SubShared>]> {
        if let Some(m) = self.by_channel.get(channel) {
            return m.clone();
        }
        let m: Arc<[Arc<SubShared>]> = self
            .all
            .iter()
            .filter(|s| s.regex.is_match(channel))
            .cloned()
            .collect();
        if self.by_channel.len() >= MATCH_CACHE_CHANNELS {
            self.by_channel.clear();
        }
        self.by_channel.insert(channel.to_string(), m.clone());
        m
    }

    fn add(&mut self, s: Arc<SubShared>) {
        self.all.push(s);
        self.by_channel.clear();
    }

    fn remove(&mut self, s: &Arc<SubShared>) {
        self.all.retain(|x| !Arc::ptr_eq(x, s));
        self.by_channel.clear();
    }
}

impl Dispatcher {
    /// Whether any subscription wants `channel` (checked before reassembling or copying).
    pub(crate) fn wants(&self, channel: &str) -> bool {
        !lock(&self.subs).matching(channel).is_empty()
    }

    pub(crate) fn deliver(
        &self,
        channel: &str,
        data: Arc<Vec<u8>>,
        recv_utime: i64,
        sender: Option<std::net::SocketAddr>,
    ) {
        self.received.fetch_add(1, Ordering::Relaxed);
        let subs = lock(&self.subs).matching(channel);
        for s in subs.iter() {
            let mut q = lock(&s.queue);
            if q.len() >= s.capacity {
                s.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            q.push_back(RawMessage {
                channel: channel.to_string(),
                data: data.clone(),
                recv_utime,
                sender,
            });
            drop(q);
            s.ready.notify_one();
        }
    }

    pub(crate) fn reject(&self, r: Reject) {
        let i = Reject::ALL.iter().position(|x| *x == r).unwrap_or(0);
        self.rejected[i].fetch_add(1, Ordering::Relaxed);
    }

    fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        for s in lock(&self.subs).all.iter() {
            let _guard = lock(&s.queue);
            s.ready.notify_all();
        }
    }
}

enum Provider {
    Memq(Arc<MemqBus>),
    Udpm(crate::udpm::Udpm),
    FileWrite(Mutex<EventLogWriter>),
    FileRead(Mutex<FilePlayback>),
}

struct FilePlayback {
    reader: EventLogReader<std::io::BufReader<std::fs::File>>,
    speed: f64,
    /// (first event's log time, wall-clock instant it was delivered)
    origin: Option<(i64, Instant)>,
    eof: bool,
}

/// Named in-process buses (`memq://NAME`).
#[derive(Default)]
struct MemqBus {
    members: Mutex<Vec<Weak<Dispatcher>>>,
}

fn memq_registry() -> &'static Mutex<HashMap<String, Weak<MemqBus>>> {
    static REG: std::sync::OnceLock<Mutex<HashMap<String, Weak<MemqBus>>>> =
        std::sync::OnceLock::new();
    REG.get_or_init(Default::default)
}

struct Inner {
    url: Url,
    provider: Provider,
    dispatcher: Arc<Dispatcher>,
    published: AtomicU64,
    seqno: Mutex<u32>,
}

impl Drop for Inner {
    fn drop(&mut self) {
        self.dispatcher.close();
        if let Provider::Udpm(u) = &self.provider {
            u.stop();
        }
    }
}

/// A handle on an LCM bus. Cheap to clone; usable from several threads.
#[derive(Clone)]
pub struct Lcm {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Lcm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Lcm({:?})", self.inner.url)
    }
}

impl Lcm {
    /// Open the bus named by `LCM_DEFAULT_URL` (or liblcm's default URL).
    pub fn from_env() -> Result<Lcm, LcmError> {
        Lcm::open(Url::from_env()?)
    }

    /// Open `url` if given, else the bus named by `LCM_DEFAULT_URL` (the usual `--bus` option).
    pub fn new_or_env(url: Option<&str>) -> Result<Lcm, LcmError> {
        match url {
            Some(u) => Lcm::new(u),
            None => Lcm::from_env(),
        }
    }

    pub fn new(url: &str) -> Result<Lcm, LcmError> {
        Lcm::open(Url::parse(url)?)
    }

    pub fn open(url: Url) -> Result<Lcm, LcmError> {
        let dispatcher = Arc::new(Dispatcher::default());
        let provider = match &url {
            Url::Memq { name } => {
                let bus = if name.is_empty() {
                    Arc::new(MemqBus::default())
                } else {
                    let mut reg = lock(memq_registry());
                    match reg.get(name).and_then(Weak::upgrade) {
                        Some(b) => b,
                        None => {
                            let b = Arc::new(MemqBus::default());
                            reg.insert(name.clone(), Arc::downgrade(&b));
                            b
                        }
                    }
                };
                lock(&bus.members).push(Arc::downgrade(&dispatcher));
                Provider::Memq(bus)
            }
            Url::Udpm {
                group,
                port,
                ttl,
                recv_buf_size,
            } => Provider::Udpm(crate::udpm::Udpm::open(
                *group,
                *port,
                *ttl,
                *recv_buf_size,
            )?),
            Url::File {
                path,
                mode: FileMode::Read,
                speed,
            } => Provider::FileRead(Mutex::new(FilePlayback {
                reader: EventLogReader::open(path)?,
                speed: *speed,
                origin: None,
                eof: false,
            })),
            Url::File {
                path,
                mode: FileMode::Write,
                ..
            } => Provider::FileWrite(Mutex::new(EventLogWriter::create(path)?)),
            Url::File {
                path,
                mode: FileMode::Append,
                ..
            } => Provider::FileWrite(Mutex::new(EventLogWriter::append(path)?)),
        };
        Ok(Lcm {
            inner: Arc::new(Inner {
                url,
                provider,
                dispatcher,
                published: AtomicU64::new(0),
                seqno: Mutex::new(0),
            }),
        })
    }

    pub fn url(&self) -> &Url {
        &self.inner.url
    }

    /// Publish encoded bytes on a channel.
    pub fn publish_raw(&self, channel: &str, data: &[u8]) -> Result<(), LcmError> {
        if !packet::valid_channel(channel) {
            return Err(LcmError::BadChannel(channel.to_string()));
        }
        match &self.inner.provider {
            Provider::Memq(bus) => {
                let data = Arc::new(data.to_vec());
                let t = now_utime();
                let members: Vec<Arc<Dispatcher>> = lock(&bus.members)
                    .iter()
                    .filter_map(Weak::upgrade)
                    .collect();
                for d in members {
                    d.deliver(channel, data.clone(), t, None);
                }
            }
            Provider::Udpm(u) => {
                let mut seq = lock(&self.inner.seqno);
                u.publish(*seq, channel, data)?;
                *seq = seq.wrapping_add(1);
            }
            Provider::FileWrite(w) => {
                let mut w = lock(w);
                w.write(now_utime(), channel, data)?;
                w.flush()?;
            }
            Provider::FileRead(_) => return Err(LcmError::WrongMode("reading")),
        }
        self.inner.published.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Encode and publish a message.
    pub fn publish<T: Message>(&self, channel: &str, msg: &T) -> Result<(), LcmError> {
        self.publish_raw(channel, &msg.encode()?)
    }

    /// Publish on a typed channel.
    pub fn publish_on<T: Message>(&self, channel: Channel<T>, msg: &T) -> Result<(), LcmError> {
        self.publish(channel.name(), msg)
    }

    /// Subscribe to every channel whose whole name matches `pattern` (a regex, anchored at both
    /// ends as in liblcm). `capacity` bounds the queue; messages beyond it are dropped and counted.
    pub fn subscribe_raw(&self, pattern: &str, capacity: usize) -> Result<Subscription, LcmError> {
        // `(?s)`: `.` matches any character, a newline too, as in liblcm's POSIX regexes (a
        // channel name may hold control characters; `.*` must still see it).
        let regex =
            Regex::new(&format!("(?s)^(?:{pattern})$")).map_err(|e| LcmError::BadPattern {
                pattern: pattern.to_string(),
                reason: e.to_string(),
            })?;
        let shared = Arc::new(SubShared {
            regex,
            capacity: capacity.max(1),
            queue: Mutex::new(VecDeque::new()),
            ready: Condvar::new(),
            dropped: AtomicU64::new(0),
        });
        lock(&self.inner.dispatcher.subs).add(shared.clone());
        // Like liblcm, a udpm handle only listens once something subscribes: a pure publisher
        // does not receive (and reassemble) its own traffic.
        if let Provider::Udpm(u) = &self.inner.provider {
            u.start_receiving(self.inner.dispatcher.clone())?;
        }
        Ok(Subscription {
            shared,
            inner: self.inner.clone(),
        })
    }

    /// Subscribe with decoding into `T`; messages that fail to decode are counted and logged
    /// once per channel, never returned as errors.
    pub fn subscribe<T: Message>(
        &self,
        pattern: &str,
        capacity: usize,
    ) -> Result<TypedSubscription<T>, LcmError> {
        Ok(TypedSubscription {
            raw: self.subscribe_raw(pattern, capacity)?,
            decode_errors: AtomicU64::new(0),
            warned: Mutex::new(HashSet::new()),
            last_error: Mutex::new(None),
            _t: std::marker::PhantomData,
        })
    }

    /// Subscribe to a typed channel.
    pub fn subscribe_on<T: Message>(
        &self,
        channel: Channel<T>,
        capacity: usize,
    ) -> Result<TypedSubscription<T>, LcmError> {
        self.subscribe(&::regex::escape(channel.name()), capacity)
    }

    pub fn stats(&self) -> Stats {
        let d = &self.inner.dispatcher;
        Stats {
            published: self.inner.published.load(Ordering::Relaxed),
            received: d.received.load(Ordering::Relaxed),
            rejected: Reject::ALL
                .iter()
                .zip(d.rejected.iter())
                .map(|(r, c)| (r.name(), c.load(Ordering::Relaxed)))
                .collect(),
        }
    }

    /// For `file://` playback: deliver the next logged event (waiting for its time at the
    /// configured speed). Returns false at the end of the log or for other providers.
    fn pump(&self) -> bool {
        let Provider::FileRead(p) = &self.inner.provider else {
            return false;
        };
        let mut p = lock(p);
        if p.eof {
            return false;
        }
        match p.reader.next_event() {
            Ok(Some(ev)) => {
                if p.speed > 0.0 {
                    match p.origin {
                        None => p.origin = Some((ev.utime, Instant::now())),
                        Some((t0, w0)) => {
                            let due = w0
                                + Duration::from_micros(
                                    ((ev.utime - t0).max(0) as f64 / p.speed) as u64,
                                );
                            let now = Instant::now();
                            if due > now {
                                std::thread::sleep(due - now);
                            }
                        }
                    }
                }
                self.inner
                    .dispatcher
                    .deliver(&ev.channel, Arc::from(ev.data), ev.utime, None);
                true
            }
            Ok(None) | Err(_) => {
                p.eof = true;
                drop(p);
                self.inner.dispatcher.close();
                false
            }
        }
    }
}

/// A subscription delivering raw messages. Dropping it unsubscribes.
pub struct Subscription {
    shared: Arc<SubShared>,
    inner: Arc<Inner>,
}

impl Subscription {
    /// Wait up to `timeout` for a message.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<RawMessage, RecvError> {
        let deadline = Instant::now() + timeout;
        let lcm = Lcm {
            inner: self.inner.clone(),
        };
        loop {
            {
                let mut q = lock(&self.shared.queue);
                if let Some(m) = q.pop_front() {
                    return Ok(m);
                }
                if !matches!(self.inner.provider, Provider::FileRead(_)) {
                    if self.inner.dispatcher.closed.load(Ordering::SeqCst) {
                        return Err(RecvError::Closed);
                    }
                    let now = Instant::now();
                    if now >= deadline {
                        return Err(RecvError::Timeout);
                    }
                    let (mut q, _) = self
                        .shared
                        .ready
                        .wait_timeout(q, deadline - now)
                        .unwrap_or_else(|p| p.into_inner());
                    if let Some(m) = q.pop_front() {
                        return Ok(m);
                    }
                    continue;
                }
            }
            // Log playback is driven by the readers.
            if !lcm.pump() {
                return lock(&self.shared.queue)
                    .pop_front()
                    .ok_or(RecvError::Closed);
            }
            if Instant::now() >= deadline && lock(&self.shared.queue).is_empty() {
                return Err(RecvError::Timeout);
            }
        }
    }

    pub fn try_recv(&self) -> Option<RawMessage> {
        lock(&self.shared.queue).pop_front()
    }

    /// Messages dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    pub fn queued(&self) -> usize {
        lock(&self.shared.queue).len()
    }
}

impl Drop for Subscription {
    fn drop(&mut self) {
        lock(&self.inner.dispatcher.subs).remove(&self.shared);
    }
}

/// A subscription that decodes into `T`.
pub struct TypedSubscription<T> {
    raw: Subscription,
    decode_errors: AtomicU64,
    warned: Mutex<HashSet<String>>,
    last_error: Mutex<Option<DecodeError>>,
    _t: std::marker::PhantomData<fn() -> T>,
}

impl<T: Message> TypedSubscription<T> {
    /// Wait up to `timeout` for a message that decodes.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Received<T>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let m = self.raw.recv_timeout(left)?;
            match T::decode(&m.data) {
                Ok(msg) => {
                    return Ok(Received {
                        channel: m.channel,
                        msg,
                        recv_utime: m.recv_utime,
                    })
                }
                Err(e) => {
                    self.decode_errors.fetch_add(1, Ordering::Relaxed);
                    if lock(&self.warned).insert(m.channel.clone()) {
                        log::warn!(
                            "dropping undecodable message on {} as {}: {e}",
                            m.channel,
                            T::TYPE_NAME
                        );
                    }
                    *lock(&self.last_error) = Some(e);
                }
            }
        }
    }

    /// Messages that failed to decode.
    pub fn decode_errors(&self) -> u64 {
        self.decode_errors.load(Ordering::Relaxed)
    }

    pub fn last_decode_error(&self) -> Option<DecodeError> {
        lock(&self.last_error).clone()
    }

    pub fn dropped(&self) -> u64 {
        self.raw.dropped()
    }
}
