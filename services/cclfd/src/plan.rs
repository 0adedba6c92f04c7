//! A sampled CC-LfD waypoint sequence as planner requests: one [`PlanRequest`] per waypoint,
//! from where the arm is to the waypoint, with the keyframe's conceptual constraints mapped onto
//! the contract's constraint catalogue:
//!
//! | CC-LfD predicate (on the robot) | contract constraint (world frame) |
//! | --- | --- |
//! | `upright` (reference axis within θ of the upright orientation's) | [`AxisLock`], parallel, the reference axis of the effector frame onto the upright orientation's, tolerance θ − [`UPRIGHT_MARGIN_DEG`] |
//! | `height` (distance from the reference along the axis ≥ d) | [`Tsr`] half-space along that axis: `≥ ref + d` (above) or `≤ ref − d` (below; `either` takes the waypoint's side), [`HEIGHT_MARGIN_M`] inside |
//! | `over` / `under` an item with a fixed pose (higher along the axis, within r of its line) | [`Tsr`] box on the item: the square inscribed in the disc of radius r, half-infinite along the axis |
//! | `inside` / `outside` a perimeter | none: refused by name ([`PlanMapError::Unsupported`]) |
//!
//! The goal of each request is the waypoint itself: a [`PoseTarget`] at its forward-kinematics
//! pose plus the waypoint's constraints at the final knot, and the waypoint configuration as the
//! nominal posture. Constraints applied at both the previous waypoint and this one hold at every
//! knot of the segment (a [`KnotConstraint`]): the cup stays upright on the way, not only at the
//! keyframes. Coordinates outside the model's arm joints are held.

use apprentice_contract::cclfd::{Axis, CclfdModel, ConstraintKind, HeightDirection};
use apprentice_contract::{
    AxisLock, AxisRelation, Constraint, EffectorRequest, FrameRef, GoalFrame, Gripper, Interval,
    KnotConstraint, PlanRequest, Pose, PoseTarget, SolverOptions, Tsr, Weights,
};
use apprentice_robot::Robot;

use crate::model::{Arm, Waypoint};
use crate::predicate::PoseState;
use crate::LearnError;

/// Degrees inside the upright threshold the planner aims for (the executed motion between
/// knots and the tracking must not reach the edge).
pub const UPRIGHT_MARGIN_DEG: f64 = 3.0;
/// Metres inside a height bound the planner aims for.
pub const HEIGHT_MARGIN_M: f64 = 0.01;
/// Half-extent (m) standing for "unbounded" in the TSR boxes.
pub const FAR_M: f64 = 10.0;
/// Goal tolerances of the waypoint pose target.
pub const GOAL_POSITION_TOLERANCE_M: f64 = 0.005;
pub const GOAL_ORIENTATION_TOLERANCE_RAD: f64 = 0.05;
/// Tool speed for the segment duration (m/s) and the joint speed (rad/s), whichever is slower;
/// at least [`MIN_DURATION_S`].
pub const TOOL_SPEED_MPS: f64 = 0.15;
pub const JOINT_SPEED_RADPS: f64 = 0.6;
pub const MIN_DURATION_S: f64 = 1.0;

/// Why a keyframe's constraint has no form the planner takes.
#[derive(Debug, thiserror::Error)]
pub enum PlanMapError {
    #[error("constraint {id} ({class}) has no planner form: {reason}")]
    Unsupported {
        id: u32,
        class: String,
        reason: String,
    },
    #[error("waypoint of keyframe {keyframe} names constraint {id}, which the model's config does not define")]
    UnknownConstraint { keyframe: u32, id: u32 },
    #[error("start configuration has {got} coordinates, robot {robot} has {expected}")]
    StartLength {
        robot: String,
        got: usize,
        expected: usize,
    },
    #[error("waypoint of keyframe {keyframe} is outside the joint limits of {robot}")]
    OutsideLimits { keyframe: u32, robot: String },
    #[error(transparent)]
    Learn(#[from] LearnError),
}

fn free_box() -> [Interval; 3] {
    [Interval::symmetric(FAR_M); 3]
}

fn world() -> GoalFrame {
    GoalFrame {
        frame: FrameRef::World,
        free_axis: None,
    }
}

fn axis_vec(a: Axis) -> [f64; 3] {
    let v = a.unit();
    [v.x, v.y, v.z]
}

/// The contract constraint (world frame, on the model's frame) of CC-LfD constraint `id`; `at`:
/// the waypoint's pose (it picks the side of an `either` height).
pub fn to_contract(
    model: &CclfdModel,
    keyframe: u32,
    id: u32,
    at: &PoseState,
) -> Result<Constraint, PlanMapError> {
    let cfg = &model.config;
    let def = cfg
        .constraint(id)
        .ok_or(PlanMapError::UnknownConstraint { keyframe, id })?;
    let unsupported = |reason: String| PlanMapError::Unsupported {
        id,
        class: def.class.clone(),
        reason,
    };
    let robot_only = |item: u32| -> Result<(), PlanMapError> {
        if cfg.is_robot(item) {
            Ok(())
        } else {
            Err(unsupported(format!(
                "it is on item {item}, not the robot: the planner moves the robot's frame only"
            )))
        }
    };
    match def.kind {
        ConstraintKind::Upright {
            item,
            threshold_angle_deg,
            axis,
        } => {
            robot_only(item)?;
            let up = cfg
                .upright_pose(item)
                .ok_or_else(|| unsupported("the robot has no upright_pose".into()))?
                .rotation();
            let dir = up * axis.unit();
            Ok(Constraint::AxisLock(AxisLock {
                effector_axis: axis_vec(axis),
                frame_axis: [dir.x, dir.y, dir.z],
                relation: AxisRelation::Parallel,
                tolerance_rad: (threshold_angle_deg - UPRIGHT_MARGIN_DEG)
                    .max(0.5 * threshold_angle_deg)
                    .to_radians(),
            }))
        }
        ConstraintKind::Height {
            item,
            reference_height,
            threshold_distance,
            direction,
            axis,
        } => {
            robot_only(item)?;
            let i = axis.index();
            let above = match direction {
                HeightDirection::Above => true,
                HeightDirection::Below => false,
                HeightDirection::Either => at.position[i] >= reference_height,
            };
            let mut b = free_box();
            let d = threshold_distance + HEIGHT_MARGIN_M;
            b[i] = if above {
                Interval {
                    lo: reference_height + d,
                    hi: FAR_M,
                }
            } else {
                Interval {
                    lo: -FAR_M,
                    hi: reference_height - d,
                }
            };
            Ok(Constraint::Tsr(Tsr {
                origin: Pose::IDENTITY,
                ee_offset: Pose::IDENTITY,
                position_bounds_m: b,
                rpy_bounds_rad: [Interval::FREE_ANGLE; 3],
            }))
        }
        ConstraintKind::OverUnder {
            above_item,
            below_item,
            threshold_distance,
            axis,
        } => {
            let (other, robot_above) = if cfg.is_robot(above_item) {
                (below_item, true)
            } else if cfg.is_robot(below_item) {
                (above_item, false)
            } else {
                return Err(unsupported(
                    "neither item is the robot: the planner moves the robot's frame only".into(),
                ));
            };
            let pose = cfg
                .item(other)
                .and_then(|it| it.pose.as_ref())
                .ok_or_else(|| unsupported(format!("item {other} has no fixed pose")))?;
            let i = axis.index();
            let half = threshold_distance / std::f64::consts::SQRT_2;
            let mut b = [Interval::symmetric(half); 3];
            b[i] = if robot_above {
                Interval { lo: 0.0, hi: FAR_M }
            } else {
                Interval {
                    lo: -FAR_M,
                    hi: 0.0,
                }
            };
            Ok(Constraint::Tsr(Tsr {
                origin: Pose::from_parts(pose.translation(), nalgebra::UnitQuaternion::identity()),
                ee_offset: Pose::IDENTITY,
                position_bounds_m: b,
                rpy_bounds_rad: [Interval::FREE_ANGLE; 3],
            }))
        }
        ConstraintKind::Perimeter { .. } => Err(unsupported(
            "inside/outside a polygon is not convex in general and the catalogue has no polygon region"
                .into(),
        )),
    }
}

/// The planner request from configuration `start` (every coordinate of `robot`, model order) to
/// waypoint `w`; `prev`: the previous waypoint (its constraints shared with `w` hold at every
/// knot); `step`: the index in the sequence.
pub fn plan_request(
    model: &CclfdModel,
    robot: &Robot,
    start: &[f64],
    prev: Option<&Waypoint>,
    w: &Waypoint,
    step: usize,
    seed: u64,
) -> Result<PlanRequest, PlanMapError> {
    let n = robot.model.lower_limits().len();
    if start.len() != n {
        return Err(PlanMapError::StartLength {
            robot: robot.name.clone(),
            got: start.len(),
            expected: n,
        });
    }
    let mut arm = Arm::new(robot, &model.frame, &model.joints)?;
    let at = arm.pose(&w.q)?.ok_or_else(|| PlanMapError::OutsideLimits {
        keyframe: w.keyframe,
        robot: robot.name.clone(),
    })?;
    let goal_pose = Pose::from_parts(at.position, at.orientation);
    let mut constraints = vec![Constraint::PoseTarget(PoseTarget {
        pose: goal_pose,
        position_tolerance_m: GOAL_POSITION_TOLERANCE_M,
        orientation_tolerance_rad: Some(GOAL_ORIENTATION_TOLERANCE_RAD),
    })];
    for &id in &w.constraints {
        constraints.push(to_contract(model, w.keyframe, id, &at)?);
    }
    let held: Vec<u32> = prev
        .map(|p| {
            p.constraints
                .iter()
                .copied()
                .filter(|c| w.constraints.contains(c))
                .collect()
        })
        .unwrap_or_default();
    let knot_constraints = if held.is_empty() {
        Vec::new()
    } else {
        vec![KnotConstraint {
            target_frame: format!("cclfd:{}", model.name),
            ee_frame: model.frame.clone(),
            goal: world(),
            constraints: held
                .iter()
                .map(|&id| to_contract(model, w.keyframe, id, &at))
                .collect::<Result<_, _>>()?,
            knots: Vec::new(),
        }]
    };
    // The nominal posture: the start with the arm joints at the waypoint.
    let mut nominal = start.to_vec();
    let mut joint_dist: f64 = 0.0;
    for (j, v) in model.joints.iter().zip(&w.q) {
        if let Some(d) = robot.model.dof_index(j) {
            joint_dist = joint_dist.max((nominal[d] - v).abs());
            nominal[d] = *v;
        }
    }
    let start_pose = arm.pose(
        &model
            .joints
            .iter()
            .map(|j| robot.model.dof_index(j).map_or(0.0, |d| start[d]))
            .collect::<Vec<_>>(),
    )?;
    let tool_dist = start_pose.map_or(0.0, |p| (p.position - at.position).norm());
    let duration = (tool_dist / TOOL_SPEED_MPS)
        .max(joint_dist / JOINT_SPEED_RADPS)
        .max(MIN_DURATION_S);
    let fixed_joints = robot_coordinates(robot)
        .into_iter()
        .filter(|c| !model.joints.contains(c))
        .collect();
    Ok(PlanRequest {
        robot: robot.name.clone(),
        task: model.name.clone(),
        step,
        start: start.to_vec(),
        effectors: vec![EffectorRequest {
            role: model.frame.clone(),
            ee_frame: model.frame.clone(),
            goal: world(),
            constraints,
            nominal_world: goal_pose,
            gripper: Gripper::Open,
            hold: false,
            line: None,
        }],
        knot_constraints,
        circles: Vec::new(),
        num_knots: 8,
        duration_s: Some(duration),
        fixed_joints,
        fixed_groups: Vec::new(),
        balance: None,
        nominal: Some(nominal),
        weights: Weights::default(),
        options: SolverOptions {
            seed,
            ..Default::default()
        },
        // The Sawyer's scene geometry is not yet turned into collision objects (issue 18).
        collision: None,
    })
}

/// The robot's coordinate names in model order.
fn robot_coordinates(robot: &Robot) -> Vec<String> {
    robot.model.dofs().iter().map(|d| d.name.clone()).collect()
}
