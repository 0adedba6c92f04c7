//! The task sequencer: steps a learned C-LEARN task model on a robot.
//!
//! [`Sequencer`] is deterministic logic driven by messages and a clock (`now`, microseconds):
//! object poses, robot states, plans, error replies, executor statuses and operator commands are
//! recorded with the `on_*` methods; [`Sequencer::tick`] advances the state machine and returns
//! what to publish ([`Output`]). [`service::run`] is the bus loop of the binary; the lock-step
//! harness of the experiments (`apprentice-experiments`) wires it in-process to the simulator,
//! planner and executor libraries.
//!
//! Per step: build the step's planner request from the task model (object poses taken once, when
//! the task starts; the start is the measured configuration; a move-in-line starts at the
//! measured tool pose) -> PLAN_REQUEST -> wait for the PLAN echoing the request id -> TASK_STEP
//! PREVIEW naming the plan (and, with auto-approval, PLAN_APPROVAL) -> wait for the executor to
//! finish that plan (DONE, or FAILED when the arm settles off the last knot) -> keyframe check:
//! the measured tool poses against the step's learned constraints -> on success the step's
//! gripper commands on GRIPPER_COMMAND, settle, next step. The check comes before the gripper so
//! that a hand closes only where it should.
//!
//! A missed keyframe, an unsolved plan or a refused execution is a failed step. What happens then
//! is [`OperatorMode`]: wait for an operator's SEQUENCER_COMMAND (retry, skip, abort, nudge),
//! the scripted operator of shared autonomy (nudge the missed effector by the observed error, up
//! to `max_nudges`; replan up to `max_retries`), or autonomous (continue as if reached; replan
//! an unsolved step up to `max_retries`, then abort).
//!
//! A nudge moves the commanded tool pose of one effector by a displacement (base frame): a short
//! plan from the measured state to the last plan's commanded end pose + displacement (other
//! arms held), previewed, approved and executed like any other; then the step is checked again.
//!
//! By job:
//! - [`config`]: [`SequencerConfig`], [`OperatorMode`];
//! - `requests`: the task model on this robot as planner requests (steps, nudges, the rest of a
//!   step after a correction, hands kept in place);
//! - `checks`: the keyframe check against the learned constraints, the line watch;
//! - `operator`: the manual, scripted and autonomous decisions, and SEQUENCER_COMMANDs;
//! - `machine`: the phases and their transitions ([`Sequencer`], [`Phase`]);
//! - [`messages`]: what is published and the run's counters;
//! - [`hinge`]: the circle about a held door's hinge a hand keeps (`PlanRequest.circles`);
//! - [`collision`]: a step's `PlanRequest.collision` (scene solids, held objects, the step's
//!   allowed contacts);
//! - [`kin`]: robot state to configuration, its forward kinematics once per state ([`kin::Measured`]).

mod checks;
pub mod collision;
pub mod config;
pub mod hinge;
pub mod kb_fetch;
pub mod kin;
mod machine;
pub mod messages;
mod operator;
mod requests;
pub mod service;

pub use collision::CollisionConfig;
pub use config::{OperatorMode, SequencerConfig};
pub use hinge::HINGE_CIRCLE_TOLERANCE_M;
pub use machine::{worst_violation, Phase, Purpose, Sequencer};
pub use messages::{Counts, KeyframeError, Output};

pub const SERVICE: &str = "apprentice-sequencer";

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SequencerError {
    #[error("robot state: {reason}")]
    BadRobotState { reason: String },
    #[error("unknown frame '{frame}'")]
    UnknownFrame { frame: String },
    #[error("kinematics: {message}")]
    Kinematics { message: String },
    #[error("task model: {message}")]
    Task { message: String },
    #[error("task model is for robot roles {roles:?}, robot '{robot}' maps {mapped:?}")]
    UnmappedRoles {
        robot: String,
        roles: Vec<String>,
        mapped: Vec<String>,
    },
    #[error("request JSON: {message}")]
    Json { message: String },
}
