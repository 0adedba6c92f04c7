//! `apprentice log recover IN OUT`: a log cut short (a killed logger: header and chunks, no
//! summary or footer, maybe a torn last chunk) rewritten as a complete MCAP that ordinary
//! readers open (summary, chunk indexes, statistics, footer).
//!
//! The input is read with the streaming [`McapReader`] (the reader `replay --allow-truncated`
//! uses): everything before the cut is kept; the torn tail (an unfinished chunk or record) is
//! dropped and its size reported. Schemas and channels keep their ids, messages their channel,
//! sequence, log and publish times and bytes; attachments and metadata are copied. A CRC or
//! parse error (damage, not a cut) fails the recovery with that error. OUT is written to a
//! temporary file beside it and renamed only on success.

use crate::reader::{Item, McapReader, ReadError};
use crate::writer::WriterOptions;
use std::borrow::Cow;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error("{}: not an MCAP file: {reason}", path.display())]
    NotMcap { path: PathBuf, reason: String },
    #[error("refusing to recover {} onto itself: OUT must be another file", path.display())]
    SameFile { path: PathBuf },
    #[error("{}: damaged, not only cut short (recover keeps a cut log's prefix; this is damage inside it): {source}", path.display())]
    Damaged {
        path: PathBuf,
        #[source]
        source: ReadError,
    },
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("cannot write {}: {what}: {source}", path.display())]
    Write {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: mcap::McapError,
    },
    #[error("cannot move the recovered MCAP {} to {}: {reason}", from.display(), to.display())]
    Rename {
        from: PathBuf,
        to: PathBuf,
        reason: String,
    },
}

/// What a recovery kept and dropped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecoverStats {
    pub messages: u64,
    pub channels: u64,
    pub schemas: u64,
    pub attachments: u64,
    pub metadata: u64,
    pub input_bytes: u64,
    /// Where the readable prefix ends (the offset of the torn record), when the input was cut.
    pub cut_at: Option<u64>,
    /// Bytes after `cut_at` that were not recovered (0 for a complete input).
    pub dropped_bytes: u64,
    /// The input already had its summary and footer.
    pub was_complete: bool,
}

fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Recover `input` into `output` (replaced on success only).
pub fn recover(input: &Path, output: &Path) -> Result<RecoverStats, RecoverError> {
    if same_file(input, output) {
        return Err(RecoverError::SameFile {
            path: input.to_path_buf(),
        });
    }
    let tmp = crate::log2mcap::temp_path(output);
    let r = recover_to(input, &tmp).and_then(|stats| {
        std::fs::rename(&tmp, output).map_err(|e| RecoverError::Rename {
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

fn recover_to(input: &Path, output: &Path) -> Result<RecoverStats, RecoverError> {
    let mut reader = McapReader::open(input)?;
    let mut stats = RecoverStats {
        input_bytes: std::fs::metadata(input).map_or(0, |m| m.len()),
        ..RecoverStats::default()
    };
    // The header first: without it the input is not an MCAP file.
    let (profile, library) = match reader.next_item() {
        Ok(Some(Item::Header { profile, library })) => (profile, library),
        Ok(_) => {
            return Err(RecoverError::NotMcap {
                path: input.to_path_buf(),
                reason: "no header record after the magic".into(),
            })
        }
        Err(ReadError::BadMagic { .. }) => {
            return Err(RecoverError::NotMcap {
                path: input.to_path_buf(),
                reason: "its first 8 bytes are not the MCAP magic".into(),
            })
        }
        Err(ReadError::Truncated { .. }) => {
            return Err(RecoverError::NotMcap {
                path: input.to_path_buf(),
                reason: format!(
                    "{} bytes, too short for the magic and a header record",
                    stats.input_bytes
                ),
            })
        }
        Err(e) => return Err(e.into()),
    };
    let werr = |what| {
        move |source| RecoverError::Write {
            path: output.to_path_buf(),
            what,
            source,
        }
    };
    let opts = WriterOptions::default();
    let file = std::fs::File::create(output).map_err(|e| werr("create")(mcap::McapError::Io(e)))?;
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .library(library)
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(opts.zstd_level)
        .chunk_size(Some(opts.chunk_size))
        .create(std::io::BufWriter::new(file))
        .map_err(werr("header"))?;
    loop {
        let item = match reader.next_item() {
            Ok(Some(i)) => i,
            Ok(None) => {
                stats.was_complete = true;
                break;
            }
            Err(e) if e.is_truncation() => {
                let at = e.offset().unwrap_or(stats.input_bytes);
                stats.cut_at = Some(at);
                stats.dropped_bytes = stats.input_bytes.saturating_sub(at);
                break;
            }
            Err(e) => {
                return Err(RecoverError::Damaged {
                    path: input.to_path_buf(),
                    source: e,
                })
            }
        };
        match item {
            Item::Header { .. } => {}
            Item::Schema(s) => {
                w.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)
                    .map_err(werr("schema"))?;
                stats.schemas += 1;
            }
            Item::Channel(c) => {
                w.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )
                .map_err(werr("channel"))?;
                stats.channels += 1;
            }
            Item::Message(m) => {
                let header = mcap::records::MessageHeader {
                    channel_id: m.channel.id,
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                };
                w.write_to_known_channel(&header, &m.data)
                    .map_err(werr("message"))?;
                stats.messages += 1;
            }
            Item::Attachment {
                name,
                media_type,
                log_time,
                create_time,
                data,
            } => {
                w.attach(&mcap::Attachment {
                    log_time,
                    create_time,
                    name,
                    media_type,
                    data: Cow::Owned(data),
                })
                .map_err(werr("attachment"))?;
                stats.attachments += 1;
            }
            Item::Metadata { name, metadata } => {
                w.write_metadata(&mcap::records::Metadata { name, metadata })
                    .map_err(werr("metadata"))?;
                stats.metadata += 1;
            }
        }
    }
    w.finish().map_err(werr("summary"))?;
    let mut inner = w.into_inner();
    std::io::Write::flush(&mut inner).map_err(|e| werr("flush")(mcap::McapError::Io(e)))?;
    inner
        .get_ref()
        .sync_all()
        .map_err(|e| werr("sync")(mcap::McapError::Io(e)))?;
    Ok(stats)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::reader::Contents;
    use crate::schema::Catalog;
    use crate::session::Session;
    use crate::writer::FileWriter;
    use std::sync::Arc;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("recover-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Two chunks of 50 messages (unknown type, so raw only), the second cut short.
    fn cut_log(d: &Path) -> (PathBuf, Contents) {
        let full = d.join("full.mcap");
        let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
        let opts = WriterOptions {
            chunk_size: 4000,
            ..WriterOptions::default()
        };
        let (mut w, _) =
            FileWriter::create(&full, catalog, &Session::new(5, "test"), &opts).unwrap();
        for i in 0..100u64 {
            let mut data = b"\x01\x02\x03\x04\x05\x06\x07\x08".to_vec();
            data.extend((0..60).map(|k| (i * 7 + k) as u8));
            w.write("OTHER", &data, 1_000 + i, None).unwrap();
        }
        w.finish().unwrap();
        let index = crate::reader::read_summary(&full).unwrap();
        assert!(index.chunks.len() >= 2, "{:?}", index.chunks);
        let (at, len) = index.chunks[1];
        let bytes = std::fs::read(&full).unwrap();
        let cut = d.join("cut.mcap");
        std::fs::write(&cut, &bytes[..(at + len / 2) as usize]).unwrap();
        (cut, Contents::read(&full).unwrap())
    }

    #[test]
    fn a_cut_log_becomes_complete_with_every_intact_message() {
        let d = dir("cut");
        let (cut, full) = cut_log(&d);
        let prefix = Contents::read(&cut).unwrap();
        let cut_at = prefix.error.as_ref().unwrap().offset().unwrap();
        let out = d.join("out.mcap");
        let s = recover(&cut, &out).unwrap();
        assert_eq!(s.messages, prefix.messages.len() as u64);
        assert!(s.messages > 0 && s.messages < 100, "{s:?}");
        assert_eq!(s.cut_at, Some(cut_at));
        assert_eq!(
            s.dropped_bytes,
            std::fs::metadata(&cut).unwrap().len() - cut_at
        );
        let back = Contents::read(&out).unwrap();
        assert!(back.error.is_none(), "{:?}", back.error);
        assert_eq!(back.schemas, full.schemas);
        assert_eq!(back.channels, full.channels);
        assert_eq!(back.metadata, full.metadata);
        for (a, b) in back.messages.iter().zip(&full.messages) {
            assert_eq!(
                (a.sequence, a.log_time, a.publish_time, &a.data),
                (b.sequence, b.log_time, b.publish_time, &b.data)
            );
        }
        // Its summary is readable: it has a chunk index.
        assert!(!crate::reader::read_summary(&out).unwrap().chunks.is_empty());
        // A complete input is copied whole.
        let again = d.join("again.mcap");
        let s = recover(&out, &again).unwrap();
        assert!(s.was_complete && s.cut_at.is_none() && s.dropped_bytes == 0);
        assert_eq!(s.messages, back.messages.len() as u64);
    }

    #[test]
    fn refuses_its_own_input_and_what_is_not_mcap() {
        let d = dir("refuse");
        let (cut, _) = cut_log(&d);
        let before = std::fs::read(&cut).unwrap();
        let e = recover(&cut, &d.join("./cut.mcap")).unwrap_err();
        assert!(matches!(e, RecoverError::SameFile { .. }), "{e}");
        assert_eq!(std::fs::read(&cut).unwrap(), before);
        let text = d.join("a.txt");
        std::fs::write(&text, "hello, not a log\n").unwrap();
        let e = recover(&text, &d.join("a.mcap")).unwrap_err();
        assert!(matches!(e, RecoverError::NotMcap { .. }), "{e}");
        assert!(!d.join("a.mcap").exists());
        let short = d.join("short.mcap");
        std::fs::write(&short, &before[..12]).unwrap();
        let e = recover(&short, &d.join("b.mcap")).unwrap_err();
        assert!(e.to_string().contains("12 bytes, too short"), "{e}");
        // Damage inside the prefix (a flipped byte in the first chunk) is not a cut.
        let index_at = crate::reader::read_summary(d.join("full.mcap"))
            .unwrap()
            .chunks[0];
        let mut bad = before.clone();
        bad[(index_at.0 + index_at.1 / 2) as usize] ^= 0xff;
        let damaged = d.join("damaged.mcap");
        std::fs::write(&damaged, &bad).unwrap();
        let e = recover(&damaged, &d.join("c.mcap")).unwrap_err();
        assert!(matches!(e, RecoverError::Damaged { .. }), "{e}");
        assert!(!d.join("c.mcap").exists());
        assert_eq!(
            std::fs::read_dir(&d)
                .unwrap()
                .filter(|e| e
                    .as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with('.'))
                .count(),
            0
        );
    }
}
