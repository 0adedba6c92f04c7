//! `apprentice lcm spy`: what lcm-spy users rely on, on a terminal: a per-channel table (latest
//! type, count, rate, bandwidth, distinct senders), the bus's rejected-datagram counters by
//! reason, inter-arrival histograms (`--jitter`), every message as JSON (`--json`), or one
//! channel's messages pretty-printed as they arrive (`--channel NAME --follow`).

use anyhow::Context;
use apprentice_lcm::{registry, Lcm, RawMessage, RecvError, Stats};
use apprentice_lcmtypes::TYPES;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::io::Write;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// What to watch and how to show it.
#[derive(Debug, Clone, Default)]
pub struct SpyOptions {
    pub url: Option<String>,
    /// Anchored regex of channels.
    pub channels: String,
    pub count: Option<u64>,
    pub duration: Option<f64>,
    pub json: bool,
    /// Print every reject reason's counter at the end (stderr).
    pub stats: bool,
    /// Pretty-print each decoded message (with `channels` = one escaped channel name).
    pub follow: bool,
    pub jitter: bool,
}

/// Upper edges (ms) of the inter-arrival histogram's buckets; the last bucket is open.
pub const JITTER_EDGES_MS: [f64; 10] =
    [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0];

/// Inter-arrival times of one channel: bucket counts, and the recent gaps for percentiles.
#[derive(Debug, Clone, Default)]
pub struct Jitter {
    pub buckets: [u64; JITTER_EDGES_MS.len() + 1],
    last_utime: Option<i64>,
    /// The last 10,000 gaps (ms), for p50 / p99 / max.
    recent: VecDeque<f64>,
}

impl Jitter {
    pub fn add(&mut self, utime: i64) {
        if let Some(last) = self.last_utime.replace(utime) {
            let ms = (utime - last).max(0) as f64 / 1000.0;
            let i = JITTER_EDGES_MS
                .iter()
                .position(|e| ms < *e)
                .unwrap_or(JITTER_EDGES_MS.len());
            self.buckets[i] += 1;
            if self.recent.len() == 10_000 {
                self.recent.pop_front();
            }
            self.recent.push_back(ms);
        }
    }

    /// (p50, p99, max) of the recent gaps in ms.
    pub fn percentiles(&self) -> Option<(f64, f64, f64)> {
        if self.recent.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = self.recent.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some((at(0.5), at(0.99), v[v.len() - 1]))
    }
}

struct ChannelStats {
    /// The latest message's type: its name, or its fingerprint when unknown.
    type_name: String,
    count: u64,
    bytes: u64,
    window: VecDeque<(Instant, usize)>,
    senders: BTreeSet<SocketAddr>,
    jitter: Jitter,
}

/// The type column: the registry name, else the payload's fingerprint, else its length.
pub fn type_label(data: &[u8]) -> String {
    match registry::by_payload(TYPES, data) {
        Some(t) => t.name.to_string(),
        None => fingerprint_label(data),
    }
}

fn fingerprint_label(data: &[u8]) -> String {
    match data.get(..8).and_then(|b| <[u8; 8]>::try_from(b).ok()) {
        Some(b) => format!("{:#018x}", u64::from_be_bytes(b)),
        None => format!("({}-byte payload)", data.len()),
    }
}

/// A channel name safe to print on a terminal: control characters (and backslashes) escaped
/// as Rust escapes them (`\n`, `\u{1b}`), everything else as it is.
pub fn printable(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        if c.is_control() || c == '\\' {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// "3 (bad_magic 2, truncated 1)" or "0".
pub fn rejected_summary(s: &Stats) -> String {
    let total: u64 = s.rejected.iter().map(|(_, n)| n).sum();
    let parts: Vec<String> = s
        .rejected
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(r, n)| format!("{r} {n}"))
        .collect();
    if parts.is_empty() {
        total.to_string()
    } else {
        format!("{total} ({})", parts.join(", "))
    }
}

fn stats_json(s: &Stats, messages: u64) -> serde_json::Value {
    let rejected: serde_json::Map<String, serde_json::Value> = s
        .rejected
        .iter()
        .map(|(r, n)| (r.to_string(), (*n).into()))
        .collect();
    serde_json::json!({"stats": {
        "received": s.received,
        "messages": messages,
        "rejected_total": s.rejected.iter().map(|(_, n)| n).sum::<u64>(),
        "rejected": rejected,
    }})
}

fn message_json(m: &RawMessage) -> serde_json::Value {
    let mut line = serde_json::json!({
        "channel": m.channel,
        "utime": m.recv_utime,
        "size": m.data.len(),
    });
    if let Some(s) = m.sender {
        line["sender"] = s.to_string().into();
    }
    match registry::by_payload(TYPES, &m.data) {
        Some(t) => {
            line["type"] = t.name.into();
            match (t.decode_json)(&m.data) {
                Ok(v) => line["msg"] = v,
                Err(e) => line["error"] = e.to_string().into(),
            }
        }
        None => line["fingerprint"] = m.data.get(..8).map(|_| fingerprint_label(&m.data)).into(),
    }
    line
}

pub fn spy(o: &SpyOptions) -> anyhow::Result<()> {
    let lcm = Lcm::new_or_env(o.url.as_deref())?;
    let sub = lcm.subscribe_raw(&o.channels, 10_000)?;
    let start = Instant::now();
    let end = o
        .duration
        .map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let mut stats: BTreeMap<String, ChannelStats> = BTreeMap::new();
    let mut seen = 0u64;
    let mut last_print = Instant::now();
    let stdout = std::io::stdout();
    let table = !o.json && !o.follow;
    loop {
        if o.count.is_some_and(|c| seen >= c) || end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        let m = match sub.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => Some(m),
            Err(RecvError::Timeout) => None,
            Err(RecvError::Closed) => break,
        };
        if let Some(m) = m {
            seen += 1;
            let e = stats
                .entry(m.channel.clone())
                .or_insert_with(|| ChannelStats {
                    type_name: String::new(),
                    count: 0,
                    bytes: 0,
                    window: VecDeque::new(),
                    senders: BTreeSet::new(),
                    jitter: Jitter::default(),
                });
            e.type_name = type_label(&m.data);
            e.count += 1;
            e.bytes += m.data.len() as u64;
            let now = Instant::now();
            e.window.push_back((now, m.data.len()));
            while e
                .window
                .front()
                .is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(2))
            {
                e.window.pop_front();
            }
            if let Some(s) = m.sender {
                e.senders.insert(s);
            }
            e.jitter.add(m.recv_utime);
            let mut out = stdout.lock();
            if o.json {
                writeln!(out, "{}", message_json(&m))?;
                out.flush()?;
            } else if o.follow {
                let v = message_json(&m);
                writeln!(
                    out,
                    "-- {} {} utime {} {} bytes{}",
                    printable(&m.channel),
                    e.type_name,
                    m.recv_utime,
                    m.data.len(),
                    m.sender.map_or_else(String::new, |s| format!(" from {s}"))
                )?;
                let body = v.get("msg").or_else(|| v.get("error"));
                if let Some(b) = body {
                    writeln!(out, "{}", serde_json::to_string_pretty(b)?)?;
                }
                out.flush()?;
            }
        }
        if last_print.elapsed() >= Duration::from_secs(1) {
            if table {
                print_table(&stats, &lcm.stats(), o.jitter)?;
            } else if o.json {
                let mut out = stdout.lock();
                writeln!(out, "{}", stats_json(&lcm.stats(), seen))?;
                out.flush()?;
            }
            last_print = Instant::now();
        }
    }
    let bus = lcm.stats();
    if table {
        print_table(&stats, &bus, o.jitter)?;
    } else if o.json {
        let mut out = stdout.lock();
        writeln!(out, "{}", stats_json(&bus, seen))?;
        out.flush()?;
    }
    if o.stats {
        eprintln!("bus counters:");
        eprintln!("  {:<24} {:>10}", "received", bus.received);
        for (r, n) in &bus.rejected {
            eprintln!("  rejected {:<15} {n:>10}", r);
        }
    }
    Ok(())
}

fn print_table(
    stats: &BTreeMap<String, ChannelStats>,
    bus: &Stats,
    jitter: bool,
) -> anyhow::Result<()> {
    let now = Instant::now();
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<32} {:<28} {:>8} {:>9} {:>11} {:>7}",
        "channel", "type", "count", "Hz", "kB/s", "senders"
    )?;
    for (ch, s) in stats {
        let recent: Vec<&(Instant, usize)> = s
            .window
            .iter()
            .filter(|(t, _)| now.duration_since(*t) <= Duration::from_secs(2))
            .collect();
        let hz = recent.len() as f64 / 2.0;
        let kbs = recent.iter().map(|(_, n)| *n).sum::<usize>() as f64 / 2.0 / 1000.0;
        writeln!(
            out,
            "{:<32} {:<28} {:>8} {hz:>9.1} {kbs:>11.1} {:>7}",
            printable(ch),
            s.type_name,
            s.count,
            s.senders.len()
        )?;
    }
    writeln!(out, "rejected datagrams: {}", rejected_summary(bus))?;
    if jitter {
        let mut head = format!(
            "{:<32} {:>8} {:>8} {:>8}  ",
            "inter-arrival ms", "p50", "p99", "max"
        );
        let mut lo = 0.0;
        for e in JITTER_EDGES_MS {
            head.push_str(&format!(" {:>8}", format!("{lo}-{e}")));
            lo = e;
        }
        head.push_str(&format!(" {:>8}", format!(">{lo}")));
        writeln!(out, "{head}")?;
        for (ch, s) in stats {
            let (p50, p99, max) = s.jitter.percentiles().unwrap_or((0.0, 0.0, 0.0));
            let mut row = format!("{:<32} {p50:>8.2} {p99:>8.2} {max:>8.2}  ", printable(ch));
            for b in s.jitter.buckets {
                row.push_str(&format!(" {b:>8}"));
            }
            writeln!(out, "{row}")?;
        }
    }
    writeln!(out)?;
    out.flush().context("writing the table")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jitter_buckets_and_percentiles() {
        let mut j = Jitter::default();
        for (i, t) in [0, 500, 10_500, 20_500, 1_020_500, 3_020_500]
            .iter()
            .enumerate()
        {
            j.add(*t);
            assert_eq!(j.buckets.iter().sum::<u64>(), i as u64);
        }
        // gaps 0.5 ms, 10 ms, 10 ms, 1000 ms, 2000 ms
        assert_eq!(j.buckets, [1, 0, 0, 0, 2, 0, 0, 0, 0, 0, 2]);
        assert_eq!(j.percentiles(), Some((10.0, 2000.0, 2000.0)));
    }

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(printable("A\x1b[2JB\n\t\\"), "A\\u{1b}[2JB\\n\\t\\\\");
        assert_eq!(printable("Ünïcode_OK"), "Ünïcode_OK");
    }
}
