//! Checks of the measured robot against the step: the keyframe check after a motion (the measured
//! tool poses against the step's learned constraints, or against the plan's last knot where the
//! step gives none) and the line watch while a move-in-line runs.

use crate::config::SequencerConfig;
use crate::kin::Measured;
use apprentice_contract::{FrameRef, MoveInLine, Pose, SegmentRequest};
use apprentice_lcmtypes::apprentice::plan_t;
use apprentice_robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// One effector at the keyframe check.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EffectorError {
    /// Its tool frame.
    pub frame: String,
    pub position_m: f64,
    pub angle_rad: f64,
    /// Target − measured position (base frame).
    pub offset: [f64; 3],
}

/// Planned end pose (FK of the plan's last knot) of every effector frame of `seg`: the plan's
/// joints at their last knot, the other coordinates as in `base`.
pub(crate) fn planned_targets(
    robot: &Robot,
    base: &[f64],
    plan: &plan_t,
    seg: Option<&SegmentRequest>,
) -> BTreeMap<String, Pose> {
    let mut targets = BTreeMap::new();
    let Some(last) = plan.q.last() else {
        return targets;
    };
    let mut q = base.to_vec();
    for (n, v) in plan.joint_names.iter().zip(last) {
        if let Some(i) = robot.model.dof_index(n) {
            q[i] = *v;
        }
    }
    let (Ok(at_knot), Some(seg)) = (Measured::new(robot, q), seg) else {
        return targets;
    };
    for e in &seg.effectors {
        if let Ok(p) = at_knot.pose(robot, &e.ee_frame) {
            targets.insert(e.ee_frame.clone(), p);
        }
    }
    targets
}

/// Per target frame (in frame order): the measured pose against the planned one.
pub(crate) fn keyframe_errors(
    robot: &Robot,
    measured: Option<&Measured>,
    targets: &BTreeMap<String, Pose>,
) -> Vec<EffectorError> {
    let Some(measured) = measured else {
        return Vec::new();
    };
    targets
        .iter()
        .filter_map(|(frame, target)| {
            let p = measured.pose(robot, frame).ok()?;
            let d = target.translation() - p.translation();
            Some(EffectorError {
                frame: frame.clone(),
                position_m: d.norm(),
                angle_rad: p.rotation().angle_to(&target.rotation()),
                offset: [d.x, d.y, d.z],
            })
        })
        .collect()
}

/// The worst of `errors`: the largest position error (its frame and offset), with the largest
/// angle of all.
pub(crate) fn worst(errors: &[EffectorError]) -> EffectorError {
    let none = EffectorError {
        frame: String::new(),
        position_m: 0.0,
        angle_rad: 0.0,
        offset: [0.0; 3],
    };
    errors.iter().fold(none, |acc, e| {
        if e.position_m > acc.position_m
            || e.angle_rad > acc.angle_rad && e.position_m >= acc.position_m
        {
            EffectorError {
                frame: e.frame.clone(),
                position_m: e.position_m.max(acc.position_m),
                angle_rad: e.angle_rad.max(acc.angle_rad),
                offset: e.offset,
            }
        } else {
            EffectorError {
                angle_rad: acc.angle_rad.max(e.angle_rad),
                ..acc
            }
        }
    })
}

/// True when `seg` only holds `ee_frame` where it is, with no learned constraint: the step asks
/// nothing of that hand, so where the tracking error left it is no miss (a torso turning for
/// the other hand moved it 1-2 cm and cost three nudges per trial).
pub(crate) fn idle(seg: Option<&SegmentRequest>, ee_frame: &str) -> bool {
    seg.is_some_and(|s| {
        s.effectors
            .iter()
            .any(|e| e.ee_frame == ee_frame && e.hold && e.constraints.is_empty())
    })
}

/// How far (m, rad) the measured pose of `ee_frame` lies outside the learned constraints `seg`
/// gives it, at the best angle about the goal's free axis (1° samples); None when it gives none.
pub(crate) fn learned_violation(
    robot: &Robot,
    measured: Option<&Measured>,
    seg: Option<&SegmentRequest>,
    ee_frame: &str,
) -> Option<(f64, f64)> {
    let measured = measured?;
    let e = seg?
        .effectors
        .iter()
        .find(|e| e.ee_frame == ee_frame && !e.constraints.is_empty())?;
    let FrameRef::Fixed { pose: frame } = &e.goal.frame else {
        return None;
    };
    let measured = measured.pose(robot, ee_frame).ok()?;
    let at = |theta: f64| {
        let f = match e.goal.free_axis {
            Some(a) => {
                let axis = nalgebra::Unit::new_normalize(Vector3::from(a));
                frame.compose(&Pose::from_parts(
                    Vector3::zeros(),
                    UnitQuaternion::from_axis_angle(&axis, theta),
                ))
            }
            None => *frame,
        };
        let rel = f.relative(&measured);
        e.constraints.iter().fold((0.0f64, 0.0f64), |(m, r), c| {
            let res = c.residual(&rel);
            (m.max(res.position_m), r.max(res.rotation_rad))
        })
    };
    if e.goal.free_axis.is_none() {
        return Some(at(0.0));
    }
    (0..360)
        .map(|k| at((k as f64).to_radians()))
        .min_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)))
}

/// The effectors of `errors` that missed the keyframe: outside the step's learned constraints
/// (what the demonstrations allowed) by more than the tolerances; an effector without
/// constraints is held to the plan's knot, unless the step only holds it.
pub(crate) fn missed<'a>(
    cfg: &SequencerConfig,
    robot: &Robot,
    measured: Option<&Measured>,
    seg: Option<&SegmentRequest>,
    errors: &'a [EffectorError],
) -> Vec<&'a EffectorError> {
    errors
        .iter()
        .filter(
            |e| match learned_violation(robot, measured, seg, &e.frame) {
                Some((m, r)) => m > cfg.keyframe_tolerance_m || r > cfg.keyframe_tolerance_rad,
                None if idle(seg, &e.frame) => false,
                None => {
                    e.position_m > cfg.keyframe_tolerance_m
                        || e.angle_rad > cfg.keyframe_tolerance_rad
                }
            },
        )
        .collect()
}

/// A hand off its move-in-line.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LineOff {
    /// Its tool frame.
    pub frame: String,
    /// The way back to the line (its closest point), base frame.
    pub back: Vector3<f64>,
    /// The line's orientation, and the hand's angle to it.
    pub rotation: UnitQuaternion<f64>,
    pub turn: f64,
    /// How far past the watch limit (> 1).
    pub over: f64,
}

/// The hand of `seg` furthest past `fraction` of its line's lateral or orientation tolerance
/// (position off the line, and orientation off the line's: a held cylinder tilted by 0.02 rad
/// swings its far end 2-3 mm further towards the wall than the hand); None when every hand is
/// within.
pub(crate) fn line_off(
    robot: &Robot,
    measured: &Measured,
    seg: &SegmentRequest,
    fraction: f64,
) -> Option<LineOff> {
    let mut worst: Option<LineOff> = None;
    for e in &seg.effectors {
        let Some(line) = &e.line else {
            continue;
        };
        let Ok(pose) = measured.pose(robot, &e.ee_frame) else {
            continue;
        };
        let p = pose.translation();
        let back = MoveInLine::closest_point(&line.start, &line.end, &p) - p;
        let turn = pose.rotation().angle_to(&line.start.rotation());
        let over = (back.norm() / (fraction * line.constraint.lateral_tolerance_m)).max(
            line.constraint
                .orientation_tolerance_rad
                .map_or(0.0, |tol| turn / (fraction * tol)),
        );
        if over > 1.0 && worst.as_ref().is_none_or(|w| over > w.over) {
            worst = Some(LineOff {
                frame: e.ee_frame.clone(),
                back,
                rotation: line.start.rotation(),
                turn,
                over,
            });
        }
    }
    worst
}
