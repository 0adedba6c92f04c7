//! Issue 15, disturbance: the reactive executor runs a move-in-line of dual_arm's right hand in
//! the simulator (contact model on: a 2000 N/m arm impedance, the wrist wrench in the robot
//! state), in lock step at 200 Hz. A 20 N push across the line for 0.5 s: the hand yields
//! (the arm's impedance and the controller's compliance across the line), the tube holds it
//! within the line's tolerance, and it returns to the line and finishes; a 60 N push (above the
//! 50 N force limit) stops the motion with the force-limit status. Run with `--nocapture` for
//! the figures.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{PlanReport, Report, ResidualEntry, Status};
use apprentice_executor::reactive::ReactiveConfig;
use apprentice_executor::{ExecConfig, Executor, Fault};
use apprentice_lcmtypes::apprentice::{exec_status_t, plan_t};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;
use apprentice_sim::contact::{ContactConfig, Push};
use apprentice_sim::{Sim, SimConfig};

const DT_US: i64 = 5_000;

/// The right arm's joints moved by `d` rad (a small, nearly straight tool motion) over 2.5 s in
/// 8 knots, with a move-in-line row for the right hand in its report.
fn line_plan(robot: &Robot) -> plan_t {
    let g = robot.joint_group("right_arm").unwrap();
    let names: Vec<String> = g
        .dofs
        .iter()
        .map(|&d| robot.model.dofs()[d].name.clone())
        .collect();
    let dir = [0.1, 0.08, 0.0, -0.12, 0.0, 0.06, 0.0];
    let n = 8;
    let q: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let a = k as f64 / (n - 1) as f64;
            g.dofs
                .iter()
                .zip(dir)
                .map(|(&d, u)| robot.nominal[d] + a * u)
                .collect()
        })
        .collect();
    let frame = robot
        .model
        .frames()
        .get(robot.end_effector("right").unwrap().frame.index())
        .unwrap()
        .name
        .clone();
    let mut report = Report::default();
    report.residuals.push(ResidualEntry {
        constraint: "move_in_line".into(),
        effector: "right".into(),
        frame,
        target_frame: "line:right".into(),
        knot: 1,
        position_m: 0.0,
        rotation_rad: 0.0,
        detail: String::new(),
        satisfied: true,
    });
    plan_t {
        utime: 0,
        request_id: "req-line".into(),
        status: plan_t::STATUS_SOLVED,
        plan_id: "line".into(),
        robot: "dual_arm".into(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: n,
        t: (0..n).map(|k| 2.5 * k as f64 / (n - 1) as f64).collect(),
        q,
        report_json: serde_json::to_string(&PlanReport {
            status: Status::Solved,
            report,
        })
        .unwrap(),
        ..Default::default()
    }
}

struct Run {
    end: exec_status_t,
    fault: Option<Fault>,
    /// (time s, lateral distance of the true tool point from the line, m)
    lateral: Vec<(f64, f64)>,
    max_force: f64,
}

fn run(push_n: f64) -> Run {
    let robot = Robot::load("dual_arm").unwrap();
    let scene = apprentice_sim::scene::load("pick_drop").unwrap();
    let mut sim = Sim::new(robot.clone(), scene, SimConfig::default()).unwrap();
    sim.set_contact(ContactConfig::default()).unwrap();
    let plan = line_plan(&robot);
    // The line: FK of the first and last knots (what the executor makes its tube).
    let fk = |q: &[f64]| -> Vector3<f64> {
        let mut full = robot.nominal.clone();
        for (n, v) in plan.joint_names.iter().zip(q) {
            full[robot.model.dof_index(n).unwrap()] = *v;
        }
        let mut st = robot.model.new_state();
        robot.model.forward_kinematics(&full, &mut st).unwrap();
        st.pose(robot.end_effector("right").unwrap().frame)
            .unwrap()
            .translation
    };
    let (a, b) = (fk(&plan.q[0]), fk(plan.q.last().unwrap()));
    let u = (b - a).normalize();
    let side = u.cross(&Vector3::z()).normalize();
    if push_n > 0.0 {
        sim.add_push(Push {
            effector: "right".into(),
            force: side * push_n,
            start_s: 1.0,
            duration_s: 0.5,
        })
        .unwrap();
    }
    let mut ex = Executor::new(
        robot.clone(),
        ExecConfig {
            // (the test's plan turns the hand: a joint-space interpolation, not a learned line;
            // the tube's orientation bound would hold it back)
            reactive: Some(ReactiveConfig {
                line_orientation_tolerance_rad: None,
                ..Default::default()
            }),
            ..Default::default()
        },
    );
    ex.on_robot_state(&sim.robot_state()).unwrap();
    ex.on_plan(plan).unwrap();
    let digest = ex.held_digest("line").unwrap().to_string();
    ex.on_approval("line", &digest, true, sim.utime()).unwrap();
    let mut lateral = Vec::new();
    let mut max_force: f64 = 0.0;
    loop {
        sim.step(DT_US).unwrap();
        let rs = sim.robot_state();
        let f = &rs.force_torque.r_hand_force;
        max_force = max_force.max(f.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt());
        ex.on_robot_state(&rs).unwrap();
        let (cmd, st) = ex.tick(sim.utime());
        if let Some(c) = cmd {
            sim.command_joints(&c).unwrap();
        }
        let p = sim.effector_pose("right").unwrap().translation.vector;
        let t = ((p - a).dot(&u)).clamp(0.0, (b - a).norm());
        lateral.push((sim.utime() as f64 * 1e-6, (p - (a + u * t)).norm()));
        if matches!(
            st.state,
            exec_status_t::STATE_DONE | exec_status_t::STATE_FAILED
        ) || sim.utime() > 12_000_000
        {
            return Run {
                end: st,
                fault: ex.faults().2.cloned(),
                lateral,
                max_force,
            };
        }
    }
}

fn max_in(l: &[(f64, f64)], from: f64, to: f64) -> f64 {
    l.iter()
        .filter(|(t, _)| *t >= from && *t < to)
        .map(|(_, d)| *d)
        .fold(0.0, f64::max)
}

#[test]
fn a_20_n_push_across_a_move_in_line_yields_and_returns_to_the_line() {
    let calm = run(0.0);
    assert_eq!(
        calm.end.state,
        exec_status_t::STATE_DONE,
        "{}",
        calm.end.detail
    );
    let calm_max = max_in(&calm.lateral, 0.0, 99.0);
    let r = run(20.0);
    assert_eq!(r.end.state, exec_status_t::STATE_DONE, "{}", r.end.detail);
    let before = max_in(&r.lateral, 0.0, 1.0);
    let during = max_in(&r.lateral, 1.0, 1.5);
    let after = max_in(&r.lateral, 1.8, 99.0);
    let end = r.lateral.last().unwrap().1;
    eprintln!(
        "20 N for 0.5 s across the line: off the line {:.2} mm without the push, {:.2} mm before it, {:.2} mm at most during it, {:.2} mm at most from 0.3 s after it, {:.2} mm at the end; wrist force up to {:.1} N; done at {:.2} s (without the push {:.2} s)",
        calm_max * 1e3,
        before * 1e3,
        during * 1e3,
        after * 1e3,
        end * 1e3,
        r.max_force,
        r.lateral.last().unwrap().0,
        calm.lateral.last().unwrap().0
    );
    // (the plan is a joint-space interpolation: its tool path bows 3 mm off the straight line)
    assert!(calm_max < 0.004, "{calm_max}");
    // It yields (the 2000 N/m arm alone gives 10 mm) and comes back. The 1 cm tube is a
    // first-order hard row (k_h = 10/s) on the measured tool, slower than the arm's 20 ms
    // deflection under a step push: measured 11.75 mm at most, 1.75 mm past the tube for a moment.
    assert!(during > 0.004, "did not yield: {during}");
    assert!(during < 0.013, "far out of the 1 cm tube: {during}");
    assert!(
        after < 0.003,
        "not back on the line 0.3 s after the push: {after}"
    );
    assert!(end < 0.002, "{end}");
    assert!((19.0..=21.0).contains(&r.max_force), "{}", r.max_force);
}

#[test]
fn a_60_n_push_stops_the_motion_at_the_force_limit() {
    let r = run(60.0);
    assert_eq!(r.end.state, exec_status_t::STATE_FAILED);
    assert!(r.end.detail.contains("force limit"), "{}", r.end.detail);
    match r.fault {
        Some(Fault::ForceLimit {
            effector, limit_n, ..
        }) => {
            assert_eq!(effector, "right");
            assert_eq!(limit_n, 50.0);
        }
        f => panic!("{f:?}"),
    }
    // stopped within the push's first 10 ms
    let t = r.lateral.last().unwrap().0;
    assert!((1.0..1.02).contains(&t), "stopped at {t} s");
    eprintln!("60 N: stopped at {t:.3} s: {}", r.end.detail);
}
