//! Issue 15, per-tick logging over the bus: the simulator (200 Hz), the executor in reactive
//! mode and the logger as separate processes on udpm (private network namespace). A reactive
//! plan at the default `--log-ticks 20` puts every 10th controller tick (and every held one) on
//! CONTROL_TICK; a second executor with `--log-ticks all` puts every tick there. The logger
//! records them; they decode with every field, and `apprentice replay ticks` summarises them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::apprentice::{control_tick_t, exec_status_t, plan_t};
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_tests::{
    approval, isolated, plan_ended, run_apprentice, spawn_service, temp_dir, wait_heartbeats,
    ChildGuard,
};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

/// dual_arm's right arm from `from` by `sign` x a small joint step, over 1.5 s in 6 knots.
fn plan(id: &str, robot: &Robot, from: &[f64], sign: f64) -> plan_t {
    let g = robot.joint_group("right_arm").unwrap();
    let names: Vec<String> = g
        .dofs
        .iter()
        .map(|&d| robot.model.dofs()[d].name.clone())
        .collect();
    let dir = [0.1, 0.08, 0.0, -0.12, 0.0, 0.06, 0.0];
    let n = 6;
    plan_t {
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "dual_arm".into(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: n,
        t: (0..n).map(|k| 1.5 * k as f64 / (n - 1) as f64).collect(),
        q: (0..n)
            .map(|k| {
                let a = sign * k as f64 / (n - 1) as f64;
                from.iter().zip(dir).map(|(q, u)| q + a * u).collect()
            })
            .collect(),
        ..Default::default()
    }
}

fn spawn(name: &str, args: &[&str]) -> ChildGuard {
    spawn_service(URL, name, args)
}

/// Sends `p` and its approval; returns the plan's final status.
fn run_plan(lcm: &Lcm, p: &plan_t) -> exec_status_t {
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    lcm.publish_on(channels::PLAN, p).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    lcm.publish_on(channels::PLAN_APPROVAL, &approval(p))
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Ok(m) = statuses.recv_timeout(Duration::from_millis(50)) {
            let s = m.msg;
            if plan_ended(&s, &p.plan_id) {
                return s;
            }
        }
    }
    panic!("plan {} did not end within 30 s", p.plan_id);
}

/// The right arm's measured joints (in `names` order) from the newest robot state.
fn measured(lcm: &Lcm, names: &[String]) -> Vec<f64> {
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100).unwrap();
    let s = states.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    names
        .iter()
        .map(|n| {
            let i = s.joint_name.iter().position(|x| x == n).unwrap();
            f64::from(s.joint_position[i])
        })
        .collect()
}

/// The controller ticks a final status counts (`...; reactive: tick N, ...`).
fn ticks_of(st: &exec_status_t) -> u64 {
    let i = st.detail.find("reactive: tick ").expect(&st.detail) + "reactive: tick ".len();
    st.detail[i..]
        .split(',')
        .next()
        .and_then(|n| n.parse().ok())
        .expect(&st.detail)
}

#[test]
fn reactive_plans_put_their_controller_ticks_on_the_bus_and_in_the_log() {
    if !isolated("reactive_plans_put_their_controller_ticks_on_the_bus_and_in_the_log") {
        return;
    }
    let dir = temp_dir("control-tick");
    let robot = Robot::load("dual_arm").unwrap();
    let lcm = Lcm::new(URL).unwrap();
    let out = dir.display().to_string();
    let mut logger = spawn(
        "apprentice-logger",
        &["--out", &out, "--prefix", "ticks", "--no-foxglove"],
    );
    let mut sim = spawn(
        "apprentice-sim",
        &[
            "--robot",
            "dual_arm",
            "--scene",
            "pick_drop",
            "--rate-hz",
            "200",
            "--camera-hz",
            "0",
        ],
    );
    let reactive = ["--robot", "dual_arm", "--mode", "reactive"];
    let mut ex = spawn("apprentice-executor", &reactive);
    wait_heartbeats(&lcm, &["logger", "sim", "executor"]);
    let names = plan("x", &robot, &[0.0; 7], 1.0).joint_names;
    let out1 = plan("decimated", &robot, &measured(&lcm, &names), 1.0);
    let st1 = run_plan(&lcm, &out1);
    assert_eq!(st1.state, exec_status_t::STATE_DONE, "{}", st1.detail);
    ex.terminate(10).unwrap();
    // The same motion back with every tick logged.
    let mut ex = spawn(
        "apprentice-executor",
        &[&reactive[..], &["--log-ticks", "all"]].concat(),
    );
    wait_heartbeats(&lcm, &["executor"]);
    let back = plan("every", &robot, &measured(&lcm, &names), -1.0);
    let st2 = run_plan(&lcm, &back);
    assert_eq!(st2.state, exec_status_t::STATE_DONE, "{}", st2.detail);
    // (the final ticks are published in the cycle that ends the plan; give the logger a moment)
    std::thread::sleep(Duration::from_millis(500));
    ex.terminate(10).unwrap();
    assert!(logger.terminate(20).unwrap().success());
    sim.terminate(10);

    let mcap = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let contents = apprentice_logger::reader::Contents::read(&mcap).unwrap();
    assert!(contents.error.is_none(), "{:?}", contents.error);
    let ticks: Vec<control_tick_t> = contents
        .messages
        .iter()
        .filter(|m| m.channel.topic == "CONTROL_TICK")
        .map(|m| control_tick_t::decode(&m.data).unwrap())
        .collect();
    let of =
        |id: &str| -> Vec<&control_tick_t> { ticks.iter().filter(|t| t.plan_id == id).collect() };
    let (dec, all) = (of("decimated"), of("every"));

    // Every record decodes with consistent fields: the 7 right-arm joints, one effector with a
    // 6-component wrench, one path, the path and posture residuals.
    for t in dec.iter().chain(&all) {
        assert_eq!(t.joint_names, names, "tick {}", t.tick);
        assert_eq!((t.q.len(), t.qdot.len()), (7, 7));
        assert_eq!(t.effectors, vec!["right".to_string()]);
        assert_eq!(t.wrench.len(), 1);
        assert_eq!(t.wrench[0].len(), 6);
        assert_eq!(t.paths.len(), 1);
        assert!(t.paths[0].length > 0.01 && t.paths[0].s <= t.paths[0].length + 1e-9);
        let kinds: Vec<&str> = t.soft.iter().map(|s| s.kind.as_str()).collect();
        assert!(
            kinds.contains(&"Path") && kinds.contains(&"Posture"),
            "{kinds:?}"
        );
        assert!(t.dt > 0.0 && t.dt <= 0.1, "dt {}", t.dt);
        assert!(t.solve_time_s > 0.0 && t.tick_time_s >= t.solve_time_s);
        if t.missed {
            assert!(t.qdot.iter().all(|v| *v == 0.0));
        }
    }
    // Decimated: ticks 1, 11, 21, ... each exactly once (plus every held one): 20 Hz of the
    // 200 Hz control rate.
    let every10: Vec<i64> = dec.iter().map(|t| t.tick).filter(|k| k % 10 == 1).collect();
    let want: Vec<i64> = (0..every10.len() as i64).map(|i| 1 + 10 * i).collect();
    assert_eq!(every10, want);
    assert!(dec.iter().all(|t| t.tick % 10 == 1 || t.missed));
    // As many as the executor's final status counts ticks: ticks 1, 11, ... up to the last.
    let (n1, n2) = (ticks_of(&st1), ticks_of(&st2));
    assert_eq!(every10.len() as u64, n1.div_ceil(10), "{} ticks", n1);
    let span =
        |v: &[&control_tick_t]| (v.last().unwrap().utime - v.first().unwrap().utime) as f64 * 1e-6;
    let dec_hz = (every10.len() - 1) as f64 / span(&dec);
    // All: every tick from 1 on, once.
    let all_ticks: Vec<i64> = all.iter().map(|t| t.tick).collect();
    assert_eq!(all_ticks, (1..=all.len() as i64).collect::<Vec<_>>());
    assert_eq!(all.len() as u64, n2);
    let all_hz = (all.len() - 1) as f64 / span(&all);
    eprintln!(
        "CONTROL_TICK: decimated {} records ({} held) of {n1} ticks at {dec_hz:.1} Hz; all {} records ({} held) at {all_hz:.1} Hz",
        dec.len(),
        dec.iter().filter(|t| t.missed).count(),
        all.len(),
        all.iter().filter(|t| t.missed).count()
    );
    // (clock-time rates: the executor's loop paces itself at 200 Hz and ticks once per new
    // clock time; a loaded machine makes its ticks longer, never more frequent)
    assert!(dec_hz > 0.0 && dec_hz <= 20.5, "{dec_hz} Hz");
    assert!(all_hz > 0.0 && all_hz <= 205.0, "{all_hz} Hz");
    // The progress rises to the path's end over the plan.
    let last = all.last().unwrap();
    assert!(
        last.paths[0].s > 0.99 * last.paths[0].length,
        "{:?}",
        last.paths[0]
    );
    assert!(all
        .windows(2)
        .all(|w| w[1].paths[0].s >= w[0].paths[0].s - 1e-9));

    // `apprentice replay ticks` summarises the same records.
    let r = run_apprentice(
        None,
        &["replay", "ticks", mcap.to_str().unwrap(), "--json"],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    let plans = v.as_array().unwrap();
    assert_eq!(plans.len(), 2, "{v}");
    assert_eq!(plans[0]["plan_id"], "decimated");
    assert_eq!(plans[0]["records"].as_u64(), Some(dec.len() as u64));
    assert_eq!(
        plans[0]["held"].as_u64(),
        Some(dec.iter().filter(|t| t.missed).count() as u64)
    );
    assert_eq!(plans[1]["records"].as_u64(), Some(all.len() as u64));
    assert_eq!(plans[1]["last_tick"].as_i64(), Some(all.len() as i64));
    let path_max = all
        .iter()
        .flat_map(|t| t.soft.iter())
        .filter(|s| s.kind == "Path" && s.index == 0)
        .map(|s| s.error)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(
        plans[1]["soft"]["Path[0]"]["max_error"].as_f64(),
        Some(path_max)
    );
    let text = run_apprentice(None, &["replay", "ticks", mcap.to_str().unwrap()], None);
    assert!(text.ok, "{}", text.stderr);
    assert!(
        text.stdout
            .contains(&format!("plan every: {} ticks logged", all.len())),
        "{}",
        text.stdout
    );
}
