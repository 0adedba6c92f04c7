#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Infeasible requests return `Infeasible` naming the violated constraint; malformed ones `Err`;
//! the same request and seed give the same plan.

use apprentice_contract::constraints::{AxisLock, AxisRelation, Constraint, PoseTarget};
use apprentice_contract::Pose;
use apprentice_contract::{PlanRequest, Status};
use apprentice_planner::{plan, NoClock, PlanError};
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

mod support;

fn request(constraints: Vec<Constraint>) -> PlanRequest {
    let mut req = support::request("pose_targets", 9);
    req.effectors[0].constraints = constraints;
    req.options.max_starts = 1;
    req
}

#[test]
fn target_out_of_reach_names_the_pose_target() {
    let r = Robot::load("iiwa14").unwrap();
    let far = Pose::from_parts(Vector3::new(2.0, 0.0, 0.5), UnitQuaternion::identity());
    let req = request(vec![Constraint::PoseTarget(PoseTarget {
        pose: far,
        position_tolerance_m: 0.001,
        orientation_tolerance_rad: None,
    })]);
    let p = plan(&r, &req, &NoClock).unwrap();
    let Status::Infeasible { violated } = &p.status else {
        panic!("{:?}", p.status)
    };
    assert_eq!(violated[0].constraint, "pose_target");
    assert_eq!(violated[0].target_frame, "goal:flange");
    assert_eq!(violated[0].knot, 1);
    // The arm reaches about 0.82 m from the shoulder at z = 0.36: over a metre short.
    assert!(
        violated[0].position_m > 0.9 && violated[0].position_m < 1.3,
        "{:?}",
        violated[0]
    );
    assert!(p.report.penalty_raises >= 4);
}

#[test]
fn contradictory_axis_locks_name_only_axis_locks() {
    let r = Robot::load("iiwa14").unwrap();
    let lock = |axis: [f64; 3]| {
        Constraint::AxisLock(AxisLock {
            effector_axis: [1.0, 0.0, 0.0],
            frame_axis: axis,
            relation: AxisRelation::Parallel,
            tolerance_rad: 0.01,
        })
    };
    let req = request(vec![lock([0.0, 0.0, -1.0]), lock([1.0, 0.0, 0.0])]);
    let p = plan(&r, &req, &NoClock).unwrap();
    let Status::Infeasible { violated } = &p.status else {
        panic!("{:?}", p.status)
    };
    // The l1 penalty puts the whole conflict on one lock or splits it; either way only locks.
    assert!(!violated.is_empty(), "{violated:?}");
    assert!(violated.iter().all(|v| v.constraint == "axis_lock"));
    // 90° apart, 0.01 rad tolerance each: the excesses add up to π/2 - 0.02.
    let sum: f64 = violated.iter().map(|v| v.rotation_rad).sum();
    assert!(
        (sum - (std::f64::consts::FRAC_PI_2 - 0.02)).abs() < 1e-3,
        "{sum}"
    );
}

#[test]
fn malformed_requests_are_errors() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = request(vec![]);
    req.start.pop();
    assert!(matches!(
        plan(&r, &req, &NoClock),
        Err(PlanError::StartLength {
            expected: 7,
            got: 6,
            ..
        })
    ));
    let mut req = request(vec![]);
    req.effectors[0].ee_frame = "no_such_link".into();
    assert!(matches!(
        plan(&r, &req, &NoClock),
        Err(PlanError::UnknownFrame { .. })
    ));
    let mut req = request(vec![]);
    req.robot = "atlas".into();
    assert!(matches!(
        plan(&r, &req, &NoClock),
        Err(PlanError::WrongRobot { .. })
    ));
    let mut req = request(vec![]);
    req.start[3] = 5.0;
    assert!(matches!(
        plan(&r, &req, &NoClock),
        Err(PlanError::StartOutsideLimits { .. })
    ));
    let mut req = request(vec![]);
    req.effectors[0].goal.frame = apprentice_contract::FrameRef::Object { name: "cup".into() };
    assert!(matches!(
        plan(&r, &req, &NoClock),
        Err(PlanError::UnresolvedFrame { .. })
    ));
}

#[test]
fn same_request_and_seed_give_the_same_plan() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("axis_targets", 5);
    req.options.seed = 17;
    let a = plan(&r, &req, &NoClock).unwrap();
    let b = plan(&r, &req, &NoClock).unwrap();
    assert_eq!(a.q, b.q);
    assert_eq!(a.report.history, b.report.history);
}

#[test]
fn fixed_group_stays_at_start_and_timeout_is_reported() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("pose_targets", 6);
    req.effectors[0].constraints.truncate(1);
    req.fixed_joints = vec!["iiwa_joint_7".into()];
    let p = plan(&r, &req, &NoClock).unwrap();
    assert_eq!(p.q[1][6], req.start[6]);
    // A stopwatch already past the budget: Timeout before the first subproblem.
    struct Late;
    impl apprentice_planner::Stopwatch for Late {
        fn elapsed_s(&self) -> f64 {
            1e9
        }
    }
    let p = plan(&r, &req, &Late).unwrap();
    assert_eq!(p.status, Status::Timeout);
    assert_eq!(p.report.qp_solves, 0);
}
