//! Crash-safe store of demonstrations, KB entries and task models.
//!
//! One append-only log file, `DIR/kb.log`:
//!
//! ```text
//! header  : b"APKBLOG\0" | schema version u32 LE | reserved u32 LE (0)          16 bytes
//! record* : payload length u32 LE | CRC-32 (IEEE) of payload u32 LE | payload  (JSON of `Record`)
//! ```
//!
//! A write appends one record and calls `fsync` (`File::sync_data`) before it returns `Ok`: an
//! acknowledged write is on disk. On open the log is replayed; a record that does not read is a
//! damaged span up to the next intact record (found by trying every offset). An incomplete last
//! record with nothing after it is a torn tail (a crash during an append, never acknowledged): a
//! writable open keeps its bytes in a copy and cuts it. Any other damage is [`KbError::Corrupt`],
//! naming the offset and what follows; nothing is changed until [`repair`] (`apprentice kb repair`)
//! keeps a copy of the log and rewrites it with every intact record. [`Store::open_read_only`]
//! never writes. A writable store holds an exclusive `flock` on `DIR/kb.lock`.
//! [`Store::compact`] rewrites the live records to a new file and atomically renames it over the log.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::KbError;
use apprentice_contract::clearn::KbEntry;
use apprentice_contract::demo::Demonstration;
use apprentice_contract::SkillModel;

pub const MAGIC: &[u8; 8] = b"APKBLOG\0";
pub const SCHEMA_VERSION: u32 = 1;
const HEADER_LEN: u64 = 16;
/// Records larger than this are treated as corruption [64 MiB].
pub const MAX_RECORD: u32 = 64 << 20;

/// What is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Demo,
    Entry,
    Task,
}

impl Kind {
    pub fn parse(s: &str) -> Option<Kind> {
        match s {
            "demo" | "demos" => Some(Kind::Demo),
            "entry" | "entries" => Some(Kind::Entry),
            "task" | "tasks" => Some(Kind::Task),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Record {
    Put {
        seq: u64,
        kind: Kind,
        key: String,
        value: serde_json::Value,
    },
    Delete {
        seq: u64,
        kind: Kind,
        key: String,
    },
}

/// An interrupted append found at the end of the log: its last record is incomplete.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TornTail {
    pub offset: u64,
    pub len: u64,
    pub reason: String,
    /// Where the writable open kept the bytes it cut (`None` for a read-only open: nothing cut).
    pub copy: Option<PathBuf>,
}

/// A damaged span of the log: from a record that fails its checks to the next intact record (or to
/// the end of the file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    pub offset: u64,
    pub len: u64,
    pub reason: String,
}

/// What opening the log found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Recovery {
    pub records: u64,
    /// Bytes of torn tail cut (writable open) or left in place and ignored (read-only open).
    pub truncated_bytes: u64,
    pub torn_tail: Option<TornTail>,
}

/// What [`repair`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RepairReport {
    pub path: PathBuf,
    /// The log as it was before the repair (`None`: nothing needed repair, nothing was written).
    pub backup: Option<PathBuf>,
    pub records_kept: u64,
    pub damaged: Vec<Damage>,
    pub torn_tail: Option<TornTail>,
    pub bytes_before: u64,
    pub bytes_after: u64,
}

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320).
pub fn crc32(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc = TABLE[((crc ^ b as u32) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

pub struct Store {
    path: PathBuf,
    file: File,
    /// The exclusive lock on `DIR/kb.lock`, held as long as the store is open for writing
    /// (`None`: opened read-only).
    lock: Option<File>,
    len: u64,
    seq: u64,
    data: BTreeMap<(Kind, String), serde_json::Value>,
    recovery: Recovery,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store")
            .field("path", &self.path)
            .field("records", &self.data.len())
            .finish()
    }
}

fn io_err(path: &Path, op: &'static str, e: impl std::fmt::Display) -> KbError {
    KbError::Io {
        path: path.display().to_string(),
        op,
        message: e.to_string(),
    }
}

fn sync_dir(dir: &Path) -> Result<(), KbError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| io_err(dir, "fsync directory", e))
}

fn header() -> [u8; 16] {
    let mut h = [0u8; 16];
    h[..8].copy_from_slice(MAGIC);
    h[8..12].copy_from_slice(&SCHEMA_VERSION.to_le_bytes());
    h
}

/// The lock file beside the log. Not the log itself: [`Store::compact`] and [`repair`] replace the
/// log by a rename, which would leave a lock on the old inode.
pub const LOCK_FILE: &str = "kb.lock";

/// Takes the store's exclusive lock (`flock(LOCK_EX | LOCK_NB)` through `File::try_lock`) and writes
/// the holder's pid into the lock file; a held lock is [`KbError::Locked`] naming the holder.
fn lock_store(dir: &Path) -> Result<File, KbError> {
    let path = dir.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| io_err(&path, "open lock file", e))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            return Err(KbError::Locked {
                path: dir.join("kb.log").display().to_string(),
                lock: path.display().to_string(),
                holder: text.trim().parse().ok(),
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io_err(&path, "lock", e)),
    }
    file.set_len(0)
        .and_then(|_| file.seek(SeekFrom::Start(0)))
        .and_then(|_| writeln!(file, "{}", std::process::id()))
        .map_err(|e| io_err(&path, "write lock holder", e))?;
    Ok(file)
}

/// A file name beside `path` that does not exist yet: `NAME.SUFFIX-<unix seconds>[.<n>]`.
fn fresh_name(path: &Path, suffix: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let base = format!("{}.{suffix}-{secs}", path.display());
    let mut candidate = PathBuf::from(&base);
    let mut n = 1;
    while candidate.exists() {
        candidate = PathBuf::from(format!("{base}.{n}"));
        n += 1;
    }
    candidate
}

/// Writes `bytes` to a new file `target` and makes it durable (file and directory).
fn write_durable(target: &Path, bytes: &[u8]) -> Result<(), KbError> {
    let mut out = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(target)
        .map_err(|e| io_err(target, "create", e))?;
    out.write_all(bytes)
        .and_then(|_| out.sync_all())
        .map_err(|e| io_err(target, "write", e))?;
    sync_dir(target.parent().unwrap_or(Path::new(".")))
}

/// Checks the 16-byte header. A file shorter than the header that is a prefix of it is a store
/// whose creation was interrupted (`Ok(false)`: empty); anything else short or foreign is refused.
fn check_header(path: &Path, bytes: &[u8]) -> Result<bool, KbError> {
    if bytes.len() < HEADER_LEN as usize {
        if header().starts_with(bytes) {
            return Ok(false);
        }
        return Err(KbError::BadMagic {
            path: path.display().to_string(),
        });
    }
    if &bytes[..8] != MAGIC {
        return Err(KbError::BadMagic {
            path: path.display().to_string(),
        });
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != SCHEMA_VERSION {
        return Err(KbError::SchemaVersion {
            path: path.display().to_string(),
            found: version,
            supported: SCHEMA_VERSION,
        });
    }
    Ok(true)
}

/// The error for the first damaged span of a scan.
fn corrupt(path: &Path, scan: &Scan) -> Option<KbError> {
    let first = scan.damaged.first()?;
    let end = first.offset + first.len;
    let records_after = scan.records.iter().filter(|r| r.offset >= end).count() as u64;
    Some(KbError::Corrupt {
        path: path.display().to_string(),
        dir: path
            .parent()
            .map_or_else(|| ".".to_string(), |d| d.display().to_string()),
        offset: first.offset,
        reason: first.reason.clone(),
        next_valid: (records_after > 0).then_some(end),
        records_after,
        damaged_spans: scan.damaged.len(),
        damaged_bytes: scan.damaged.iter().map(|d| d.len).sum(),
    })
}

impl Store {
    /// Opens (creating if needed) the store in `dir` for reading and writing: takes the exclusive
    /// lock (a second opener gets [`KbError::Locked`]) and replays the log. A torn tail (the last
    /// record incomplete: an append interrupted by a crash, never acknowledged) is copied to
    /// `kb.log.torn-<secs>` and cut. A damaged record with anything after it, or a complete last
    /// record that fails its checks, is [`KbError::Corrupt`]: nothing is changed, [`repair`] recovers.
    pub fn open(dir: &Path) -> Result<Store, KbError> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, "create directory", e))?;
        let lock = lock_store(dir)?;
        let path = dir.join("kb.log");
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| io_err(&path, "open", e))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|e| io_err(&path, "read", e))?;
        if !check_header(&path, &bytes)? {
            // new, or a crash while the header was being written: nothing was ever acknowledged
            file.set_len(0).map_err(|e| io_err(&path, "truncate", e))?;
            file.seek(SeekFrom::Start(0))
                .map_err(|e| io_err(&path, "seek", e))?;
            file.write_all(&header())
                .map_err(|e| io_err(&path, "write header", e))?;
            file.sync_all().map_err(|e| io_err(&path, "fsync", e))?;
            sync_dir(dir)?;
            bytes = header().to_vec();
        }
        let scan = scan(&bytes);
        if let Some(e) = corrupt(&path, &scan) {
            return Err(e);
        }
        let mut recovery = Recovery {
            records: scan.records.len() as u64,
            ..Recovery::default()
        };
        let mut len = bytes.len() as u64;
        if let Some(mut tail) = scan.torn.clone() {
            let copy = fresh_name(&path, "torn");
            write_durable(&copy, &bytes[tail.offset as usize..])?;
            file.set_len(tail.offset)
                .map_err(|e| io_err(&path, "cut torn tail", e))?;
            file.sync_all().map_err(|e| io_err(&path, "fsync", e))?;
            log::warn!(
                "{}: cut a torn tail of {} bytes at offset {} ({}); the bytes are kept in {}",
                path.display(),
                tail.len,
                tail.offset,
                tail.reason,
                copy.display()
            );
            tail.copy = Some(copy);
            len = tail.offset;
            recovery.truncated_bytes = tail.len;
            recovery.torn_tail = Some(tail);
        }
        let (seq, data) = replay(&scan);
        Ok(Store {
            path,
            file,
            lock: Some(lock),
            len,
            seq,
            data,
            recovery,
        })
    }

    /// Opens the store in `dir` for reading only: takes no lock, creates nothing, never writes. A
    /// torn tail is ignored and reported in [`Store::recovery`]; damage is [`KbError::Corrupt`].
    pub fn open_read_only(dir: &Path) -> Result<Store, KbError> {
        let path = dir.join("kb.log");
        let mut file = File::open(&path).map_err(|e| io_err(&path, "open read-only", e))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|e| io_err(&path, "read", e))?;
        if !check_header(&path, &bytes)? {
            bytes = header().to_vec();
        }
        let scan = scan(&bytes);
        if let Some(e) = corrupt(&path, &scan) {
            return Err(e);
        }
        let (seq, data) = replay(&scan);
        let tail = scan.torn.clone();
        Ok(Store {
            path,
            file,
            lock: None,
            len: tail.as_ref().map_or(bytes.len() as u64, |t| t.offset),
            seq,
            data,
            recovery: Recovery {
                records: scan.records.len() as u64,
                truncated_bytes: tail.as_ref().map_or(0, |t| t.len),
                torn_tail: tail,
            },
        })
    }

    pub fn is_read_only(&self) -> bool {
        self.lock.is_none()
    }

    pub fn recovery(&self) -> &Recovery {
        &self.recovery
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn append(&mut self, record: &Record) -> Result<(), KbError> {
        if self.is_read_only() {
            return Err(KbError::ReadOnly {
                path: self.path.display().to_string(),
            });
        }
        let payload = serde_json::to_vec(record).map_err(|e| io_err(&self.path, "encode", e))?;
        let len = u32::try_from(payload.len())
            .ok()
            .filter(|l| *l <= MAX_RECORD)
            .ok_or_else(|| {
                io_err(
                    &self.path,
                    "append",
                    format!("record of {} bytes exceeds {MAX_RECORD}", payload.len()),
                )
            })?;
        let mut buf = Vec::with_capacity(payload.len() + 8);
        buf.extend_from_slice(&len.to_le_bytes());
        buf.extend_from_slice(&crc32(&payload).to_le_bytes());
        buf.extend_from_slice(&payload);
        let result = self
            .file
            .seek(SeekFrom::Start(self.len))
            .and_then(|_| self.file.write_all(&buf))
            .and_then(|_| self.file.sync_data());
        if let Err(e) = result {
            // leave no partial record behind a failed (unacknowledged) write
            let _ = self.file.set_len(self.len);
            return Err(io_err(&self.path, "append", e));
        }
        self.len += buf.len() as u64;
        Ok(())
    }

    /// Stores `value` under (`kind`, `key`); returns once it is durable.
    pub fn put_json(
        &mut self,
        kind: Kind,
        key: &str,
        value: serde_json::Value,
    ) -> Result<u64, KbError> {
        let seq = self.seq + 1;
        self.append(&Record::Put {
            seq,
            kind,
            key: key.to_string(),
            value: value.clone(),
        })?;
        self.seq = seq;
        self.data.insert((kind, key.to_string()), value);
        Ok(seq)
    }

    /// Deletes (`kind`, `key`); `Ok(false)` when it was absent (nothing is written then).
    pub fn delete(&mut self, kind: Kind, key: &str) -> Result<bool, KbError> {
        if !self.data.contains_key(&(kind, key.to_string())) {
            return Ok(false);
        }
        let seq = self.seq + 1;
        self.append(&Record::Delete {
            seq,
            kind,
            key: key.to_string(),
        })?;
        self.seq = seq;
        self.data.remove(&(kind, key.to_string()));
        Ok(true)
    }

    pub fn get_json(&self, kind: Kind, key: &str) -> Option<&serde_json::Value> {
        self.data.get(&(kind, key.to_string()))
    }

    pub fn keys(&self, kind: Kind) -> Vec<String> {
        self.data
            .keys()
            .filter(|(k, _)| *k == kind)
            .map(|(_, key)| key.clone())
            .collect()
    }

    fn get_typed<T: serde::de::DeserializeOwned>(
        &self,
        kind: Kind,
        key: &str,
    ) -> Result<Option<T>, KbError> {
        match self.get_json(kind, key) {
            None => Ok(None),
            Some(v) => {
                let mut v = v.clone();
                upgrade_legacy(&mut v);
                serde_json::from_value(v)
                    .map(Some)
                    .map_err(|e| KbError::Json {
                        what: format!("stored {kind:?} {key}"),
                        message: e.to_string(),
                    })
            }
        }
    }

    fn to_value<T: Serialize>(&self, v: &T) -> Result<serde_json::Value, KbError> {
        serde_json::to_value(v).map_err(|e| io_err(&self.path, "encode", e))
    }

    /// [`Self::put_demo`] refusing an id that is stored already ([`KbError::AlreadyExists`],
    /// nothing written).
    pub fn insert_demo(&mut self, demo: &Demonstration) -> Result<u64, KbError> {
        if self.get_json(Kind::Demo, &demo.id).is_some() {
            return Err(KbError::AlreadyExists {
                kind: "demo",
                key: demo.id.clone(),
            });
        }
        self.put_demo(demo)
    }

    /// Stores a demonstration, replacing one of the same id.
    pub fn put_demo(&mut self, demo: &Demonstration) -> Result<u64, KbError> {
        let v = self.to_value(demo)?;
        self.put_json(Kind::Demo, &demo.id, v)
    }

    pub fn get_demo(&self, id: &str) -> Result<Option<Demonstration>, KbError> {
        self.get_typed(Kind::Demo, id)
    }

    /// Stored under `object_type/mode`.
    pub fn put_entry(&mut self, entry: &KbEntry) -> Result<u64, KbError> {
        let v = self.to_value(entry)?;
        self.put_json(Kind::Entry, &entry.key(), v)
    }

    pub fn get_entry(&self, key: &str) -> Result<Option<KbEntry>, KbError> {
        self.get_typed(Kind::Entry, key)
    }

    pub fn entries(&self) -> Result<Vec<KbEntry>, KbError> {
        self.keys(Kind::Entry)
            .iter()
            .filter_map(|k| self.get_entry(k).transpose())
            .collect()
    }

    /// Stored under the model's name, as the tagged [`SkillModel`] JSON.
    pub fn put_task(&mut self, task: &SkillModel) -> Result<u64, KbError> {
        let v = self.to_value(task)?;
        self.put_json(Kind::Task, task.name(), v)
    }

    /// A stored skill model; one stored before the family tag existed reads as C-LEARN.
    pub fn get_task(&self, name: &str) -> Result<Option<SkillModel>, KbError> {
        let Some(v) = self.get_json(Kind::Task, name) else {
            return Ok(None);
        };
        let mut v = v.clone();
        upgrade_legacy(&mut v);
        Ok(Some(SkillModel::from_value(v)?))
    }

    /// Rewrites the log with only the live records (write temp file, fsync, rename, fsync directory).
    pub fn compact(&mut self) -> Result<(), KbError> {
        if self.is_read_only() {
            return Err(KbError::ReadOnly {
                path: self.path.display().to_string(),
            });
        }
        let dir = self
            .path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let tmp = dir.join("kb.log.compact");
        let mut out = File::create(&tmp).map_err(|e| io_err(&tmp, "create", e))?;
        let mut buf = header().to_vec();
        for (i, ((kind, key), value)) in self.data.iter().enumerate() {
            let rec = Record::Put {
                seq: i as u64 + 1,
                kind: *kind,
                key: key.clone(),
                value: value.clone(),
            };
            let payload = serde_json::to_vec(&rec).map_err(|e| io_err(&tmp, "encode", e))?;
            buf.extend_from_slice(&(payload.len() as u32).to_le_bytes());
            buf.extend_from_slice(&crc32(&payload).to_le_bytes());
            buf.extend_from_slice(&payload);
        }
        out.write_all(&buf)
            .and_then(|_| out.sync_all())
            .map_err(|e| io_err(&tmp, "write", e))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| io_err(&self.path, "rename", e))?;
        sync_dir(&dir)?;
        self.file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&self.path)
            .map_err(|e| io_err(&self.path, "reopen", e))?;
        self.len = buf.len() as u64;
        self.seq = self.data.len() as u64;
        Ok(())
    }
}

/// Reads payloads written before the skill contract as today's: their quaternions were arrays in
/// the then documented order `[w, x, y, z]` (unambiguous inside this store, unlike in a request
/// someone writes), now objects with named components. Idempotent; the stored bytes are not
/// rewritten (a read never writes).
fn upgrade_legacy(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            for (k, item) in map.iter_mut() {
                if k == "orientation" {
                    if let Some([w, x, y, z]) = item
                        .as_array()
                        .filter(|a| a.len() == 4 && a.iter().all(|c| c.is_number()))
                        .map(|a| [a[0].clone(), a[1].clone(), a[2].clone(), a[3].clone()])
                    {
                        *item = serde_json::json!({"w": w, "x": x, "y": y, "z": z});
                        continue;
                    }
                }
                upgrade_legacy(item);
            }
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(upgrade_legacy),
        _ => {}
    }
}

/// One intact record of a scan: where it starts and ends.
#[derive(Debug, Clone)]
struct Scanned {
    offset: u64,
    end: u64,
    record: Record,
}

#[derive(Debug, Default)]
struct Scan {
    records: Vec<Scanned>,
    damaged: Vec<Damage>,
    torn: Option<TornTail>,
}

/// Why a record does not read, and whether it looks like an interrupted append (its bytes run
/// past the end of the file).
struct Bad {
    reason: String,
    incomplete: bool,
}

fn parse_record(bytes: &[u8], off: usize) -> Result<(Record, usize), Bad> {
    let left = bytes.len().saturating_sub(off);
    let Some(head) = bytes.get(off..off + 8) else {
        return Err(Bad {
            reason: format!("{left} bytes left, a record header is 8"),
            incomplete: true,
        });
    };
    let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
    if len > MAX_RECORD {
        return Err(Bad {
            reason: format!("length field {len} exceeds the record limit {MAX_RECORD}"),
            incomplete: false,
        });
    }
    let end = off + 8 + len as usize;
    let Some(payload) = bytes.get(off + 8..end) else {
        return Err(Bad {
            reason: format!(
                "length field {len} runs past the end of the file ({} payload bytes left)",
                left - 8
            ),
            incomplete: true,
        });
    };
    let actual = crc32(payload);
    if actual != crc {
        return Err(Bad {
            reason: format!(
                "CRC mismatch over {len} payload bytes (stored {crc:#010x}, computed {actual:#010x})"
            ),
            incomplete: false,
        });
    }
    let record = serde_json::from_slice(payload).map_err(|e| Bad {
        reason: format!("payload does not parse as a record: {e}"),
        incomplete: false,
    })?;
    Ok((record, end))
}

/// The offset of the next intact record at or after `from`: every offset is tried (a payload is
/// JSON starting `{"op":`, which filters candidates before their CRC is computed).
fn next_valid(bytes: &[u8], from: usize) -> Option<usize> {
    (from..bytes.len().saturating_sub(8)).find(|&p| {
        bytes.get(p + 8..p + 14).is_some_and(|b| b == br#"{"op":"#)
            && parse_record(bytes, p).is_ok()
    })
}

/// Reads every record after the header. A record that fails is a damaged span up to the next intact
/// record; when none follows, an incomplete one is a torn tail and a complete one is damage.
fn scan(bytes: &[u8]) -> Scan {
    let mut out = Scan::default();
    let mut off = HEADER_LEN as usize;
    while off < bytes.len() {
        match parse_record(bytes, off) {
            Ok((record, end)) => {
                out.records.push(Scanned {
                    offset: off as u64,
                    end: end as u64,
                    record,
                });
                off = end;
            }
            Err(bad) => match next_valid(bytes, off + 1) {
                Some(next) => {
                    out.damaged.push(Damage {
                        offset: off as u64,
                        len: (next - off) as u64,
                        reason: bad.reason,
                    });
                    off = next;
                }
                None => {
                    let len = (bytes.len() - off) as u64;
                    if bad.incomplete {
                        out.torn = Some(TornTail {
                            offset: off as u64,
                            len,
                            reason: bad.reason,
                            copy: None,
                        });
                    } else {
                        out.damaged.push(Damage {
                            offset: off as u64,
                            len,
                            reason: bad.reason,
                        });
                    }
                    break;
                }
            },
        }
    }
    out
}

type Data = BTreeMap<(Kind, String), serde_json::Value>;

/// The live data of the intact records, in file order, and the highest sequence number.
fn replay(scan: &Scan) -> (u64, Data) {
    let mut data = BTreeMap::new();
    let mut seq = 0;
    for r in &scan.records {
        match r.record.clone() {
            Record::Put {
                seq: s,
                kind,
                key,
                value,
            } => {
                seq = seq.max(s);
                data.insert((kind, key), value);
            }
            Record::Delete { seq: s, kind, key } => {
                seq = seq.max(s);
                data.remove(&(kind, key));
            }
        }
    }
    (seq, data)
}

/// Repairs the store in `dir` (the `apprentice kb repair` command): under the store's exclusive
/// lock, copies the log to `kb.log.bak-<secs>` (fsynced), then rewrites it with every intact
/// record, in order, byte for byte, dropping damaged spans and a torn tail (write a temporary file,
/// fsync, rename over the log, fsync the directory). A store with nothing to repair is not written.
/// What was in a damaged span (puts or deletes) is lost; a key can read as an older value.
pub fn repair(dir: &Path) -> Result<RepairReport, KbError> {
    let _lock = lock_store(dir)?;
    let path = dir.join("kb.log");
    let bytes = std::fs::read(&path).map_err(|e| io_err(&path, "read", e))?;
    if !check_header(&path, &bytes)? {
        return Err(KbError::BadMagic {
            path: path.display().to_string(),
        });
    }
    let scan = scan(&bytes);
    let mut report = RepairReport {
        path: path.clone(),
        backup: None,
        records_kept: scan.records.len() as u64,
        damaged: scan.damaged.clone(),
        torn_tail: scan.torn.clone(),
        bytes_before: bytes.len() as u64,
        bytes_after: bytes.len() as u64,
    };
    if scan.damaged.is_empty() && scan.torn.is_none() {
        return Ok(report);
    }
    let backup = fresh_name(&path, "bak");
    write_durable(&backup, &bytes)?;
    let mut out = header().to_vec();
    for r in &scan.records {
        out.extend_from_slice(&bytes[r.offset as usize..r.end as usize]);
    }
    let tmp = dir.join("kb.log.repair");
    let _ = std::fs::remove_file(&tmp);
    write_durable(&tmp, &out)?;
    std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, "rename", e))?;
    sync_dir(dir)?;
    report.backup = Some(backup);
    report.bytes_after = out.len() as u64;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("apprentice-kb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A store written before the skill contract: a task model without its family tag, demo
    /// quaternions as `[w, x, y, z]` arrays. Both read as today's, and the bytes stay as written.
    #[test]
    fn records_written_before_the_contract_read_as_todays() {
        let dir = tmpdir("legacy");
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q = serde_json::json!([h, 0.0, 0.0, h]);
        let pose = serde_json::json!({"position": [0.1, 0.2, 0.3], "orientation": q});
        let demo = serde_json::json!({"id": "d0", "task": "t", "keyframes": [{"utime": 0,
            "effectors": {"right": {"pose": pose, "gripper": "open"}},
            "objects": {"cup": {"object_type": "cup", "pose": pose}}}]});
        let task = serde_json::json!({"name": "t", "roles": ["right"], "objects": {},
            "matches": [], "steps": [{"demo_keyframe": 0, "effectors": [{"role": "right",
            "source": {"kind": "demo"}, "goal": {"frame": {"kind": "world"}}, "constraints": [],
            "nominal": pose, "gripper": "open"}]}]});
        {
            let mut st = Store::open(&dir).unwrap();
            st.put_json(Kind::Demo, "d0", demo).unwrap();
            st.put_json(Kind::Task, "t", task).unwrap();
        }
        let before = std::fs::read(dir.join("kb.log")).unwrap();
        let st = Store::open(&dir).unwrap();
        let d = st.get_demo("d0").unwrap().unwrap();
        let p = d.keyframes[0].effectors["right"].pose;
        assert_eq!(p.orientation.z, h);
        assert_eq!(p.orientation.w, h);
        assert_eq!(p.orientation.x, 0.0);
        let t = st.get_task("t").unwrap().unwrap();
        assert_eq!((t.family(), t.name()), ("clearn", "t"));
        assert_eq!(std::fs::read(dir.join("kb.log")).unwrap(), before);
    }

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn put_delete_reopen() {
        let dir = tmpdir("reopen");
        {
            let mut s = Store::open(&dir).unwrap();
            s.put_json(Kind::Demo, "a", serde_json::json!({"x": 1}))
                .unwrap();
            s.put_json(Kind::Demo, "b", serde_json::json!(2)).unwrap();
            s.put_json(Kind::Entry, "a", serde_json::json!(3)).unwrap();
            assert!(s.delete(Kind::Demo, "b").unwrap());
            assert!(!s.delete(Kind::Demo, "zz").unwrap());
        }
        let s = Store::open(&dir).unwrap();
        assert_eq!(
            s.recovery(),
            &Recovery {
                records: 4,
                truncated_bytes: 0,
                torn_tail: None,
            }
        );
        assert_eq!(s.keys(Kind::Demo), vec!["a".to_string()]);
        assert_eq!(s.get_json(Kind::Entry, "a"), Some(&serde_json::json!(3)));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_torn_tail_is_kept_in_a_copy_and_cut_only_by_a_writable_open() {
        let dir = tmpdir("torn");
        {
            let mut s = Store::open(&dir).unwrap();
            for i in 0..5 {
                s.put_json(Kind::Task, &format!("t{i}"), serde_json::json!(i))
                    .unwrap();
            }
        }
        let path = dir.join("kb.log");
        let full = std::fs::read(&path).unwrap();
        // cut the last record in half: an append interrupted by a crash
        let cut = full[..full.len() - 7].to_vec();
        std::fs::write(&path, &cut).unwrap();
        let last = {
            let offs = scan(&full).records;
            offs[4].offset as usize
        };
        // a read-only open sees 4 records and the tail, and writes nothing
        let mut ro = Store::open_read_only(&dir).unwrap();
        assert_eq!(ro.keys(Kind::Task).len(), 4);
        let tail = ro.recovery().torn_tail.clone().unwrap();
        assert_eq!(
            (tail.offset, tail.len),
            (last as u64, (cut.len() - last) as u64)
        );
        assert!(
            tail.reason.contains("runs past the end of the file"),
            "{}",
            tail.reason
        );
        assert_eq!(tail.copy, None);
        assert!(matches!(
            ro.delete(Kind::Task, "t0"),
            Err(KbError::ReadOnly { .. })
        ));
        drop(ro);
        assert_eq!(std::fs::read(&path).unwrap(), cut);
        // a writable open keeps the cut bytes in a copy, then cuts them
        let mut s = Store::open(&dir).unwrap();
        assert_eq!(s.recovery().records, 4);
        assert_eq!(s.recovery().truncated_bytes, (cut.len() - last) as u64);
        let copy = s.recovery().torn_tail.clone().unwrap().copy.unwrap();
        assert_eq!(std::fs::read(&copy).unwrap(), &cut[last..]);
        assert_eq!(std::fs::read(&path).unwrap(), &cut[..last]);
        // the store keeps working
        s.put_json(Kind::Task, "t9", serde_json::json!(9)).unwrap();
        drop(s);
        let s = Store::open(&dir).unwrap();
        assert_eq!(s.keys(Kind::Task).len(), 5);
        assert_eq!(s.recovery().truncated_bytes, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `n` small records `k000`.. in a fresh store; returns the offset of every record.
    fn store_with(dir: &Path, n: usize) -> Vec<usize> {
        let mut s = Store::open(dir).unwrap();
        for i in 0..n {
            s.put_json(Kind::Demo, &format!("k{i:03}"), serde_json::json!({"i": i}))
                .unwrap();
        }
        drop(s);
        let bytes = std::fs::read(dir.join("kb.log")).unwrap();
        let mut offs = Vec::new();
        let mut off = HEADER_LEN as usize;
        while off < bytes.len() {
            offs.push(off);
            off += 8 + u32::from_le_bytes(bytes[off..off + 4].try_into().unwrap()) as usize;
        }
        assert_eq!(offs.len(), n);
        offs
    }

    /// Damage at `offs[i]` (record `i` of `n`): both opens refuse with the offset and what
    /// follows, write nothing; repair keeps a copy and recovers every other record.
    fn check_damage(dir: &Path, offs: &[usize], i: usize, bytes: &[u8], reason: &str) {
        let path = dir.join("kb.log");
        let n = offs.len();
        for ro in [false, true] {
            let err = if ro {
                Store::open_read_only(dir).unwrap_err()
            } else {
                Store::open(dir).unwrap_err()
            };
            let KbError::Corrupt {
                offset,
                next_valid,
                records_after,
                damaged_spans,
                reason: why,
                ..
            } = &err
            else {
                panic!("{err}")
            };
            assert_eq!(*offset, offs[i] as u64);
            assert_eq!(*next_valid, Some(offs[i + 1] as u64));
            assert_eq!(*records_after, (n - i - 1) as u64);
            assert_eq!(*damaged_spans, 1);
            assert!(why.contains(reason), "{why}");
            let text = err.to_string();
            assert!(text.contains(&format!("offset {}", offs[i])), "{text}");
            assert!(text.contains("apprentice kb repair"), "{text}");
            assert_eq!(std::fs::read(&path).unwrap(), bytes);
        }
        let report = repair(dir).unwrap();
        assert_eq!(report.records_kept, (n - 1) as u64);
        assert_eq!(report.damaged.len(), 1);
        assert_eq!(report.damaged[0].offset, offs[i] as u64);
        assert_eq!(report.damaged[0].len, (offs[i + 1] - offs[i]) as u64);
        assert_eq!(std::fs::read(report.backup.unwrap()).unwrap(), bytes);
        let s = Store::open(dir).unwrap();
        let keys = s.keys(Kind::Demo);
        assert_eq!(keys.len(), n - 1);
        assert!(!keys.contains(&format!("k{i:03}")));
        assert_eq!(
            s.get_json(Kind::Demo, "k059"),
            Some(&serde_json::json!({"i": 59}))
        );
        drop(s);
        // repaired: a second repair finds nothing to do and writes nothing
        let again = repair(dir).unwrap();
        assert_eq!((again.backup, again.damaged.len()), (None, 0));
    }

    #[test]
    fn a_flipped_bit_mid_file_is_an_error_and_nothing_is_written() {
        let dir = tmpdir("flip");
        let offs = store_with(&dir, 60);
        let path = dir.join("kb.log");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[offs[30] + 8 + 5] ^= 0x04;
        std::fs::write(&path, &bytes).unwrap();
        check_damage(&dir, &offs, 30, &bytes, "CRC mismatch");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bad_length_byte_in_the_first_record_loses_only_that_record() {
        for (name, flip) in [("len-up", 0x40u8), ("len-down", 0x01)] {
            let dir = tmpdir(name);
            let offs = store_with(&dir, 60);
            let path = dir.join("kb.log");
            let mut bytes = std::fs::read(&path).unwrap();
            bytes[offs[0]] ^= flip;
            std::fs::write(&path, &bytes).unwrap();
            check_damage(&dir, &offs, 0, &bytes, "CRC mismatch");
            let _ = std::fs::remove_dir_all(&dir);
        }
        // a length beyond the record limit, in the first record
        let dir = tmpdir("len-huge");
        let offs = store_with(&dir, 60);
        let path = dir.join("kb.log");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[offs[0] + 3] = 0x7F;
        std::fs::write(&path, &bytes).unwrap();
        check_damage(&dir, &offs, 0, &bytes, "exceeds the record limit");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_damaged_complete_last_record_is_an_error_not_a_torn_tail() {
        let dir = tmpdir("last");
        let offs = store_with(&dir, 3);
        let path = dir.join("kb.log");
        let mut bytes = std::fs::read(&path).unwrap();
        let end = bytes.len();
        bytes[end - 2] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let err = Store::open(&dir).unwrap_err();
        assert!(
            matches!(err, KbError::Corrupt { offset, next_valid: None, records_after: 0, .. } if offset == offs[2] as u64),
            "{err}"
        );
        assert!(
            err.to_string().contains("no intact record follows"),
            "{err}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_second_opener_is_refused_naming_the_store_and_the_holder() {
        let dir = tmpdir("lock");
        let mut first = Store::open(&dir).unwrap();
        first
            .put_json(Kind::Demo, "a", serde_json::json!(1))
            .unwrap();
        let err = Store::open(&dir).unwrap_err();
        let KbError::Locked { path, holder, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(*holder, Some(std::process::id()));
        assert_eq!(path, &dir.join("kb.log").display().to_string());
        assert!(
            err.to_string()
                .contains(&format!("process {}", std::process::id())),
            "{err}"
        );
        assert!(matches!(repair(&dir), Err(KbError::Locked { .. })));
        // reading needs no lock
        assert_eq!(
            Store::open_read_only(&dir).unwrap().keys(Kind::Demo).len(),
            1
        );
        // compaction replaces the log, not the lock
        first.compact().unwrap();
        assert!(matches!(Store::open(&dir), Err(KbError::Locked { .. })));
        drop(first);
        assert_eq!(Store::open(&dir).unwrap().keys(Kind::Demo).len(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_short_foreign_file_is_refused_not_overwritten() {
        let dir = tmpdir("short");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("kb.log"), b"hello").unwrap();
        assert!(matches!(Store::open(&dir), Err(KbError::BadMagic { .. })));
        assert_eq!(std::fs::read(dir.join("kb.log")).unwrap(), b"hello");
        // a prefix of the header is an interrupted creation: an empty store
        std::fs::write(dir.join("kb.log"), &header()[..5]).unwrap();
        assert_eq!(
            Store::open_read_only(&dir).unwrap().keys(Kind::Demo).len(),
            0
        );
        assert_eq!(Store::open(&dir).unwrap().keys(Kind::Demo).len(), 0);
        assert_eq!(std::fs::read(dir.join("kb.log")).unwrap(), header());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rejects_foreign_files_and_versions() {
        let dir = tmpdir("magic");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("kb.log"), b"NOTALOG!\x01\0\0\0\0\0\0\0").unwrap();
        assert!(matches!(Store::open(&dir), Err(KbError::BadMagic { .. })));
        let mut h = header();
        h[8] = 7;
        std::fs::write(dir.join("kb.log"), h).unwrap();
        assert!(matches!(
            Store::open(&dir),
            Err(KbError::SchemaVersion {
                found: 7,
                supported: 1,
                ..
            })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn compact_keeps_live_records() {
        let dir = tmpdir("compact");
        let mut s = Store::open(&dir).unwrap();
        for i in 0..10 {
            s.put_json(Kind::Demo, "same", serde_json::json!(i))
                .unwrap();
        }
        let before = std::fs::metadata(dir.join("kb.log")).unwrap().len();
        s.compact().unwrap();
        let after = std::fs::metadata(dir.join("kb.log")).unwrap().len();
        assert!(after < before / 5, "{after} vs {before}");
        s.put_json(Kind::Demo, "other", serde_json::json!(1))
            .unwrap();
        drop(s);
        let s = Store::open(&dir).unwrap();
        assert_eq!(s.get_json(Kind::Demo, "same"), Some(&serde_json::json!(9)));
        assert_eq!(s.keys(Kind::Demo).len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
