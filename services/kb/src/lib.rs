//! `apprentice-kb`: the C-LEARN knowledge base (Pérez-D'Arpino & Shah, sections IV-V).
//!
//! What is learned (demonstrations, KB entries, task models, the constraint catalogue) are
//! contract types (`apprentice_contract`); this crate learns them and stores them.
//!
//! - [`features`], [`kmeans`], [`learn`]: learning a KB entry for (object type, mode).
//! - [`task`]: learning a multi-step task model from one demonstration.
//! - [`store`]: the crash-safe append-only store.
//! - [`service`]: the KB service's request handling, independent of the transport.
//!
//! Randomness and time are inputs: functions that need them take a seeded RNG or a `utime`.

pub mod bus;
pub mod features;
pub mod kmeans;
pub mod learn;
pub mod service;
pub mod store;
pub mod task;

use apprentice_contract::ContractError;
pub use learn::{config_from_toml, learn_entry};
pub use task::{learn_task, TaskConfig};

pub use rand_chacha::ChaCha8Rng;

/// The RNG every randomised function of this crate is driven with, from a seed.
pub fn seeded_rng(seed: u64) -> ChaCha8Rng {
    use rand::SeedableRng;
    ChaCha8Rng::seed_from_u64(seed)
}

/// Errors of the KB library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KbError {
    /// A payload that does not read or hold together (a demonstration, a model).
    #[error(transparent)]
    Contract(#[from] ContractError),
    #[error("no demonstrations given")]
    NoDemos,
    #[error("k-means needs at least k = {k} points, got {points}")]
    TooFewPoints { points: usize, k: usize },
    #[error("point {index} has dimension {found}, expected {expected}")]
    DimensionMismatch {
        index: usize,
        expected: usize,
        found: usize,
    },
    #[error("demonstration {demo} has no (object, mode) label")]
    Unlabelled { demo: String },
    #[error("demonstration {demo} is labelled {found}, expected {expected}")]
    LabelMismatch {
        demo: String,
        expected: String,
        found: String,
    },
    #[error("invalid {what} JSON: {message}")]
    Json { what: String, message: String },
    #[error("invalid learner configuration: {message}")]
    Config { message: String },
    #[error("task demo {demo}: {message}")]
    Task { demo: String, message: String },
    #[error("store {path}: {op}: {message}")]
    Io {
        path: String,
        op: &'static str,
        message: String,
    },
    #[error("store {path}: unsupported schema version {found} (this build reads {supported})")]
    SchemaVersion {
        path: String,
        found: u32,
        supported: u32,
    },
    #[error("no {kind} {key:?}")]
    NotFound { kind: String, key: String },
    /// A demonstration submitted under an id that is stored already (overwrites are explicit:
    /// [`crate::service::KbService::replace_demo`], `apprentice kb import --replace`).
    #[error("ALREADY_EXISTS: {kind} {key:?} is already stored; delete it first or submit with --replace")]
    AlreadyExists { kind: &'static str, key: String },
    #[error("store {path}: not a KB log (bad magic)")]
    BadMagic { path: String },
    #[error(
        "store {path}: the record at offset {offset} is damaged ({reason}); {}; nothing was changed: `apprentice kb repair --store {dir}` keeps a copy of the log and rewrites it with every intact record",
        match next_valid {
            Some(next) => format!(
                "the next intact record is at offset {next}, {records_after} intact records from there on ({damaged_spans} damaged spans, {damaged_bytes} bytes in all)"
            ),
            None => format!("no intact record follows ({damaged_bytes} bytes to the end of the file)"),
        }
    )]
    Corrupt {
        path: String,
        dir: String,
        offset: u64,
        reason: String,
        next_valid: Option<u64>,
        records_after: u64,
        damaged_spans: usize,
        damaged_bytes: u64,
    },
    #[error("store {path} is in use: {} holds its lock {lock}; stop it first (reading commands such as `apprentice kb list --store` need no lock)", match holder { Some(pid) => format!("process {pid}"), None => "another process".to_string() })]
    Locked {
        path: String,
        lock: String,
        holder: Option<u32>,
    },
    #[error("store {path} is open read-only")]
    ReadOnly { path: String },
    /// Learning's work grows with keyframes x clusters (k-means with k = the mean keyframe count
    /// per demo), faster than linearly: one learn is bounded by
    /// [`crate::service::MAX_LEARN_WORK`].
    #[error("TOO_LARGE: learning {entry} would cluster {keyframes} keyframes from {demos} demos into {clusters} clusters ({keyframes} x {clusters} = {work}), more than the limit of {limit} (learning time grows faster than that product); split or thin the demonstrations")]
    TooManyKeyframes {
        entry: String,
        keyframes: usize,
        demos: usize,
        clusters: usize,
        work: usize,
        limit: usize,
    },
    /// A learn stopped at its time budget ([`crate::service::DEFAULT_LEARN_BUDGET`], the KB's
    /// `--learn-budget-s`): nothing is stored, the worker goes on with the next learn.
    #[error("TIMEOUT: learning {entry} ({keyframes} keyframes into {clusters} clusters) stopped after {elapsed_s:.3} s, over the learn budget of {budget_s:.3} s; nothing stored (raise `apprentice-kb --learn-budget-s` or learn from fewer keyframes)")]
    OverBudget {
        entry: String,
        keyframes: usize,
        clusters: usize,
        elapsed_s: f64,
        budget_s: f64,
    },
    #[error("BUSY: {queued} learns queued behind {learning} (queue capacity {capacity}); try again later")]
    Busy {
        learning: String,
        queued: usize,
        capacity: usize,
    },
}
