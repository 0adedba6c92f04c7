//! C-LEARN skill models (Pérez-D'Arpino & Shah, ICRA 2017): the learned KB entries, multi-step task
//! models, and how a task model becomes planner requests for one robot in one scene.
//!
//! Learning lives in `apprentice-kb`; this module holds what is learned (the JSON stored by the KB
//! and carried in `kb_reply_t.items_json` / `kb_task_model_t.model_json`) and the resolution of a
//! task model into [`SegmentRequest`]s that the sequencer does at run time.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::constraints::{
    AxisLock, Constraint, FrameRef, GoalFrame, Gripper, Interval, MoveInLine, PoseTarget, Role, Tsr,
};
use crate::pose::Pose;
use crate::request::{EffectorRequest, LineRequest, SegmentRequest};
use crate::ContractError;

/// Role name used by single-effector entries, which match any effector of a task demo.
pub const ANY_HAND: &str = "hand";

/// Switches for the paper's Fig. 6 ablation study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Ablation {
    /// Drop CAD posture constraints (axis locks). The orientation they carried is not replaced.
    pub drop_cad_posture: bool,
    /// Drop CAD trajectory constraints (move-in-line segments).
    pub drop_cad_trajectory: bool,
    /// Every keyframe becomes a TSR learned from the spread (positions and roll/pitch/yaw); no axis
    /// locks, no move-in-line.
    pub tsr_only: bool,
}

/// Learner thresholds. Every field has a default (the value in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LearnConfig {
    /// T_TSR: a keyframe gets a TSR when the standard deviation of the effector position along any
    /// object axis exceeds this [0.006 m].
    pub tsr_position_std_m: f64,
    /// T_CAD: an axis pairing becomes a CAD lock when the RMS deviation from exact parallel /
    /// perpendicular over the cluster is below this [0.105 rad = 6°].
    pub cad_rms_rad: f64,
    /// TSR bounds: `[min(mean - f·σ, min - margin), max(mean + f·σ, max + margin)]`, f [3.5].
    pub tsr_sigma_factor: f64,
    /// Position margin added beyond the extreme members [0.005 m].
    pub tsr_margin_m: f64,
    /// Angle margin added beyond the extreme members [0.035 rad = 2°].
    pub tsr_rotation_margin_rad: f64,
    /// Minimum position tolerance of a pose target [0.005 m].
    pub pose_position_tolerance_m: f64,
    /// Minimum orientation tolerance of a pose target [0.05 rad].
    pub pose_orientation_tolerance_rad: f64,
    /// Axis-lock tolerance: max(factor · RMS deviation, minimum); factor [3.0].
    pub cad_tolerance_factor: f64,
    /// Minimum axis-lock tolerance [0.035 rad = 2°].
    pub cad_min_tolerance_rad: f64,
    /// Lateral tolerance of learned move-in-line segments [0.01 m].
    pub line_lateral_tolerance_m: f64,
    /// Orientation tolerance of learned move-in-line segments [0.05 rad].
    pub line_orientation_tolerance_rad: f64,
    /// Off-axis distance above which a symmetric object's frame is canonicalised by the effector
    /// position [0.015 m] (see `features`).
    pub symmetry_radial_m: f64,
    /// k-means++ restarts [10].
    pub kmeans_restarts: usize,
    /// Lloyd iterations per restart [100].
    pub kmeans_max_iter: usize,
    /// Ablation switches [all off].
    pub ablation: Ablation,
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            tsr_position_std_m: 0.006,
            cad_rms_rad: 0.105,
            tsr_sigma_factor: 3.5,
            tsr_margin_m: 0.005,
            tsr_rotation_margin_rad: 0.035,
            pose_position_tolerance_m: 0.005,
            pose_orientation_tolerance_rad: 0.05,
            cad_tolerance_factor: 3.0,
            cad_min_tolerance_rad: 0.035,
            line_lateral_tolerance_m: 0.01,
            line_orientation_tolerance_rad: 0.05,
            symmetry_radial_m: 0.015,
            kmeans_restarts: 10,
            kmeans_max_iter: 100,
            ablation: Ablation::default(),
        }
    }
}

/// Spread of one effector over a cluster, in the goal frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EffectorStats {
    pub mean: Pose,
    pub position_std_m: [f64; 3],
    /// Position bounds relative to the mean position.
    pub position_bounds_m: [Interval; 3],
    /// RMS angle of the members' orientations from the mean.
    pub rotation_rms_rad: f64,
    /// Roll/pitch/yaw bounds of `R_i · R_mean⁻¹`; free where that component's σ exceeds T_CAD.
    pub rpy_bounds_rad: [Interval; 3],
    /// Minimal set of CAD locks found (before ablation).
    pub locks: Vec<AxisLock>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LearnedEffector {
    pub role: Role,
    pub gripper: Gripper,
    pub stats: EffectorStats,
    /// Constraints in the entry's goal frame.
    pub constraints: Vec<Constraint>,
    /// Path constraint on the segment from the previous learned keyframe to this one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_in_line: Option<MoveInLine>,
}

impl LearnedEffector {
    pub fn has_axis_lock(&self) -> bool {
        self.constraints
            .iter()
            .any(|c| matches!(c, Constraint::AxisLock(_)))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LearnedKeyframe {
    /// Most common sequence index of the cluster's members.
    pub sequence_index: usize,
    pub members: usize,
    /// One per entry role, same order.
    pub effectors: Vec<LearnedEffector>,
}

/// A learned (object type, mode) entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KbEntry {
    pub object_type: String,
    pub mode: String,
    /// `["hand"]` for single-effector entries (they match any effector), else the demo roles.
    pub roles: Vec<Role>,
    /// Goal frame of every constraint: the entry object, free about its symmetry axis if it has one.
    pub frame: GoalFrame,
    pub demos: usize,
    pub keyframes: Vec<LearnedKeyframe>,
    pub config: LearnConfig,
}

impl KbEntry {
    pub fn key(&self) -> String {
        format!("{}/{}", self.object_type, self.mode)
    }
}

/// One accepted match of a window of the task demo to a KB entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EntryMatch {
    /// `object_type/mode`.
    pub entry: String,
    /// Scene object instance the entry was bound to.
    pub object: String,
    /// Demo roles, in the entry's role order.
    pub roles: Vec<Role>,
    pub first_keyframe: usize,
    pub last_keyframe: usize,
    pub distance_m: f64,
    /// The best different entry on an overlapping window (the margin of the choice).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub runner_up: Option<RunnerUp>,
}

/// The second-best entry for a matched window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunnerUp {
    /// `object_type/mode`.
    pub entry: String,
    pub distance_m: f64,
}

/// Where a step's constraints came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StepSource {
    /// Learned keyframe `keyframe` of KB entry `entry`.
    Kb { entry: String, keyframe: usize },
    /// Taken from the task demonstration.
    Demo,
    /// The effector stays where it is.
    Hold,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StepEffector {
    pub role: Role,
    pub source: StepSource,
    pub goal: GoalFrame,
    /// In the goal frame; empty for a hold.
    pub constraints: Vec<Constraint>,
    /// Nominal pose in the goal frame (θ = 0), used to chain `PreviousKeyframe` frames.
    pub nominal: Pose,
    pub gripper: Gripper,
    /// The effector keeps its start pose through the segment.
    #[serde(default)]
    pub hold: bool,
    /// Straight-line path constraint on the segment leading to this step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_in_line: Option<MoveInLine>,
}

/// One keyframe of the task: a goal for every role (simultaneous for several effectors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskStep {
    pub demo_keyframe: usize,
    pub effectors: Vec<StepEffector>,
}

/// A robot-independent task model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskModel {
    pub name: String,
    pub roles: Vec<Role>,
    /// Scene objects the model refers to: instance name -> object type.
    pub objects: BTreeMap<String, String>,
    pub matches: Vec<EntryMatch>,
    pub steps: Vec<TaskStep>,
}

/// How a robot realises the model's roles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EffectorMap {
    pub robot: String,
    pub effectors: BTreeMap<Role, EffectorBinding>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EffectorBinding {
    /// The robot's end-effector frame (URDF link) for this role.
    pub frame: String,
    /// Pose of that frame in the canonical hand frame (z = approach, y = finger opening) [identity].
    #[serde(default)]
    pub hand_to_ee: Pose,
}

fn for_ee_frame(c: &Constraint, map: &Pose) -> Constraint {
    match c {
        Constraint::Tsr(t) => Constraint::Tsr(Tsr {
            ee_offset: t.ee_offset.compose(map),
            ..t.clone()
        }),
        Constraint::PoseTarget(p) => Constraint::PoseTarget(PoseTarget {
            pose: p.pose.compose(map),
            ..p.clone()
        }),
        Constraint::AxisLock(a) => {
            let v = map.rotation().inverse() * Vector3::from(a.effector_axis);
            Constraint::AxisLock(AxisLock {
                effector_axis: [v.x, v.y, v.z],
                ..a.clone()
            })
        }
    }
}

impl TaskModel {
    /// Turns the model into one request per step for robot `map`, against the objects' current world
    /// poses `scene` and the hands' current (canonical hand frame) world poses `start`. Each step's
    /// `PreviousKeyframe` frames are chained through the previous step's nominal pose; a sequencer that
    /// re-plans after each segment can call this again with the reached poses.
    pub fn plan_requests(
        &self,
        scene: &BTreeMap<String, Pose>,
        start: &BTreeMap<Role, Pose>,
        map: &EffectorMap,
    ) -> Result<Vec<SegmentRequest>, ContractError> {
        self.plan_requests_holding(scene, start, map, &BTreeMap::new())
    }

    /// [`Self::plan_requests`] for hands that hold an object grasped off the planned grasp:
    /// `grasps[role]` = actual − planned hand position (world) when the gripper closed. While a
    /// role holds (at the first step for the roles in `grasps`, then until a keyframe opens its
    /// gripper) its goal frames (world, fixed or object frames; not the previous keyframe, which
    /// is the real hand already) move by that offset, so that the *held object* goes where the
    /// demonstration put it: a cylinder grasped 8 mm off its axis is pulled out along the bore
    /// axis, not along a line towards the hand's nominal end. Positions only: the offset comes
    /// from position tracking error, and a goal's free axis (a symmetric object) turns about the
    /// moved frame, i.e. about the held object's axis.
    pub fn plan_requests_holding(
        &self,
        scene: &BTreeMap<String, Pose>,
        start: &BTreeMap<Role, Pose>,
        map: &EffectorMap,
        grasps: &BTreeMap<Role, [f64; 3]>,
    ) -> Result<Vec<SegmentRequest>, ContractError> {
        let mut current = start.clone();
        // Per role: the offset while it holds, None once it has let go.
        let mut holding: BTreeMap<Role, Option<[f64; 3]>> =
            grasps.iter().map(|(r, g)| (r.clone(), Some(*g))).collect();
        let mut out = Vec::with_capacity(self.steps.len());
        for (si, step) in self.steps.iter().enumerate() {
            let mut effs = Vec::new();
            for e in &step.effectors {
                let binding =
                    map.effectors
                        .get(&e.role)
                        .ok_or_else(|| ContractError::UnmappedRole {
                            robot: map.robot.clone(),
                            role: e.role.clone(),
                        })?;
                let missing = |what: String| ContractError::Unresolved {
                    step: si,
                    role: e.role.clone(),
                    missing: what,
                };
                let here = *current
                    .get(&e.role)
                    .ok_or_else(|| missing(format!("start pose of {}", e.role)))?;
                let offset = holding.get(&e.role).copied().flatten();
                if e.gripper == Gripper::Open {
                    holding.insert(e.role.clone(), None);
                }
                let shift = |p: Pose| match offset {
                    Some(d) => Pose::from_parts(p.translation() + Vector3::from(d), p.rotation()),
                    None => p,
                };
                let frame_pose = match &e.goal.frame {
                    FrameRef::World => shift(Pose::IDENTITY),
                    FrameRef::Fixed { pose } => shift(*pose),
                    FrameRef::Object { name } => shift(
                        *scene
                            .get(name)
                            .ok_or_else(|| missing(format!("pose of object {name}")))?,
                    ),
                    FrameRef::PreviousKeyframe { role } => *current
                        .get(role)
                        .ok_or_else(|| missing(format!("previous pose of {role}")))?,
                    FrameRef::EntryObject => return Err(missing("entry object binding".into())),
                };
                let hand_world = if e.hold {
                    here
                } else {
                    frame_pose.compose(&e.nominal)
                };
                let c = &binding.hand_to_ee;
                effs.push(EffectorRequest {
                    role: e.role.clone(),
                    ee_frame: binding.frame.clone(),
                    goal: GoalFrame {
                        frame: FrameRef::Fixed { pose: frame_pose },
                        free_axis: e.goal.free_axis,
                    },
                    constraints: e.constraints.iter().map(|k| for_ee_frame(k, c)).collect(),
                    nominal_world: hand_world.compose(c),
                    gripper: e.gripper,
                    hold: e.hold,
                    line: e.move_in_line.clone().map(|constraint| LineRequest {
                        start: here.compose(c),
                        end: hand_world.compose(c),
                        constraint,
                    }),
                });
                current.insert(e.role.clone(), hand_world);
            }
            out.push(SegmentRequest {
                task: self.name.clone(),
                robot: map.robot.clone(),
                step: si,
                effectors: effs,
            });
        }
        Ok(out)
    }

    /// Roles that carry a move-in-line constraint at each step (for reports and tests).
    pub fn move_in_line_steps(&self) -> Vec<(usize, Role)> {
        let mut v = Vec::new();
        for s in &self.steps {
            for e in &s.effectors {
                if e.move_in_line.is_some() {
                    v.push((s.demo_keyframe, e.role.clone()));
                }
            }
        }
        v
    }
}
