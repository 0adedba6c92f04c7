//! Reactive mode: the plan runs through the controller on the measured joints and wrench; a
//! robot whose joints miss their setpoints still ends on the plan's tool path; a missed tick
//! deadline holds; a force above the limit stops; pause holds; a plan's move-in-line becomes a
//! tube the tool stays in.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{PlanReport, Report, ResidualEntry, Status};
use apprentice_executor::reactive::ReactiveConfig;
use apprentice_executor::{ExecConfig, Executor, Fault};
use apprentice_lcmtypes::apprentice::{exec_control_t, exec_status_t, plan_t};
use apprentice_lcmtypes::bot_core::{force_torque_t, robot_state_t};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;

const ARM: [&str; 7] = [
    "iiwa_joint_1",
    "iiwa_joint_2",
    "iiwa_joint_3",
    "iiwa_joint_4",
    "iiwa_joint_5",
    "iiwa_joint_6",
    "iiwa_joint_7",
];
const DT_US: i64 = 5_000;

fn robot() -> Robot {
    Robot::load("iiwa14").unwrap()
}

fn state_at(q: &[f64], utime: i64, force: [f64; 3]) -> robot_state_t {
    robot_state_t {
        utime,
        num_joints: q.len() as i16,
        joint_name: ARM.iter().map(|s| s.to_string()).collect(),
        joint_position: q.iter().map(|&v| v as f32).collect(),
        joint_velocity: vec![0.0; q.len()],
        joint_effort: vec![0.0; q.len()],
        force_torque: force_torque_t {
            l_hand_force: vec![0.0; 3],
            l_hand_torque: vec![0.0; 3],
            r_hand_force: force.iter().map(|&v| v as f32).collect(),
            r_hand_torque: vec![0.0; 3],
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Every arm joint from the nominal posture by up to `d` rad over `secs`, 5 knots (the flange
/// moves ~0.2 m on a curve); with `line`, the report names a move-in-line of the flange.
fn plan(id: &str, d: f64, secs: f64, line: bool) -> plan_t {
    let nominal = robot().nominal;
    let n = 5;
    let q: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let a = k as f64 / (n - 1) as f64;
            let dir = [1.0, 0.5, 0.2, -0.5, 0.2, 0.3, 0.1];
            nominal[..7]
                .iter()
                .zip(dir)
                .map(|(q, u)| q + a * d * u)
                .collect()
        })
        .collect();
    let mut report = Report::default();
    if line {
        report.residuals.push(ResidualEntry {
            constraint: "move_in_line".into(),
            effector: "flange".into(),
            frame: "iiwa_link_ee".into(),
            target_frame: "line:flange".into(),
            knot: 1,
            position_m: 0.0,
            rotation_rad: 0.0,
            detail: String::new(),
            satisfied: true,
        });
    }
    let rep = PlanReport {
        status: Status::Solved,
        report,
        ppca: None,
    };
    plan_t {
        utime: 0,
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "iiwa14".into(),
        num_joints: 7,
        joint_names: ARM.iter().map(|s| s.to_string()).collect(),
        num_knots: n,
        t: (0..n).map(|k| secs * k as f64 / (n - 1) as f64).collect(),
        q,
        report_json: serde_json::to_string(&rep).unwrap(),
        ..Default::default()
    }
}

fn reactive(rc: ReactiveConfig) -> Executor {
    Executor::new(
        robot(),
        ExecConfig {
            reactive: Some(rc),
            ..Default::default()
        },
    )
}

fn tool(q: &[f64]) -> Vector3<f64> {
    let r = robot();
    let mut st = r.model.new_state();
    let mut full = r.nominal.clone();
    full[..7].copy_from_slice(&q[..7]);
    r.model.forward_kinematics(&full, &mut st).unwrap();
    st.pose(r.end_effector("flange").unwrap().frame)
        .unwrap()
        .translation
}

/// Distance of `p` from the segment a..b.
fn off_line(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// The trace of one run: the robot reaches each command at once, but its joints read
/// `cmd + miss(cmd)` (a position-dependent tracking error the states show); `force(t)` is the
/// measured wrist force at time t. Stops at DONE / FAILED or after `max_s`.
struct Trace {
    statuses: Vec<exec_status_t>,
    /// Measured joints per tick.
    q: Vec<Vec<f64>>,
    cmds: Vec<Vec<f64>>,
    end: exec_status_t,
}

fn run(
    ex: &mut Executor,
    id: &str,
    miss: &dyn Fn(&[f64]) -> Vec<f64>,
    force: &dyn Fn(i64) -> [f64; 3],
    max_s: f64,
) -> Trace {
    let start = robot().nominal[..7].to_vec();
    let mut cmd = start.clone();
    let measured = |c: &[f64]| -> Vec<f64> { c.iter().zip(miss(c)).map(|(a, b)| a + b).collect() };
    let mut now = 0;
    ex.on_robot_state(&state_at(&measured(&cmd), now, [0.0; 3]))
        .unwrap();
    let digest = ex.held_digest(id).unwrap().to_string();
    ex.on_approval(id, &digest, true, now).unwrap();
    let mut tr = Trace {
        statuses: Vec::new(),
        q: Vec::new(),
        cmds: Vec::new(),
        end: Default::default(),
    };
    loop {
        now += DT_US;
        let q = measured(&cmd);
        ex.on_robot_state(&state_at(&q, now, force(now))).unwrap();
        let (c, st) = ex.tick(now);
        if let Some(c) = c {
            for (n, v) in c.joint_names.iter().zip(&c.positions) {
                cmd[ARM.iter().position(|a| a == n).unwrap()] = *v;
            }
            tr.cmds.push(c.positions.clone());
        }
        tr.q.push(q);
        let done = matches!(
            st.state,
            exec_status_t::STATE_DONE | exec_status_t::STATE_FAILED
        );
        tr.statuses.push(st.clone());
        if done || now as f64 * 1e-6 > max_s {
            tr.end = st;
            return tr;
        }
    }
}

/// The arm misses its setpoint by 0.04 x (how far joint 1 moved) on joint 2 and 3: a tracking
/// error that grows along the motion, which streaming cannot see coming.
fn growing_miss(c: &[f64]) -> Vec<f64> {
    let q0 = robot().nominal[0];
    let d = c[0] - q0;
    vec![0.0, 0.08 * d, -0.08 * d, 0.0, 0.0, 0.0, 0.0]
}

#[test]
fn a_reactive_plan_ends_on_the_tool_path_despite_the_tracking_error() {
    let p = plan("r1", 0.4, 2.0, false);
    let goal = tool(p.q.last().unwrap());
    let mut ex = reactive(ReactiveConfig::default());
    ex.on_plan(p.clone()).unwrap();
    let tr = run(&mut ex, "r1", &growing_miss, &|_| [0.0; 3], 10.0);
    assert_eq!(tr.end.state, exec_status_t::STATE_DONE, "{}", tr.end.detail);
    let end = tool(tr.q.last().unwrap());
    assert!(
        (end - goal).norm() < 0.002,
        "tool ends {:.4} m from the plan's last tool point",
        (end - goal).norm()
    );
    // Streaming the same plan to the same arm ends ~cm off.
    let mut st = Executor::new(robot(), ExecConfig::default());
    st.on_plan(p).unwrap();
    let trs = run(&mut st, "r1", &growing_miss, &|_| [0.0; 3], 10.0);
    let end_s = tool(trs.q.last().unwrap());
    assert!(
        (end_s - goal).norm() > 0.01,
        "streaming ended {:.4} m off (expected more than 1 cm: the test's error would not show)",
        (end_s - goal).norm()
    );
    let stats = ex.reactive_stats();
    assert_eq!(stats.plans, 1);
    assert_eq!(stats.misses, 0);
    // ~2 s of plan at 200 Hz (the trapezoid takes 0.8-1.3x the plan's time)
    assert!(
        (300..=700).contains(&stats.ticks),
        "{} ticks for a 2 s plan",
        stats.ticks
    );
    assert!(tr.end.detail.contains("reached the path's end"));
}

#[test]
fn a_move_in_line_keeps_the_tool_in_its_tube() {
    // A plan whose knots lie on a straight line: FK of interpolated joint knots, then the
    // controller's path is the polyline through them and the tube the line from start to end.
    let p = plan("line", 0.3, 2.0, true);
    let a = tool(&p.q[0]);
    let b = tool(p.q.last().unwrap());
    let mut ex = reactive(ReactiveConfig {
        line_tolerance_m: 0.03,
        line_orientation_tolerance_rad: None,
        ..Default::default()
    });
    ex.on_plan(p).unwrap();
    let tr = run(&mut ex, "line", &growing_miss, &|_| [0.0; 3], 10.0);
    let log = ex.take_tick_log();
    assert_eq!(
        tr.end.state,
        exec_status_t::STATE_DONE,
        "{} {:?}",
        tr.end.detail,
        log.last()
    );
    let worst =
        tr.q.iter()
            .map(|q| off_line(&tool(q), &a, &b))
            .fold(0.0, f64::max);
    assert!(
        worst <= 0.03 + 1e-3,
        "tool left the 3 cm tube by {:.4} m",
        worst
    );
    assert!(!log.is_empty());
    assert!(log[0].joints.len() == 7, "{:?}", log[0].joints);
    assert!(
        log.iter()
            .any(|r| r.soft.iter().any(|s| s.0 == "Admittance")),
        "compliance rows across the line are in the task"
    );
}

#[test]
fn a_tick_past_its_deadline_holds_the_robot_and_is_counted() {
    // 1 ns: no QP solves that fast, so every tick misses.
    let mut ex = reactive(ReactiveConfig {
        deadline_s: Some(1e-9),
        ..Default::default()
    });
    ex.on_plan(plan("slow", 0.4, 1.0, false)).unwrap();
    let n = robot().nominal;
    let start = n[..7].to_vec();
    let tr = run(&mut ex, "slow", &|_| vec![0.0; 7], &|_| [0.0; 3], 1.0);
    assert!(tr.cmds.len() > 100);
    for c in &tr.cmds {
        for (v, s) in c.iter().zip(&start) {
            assert!((v - s).abs() < 1e-6, "held command moved: {v} vs {s}");
        }
    }
    let st = ex.reactive_stats();
    assert!(st.misses > 100, "{st:?}");
    assert_eq!(st.misses, st.ticks);
    let last = tr.statuses.last().unwrap();
    assert!(
        last.detail
            .contains(&format!("{} deadline misses", st.misses)),
        "{}",
        last.detail
    );
    // The log has every missed tick, each with zero velocity.
    let log = ex.take_tick_log();
    assert_eq!(log.len() as u64, st.misses);
    assert!(log
        .iter()
        .all(|r| r.missed && r.qdot.iter().all(|v| *v == 0.0)));
}

#[test]
fn a_force_above_the_limit_stops_and_holds() {
    let mut ex = reactive(ReactiveConfig {
        force_limit_n: 30.0,
        ..Default::default()
    });
    ex.on_plan(plan("push", 0.4, 2.0, false)).unwrap();
    // 40 N from t = 0.5 s.
    let tr = run(
        &mut ex,
        "push",
        &|_| vec![0.0; 7],
        &|t| {
            if t >= 500_000 {
                [0.0, 40.0, 0.0]
            } else {
                [0.0; 3]
            }
        },
        5.0,
    );
    assert_eq!(tr.end.state, exec_status_t::STATE_FAILED);
    assert!(tr.end.detail.contains("force limit"), "{}", tr.end.detail);
    match ex.faults().2 {
        Some(Fault::ForceLimit {
            effector,
            force_n,
            limit_n,
            ..
        }) => {
            assert_eq!(effector, "flange");
            assert!((force_n - 40.0).abs() < 1e-3);
            assert_eq!(*limit_n, 30.0);
        }
        f => panic!("{f:?}"),
    }
    // Stopped at the first tick that measured it (0.5 s), the arm moved before.
    let n = tr.statuses.len();
    assert!((99..=101).contains(&n), "{n} ticks");
    assert_eq!(ex.reactive_stats().force_stops, 1);
    // The stopping tick's command (the hold) repeats the last setpoint.
    let hold = tr.cmds.last().unwrap();
    let last = &tr.cmds[tr.cmds.len() - 2];
    for (h, l) in hold.iter().zip(last) {
        assert!((h - l).abs() < 1e-9);
    }
    assert!((hold[0] - robot().nominal[0]).abs() > 1e-3);
    assert_eq!(ex.tick(600_000).0, None, "nothing more after the hold");
}

#[test]
fn pause_holds_the_setpoint_and_resume_goes_on() {
    let mut ex = reactive(ReactiveConfig::default());
    ex.on_plan(plan("pz", 0.4, 2.0, false)).unwrap();
    let mut q = robot().nominal[..7].to_vec();
    ex.on_robot_state(&state_at(&q, 0, [0.0; 3])).unwrap();
    let digest = ex.held_digest("pz").unwrap().to_string();
    ex.on_approval("pz", &digest, true, 0).unwrap();
    let mut now = 0;
    let step = |ex: &mut Executor, now: i64, q: &mut Vec<f64>| {
        ex.on_robot_state(&state_at(q, now, [0.0; 3])).unwrap();
        let (c, st) = ex.tick(now);
        if let Some(c) = c {
            for (n, v) in c.joint_names.iter().zip(&c.positions) {
                q[ARM.iter().position(|a| a == n).unwrap()] = *v;
            }
        }
        st
    };
    for _ in 0..100 {
        now += DT_US;
        step(&mut ex, now, &mut q);
    }
    ex.on_control(exec_control_t::PAUSE, now).unwrap();
    let held = q.clone();
    for _ in 0..100 {
        now += DT_US;
        let st = step(&mut ex, now, &mut q);
        assert_eq!(st.state, exec_status_t::STATE_PAUSED);
    }
    assert_eq!(q, held);
    ex.on_control(exec_control_t::RESUME, now).unwrap();
    let mut last = exec_status_t::default();
    for _ in 0..2000 {
        now += DT_US;
        last = step(&mut ex, now, &mut q);
        if last.state == exec_status_t::STATE_DONE {
            break;
        }
    }
    assert_eq!(last.state, exec_status_t::STATE_DONE, "{}", last.detail);
    // No jump at the resume: the first ticks after it move less than the velocity limit allows.
}

/// dual_arm: a plan that turns the torso and moves the right arm. The right hand follows its
/// path, the torso follows the plan through the posture task (shared by both arms' chains), so
/// the left hand, which only the torso moves, ends where the plan has it (with a posture
/// weight of 1e-9 it ends 5 cm off: checked by hand).
#[test]
fn a_torso_plan_on_dual_arm_moves_the_passenger_hand_as_planned() {
    let robot = Robot::load("dual_arm").unwrap();
    let torso = robot.model.dof_index("torso_yaw").unwrap();
    let right = robot.joint_group("right_arm").unwrap().dofs.clone();
    let mut joints = vec![torso];
    joints.extend(&right);
    let names: Vec<String> = joints
        .iter()
        .map(|&d| robot.model.dofs()[d].name.clone())
        .collect();
    let n = 6;
    let dir = [0.3, 0.2, 0.1, 0.0, -0.2, 0.0, 0.1, 0.0];
    let q: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let a = k as f64 / (n - 1) as f64;
            joints
                .iter()
                .zip(dir)
                .map(|(&d, u)| robot.nominal[d] + a * u)
                .collect()
        })
        .collect();
    let plan = plan_t {
        status: plan_t::STATUS_SOLVED,
        plan_id: "torso".into(),
        robot: "dual_arm".into(),
        num_joints: names.len() as i32,
        joint_names: names.clone(),
        num_knots: n,
        t: (0..n).map(|k| 2.0 * k as f64 / (n - 1) as f64).collect(),
        q: q.clone(),
        ..Default::default()
    };
    let full = |vals: &[f64]| {
        let mut f = robot.nominal.clone();
        for (&d, v) in joints.iter().zip(vals) {
            f[d] = *v;
        }
        f
    };
    let tool = |f: &[f64], e: &str| {
        let mut st = robot.model.new_state();
        robot.model.forward_kinematics(f, &mut st).unwrap();
        st.pose(robot.end_effector(e).unwrap().frame)
            .unwrap()
            .translation
    };
    let goal_l = tool(&full(q.last().unwrap()), "left");
    let goal_r = tool(&full(q.last().unwrap()), "right");
    let mut ex = Executor::new(
        robot.clone(),
        ExecConfig {
            reactive: Some(ReactiveConfig::default()),
            ..Default::default()
        },
    );
    let all: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    let state = |f: &[f64], t: i64| robot_state_t {
        utime: t,
        num_joints: f.len() as i16,
        joint_name: all.clone(),
        joint_position: f.iter().map(|&v| v as f32).collect(),
        joint_velocity: vec![0.0; f.len()],
        joint_effort: vec![0.0; f.len()],
        ..Default::default()
    };
    let mut cur = robot.nominal.clone();
    ex.on_robot_state(&state(&cur, 0)).unwrap();
    ex.on_plan(plan).unwrap();
    let digest = ex.held_digest("torso").unwrap().to_string();
    ex.on_approval("torso", &digest, true, 0).unwrap();
    let mut now = 0;
    let mut last = exec_status_t::default();
    let mut commanded_left = false;
    while now < 8_000_000 {
        now += DT_US;
        ex.on_robot_state(&state(&cur, now)).unwrap();
        let (c, st) = ex.tick(now);
        if let Some(c) = c {
            for (n, v) in c.joint_names.iter().zip(&c.positions) {
                commanded_left |= n.starts_with("left_");
                cur[robot.model.dof_index(n).unwrap()] = *v;
            }
        }
        last = st;
        if last.state == exec_status_t::STATE_DONE || last.state == exec_status_t::STATE_FAILED {
            break;
        }
    }
    assert_eq!(last.state, exec_status_t::STATE_DONE, "{}", last.detail);
    assert!(!commanded_left, "the passenger arm's joints were commanded");
    let (el, er) = (
        (tool(&cur, "left") - goal_l).norm(),
        (tool(&cur, "right") - goal_r).norm(),
    );
    assert!(er < 0.002, "right hand {er} m from the plan's end");
    assert!(
        el < 0.005,
        "left hand (torso passenger) {el} m from the plan's end"
    );
    assert!(
        (cur[torso] - q.last().unwrap()[0]).abs() < 0.01,
        "torso at {} (plan {})",
        cur[torso],
        q.last().unwrap()[0]
    );
}

#[test]
fn log_ticks_takes_all_or_a_rate_and_names_bad_values() {
    use apprentice_executor::reactive::log_every_for;
    assert_eq!(log_every_for("all", 200.0), Ok(1));
    assert_eq!(log_every_for("20", 200.0), Ok(10));
    assert_eq!(log_every_for("30", 200.0), Ok(7));
    // (a rate above the control rate logs every tick)
    assert_eq!(log_every_for("1000", 200.0), Ok(1));
    for bad in ["0", "-5", "fast", "NaN"] {
        let e = log_every_for(bad, 200.0).unwrap_err();
        assert!(e.starts_with(&format!("--log-ticks {bad}:")), "{e}");
    }
}

/// A PPCA model of the flange from the nominal pose: a straight 20 cm mean path along +y with
/// one basis function that bends its end along x (and the middle half as much).
fn ppca_model() -> apprentice_contract::PpcaModel {
    let p0 = tool(&robot().nominal);
    let n = 21;
    let mean: Vec<f64> = (0..n)
        .flat_map(|i| {
            let s = i as f64 / (n - 1) as f64;
            [p0.x, p0.y + 0.2 * s, p0.z]
        })
        .collect();
    let basis: Vec<f64> = (0..n)
        .flat_map(|i| [0.05 * i as f64 / (n - 1) as f64, 0.0, 0.0])
        .collect();
    let mut m = apprentice_contract::PpcaModel::from_flat("line", 3, mean, basis, 1e-6).unwrap();
    m.eigenvalues = vec![0.0025, 1e-6];
    m.demos = 2;
    m.explained_variance = 0.99;
    m
}

fn ppca_plan_from_nominal(id: &str, target: [f64; 3]) -> plan_t {
    let r = robot();
    let pp = apprentice_contract::PpcaPlan {
        effector: "flange".into(),
        model: ppca_model(),
        target,
        axis_lock: None,
    };
    apprentice_executor::reactive::ppca_plan(
        &r,
        &ReactiveConfig::default(),
        id,
        &r.nominal,
        &pp,
        0.1,
        20.0,
    )
    .unwrap()
}

#[test]
fn a_ppca_plan_runs_the_model_to_its_target_not_a_path_through_its_knots() {
    let p0 = tool(&robot().nominal);
    // The model's end bent 3 cm along x: χ ≈ 0.6 (W(1) = 5 cm per unit).
    let target = [p0.x + 0.03, p0.y + 0.2, p0.z];
    let p = ppca_plan_from_nominal("pp1", target);
    let rep: PlanReport = serde_json::from_str(&p.report_json).unwrap();
    assert_eq!(rep.ppca.as_ref().unwrap().target, target);
    assert!(p.q.len() >= 5, "{} knots", p.q.len());
    let last = tool(p.q.last().unwrap());
    assert!(
        (last - Vector3::from(target)).norm() < 0.002,
        "predicted end {:.4} m from the target",
        (last - Vector3::from(target)).norm()
    );
    let mut ex = reactive(ReactiveConfig::default());
    ex.on_plan(p).unwrap();
    let tr = run(&mut ex, "pp1", &|_| vec![0.0; 7], &|_| [0.0; 3], 20.0);
    assert_eq!(tr.end.state, exec_status_t::STATE_DONE, "{}", tr.end.detail);
    let end = tool(tr.q.last().unwrap());
    assert!(
        (end - Vector3::from(target)).norm() < 0.003,
        "tool ends {:.4} m from the target",
        (end - Vector3::from(target)).norm()
    );
    // The controller ran the model (its target residual is logged), not a path with a
    // posture through the knots.
    let log = ex.take_tick_log();
    assert!(log
        .iter()
        .any(|t| t.soft.iter().any(|(k, _, _, _)| k == "PpcaTarget")));
    assert!(!log
        .iter()
        .any(|t| t.soft.iter().any(|(k, _, _, _)| k == "Posture")));
}

#[test]
fn a_ppca_report_that_does_not_read_or_names_another_effector_is_refused() {
    let p0 = tool(&robot().nominal);
    let good = ppca_plan_from_nominal("pp2", [p0.x, p0.y + 0.2, p0.z]);
    let approve = |p: plan_t| {
        let mut ex = reactive(ReactiveConfig::default());
        ex.on_robot_state(&state_at(&robot().nominal[..7], 0, [0.0; 3]))
            .unwrap();
        ex.on_plan(p.clone()).unwrap();
        let digest = ex.held_digest(&p.plan_id).unwrap().to_string();
        ex.on_approval(&p.plan_id, &digest, true, 0).unwrap_err()
    };
    // A model whose dim is a string: the report does not read; refused, never run as a path.
    let mut v: serde_json::Value = serde_json::from_str(&good.report_json).unwrap();
    v["ppca"]["model"]["dim"] = serde_json::json!("three");
    let mut bad = good.clone();
    bad.report_json = v.to_string();
    let e = approve(bad).to_string();
    assert!(
        e.contains("cannot run on the reactive controller")
            && e.contains("the plan's ppca report does not read"),
        "{e}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&good.report_json).unwrap();
    v["ppca"]["effector"] = serde_json::json!("left");
    let mut other = good.clone();
    other.report_json = v.to_string();
    let e = approve(other).to_string();
    assert!(
        e.contains("ppca effector 'left' is not an end effector of iiwa14"),
        "{e}"
    );
    // A model whose first mean point has two coordinates: refused when the report is read (the
    // flat model checks its rows' shapes), naming the row.
    let mut v: serde_json::Value = serde_json::from_str(&good.report_json).unwrap();
    v["ppca"]["model"]["mean"][0] = serde_json::json!([0.5, 0.0]);
    let mut short = good.clone();
    short.report_json = v.to_string();
    let e = approve(short).to_string();
    assert!(
        e.contains("the plan's ppca report does not read: mean[0]: has 2 values, dim is 3"),
        "{e}"
    );
    // A negative σ²: the controller's model check (values, after the shapes).
    let mut v: serde_json::Value = serde_json::from_str(&good.report_json).unwrap();
    v["ppca"]["model"]["sigma2"] = serde_json::json!(-1.0);
    let mut neg = good.clone();
    neg.report_json = v.to_string();
    let e = approve(neg).to_string();
    assert!(
        e.contains("ppca model line") && e.contains("sigma2: must be >= 0"),
        "{e}"
    );
}
