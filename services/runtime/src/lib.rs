//! What every service shares.
//!
//! - [`Clock`]: time is an input. Services take `Arc<dyn Clock>`; tests and replays pass a
//!   [`ManualClock`].
//! - [`Heartbeat`]: publishes `apprentice.heartbeat_t` on `HEARTBEAT` at 1 Hz from a thread, with
//!   the counters of a [`ServiceStats`]; stops when dropped.
//! - Request/reply: [`RequestIds`] makes unique request ids, [`error_reply`] builds the reply to a
//!   request that cannot be served (sent on [`channels::ERROR_REPLY`] with the request id
//!   echoed).
//! - [`Shutdown`]: set by SIGINT/SIGTERM, polled by service loops for an ordered exit.
//! - [`BusArgs`]: the `--bus URL` option every binary takes (default `$LCM_DEFAULT_URL`).
//! - [`error_chain`], [`exit_with`]: every binary prints an error once, with its causes.
//!
//! A service is a library (`lib.rs`: state + `handle(msg) -> replies`) and a thin binary
//! (`main.rs`: parse args, open the bus, start the heartbeat, loop until shutdown).

pub mod command_auth;
pub mod operator;
pub mod sim_clock;

use apprentice_lcm::{Lcm, LcmError};
use apprentice_lcmtypes::apprentice::{error_reply_t, heartbeat_t};
use apprentice_lcmtypes::channels;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicI8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A source of time in microseconds since the epoch.
pub trait Clock: Send + Sync {
    fn now_utime(&self) -> i64;
    /// Clock seconds per wall second (a simulation running faster than real time: > 1), so that
    /// a loop at a fixed rate in clock time can scale its wall-clock period.
    fn speed(&self) -> f64 {
        1.0
    }
}

/// The wall clock.
#[derive(Debug, Default, Clone, Copy)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_utime(&self) -> i64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as i64)
    }
}

/// A clock that only moves when told to (tests, log replay).
#[derive(Debug, Default)]
pub struct ManualClock(AtomicI64);

impl ManualClock {
    pub fn new(utime: i64) -> ManualClock {
        ManualClock(AtomicI64::new(utime))
    }
    pub fn set(&self, utime: i64) {
        self.0.store(utime, Ordering::SeqCst);
    }
    pub fn advance(&self, us: i64) {
        self.0.fetch_add(us, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_utime(&self) -> i64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// Counters a service keeps; the heartbeat reports them.
#[derive(Debug, Default)]
pub struct ServiceStats {
    pub messages_in: AtomicU64,
    pub messages_out: AtomicU64,
    pub errors: AtomicU64,
    state: AtomicI8,
    detail: Mutex<String>,
}

impl ServiceStats {
    pub fn set_state(&self, state: i8, detail: impl Into<String>) {
        self.state.store(state, Ordering::SeqCst);
        *self.detail.lock().unwrap_or_else(|p| p.into_inner()) = detail.into();
    }

    pub fn state(&self) -> (i8, String) {
        (
            self.state.load(Ordering::SeqCst),
            self.detail
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
        )
    }

    pub fn count_in(&self) {
        self.messages_in.fetch_add(1, Ordering::Relaxed);
    }
    pub fn count_out(&self) {
        self.messages_out.fetch_add(1, Ordering::Relaxed);
    }
    pub fn count_error(&self) {
        self.errors.fetch_add(1, Ordering::Relaxed);
    }

    /// The heartbeat message for this instant.
    pub fn heartbeat(
        &self,
        service: &str,
        instance: &str,
        started_utime: i64,
        now: i64,
    ) -> heartbeat_t {
        let (state, detail) = self.state();
        heartbeat_t {
            utime: now,
            service: service.to_string(),
            instance: instance.to_string(),
            pid: std::process::id() as i32,
            state,
            detail,
            uptime_us: now - started_utime,
            messages_in: self.messages_in.load(Ordering::Relaxed) as i64,
            messages_out: self.messages_out.load(Ordering::Relaxed) as i64,
            errors: self.errors.load(Ordering::Relaxed) as i64,
        }
    }
}

/// Publishes the service's heartbeat at 1 Hz until dropped.
pub struct Heartbeat {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Heartbeat {
    pub fn start(
        lcm: Lcm,
        service: &str,
        stats: Arc<ServiceStats>,
        clock: Arc<dyn Clock>,
    ) -> Heartbeat {
        Heartbeat::with_period(lcm, service, stats, clock, Duration::from_secs(1))
    }

    pub fn with_period(
        lcm: Lcm,
        service: &str,
        stats: Arc<ServiceStats>,
        clock: Arc<dyn Clock>,
        period: Duration,
    ) -> Heartbeat {
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let service = service.to_string();
        let started = clock.now_utime();
        let instance = format!("{service}-{}-{started}", std::process::id());
        let thread = std::thread::Builder::new()
            .name(format!("{service}-heartbeat"))
            .spawn(move || {
                while !stop2.load(Ordering::SeqCst) {
                    let hb = stats.heartbeat(&service, &instance, started, clock.now_utime());
                    if let Err(e) = lcm.publish_on(channels::HEARTBEAT, &hb) {
                        log::warn!("{service}: heartbeat not sent: {e}");
                    }
                    // Sleep in small steps so that drop is prompt.
                    let mut left = period;
                    while !left.is_zero() && !stop2.load(Ordering::SeqCst) {
                        let step = left.min(Duration::from_millis(50));
                        std::thread::sleep(step);
                        left -= step;
                    }
                }
            })
            .ok();
        Heartbeat { stop, thread }
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Unique request ids: `<sender>-<pid>-<n>`.
#[derive(Debug)]
pub struct RequestIds {
    prefix: String,
    next: AtomicU64,
}

impl RequestIds {
    pub fn new(sender: &str) -> RequestIds {
        RequestIds {
            prefix: format!("{sender}-{}", std::process::id()),
            next: AtomicU64::new(1),
        }
    }
    pub fn next_id(&self) -> String {
        format!(
            "{}-{}",
            self.prefix,
            self.next.fetch_add(1, Ordering::Relaxed)
        )
    }
}

/// The reply to a request that cannot be served. `code` is one of `error_reply_t::CODE_*`.
pub fn error_reply(
    clock: &dyn Clock,
    request_id: &str,
    service: &str,
    code: i32,
    message: impl Into<String>,
) -> error_reply_t {
    error_reply_t {
        utime: clock.now_utime(),
        request_id: request_id.to_string(),
        service: service.to_string(),
        code,
        message: message.into(),
    }
}

/// Set when the process receives SIGINT or SIGTERM.
#[derive(Debug, Clone)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Install handlers for SIGINT and SIGTERM.
    pub fn install() -> std::io::Result<Shutdown> {
        let flag = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGINT, flag.clone())?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, flag.clone())?;
        Ok(Shutdown(flag))
    }

    /// A flag nobody sets by signal (tests; in-process services).
    pub fn manual() -> Shutdown {
        Shutdown(Arc::new(AtomicBool::new(false)))
    }

    pub fn requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// `--bus URL` for every binary.
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    /// LCM URL (default: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0). A udpm bus
    /// opens only inside a private network namespace (tools/netns-run) unless
    /// APPRENTICE_ALLOW_NETWORK_BUS=1.
    #[arg(long)]
    pub bus: Option<String>,
}

impl BusArgs {
    pub fn open(&self) -> Result<Lcm, LcmError> {
        Lcm::new_or_env(self.bus.as_deref())
    }
}

/// An error and its causes as one line, each said once: `outer: cause: root`. A cause whose
/// text the previous message already ends with (a `Display` that repeats its `#[source]`) is
/// left out, so nothing prints as `X: X`; a cause that starts by naming what the previous
/// message ended with (`robot FILE` then `FILE: robot config: ...`) does not name it again.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut last = out.clone();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !text.is_empty() && !last.ends_with(&text) {
            let said = last
                .rsplit(char::is_whitespace)
                .next()
                .unwrap_or("")
                .trim_matches(|ch| matches!(ch, '`' | '\'' | '"'));
            let rest = (!said.is_empty())
                .then(|| text.strip_prefix(said))
                .flatten()
                .and_then(|r| r.strip_prefix(": "));
            out.push_str(": ");
            out.push_str(rest.unwrap_or(&text));
        }
        last = text;
        cause = c.source();
    }
    out
}

/// The end of a binary's `main`: `Ok` exits 0; an error is printed once, as `error: ` and its
/// [`error_chain`], and exits 1.
pub fn exit_with<E: AsRef<dyn std::error::Error>>(r: Result<(), E>) -> std::process::ExitCode {
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(e.as_ref()));
            std::process::ExitCode::FAILURE
        }
    }
}

/// A plan's content digest, as an approval names it: lowercase hex SHA-256 of the `plan_t` as
/// encoded on the wire (fingerprint first), the bytes the preview showed. `Err` when the plan does
/// not encode (its arrays disagree with their length members): such a plan was never sent.
pub fn plan_digest(
    plan: &apprentice_lcmtypes::apprentice::plan_t,
) -> Result<String, apprentice_lcm::EncodeError> {
    plan_digest_and_size(plan).map(|(digest, _)| digest)
}

/// [`plan_digest`] and the length in bytes of the encoding it digests (one encoding for both).
pub fn plan_digest_and_size(
    plan: &apprentice_lcmtypes::apprentice::plan_t,
) -> Result<(String, usize), apprentice_lcm::EncodeError> {
    use apprentice_lcm::Message;
    use sha2::Digest;
    let bytes = plan.encode()?;
    let digest = sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    Ok((digest, bytes.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_lcmtypes::apprentice::heartbeat_t;

    #[derive(Debug, thiserror::Error)]
    enum Inner {
        #[error("unknown field `bogus`")]
        Field,
    }
    #[derive(Debug, thiserror::Error)]
    enum Outer {
        #[error("robots/x.toml: {source}")]
        Config { source: Inner },
        #[error("robot config")]
        Plain {
            #[source]
            source: Inner,
        },
    }

    #[test]
    fn error_chain_says_each_cause_once() {
        let e = Outer::Config {
            source: Inner::Field,
        };
        assert_eq!(error_chain(&e), "robots/x.toml: unknown field `bogus`");
        let e = Outer::Plain {
            source: Inner::Field,
        };
        assert_eq!(error_chain(&e), "robot config: unknown field `bogus`");
        // the context names the file, and so does the cause: said once
        let e = anyhow_like(
            "robot robots/x.toml",
            Outer::Config {
                source: Inner::Field,
            },
        );
        assert_eq!(
            error_chain(&e),
            "robot robots/x.toml: unknown field `bogus`"
        );
        let e = anyhow_like(
            "loading robot `robots/x.toml`",
            Outer::Config {
                source: Inner::Field,
            },
        );
        assert_eq!(
            error_chain(&e),
            "loading robot `robots/x.toml`: unknown field `bogus`"
        );
        // a name, not the file: both are said
        let e = anyhow_like(
            "robot x",
            Outer::Config {
                source: Inner::Field,
            },
        );
        assert_eq!(
            error_chain(&e),
            "robot x: robots/x.toml: unknown field `bogus`"
        );
    }

    /// A context message over a source, as anyhow's `with_context` makes one.
    #[derive(Debug)]
    struct Context(&'static str, Outer);
    impl std::fmt::Display for Context {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }
    impl std::error::Error for Context {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.1)
        }
    }
    fn anyhow_like(msg: &'static str, source: Outer) -> Context {
        Context(msg, source)
    }

    #[test]
    fn heartbeat_reports_counters_and_clock_time() {
        let lcm = Lcm::new("memq://").unwrap();
        let sub = lcm.subscribe_on(channels::HEARTBEAT, 10).unwrap();
        let stats = Arc::new(ServiceStats::default());
        stats.count_in();
        stats.count_in();
        stats.count_error();
        stats.set_state(heartbeat_t::STATE_OK, "serving");
        let clock = Arc::new(ManualClock::new(5_000_000));
        let hb = Heartbeat::with_period(
            lcm.clone(),
            "planner",
            stats,
            clock.clone(),
            Duration::from_millis(20),
        );
        let m = sub.recv_timeout(Duration::from_secs(2)).unwrap().msg;
        drop(hb);
        assert_eq!(
            (m.service.as_str(), m.state, m.detail.as_str()),
            ("planner", 1, "serving")
        );
        assert_eq!(
            (m.messages_in, m.errors, m.utime, m.uptime_us),
            (2, 1, 5_000_000, 0)
        );
        assert_eq!(m.pid, std::process::id() as i32);
    }

    #[test]
    fn request_ids_are_unique_and_error_replies_echo_them() {
        let ids = RequestIds::new("console");
        let (a, b) = (ids.next_id(), ids.next_id());
        assert_ne!(a, b);
        assert!(a.starts_with("console-"));
        let r = error_reply(
            &ManualClock::new(9),
            &a,
            "planner",
            error_reply_t::CODE_UNKNOWN_ROBOT,
            "no robot 'x'",
        );
        assert_eq!((r.request_id, r.code, r.utime), (a, 2, 9));
    }

    #[test]
    fn plan_digest_is_sha256_of_the_wire_bytes() {
        use apprentice_lcm::Message;
        use apprentice_lcmtypes::apprentice::plan_t;
        use sha2::Digest;
        let mut p = plan_t {
            plan_id: "p".into(),
            num_joints: 1,
            joint_names: vec!["j".into()],
            num_knots: 1,
            q: vec![vec![0.5]],
            t: vec![0.0],
            ..Default::default()
        };
        let d = plan_digest(&p).unwrap();
        assert_eq!(d.len(), 64);
        let want: String = sha2::Sha256::digest(p.encode().unwrap())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(d, want);
        // SHA-256 itself: the FIPS 180-2 "abc" vector
        assert_eq!(
            format!("{:x}", sha2::Sha256::digest(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        p.q[0][0] = 0.5000001;
        assert_ne!(plan_digest(&p).unwrap(), d);
        p.num_knots = 2;
        assert!(plan_digest(&p).is_err());
    }
}
