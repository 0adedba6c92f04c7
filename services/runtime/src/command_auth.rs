//! Authenticated robot commands (issue 19, finding 6).
//!
//! LCM has no authentication: any process on the bus can publish `ROBOT_COMMAND`. Where the
//! project controls both ends (the executor and sequencer as senders, the simulator or a driver of
//! ours as receiver), every `joint_command_t` / `gripper_command_t` carries a tag:
//!
//! - `auth_counter`: raised by the sender with every command it signs. It is the sender's wall
//!   clock in microseconds, and at least one more than the previous counter ([`Signer`]), so a
//!   restarted sender continues above what it sent before without keeping any state.
//! - `auth_tag`: lowercase hex HMAC-SHA256 under the session's [`CommandKey`] of
//!   `"apprentice-command-v1\0" || channel name || "\0" || the message encoded with auth_tag = ""`
//!   (the encoding starts with the type's fingerprint and holds the counter, so the tag covers
//!   the type, every field and the counter, and a command cannot be moved to another channel).
//!
//! The receiver ([`Verifier`]) refuses a command without a tag ([`AuthError::Untagged`]), with a
//! tag that does not verify ([`AuthError::BadTag`]), whose counter is not above the last one it
//! accepted on that channel ([`AuthError::Replayed`]), or whose counter is older than
//! `max_age_us` against its own wall clock ([`AuthError::Stale`]: a recorded command replayed
//! to a receiver that restarted and forgot its last counter). Each refusal is counted by kind.
//!
//! What it does not protect: LCM carries everything in clear (no confidentiality: a peer sees
//! every command and state); a local user who can read the key file (`<logs>/state/command.key`,
//! mode 0600, so the same user or root) can sign; a peer can still flood or spoof robot *states*
//! (the executor's robot watch is the defence there) and can replay a captured command within
//! `max_age_us` only when no newer command has been accepted on that channel since.

use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{gripper_command_t, joint_command_t};
use hmac::{Hmac, Mac};
use rand::RngCore;
use sha2::Sha256;
use std::collections::HashMap;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The key file's name in a state directory (`apprentice up` writes `<logs>/state/command.key`).
pub const KEY_FILE: &str = "command.key";
/// Default oldest counter a [`Verifier`] accepts, behind its own wall clock (5 s).
pub const DEFAULT_MAX_AGE_US: i64 = 5_000_000;

const DOMAIN: &[u8] = b"apprentice-command-v1\0";

/// A 256-bit session key.
#[derive(Clone, PartialEq, Eq)]
pub struct CommandKey([u8; 32]);

impl std::fmt::Debug for CommandKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CommandKey(..)")
    }
}

/// A key file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("command key {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("command key {path}: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error(
        "command key {path}: mode {mode:o} lets other users read it (chmod 600 {path}, or let `apprentice up` write a new one)"
    )]
    Permissions { path: PathBuf, mode: u32 },
}

impl CommandKey {
    /// 32 bytes from the operating system's random source.
    pub fn generate() -> CommandKey {
        let mut k = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut k);
        CommandKey(k)
    }

    pub fn from_bytes(bytes: [u8; 32]) -> CommandKey {
        CommandKey(bytes)
    }

    /// Reads a key file: 64 hex digits (a trailing newline allowed). A file that group or others
    /// may read is refused: the key would not be the session's secret.
    pub fn load(path: &Path) -> Result<CommandKey, KeyError> {
        let io = |source| KeyError::Io {
            path: path.to_path_buf(),
            source,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(KeyError::Permissions {
                path: path.to_path_buf(),
                mode,
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        let hex = text.trim_end_matches(['\n', '\r']);
        let bad = |reason: String| KeyError::Format {
            path: path.to_path_buf(),
            reason,
        };
        if let Some(i) = hex.chars().position(|c| !c.is_ascii_hexdigit()) {
            return Err(bad(format!("character {} is not a hex digit", i + 1)));
        }
        if hex.len() != 64 {
            return Err(bad(format!(
                "expected 64 hex digits (256 bits), found {} characters",
                hex.len()
            )));
        }
        let k = decode_hex32(hex).ok_or_else(|| bad("not 64 hex digits".into()))?;
        Ok(CommandKey(k))
    }

    /// Writes a fresh key to `path` with mode 0600 (a temporary file created 0600, fsynced, then
    /// renamed over any previous key) and returns it.
    pub fn write_new(path: &Path) -> Result<CommandKey, KeyError> {
        let io = |source| KeyError::Io {
            path: path.to_path_buf(),
            source,
        };
        let key = CommandKey::generate();
        let tmp = path.with_extension("key.tmp");
        let _ = std::fs::remove_file(&tmp);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)
            .map_err(io)?;
        writeln!(f, "{}", key.hex()).map_err(io)?;
        f.sync_all().map_err(io)?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::File::open(dir)
                .and_then(|d| d.sync_all())
                .map_err(io)?;
        }
        Ok(key)
    }

    fn hex(&self) -> String {
        hex(&self.0)
    }
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// A robot command that carries a tag.
pub trait Authenticated: Message + Clone {
    fn counter(&self) -> i64;
    fn tag(&self) -> &str;
    fn set_auth(&mut self, counter: i64, tag: String);
}

impl Authenticated for joint_command_t {
    fn counter(&self) -> i64 {
        self.auth_counter
    }
    fn tag(&self) -> &str {
        &self.auth_tag
    }
    fn set_auth(&mut self, counter: i64, tag: String) {
        self.auth_counter = counter;
        self.auth_tag = tag;
    }
}

impl Authenticated for gripper_command_t {
    fn counter(&self) -> i64 {
        self.auth_counter
    }
    fn tag(&self) -> &str {
        &self.auth_tag
    }
    fn set_auth(&mut self, counter: i64, tag: String) {
        self.auth_counter = counter;
        self.auth_tag = tag;
    }
}

fn mac<T: Authenticated>(key: &CommandKey, channel: &str, msg: &T) -> Hmac<Sha256> {
    let mut bare = msg.clone();
    bare.set_auth(msg.counter(), String::new());
    // (a message that cannot be encoded is refused by the transport anyway; its tag then covers
    // nothing but the channel and cannot verify against a real encoding)
    let bytes = bare.encode().unwrap_or_default();
    let mut m = <Hmac<Sha256> as Mac>::new_from_slice(&key.0).unwrap_or_else(|_| unreachable!());
    m.update(DOMAIN);
    m.update(channel.as_bytes());
    m.update(&[0]);
    m.update(&bytes);
    m
}

/// The tag of `msg` (with its counter as set) on `channel`.
pub fn tag_of<T: Authenticated>(key: &CommandKey, channel: &str, msg: &T) -> String {
    hex(&mac(key, channel, msg).finalize().into_bytes())
}

/// Signs commands: sets a strictly increasing counter and the tag.
#[derive(Debug)]
pub struct Signer {
    key: CommandKey,
    last: i64,
}

impl Signer {
    pub fn new(key: CommandKey) -> Signer {
        Signer { key, last: 0 }
    }

    /// Sets `msg`'s counter to max(previous + 1, `wall_utime`) and its tag for `channel`.
    pub fn sign<T: Authenticated>(&mut self, channel: &str, msg: &mut T, wall_utime: i64) {
        self.last = wall_utime.max(self.last.saturating_add(1));
        msg.set_auth(self.last, String::new());
        let t = tag_of(&self.key, channel, msg);
        msg.set_auth(self.last, t);
    }
}

/// Why a command was refused before anything looked at its content.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AuthError {
    #[error("{channel}: command carries no authentication tag (only a holder of the session's command key may command the robot)")]
    Untagged { channel: String },
    #[error(
        "{channel}: authentication tag does not verify (wrong key, or the command was altered)"
    )]
    BadTag { channel: String },
    #[error("{channel}: counter {counter} is not above the last accepted {last} (a replayed or reordered command)")]
    Replayed {
        channel: String,
        counter: i64,
        last: i64,
    },
    #[error("{channel}: counter {counter} is {age_us} us behind this receiver's clock (more than {max_age_us} us: a stale or replayed command)")]
    Stale {
        channel: String,
        counter: i64,
        age_us: i64,
        max_age_us: i64,
    },
}

impl AuthError {
    /// The short name counted in heartbeats.
    pub fn kind(&self) -> &'static str {
        match self {
            AuthError::Untagged { .. } => "untagged",
            AuthError::BadTag { .. } => "bad_tag",
            AuthError::Replayed { .. } => "replayed",
            AuthError::Stale { .. } => "stale",
        }
    }
}

/// Refusals so far, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AuthCounts {
    pub untagged: u64,
    pub bad_tag: u64,
    pub replayed: u64,
    pub stale: u64,
}

impl AuthCounts {
    pub fn total(&self) -> u64 {
        self.untagged + self.bad_tag + self.replayed + self.stale
    }
}

impl std::fmt::Display for AuthCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} unauthenticated commands refused (untagged {}, bad_tag {}, replayed {}, stale {})",
            self.total(),
            self.untagged,
            self.bad_tag,
            self.replayed,
            self.stale
        )
    }
}

/// Checks tags and counters, per channel.
#[derive(Debug)]
pub struct Verifier {
    key: CommandKey,
    max_age_us: i64,
    last: HashMap<String, i64>,
    counts: AuthCounts,
}

impl Verifier {
    /// `max_age_us`: the oldest counter accepted behind the receiver's wall clock (0: no age
    /// check, only the counter order).
    pub fn new(key: CommandKey, max_age_us: i64) -> Verifier {
        Verifier {
            key,
            max_age_us,
            last: HashMap::new(),
            counts: AuthCounts::default(),
        }
    }

    pub fn counts(&self) -> AuthCounts {
        self.counts
    }

    /// Accepts `msg` (and remembers its counter) or says why not (and counts it).
    pub fn verify<T: Authenticated>(
        &mut self,
        channel: &str,
        msg: &T,
        wall_utime: i64,
    ) -> Result<(), AuthError> {
        let r = self.check(channel, msg, wall_utime);
        match &r {
            Ok(()) => {
                self.last.insert(channel.to_string(), msg.counter());
            }
            Err(e) => match e {
                AuthError::Untagged { .. } => self.counts.untagged += 1,
                AuthError::BadTag { .. } => self.counts.bad_tag += 1,
                AuthError::Replayed { .. } => self.counts.replayed += 1,
                AuthError::Stale { .. } => self.counts.stale += 1,
            },
        }
        r
    }

    fn check<T: Authenticated>(
        &self,
        channel: &str,
        msg: &T,
        wall_utime: i64,
    ) -> Result<(), AuthError> {
        let channel_s = || channel.to_string();
        if msg.tag().is_empty() {
            return Err(AuthError::Untagged {
                channel: channel_s(),
            });
        }
        let expected = mac(&self.key, channel, msg);
        let given = decode_hex32(msg.tag()).ok_or_else(|| AuthError::BadTag {
            channel: channel_s(),
        })?;
        // (constant-time comparison)
        expected
            .verify_slice(&given)
            .map_err(|_| AuthError::BadTag {
                channel: channel_s(),
            })?;
        if let Some(&last) = self.last.get(channel) {
            if msg.counter() <= last {
                return Err(AuthError::Replayed {
                    channel: channel_s(),
                    counter: msg.counter(),
                    last,
                });
            }
        }
        if self.max_age_us > 0 {
            let age_us = wall_utime.saturating_sub(msg.counter());
            if age_us > self.max_age_us {
                return Err(AuthError::Stale {
                    channel: channel_s(),
                    counter: msg.counter(),
                    age_us,
                    max_age_us: self.max_age_us,
                });
            }
        }
        Ok(())
    }
}

fn decode_hex32(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

/// The `--command-key FILE` option of the senders and receivers of robot commands.
#[derive(Debug, Clone, clap::Args)]
pub struct CommandKeyArgs {
    /// Session key for robot commands (64 hex digits, mode 0600; `apprentice up` writes
    /// <logs>/state/command.key). Senders sign ROBOT_COMMAND / GRIPPER_COMMAND with it; the
    /// simulator refuses commands without a valid tag. Without it commands are not
    /// authenticated (a warning says so).
    #[arg(long, value_name = "FILE")]
    pub command_key: Option<PathBuf>,
}

impl CommandKeyArgs {
    pub fn load(&self) -> Result<Option<CommandKey>, KeyError> {
        self.command_key
            .as_deref()
            .map(CommandKey::load)
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd() -> joint_command_t {
        joint_command_t {
            utime: 7,
            plan_id: "p".into(),
            num_joints: 1,
            joint_names: vec!["j1".into()],
            positions: vec![0.5],
            max_velocity: vec![0.0],
            ..Default::default()
        }
    }

    #[test]
    fn signed_commands_verify_once_and_in_order() {
        let key = CommandKey::from_bytes([7; 32]);
        let mut s = Signer::new(key.clone());
        let mut v = Verifier::new(key, DEFAULT_MAX_AGE_US);
        let mut a = cmd();
        s.sign("ROBOT_COMMAND", &mut a, 1_000_000);
        assert_eq!(a.auth_counter, 1_000_000);
        assert_eq!(a.auth_tag.len(), 64);
        let mut b = cmd();
        // the clock did not move: the counter still rises
        s.sign("ROBOT_COMMAND", &mut b, 1_000_000);
        assert_eq!(b.auth_counter, 1_000_001);
        assert_eq!(v.verify("ROBOT_COMMAND", &a, 1_000_100), Ok(()));
        assert_eq!(v.verify("ROBOT_COMMAND", &b, 1_000_100), Ok(()));
        // replay of a
        assert_eq!(
            v.verify("ROBOT_COMMAND", &a, 1_000_100),
            Err(AuthError::Replayed {
                channel: "ROBOT_COMMAND".into(),
                counter: 1_000_000,
                last: 1_000_001
            })
        );
        assert_eq!(v.counts().replayed, 1);
    }

    #[test]
    fn altered_untagged_wrong_key_moved_and_stale_commands_are_refused() {
        let key = CommandKey::from_bytes([1; 32]);
        let mut s = Signer::new(key.clone());
        let mut v = Verifier::new(key, DEFAULT_MAX_AGE_US);
        let mut a = cmd();
        s.sign("ROBOT_COMMAND", &mut a, 10_000_000);
        let mut altered = a.clone();
        altered.positions[0] = 0.6;
        assert_eq!(
            v.verify("ROBOT_COMMAND", &altered, 10_000_000)
                .map_err(|e| e.kind()),
            Err("bad_tag")
        );
        let mut raised = a.clone();
        raised.auth_counter += 1;
        assert_eq!(
            v.verify("ROBOT_COMMAND", &raised, 10_000_000)
                .map_err(|e| e.kind()),
            Err("bad_tag")
        );
        assert_eq!(
            v.verify("ROBOT_COMMAND", &cmd(), 10_000_000)
                .map_err(|e| e.kind()),
            Err("untagged")
        );
        let mut other = Signer::new(CommandKey::from_bytes([2; 32]));
        let mut forged = cmd();
        other.sign("ROBOT_COMMAND", &mut forged, 10_000_000);
        assert_eq!(
            v.verify("ROBOT_COMMAND", &forged, 10_000_000)
                .map_err(|e| e.kind()),
            Err("bad_tag")
        );
        // the tag binds the channel
        assert_eq!(
            v.verify("OTHER_COMMAND", &a, 10_000_000)
                .map_err(|e| e.kind()),
            Err("bad_tag")
        );
        // a receiver that restarted (no last counter) still refuses an old capture
        assert_eq!(
            v.verify("ROBOT_COMMAND", &a, 10_000_000 + DEFAULT_MAX_AGE_US + 1)
                .map_err(|e| e.kind()),
            Err("stale")
        );
        assert_eq!(
            v.counts(),
            AuthCounts {
                untagged: 1,
                bad_tag: 4,
                replayed: 0,
                stale: 1
            }
        );
        assert_eq!(v.verify("ROBOT_COMMAND", &a, 10_000_000), Ok(()));
    }

    #[test]
    fn key_files_are_written_0600_and_loose_ones_refused() {
        let dir = std::env::temp_dir().join(format!("apprentice-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(KEY_FILE);
        let k = CommandKey::write_new(&path).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(CommandKey::load(&path).unwrap(), k);
        // a new session's key differs
        let k2 = CommandKey::write_new(&path).unwrap();
        assert_ne!(k, k2);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(matches!(
            CommandKey::load(&path),
            Err(KeyError::Permissions { mode: 0o644, .. })
        ));
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::fs::write(&path, "abc\n").unwrap();
        let e = CommandKey::load(&path).unwrap_err().to_string();
        assert!(e.contains("expected 64 hex digits"), "{e}");
        std::fs::write(&path, format!("{}zz\n", "0".repeat(62))).unwrap();
        let e = CommandKey::load(&path).unwrap_err().to_string();
        assert!(e.contains("character 63 is not a hex digit"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
