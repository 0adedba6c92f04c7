//! LCM event log files, as written by `lcm-logger` and read by `lcm-logplayer`.
//!
//! ```text
//! event: sync u32 = 0xEDA1DA01 | eventnum i64 | utime i64 | channel_len i32 | data_len i32
//!        | channel bytes (no NUL) | data
//! ```
//! All big-endian. The reader scans for the sync word, so it resynchronises after corrupt bytes,
//! and it reports a torn final event instead of failing.

use std::fs::{File, OpenOptions};
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

pub const SYNC: u32 = 0xEDA1_DA01;
/// The reference reader treats channel lengths of 1000 or more as corruption.
pub const MAX_LOG_CHANNEL_LEN: usize = 999;
const HEADER: usize = 4 + 8 + 8 + 4 + 4;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Event {
    pub eventnum: i64,
    /// Microseconds since the epoch at which the logger received the message.
    pub utime: i64,
    pub channel: String,
    pub data: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("event log {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: io::Error,
    },
    #[error("channel name of {len} bytes cannot be logged (1..={MAX_LOG_CHANNEL_LEN})")]
    BadChannel { len: usize },
}

/// Appends events to a log file.
pub struct EventLogWriter {
    path: String,
    out: BufWriter<File>,
    next_eventnum: i64,
}

impl EventLogWriter {
    /// Create (truncate) a log file.
    pub fn create(path: impl AsRef<Path>) -> Result<EventLogWriter, LogError> {
        let p = path.as_ref();
        let name = p.display().to_string();
        let f = File::create(p).map_err(|source| LogError::Io {
            path: name.clone(),
            source,
        })?;
        Ok(EventLogWriter {
            path: name,
            out: BufWriter::new(f),
            next_eventnum: 0,
        })
    }

    /// Open for appending (event numbers restart at 0, as liblcm's append mode does).
    pub fn append(path: impl AsRef<Path>) -> Result<EventLogWriter, LogError> {
        let p = path.as_ref();
        let name = p.display().to_string();
        let f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(p)
            .map_err(|source| LogError::Io {
                path: name.clone(),
                source,
            })?;
        Ok(EventLogWriter {
            path: name,
            out: BufWriter::new(f),
            next_eventnum: 0,
        })
    }

    /// Write one event; returns its event number.
    pub fn write(&mut self, utime: i64, channel: &str, data: &[u8]) -> Result<i64, LogError> {
        if channel.is_empty() || channel.len() > MAX_LOG_CHANNEL_LEN {
            return Err(LogError::BadChannel { len: channel.len() });
        }
        let n = self.next_eventnum;
        let mut h = [0u8; HEADER];
        h[0..4].copy_from_slice(&SYNC.to_be_bytes());
        h[4..12].copy_from_slice(&n.to_be_bytes());
        h[12..20].copy_from_slice(&utime.to_be_bytes());
        h[20..24].copy_from_slice(&(channel.len() as i32).to_be_bytes());
        h[24..28].copy_from_slice(&(data.len() as i32).to_be_bytes());
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        self.out.write_all(&h).map_err(io)?;
        self.out.write_all(channel.as_bytes()).map_err(io)?;
        self.out.write_all(data).map_err(io)?;
        self.next_eventnum += 1;
        Ok(n)
    }

    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush().map_err(|source| LogError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

impl Drop for EventLogWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// Reads events, skipping corrupt regions.
pub struct EventLogReader<R> {
    path: String,
    input: R,
    /// Bytes skipped while looking for a valid event.
    pub skipped_bytes: u64,
    /// Set when the file ended inside an event.
    pub truncated: bool,
    /// Offset of the torn final event, when `truncated`.
    pub truncated_at: Option<u64>,
    /// Where bytes were skipped: (offset, length), adjacent regions merged, the first
    /// [`MAX_SKIPPED_REGIONS`] kept (`skipped_bytes` counts them all).
    pub skipped_regions: Vec<(u64, u64)>,
    len: u64,
    pos: u64,
}

/// Skipped regions remembered by an [`EventLogReader`] (a log of noise must not fill memory).
pub const MAX_SKIPPED_REGIONS: usize = 1000;

impl EventLogReader<BufReader<File>> {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let p = path.as_ref();
        let name = p.display().to_string();
        let f = File::open(p).map_err(|source| LogError::Io {
            path: name.clone(),
            source,
        })?;
        let len = f
            .metadata()
            .map_err(|source| LogError::Io {
                path: name.clone(),
                source,
            })?
            .len();
        Ok(EventLogReader::new(
            name,
            BufReader::with_capacity(1 << 16, f),
            len,
        ))
    }
}

impl<R: Read + Seek> EventLogReader<R> {
    /// Wrap any seekable input of known length (`name` is used in errors).
    pub fn new(name: String, input: R, len: u64) -> Self {
        EventLogReader {
            path: name,
            input,
            skipped_bytes: 0,
            truncated: false,
            truncated_at: None,
            skipped_regions: Vec::new(),
            len,
            pos: 0,
        }
    }

    fn io(&self, source: io::Error) -> LogError {
        LogError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn read_exact_or_eof(&mut self, buf: &mut [u8]) -> Result<bool, LogError> {
        match self.input.read_exact(buf) {
            Ok(()) => {
                self.pos += buf.len() as u64;
                Ok(true)
            }
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => Ok(false),
            Err(e) => Err(self.io(e)),
        }
    }

    /// Count `n` skipped bytes at `offset`.
    fn skip(&mut self, offset: u64, n: u64) {
        if n == 0 {
            return;
        }
        self.skipped_bytes += n;
        let full = self.skipped_regions.len() >= MAX_SKIPPED_REGIONS;
        match self.skipped_regions.last_mut() {
            Some((o, l)) if *o + *l == offset => *l += n,
            _ if !full => self.skipped_regions.push((offset, n)),
            _ => {}
        }
    }

    fn torn(&mut self, start: u64) {
        self.truncated = true;
        self.truncated_at = Some(start);
    }

    /// Scan forward byte by byte until the sync word; false at end of file.
    fn find_sync(&mut self) -> Result<bool, LogError> {
        let from = self.pos;
        let mut word: u32 = 0;
        let mut seen = 0u64;
        let mut b = [0u8; 1];
        loop {
            if !self.read_exact_or_eof(&mut b)? {
                self.skip(from, seen);
                return Ok(false);
            }
            word = (word << 8) | b[0] as u32;
            seen += 1;
            if seen >= 4 && word == SYNC {
                self.skip(from, seen - 4);
                return Ok(true);
            }
        }
    }

    /// The next event, or `None` at the end of the file.
    pub fn next_event(&mut self) -> Result<Option<Event>, LogError> {
        loop {
            if !self.find_sync()? {
                return Ok(None);
            }
            let start = self.pos - 4;
            let mut h = [0u8; HEADER - 4];
            if !self.read_exact_or_eof(&mut h)? {
                self.torn(start);
                return Ok(None);
            }
            let eventnum = i64::from_be_bytes(h[0..8].try_into().unwrap_or_default());
            let utime = i64::from_be_bytes(h[8..16].try_into().unwrap_or_default());
            let clen = i32::from_be_bytes(h[16..20].try_into().unwrap_or_default());
            let dlen = i32::from_be_bytes(h[20..24].try_into().unwrap_or_default());
            let remaining = self.len.saturating_sub(self.pos);
            let plausible = clen > 0 && (clen as usize) <= MAX_LOG_CHANNEL_LEN && dlen >= 0;
            if plausible && (clen as u64 + dlen as u64) > remaining {
                // A header that fits but whose body runs past the end: a torn last event, unless
                // another sync word follows (then it is corruption and we resynchronise).
                if !self.has_sync_after(start + 4)? {
                    self.torn(start);
                    self.input.seek(SeekFrom::End(0)).map_err(|e| self.io(e))?;
                    self.pos = self.len;
                    return Ok(None);
                }
            }
            if !plausible || (clen as u64 + dlen as u64) > remaining {
                // Corrupt header: resume scanning just after this sync word.
                self.input
                    .seek(SeekFrom::Start(start + 4))
                    .map_err(|e| self.io(e))?;
                self.pos = start + 4;
                self.skip(start, 4);
                continue;
            }
            let mut ch = vec![0u8; clen as usize];
            let mut data = vec![0u8; dlen as usize];
            if !self.read_exact_or_eof(&mut ch)? || !self.read_exact_or_eof(&mut data)? {
                self.torn(start);
                return Ok(None);
            }
            let Ok(channel) = String::from_utf8(ch) else {
                self.input
                    .seek(SeekFrom::Start(start + 4))
                    .map_err(|e| self.io(e))?;
                self.pos = start + 4;
                self.skip(start, 4);
                continue;
            };
            return Ok(Some(Event {
                eventnum,
                utime,
                channel,
                data,
            }));
        }
    }

    /// Whether a sync word occurs after `from` (position and counters are restored).
    fn has_sync_after(&mut self, from: u64) -> Result<bool, LogError> {
        let (here, skipped, regions) = (self.pos, self.skipped_bytes, self.skipped_regions.clone());
        self.input
            .seek(SeekFrom::Start(from))
            .map_err(|e| self.io(e))?;
        self.pos = from;
        let found = self.find_sync()?;
        self.input
            .seek(SeekFrom::Start(here))
            .map_err(|e| self.io(e))?;
        self.pos = here;
        self.skipped_bytes = skipped;
        self.skipped_regions = regions;
        Ok(found)
    }
}

impl<R: Read + Seek> Iterator for EventLogReader<R> {
    type Item = Result<Event, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_event().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn log_bytes(events: &[(i64, &str, &[u8])]) -> Vec<u8> {
        let dir =
            std::env::temp_dir().join(format!("evlog-{}-{}", std::process::id(), events.len()));
        let mut w = EventLogWriter::create(&dir).unwrap();
        for (t, c, d) in events {
            w.write(*t, c, d).unwrap();
        }
        drop(w);
        let b = std::fs::read(&dir).unwrap();
        let _ = std::fs::remove_file(&dir);
        b
    }

    fn read_all(b: Vec<u8>) -> (Vec<Event>, u64, bool) {
        let len = b.len() as u64;
        let mut r = EventLogReader::new("mem".into(), Cursor::new(b), len);
        let ev: Vec<Event> = (&mut r).map(|e| e.unwrap()).collect();
        (ev, r.skipped_bytes, r.truncated)
    }

    #[test]
    fn layout_is_the_reference_one() {
        let b = log_bytes(&[(0x0102, "AB", &[9, 8])]);
        assert_eq!(
            b,
            [
                0xED, 0xA1, 0xDA, 0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 2, 0, 0, 0, 2,
                0, 0, 0, 2, b'A', b'B', 9, 8
            ]
        );
    }

    #[test]
    fn resynchronises_past_garbage_and_reports_torn_tail() {
        let good = log_bytes(&[(1, "A", b"one"), (2, "B", b"two"), (3, "C", b"three")]);
        let first_len = 28 + 1 + 3;
        let mut b = good[..first_len].to_vec();
        b.extend_from_slice(b"\x00garbage\xED\xA1\xDA\x01\xff\xff"); // junk incl. a false sync word
        b.extend_from_slice(&good[first_len..]);
        b.truncate(b.len() - 2); // tear the last event
        let (ev, skipped, truncated) = read_all(b);
        let chans: Vec<&str> = ev.iter().map(|e| e.channel.as_str()).collect();
        assert_eq!(chans, vec!["A", "B"]);
        assert_eq!(ev[1].data, b"two");
        assert!(skipped >= 8, "skipped {skipped}");
        assert!(truncated);
    }

    #[test]
    fn empty_and_garbage_only_files_yield_nothing() {
        assert_eq!(read_all(Vec::new()).0.len(), 0);
        let (ev, skipped, _) = read_all(vec![0x55; 100]);
        assert!(ev.is_empty());
        assert_eq!(skipped, 100);
    }

    #[test]
    fn rejects_unloggable_channels() {
        let p = std::env::temp_dir().join(format!("evlog-bad-{}", std::process::id()));
        let mut w = EventLogWriter::create(&p).unwrap();
        assert!(matches!(
            w.write(0, "", b""),
            Err(LogError::BadChannel { len: 0 })
        ));
        let _ = std::fs::remove_file(&p);
    }
}
