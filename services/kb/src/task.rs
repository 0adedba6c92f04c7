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
//!    a release near an object and the keyframe that carries the held object there, relative to that
//!    object), and an effector that does not move holds.
//! 3. A later keyframe with constant orientation whose displacement runs along the hand's approach
//!    axis or the world vertical (a push/pull, a lift, an extraction) gets a move-in-line path
//!    constraint.
//!
//! A [`TaskModel`] names effectors by role only; [`TaskModel::plan_requests`] maps roles to a robot's
//! end-effector frames ([`EffectorMap`]) and resolves frames against the objects' current poses.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::features::keyframe_features;
use crate::KbError;
use apprentice_contract::clearn::{
    EntryMatch, KbEntry, LearnConfig, RunnerUp, StepEffector, StepSource, TaskModel, TaskStep,
};
use apprentice_contract::constraints::{
    Constraint, FrameRef, GoalFrame, Gripper, Interval, MoveInLine, PoseTarget, Role, Tsr,
};
use apprentice_contract::demo::{Demonstration, EffectorState, Keyframe, ObjectState};
use apprentice_contract::pose::{angle_between, Pose};
use apprentice_contract::ContractError;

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

/// The free object a hand releases near, from keyframe `prev` (gripper closed) to `kf` (open):
/// the nearest within `place_radius_m` horizontally of the hand that is not the object it held
/// (the one that kept its place relative to the hand).
fn release_anchor<'a>(
    prev: &Keyframe,
    prev_state: &EffectorState,
    kf: &'a Keyframe,
    state: &EffectorState,
    tc: &TaskConfig,
) -> Option<(&'a String, &'a ObjectState)> {
    let mut best: Option<(f64, &String, &ObjectState)> = None;
    for (name, obj) in &kf.objects {
        let held = prev.objects.get(name).is_some_and(|o_prev| {
            let a = prev_state.pose.relative(&o_prev.pose).translation();
            let b = state.pose.relative(&obj.pose).translation();
            (a - b).norm() < 0.01 && a.norm() < 0.15
        });
        let d = state.pose.translation() - obj.pose.translation();
        let horizontal = (d.x * d.x + d.y * d.y).sqrt();
        if !held && horizontal < tc.place_radius_m && best.is_none_or(|b| horizontal < b.0) {
            best = Some((horizontal, name, obj));
        }
    }
    best.map(|(_, name, obj)| (name, obj))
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
    let first = demo
        .keyframes
        .first()
        .ok_or_else(|| ContractError::EmptyDemo {
            demo: demo.id.clone(),
        })?;
    let roles: Vec<Role> = first.effectors.keys().cloned().collect();
    for (i, kf) in demo.keyframes.iter().enumerate() {
        for r in &roles {
            if !kf.effectors.contains_key(r) {
                return Err(ContractError::MissingEffector {
                    demo: demo.id.clone(),
                    keyframe: i,
                    role: r.clone(),
                }
                .into());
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
            .map(|o| RunnerUp {
                entry: entries[o.entry].key(),
                distance_m: o.distance,
            })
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
            // A release near a free object, and the carry that ends where the next keyframe
            // releases (the drop over the container): anchored to that object. Relative to the
            // previous keyframe, the carry's translation (40 cm to the container) would turn with
            // the hand's spin about the held cylinder's axis, which the side grasp leaves free:
            // a grasp 50 degrees off the demo's put the goal at the torso (issue 18).
            let mut goal = GoalFrame {
                frame: FrameRef::PreviousKeyframe { role: role.clone() },
                free_axis: None,
            };
            let mut nominal = rel;
            let next = demo.keyframes.get(t + 1);
            let releases_next = next.and_then(|n| n.effectors.get(role)).is_some_and(|n| {
                let r = state.pose.relative(&n.pose);
                state.gripper == Gripper::Closed
                    && n.gripper == Gripper::Open
                    && r.translation().norm() < tc.hold_position_m
                    && r.rotation().angle() < tc.hold_rotation_rad
            });
            let anchor = if prev_state.gripper == Gripper::Closed && state.gripper == Gripper::Open
            {
                release_anchor(prev, prev_state, kf, state, tc)
            } else if let (true, Some(n)) = (releases_next, next) {
                n.effectors
                    .get(role)
                    .and_then(|ns| release_anchor(kf, state, n, ns, tc))
                    .and_then(|(name, _)| kf.objects.get_key_value(name))
            } else {
                None
            };
            if let Some((name, obj)) = anchor {
                goal = GoalFrame {
                    frame: FrameRef::Object { name: name.clone() },
                    free_axis: obj.symmetry_axis,
                };
                nominal = obj.pose.relative(&state.pose);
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
