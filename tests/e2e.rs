//! The product's loop as separate processes on a real udpm bus (private network namespace):
//! simulator -> camera images -> perception -> object poses -> sequencer (a task model learned from
//! one demonstration) -> planner -> preview -> approval (scripted operator) -> executor -> simulator;
//! success is the simulator's physical check, not the planner's status.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::channels;
use apprentice_tests::{isolated, repo_root, temp_dir, workspace_bin, ChildGuard};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn pick_drop_learned_from_one_demo_succeeds_over_lcm_as_separate_processes() {
    if !isolated("pick_drop_learned_from_one_demo_succeeds_over_lcm_as_separate_processes") {
        return;
    }
    let dir = temp_dir("e2e");
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    // Teach: 7 generated demos per (object, mode), the KB, then the task from one demo.
    apprentice_tests::learn_pick_drop_task(&dir);

    // One scene file for the simulator and perception.
    let scene = repo_root().join("services/sim/scenes/pick_drop.toml");
    let scene = scene.to_str().unwrap();
    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let scene_states = lcm.subscribe_on(channels::SIM_SCENE_STATE, 100).unwrap();
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 10).unwrap();
    let spawn = |bin: &str, args: &[&str]| {
        ChildGuard(Some(
            Command::new(workspace_bin(bin))
                .args(args)
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        ))
    };
    let mut services = [
        spawn(
            "apprentice-sim",
            &["--robot", "dual_arm", "--scene", scene, "--speed", "4"],
        ),
        spawn("apprentice-perception", &["--scene", scene]),
        spawn("apprentice-planner", &["--robot", "dual_arm"]),
        spawn("apprentice-executor", &["--robot", "dual_arm"]),
    ];
    // Perception sees the scene before the task starts.
    let p = poses.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    let mut names: Vec<&str> = p.objects.iter().map(|o| o.name.as_str()).collect();
    names.sort();
    assert_eq!(names, ["container", "cylinder"]);

    let seq = Command::new(workspace_bin("apprentice-sequencer"))
        .args([
            "--robot",
            "dual_arm",
            "--task",
            "pick-drop",
            "--model",
            &d("pick.json"),
        ])
        .args(["--auto-approve", "--operator", "autonomous"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut guard = ChildGuard(Some(seq));
    let deadline = Instant::now() + Duration::from_secs(240);
    let status = loop {
        if let Some(st) = guard.0.as_mut().unwrap().try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "sequencer did not finish");
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = guard.0.take().unwrap().wait_with_output().unwrap();
    assert!(status.success());
    let last: Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(
        (
            last["state"].as_i64(),
            last["step"].as_i64(),
            last["num_steps"].as_i64()
        ),
        (Some(3), Some(6), Some(6)),
        "{last}"
    );

    // The simulator's physical checks, on a scene state published after the task.
    while scene_states.recv_timeout(Duration::ZERO).is_ok() {}
    let s = scene_states
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    let checks: Vec<(&str, bool)> = s.checks.iter().map(|c| (c.name.as_str(), c.ok)).collect();
    assert!(s.success, "{checks:?}");
    assert_eq!(checks.len(), 3);
    assert!(s.effectors.iter().all(|e| e.holding.is_empty()));
    for g in services.iter_mut().rev() {
        assert!(g.terminate(5).unwrap().success());
    }
}

/// `apprentice demo ARGS --json --out DIR`: its JSON result (logs land in DIR too).
fn demo_json(dir: &std::path::Path, args: &[&str]) -> Value {
    let out = Command::new(workspace_bin("apprentice"))
        .arg("demo")
        .args(args)
        .args(["--json", "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `apprentice demo --task 1 --trials N`: pick-drop in lock step (the MCAP log lands in DIR).
fn demo_pick_drop(dir: &std::path::Path, trials: u32) -> Value {
    demo_json(dir, &["--task", "1", "--trials", &trials.to_string()])
}

#[test]
fn a_demo_session_leaves_an_mcap_that_python_reads_and_replan_reproduces() {
    let dir = temp_dir("demo-log");
    let result = demo_pick_drop(&dir, 2);
    assert_eq!(
        (
            result["tasks"][0]["trials"].as_i64(),
            result["tasks"][0]["successes"].as_i64()
        ),
        (Some(2), Some(2))
    );
    let log = dir.join("demo-dual_arm-autonomous-none-seed0.mcap");
    let v = apprentice_tests::mcap_check(&log, false);
    assert_eq!(
        (v["complete"].as_bool(), v["error"].is_null()),
        (Some(true), true)
    );
    let topics: Vec<&str> = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    for t in [
        "PLAN_REQUEST",
        "PLAN",
        "PLAN_APPROVAL",
        "TASK_STEP",
        "EXEC_STATUS",
        "EST_ROBOT_STATE",
        "SIM_SCENE_STATE",
    ] {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }
    let replan = Command::new(workspace_bin("apprentice"))
        .args(["replay", "replan"])
        .arg(&log)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&replan.stdout);
    assert!(
        replan.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&replan.stderr)
    );
    let summary = text.lines().last().unwrap();
    assert!(
        summary.ends_with(" passed, 0 failed") && !summary.starts_with("0 passed"),
        "{summary}"
    );
    let passed: usize = summary.split(' ').next().unwrap().parse().unwrap();

    // `replay requests`: every logged request as a PlanRequest file the planner takes again.
    let out_dir = dir.join("requests");
    let dump = Command::new(workspace_bin("apprentice"))
        .args(["replay", "requests"])
        .arg(&log)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&dump.stdout);
    assert!(dump.status.success(), "{text}");
    assert_eq!(
        text.lines().last().unwrap(),
        format!("{passed} request(s) written to {}", out_dir.display())
    );
    let files: Vec<_> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), passed);
    for f in &files {
        let req: apprentice_contract::PlanRequest =
            serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        assert_eq!(req.robot, "dual_arm", "{}", f.display());
        assert!(!req.effectors.is_empty(), "{}", f.display());
    }
    assert!(text.contains("plan status 0"), "{text}");
    // The PNG chart beside the JSON.
    let png = std::fs::read(dir.join("demo-dual_arm-autonomous-none-seed0.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn replaying_a_demo_log_to_a_live_planner_reproduces_its_plans() {
    use apprentice_lcm::Message;
    use apprentice_lcmtypes::apprentice::plan_t;
    use std::collections::BTreeMap;
    if !isolated("replaying_a_demo_log_to_a_live_planner_reproduces_its_plans") {
        return;
    }
    let dir = temp_dir("replay-plans");
    demo_pick_drop(&dir, 1);
    let log = dir.join("demo-dual_arm-autonomous-none-seed0.mcap");
    let contents = apprentice_logger::reader::Contents::read(&log).unwrap();
    let logged: BTreeMap<String, plan_t> = contents
        .messages
        .iter()
        .filter(|m| m.channel.topic == "PLAN")
        .map(|m| plan_t::decode(&m.data).unwrap())
        .map(|p| (p.request_id.clone(), p))
        .collect();
    assert!(logged.len() >= 6, "{} plans logged", logged.len());

    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let plans = lcm.subscribe_on(channels::PLAN, 100).unwrap();
    let mut planner = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-planner"))
            .args(["--robot", "dual_arm"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(1500));
    let play = Command::new(workspace_bin("apprentice"))
        .args([
            "replay",
            "play",
            "--channels",
            "PLAN_REQUEST",
            "--rate",
            "20",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        play.status.success(),
        "{}",
        String::from_utf8_lossy(&play.stderr)
    );
    let mut got = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.len() < logged.len() && Instant::now() < deadline {
        if let Ok(p) = plans.recv_timeout(Duration::from_millis(200)) {
            got.insert(p.msg.request_id.clone(), p.msg);
        }
    }
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        logged.keys().collect::<Vec<_>>()
    );
    for (id, want) in &logged {
        let p = &got[id];
        assert_eq!(
            (p.status, &p.joint_names, &p.t),
            (want.status, &want.joint_names, &want.t),
            "{id}"
        );
        let dq =
            p.q.iter()
                .flatten()
                .zip(want.q.iter().flatten())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        assert!(dq < 1e-9, "{id}: replanned trajectory differs by {dq} rad");
    }
    assert!(planner.terminate(5).unwrap().success());
}

/// `apprentice demo --processes`: the trials on the real stack (simulator, perception, planner,
/// executor, logger and one sequencer per trial as separate processes on udpm, in the private
/// namespace the demo makes for itself). A 2 cm tracking field drives the held cylinder into
/// the bore wall when nobody watches; the scripted operator pauses the executor over the bus,
/// nudges the hand back onto the extraction line and replans the rest.
#[test]
fn the_demo_on_separate_processes_corrects_an_extraction_over_the_bus() {
    let dir = temp_dir("demo-processes");
    let run = |mode: &str| -> Value {
        demo_json(
            &dir,
            &[
                "--processes",
                "--task",
                "2",
                "--trials",
                "1",
                mode,
                "--tracking-error",
                "field:0.02",
            ],
        )
    };
    let wall = |r: &Value| {
        let t = &r["tasks"][0]["trial_results"][0];
        let c = t["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == "max_wall_offset_m")
            .unwrap()
            .clone();
        (
            t["success"].as_bool().unwrap(),
            c["value"].as_f64().unwrap(),
        )
    };
    let auto = run("--autonomous");
    assert_eq!(auto["stack"], "processes");
    let (ok, offset) = wall(&auto);
    assert!(!ok && offset > 0.010, "autonomous: {offset}");
    let shared = run("--shared");
    let (ok, offset) = wall(&shared);
    assert!(ok && offset < 0.008, "shared: {offset}");
    let t = &shared["tasks"][0]["trial_results"][0];
    assert!(t["corrections"].as_u64().unwrap() >= 1, "{t}");
    assert_eq!(shared["tasks"][0]["planned"].as_u64(), Some(1));
    // apprentice-logger recorded the trial: a complete MCAP that Python reads, with the
    // executor's pause among the messages.
    let logs = dir.join("demo-dual_arm-shared-none-field0.02-processes-seed0/task2");
    let mcap = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let v = apprentice_tests::mcap_check(&mcap, false);
    assert_eq!(
        (v["complete"].as_bool(), v["error"].is_null()),
        (Some(true), true),
        "{v}"
    );
    let channels = v["channels"].to_string();
    assert!(channels.contains("EXEC_CONTROL"), "{channels}");
}

/// Issue 15: the reactive executor (apprentice-control on the measured joints and wrist wrench)
/// extracts the cylinder under the 2 cm tracking field with the contact model on, autonomously,
/// on separate processes (simulator at 200 Hz, executor `--mode reactive`, planner, perception,
/// sequencer, logger over udpm). Where streaming leaves the bore axis by more than the 1 cm
/// clearance (the test above), the controller keeps the cylinder off the wall, so the wrist
/// feels almost no lateral force.
#[test]
fn a_reactive_extraction_over_the_bus_keeps_off_the_bore_wall() {
    use apprentice_lcm::Message;
    use apprentice_lcmtypes::apprentice::exec_status_t;
    use apprentice_lcmtypes::bot_core::robot_state_t;
    let dir = temp_dir("demo-reactive");
    let r = demo_json(
        &dir,
        &[
            "--processes",
            "--task",
            "2",
            "--trials",
            "1",
            "--autonomous",
            "--tracking-error",
            "field:0.02",
            "--contact",
            "on",
            "--executor",
            "reactive",
            // (half the usual 5x: 200 Hz of simulation and control is 400 Hz of wall time)
            "--speed",
            "2",
        ],
    );
    let t = &r["tasks"][0]["trial_results"][0];
    let wall = t["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "max_wall_offset_m")
        .unwrap()["value"]
        .as_f64()
        .unwrap();
    assert!(t["success"].as_bool().unwrap(), "{t}");
    assert!(wall < 0.009, "the cylinder left the bore axis by {wall} m");
    let logs =
        dir.join("demo-dual_arm-autonomous-none-field0.02-contact-reactive-processes-seed0/task2");
    let mcap = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let contents = apprentice_logger::reader::Contents::read(&mcap).unwrap();
    // The largest wrist force (either hand) the simulator reported during the trial.
    let mut fmax: f64 = 0.0;
    let mut states = 0;
    for m in contents
        .messages
        .iter()
        .filter(|m| m.channel.topic == "EST_ROBOT_STATE")
    {
        let s = robot_state_t::decode(&m.data).unwrap();
        states += 1;
        for f in [&s.force_torque.l_hand_force, &s.force_torque.r_hand_force] {
            let n = f.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
            fmax = fmax.max(n);
        }
    }
    assert!(states > 1000, "{states} robot states logged");
    assert!(fmax < 5.0, "wrist force up to {fmax} N");
    // The executor ran the plans reactively and said so in its status.
    let details: Vec<String> = contents
        .messages
        .iter()
        .filter(|m| m.channel.topic == "EXEC_STATUS")
        .map(|m| exec_status_t::decode(&m.data).unwrap().detail)
        .filter(|d| d.contains("reactive: tick"))
        .collect();
    assert!(details.len() > 10, "{} reactive statuses", details.len());
    // Deadline misses per plan (the status says how many ticks were held), summed over the
    // plans' final statuses: reported, not asserted (wall-clock on a shared machine).
    let mut ends: Vec<&String> = details
        .iter()
        .filter(|d| d.starts_with("reached") || d.starts_with("did not"))
        .collect();
    // (the executor repeats its last terminal status while idle)
    ends.dedup();
    let misses: Vec<u64> = ends
        .iter()
        .filter_map(|d| {
            let i = d.find(" deadline misses")?;
            d[..i].rsplit(' ').next()?.parse().ok()
        })
        .collect();
    eprintln!(
        "reactive extraction over the bus: wall offset {wall:.4} m, wrist force up to {fmax:.2} N, {states} states, deadline misses per plan {misses:?}"
    );
}
