#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The iiwa14 problem sets: every problem must solve with every reported residual within
//! 1e-6 (m, rad).

use apprentice_contract::{Plan, PlanRequest};
use apprentice_experiments::problem_sets;
use apprentice_experiments::problem_sets::seeded_rng;
use apprentice_planner::{plan, plan_with, NoClock, SubproblemSolver, REPORT_TOLERANCE};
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

/// The dense active-set subproblems (the default for two-knot IK: cones by Newton rounds) and
/// Clarabel's (second-order cones by an interior-point method) lead the SQP to the same plans:
/// on 10 pose and 10 axis targets both solve everything, in about as many SQP iterations, with
/// costs within 1e-5 (relative) and final configurations within 2e-3 rad of each other: the
/// SQP stops when a step promises less than 1e-6 of the merit, so two exact subproblem
/// solvers part at that level (measured 2.4e-6 and 1.05e-3 rad, 533 QPs against 586).
#[test]
fn active_set_and_clarabel_subproblems_give_the_same_ik_plans() {
    let r = Robot::load("iiwa14").unwrap();
    let mut reqs = problem_sets::pose_targets(&r, 10, &mut seeded_rng(11)).unwrap();
    reqs.extend(problem_sets::axis_targets(&r, 10, &mut seeded_rng(12)).unwrap());
    let (mut qps_a, mut qps_c, mut worst_q, mut worst_cost) = (0, 0, 0.0f64, 0.0f64);
    for (i, req) in reqs.iter().enumerate() {
        let a = plan_with(&r, req, &NoClock, SubproblemSolver::ActiveSet).unwrap();
        let c = plan_with(&r, req, &NoClock, SubproblemSolver::Clarabel).unwrap();
        assert!(
            a.status.is_solved() && c.status.is_solved(),
            "{i}: {:?} / {:?}",
            a.status,
            c.status
        );
        for res in &a.report.residuals {
            assert!(res.satisfied, "{i}: {res:?}");
        }
        qps_a += a.report.qp_solves;
        qps_c += c.report.qp_solves;
        worst_cost = worst_cost.max((a.report.cost - c.report.cost).abs() / c.report.cost.max(1.0));
        let (qa, qc) = (a.q.last().unwrap(), c.q.last().unwrap());
        for (x, y) in qa.iter().zip(qc) {
            worst_q = worst_q.max((x - y).abs());
        }
    }
    eprintln!("QPs {qps_a} / {qps_c}, cost {worst_cost:.2e}, q {worst_q:.2e}");
    assert!(worst_cost < 1e-5, "costs differ by {worst_cost:e}");
    assert!(
        worst_q < 2e-3,
        "final configurations differ by {worst_q:e} rad"
    );
    assert!(
        qps_a as f64 <= 1.2 * qps_c as f64,
        "active set {qps_a} QPs, Clarabel {qps_c}"
    );
    // Forced onto larger subproblems (8 knots with velocity rows and the line's cones, beyond
    // the default's 32 columns) the dense method solves them too, to the same costs.
    let lines = problem_sets::line_segments(&r, 3, &mut seeded_rng(13)).unwrap();
    for (i, req) in lines.iter().enumerate() {
        let a = plan_with(&r, req, &NoClock, SubproblemSolver::ActiveSet).unwrap();
        let c = plan_with(&r, req, &NoClock, SubproblemSolver::Clarabel).unwrap();
        assert!(a.status.is_solved(), "line {i}: {:?}", a.status);
        let rel = (a.report.cost - c.report.cost).abs() / c.report.cost.max(1.0);
        assert!(
            rel < 1e-5,
            "line {i}: costs {} / {}",
            a.report.cost,
            c.report.cost
        );
    }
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

#[test]
fn five_reaches_past_a_cube_keep_the_margin_along_the_whole_motion() {
    let r = Robot::load("iiwa14").unwrap();
    let reqs = problem_sets::obstacle_reaches(&r, 5, &mut seeded_rng(7)).unwrap();
    let plans = solve_all(&r, &reqs);
    check("obstacle", &plans);
    let margin = problem_sets::OBSTACLE_MARGIN_M;
    for (i, (req, p)) in reqs.iter().zip(&plans).enumerate() {
        let c = req.collision.as_ref().unwrap();
        // With the term: 10 mm from the cube and from itself at every one of 32 configurations
        // per segment (0.1 mm for the linearisation), not only at the knots.
        let (d, pair) =
            problem_sets::motion_clearance(&r, &p.q, &c.objects, c.self_collision, 32).unwrap();
        assert!(d >= margin - 1e-4, "{i}: {:.2} mm ({pair})", d * 1e3);
        // Without it, the same request's plan comes within the margin (the set puts the cube on
        // its path): the term is what moved the motion.
        let mut free = req.clone();
        free.collision = None;
        let fp = plan(&r, &free, &NoClock).unwrap();
        assert!(fp.status.is_solved(), "{i}: {:?}", fp.status);
        let (d, pair) =
            problem_sets::motion_clearance(&r, &fp.q, &c.objects, c.self_collision, 32).unwrap();
        assert!(d < margin, "{i}: free plan {:.2} mm ({pair})", d * 1e3);
    }
}
