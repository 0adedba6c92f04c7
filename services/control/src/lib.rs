//! `apprentice-control`: the constraint-based reactive controller (eTaSL-style, as in Vergara
//! Perico, De Schutter and Aertbeliën, RA-L 2019).
//!
//! Per tick, one QP over the active joint velocities `q̇`, feature variables `χ̇` (the progress
//! `s` along each path) and one slack per soft row:
//!
//! - soft constraints are first-order task functions `ė = -k e`, rows
//!   `J q̇ + J_χ χ̇ + σ = -k e` with `½ w σ²` in the cost: tool point on a path with progress,
//!   tool orientation, a target pose given per tick, force admittance;
//! - hard constraints are inequalities `ė <= k_h (bound - e)`: joint position limits (as
//!   velocity bounds from the distance to the limit), joint velocity limits, workspace boxes,
//!   the learned C-LEARN TSR boxes and axis-lock cones, and move-in-line tubes (second-order
//!   cones);
//! - a measured contact force above the limit makes the tick return [`Outcome::Stop`].
//!
//! Weights, gains and limits come from a TOML task file ([`TaskConfig`]). The QP is solved by a
//! dense dual active-set solver (Goldfarb-Idnani, the default: warm started from the previous
//! tick's active set, slacks eliminated, line tubes as inscribed polygons) or by Clarabel with a
//! structure fixed at the first tick (`[solver] backend`, [`Backend`]).

mod controller;
pub mod geometry;
pub mod ppca;
mod qp;
pub mod task;

pub use controller::{
    ControlError, Controller, HardKind, Inputs, Outcome, PathProgress, SoftError, SoftKind, Stop,
    TickReport,
};
pub use qp::QpSnapshot;
pub use task::{Backend, TaskConfig, TaskError};
