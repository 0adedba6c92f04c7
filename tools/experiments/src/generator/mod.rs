//! Synthetic teleoperation-like keyframe demonstrations of the paper's four tasks, with ground
//! truth, and the scores of what the KB learns from them. Split by job:
//!
//! - [`specs`]: the four tasks and the six KB entries as generating specs with their truth;
//! - [`synthesis`]: demonstrations drawn from the specs under a noise model;
//! - [`scoring`]: learned entries and task models against the truth.

pub mod scoring;
pub mod specs;
pub mod synthesis;

pub use scoring::{score_entry, score_task, EntryScore, TaskScore};
pub use specs::{
    entry_specs, EffectorSpec, EntrySpec, MatchTruth, PaperTask, RotationSpec, TaskTruth,
};
pub use synthesis::{
    generate, generate_entry_demos, generate_task_demo, sample_effector, Generated, GroundTruth,
    NoiseModel,
};
