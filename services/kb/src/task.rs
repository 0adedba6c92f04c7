//! Learning a multi-step task model from one demonstration, and turning it into planner requests.
//!
//! 1. Every window of consecutive demo keyframes (length = an entry's keyframe count) is scored against
//!    every KB entry, every assignment of demo effectors to the entry's roles and every scene object of
//!    the entry's type: RMS Cartesian distance over the ordered keyframe pairs between the demo's
//!    effector positions in the (canonicalised) object frame and the entry's learned mean positions.
//!    A window qualifies when its effectors are open before its last keyframe (a reach), the last
//!    keyframe's gripper state matches the entry's, and the distance is below `match_accept_m`.
//!    Qualifying windows are accepted greedily, lowest distance first, without overlap.
//! 2. Matched keyframes take the entry's learned keyframes (goal frame = the matched object).
//!    Every other keyframe is expressed relative to the previous keyframe of the same effector (or, for
//!    a release near an object, relative to that object), and an effector that does not move holds.
//! 3. A later keyframe with constant orientation whose displacement runs along the hand's approach
//!    axis or the world vertical (a push/pull, a lift, an extraction) gets a move-in-line path
//!    constraint.
//!
//! A [`TaskModel`] names effectors by role only; [`TaskModel::plan_requests`] maps roles to a robot's
//! end-effector frames ([`EffectorMap`]) and resolves frames against the objects' current poses.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::constraints::{
    Constraint, FrameRef, GoalFrame, Gripper, Interval, MoveInLine, PoseTarget, Role, Tsr,
};
use crate::demo::{Demonstration, ObjectState};
use crate::features::keyframe_features;
use crate::geom::{angle_between, Pose};
use crate::learn::{KbEntry, LearnConfig};
use crate::KbError;

/// Task-learning thresholds; every default in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// A window matches an entry when its RMS distance is below this [0.05 m].
    pub match_accept_m: f64,
    /// An effector that moves less than this between keyframes (and turns less than
    /// `hold_rotation_rad`, gripper unchanged) holds [0.01 m].
    pub hold_position_m: f64,
    /// [0.05 rad]
    pub hold_rotation_rad: f64,
    /// Orientation change below which a later keyframe counts as constant-orientation [0.087 rad = 5°].
    pub line_orientation_rad: f64,
    /// Maximum angle between the displacement and the hand's approach axis or the world vertical
    /// for a straight move [0.175 rad = 10°].
    pub line_axis_rad: f64,
    /// Minimum displacement of a move-in-line segment [0.02 m].
    pub line_min_displacement_m: f64,
    /// A release keyframe is anchored to the nearest free object within this horizontal distance
    /// [0.25 m].
    pub place_radius_m: f64,
    /// Pose-target tolerances of later keyframes [0.01 m, 0.05 rad].
    pub later_position_tolerance_m: f64,
    pub later_orientation_tolerance_rad: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            match_accept_m: 0.05,
            hold_position_m: 0.01,
            hold_rotation_rad: 0.05,
            line_orientation_rad: 0.087,
            line_axis_rad: 0.175,
            line_min_displacement_m: 0.02,
            place_radius_m: 0.25,
            later_position_tolerance_m: 0.01,
            later_orientation_tolerance_rad: 0.05,
        }
    }
}

/// One accepted match of a window of the task demo to a KB entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Best distance of a different entry on an overlapping window (the margin of the choice).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub runner_up: Option<(String, f64)>,
}

/// Where a step's constraints came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StepSource {
    /// Learned keyframe `keyframe` of KB entry `entry`.
    Kb { entry: String, keyframe: usize },
    /// Taken from the task demonstration.
    Demo,
    /// The effector stays where it is.
    Hold,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskStep {
    pub demo_keyframe: usize,
    pub effectors: Vec<StepEffector>,
}

/// A robot-independent task model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskModel {
    pub name: String,
    pub roles: Vec<Role>,
    /// Scene objects the model refers to: instance name -> object type.
    pub objects: BTreeMap<String, String>,
    pub matches: Vec<EntryMatch>,
    pub steps: Vec<TaskStep>,
}

struct Candidate {
    entry: usize,
    object: String,
    roles: Vec<Role>,
    start: usize,
    len: usize,
    distance: f64,
}

fn role_assignments(roles: &[Role], n: usize) -> Vec<Vec<Role>> {
    match n {
        1 => roles.iter().map(|r| vec![r.clone()]).collect(),
        2 => {
            let mut out = Vec::new();
            for a in roles {
                for b in roles {
                    if a != b {
                        out.push(vec![a.clone(), b.clone()]);
                    }
                }
            }
            out
        }
        _ => {
            if roles.len() == n {
                vec![roles.to_vec()]
            } else {
                Vec::new()
            }
        }
    }
}

/// RMS distance of demo window `start..start+len` to `entry` (None when the window does not qualify).
fn window_distance(
    demo: &Demonstration,
    entry: &KbEntry,
    object: &str,
    roles: &[Role],
    start: usize,
    cfg: &LearnConfig,
) -> Option<f64> {
    let len = entry.keyframes.len();
    let mut acc = 0.0;
    let mut n = 0usize;
    for j in 0..len {
        let kf = demo.keyframes.get(start + j)?;
        let learned = entry.keyframes.get(j)?;
        for (slot, role) in roles.iter().enumerate() {
            let g = kf.effectors.get(role)?.gripper;
            let want = learned.effectors.get(slot)?.gripper;
            if (j + 1 < len && g != Gripper::Open) || (j + 1 == len && g != want) {
                return None;
            }
        }
        let f = keyframe_features(kf, object, roles, cfg.symmetry_radial_m).ok()?;
        for (slot, rel) in f.relative.iter().enumerate() {
            let mean = learned.effectors.get(slot)?.stats.mean.translation();
            acc += (rel.translation() - mean).norm_squared();
            n += 1;
        }
    }
    (n > 0).then(|| (acc / n as f64).sqrt())
}

fn is_straight(rel: &Pose, prev_world: &Pose, cur_world: &Pose, tc: &TaskConfig) -> bool {
    let d_hand = rel.translation();
    if d_hand.norm() < tc.line_min_displacement_m
        || rel.rotation().angle() > tc.line_orientation_rad
    {
        return false;
    }
    let d_world = cur_world.translation() - prev_world.translation();
    let along = |d: &Vector3<f64>, axis: Vector3<f64>| {
        let a = angle_between(d, &axis);
        a.min(std::f64::consts::PI - a) < tc.line_axis_rad
    };
    along(&d_hand, Vector3::z()) || along(&d_world, Vector3::z())
}

fn pose_target_or_tsr(pose: Pose, pos_tol: f64, rot_tol: f64, tsr_only: bool) -> Constraint {
    if tsr_only {
        Constraint::Tsr(Tsr {
            origin: Pose::from_parts(pose.translation(), nalgebra::UnitQuaternion::identity()),
            ee_offset: Pose::from_parts(Vector3::zeros(), pose.rotation()),
            position_bounds_m: [Interval::symmetric(pos_tol); 3],
            rpy_bounds_rad: [Interval::symmetric(rot_tol); 3],
        })
    } else {
        Constraint::PoseTarget(PoseTarget {
            pose,
            position_tolerance_m: pos_tol,
            orientation_tolerance_rad: Some(rot_tol),
        })
    }
}

/// Learns a task model from one demonstration against the KB `entries`.
pub fn learn_task(
    demo: &Demonstration,
    entries: &[KbEntry],
    cfg: &LearnConfig,
    tc: &TaskConfig,
) -> Result<TaskModel, KbError> {
    demo.validate()?;
    let first = demo.keyframes.first().ok_or_else(|| KbError::EmptyDemo {
        demo: demo.id.clone(),
    })?;
    let roles: Vec<Role> = first.effectors.keys().cloned().collect();
    for (i, kf) in demo.keyframes.iter().enumerate() {
        for r in &roles {
            if !kf.effectors.contains_key(r) {
                return Err(KbError::MissingEffector {
                    demo: demo.id.clone(),
                    keyframe: i,
                    role: r.clone(),
                });
            }
        }
    }
    let objects: BTreeMap<String, String> = first
        .objects
        .iter()
        .map(|(k, o)| (k.clone(), o.object_type.clone()))
        .collect();

    // 1. score every window
    let mut candidates = Vec::new();
    for (ei, entry) in entries.iter().enumerate() {
        let len = entry.keyframes.len();
        if len == 0 || len > demo.keyframes.len() {
            continue;
        }
        for assignment in role_assignments(&roles, entry.roles.len()) {
            for (name, ty) in &objects {
                if *ty != entry.object_type {
                    continue;
                }
                for start in 0..=(demo.keyframes.len() - len) {
                    if let Some(d) = window_distance(demo, entry, name, &assignment, start, cfg) {
                        candidates.push(Candidate {
                            entry: ei,
                            object: name.clone(),
                            roles: assignment.clone(),
                            start,
                            len,
                            distance: d,
                        });
                    }
                }
            }
        }
    }
    candidates.sort_by(|a, b| a.distance.total_cmp(&b.distance));
    let cells = |c: &Candidate| -> BTreeSet<(Role, usize)> {
        c.roles
            .iter()
            .flat_map(|r| (c.start..c.start + c.len).map(move |t| (r.clone(), t)))
            .collect()
    };
    let mut claimed: BTreeSet<(Role, usize)> = BTreeSet::new();
    let mut accepted: Vec<&Candidate> = Vec::new();
    for c in candidates.iter().filter(|c| c.distance < tc.match_accept_m) {
        let cs = cells(c);
        if cs.is_disjoint(&claimed) {
            claimed.extend(cs);
            accepted.push(c);
        }
    }
    accepted.sort_by_key(|c| (c.start, c.roles.clone()));
    let mut matches = Vec::new();
    let mut by_cell: BTreeMap<(Role, usize), (usize, usize, usize, usize)> = BTreeMap::new(); // -> (match, entry, keyframe, slot)
    for (mi, c) in accepted.iter().enumerate() {
        let entry = &entries[c.entry];
        let cs = cells(c);
        let runner_up = candidates
            .iter()
            .filter(|o| entries[o.entry].key() != entry.key() && !cells(o).is_disjoint(&cs))
            .map(|o| (entries[o.entry].key(), o.distance))
            .next();
        matches.push(EntryMatch {
            entry: entry.key(),
            object: c.object.clone(),
            roles: c.roles.clone(),
            first_keyframe: c.start,
            last_keyframe: c.start + c.len - 1,
            distance_m: c.distance,
            runner_up,
        });
        for (slot, r) in c.roles.iter().enumerate() {
            for j in 0..c.len {
                by_cell.insert((r.clone(), c.start + j), (mi, c.entry, j, slot));
            }
        }
    }

    // 2. build the steps
    let ab = cfg.ablation;
    let trajectory = !(ab.drop_cad_trajectory || ab.tsr_only);
    let mut steps = Vec::new();
    for (t, kf) in demo.keyframes.iter().enumerate() {
        let mut effs = Vec::new();
        for role in &roles {
            let Some(state) = kf.effectors.get(role) else {
                continue;
            };
            if let Some(&(mi, ei, j, slot)) = by_cell.get(&(role.clone(), t)) {
                let entry = &entries[ei];
                let learned = entry.keyframes.get(j).and_then(|k| k.effectors.get(slot));
                if let (Some(le), Some(m)) = (learned, matches.get(mi)) {
                    effs.push(StepEffector {
                        role: role.clone(),
                        source: StepSource::Kb {
                            entry: entry.key(),
                            keyframe: j,
                        },
                        goal: GoalFrame {
                            frame: FrameRef::Object {
                                name: m.object.clone(),
                            },
                            free_axis: entry.frame.free_axis,
                        },
                        constraints: le.constraints.clone(),
                        nominal: le.stats.mean,
                        gripper: le.gripper,
                        hold: false,
                        move_in_line: if j > 0 { le.move_in_line.clone() } else { None },
                    });
                    continue;
                }
            }
            let hold = |gripper| StepEffector {
                role: role.clone(),
                source: StepSource::Hold,
                goal: GoalFrame {
                    frame: FrameRef::PreviousKeyframe { role: role.clone() },
                    free_axis: None,
                },
                constraints: Vec::new(),
                nominal: Pose::IDENTITY,
                gripper,
                hold: true,
                move_in_line: None,
            };
            let Some(prev) = t.checked_sub(1).and_then(|p| demo.keyframes.get(p)) else {
                effs.push(hold(state.gripper));
                continue;
            };
            let Some(prev_state) = prev.effectors.get(role) else {
                continue;
            };
            let rel = prev_state.pose.relative(&state.pose);
            if rel.translation().norm() < tc.hold_position_m
                && rel.rotation().angle() < tc.hold_rotation_rad
                && prev_state.gripper == state.gripper
            {
                effs.push(hold(state.gripper));
                continue;
            }
            // release near a free object: anchor to that object
            let mut goal = GoalFrame {
                frame: FrameRef::PreviousKeyframe { role: role.clone() },
                free_axis: None,
            };
            let mut nominal = rel;
            if prev_state.gripper == Gripper::Closed && state.gripper == Gripper::Open {
                let mut best: Option<(f64, &String, &ObjectState)> = None;
                for (name, obj) in &kf.objects {
                    let held = prev.objects.get(name).is_some_and(|o_prev| {
                        let a = prev_state.pose.relative(&o_prev.pose).translation();
                        let b = state.pose.relative(&obj.pose).translation();
                        (a - b).norm() < 0.01 && a.norm() < 0.15
                    });
                    let d = state.pose.translation() - obj.pose.translation();
                    let horizontal = (d.x * d.x + d.y * d.y).sqrt();
                    if !held
                        && horizontal < tc.place_radius_m
                        && best.is_none_or(|b| horizontal < b.0)
                    {
                        best = Some((horizontal, name, obj));
                    }
                }
                if let Some((_, name, obj)) = best {
                    goal = GoalFrame {
                        frame: FrameRef::Object { name: name.clone() },
                        free_axis: obj.symmetry_axis,
                    };
                    nominal = obj.pose.relative(&state.pose);
                }
            }
            let line = (trajectory
                && matches!(goal.frame, FrameRef::PreviousKeyframe { .. })
                && is_straight(&rel, &prev_state.pose, &state.pose, tc))
            .then_some(MoveInLine {
                lateral_tolerance_m: cfg.line_lateral_tolerance_m,
                orientation_tolerance_rad: Some(cfg.line_orientation_tolerance_rad),
            });
            effs.push(StepEffector {
                role: role.clone(),
                source: StepSource::Demo,
                goal,
                constraints: vec![pose_target_or_tsr(
                    nominal,
                    tc.later_position_tolerance_m,
                    tc.later_orientation_tolerance_rad,
                    ab.tsr_only,
                )],
                nominal,
                gripper: state.gripper,
                hold: false,
                move_in_line: line,
            });
        }
        if effs
            .iter()
            .any(|e| !e.hold || Some(e.gripper) != prev_gripper(demo, t, &e.role))
        {
            steps.push(TaskStep {
                demo_keyframe: t,
                effectors: effs,
            });
        }
    }
    if steps.is_empty() {
        return Err(KbError::Task {
            demo: demo.id.clone(),
            message: "no keyframe moves any effector".into(),
        });
    }
    Ok(TaskModel {
        name: demo.task.clone().unwrap_or_else(|| demo.id.clone()),
        roles,
        objects,
        matches,
        steps,
    })
}

fn prev_gripper(demo: &Demonstration, t: usize, role: &Role) -> Option<Gripper> {
    let p = t.checked_sub(1)?;
    demo.keyframes
        .get(p)?
        .effectors
        .get(role)
        .map(|e| e.gripper)
}

/// How a robot realises the model's roles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectorMap {
    pub robot: String,
    pub effectors: BTreeMap<Role, EffectorBinding>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectorBinding {
    /// The robot's end-effector frame (URDF link) for this role.
    pub frame: String,
    /// Pose of that frame in the canonical hand frame (z = approach, y = finger opening) [identity].
    #[serde(default)]
    pub hand_to_ee: Pose,
}

/// Straight-line segment in the world for one effector frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineRequest {
    pub start: Pose,
    pub end: Pose,
    pub constraint: MoveInLine,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectorRequest {
    pub role: Role,
    pub ee_frame: String,
    /// `frame` is `Fixed` (a world pose) after resolution.
    pub goal: GoalFrame,
    /// In the goal frame, for the robot's end-effector frame.
    pub constraints: Vec<Constraint>,
    /// Nominal world pose of the robot's end-effector frame at the goal (θ = 0).
    pub nominal_world: Pose,
    pub gripper: Gripper,
    pub hold: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<LineRequest>,
}

/// One planner request: the segment from the previous step to step `step`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentRequest {
    pub task: String,
    pub robot: String,
    pub step: usize,
    pub effectors: Vec<EffectorRequest>,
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
            Constraint::AxisLock(crate::constraints::AxisLock {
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
    ) -> Result<Vec<SegmentRequest>, KbError> {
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
    ) -> Result<Vec<SegmentRequest>, KbError> {
        let mut current = start.clone();
        // Per role: the offset while it holds, None once it has let go.
        let mut holding: BTreeMap<Role, Option<[f64; 3]>> =
            grasps.iter().map(|(r, g)| (r.clone(), Some(*g))).collect();
        let mut out = Vec::with_capacity(self.steps.len());
        for (si, step) in self.steps.iter().enumerate() {
            let mut effs = Vec::new();
            for e in &step.effectors {
                let binding = map
                    .effectors
                    .get(&e.role)
                    .ok_or_else(|| KbError::UnmappedRole {
                        robot: map.robot.clone(),
                        role: e.role.clone(),
                    })?;
                let missing = |what: String| KbError::Unresolved {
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
