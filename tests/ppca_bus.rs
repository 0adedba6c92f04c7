//! Issue 16, one use-case run over the bus: a PPCA model (5 demonstrations of seed 1's
//! human-like generator, `apprentice_ppca::usecase`, learned by `apprentice ppca learn`) bent to a
//! hole it was not shown, planned by `apprentice ppca plan` and run by the executor's reactive mode
//! (`[[ppca]]`, the Table I task) on the simulated iiwa14: simulator, executor and the two CLI runs
//! separate processes on udpm in a private namespace.
//!
//! `apprentice ppca plan` takes the hole's plate from OBJECT_POSES and the robot's configuration
//! from ROBOT_STATE, makes the plan with the executor's prediction (the controller's predicted
//! motion as knots, the model and the target in `PlanReport::ppca`) and publishes it on PLAN. The
//! OBJECT_POSES messages are this test's (perception's message, the plate at the hole as seen with
//! the use case's 3 mm perception error; the `ppca_insert` scene's plate carries no tags, so
//! apprentice-perception does not run here). Without the plate on OBJECT_POSES the CLI fails
//! naming it and publishes nothing. The approval names the plan's digest, which covers the model
//! and the target: an approval with the digest of the same plan bent to another hole is refused
//! and runs nothing. Success as the paper defines it, on the executed tip path (the flange's frame
//! 10 cm along its z axis, where the peg's tip is in the in-process experiment) from the robot
//! states on the bus: it enters the cylinder h = 6 cm, r = 2 cm above the hole through its top
//! face; the plan ends DONE.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{AxisLock, AxisRelation, PpcaPlan, SkillModel};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{
    exec_status_t, kb_submit_task_t, object_pose_t, object_poses_t, plan_approval_t, plan_t,
    request_header_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_ppca::usecase::{self, enters_through_top, P3, PEG_TIP, TABLE_Z};
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;
use apprentice_tests::{
    approval, isolated, plan_ended, run_apprentice, spawn_service, wait_heartbeats, ChildGuard,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";
const SEED: u64 = 1;
const DEMOS: usize = 5;
/// Target 7 of seed 1's 18 (mid rectangle), as perceived (3 mm error).
const TARGET: usize = 7;

fn spawn(name: &str, args: &[&str]) -> ChildGuard {
    spawn_service(URL, name, args)
}

/// The full model configuration from a robot state.
fn full_q(robot: &Robot, s: &robot_state_t) -> Vec<f64> {
    let mut q = robot.nominal.clone();
    for (n, v) in s.joint_name.iter().zip(&s.joint_position) {
        if let Some(d) = robot.model.dof_index(n) {
            q[d] = f64::from(*v);
        }
    }
    q
}

fn newest_q(lcm: &Lcm, robot: &Robot) -> Vec<f64> {
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100).unwrap();
    let s = states.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    full_q(robot, &s)
}

/// The tip (10 cm along the flange's z axis) at `q`.
fn tip(robot: &Robot, q: &[f64]) -> P3 {
    let mut st = robot.model.new_state();
    robot.model.forward_kinematics(q, &mut st).unwrap();
    let f = robot
        .end_effectors
        .iter()
        .find(|e| e.name == "flange")
        .unwrap();
    let p = st
        .pose(f.frame)
        .unwrap()
        .transform_point(&Vector3::new(0.0, 0.0, PEG_TIP));
    [p.x, p.y, p.z]
}

/// Publishes `approve` for the held plan `p` and waits for the plan's end (or a refusal);
/// returns the final status and every robot state seen meanwhile.
fn approve_and_wait(
    lcm: &Lcm,
    p: &plan_t,
    approve: &plan_approval_t,
    secs: u64,
) -> (exec_status_t, Vec<robot_state_t>) {
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    lcm.publish_on(channels::PLAN_APPROVAL, approve).unwrap();
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut seen = Vec::new();
    while Instant::now() < deadline {
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            seen.push(m.msg);
        }
        if let Ok(m) = statuses.recv_timeout(Duration::from_millis(20)) {
            let s = m.msg;
            if plan_ended(&s, &p.plan_id) {
                while let Ok(m) = states.recv_timeout(Duration::ZERO) {
                    seen.push(m.msg);
                }
                return (s, seen);
            }
        }
    }
    panic!("plan {} did not end within {secs} s", p.plan_id);
}

/// A joint-space plan from `from` to `to` (the arm's 7 joints) over `secs`, 11 knots.
fn joint_plan(id: &str, robot: &Robot, from: &[f64], to: &[f64], secs: f64) -> plan_t {
    let g = robot.joint_group("arm").unwrap();
    let names: Vec<String> = g
        .dofs
        .iter()
        .map(|&d| robot.model.dofs()[d].name.clone())
        .collect();
    let n = 11;
    plan_t {
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "iiwa14".into(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: n,
        t: (0..n).map(|k| secs * k as f64 / (n - 1) as f64).collect(),
        q: (0..n)
            .map(|k| {
                let a = k as f64 / (n - 1) as f64;
                g.dofs
                    .iter()
                    .map(|&d| from[d] + a * (to[d] - from[d]))
                    .collect()
            })
            .collect(),
        ..Default::default()
    }
}

/// A configuration with the flange at `p`, its z axis down (the controller's `[[target]]` task on
/// a perfectly tracking robot from `q`).
fn ik_down(robot: &Robot, q: &[f64], p: [f64; 3]) -> Vec<f64> {
    let task = apprentice_control::TaskConfig::from_toml_str(
        "[limits]\nvelocity_scale = 0.5\n[[target]]\neffector = \"flange\"\nmax_speed_mps = 0.2\n",
    )
    .unwrap();
    let mut ctl = apprentice_control::Controller::new(robot, task).unwrap();
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let goal = apprentice_contract::Pose::from_parts(Vector3::from(p), down);
    let mut q = q.to_vec();
    for _ in 0..4000 {
        ctl.inputs.targets[0] = Some(goal);
        ctl.tick(&q, 0.005).unwrap();
        for (a, v) in q.iter_mut().zip(&ctl.report().qdot) {
            *a += v * 0.005;
        }
        let e = ctl.report().soft[0];
        if e.error < 1e-4 && e.rotation < 1e-3 {
            return q;
        }
    }
    panic!("no configuration with the flange at {p:?}");
}

#[test]
fn a_ppca_plan_runs_over_the_bus_into_the_cylinder_of_a_hole_it_was_not_shown() {
    if !isolated("a_ppca_plan_runs_over_the_bus_into_the_cylinder_of_a_hole_it_was_not_shown") {
        return;
    }
    let t_test = Instant::now();
    let robot = Robot::load("iiwa14").unwrap();
    // The model: 5 demonstrations of seed 1, of the tip, learned by `apprentice ppca learn`.
    let (targets, demos, _) = usecase::scenario(SEED, DEMOS);
    let dir = std::env::temp_dir().join(format!("apprentice-ppca-bus-{}", std::process::id()));
    let demo_dir = dir.join("transfer-5");
    std::fs::create_dir_all(&demo_dir).unwrap();
    for (i, d) in demos.iter().enumerate() {
        std::fs::write(
            demo_dir.join(format!("demo{i}.json")),
            serde_json::json!({ "points": d }).to_string(),
        )
        .unwrap();
    }
    let model_path = dir.join("transfer-5.json");
    let (dp, mp) = (demo_dir.to_str().unwrap(), model_path.to_str().unwrap());
    let r = run_apprentice(
        None,
        &[
            "ppca",
            "learn",
            "--demos",
            dp,
            "--out",
            mp,
            "--explained",
            "0.99",
        ],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    let model = SkillModel::from_json(&std::fs::read_to_string(&model_path).unwrap())
        .unwrap()
        .into_ppca()
        .unwrap();
    assert_eq!((model.name.as_str(), model.demos), ("transfer-5", DEMOS));
    let hole = targets[TARGET];
    let seen = usecase::perceived(SEED, TARGET, hole);
    let mut start = [0.0; 3];
    for d in &demos {
        for (c, v) in start.iter_mut().zip(&d[0]) {
            *c += v / demos.len() as f64;
        }
    }
    start[2] += PEG_TIP;
    let axis_down = AxisLock {
        effector_axis: [0.0, 0.0, 1.0],
        frame_axis: [0.0, 0.0, -1.0],
        relation: AxisRelation::Parallel,
        tolerance_rad: 0.02,
    };
    // What the plan must carry: the flange's model (the tip's raised 10 cm) and the perceived
    // hole's mouth raised as much.
    let pp = PpcaPlan {
        effector: "flange".into(),
        model: usecase::flange_model(&model),
        target: [seen[0], seen[1], TABLE_Z + PEG_TIP],
        axis_lock: Some(axis_down),
    };
    let plan_args = [
        "ppca",
        "plan",
        "--model",
        mp,
        "--target-object",
        "plate",
        "--target-offset",
        "0,0,0.025",
        "--tip",
        "0.10",
        "--axis-down",
        "--plan-id",
        "ppca-transfer",
        "--json",
    ];

    let lcm = Lcm::new(URL).unwrap();
    let mut sim = spawn(
        "apprentice-sim",
        &[
            "--robot",
            "iiwa14",
            "--scene",
            "ppca_insert",
            "--rate-hz",
            "200",
            "--camera-hz",
            "0",
        ],
    );
    let mut ex = spawn(
        "apprentice-executor",
        &["--robot", "iiwa14", "--mode", "reactive"],
    );
    let store = dir.join("kb");
    let mut kb = spawn(
        "apprentice-kb",
        &["--store", store.to_str().unwrap(), "--robot", "iiwa14"],
    );
    wait_heartbeats(&lcm, &["sim", "executor", "kb"]);
    // The model stored in the KB (KB_TASK_SUBMIT, as `apprentice cclfd run --submit` does),
    // sent once: the KB's heartbeat is OK only after it has subscribed.
    let stored = lcm.subscribe_on(channels::KB_TASK_MODEL, 16).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 16).unwrap();
    let submit = kb_submit_task_t {
        header: request_header_t {
            utime: 0,
            request_id: "submit-transfer-5".into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        model_json: std::fs::read_to_string(&model_path).unwrap(),
    };
    lcm.publish_on(channels::KB_TASK_SUBMIT, &submit).unwrap();
    let m = match stored.recv_timeout(Duration::from_secs(10)) {
        Ok(m) => m.msg,
        Err(_) => match errors.recv_timeout(Duration::ZERO) {
            Ok(e) => panic!("the KB refused the model: {}", e.msg.message),
            Err(_) => panic!("no answer from the KB to the submit within 10 s"),
        },
    };
    assert_eq!(
        (m.request_id.as_str(), m.name.as_str()),
        ("submit-transfer-5", "transfer-5")
    );

    // To the demonstrations' mean start, the tool pointing down (a joint-space plan).
    let q_now = newest_q(&lcm, &robot);
    let q0 = ik_down(&robot, &q_now, start);
    let to_start = joint_plan("to-start", &robot, &q_now, &q0, 4.0);
    lcm.publish_on(channels::PLAN, &to_start).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let (st, _) = approve_and_wait(&lcm, &to_start, &approval(&to_start), 30);
    assert_eq!(st.state, exec_status_t::STATE_DONE, "{}", st.detail);

    // Named errors, nothing published: no plate on OBJECT_POSES (the model from its file), a KB
    // entry the KB does not have, a tip offset without the axis lock that makes it exact.
    let plans = lcm.subscribe_on(channels::PLAN, 16).unwrap();
    let mut no_plate: Vec<&str> = plan_args.to_vec();
    no_plate.extend(["--timeout", "1"]);
    let r = run_apprentice(None, &no_plate, None);
    assert!(!r.ok, "{}", r.stdout);
    assert!(
        r.stderr
            .contains("no pose of 'plate' on OBJECT_POSES (not stale) within 1 s"),
        "{}",
        r.stderr
    );
    let mut unknown: Vec<&str> = plan_args.to_vec();
    unknown.splice(2..4, ["--kb-entry", "nonesuch"]);
    unknown.extend(["--timeout", "1"]);
    let r = run_apprentice(None, &unknown, None);
    assert!(!r.ok, "{}", r.stdout);
    assert!(
        r.stderr.contains("the KB refused task 'nonesuch'"),
        "{}",
        r.stderr
    );
    let loose: Vec<&str> = plan_args
        .iter()
        .copied()
        .filter(|a| *a != "--axis-down")
        .collect();
    let r = run_apprentice(None, &loose, None);
    assert!(!r.ok, "{}", r.stdout);
    assert!(
        r.stderr.contains("--tip 0.1: needs --axis-down"),
        "{}",
        r.stderr
    );
    assert!(plans.recv_timeout(Duration::from_millis(300)).is_err());

    // The plate as perceived (its box centre 25 mm below the top face), at 10 Hz as perception
    // publishes; a stale peg beside it is not used.
    let stop = Arc::new(AtomicBool::new(false));
    let perception = {
        let stop = stop.clone();
        let lcm = Lcm::new(URL).unwrap();
        std::thread::spawn(move || {
            let obj = |name: &str, p: [f64; 3], stale: bool| object_pose_t {
                name: name.into(),
                position: p.to_vec(),
                orientation: vec![1.0, 0.0, 0.0, 0.0],
                stale,
                ..Default::default()
            };
            while !stop.load(Ordering::Relaxed) {
                let msg = object_poses_t {
                    frame: "base".into(),
                    nobjects: 2,
                    objects: vec![
                        obj("plate", [seen[0], seen[1], TABLE_Z - 0.025], false),
                        obj("peg", [0.45, -0.40, 0.25], true),
                    ],
                    ..Default::default()
                };
                lcm.publish_on(channels::OBJECT_POSES, &msg).unwrap();
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    // The PPCA plan from where the robot is, made and published by `apprentice ppca plan`.
    let q_start = newest_q(&lcm, &robot);
    let mut from_kb: Vec<&str> = plan_args.to_vec();
    from_kb.splice(2..4, ["--kb-entry", "transfer-5"]);
    let r = run_apprentice(None, &from_kb, None);
    assert!(r.ok, "{}", r.stderr);
    let out: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    let plan = plans.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    stop.store(true, Ordering::Relaxed);
    perception.join().unwrap();
    assert_eq!(plan.plan_id, "ppca-transfer");
    let d1 = apprentice_service::plan_digest(&plan).unwrap();
    assert_eq!(out["digest"].as_str(), Some(d1.as_str()));
    assert_eq!(out["knots"].as_i64(), Some(i64::from(plan.num_knots)));
    let duration = *plan.t.last().unwrap();
    let preview: Vec<P3> = plan
        .q
        .iter()
        .map(|k| {
            let mut q = q_start.clone();
            for (n, v) in plan.joint_names.iter().zip(k) {
                q[robot.model.dof_index(n).unwrap()] = *v;
            }
            tip(&robot, &q)
        })
        .collect();
    assert!(enters_through_top(&preview, hole), "preview {preview:?}");
    let report: apprentice_contract::PlanReport = serde_json::from_str(&plan.report_json).unwrap();
    let got = report.ppca.clone().unwrap();
    assert_eq!(
        (&got.effector, &got.model, &got.axis_lock),
        (&pp.effector, &pp.model, &pp.axis_lock)
    );
    // (the plate's centre + 0.025 + 0.10: to rounding)
    for (a, b) in got.target.iter().zip(&pp.target) {
        assert!(
            (a - b).abs() < 1e-12,
            "target {:?} vs {:?}",
            got.target,
            pp.target
        );
    }
    let pp = got;

    // The same plan bent to another hole (5 cm away) has another digest: approving the held
    // plan with it is refused, nothing moves.
    let mut other = plan.clone();
    let mut pp2 = pp.clone();
    pp2.target[0] += 0.05;
    other.report_json = serde_json::to_string(&apprentice_contract::PlanReport {
        ppca: Some(pp2),
        ..report.clone()
    })
    .unwrap();
    let d2 = apprentice_service::plan_digest(&other).unwrap();
    assert_ne!(d1, d2);
    let (st, _) = approve_and_wait(&lcm, &plan, &approval(&other), 10);
    assert_eq!(st.state, exec_status_t::STATE_REFUSED, "{}", st.detail);
    assert!(
        st.detail.contains(&d2) && st.detail.contains(&d1),
        "{}",
        st.detail
    );
    std::thread::sleep(Duration::from_secs(1));
    let q_after = newest_q(&lcm, &robot);
    let still = q_after
        .iter()
        .zip(&q_start)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        still < 1e-3,
        "moved {still} rad in the second after a refused approval"
    );

    // The approval of what was previewed: the executor runs the model to the hole.
    let ticks = lcm.subscribe_on(channels::CONTROL_TICK, 10_000).unwrap();
    let t_run = Instant::now();
    let (st, states) = approve_and_wait(&lcm, &plan, &approval(&plan), 60);
    let run_s = t_run.elapsed().as_secs_f64();
    assert_eq!(st.state, exec_status_t::STATE_DONE, "{}", st.detail);
    assert!(st.detail.contains("reactive: tick"), "{}", st.detail);
    // The controller ran the model (its end-to-target and latent residuals on CONTROL_TICK),
    // not a path through the knots with a posture task; the path's end reached the target.
    std::thread::sleep(Duration::from_millis(300));
    let mut logged = Vec::new();
    while let Ok(m) = ticks.recv_timeout(Duration::ZERO) {
        if m.msg.plan_id == plan.plan_id {
            logged.push(m.msg);
        }
    }
    assert!(logged.len() > 20, "{} CONTROL_TICK records", logged.len());
    let kinds = |t: &apprentice_lcmtypes::apprentice::control_tick_t| -> Vec<String> {
        t.soft.iter().map(|x| x.kind.clone()).collect()
    };
    for t in &logged {
        let k = kinds(t);
        assert!(
            k.contains(&"PpcaTarget".to_string()) && k.contains(&"PpcaLatent".to_string()),
            "tick {}: {k:?}",
            t.tick
        );
        assert!(
            !k.contains(&"Posture".to_string()),
            "tick {}: {k:?}",
            t.tick
        );
    }
    let end_to_target = logged
        .last()
        .unwrap()
        .soft
        .iter()
        .find(|x| x.kind == "PpcaTarget")
        .unwrap()
        .error;
    assert!(
        end_to_target < 1e-3,
        "f(1, χ) {end_to_target} m from the target"
    );
    let path: Vec<P3> = states
        .iter()
        .map(|s| tip(&robot, &full_q(&robot, s)))
        .collect();
    assert!(path.len() > 100, "{} robot states", path.len());
    assert!(
        enters_through_top(&path, hole),
        "executed tip path misses the cylinder"
    );
    let end = path[path.len() - 1];
    let off = |p: &P3| ((p[0] - hole[0]).powi(2) + (p[1] - hole[1]).powi(2)).sqrt();
    // At the hole's top (the model ends there), within the perception error and the tracking.
    assert!(
        off(&end) < 0.008,
        "tip ends {:.4} m off the hole axis",
        off(&end)
    );
    assert!(
        (end[2] - TABLE_Z).abs() < 0.01,
        "tip ends at z {:.4}",
        end[2]
    );
    // ... and on the target it was given (the axis lock's 0.02 rad is 2 mm at the tip, the
    // executor's goal tolerance 2 mm at the flange).
    let aimed = ((end[0] - seen[0]).powi(2) + (end[1] - seen[1]).powi(2)).sqrt();
    assert!(
        aimed < 0.005,
        "tip ends {aimed:.4} m off the perceived hole"
    );
    // Over the wall (y in [-0.05, 0.05]) the tip stays above its top (z = 0.32).
    let over_wall = path
        .iter()
        .filter(|p| p[1].abs() < 0.05)
        .map(|p| p[2])
        .fold(f64::INFINITY, f64::min);
    assert!(over_wall > 0.32, "lowest over the wall {over_wall:.4} m");
    // The executed path follows the preview: every executed point near the previewed polyline.
    let dist_to_preview = |p: &P3| {
        preview
            .windows(2)
            .map(|w| {
                let (a, b, x) = (Vector3::from(w[0]), Vector3::from(w[1]), Vector3::from(*p));
                let ab = b - a;
                let t = if ab.norm_squared() > 0.0 {
                    ((x - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (a + t * ab - x).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let dev = path.iter().map(dist_to_preview).fold(0.0, f64::max);
    assert!(dev < 0.01, "executed tip up to {dev:.4} m from the preview");
    eprintln!(
        "ppca over the bus: hole ({:.3}, {:.3}), perceived {:.1} mm off; preview {} knots over {duration:.2} s; \
         executed in {run_s:.1} s wall ({} robot states), tip ends {:.1} mm off the axis ({:.1} mm off the perceived hole) at z {:.4}, \
         lowest over the wall {over_wall:.3} m, at most {:.1} mm from the preview; {} CONTROL_TICK records, f(1, χ) {:.2} mm from the target at the last; {}; test {:.1} s",
        hole[0],
        hole[1],
        1e3 * ((seen[0] - hole[0]).powi(2) + (seen[1] - hole[1]).powi(2)).sqrt(),
        plan.q.len(),
        path.len(),
        1e3 * off(&end),
        1e3 * aimed,
        end[2],
        1e3 * dev,
        logged.len(),
        1e3 * end_to_target,
        st.detail,
        t_test.elapsed().as_secs_f64()
    );
    ex.terminate(10).unwrap();
    kb.terminate(10);
    sim.terminate(10);
    let _ = std::fs::remove_dir_all(&dir);
}
