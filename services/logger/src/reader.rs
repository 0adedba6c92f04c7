//! A streaming MCAP reader that knows where it is: every error names the byte offset of the
//! record (and, inside a chunk, the offset within the decompressed chunk) where reading stopped.
//! CRCs are checked (chunks, attachments, data section, summary section). A file cut short (a
//! killed logger) yields everything before the cut, then [`ReadError::Truncated`].

use mcap::records::{op, Record};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Largest decompressed chunk accepted (a lying size field must not make us allocate more).
pub const MAX_CHUNK: u64 = 1 << 31;

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not an MCAP file (bad magic at offset {offset})", path.display())]
    BadMagic { path: PathBuf, offset: u64 },
    #[error(
        "{}: truncated at offset {offset}: {what} needs {needed} bytes, {available} left in the file",
        path.display()
    )]
    Truncated {
        path: PathBuf,
        offset: u64,
        what: String,
        needed: u64,
        available: u64,
    },
    #[error("{}: corrupt {what} at offset {offset}{}: {reason}", path.display(), inner.map_or(String::new(), |i| format!(" (byte {i} of the decompressed chunk)")))]
    Corrupt {
        path: PathBuf,
        offset: u64,
        inner: Option<u64>,
        what: String,
        reason: String,
    },
    #[error("{}: CRC mismatch in {what} at offset {offset}: stored {stored:#010x}, computed {computed:#010x}", path.display())]
    Crc {
        path: PathBuf,
        offset: u64,
        what: &'static str,
        stored: u32,
        computed: u32,
    },
}

impl ReadError {
    /// The file offset the error names, if any.
    pub fn offset(&self) -> Option<u64> {
        match self {
            ReadError::Io { .. } => None,
            ReadError::BadMagic { offset, .. }
            | ReadError::Truncated { offset, .. }
            | ReadError::Corrupt { offset, .. }
            | ReadError::Crc { offset, .. } => Some(*offset),
        }
    }

    pub fn is_truncation(&self) -> bool {
        matches!(self, ReadError::Truncated { .. })
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaInfo {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

#[derive(Debug, Clone)]
pub struct MessageItem {
    pub channel: Arc<ChannelInfo>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
    /// Offset of the record (or of its chunk) in the file.
    pub offset: u64,
}

#[derive(Debug, Clone)]
pub enum Item {
    Header {
        profile: String,
        library: String,
    },
    Schema(Arc<SchemaInfo>),
    Channel(Arc<ChannelInfo>),
    Message(MessageItem),
    Attachment {
        name: String,
        media_type: String,
        log_time: u64,
        create_time: u64,
        data: Vec<u8>,
    },
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
}

/// Reads one MCAP file front to back.
pub struct McapReader<R: Read> {
    path: PathBuf,
    input: R,
    len: u64,
    pos: u64,
    started: bool,
    done: bool,
    in_summary: bool,
    data_crc: crc32fast::Hasher,
    summary_crc: crc32fast::Hasher,
    schemas: HashMap<u16, Arc<SchemaInfo>>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    pending: VecDeque<Item>,
    /// `--skip-damaged`: the file's chunk index; damaged chunks are stepped over.
    skip: Option<SummaryIndex>,
    damaged: Vec<ReadError>,
}

/// What the summary section says about the data section: where each chunk is (its record,
/// opcode and length included), every schema and channel, and where the data section ends.
#[derive(Debug, Clone, Default)]
pub struct SummaryIndex {
    /// (offset, length) of each chunk record, in file order.
    pub chunks: Vec<(u64, u64)>,
    pub schemas: Vec<Arc<SchemaInfo>>,
    pub channels: Vec<Arc<ChannelInfo>>,
    /// Offset of the data end record.
    pub data_end: u64,
}

/// Length of a footer record (opcode, length, three fields) plus the closing magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 8 + 8 + 4 + 8;

/// Read the summary section of a complete file: its chunk index, schemas and channels (CRC
/// checked). Fails when the file has no intact footer or summary (e.g. it was cut short).
pub fn read_summary(path: impl AsRef<Path>) -> Result<SummaryIndex, ReadError> {
    use std::io::{Seek, SeekFrom};
    let path = path.as_ref();
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let corrupt = |offset, what: &str, reason: String| ReadError::Corrupt {
        path: path.to_path_buf(),
        offset,
        inner: None,
        what: what.to_string(),
        reason,
    };
    if len < 8 + FOOTER_AND_MAGIC {
        return Err(ReadError::Truncated {
            path: path.to_path_buf(),
            offset: 0,
            what: "summary (footer)".into(),
            needed: 8 + FOOTER_AND_MAGIC,
            available: len,
        });
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    let mut tail = vec![0u8; FOOTER_AND_MAGIC as usize];
    f.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    f.read_exact(&mut tail).map_err(io)?;
    if &tail[29..] != MAGIC || tail[0] != op::FOOTER {
        return Err(corrupt(
            footer_at,
            "footer",
            "no footer and closing magic at the end of the file (cut short?)".into(),
        ));
    }
    let u64_at = |b: &[u8], i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i..i + 8]);
        u64::from_le_bytes(a)
    };
    let summary_start = u64_at(&tail, 9);
    let mut crcb = [0u8; 4];
    crcb.copy_from_slice(&tail[25..29]);
    let stored = u32::from_le_bytes(crcb);
    if summary_start == 0 || summary_start > footer_at {
        return Err(corrupt(
            footer_at,
            "footer",
            format!("summary start {summary_start} is not in the file"),
        ));
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    f.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    f.read_exact(&mut summary).map_err(io)?;
    if stored != 0 {
        let mut h = crc32fast::Hasher::new();
        h.update(&summary);
        h.update(&tail[..25]);
        let computed = h.finalize();
        if computed != stored {
            return Err(ReadError::Crc {
                path: path.to_path_buf(),
                offset: footer_at,
                what: "summary section",
                stored,
                computed,
            });
        }
    }
    let mut out = SummaryIndex {
        // The data end record (opcode, length, CRC) sits just before the summary.
        data_end: summary_start.saturating_sub(1 + 8 + 4),
        ..SummaryIndex::default()
    };
    let mut p = 0usize;
    while p + 9 <= summary.len() {
        let opc = summary[p];
        let l = u64_at(&summary, p + 1) as usize;
        let body = summary.get(p + 9..p + 9 + l).ok_or_else(|| {
            corrupt(
                summary_start + p as u64,
                opcode_name(opc),
                "runs past the summary".into(),
            )
        })?;
        let rec = mcap::parse_record(opc, body)
            .map_err(|e| corrupt(summary_start + p as u64, opcode_name(opc), e.to_string()))?;
        match rec {
            Record::ChunkIndex(c) => out.chunks.push((c.chunk_start_offset, c.chunk_length)),
            Record::Schema { header, data } => out.schemas.push(Arc::new(SchemaInfo {
                id: header.id,
                name: header.name,
                encoding: header.encoding,
                data: data.into_owned(),
            })),
            Record::Channel(c) => out.channels.push(Arc::new(ChannelInfo {
                id: c.id,
                schema_id: c.schema_id,
                topic: c.topic,
                message_encoding: c.message_encoding,
                metadata: c.metadata,
            })),
            _ => {}
        }
        p += 9 + l;
    }
    out.chunks.sort_unstable();
    Ok(out)
}

impl<R: Read> std::fmt::Debug for McapReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "McapReader({} @ {})", self.path.display(), self.pos)
    }
}

impl McapReader<BufReader<File>> {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref();
        let io = |source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        };
        let f = File::open(path).map_err(io)?;
        let len = f.metadata().map_err(io)?.len();
        Ok(McapReader::new(
            path.to_path_buf(),
            BufReader::with_capacity(1 << 20, f),
            len,
        ))
    }
}

impl<R: Read> McapReader<R> {
    /// `len`: the number of bytes `input` holds (checked against record lengths before
    /// allocating).
    pub fn new(path: PathBuf, input: R, len: u64) -> Self {
        McapReader {
            path,
            input,
            len,
            pos: 0,
            started: false,
            done: false,
            in_summary: false,
            data_crc: crc32fast::Hasher::new(),
            summary_crc: crc32fast::Hasher::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
            skip: None,
            damaged: Vec::new(),
        }
    }

    /// Step over damaged chunks (CRC, decompression or record errors, a wrong length or opcode
    /// where the index puts a chunk) using the file's chunk index, instead of stopping at the
    /// first: the schemas and channels come from the summary, so the chunks after a damaged one
    /// still resolve. A damaged record between chunks (a message index) is stepped over too.
    /// Each skip is kept in [`McapReader::damaged`].
    pub fn skip_damaged(mut self, index: SummaryIndex) -> Self {
        for s in &index.schemas {
            self.schemas.insert(s.id, s.clone());
            self.pending.push_back(Item::Schema(s.clone()));
        }
        for c in &index.channels {
            self.channels.insert(c.id, c.clone());
            self.pending.push_back(Item::Channel(c.clone()));
        }
        self.skip = Some(index);
        self
    }

    /// The errors stepped over in skip mode, in file order.
    pub fn damaged(&self) -> &[ReadError] {
        &self.damaged
    }

    /// Chunks (by the index) that were stepped over.
    pub fn damaged_chunks(&self) -> usize {
        let Some(ix) = &self.skip else { return 0 };
        self.damaged
            .iter()
            .filter(|e| {
                e.offset()
                    .is_some_and(|o| ix.chunks.binary_search_by_key(&o, |c| c.0).is_ok())
            })
            .count()
    }

    /// Skip mode: consume bytes up to `to` (forward only), hashing them as the data section.
    fn discard_to(&mut self, to: u64, offset: u64) -> Result<(), ReadError> {
        if to > self.pos {
            self.read_exact(to - self.pos, offset, "damaged record")?;
        }
        Ok(())
    }

    /// Bytes consumed so far.
    pub fn position(&self) -> u64 {
        self.pos
    }

    pub fn channel(&self, id: u16) -> Option<&Arc<ChannelInfo>> {
        self.channels.get(&id)
    }

    pub fn schema(&self, id: u16) -> Option<&Arc<SchemaInfo>> {
        self.schemas.get(&id)
    }

    fn truncated(&self, offset: u64, what: &str, needed: u64) -> ReadError {
        ReadError::Truncated {
            path: self.path.clone(),
            offset,
            what: what.to_string(),
            needed,
            available: self.len.saturating_sub(self.pos),
        }
    }

    fn corrupt(&self, offset: u64, inner: Option<u64>, what: &str, reason: String) -> ReadError {
        ReadError::Corrupt {
            path: self.path.clone(),
            offset,
            inner,
            what: what.to_string(),
            reason,
        }
    }

    fn read_exact(&mut self, n: u64, offset: u64, what: &str) -> Result<Vec<u8>, ReadError> {
        if n > self.len.saturating_sub(self.pos) {
            return Err(self.truncated(offset, what, n));
        }
        let mut buf = vec![0u8; n as usize];
        match self.input.read_exact(&mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                return Err(self.truncated(offset, what, n));
            }
            Err(source) => {
                return Err(ReadError::Io {
                    path: self.path.clone(),
                    source,
                })
            }
        }
        self.pos += n;
        if !self.in_summary {
            self.data_crc.update(&buf);
        } else {
            self.summary_crc.update(&buf);
        }
        Ok(buf)
    }

    /// The next schema, channel, message, attachment or metadata record; `Ok(None)` after a
    /// complete file's footer and closing magic.
    pub fn next_item(&mut self) -> Result<Option<Item>, ReadError> {
        loop {
            if let Some(i) = self.pending.pop_front() {
                return Ok(Some(i));
            }
            if self.done {
                return Ok(None);
            }
            if !self.started {
                let m = self.read_exact(8, 0, "leading magic")?;
                if m != MAGIC {
                    return Err(ReadError::BadMagic {
                        path: self.path.clone(),
                        offset: 0,
                    });
                }
                self.started = true;
                continue;
            }
            let offset = self.pos;
            if offset == self.len {
                return Err(self.truncated(offset, "next record (no footer)", 9));
            }
            // Data section CRC covers everything before the DataEnd record: peek the opcode
            // before hashing it.
            let mut head = [0u8; 9];
            if self.len - self.pos < 9 {
                return Err(self.truncated(offset, "record header", 9));
            }
            self.input
                .read_exact(&mut head)
                .map_err(|source| ReadError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            self.pos += 9;
            let opcode = head[0];
            let mut lenb = [0u8; 8];
            lenb.copy_from_slice(&head[1..]);
            let len = u64::from_le_bytes(lenb);
            if opcode == op::DATA_END {
                self.in_summary = true;
            } else if opcode == op::FOOTER {
                // check_footer hashes the footer's own bytes.
            } else if !self.in_summary {
                self.data_crc.update(&head);
            } else {
                self.summary_crc.update(&head);
            }
            let what = opcode_name(opcode);
            if opcode == op::DATA_END {
                // Its body is not part of either CRC.
                let body = self.read_exact_nocrc(len, offset, what)?;
                self.check_data_end(&body, offset)?;
                continue;
            }
            if opcode == op::FOOTER {
                let body = self.read_exact_nocrc(len, offset, what)?;
                self.check_footer(&body, offset)?;
                let m = self.read_exact_nocrc(8, self.pos, "closing magic")?;
                if m != MAGIC {
                    return Err(ReadError::BadMagic {
                        path: self.path.clone(),
                        offset: self.pos - 8,
                    });
                }
                self.done = true;
                continue;
            }
            if let Some(ix) = &self.skip {
                let indexed = ix
                    .chunks
                    .binary_search_by_key(&offset, |c| c.0)
                    .ok()
                    .map(|i| ix.chunks[i].1);
                let next_start = ix
                    .chunks
                    .iter()
                    .map(|c| c.0)
                    .find(|s| *s > offset)
                    .unwrap_or(ix.data_end);
                if let Some(chunk_len) = indexed {
                    if opcode != op::CHUNK || len.checked_add(9) != Some(chunk_len) {
                        let e = self.corrupt(
                            offset,
                            None,
                            "chunk",
                            format!(
                                "opcode {opcode:#04x} and length {len} where the chunk index has a {chunk_len}-byte chunk"
                            ),
                        );
                        self.damaged.push(e);
                        self.discard_to(offset + chunk_len, offset)?;
                        continue;
                    }
                }
                if offset < ix.data_end && len <= next_start.saturating_sub(offset + 9) {
                    let body = self.read_exact(len, offset, what)?;
                    let before = self.pending.len();
                    if let Err(e) = self.record(opcode, &body, offset, None) {
                        self.pending.truncate(before);
                        self.damaged.push(e);
                        self.discard_to(next_start, offset)?;
                    }
                    continue;
                }
                if offset < ix.data_end {
                    // A length that runs into the next chunk: the record is damaged.
                    let e = self.corrupt(
                        offset,
                        None,
                        what,
                        format!("length {len} runs past the next chunk at offset {next_start}"),
                    );
                    self.damaged.push(e);
                    self.discard_to(next_start, offset)?;
                    continue;
                }
            }
            if len == u64::MAX && opcode == op::CHUNK {
                // The writer patches a chunk's length when it closes the chunk.
                return Err(self.truncated(offset, "chunk still open when the file was cut", len));
            }
            let body = self.read_exact(len, offset, what)?;
            self.record(opcode, &body, offset, None)?;
        }
    }

    fn read_exact_nocrc(&mut self, n: u64, offset: u64, what: &str) -> Result<Vec<u8>, ReadError> {
        let before = self.in_summary;
        // Temporarily route the bytes to a throwaway hasher.
        let saved = std::mem::replace(&mut self.summary_crc, crc32fast::Hasher::new());
        self.in_summary = true;
        let r = self.read_exact(n, offset, what);
        self.in_summary = before;
        self.summary_crc = saved;
        r
    }

    fn check_data_end(&mut self, body: &[u8], offset: u64) -> Result<(), ReadError> {
        let stored = match body.get(..4).and_then(|b| <[u8; 4]>::try_from(b).ok()) {
            Some(b) => u32::from_le_bytes(b),
            None => {
                return Err(self.corrupt(offset, None, "data end", "shorter than 4 bytes".into()))
            }
        };
        let computed = std::mem::replace(&mut self.data_crc, crc32fast::Hasher::new()).finalize();
        // After a skipped damaged chunk the data section cannot match its CRC: the damage is
        // already reported.
        if stored != 0 && stored != computed && self.damaged.is_empty() {
            return Err(ReadError::Crc {
                path: self.path.clone(),
                offset,
                what: "data section",
                stored,
                computed,
            });
        }
        Ok(())
    }

    fn check_footer(&mut self, body: &[u8], offset: u64) -> Result<(), ReadError> {
        if body.len() < 20 {
            return Err(self.corrupt(offset, None, "footer", "shorter than 20 bytes".into()));
        }
        let mut h = std::mem::replace(&mut self.summary_crc, crc32fast::Hasher::new());
        let mut b = [0u8; 4];
        b.copy_from_slice(&body[16..20]);
        let stored = u32::from_le_bytes(b);
        let mut sb = [0u8; 8];
        sb.copy_from_slice(&body[..8]);
        let summary_start = u64::from_le_bytes(sb);
        if summary_start != 0 && stored != 0 {
            // The summary CRC runs from summary_start through the footer's first two fields.
            h.update(&[op::FOOTER]);
            h.update(&(body.len() as u64).to_le_bytes());
            h.update(&body[..16]);
            let computed = h.finalize();
            if computed != stored {
                return Err(ReadError::Crc {
                    path: self.path.clone(),
                    offset,
                    what: "summary section",
                    stored,
                    computed,
                });
            }
        }
        Ok(())
    }

    fn record(
        &mut self,
        opcode: u8,
        body: &[u8],
        offset: u64,
        inner: Option<u64>,
    ) -> Result<(), ReadError> {
        let what = opcode_name(opcode);
        if opcode == op::ATTACHMENT && body.len() >= 4 {
            let (rest, crc) = body.split_at(body.len() - 4);
            let mut b = [0u8; 4];
            b.copy_from_slice(crc);
            let stored = u32::from_le_bytes(b);
            let computed = crc32fast::hash(rest);
            if stored != 0 && stored != computed {
                return Err(ReadError::Crc {
                    path: self.path.clone(),
                    offset,
                    what: "attachment",
                    stored,
                    computed,
                });
            }
        }
        let rec = mcap::parse_record(opcode, body)
            .map_err(|e| self.corrupt(offset, inner, what, e.to_string()))?;
        if self.in_summary {
            // Summary records repeat what the data section held; their parse was the check.
            return Ok(());
        }
        match rec {
            Record::Header(h) => self.pending.push_back(Item::Header {
                profile: h.profile,
                library: h.library,
            }),
            Record::Schema { header, data } => {
                let s = Arc::new(SchemaInfo {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: data.into_owned(),
                });
                if self.schemas.get(&s.id).is_some_and(|old| old != &s) {
                    return Err(self.corrupt(
                        offset,
                        inner,
                        what,
                        format!("schema id {} redefined differently", s.id),
                    ));
                }
                if self.schemas.insert(s.id, s.clone()).is_none() {
                    self.pending.push_back(Item::Schema(s));
                }
            }
            Record::Channel(c) => {
                if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
                    return Err(self.corrupt(
                        offset,
                        inner,
                        what,
                        format!("channel {} uses unknown schema id {}", c.id, c.schema_id),
                    ));
                }
                let c = Arc::new(ChannelInfo {
                    id: c.id,
                    schema_id: c.schema_id,
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                });
                if self.channels.insert(c.id, c.clone()).is_none() {
                    self.pending.push_back(Item::Channel(c));
                }
            }
            Record::Message { header, data } => {
                let Some(ch) = self.channels.get(&header.channel_id).cloned() else {
                    return Err(self.corrupt(
                        offset,
                        inner,
                        what,
                        format!("message on unknown channel id {}", header.channel_id),
                    ));
                };
                self.pending.push_back(Item::Message(MessageItem {
                    channel: ch,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                    offset,
                }));
            }
            Record::Chunk { header, data } => {
                if inner.is_some() {
                    return Err(self.corrupt(offset, inner, what, "chunk inside a chunk".into()));
                }
                if header.uncompressed_size > MAX_CHUNK {
                    return Err(self.corrupt(
                        offset,
                        None,
                        what,
                        format!(
                            "uncompressed size {} exceeds {MAX_CHUNK}",
                            header.uncompressed_size
                        ),
                    ));
                }
                let raw: Vec<u8> = match header.compression.as_str() {
                    "" => data.into_owned(),
                    "zstd" => zstd::bulk::decompress(&data, header.uncompressed_size as usize)
                        .map_err(|e| self.corrupt(offset, None, what, format!("zstd: {e}")))?,
                    other => {
                        return Err(self.corrupt(
                            offset,
                            None,
                            what,
                            format!("unsupported compression '{other}'"),
                        ))
                    }
                };
                if raw.len() as u64 != header.uncompressed_size {
                    return Err(self.corrupt(
                        offset,
                        None,
                        what,
                        format!(
                            "decompressed to {} bytes, header says {}",
                            raw.len(),
                            header.uncompressed_size
                        ),
                    ));
                }
                let computed = crc32fast::hash(&raw);
                if header.uncompressed_crc != 0 && computed != header.uncompressed_crc {
                    return Err(ReadError::Crc {
                        path: self.path.clone(),
                        offset,
                        what: "chunk",
                        stored: header.uncompressed_crc,
                        computed,
                    });
                }
                let mut p = 0usize;
                while p < raw.len() {
                    if raw.len() - p < 9 {
                        return Err(self.corrupt(
                            offset,
                            Some(p as u64),
                            "chunk record header",
                            "fewer than 9 bytes left in the chunk".into(),
                        ));
                    }
                    let opc = raw[p];
                    let mut lb = [0u8; 8];
                    lb.copy_from_slice(&raw[p + 1..p + 9]);
                    let l = u64::from_le_bytes(lb);
                    let start = p + 9;
                    if l > (raw.len() - start) as u64 {
                        return Err(self.corrupt(
                            offset,
                            Some(p as u64),
                            opcode_name(opc),
                            format!("length {l} exceeds the {} bytes left", raw.len() - start),
                        ));
                    }
                    let end = start + l as usize;
                    self.record(opc, &raw[start..end], offset, Some(p as u64))?;
                    p = end;
                }
            }
            Record::Attachment { header, data, .. } => self.pending.push_back(Item::Attachment {
                name: header.name,
                media_type: header.media_type,
                log_time: header.log_time,
                create_time: header.create_time,
                data: data.into_owned(),
            }),
            Record::Metadata(m) => self.pending.push_back(Item::Metadata {
                name: m.name,
                metadata: m.metadata,
            }),
            _ => {}
        }
        Ok(())
    }
}

fn opcode_name(op: u8) -> &'static str {
    match op {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "record",
    }
}

/// Everything in a file, read into memory (tests, `replay info`, small logs).
#[derive(Debug, Default)]
pub struct Contents {
    pub profile: String,
    pub library: String,
    pub schemas: Vec<Arc<SchemaInfo>>,
    pub channels: Vec<Arc<ChannelInfo>>,
    pub messages: Vec<MessageItem>,
    pub attachments: Vec<(String, String, Vec<u8>)>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Why reading stopped before a footer (a truncated or corrupt file), if it did.
    pub error: Option<ReadError>,
}

impl Contents {
    /// Read all of `path`; a read error ends the contents and is kept in `error`, except that
    /// the file cannot be opened at all (returned as `Err`).
    pub fn read(path: impl AsRef<Path>) -> Result<Contents, ReadError> {
        let mut r = McapReader::open(path)?;
        let mut c = Contents::default();
        loop {
            match r.next_item() {
                Ok(None) => break,
                Ok(Some(i)) => c.push(i),
                Err(e) => {
                    c.error = Some(e);
                    break;
                }
            }
        }
        Ok(c)
    }

    fn push(&mut self, i: Item) {
        match i {
            Item::Header { profile, library } => {
                self.profile = profile;
                self.library = library;
            }
            Item::Schema(s) => self.schemas.push(s),
            Item::Channel(c) => self.channels.push(c),
            Item::Message(m) => self.messages.push(m),
            Item::Attachment {
                name,
                media_type,
                data,
                ..
            } => self.attachments.push((name, media_type, data)),
            Item::Metadata { name, metadata } => self.metadata.push((name, metadata)),
        }
    }
}
