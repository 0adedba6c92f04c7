//! Republishing a log on the bus with its original timing, and `replay info`.

use crate::reader::{read_summary, ChannelInfo, Item, McapReader, MessageItem, ReadError};
use regex::Regex;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("invalid {what} pattern '{pattern}': {reason}")]
    Pattern {
        what: &'static str,
        pattern: String,
        reason: String,
    },
    #[error("rate must be positive and finite, not {0}")]
    Rate(f64),
    #[error("publishing on {channel} failed: {reason}")]
    Publish { channel: String, reason: String },
    /// The text quotes the read error (not a `source`, so it is said once).
    #[error("damaged chunks can only be skipped with the file's chunk index, and its summary cannot be read: {0}")]
    NoIndex(ReadError),
}

/// What to replay and how fast.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// 1.0 = original timing, 2.0 = twice as fast.
    pub rate: f64,
    pub loop_forever: bool,
    /// Only channels matching this (anchored) pattern.
    pub channels: Option<Regex>,
    /// Minus channels matching this (anchored) pattern.
    pub exclude: Option<Regex>,
    /// Skip the first seconds of the log.
    pub start_offset_s: f64,
    /// Accept a truncated tail (a killed logger's file): stream the readable prefix. Without
    /// it the whole file is read and checked before the first message is published.
    pub allow_truncated: bool,
    /// Step over damaged chunks using the chunk index (counted in the stats).
    pub skip_damaged: bool,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions {
            rate: 1.0,
            loop_forever: false,
            channels: None,
            exclude: None,
            start_offset_s: 0.0,
            allow_truncated: false,
            skip_damaged: false,
        }
    }
}

/// An anchored regex, as LCM subscriptions use.
pub fn anchored(what: &'static str, pattern: &str) -> Result<Regex, ReplayError> {
    Regex::new(&format!("^(?:{pattern})$")).map_err(|e| ReplayError::Pattern {
        what,
        pattern: pattern.to_string(),
        reason: e.to_string(),
    })
}

/// Sends one message: `(channel, payload)`; the error text names the cause.
pub type Publish<'a> = dyn FnMut(&str, &[u8]) -> Result<(), String> + 'a;

/// Wall time for the player (tests pass a fake).
pub trait Pacer {
    /// Time since the pacer started.
    fn elapsed(&self) -> Duration;
    fn sleep(&mut self, d: Duration);
}

/// The real clock.
#[derive(Debug)]
pub struct WallPacer(std::time::Instant);

impl WallPacer {
    pub fn start() -> WallPacer {
        WallPacer(std::time::Instant::now())
    }
}

impl Pacer for WallPacer {
    fn elapsed(&self) -> Duration {
        self.0.elapsed()
    }
    fn sleep(&mut self, d: Duration) {
        std::thread::sleep(d);
    }
}

/// What a play did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlayStats {
    pub published: u64,
    pub filtered_out: u64,
    pub passes: u64,
    /// The file ended early (truncated) and `allow_truncated` was set.
    pub truncated_at: Option<u64>,
    /// `skip_damaged`: chunks stepped over (per pass), and the offsets of every damaged record.
    pub damaged_chunks: u64,
    pub damaged_offsets: Vec<u64>,
}

/// Open `path` for reading, in skip mode when asked.
pub fn open(
    path: &Path,
    skip_damaged: bool,
) -> Result<McapReader<std::io::BufReader<std::fs::File>>, ReplayError> {
    let r = McapReader::open(path)?;
    if !skip_damaged {
        return Ok(r);
    }
    let index = read_summary(path).map_err(ReplayError::NoIndex)?;
    Ok(r.skip_damaged(index))
}

/// Read the whole file as `play` will, publishing nothing: the messages it holds, or the first
/// error that would stop a replay.
pub fn validate(path: &Path, skip_damaged: bool) -> Result<(u64, usize), ReplayError> {
    let mut r = open(path, skip_damaged)?;
    let mut messages = 0;
    while let Some(item) = r.next_item()? {
        if matches!(item, Item::Message(_)) {
            messages += 1;
        }
    }
    Ok((messages, r.damaged_chunks()))
}

/// Does a channel take part in the replay? Only raw LCM channels (not the JSON copies).
pub fn selected(ch: &ChannelInfo, opts: &PlayOptions) -> bool {
    ch.message_encoding == "lcm"
        && opts.channels.as_ref().is_none_or(|r| r.is_match(&ch.topic))
        && !opts.exclude.as_ref().is_some_and(|r| r.is_match(&ch.topic))
}

/// Republish `path`'s LCM messages through `publish(channel, payload)`, spaced by their log
/// times divided by `rate`. `keep_going` is polled between messages (Ctrl-C).
pub fn play(
    path: &Path,
    opts: &PlayOptions,
    publish: &mut Publish<'_>,
    pacer: &mut dyn Pacer,
    keep_going: &dyn Fn() -> bool,
) -> Result<PlayStats, ReplayError> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        return Err(ReplayError::Rate(opts.rate));
    }
    if !opts.allow_truncated {
        // Nothing goes on the bus from a file that would fail half-way.
        validate(path, opts.skip_damaged)?;
    }
    let mut stats = PlayStats::default();
    let offset_ns = (opts.start_offset_s.max(0.0) * 1e9) as u64;
    loop {
        stats.passes += 1;
        let mut reader = open(path, opts.skip_damaged)?;
        let mut first: Option<u64> = None;
        // Wall time at which log time `base_log` is due.
        let mut base: Option<(u64, Duration)> = None;
        loop {
            if !keep_going() {
                return Ok(stats);
            }
            let item = match reader.next_item() {
                Ok(Some(i)) => i,
                Ok(None) => {
                    stats.damaged_chunks = reader.damaged_chunks() as u64;
                    stats.damaged_offsets =
                        reader.damaged().iter().filter_map(|e| e.offset()).collect();
                    break;
                }
                Err(e) if e.is_truncation() && opts.allow_truncated => {
                    stats.truncated_at = e.offset();
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            let Item::Message(m) = item else { continue };
            let start = *first.get_or_insert(m.log_time);
            if m.log_time < start.saturating_add(offset_ns) {
                continue;
            }
            if !selected(&m.channel, opts) {
                stats.filtered_out += 1;
                continue;
            }
            let (base_log, base_wall) = *base.get_or_insert((m.log_time, pacer.elapsed()));
            let due = base_wall
                + Duration::from_secs_f64(
                    m.log_time.saturating_sub(base_log) as f64 / 1e9 / opts.rate,
                );
            let now = pacer.elapsed();
            if due > now {
                pacer.sleep(due - now);
            }
            publish(&m.channel.topic, &m.data).map_err(|reason| ReplayError::Publish {
                channel: m.channel.topic.clone(),
                reason,
            })?;
            stats.published += 1;
        }
        if !opts.loop_forever || stats.published == 0 {
            return Ok(stats);
        }
    }
}

/// Per-channel figures of `replay info`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChannelSummary {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema: String,
    pub metadata: BTreeMap<String, String>,
    pub messages: u64,
    pub bytes: u64,
    pub first_ns: Option<u64>,
    pub last_ns: Option<u64>,
}

/// `replay info`: what a file holds.
#[derive(Debug, Default)]
pub struct Info {
    pub profile: String,
    pub library: String,
    pub channels: Vec<ChannelSummary>,
    pub schemas: Vec<(u16, String, String, usize)>,
    pub messages: u64,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub attachments: Vec<(String, String, usize)>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Where and why reading stopped before the footer.
    pub error: Option<ReadError>,
}

/// Read the whole file and summarise it. A read error ends the summary (kept in `error`).
pub fn info(path: &Path) -> Result<Info, ReadError> {
    let mut reader = McapReader::open(path)?;
    let mut out = Info::default();
    let mut by_id: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    loop {
        let item = match reader.next_item() {
            Ok(Some(i)) => i,
            Ok(None) => break,
            Err(e) => {
                out.error = Some(e);
                break;
            }
        };
        match item {
            Item::Header { profile, library } => {
                out.profile = profile;
                out.library = library;
            }
            Item::Schema(s) => {
                out.schemas
                    .push((s.id, s.name.clone(), s.encoding.clone(), s.data.len()))
            }
            Item::Channel(c) => {
                let schema = reader
                    .schema(c.schema_id)
                    .map_or_else(String::new, |s| s.name.clone());
                by_id.insert(
                    c.id,
                    ChannelSummary {
                        id: c.id,
                        topic: c.topic.clone(),
                        message_encoding: c.message_encoding.clone(),
                        schema,
                        metadata: c.metadata.clone(),
                        ..ChannelSummary::default()
                    },
                );
            }
            Item::Message(MessageItem {
                channel,
                log_time,
                data,
                ..
            }) => {
                out.messages += 1;
                out.start_ns = Some(out.start_ns.map_or(log_time, |s| s.min(log_time)));
                out.end_ns = Some(out.end_ns.map_or(log_time, |s| s.max(log_time)));
                if let Some(c) = by_id.get_mut(&channel.id) {
                    c.messages += 1;
                    c.bytes += data.len() as u64;
                    c.first_ns.get_or_insert(log_time);
                    c.last_ns = Some(log_time);
                }
            }
            Item::Attachment {
                name,
                media_type,
                data,
                ..
            } => out.attachments.push((name, media_type, data.len())),
            Item::Metadata { name, metadata } => out.metadata.push((name, metadata)),
        }
    }
    out.channels = by_id.into_values().collect();
    Ok(out)
}
