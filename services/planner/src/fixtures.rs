//! Fixtures shared by the unit tests: a straight line and a request with every term kind.
#![allow(clippy::unwrap_used)]

use apprentice_contract::constraints::{
    AxisLock, AxisRelation, Constraint, FrameRef, GoalFrame, Gripper, Interval, PoseTarget, Tsr,
};
use apprentice_contract::request::{EffectorRequest, KnotConstraint, LineRequest};
use apprentice_contract::{MoveInLine, PlanRequest, Pose, SolverOptions, Weights};
use nalgebra::{UnitQuaternion, Vector3};

/// A line from (0.5, -0.2, 0.4) turned by 3 rad about y to (0.5, 0.2, 0.5).
pub fn line(lateral_tolerance_m: f64, orientation_tolerance_rad: f64) -> LineRequest {
    LineRequest {
        start: Pose::from_parts(
            Vector3::new(0.5, -0.2, 0.4),
            UnitQuaternion::from_euler_angles(0.0, 3.0, 0.0),
        ),
        end: Pose::from_parts(Vector3::new(0.5, 0.2, 0.5), UnitQuaternion::identity()),
        constraint: MoveInLine {
            lateral_tolerance_m,
            orientation_tolerance_rad: Some(orientation_tolerance_rad),
        },
    }
}

/// The pose at `(x, 0, 0.5)`, unrotated.
pub fn at(x: f64) -> Pose {
    Pose::from_parts(Vector3::new(x, 0.0, 0.5), UnitQuaternion::identity())
}

/// iiwa, 4 knots, no duration: effector `flange` (`iiwa_link_ee`, world goal) with a pose target
/// and a perpendicular axis lock and a line from `at(0.4)` to `at(0.5)`; knot constraint `cup`
/// on `iiwa_link_7`: a TSR (position box, yaw bound) at knots 1 and 2, in a fixed goal frame at
/// `at(0.3)` free about an unnormalised z axis.
pub fn request() -> PlanRequest {
    PlanRequest {
        robot: "iiwa14".into(),
        task: String::new(),
        step: 0,
        start: vec![0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
        effectors: vec![EffectorRequest {
            role: "flange".into(),
            ee_frame: "iiwa_link_ee".into(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![
                Constraint::PoseTarget(PoseTarget {
                    pose: at(0.5),
                    position_tolerance_m: 0.01,
                    orientation_tolerance_rad: Some(0.1),
                }),
                Constraint::AxisLock(AxisLock {
                    effector_axis: [0.0, 0.0, 1.0],
                    frame_axis: [1.0, 0.0, 0.0],
                    relation: AxisRelation::Perpendicular,
                    tolerance_rad: 0.1,
                }),
            ],
            nominal_world: at(0.5),
            gripper: Gripper::Open,
            hold: false,
            line: Some(LineRequest {
                start: at(0.4),
                end: at(0.5),
                constraint: MoveInLine {
                    lateral_tolerance_m: 0.01,
                    orientation_tolerance_rad: Some(0.1),
                },
            }),
        }],
        circles: Vec::new(),
        knot_constraints: vec![KnotConstraint {
            target_frame: "cup".into(),
            ee_frame: "iiwa_link_7".into(),
            goal: GoalFrame {
                frame: FrameRef::Fixed { pose: at(0.3) },
                free_axis: Some([0.0, 0.0, 2.0]),
            },
            constraints: vec![Constraint::Tsr(Tsr {
                origin: Pose::IDENTITY,
                ee_offset: Pose::IDENTITY,
                position_bounds_m: [Interval::symmetric(0.05); 3],
                rpy_bounds_rad: [
                    Interval::FREE_ANGLE,
                    Interval::FREE_ANGLE,
                    Interval::symmetric(0.2),
                ],
            })],
            knots: vec![1, 2],
        }],
        num_knots: 4,
        duration_s: None,
        fixed_joints: Vec::new(),
        fixed_groups: Vec::new(),
        balance: None,
        nominal: None,
        weights: Weights::default(),
        options: SolverOptions::default(),
        collision: None,
    }
}

/// `robot` (a legged one) standing at its nominal posture: no goals, balance with a 2 cm margin
/// on all its contacts (the rest as [`request`]).
pub fn standing(robot: &apprentice_robot::Robot) -> PlanRequest {
    PlanRequest {
        robot: robot.name.clone(),
        start: robot.nominal.clone(),
        effectors: Vec::new(),
        knot_constraints: Vec::new(),
        circles: Vec::new(),
        balance: Some(apprentice_contract::Balance {
            margin_m: 0.02,
            contacts: Vec::new(),
        }),
        ..request()
    }
}
