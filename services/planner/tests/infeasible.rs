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

/// Out of reach by the reach bound: `Infeasible` before any subproblem (no start, no QP), the
/// trajectory left at the start, the target named with how far it is missed at least and why.
#[test]
fn target_out_of_reach_is_certified_before_any_solve() {
    let r = Robot::load("iiwa14").unwrap();
    let far = Pose::from_parts(Vector3::new(2.0, 0.0, 0.5), UnitQuaternion::identity());
    let mut req = request(vec![Constraint::PoseTarget(PoseTarget {
        pose: far,
        position_tolerance_m: 0.001,
        orientation_tolerance_rad: None,
    })]);
    req.options.max_starts = 3;
    let p = plan(&r, &req, &NoClock).unwrap();
    let Status::Infeasible { violated } = &p.status else {
        panic!("{:?}", p.status)
    };
    assert_eq!(violated.len(), 1, "{violated:?}");
    assert_eq!(violated[0].constraint, "pose_target");
    assert_eq!(violated[0].target_frame, "goal:flange");
    assert_eq!(violated[0].knot, 1);
    // 2.005 m from the shoulder (0, 0, 0.36), which the flange never leaves by more than the
    // sum of the offsets below it (0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045 m).
    let from_shoulder = (2.0f64.powi(2) + 0.14f64.powi(2)).sqrt();
    let reach = 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045;
    assert!(
        (violated[0].position_m - (from_shoulder - reach - 0.001)).abs() < 1e-9,
        "{:?}",
        violated[0]
    );
    assert_eq!(
        violated[0].detail,
        format!(
            "unreachable: target {from_shoulder:.3} m from iiwa_joint_2 (tolerance 0.001 m), the chain reaches {reach:.3} m from it"
        )
    );
    assert_eq!(
        (p.report.starts, p.report.qp_solves, p.report.penalty_raises),
        (0, 0, 0)
    );
    assert!(p.q.iter().all(|q| *q == req.start));
    // The report's residuals are the start's: the target 1.3+ m away there.
    let at_start = p
        .report
        .residuals
        .iter()
        .find(|e| e.constraint == "pose_target")
        .unwrap();
    assert!(at_start.position_m > 1.3, "{at_start:?}");
}

/// A target the stretched-out arm just reaches is exactly at the bound (every offset in one
/// line): not certified, and the solver reaches it.
#[test]
fn target_at_the_edge_of_reach_still_solves() {
    let r = Robot::load("iiwa14").unwrap();
    let m = &r.model;
    let mut q = vec![0.0; 7];
    q[1] = 1.3;
    let mut st = m.new_state();
    m.forward_kinematics(&q, &mut st).unwrap();
    let ee = m.frame_id("iiwa_link_ee").unwrap();
    let p_ee = st.pose(ee).unwrap().translation;
    let shoulder = Vector3::new(0.0, 0.0, 0.36);
    let reach = 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045;
    assert!(((p_ee - shoulder).norm() - reach).abs() < 1e-9);
    let req = request(vec![Constraint::PoseTarget(PoseTarget {
        pose: Pose::from_parts(p_ee, UnitQuaternion::identity()),
        position_tolerance_m: 0.001,
        orientation_tolerance_rad: None,
    })]);
    let p = plan(&r, &req, &NoClock).unwrap();
    assert_eq!(p.status, Status::Solved, "{:?}", p.report.history.last());
    assert_eq!(p.report.starts, 1);
    assert!(p.report.qp_solves < 60, "{}", p.report.qp_solves);
    assert!(p.report.max_position_m <= 1e-6);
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
