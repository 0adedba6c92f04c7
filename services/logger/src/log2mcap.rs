//! LCM event log (`lcm-logger` output) to MCAP in the logger's layout. Every event is kept byte
//! for byte: its payload as the message data, its timestamp (µs) as the log time (ns), its
//! event number as the message sequence (low 32 bits).
//!
//! The MCAP is written to a temporary file beside the output and renamed over it only when the
//! conversion succeeded: a failed conversion leaves no partial output (and an existing output
//! file untouched).

use crate::schema::Catalog;
use crate::session::Session;
use crate::writer::{FileWriter, WriteError, WriterOptions};
use apprentice_lcm::eventlog::{EventLogReader, LogError};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    #[error(transparent)]
    Read(#[from] LogError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("{} holds no complete LCM event{}", path.display(), describe_empty(*len, *skipped_bytes, *torn_at))]
    NoEvents {
        path: PathBuf,
        len: u64,
        skipped_bytes: u64,
        torn_at: Option<u64>,
    },
    #[error("cannot move the finished MCAP {} to {}: {reason}", from.display(), to.display())]
    Rename {
        from: PathBuf,
        to: PathBuf,
        reason: String,
    },
}

fn describe_empty(len: u64, skipped: u64, torn_at: Option<u64>) -> String {
    match (len, torn_at) {
        (0, _) => " (the file is empty)".to_string(),
        (_, Some(at)) => format!(
            " ({len} bytes; it ends inside the event that starts at offset {at}{})",
            if skipped > 0 {
                format!(", after {skipped} bytes without a sync word")
            } else {
                String::new()
            }
        ),
        _ => format!(" ({len} bytes, no LCM sync word 0xEDA1DA01 in them: not an LCM event log)"),
    }
}

/// What a conversion did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ConvertStats {
    pub events: u64,
    pub payload_bytes: u64,
    /// Bytes the event log reader skipped to resynchronise past corruption.
    pub skipped_bytes: u64,
    /// Where they were: (offset, length) in the input.
    pub skipped_regions: Vec<(u64, u64)>,
    /// The log's last event was torn (cut short).
    pub truncated: bool,
    /// Offset of that torn event.
    pub truncated_at: Option<u64>,
    pub first_utime: Option<i64>,
    pub last_utime: Option<i64>,
}

/// The temporary file a conversion writes before renaming it to `output`.
pub fn temp_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    output.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Convert `input` to `output` (replaced on success only). The session record's start time is
/// the first event's timestamp; `session` supplies robot/scene attachments if the caller has
/// them. An input without one complete event is an error.
pub fn convert(
    input: &Path,
    output: &Path,
    catalog: Arc<Catalog>,
    session: Session,
) -> Result<ConvertStats, ConvertError> {
    let tmp = temp_path(output);
    let r = convert_to(input, &tmp, catalog, session).and_then(|stats| {
        std::fs::rename(&tmp, output).map_err(|e| ConvertError::Rename {
            from: tmp.clone(),
            to: output.to_path_buf(),
            reason: e.to_string(),
        })?;
        Ok(stats)
    });
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

fn convert_to(
    input: &Path,
    output: &Path,
    catalog: Arc<Catalog>,
    mut session: Session,
) -> Result<ConvertStats, ConvertError> {
    let mut reader = EventLogReader::open(input)?;
    // Peek the first event for the session start time.
    let Some(first) = reader.next_event()? else {
        return Err(ConvertError::NoEvents {
            path: input.to_path_buf(),
            len: std::fs::metadata(input).map_or(0, |m| m.len()),
            skipped_bytes: reader.skipped_bytes,
            torn_at: reader.truncated_at,
        });
    };
    session.start_utime = first.utime;
    let (mut w, _) = FileWriter::create(output, catalog, &session, &WriterOptions::default())?;
    let mut stats = ConvertStats::default();
    let mut next = Some(first);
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
    stats.skipped_regions = reader.skipped_regions.clone();
    stats.truncated = reader.truncated;
    stats.truncated_at = reader.truncated_at;
    w.finish()?;
    Ok(stats)
}
