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
//! acknowledged write is on disk. On open the log is replayed; the first record that is short, fails
//! its CRC or does not parse marks a torn tail (a crash during an append), and the file is truncated
//! there and synced, so every acknowledged write survives a kill at any instant and an unacknowledged
//! one is either fully present or absent. The store has a single writer (the KB service).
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

/// What opening the log found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Recovery {
    pub records: u64,
    /// Bytes of torn tail removed.
    pub truncated_bytes: u64,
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

impl Store {
    /// Opens (creating if needed) the store in `dir`, replaying and repairing the log.
    pub fn open(dir: &Path) -> Result<Store, KbError> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, "create directory", e))?;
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
        let mut recovery = Recovery::default();
        if (bytes.len() as u64) < HEADER_LEN {
            // new, or a crash while the header was being written: nothing was ever acknowledged
            recovery.truncated_bytes = bytes.len() as u64;
            file.set_len(0).map_err(|e| io_err(&path, "truncate", e))?;
            file.seek(SeekFrom::Start(0))
                .map_err(|e| io_err(&path, "seek", e))?;
            file.write_all(&header())
                .map_err(|e| io_err(&path, "write header", e))?;
            file.sync_all().map_err(|e| io_err(&path, "fsync", e))?;
            sync_dir(dir)?;
            bytes = header().to_vec();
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
        let mut data = BTreeMap::new();
        let mut seq = 0;
        let mut off = HEADER_LEN as usize;
        while let Some((record, next)) = parse_record(&bytes, off) {
            match record {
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
            recovery.records += 1;
            off = next;
        }
        if off < bytes.len() {
            recovery.truncated_bytes += (bytes.len() - off) as u64;
            file.set_len(off as u64)
                .map_err(|e| io_err(&path, "truncate torn tail", e))?;
            file.sync_all().map_err(|e| io_err(&path, "fsync", e))?;
        }
        Ok(Store {
            path,
            file,
            len: off as u64,
            seq,
            data,
            recovery,
        })
    }

    pub fn recovery(&self) -> Recovery {
        self.recovery
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn append(&mut self, record: &Record) -> Result<(), KbError> {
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

fn parse_record(bytes: &[u8], off: usize) -> Option<(Record, usize)> {
    let head = bytes.get(off..off + 8)?;
    let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
    if len > MAX_RECORD {
        return None;
    }
    let end = off + 8 + len as usize;
    let payload = bytes.get(off + 8..end)?;
    if crc32(payload) != crc {
        return None;
    }
    let record = serde_json::from_slice(payload).ok()?;
    Some((record, end))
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
            Recovery {
                records: 4,
                truncated_bytes: 0
            }
        );
        assert_eq!(s.keys(Kind::Demo), vec!["a".to_string()]);
        assert_eq!(s.get_json(Kind::Entry, "a"), Some(&serde_json::json!(3)));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn torn_tail_is_truncated_and_corruption_stops_replay() {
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
        // cut the last record in half
        std::fs::write(&path, &full[..full.len() - 7]).unwrap();
        let mut s = Store::open(&dir).unwrap();
        assert_eq!(s.recovery().records, 4);
        assert!(s.recovery().truncated_bytes > 0);
        assert_eq!(s.keys(Kind::Task).len(), 4);
        // the store keeps working after repair
        s.put_json(Kind::Task, "t9", serde_json::json!(9)).unwrap();
        drop(s);
        let s = Store::open(&dir).unwrap();
        assert_eq!(s.keys(Kind::Task).len(), 5);
        assert_eq!(s.recovery().truncated_bytes, 0);
        // flip a payload byte of the second record: replay keeps only the first
        let mut bytes = std::fs::read(&path).unwrap();
        let first_len = u32::from_le_bytes(bytes[16..20].try_into().unwrap()) as usize;
        let second = 16 + 8 + first_len;
        bytes[second + 10] ^= 0xFF;
        std::fs::write(&path, &bytes).unwrap();
        let s = Store::open(&dir).unwrap();
        assert_eq!(s.recovery().records, 1);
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
