//! The durable stop latch: a STOP survives a crash and a restart of the executor.
//!
//! `DIR/executor-stop.json` exists while the executor is stopped. A STOP writes it before it is
//! acknowledged (temporary file, `fsync`, rename, `fsync` of the directory), CLEAR_STOP removes it
//! (and `fsync`s the directory) before it is acknowledged, and an executor started with the latch
//! reads it first: present (or unreadable) means it starts stopped. So a STOP, then kill -9 of the
//! executor and a restart by the launcher, leaves the robot stopped until an explicit CLEAR_STOP.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// File name of the latch inside its directory.
pub const FILE: &str = "executor-stop.json";

/// A latched stop: when it was commanded (the executor's clock, us) and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LatchedStop {
    pub utime: i64,
    pub reason: String,
}

#[derive(Debug, Clone)]
pub struct StopLatch {
    dir: PathBuf,
    path: PathBuf,
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

impl StopLatch {
    /// The latch in `dir` (created if missing).
    pub fn new(dir: &Path) -> std::io::Result<StopLatch> {
        std::fs::create_dir_all(dir)?;
        Ok(StopLatch {
            dir: dir.to_path_buf(),
            path: dir.join(FILE),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The latched stop, `None` when there is none; an error names what is wrong with the file
    /// (the caller then starts stopped: a latch that cannot be read is not a cleared one).
    pub fn load(&self) -> Result<Option<LatchedStop>, String> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", self.path.display())),
        };
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not JSON: {e}", self.path.display()))?;
        let utime = v["utime"].as_i64();
        let reason = v["reason"].as_str();
        match (v["stopped"].as_bool(), utime, reason) {
            (Some(true), Some(utime), Some(reason)) => Ok(Some(LatchedStop {
                utime,
                reason: reason.to_string(),
            })),
            _ => Err(format!(
                "{}: expected {{\"stopped\": true, \"utime\": N, \"reason\": S}}, found {text:?}",
                self.path.display()
            )),
        }
    }

    /// Latches `stop`; returns once it is on disk.
    pub fn set(&self, stop: &LatchedStop) -> std::io::Result<()> {
        let text = serde_json::json!({
            "stopped": true,
            "utime": stop.utime,
            "reason": stop.reason,
            "pid": std::process::id(),
        })
        .to_string();
        let tmp = self.dir.join(format!("{FILE}.tmp"));
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.write_all(b"\n")?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, &self.path)?;
        sync_dir(&self.dir)
    }

    /// Removes the latch; returns once the removal is on disk.
    pub fn clear(&self) -> std::io::Result<()> {
        match std::fs::remove_file(&self.path) {
            Ok(()) => sync_dir(&self.dir),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        }
    }
}
