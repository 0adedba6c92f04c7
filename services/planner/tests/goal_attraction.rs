#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The goal-attraction terms of the cost (`weights.goal_position`, `goal_axis`,
//! `goal_orientation`): inside a learned TSR or axis-lock tolerance the hand goes to the
//! demonstrated mean and the lock's exact direction, where eq. 1 alone leaves it on the face
//! nearest the start.

use apprentice_contract::constraints::{AxisLock, AxisRelation, Constraint, Interval, Tsr};
use apprentice_contract::Pose;
use apprentice_contract::{PlanRequest, Weights};
use apprentice_planner::{plan, NoClock};
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

mod support;

const FLANGE: &str = "iiwa_link_ee";

/// A request whose only constraint is a 10 cm TSR box (orientation free) around a reachable
/// pose `nominal`, 20+ cm from the start; `nominal_world` = that pose.
fn tsr_request(seed: u64) -> (PlanRequest, Pose) {
    let mut req = support::request("pose_targets", seed);
    let Constraint::PoseTarget(t) = req.effectors[0].constraints[0].clone() else {
        panic!("pose target expected")
    };
    let nominal = t.pose;
    let half = 0.05;
    req.effectors[0].constraints = vec![Constraint::Tsr(Tsr {
        origin: Pose::from_parts(nominal.translation(), UnitQuaternion::identity()),
        ee_offset: Pose::IDENTITY,
        position_bounds_m: [Interval {
            lo: -half,
            hi: half,
        }; 3],
        rpy_bounds_rad: [Interval {
            lo: -std::f64::consts::PI,
            hi: std::f64::consts::PI,
        }; 3],
    })];
    req.effectors[0].nominal_world = nominal;
    req.weights = Weights::default(); // the problem sets state eq. 1 alone
    req.options.max_starts = 1;
    (req, nominal)
}

fn final_pose(r: &Robot, q: &[f64]) -> Pose {
    let m = &r.model;
    let mut st = m.new_state();
    m.forward_kinematics(q, &mut st).unwrap();
    let f = m.frame_id(FLANGE).unwrap();
    Pose::from_iso(&st.pose(f).unwrap().to_isometry())
}

fn eq1_only() -> Weights {
    Weights {
        goal_position: 0.0,
        goal_axis: 0.0,
        goal_orientation: 0.0,
        ..Weights::default()
    }
}

#[test]
fn hand_goes_to_the_demonstrated_mean_inside_a_tsr() {
    let r = Robot::load("iiwa14").unwrap();
    let mut centred = Vec::new();
    let mut on_face = Vec::new();
    for seed in 0..5 {
        let (mut req, nominal) = tsr_request(seed);
        req.weights.goal_orientation = 0.0; // orientation is free in this TSR
        let p = plan(&r, &req, &NoClock).unwrap();
        assert!(p.status.is_solved(), "seed {seed}: {:?}", p.status);
        let d = (final_pose(&r, p.q.last().unwrap()).translation() - nominal.translation()).norm();
        centred.push(d);
        req.weights = eq1_only();
        let p = plan(&r, &req, &NoClock).unwrap();
        assert!(p.status.is_solved(), "seed {seed}: {:?}", p.status);
        let d = (final_pose(&r, p.q.last().unwrap()).translation() - nominal.translation()).norm();
        on_face.push(d);
    }
    eprintln!("distance to the mean: attraction {centred:.4?}, eq. 1 alone {on_face:.4?}");
    // With eq. 1 alone the hand stops on the box's boundary (>= 5 cm from its centre along
    // some axis); with the attraction it is within 1 cm of the mean.
    for (c, f) in centred.iter().zip(&on_face) {
        assert!(*c < 0.01, "centred {centred:?}");
        assert!(*f > 0.045, "eq. 1 alone {on_face:?}");
    }
}

#[test]
fn hand_axis_goes_to_the_locks_direction_not_its_edge() {
    let r = Robot::load("iiwa14").unwrap();
    let tol = 0.3;
    let mut with = Vec::new();
    let mut without = Vec::new();
    for seed in 0..5 {
        let (mut req, nominal) = tsr_request(seed);
        // the flange's z axis within 0.3 rad of the nominal's z axis
        let z = nominal.rotation() * Vector3::z();
        req.effectors[0]
            .constraints
            .push(Constraint::AxisLock(AxisLock {
                effector_axis: [0.0, 0.0, 1.0],
                frame_axis: [z.x, z.y, z.z],
                relation: AxisRelation::Parallel,
                tolerance_rad: tol,
            }));
        let dev = |req: &PlanRequest| {
            let p = plan(&r, req, &NoClock).unwrap();
            assert!(p.status.is_solved(), "seed {seed}: {:?}", p.status);
            let e = final_pose(&r, p.q.last().unwrap()).rotation() * Vector3::z();
            e.angle(&z)
        };
        // start orientation: is the lock active at all? (the start's z far from the lock)
        let start_dev = (final_pose(&r, &req.start).rotation() * Vector3::z()).angle(&z);
        if start_dev < tol + 0.05 {
            continue;
        }
        with.push(dev(&req));
        req.weights = eq1_only();
        without.push(dev(&req));
    }
    eprintln!("axis deviation: attraction {with:.4?}, eq. 1 alone {without:.4?}");
    assert!(
        with.len() >= 3,
        "too few seeds with an active lock: {with:?}"
    );
    for (a, b) in with.iter().zip(&without) {
        assert!(*a < 0.03, "with attraction {with:?}");
        assert!(
            (b - tol).abs() < 1e-3,
            "eq. 1 alone ends on the edge: {without:?}"
        );
    }
}

#[test]
fn negative_or_nan_goal_weights_are_rejected() {
    let r = Robot::load("iiwa14").unwrap();
    let (mut req, _) = tsr_request(0);
    req.weights.goal_axis = -1.0;
    let e = plan(&r, &req, &NoClock).unwrap_err();
    assert!(e.to_string().contains("weights.goal_axis"), "{e}");
    req.weights.goal_axis = 1.0;
    req.weights.goal_position = f64::NAN;
    let e = plan(&r, &req, &NoClock).unwrap_err();
    assert!(e.to_string().contains("weights.goal_position"), "{e}");
}
