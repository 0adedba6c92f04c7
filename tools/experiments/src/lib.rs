//! `apprentice-experiments`: the experiment code, kept out of the service libraries (a deployed
//! robot runs the services; this crate reproduces the paper's figures with them).
//!
//! - [`generator`]: synthetic demonstrations of the paper's four tasks with ground truth, and the
//!   scoring of what the KB learns from them (`apprentice demos generate`, `apprentice kb score`).
//! - [`paper`]: the KB and the task models as `apprentice demo` learns them.
//! - [`lockstep`]: the whole loop in one thread: the sequencer, planner, executor and simulator
//!   libraries exchanging the messages their services would, on the simulation clock.
//! - [`push`]: the reactive executor's disturbance experiment (`apprentice experiment push`).
//! - [`problem_sets`]: the planner's seeded benchmark and test problems (`planner-bench`).
//!
//! Randomness and time are inputs: everything here takes a seed or a seeded RNG.

pub mod generator;
pub mod lockstep;
pub mod paper;
pub mod problem_sets;
pub mod push;

/// Errors of the experiment code.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    #[error("unknown paper task {name:?} (expected one of {expected})")]
    UnknownTask { name: String, expected: String },
    #[error("no generating spec for entry {entry:?} keyframe {keyframe} slot {slot}")]
    UnknownSpec {
        entry: String,
        keyframe: usize,
        slot: usize,
    },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error(transparent)]
    Kb(#[from] apprentice_kb::KbError),
}
