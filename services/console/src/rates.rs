//! Channel rates for the status panel: every message on the bus (a raw subscription to `.*`,
//! payloads shared, not copied) counted per channel; once a second the messages and bytes of the
//! last `window` per channel go to the page as a `CONSOLE_RATES` envelope (the console's own,
//! not a bus channel). Rates are per wall-clock second as the console receives them.
use serde_json::{json, Value};
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

/// Per channel: (receive time in microseconds, bytes) of the messages inside the window.
#[derive(Debug)]
pub struct RateMeter {
    window_us: i64,
    seen: BTreeMap<String, (VecDeque<(i64, usize)>, u64)>,
}

impl RateMeter {
    pub fn new(window: Duration) -> RateMeter {
        RateMeter {
            window_us: window.as_micros().max(1) as i64,
            seen: BTreeMap::new(),
        }
    }

    /// One message of `bytes` on `channel` at `t_us`.
    pub fn add(&mut self, channel: &str, bytes: usize, t_us: i64) {
        let e = self
            .seen
            .entry(channel.to_string())
            .or_insert_with(|| (VecDeque::new(), 0));
        e.0.push_back((t_us, bytes));
        e.1 += 1;
    }

    /// Rates at `now_us` over the window: `{"window_s", "channels": [{"channel", "hz",
    /// "bytes_per_s", "total"}]}`, channels by name; a channel quiet for the whole window shows
    /// 0 Hz (and its total) rather than vanishing.
    pub fn report(&mut self, now_us: i64) -> Value {
        let w = self.window_us;
        let secs = w as f64 / 1e6;
        let channels: Vec<Value> = self
            .seen
            .iter_mut()
            .map(|(name, (q, total))| {
                while q.front().is_some_and(|(t, _)| *t <= now_us - w) {
                    q.pop_front();
                }
                let bytes: usize = q.iter().map(|(_, b)| b).sum();
                json!({
                    "channel": name,
                    "hz": q.len() as f64 / secs,
                    "bytes_per_s": bytes as f64 / secs,
                    "total": total,
                })
            })
            .collect();
        json!({"window_s": secs, "channels": channels})
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_count_the_last_window_per_channel() {
        let mut m = RateMeter::new(Duration::from_secs(2));
        // 10 Hz of 100-byte states for 3 s, one 1 MB image at 0.5 s
        for i in 0..30 {
            m.add("EST_ROBOT_STATE", 100, i * 100_000);
        }
        m.add("CAMERA_IMAGE", 1_000_000, 500_000);
        let r = m.report(3_000_000);
        assert_eq!(r["window_s"], 2.0);
        let ch = r["channels"].as_array().unwrap();
        assert_eq!(ch[0]["channel"], "CAMERA_IMAGE");
        // the image is older than the window: 0 Hz, but counted in the total
        assert_eq!(
            (ch[0]["hz"].as_f64(), ch[0]["total"].as_u64()),
            (Some(0.0), Some(1))
        );
        assert_eq!(ch[1]["channel"], "EST_ROBOT_STATE");
        // (1.0, 3.0] s: the 19 states at 1.1 ... 2.9 s (1.0 s itself is out)
        assert_eq!(ch[1]["hz"].as_f64(), Some(9.5));
        assert_eq!(ch[1]["bytes_per_s"].as_f64(), Some(950.0));
        assert_eq!(ch[1]["total"].as_u64(), Some(30));
    }
}
