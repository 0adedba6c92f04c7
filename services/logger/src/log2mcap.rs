//! LCM event log (`lcm-logger` output) to MCAP in the logger's layout. Every event is kept byte
//! for byte: its payload as the message data, its timestamp (µs) as the log time (ns), its
//! event number as the message sequence (low 32 bits).

use crate::schema::Catalog;
use crate::session::Session;
use crate::writer::{FileWriter, WriteError, WriterOptions};
use apprentice_lcm::eventlog::{EventLogReader, LogError};
use std::path::Path;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    #[error(transparent)]
    Read(#[from] LogError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What a conversion did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ConvertStats {
    pub events: u64,
    pub payload_bytes: u64,
    /// Bytes the event log reader skipped to resynchronise past corruption.
    pub skipped_bytes: u64,
    /// The log's last event was torn (cut short).
    pub truncated: bool,
    pub first_utime: Option<i64>,
    pub last_utime: Option<i64>,
}

/// Convert `input` to `output` (overwritten). The session record's start time is the first
/// event's timestamp; `session` supplies robot/scene attachments if the caller has them.
pub fn convert(
    input: &Path,
    output: &Path,
    catalog: Arc<Catalog>,
    mut session: Session,
) -> Result<ConvertStats, ConvertError> {
    let mut reader = EventLogReader::open(input)?;
    // Peek the first event for the session start time.
    let first = reader.next_event()?;
    if let Some(e) = &first {
        session.start_utime = e.utime;
    }
    let (mut w, _) = FileWriter::create(output, catalog, &session, &WriterOptions::default())?;
    let mut stats = ConvertStats::default();
    let mut next = first;
    while let Some(e) = next {
        let ns = u64::try_from(e.utime).unwrap_or(0).saturating_mul(1000);
        w.write(&e.channel, &e.data, ns, Some(e.eventnum as u32))?;
        stats.events += 1;
        stats.payload_bytes += e.data.len() as u64;
        stats.first_utime.get_or_insert(e.utime);
        stats.last_utime = Some(e.utime);
        next = reader.next_event()?;
    }
    stats.skipped_bytes = reader.skipped_bytes;
    stats.truncated = reader.truncated;
    w.finish()?;
    Ok(stats)
}
