#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `options.joint_limit_margin`: the knots after the start keep that far inside the joint
//! limits (room for the reactive executor to command past the plan where the arm tracks short
//! of it); a goal that needs a joint within the margin is solved without it.

use apprentice_contract::constraints::{Constraint, PoseTarget};
use apprentice_contract::PlanRequest;
use apprentice_planner::{plan, NoClock};
use apprentice_robot::Robot;

mod support;

use support::flange;

/// The flange to the pose it has at configuration `goal` (0.5 mm, 0.005 rad), from `start`.
fn to_config(r: &Robot, start: &[f64], goal: &[f64]) -> PlanRequest {
    let mut req = support::request("pose_targets", 1);
    let pose = flange(r, goal);
    req.start = start.to_vec();
    req.effectors[0].constraints = vec![Constraint::PoseTarget(PoseTarget {
        pose,
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: Some(5e-3),
    })];
    req.effectors[0].nominal_world = pose;
    req.num_knots = 6;
    req
}

/// Smallest distance of a knot after the start to a joint limit, and the joint.
fn closest_to_limit(r: &Robot, q: &[Vec<f64>]) -> (f64, usize) {
    let (lo, hi) = (r.model.lower_limits(), r.model.upper_limits());
    let mut best = (f64::INFINITY, 0);
    for k in &q[1..] {
        for (j, v) in k.iter().enumerate() {
            let d = (v - lo[j]).min(hi[j] - v);
            if d < best.0 {
                best = (d, j);
            }
        }
    }
    best
}

#[test]
fn knots_keep_the_margin_inside_the_limits() {
    let r = Robot::load("iiwa14").unwrap();
    // the shoulder 0.054 rad from its 2.0944 rad limit reaches this pose; other configurations
    // reach it with every joint further in
    let goal = [0.3, 2.04, 0.35, -1.2, 0.1, 1.2, 0.3];
    let start = [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0];
    let mut req = to_config(&r, &start, &goal);
    let bare = plan(&r, &req, &NoClock).unwrap();
    assert!(bare.status.is_solved(), "{:?}", bare.status);
    let (d0, j0) = closest_to_limit(&r, &bare.q);
    assert!(
        d0 < 0.1,
        "without the margin joint {j0} stays {d0:.4} rad inside"
    );
    req.options.joint_limit_margin = 0.1;
    let kept = plan(&r, &req, &NoClock).unwrap();
    assert!(kept.status.is_solved(), "{:?}", kept.status);
    let (d, j) = closest_to_limit(&r, &kept.q);
    assert!(
        d >= 0.1 - 1e-9,
        "joint {j} {d:.4} rad from its limit with a 0.1 rad margin"
    );
    let end = flange(&r, kept.q.last().unwrap());
    let want = flange(&r, &goal);
    assert!((end.translation() - want.translation()).norm() <= 5e-4 + 1e-6);
}

#[test]
fn a_goal_needing_a_joint_within_the_margin_is_solved_without_it() {
    let r = Robot::load("iiwa14").unwrap();
    let hi4 = r.model.upper_limits()[3];
    // The elbow alone fixes the shoulder-wrist distance: this pose needs |q4| = hi - 0.03 on
    // every branch, inside a 0.1 rad margin.
    let goal = [0.2, 0.5, -0.1, hi4 - 0.03, 0.2, -0.6, 0.1];
    let start = [0.0, 0.6, 0.0, 1.6, 0.0, -0.95, 0.0];
    let mut req = to_config(&r, &start, &goal);
    req.options.joint_limit_margin = 0.1;
    let p = plan(&r, &req, &NoClock).unwrap();
    assert!(p.status.is_solved(), "{:?}", p.status);
    let q4 = p.q.last().unwrap()[3];
    assert!(
        (q4.abs() - (hi4 - 0.03)).abs() < 0.01,
        "the elbow at {q4:.4}, the goal needs |q4| = {:.4}",
        hi4 - 0.03
    );
    // the margin alone (no fallback) cannot: every knot's elbow is bounded by hi - 0.1
    let (lo, hi) = apprentice_planner::constraints::limits::with_margin(
        r.model.lower_limits(),
        r.model.upper_limits(),
        &start,
        0.1,
        &[],
    );
    assert!((hi[3] - (hi4 - 0.1)).abs() < 1e-12 && lo[3] < -hi4 + 0.1 + 1e-12);
}

#[test]
fn a_margin_out_of_range_is_refused() {
    let r = Robot::load("iiwa14").unwrap();
    for bad in [-0.1, 0.6, f64::NAN] {
        let mut req = support::request("pose_targets", 1);
        req.options.joint_limit_margin = bad;
        let e = plan(&r, &req, &NoClock).unwrap_err().to_string();
        assert!(e.contains("joint_limit_margin"), "{bad}: {e}");
    }
}
