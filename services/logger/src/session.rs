//! What a log says about the session that made it: the metadata record and the attachments.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Metadata keys of the `apprentice.session` record.
pub const KEY_PRODUCT_VERSION: &str = "product_version";
pub const KEY_GIT_REVISION: &str = "git_revision";
pub const KEY_ROBOT: &str = "robot";
pub const KEY_SCENE: &str = "scene";
pub const KEY_SEED: &str = "seed";
pub const KEY_START_UTIME: &str = "start_utime";
pub const KEY_SOURCE: &str = "source";
pub const KEY_FILE_INDEX: &str = "file_index";

/// Attachment media types.
pub const MEDIA_TOML: &str = "application/toml";
pub const MEDIA_URDF: &str = "application/xml";

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("robot '{name}': {source}")]
    Robot {
        name: String,
        #[source]
        source: apprentice_robot::RobotError,
    },
    #[error("scene '{name}': no such file (looked in {})", tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))]
    SceneNotFound { name: String, tried: Vec<PathBuf> },
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Attachment {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// Everything written at the start of every file of a session.
#[derive(Debug, Clone, Default)]
pub struct Session {
    pub product_version: String,
    /// `git rev-parse HEAD` of the checkout, or "unknown".
    pub git_revision: String,
    pub robot: Option<String>,
    pub scene: Option<String>,
    pub seed: Option<u64>,
    pub start_utime: i64,
    /// What produced the log: "bus <url>" or "lcmlog <path>".
    pub source: String,
    /// 0 for the first file of a session, then 1, 2, ... after rotations.
    pub file_index: u32,
    pub attachments: Vec<Attachment>,
}

impl Session {
    /// A session starting at `start_utime` (time is an input).
    pub fn new(start_utime: i64, source: impl Into<String>) -> Session {
        Session {
            product_version: env!("CARGO_PKG_VERSION").to_string(),
            git_revision: git_revision(),
            start_utime,
            source: source.into(),
            ..Session::default()
        }
    }

    pub fn start_ns(&self) -> u64 {
        u64::try_from(self.start_utime)
            .unwrap_or(0)
            .saturating_mul(1000)
    }

    /// Attach the robot's TOML and URDF (`robot/<name>.toml`, `robot/<name>.urdf`).
    pub fn with_robot(mut self, spec: &str) -> Result<Session, SessionError> {
        let robot = apprentice_robot::Robot::load(spec).map_err(|source| SessionError::Robot {
            name: spec.to_string(),
            source,
        })?;
        let name = robot
            .config_path
            .file_stem()
            .map_or_else(|| spec.to_string(), |s| s.to_string_lossy().into_owned());
        let name = if name == "robot" {
            // robots/<name>/robot.toml: name the attachment after the directory.
            robot
                .config_path
                .parent()
                .and_then(|p| p.file_name())
                .map_or(name, |s| s.to_string_lossy().into_owned())
        } else {
            name
        };
        let toml = read(&robot.config_path)?;
        self.attachments.push(Attachment {
            name: format!("robot/{name}.toml"),
            media_type: MEDIA_TOML.into(),
            data: toml,
        });
        self.attachments.push(Attachment {
            name: format!("robot/{name}.urdf"),
            media_type: MEDIA_URDF.into(),
            data: robot.urdf.into_bytes(),
        });
        self.robot = Some(name);
        Ok(self)
    }

    /// Attach a scene file: a path, or a name looked up in `services/perception/scenes/`.
    pub fn with_scene(mut self, spec: &str) -> Result<Session, SessionError> {
        let path = find_scene(spec)?;
        let name = path
            .file_stem()
            .map_or_else(|| spec.to_string(), |s| s.to_string_lossy().into_owned());
        self.attachments.push(Attachment {
            name: format!("scene/{name}.toml"),
            media_type: MEDIA_TOML.into(),
            data: read(&path)?,
        });
        self.scene = Some(name);
        Ok(self)
    }

    /// The key/value pairs of the `apprentice.session` metadata record.
    /// The session a log's `apprentice.session` record describes (the inverse of
    /// [`Session::metadata`]; missing or unparsable keys take their defaults), with the log's
    /// attachments.
    pub fn from_metadata(m: &BTreeMap<String, String>, attachments: Vec<Attachment>) -> Session {
        let get = |k: &str| m.get(k).cloned().unwrap_or_default();
        let opt = |k: &str| m.get(k).filter(|v| v.as_str() != "none").cloned();
        Session {
            product_version: get(KEY_PRODUCT_VERSION),
            git_revision: get(KEY_GIT_REVISION),
            robot: opt(KEY_ROBOT),
            scene: opt(KEY_SCENE),
            seed: opt(KEY_SEED).and_then(|s| s.parse().ok()),
            start_utime: get(KEY_START_UTIME).parse().unwrap_or(0),
            source: get(KEY_SOURCE),
            file_index: get(KEY_FILE_INDEX).parse().unwrap_or(0),
            attachments,
        }
    }

    pub fn metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert(KEY_PRODUCT_VERSION.into(), self.product_version.clone());
        m.insert(KEY_GIT_REVISION.into(), self.git_revision.clone());
        let none = || "none".to_string();
        m.insert(KEY_ROBOT.into(), self.robot.clone().unwrap_or_else(none));
        m.insert(KEY_SCENE.into(), self.scene.clone().unwrap_or_else(none));
        m.insert(
            KEY_SEED.into(),
            self.seed.map_or_else(none, |s| s.to_string()),
        );
        m.insert(KEY_START_UTIME.into(), self.start_utime.to_string());
        m.insert(KEY_SOURCE.into(), self.source.clone());
        m.insert(KEY_FILE_INDEX.into(), self.file_index.to_string());
        m
    }
}

fn read(path: &Path) -> Result<Vec<u8>, SessionError> {
    std::fs::read(path).map_err(|source| SessionError::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn find_scene(spec: &str) -> Result<PathBuf, SessionError> {
    let direct = PathBuf::from(spec);
    let file = format!("{spec}.toml");
    let tried = vec![
        direct.clone(),
        Path::new("services/perception/scenes").join(&file),
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../perception/scenes")
            .join(&file),
    ];
    tried
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| SessionError::SceneNotFound {
            name: spec.to_string(),
            tried,
        })
}

/// `git rev-parse HEAD` of the current directory's checkout, else of the source tree this was
/// built from, else "unknown" (an installed binary far from any checkout).
pub fn git_revision() -> String {
    let dirs = [
        PathBuf::from("."),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")),
    ];
    for d in dirs {
        let out = std::process::Command::new("git")
            .arg("-C")
            .arg(&d)
            .args(["rev-parse", "HEAD"])
            .stderr(std::process::Stdio::null())
            .output();
        if let Ok(o) = out {
            let rev = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if o.status.success() && rev.len() == 40 {
                return rev;
            }
        }
    }
    "unknown".to_string()
}
