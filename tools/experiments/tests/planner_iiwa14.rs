#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The iiwa14 problem sets: every problem must solve with every reported residual within
//! 1e-6 (m, rad).

use apprentice_contract::{Plan, PlanRequest};
use apprentice_experiments::problem_sets;
use apprentice_experiments::problem_sets::seeded_rng;
use apprentice_planner::{plan, NoClock, REPORT_TOLERANCE};
use apprentice_robot::Robot;

fn solve_all(robot: &Robot, reqs: &[PlanRequest]) -> Vec<Plan> {
    reqs.iter()
        .map(|r| plan(robot, r, &NoClock).unwrap())
        .collect()
}

fn check(name: &str, plans: &[Plan]) {
    let mut worst: f64 = 0.0;
    for (i, p) in plans.iter().enumerate() {
        assert!(p.status.is_solved(), "{name} {i}: {:?}", p.status);
        for r in &p.report.residuals {
            assert!(r.satisfied, "{name} {i}: {r:?}");
            worst = worst.max(r.position_m).max(r.rotation_rad);
        }
    }
    let qps: usize = plans.iter().map(|p| p.report.qp_solves).sum();
    eprintln!(
        "{name}: {} solved, worst residual {worst:.2e}, {qps} QPs",
        plans.len()
    );
    assert!(worst <= REPORT_TOLERANCE);
}

#[test]
fn thirty_random_reachable_pose_targets_solve() {
    let r = Robot::load("iiwa14").unwrap();
    let reqs = problem_sets::pose_targets(&r, 30, &mut seeded_rng(1)).unwrap();
    check("pose", &solve_all(&r, &reqs));
}

#[test]
fn thirty_position_and_two_axis_targets_solve() {
    let r = Robot::load("iiwa14").unwrap();
    let reqs = problem_sets::axis_targets(&r, 30, &mut seeded_rng(2)).unwrap();
    check("axis", &solve_all(&r, &reqs));
}

#[test]
fn ten_straight_line_constant_orientation_segments_solve() {
    let r = Robot::load("iiwa14").unwrap();
    let reqs = problem_sets::line_segments(&r, 10, &mut seeded_rng(3)).unwrap();
    let plans = solve_all(&r, &reqs);
    check("line", &plans);
    // Every knot was checked: 7 optimised knots x (line + limits + velocity) + the goal.
    assert_eq!(plans[0].report.residuals.len(), 7 * 3 + 1);
}
