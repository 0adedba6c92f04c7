//! `apprentice-contract`: the skill contract every service and tool shares (floor 1 of the
//! workspace, above the bus runtime and the generated LCM types, below every service).
//!
//! - [`pose`]: [`Pose`] with one quaternion convention for every JSON a person or peer reads or
//!   writes (named components `{"w", "x", "y", "z"}`, unit within 1e-3, arrays refused).
//! - [`constraints`]: the C-LEARN constraint catalogue (TSR, CAD axis lock, pose target,
//!   move-in-line) with residuals in metres and radians.
//! - [`demo`]: keyframe demonstrations as an operator records them.
//! - [`clearn`]: learned KB entries and task models, and their resolution into planner requests.
//! - [`cclfd`]: CC-LfD keyframe models and the task's constraint definitions.
//! - [`ppca`]: PPCA path models `f(s, χ) = W(s) χ + b(s)` and their evaluation.
//! - [`skill`]: [`SkillModel`], the tagged union of skill-model families.
//! - [`request`]: [`PlanRequest`] and its parts.
//! - [`report`]: the planner's [`Plan`], [`Status`] and residual [`Report`].
//! - [`schema`]: the JSON payloads carried inside LCM messages and their JSON Schemas (committed
//!   under `lcmtypes/schemas/`, drift-checked).
//!
//! Every type here is plain data with serde and `schemars` derives; logic is limited to what the
//! data means (residuals, frame resolution, validation).

pub mod cclfd;
pub mod clearn;
pub mod collision;
pub mod constraints;
pub mod demo;
mod error;
pub mod pose;
pub mod ppca;
pub mod report;
pub mod request;
pub mod schema;
pub mod skill;

pub use cclfd::CclfdModel;
pub use clearn::{EffectorBinding, EffectorMap, KbEntry, LearnConfig, TaskModel, TaskStep};
pub use collision::{AllowedContact, CollisionObject, CollisionRequest, CollisionShape};
pub use constraints::{
    AxisLock, AxisRelation, Constraint, FrameRef, GoalFrame, Gripper, Interval, MoveInLine,
    PoseTarget, Residual, Role, Tsr,
};
pub use demo::{DemoLabel, Demonstration, EffectorState, Keyframe, ObjectState};
pub use error::ContractError;
pub use pose::{Pose, Quat};
pub use ppca::{PpcaModel, PpcaModelRows, PpcaPlan};
pub use report::{Plan, PlanReport, Report, ResidualEntry, SqpIteration, Status};
pub use request::{
    Balance, CircleConstraint, EffectorRequest, KnotConstraint, LineRequest, PlanRequest,
    SegmentRequest, SolverOptions, Weights,
};
pub use skill::SkillModel;
