//! The logger service: every message on the bus into a rotating series of MCAP files.

use crate::schema::Catalog;
use crate::session::Session;
use crate::writer::{FileWriter, WriteError, WriterOptions};
use apprentice_lcm::{Lcm, LcmError, RecvError};
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_service::{Clock, ServiceStats, Shutdown};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum LoggerError {
    #[error("cannot create output directory {}: {source}", path.display())]
    OutDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Bus(#[from] LcmError),
}

impl LoggerError {
    pub fn is_disk_full(&self) -> bool {
        matches!(self, LoggerError::Write(w) if w.is_disk_full())
    }
}

/// Where and how to write.
#[derive(Debug, Clone)]
pub struct LoggerConfig {
    pub out_dir: PathBuf,
    /// File names: `<prefix>-<UTC start>-<index>.mcap`.
    pub prefix: String,
    /// Start a new file once the current one holds this many bytes.
    pub rotate_bytes: Option<u64>,
    /// Start a new file after this many microseconds.
    pub rotate_us: Option<i64>,
    /// Close the current chunk and hand it to the OS this often (crash guarantee).
    pub flush_interval_us: i64,
    /// After a write failure (disk full), try a new file this often.
    pub retry_us: i64,
    pub writer: WriterOptions,
}

impl LoggerConfig {
    pub fn new(out_dir: impl Into<PathBuf>) -> LoggerConfig {
        LoggerConfig {
            out_dir: out_dir.into(),
            prefix: "apprentice".into(),
            rotate_bytes: None,
            rotate_us: None,
            flush_interval_us: 1_000_000,
            retry_us: 5_000_000,
            writer: WriterOptions::default(),
        }
    }
}

/// Totals over all files of a session.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoggerStats {
    pub messages: u64,
    pub payload_bytes: u64,
    /// Received but not written because the output was failing (disk full).
    pub not_logged: u64,
    pub write_errors: u64,
    pub files: Vec<PathBuf>,
    /// Messages written on the Foxglove channels (files finished so far).
    pub foxglove_messages: u64,
}

struct Current {
    writer: FileWriter,
    size: Arc<AtomicU64>,
    opened_utime: i64,
    /// Payload bytes written since the last flush (still in the open chunk, not yet counted by
    /// `size`).
    pending: u64,
}

/// A session's rotating MCAP output. Time comes in with every call.
pub struct Logger {
    config: LoggerConfig,
    catalog: Arc<Catalog>,
    session: Session,
    current: Option<Current>,
    last_flush_utime: i64,
    failed_at: Option<i64>,
    last_error: Option<String>,
    stats: LoggerStats,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Logger({})", self.config.out_dir.display())
    }
}

impl Logger {
    /// Create the output directory and the first file.
    pub fn new(
        config: LoggerConfig,
        catalog: Arc<Catalog>,
        session: Session,
    ) -> Result<Logger, LoggerError> {
        std::fs::create_dir_all(&config.out_dir).map_err(|source| LoggerError::OutDir {
            path: config.out_dir.clone(),
            source,
        })?;
        let start = session.start_utime;
        let mut l = Logger {
            config,
            catalog,
            session,
            current: None,
            last_flush_utime: start,
            failed_at: None,
            last_error: None,
            stats: LoggerStats::default(),
        };
        l.open(start)?;
        Ok(l)
    }

    pub fn stats(&self) -> &LoggerStats {
        &self.stats
    }

    /// The file being written.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|c| c.writer.path())
    }

    /// The last write failure, while the logger is not writing.
    pub fn failure(&self) -> Option<&str> {
        self.failed_at.and(self.last_error.as_deref())
    }

    fn file_name(&self) -> PathBuf {
        let name = format!(
            "{}-{}-{:03}.mcap",
            self.config.prefix,
            utc_stamp(self.session.start_utime),
            self.session.file_index
        );
        self.config.out_dir.join(name)
    }

    fn open(&mut self, now: i64) -> Result<(), LoggerError> {
        let path = self.file_name();
        let (writer, size) = FileWriter::create(
            &path,
            self.catalog.clone(),
            &self.session,
            &self.config.writer,
        )?;
        self.stats.files.push(path);
        self.current = Some(Current {
            writer,
            size,
            opened_utime: now,
            pending: 0,
        });
        self.session.file_index += 1;
        self.last_flush_utime = now;
        Ok(())
    }

    fn fail(&mut self, e: LoggerError, now: i64) -> LoggerError {
        // The failing file keeps what was flushed before; never write to it again.
        self.current = None;
        self.failed_at = Some(now);
        self.last_error = Some(e.to_string());
        self.stats.write_errors += 1;
        e
    }

    /// Log one message received at `utime`. An `Err` means the output failed (the message is
    /// counted as not logged); the logger retries on a new file from [`Logger::tick`].
    pub fn log(&mut self, channel: &str, payload: &[u8], utime: i64) -> Result<(), LoggerError> {
        let Some(cur) = self.current.as_mut() else {
            self.stats.not_logged += 1;
            return Ok(());
        };
        let ns = u64::try_from(utime).unwrap_or(0).saturating_mul(1000);
        if let Err(e) = cur.writer.write(channel, payload, ns, None) {
            self.stats.not_logged += 1;
            return Err(self.fail(e.into(), utime));
        }
        self.stats.messages += 1;
        self.stats.payload_bytes += payload.len() as u64;
        cur.pending += payload.len() as u64;
        // Conservative: the open chunk counts uncompressed.
        let full = self
            .config
            .rotate_bytes
            .is_some_and(|max| cur.size.load(Ordering::Relaxed) + cur.pending >= max);
        if full {
            self.rotate(utime)?;
        }
        Ok(())
    }

    /// Flush about once per `flush_interval_us`, rotate by time, retry after a failure.
    pub fn tick(&mut self, now: i64) -> Result<(), LoggerError> {
        if let Some(failed) = self.failed_at {
            if now - failed >= self.config.retry_us {
                match self.open(now) {
                    Ok(()) => {
                        self.failed_at = None;
                        log::info!("logger: writing again, to {:?}", self.current_path());
                    }
                    Err(e) => {
                        self.failed_at = Some(now);
                        self.last_error = Some(e.to_string());
                        return Err(e);
                    }
                }
            }
            return Ok(());
        }
        let Some(cur) = self.current.as_mut() else {
            return Ok(());
        };
        if self
            .config
            .rotate_us
            .is_some_and(|max| now - cur.opened_utime >= max)
        {
            return self.rotate(now);
        }
        if now - self.last_flush_utime >= self.config.flush_interval_us {
            self.last_flush_utime = now;
            cur.pending = 0;
            if let Err(e) = cur.writer.flush() {
                return Err(self.fail(e.into(), now));
            }
        }
        Ok(())
    }

    /// Flush the current file now.
    pub fn flush(&mut self, now: i64) -> Result<(), LoggerError> {
        if let Some(cur) = self.current.as_mut() {
            self.last_flush_utime = now;
            cur.pending = 0;
            if let Err(e) = cur.writer.flush() {
                return Err(self.fail(e.into(), now));
            }
        }
        Ok(())
    }

    fn rotate(&mut self, now: i64) -> Result<(), LoggerError> {
        if let Some(cur) = self.current.take() {
            match cur.writer.finish() {
                Ok(fs) => self.stats.foxglove_messages += fs.foxglove_messages,
                Err(e) => return Err(self.fail(e.into(), now)),
            }
        }
        if let Err(e) = self.open(now) {
            return Err(self.fail(e, now));
        }
        Ok(())
    }

    /// Finish the current file (summary, footer) and return the totals.
    pub fn finish(mut self) -> Result<LoggerStats, LoggerError> {
        if let Some(cur) = self.current.take() {
            self.stats.foxglove_messages += cur.writer.finish()?.foxglove_messages;
        }
        Ok(self.stats.clone())
    }
}

/// `YYYYmmdd-HHMMSS` (UTC) of a time in microseconds since the epoch.
pub fn utc_stamp(utime: i64) -> String {
    let secs = utime.div_euclid(1_000_000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// What [`run`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunSummary {
    pub stats: LoggerStats,
    /// Messages the subscription queue dropped (the logger fell behind).
    pub dropped: u64,
}

/// Subscribe to every channel and log until `shutdown`; then drain the queue and finish the
/// file. `stats` feeds the heartbeat (state DEGRADED with the reason while the output fails).
pub fn run(
    lcm: &Lcm,
    mut logger: Logger,
    stats: &ServiceStats,
    shutdown: &Shutdown,
    clock: &dyn Clock,
    queue_capacity: usize,
) -> Result<RunSummary, LoggerError> {
    let sub = lcm.subscribe_raw(".*", queue_capacity)?;
    stats.set_state(heartbeat_t::STATE_OK, "logging");
    let mut last_report = clock.now_utime();
    let log_one = |logger: &mut Logger, m: apprentice_lcm::RawMessage| {
        stats.count_in();
        if let Err(e) = logger.log(&m.channel, &m.data, m.recv_utime) {
            stats.count_error();
            report_failure(stats, &e);
        }
    };
    loop {
        if shutdown.requested() {
            break;
        }
        match sub.recv_timeout(Duration::from_millis(50)) {
            Ok(m) => log_one(&mut logger, m),
            Err(RecvError::Timeout) => {}
            Err(RecvError::Closed) => break,
        }
        // Drain without blocking so that a burst does not wait on the clock.
        for _ in 0..1000 {
            match sub.try_recv() {
                Some(m) => log_one(&mut logger, m),
                None => break,
            }
        }
        let now = clock.now_utime();
        let was_failed = logger.failure().is_some();
        if let Err(e) = logger.tick(now) {
            stats.count_error();
            report_failure(stats, &e);
        } else if was_failed && logger.failure().is_none() {
            stats.set_state(heartbeat_t::STATE_OK, "logging");
        }
        if now - last_report >= 1_000_000 && logger.failure().is_none() {
            last_report = now;
            let s = logger.stats();
            stats.set_state(
                heartbeat_t::STATE_OK,
                format!(
                    "{}: {} messages, {:.1} MB payload, {} dropped",
                    logger
                        .current_path()
                        .map_or_else(String::new, |p| p.display().to_string()),
                    s.messages,
                    s.payload_bytes as f64 / 1e6,
                    sub.dropped()
                ),
            );
        }
    }
    while let Some(m) = sub.try_recv() {
        log_one(&mut logger, m);
    }
    let dropped = sub.dropped();
    let stats = logger.finish()?;
    Ok(RunSummary { stats, dropped })
}

fn report_failure(stats: &ServiceStats, e: &LoggerError) {
    let what = if e.is_disk_full() {
        "disk full"
    } else {
        "write failed"
    };
    log::error!("logger: {what}: {e}");
    stats.set_state(heartbeat_t::STATE_DEGRADED, format!("{what}: {e}"));
}

#[cfg(test)]
mod tests {
    use super::utc_stamp;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        // 2024-02-29 12:34:56 UTC
        assert_eq!(utc_stamp(1_709_210_096_000_000), "20240229-123456");
    }
}
