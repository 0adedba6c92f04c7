//! One MCAP file in the apprentice layout (see the crate README): raw LCM payloads on `lcm`
//! channels with one `lcm` schema per type, JSON copies of the product's own messages, session
//! metadata and attachments.

use crate::foxglove::{Converter, FoxgloveOptions, FoxgloveSchema, SceneView, META_FOXGLOVE_FROM};
use crate::schema::{fingerprint_of, Catalog};
use crate::session::Session;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Topic suffix of the JSON copy of a channel: `KB_QUERY` -> `KB_QUERY/json`.
pub const JSON_TOPIC_SUFFIX: &str = "/json";
/// Name of the session metadata record.
pub const SESSION_METADATA: &str = "apprentice.session";
/// MCAP `profile` field of the header.
pub const PROFILE: &str = "apprentice-lcm";

/// Channel metadata keys.
pub const META_LCM_CHANNEL: &str = "lcm.channel";
pub const META_LCM_TYPE: &str = "lcm.type";
pub const META_LCM_FINGERPRINT: &str = "lcm.fingerprint";
pub const META_COPY_OF: &str = "apprentice.copy_of";

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create {}: {source}", path.display())]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("writing {} ({what}): {source}", path.display())]
    Mcap {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: mcap::McapError,
    },
    #[error("{} has failed earlier and accepts no more writes", path.display())]
    Broken { path: PathBuf },
}

impl WriteError {
    /// The device is full (ENOSPC) or over quota.
    pub fn is_disk_full(&self) -> bool {
        let io = match self {
            WriteError::Create { source, .. } => Some(source),
            WriteError::Mcap {
                source: mcap::McapError::Io(e),
                ..
            } => Some(e),
            _ => None,
        };
        io.is_some_and(|e| {
            matches!(
                e.kind(),
                std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
            ) || e.raw_os_error() == Some(28)
        })
    }
}

/// Counts the bytes that reach the file (its high-water mark), for rotation and statistics.
#[derive(Debug)]
pub struct Counted<W> {
    inner: W,
    pos: u64,
    high: Arc<AtomicU64>,
}

impl<W> Counted<W> {
    pub fn new(inner: W) -> Counted<W> {
        Counted {
            inner,
            pos: 0,
            high: Arc::new(AtomicU64::new(0)),
        }
    }
    pub fn counter(&self) -> Arc<AtomicU64> {
        self.high.clone()
    }
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.high.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counted<W> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(pos)?;
        Ok(self.pos)
    }
}

#[derive(Debug, Clone, Copy)]
struct ChannelIds {
    raw: u16,
    json: Option<u16>,
    utime_first: bool,
    known: bool,
}

/// Counters of one file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileStats {
    pub messages: u64,
    pub json_copies: u64,
    /// Messages whose fingerprint matched a type but whose JSON form could not be made (the
    /// raw message is still logged).
    pub json_errors: u64,
    pub unknown_type_messages: u64,
    pub payload_bytes: u64,
    /// Messages written on the Foxglove channels, and LCM messages that could not be converted.
    pub foxglove_messages: u64,
    pub foxglove_errors: u64,
}

/// Write options common to every file of a session.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Target uncompressed chunk size (a chunk also closes at every flush).
    pub chunk_size: u64,
    /// zstd level (0 = zstd's default, 3).
    pub zstd_level: u32,
    /// Also write the Foxglove channels (`crate::foxglove`), with the robot and scene of the
    /// session's attachments. Off by default here; `apprentice-logger` turns it on.
    pub foxglove: Option<FoxgloveOptions>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            chunk_size: 4 * 1024 * 1024,
            zstd_level: 0,
            foxglove: None,
        }
    }
}

/// The converter for a session: the robot from its `robot/*.toml` and `robot/*.urdf`
/// attachments, the scene from `scene/*.toml`. An attachment that does not load is a warning
/// (the raw log matters more than the drawing); the channels it would feed are left out.
pub fn foxglove_converter(session: &Session, opts: &FoxgloveOptions) -> Converter {
    let text = |prefix: &str, suffix: &str| {
        session
            .attachments
            .iter()
            .find(|a| a.name.starts_with(prefix) && a.name.ends_with(suffix))
            .map(|a| String::from_utf8_lossy(&a.data).into_owned())
    };
    let robot = match (text("robot/", ".toml"), text("robot/", ".urdf")) {
        (Some(t), Some(u)) => match apprentice_robot::Robot::from_strs(&t, &u) {
            Ok(r) => Some(r),
            Err(e) => {
                log::warn!("foxglove channels: the log's robot does not load ({e}); no transforms or plans");
                None
            }
        },
        _ => None,
    };
    let scene = match text("scene/", ".toml").map(|t| SceneView::from_toml(&t)) {
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            log::warn!("foxglove channels: the log's scene does not parse ({e}); objects drawn without their shapes");
            SceneView::default()
        }
        None => SceneView::default(),
    };
    Converter::new(opts.clone(), robot, scene)
}

/// An MCAP file being written.
pub struct LogWriter<W: Write + Seek> {
    path: PathBuf,
    mcap: Option<mcap::Writer<W>>,
    catalog: Arc<Catalog>,
    schemas: HashMap<u64, (u16, Option<u16>)>,
    channels: HashMap<(String, Option<u64>), ChannelIds>,
    sequences: HashMap<u16, u32>,
    stats: FileStats,
    foxglove: Option<Converter>,
    /// Foxglove schema ids by name, channel ids by topic.
    fox_schemas: HashMap<&'static str, u16>,
    fox_channels: HashMap<&'static str, u16>,
}

impl<W: Write + Seek> std::fmt::Debug for LogWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LogWriter({})", self.path.display())
    }
}

/// A log file on disk, its size observable while it is written.
pub type FileWriter = LogWriter<Counted<BufWriter<File>>>;

impl FileWriter {
    /// Create `path` and write the header, session metadata and attachments.
    pub fn create(
        path: &Path,
        catalog: Arc<Catalog>,
        session: &Session,
        opts: &WriterOptions,
    ) -> Result<(FileWriter, Arc<AtomicU64>), WriteError> {
        let file = File::create(path).map_err(|source| WriteError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let counted = Counted::new(BufWriter::with_capacity(1 << 20, file));
        let size = counted.counter();
        let w = LogWriter::new(counted, path, catalog, session, opts)?;
        Ok((w, size))
    }
}

impl<W: Write + Seek> LogWriter<W> {
    /// Start a log on any seekable sink (`path` names it in errors).
    pub fn new(
        sink: W,
        path: &Path,
        catalog: Arc<Catalog>,
        session: &Session,
        opts: &WriterOptions,
    ) -> Result<LogWriter<W>, WriteError> {
        let err = |what, source| WriteError::Mcap {
            path: path.to_path_buf(),
            what,
            source,
        };
        let mcap = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("apprentice-logger {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(opts.zstd_level)
            .chunk_size(Some(opts.chunk_size))
            .create(sink)
            .map_err(|e| err("header", e))?;
        let mut w = LogWriter {
            path: path.to_path_buf(),
            mcap: Some(mcap),
            catalog,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequences: HashMap::new(),
            stats: FileStats::default(),
            foxglove: opts
                .foxglove
                .as_ref()
                .map(|o| foxglove_converter(session, o)),
            fox_schemas: HashMap::new(),
            fox_channels: HashMap::new(),
        };
        w.write_session(session)?;
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn stats(&self) -> &FileStats {
        &self.stats
    }

    fn err(&self, what: &'static str) -> impl FnOnce(mcap::McapError) -> WriteError + '_ {
        move |source| WriteError::Mcap {
            path: self.path.clone(),
            what,
            source,
        }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<W>, WriteError> {
        match self.mcap.as_mut() {
            Some(w) => Ok(w),
            None => Err(WriteError::Broken {
                path: self.path.clone(),
            }),
        }
    }

    /// Run `f` on the MCAP writer; on failure the writer is dropped (never reused half-way).
    fn with<T>(
        &mut self,
        what: &'static str,
        f: impl FnOnce(&mut mcap::Writer<W>) -> mcap::McapResult<T>,
    ) -> Result<T, WriteError> {
        let w = self.writer()?;
        match f(w) {
            Ok(v) => Ok(v),
            Err(e) => {
                self.abandon();
                Err(self.err(what)(e))
            }
        }
    }

    /// Give up on this file after an error: what was flushed before stays readable.
    fn abandon(&mut self) {
        // An mcap::Writer whose sink failed is in its failed state: dropping it tries to finish,
        // gets an error and ignores it.
        self.mcap = None;
    }

    fn write_session(&mut self, session: &Session) -> Result<(), WriteError> {
        let metadata = mcap::records::Metadata {
            name: SESSION_METADATA.to_string(),
            metadata: session.metadata(),
        };
        self.with("session metadata", |w| w.write_metadata(&metadata))?;
        for a in &session.attachments {
            let att = mcap::Attachment {
                log_time: session.start_ns(),
                create_time: session.start_ns(),
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: std::borrow::Cow::Borrowed(&a.data),
            };
            self.with("attachment", |w| w.attach(&att))?;
        }
        Ok(())
    }

    fn channel_for(&mut self, channel: &str, payload: &[u8]) -> Result<ChannelIds, WriteError> {
        let fp = fingerprint_of(payload);
        let known = self.catalog.by_payload(payload).cloned();
        let key = (
            channel.to_string(),
            known.as_ref().map(|t| t.info.fingerprint),
        );
        if let Some(ids) = self.channels.get(&key) {
            return Ok(*ids);
        }
        let mut meta = BTreeMap::new();
        meta.insert(META_LCM_CHANNEL.to_string(), channel.to_string());
        let ids = match known {
            Some(t) => {
                let fp = t.info.fingerprint;
                let (schema, json_schema) = match self.schemas.get(&fp) {
                    Some(s) => *s,
                    None => {
                        let name = t.info.name;
                        let data = t.lcm_schema.clone();
                        let raw =
                            self.with("schema", |w| w.add_schema(name, "lcm", data.as_bytes()))?;
                        let json = match &t.json_schema {
                            Some(js) => {
                                let text = js.to_string();
                                Some(self.with("schema", |w| {
                                    w.add_schema(name, "jsonschema", text.as_bytes())
                                })?)
                            }
                            None => None,
                        };
                        self.schemas.insert(fp, (raw, json));
                        (raw, json)
                    }
                };
                meta.insert(META_LCM_TYPE.to_string(), t.info.name.to_string());
                meta.insert(META_LCM_FINGERPRINT.to_string(), format!("{fp:#018x}"));
                let raw = self.with("channel", |w| w.add_channel(schema, channel, "lcm", &meta))?;
                let json = match json_schema {
                    Some(js) => {
                        meta.insert(META_COPY_OF.to_string(), "lcm".to_string());
                        let topic = format!("{channel}{JSON_TOPIC_SUFFIX}");
                        Some(self.with("channel", |w| w.add_channel(js, &topic, "json", &meta))?)
                    }
                    None => None,
                };
                ChannelIds {
                    raw,
                    json,
                    utime_first: t.utime_first,
                    known: true,
                }
            }
            None => {
                let note = match fp {
                    Some(fp) => format!("{fp:#018x}"),
                    None => format!("none ({}-byte payload)", payload.len()),
                };
                meta.insert(META_LCM_FINGERPRINT.to_string(), note);
                let raw = self.with("channel", |w| w.add_channel(0, channel, "lcm", &meta))?;
                ChannelIds {
                    raw,
                    json: None,
                    utime_first: false,
                    known: false,
                }
            }
        };
        self.channels.insert(key, ids);
        Ok(ids)
    }

    fn next_sequence(&mut self, channel_id: u16) -> u32 {
        let s = self.sequences.entry(channel_id).or_insert(0);
        *s = s.wrapping_add(1);
        *s
    }

    /// Log one LCM message received at `log_time_ns`. `sequence`: the event number of an LCM
    /// event log (else a per-channel counter starting at 1).
    pub fn write(
        &mut self,
        channel: &str,
        payload: &[u8],
        log_time_ns: u64,
        sequence: Option<u32>,
    ) -> Result<(), WriteError> {
        let ids = self.channel_for(channel, payload)?;
        let publish_time = if ids.utime_first {
            match payload.get(8..16).and_then(|b| <[u8; 8]>::try_from(b).ok()) {
                Some(b) => u64::try_from(i64::from_be_bytes(b))
                    .ok()
                    .and_then(|us| us.checked_mul(1000))
                    .unwrap_or(log_time_ns),
                None => log_time_ns,
            }
        } else {
            log_time_ns
        };
        let seq = match sequence {
            Some(s) => s,
            None => self.next_sequence(ids.raw),
        };
        let header = mcap::records::MessageHeader {
            channel_id: ids.raw,
            sequence: seq,
            log_time: log_time_ns,
            publish_time,
        };
        self.with("message", |w| w.write_to_known_channel(&header, payload))?;
        self.stats.messages += 1;
        self.stats.payload_bytes += payload.len() as u64;
        if !ids.known {
            self.stats.unknown_type_messages += 1;
        }
        if let Some(json_id) = ids.json {
            let decoded = self
                .catalog
                .by_payload(payload)
                .map(|t| (t.info.decode_json)(payload));
            match decoded {
                Some(Ok(v)) => {
                    let text = v.to_string();
                    let header = mcap::records::MessageHeader {
                        channel_id: json_id,
                        sequence: seq,
                        log_time: log_time_ns,
                        publish_time,
                    };
                    self.with("message", |w| {
                        w.write_to_known_channel(&header, text.as_bytes())
                    })?;
                    self.stats.json_copies += 1;
                }
                _ => self.stats.json_errors += 1,
            }
        }
        let outputs = match self.foxglove.as_mut() {
            Some(c) => {
                let o = c.convert(channel, payload, log_time_ns);
                self.stats.foxglove_errors = c.errors();
                o
            }
            None => vec![],
        };
        for o in outputs {
            let id = self.fox_channel(o.topic, o.schema, &o.from)?;
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.next_sequence(id),
                log_time: log_time_ns,
                publish_time: log_time_ns,
            };
            self.with("message", |w| w.write_to_known_channel(&header, &o.data))?;
            self.stats.foxglove_messages += 1;
        }
        Ok(())
    }

    fn fox_channel(
        &mut self,
        topic: &'static str,
        schema: FoxgloveSchema,
        from: &str,
    ) -> Result<u16, WriteError> {
        if let Some(id) = self.fox_channels.get(topic) {
            return Ok(*id);
        }
        let sid = match self.fox_schemas.get(schema.name) {
            Some(id) => *id,
            None => {
                let id = self.with("schema", |w| {
                    w.add_schema(schema.name, "jsonschema", schema.data.as_bytes())
                })?;
                self.fox_schemas.insert(schema.name, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert(META_FOXGLOVE_FROM.to_string(), from.to_string());
        let id = self.with("channel", |w| w.add_channel(sid, topic, "json", &meta))?;
        self.fox_channels.insert(topic, id);
        Ok(id)
    }

    /// Write a metadata record besides the session's (e.g. copied from another log).
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata: metadata.clone(),
        };
        self.with("metadata", |w| w.write_metadata(&m))
    }

    /// The Foxglove converter, when the options asked for one.
    pub fn foxglove(&self) -> Option<&Converter> {
        self.foxglove.as_ref()
    }

    /// Close the current chunk and push it to the OS: after a crash, everything written so far
    /// is readable.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.with("flush", |w| w.flush())
    }

    /// Write the summary and footer. The writer accepts nothing afterwards.
    pub fn finish(mut self) -> Result<FileStats, WriteError> {
        self.with("summary", |w| w.finish().map(|_| ()))?;
        if let Some(w) = self.mcap.take() {
            // Push the buffered summary to the OS.
            w.into_inner()
                .flush()
                .map_err(|e| self.err("summary")(mcap::McapError::Io(e)))?;
        }
        Ok(self.stats.clone())
    }
}

impl<W: Write + Seek> Drop for LogWriter<W> {
    fn drop(&mut self) {
        // A writer dropped without finish() (panic unwinding, early return) still finishes the
        // file if it can; errors here have nobody to go to.
        if let Some(mut w) = self.mcap.take() {
            let _ = w.finish();
        }
    }
}
