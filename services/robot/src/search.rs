//! Where robots are found at run time.
//!
//! `--robot NAME` is looked up as `<dir>/NAME/NAME.toml` in, in order:
//!
//! 1. the directories given with `--robots-dir DIR[:DIR...]` ([`set_robots_dirs`], [`RobotsDirArgs`]);
//! 2. the directories of `$APPRENTICE_ROBOTS_DIR` (a list like `PATH`);
//! 3. the nearest `robots/` directory in the current directory or one of its parents (a checkout
//!    of the repository, wherever the binary was built);
//! 4. the nearest `robots/` directory beside the executable or above it (`target/release/apprentice`
//!    in a checkout), or `../share/apprentice/robots` relative to it (an installed binary).
//!
//! Nothing is compiled into the binary: a binary copied elsewhere and run from another directory
//! finds robots through 1 or 2, and the error says so. A directory named in 1 or 2 that does not
//! exist is reported (in the not-found error and by `apprentice robot list`), never skipped
//! silently. A `--robot` value that is a path (a `.toml` file, or a robot directory) is used as is.

use std::ffi::{OsStr, OsString};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

use crate::error::RobotError;

/// Environment variable naming directories of robots (`:`-separated, like `PATH`).
pub const ROBOTS_DIR_ENV: &str = "APPRENTICE_ROBOTS_DIR";

static FLAG_DIRS: RwLock<Vec<PathBuf>> = RwLock::new(Vec::new());

/// Where a search directory came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirSource {
    /// `--robots-dir`.
    Flag,
    /// `$APPRENTICE_ROBOTS_DIR`.
    Env,
    /// The nearest `robots/` at or above the current directory.
    WorkingDir,
    /// The nearest `robots/` at or above the executable's directory, or its `../share`.
    Executable,
}

impl fmt::Display for DirSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DirSource::Flag => "--robots-dir",
            DirSource::Env => ROBOTS_DIR_ENV,
            DirSource::WorkingDir => "at or above the current directory",
            DirSource::Executable => "beside the executable",
        })
    }
}

/// One directory searched for robots.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SearchDir {
    pub path: PathBuf,
    pub source: DirSource,
    pub exists: bool,
}

impl fmt::Display for SearchDir {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}", self.path.display(), self.source)?;
        if !self.exists {
            f.write_str("; does not exist")?;
        }
        f.write_str(")")
    }
}

/// Sets the directories of `--robots-dir` for this process (searched first). Services and the CLI
/// call it once after parsing their arguments.
pub fn set_robots_dirs(dirs: Vec<PathBuf>) {
    if let Ok(mut d) = FLAG_DIRS.write() {
        *d = dirs;
    }
}

/// Splits a `DIR[:DIR...]` list (empty entries dropped).
pub fn parse_dir_list(list: &OsStr) -> Vec<PathBuf> {
    std::env::split_paths(list)
        .filter(|p| !p.as_os_str().is_empty())
        .collect()
}

/// `--robots-dir DIR[:DIR...]`, for a binary's clap arguments: `args.robots.apply()` after parsing.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RobotsDirArgs {
    /// Directories of robots (`<dir>/<name>/<name>.toml`), searched before $APPRENTICE_ROBOTS_DIR
    /// and the `robots/` of a checkout; `:`-separated.
    #[arg(long = "robots-dir", value_name = "DIR[:DIR...]", global = true)]
    pub robots_dir: Option<OsString>,
}

impl RobotsDirArgs {
    /// Makes the directories the first searched in this process, and exports them (prepended to
    /// `$APPRENTICE_ROBOTS_DIR`) to the processes it starts. Call before starting threads.
    pub fn apply(&self) {
        let Some(list) = &self.robots_dir else {
            return;
        };
        let dirs = parse_dir_list(list);
        let mut all = dirs.clone();
        if let Some(env) = std::env::var_os(ROBOTS_DIR_ENV) {
            all.extend(parse_dir_list(&env));
        }
        if let Ok(joined) = std::env::join_paths(&all) {
            // Single-threaded at this point (documented contract of `apply`).
            std::env::set_var(ROBOTS_DIR_ENV, joined);
        }
        set_robots_dirs(dirs);
    }
}

/// The nearest `robots/` directory at or above `start`.
fn nearest_robots_dir(start: &Path) -> Option<PathBuf> {
    start
        .ancestors()
        .map(|a| a.join("robots"))
        .find(|d| d.is_dir())
}

/// Every directory searched, in order, with where it came from (duplicates removed).
pub fn robot_search_dirs() -> Vec<SearchDir> {
    let mut out: Vec<SearchDir> = Vec::new();
    let mut push = |path: PathBuf, source: DirSource| {
        if out.iter().all(|d| d.path != path) {
            let exists = path.is_dir();
            out.push(SearchDir {
                path,
                source,
                exists,
            });
        }
    };
    if let Ok(d) = FLAG_DIRS.read() {
        for p in d.iter() {
            push(p.clone(), DirSource::Flag);
        }
    }
    if let Some(env) = std::env::var_os(ROBOTS_DIR_ENV) {
        for p in parse_dir_list(&env) {
            push(p, DirSource::Env);
        }
    }
    if let Some(d) = std::env::current_dir()
        .ok()
        .and_then(|c| nearest_robots_dir(&c))
    {
        push(d, DirSource::WorkingDir);
    }
    if let Some(exe_dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        if let Some(d) = nearest_robots_dir(&exe_dir) {
            push(d, DirSource::Executable);
        }
        let share = exe_dir.join("../share/apprentice/robots");
        if share.is_dir() {
            push(share, DirSource::Executable);
        }
    }
    out
}

/// A robot found in a search directory, with the TOML that defines it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoundRobot {
    pub name: String,
    pub config: PathBuf,
}

/// Robots in the search directories (each `<dir>/<name>/<name>.toml`), sorted by name; a name
/// found in several directories is the first one's.
pub fn find_robots() -> Vec<FoundRobot> {
    let mut found: Vec<FoundRobot> = Vec::new();
    for dir in robot_search_dirs() {
        let Ok(entries) = std::fs::read_dir(&dir.path) else {
            continue;
        };
        let mut here: Vec<FoundRobot> = entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let config = e.path().join(format!("{name}.toml"));
                config.is_file().then_some(FoundRobot { name, config })
            })
            .filter(|r| found.iter().all(|f| f.name != r.name))
            .collect();
        found.append(&mut here);
    }
    found.sort_by(|a, b| a.name.cmp(&b.name));
    found
}

/// Names of the robots in the search directories, sorted.
pub fn list_robots() -> Vec<String> {
    find_robots().into_iter().map(|r| r.name).collect()
}

/// Finds the TOML file for `--robot <spec>`: a path to a `.toml` file, a path to a robot
/// directory (`<dir>/<dirname>.toml`), or a robot name looked up in [`robot_search_dirs`].
pub fn resolve_robot(spec: &str) -> Result<PathBuf, RobotError> {
    let path = Path::new(spec);
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if path.is_dir() {
        if let Some(name) = path.file_name() {
            let candidate = path.join(format!("{}.toml", name.to_string_lossy()));
            if candidate.is_file() {
                return Ok(candidate);
            }
        }
    }
    let is_name = !spec.is_empty() && !spec.contains(['/', '\\']) && spec != "." && spec != "..";
    let searched = robot_search_dirs();
    if is_name {
        for dir in &searched {
            let candidate = dir.path.join(spec).join(format!("{spec}.toml"));
            if candidate.is_file() {
                return Ok(candidate);
            }
        }
    }
    Err(RobotError::NotFound {
        name: spec.to_string(),
        searched,
    })
}
