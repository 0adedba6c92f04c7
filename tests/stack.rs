//! The launched stack as separate processes on udpm inside a private network namespace:
//! `apprentice up` starts apprentice-sim, apprentice-perception and apprentice-kb; their
//! heartbeats arrive, robot states come at >= 95 Hz, joint commands signed with the session's
//! key move the simulated robot (unsigned or wrongly signed ones do not),
//! the simulator's camera images become object poses within 1 cm of the simulator's ground
//! truth, a SIGKILLed service is restarted (new pid, heartbeats again), and SIGTERM stops the
//! services in reverse start order with exit status 0.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{heartbeat_t, joint_command_t};
use apprentice_lcmtypes::channels;
use apprentice_service::command_auth::{CommandKey, Signer};
use apprentice_service::{Clock, SystemClock};
use apprentice_tests::{isolated, spawn_up, temp_dir, workspace_bin, ChildGuard};
use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

#[test]
fn launcher_runs_sim_perception_kb_and_stops_in_order() {
    if !isolated("launcher_runs_sim_perception_kb_and_stops_in_order") {
        return;
    }
    let logs = temp_dir("stack-logs");
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 100).unwrap();
    let scene_states = lcm.subscribe_on(channels::SIM_SCENE_STATE, 100).unwrap();
    let (mut up, lines, reader) = spawn_up("sim,perception,kb", &logs);

    // Heartbeats of the three services (state ok).
    let mut seen = BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while seen.len() < 3 && Instant::now() < deadline {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
            if h.msg.state == heartbeat_t::STATE_OK {
                seen.insert(h.msg.service.clone());
            }
        }
    }
    let want: BTreeSet<String> = ["kb", "perception", "sim"].map(String::from).into();
    assert_eq!(
        seen,
        want,
        "launcher output:\n{}",
        lines.lock().unwrap().join("\n")
    );

    // Robot state rate over 2 s of wall time (speed 1).
    while states.recv_timeout(Duration::ZERO).is_ok() {}
    let t0 = Instant::now();
    let mut n = 0;
    let (mut first, mut last) = (0i64, 0i64);
    while t0.elapsed() < Duration::from_secs(2) {
        if let Ok(m) = states.recv_timeout(Duration::from_millis(100)) {
            if n == 0 {
                first = m.msg.utime;
            }
            last = m.msg.utime;
            n += 1;
        }
    }
    let rate = n as f64 / t0.elapsed().as_secs_f64();
    assert!(rate >= 95.0, "robot state at {rate:.1} Hz");
    // sim time advances 10 ms per state
    assert_eq!(last - first, (n - 1) * 10_000);

    // Commands are authenticated (issue 19, finding 6): `up` wrote this session's key (0600),
    // and a command without its tag, or with a tag under another key, does not move the robot.
    let key_path = logs.join("state").join("command.key");
    let mode = std::os::unix::fs::PermissionsExt::mode(
        &std::fs::metadata(&key_path).unwrap().permissions(),
    ) & 0o777;
    assert_eq!(mode, 0o600, "{}", key_path.display());
    let key = CommandKey::load(&key_path).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    let cmd = joint_command_t {
        utime: 0,
        plan_id: "stack-test".into(),
        num_joints: 1,
        joint_names: vec!["torso_yaw".into()],
        positions: vec![0.05],
        max_velocity: vec![0.0],
        ..Default::default()
    };
    let torso = |m: &apprentice_lcmtypes::bot_core::robot_state_t| {
        let k = m.joint_name.iter().position(|j| j == "torso_yaw").unwrap();
        m.joint_position[k]
    };
    lcm.publish_on(channels::ROBOT_COMMAND, &cmd).unwrap();
    let mut forged = cmd.clone();
    Signer::new(CommandKey::generate()).sign(
        channels::ROBOT_COMMAND.name(),
        &mut forged,
        SystemClock.now_utime(),
    );
    lcm.publish_on(channels::ROBOT_COMMAND, &forged).unwrap();
    let mut refusals = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while refusals.len() < 2 && Instant::now() < deadline {
        if let Ok(e) = errors.recv_timeout(Duration::from_millis(100)) {
            if e.msg.request_id == "stack-test" {
                refusals.push(e.msg.message);
            }
        }
    }
    assert_eq!(refusals.len(), 2, "{refusals:?}");
    assert!(
        refusals[0].contains("carries no authentication tag"),
        "{refusals:?}"
    );
    assert!(refusals[1].contains("does not verify"), "{refusals:?}");
    // a second of robot states: still at 0
    while states.recv_timeout(Duration::ZERO).is_ok() {}
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) {
        if let Ok(m) = states.recv_timeout(Duration::from_millis(100)) {
            assert!(torso(&m.msg).abs() < 1e-9, "moved by an unsigned command");
        }
    }
    // Signed with the session's key, it moves the robot.
    let mut signed = cmd.clone();
    Signer::new(key).sign(
        channels::ROBOT_COMMAND.name(),
        &mut signed,
        SystemClock.now_utime(),
    );
    lcm.publish_on(channels::ROBOT_COMMAND, &signed).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut moved = false;
    while !moved && Instant::now() < deadline {
        if let Ok(m) = states.recv_timeout(Duration::from_millis(100)) {
            moved = (torso(&m.msg) - 0.05).abs() < 1e-6;
        }
    }
    assert!(moved, "torso_yaw reached 0.05 rad");

    // Perceived object poses against the simulator's ground truth.
    let truth = scene_states
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut checked = BTreeSet::new();
    while checked.len() < 2 && Instant::now() < deadline {
        let Ok(p) = poses.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        for o in p.msg.objects.iter().filter(|o| !o.stale) {
            let t = truth.objects.iter().find(|t| t.name == o.name).unwrap();
            let err: f64 = (0..3)
                .map(|i| (o.position[i] - t.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                err < 0.01,
                "{}: perceived {:?}, truth {:?}",
                o.name,
                o.position,
                t.position
            );
            checked.insert(o.name.clone());
        }
    }
    let objects: BTreeSet<String> = ["container", "cylinder"].map(String::from).into();
    assert_eq!(checked, objects);

    // A crashed service is restarted: SIGKILL the kb, it comes back (1 s backoff) with a new pid
    // and heartbeats again.
    let kb_pid = |lines: &[String], nth: usize| -> Option<u32> {
        lines
            .iter()
            .filter(|l| l.starts_with("[up] kb started (pid "))
            .nth(nth)
            .and_then(|l| l.split("(pid ").nth(1)?.split(')').next()?.parse().ok())
    };
    let first_pid = kb_pid(&lines.lock().unwrap(), 0).expect("kb start line");
    let killed = Command::new("kill")
        .args(["-KILL", &first_pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut second_pid = None;
    while second_pid.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
        second_pid = kb_pid(&lines.lock().unwrap(), 1);
    }
    let second_pid = second_pid
        .unwrap_or_else(|| panic!("kb not restarted:\n{}", lines.lock().unwrap().join("\n")));
    assert_ne!(second_pid, first_pid);
    assert!(lines
        .lock()
        .unwrap()
        .iter()
        .any(|l| l.starts_with("[up] kb exited (signal: 9") && l.contains("restarting in 1 s")));
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut back = false;
    while !back && Instant::now() < deadline {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
            back = h.msg.service == "kb" && h.msg.pid == second_pid as i32;
        }
    }
    assert!(
        back,
        "no heartbeat from the restarted kb (pid {second_pid})"
    );

    // Ordered shutdown: SIGTERM to the launcher, services stopped in reverse start order.
    let status = up.terminate(30).expect("launcher exited");
    reader.join().unwrap();
    let text = lines.lock().unwrap().join("\n");
    assert_eq!(status.code(), Some(0), "{text}");
    let pos = |s: &str| {
        text.find(s)
            .unwrap_or_else(|| panic!("no '{s}' in:\n{text}"))
    };
    assert!(
        pos("[up] sim stopped (exit status: 0)") < pos("[up] perception stopped (exit status: 0)")
    );
    assert!(
        pos("[up] perception stopped (exit status: 0)") < pos("[up] kb stopped (exit status: 0)")
    );
    assert!(text.contains("[up] all services stopped"));
    // Per-service log files in the session directory.
    let session = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("session.json").exists())
        .unwrap();
    for s in ["sim", "perception", "kb"] {
        let log = std::fs::read_to_string(session.join(format!("{s}.log"))).unwrap();
        assert!(log.contains(&format!("{s}: ")), "{s}.log: {log}");
    }
}

/// Is process `pid` gone (or a zombie nobody has reaped yet)?
fn gone(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // `pid (comm) S ...`: the state follows the last ')'
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
    }
}

/// Issue 19, finding 3 (launcher): after kill -9 of `apprentice up` its services kept running as
/// orphans, and a second `up` on the same log directory started a second stack. Now a second
/// `up` refuses naming the running session and its pid, and the services die with the launcher.
#[test]
fn services_die_with_the_launcher_and_a_second_up_on_the_logs_refuses() {
    if !isolated("services_die_with_the_launcher_and_a_second_up_on_the_logs_refuses") {
        return;
    }
    let logs = temp_dir("stack-single");
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000).unwrap();
    let up = |logs: &std::path::Path| {
        Command::new(workspace_bin("apprentice"))
            .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
            .args(["--only", "sim,kb", "--logs"])
            .arg(logs)
            // (nobody reads the service lines: a full pipe would block the launcher)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut first = ChildGuard(Some(up(&logs)));
    let launcher = first.0.as_ref().unwrap().id();
    // the services' pids, from their heartbeats
    let mut pids = std::collections::BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while pids.len() < 2 && Instant::now() < deadline {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
            pids.insert(h.msg.service.clone(), h.msg.pid);
        }
    }
    assert_eq!(pids.len(), 2, "{pids:?}");

    let mut second = ChildGuard(Some(up(&logs)));
    let deadline = Instant::now() + Duration::from_secs(15);
    while second.0.as_mut().unwrap().try_wait().unwrap().is_none() {
        // (the guard kills it when this fails)
        assert!(
            Instant::now() < deadline,
            "a second up on the same logs kept running"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let second = second.0.take().unwrap().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "a second up started");
    assert!(
        stderr.contains(&format!(
            "{} is in use by `apprentice up` session",
            logs.display()
        )) && stderr.contains(&format!("pid {launcher}")),
        "{stderr}"
    );
    // the second up started nothing: still one kb, one sim
    let mut instances = BTreeSet::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(2500) {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(100)) {
            instances.insert((h.msg.service.clone(), h.msg.pid));
        }
    }
    assert_eq!(instances.len(), 2, "{instances:?}");

    // kill -9 of the launcher: its services go with it
    let mut c = first.0.take().unwrap();
    c.kill().unwrap();
    c.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while !pids.values().all(|&p| gone(p)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let alive: Vec<_> = pids.iter().filter(|(_, &p)| !gone(p)).collect();
    assert!(alive.is_empty(), "orphans after kill -9 of up: {alive:?}");
    // and the log directory is free again
    let mut third = ChildGuard(Some(up(&logs)));
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut back = BTreeSet::new();
    while back.len() < 2 && Instant::now() < deadline {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
            if !pids.values().any(|&p| p == h.msg.pid) {
                back.insert(h.msg.service.clone());
            }
        }
    }
    assert_eq!(back.len(), 2, "{back:?}");
    assert!(third.terminate(20).unwrap().success());
}

fn mcap_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(mcap_files(&p));
        } else if p.extension().is_some_and(|x| x == "mcap") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// Issue 19, finding 11: `apprentice up` has its logger rotate files (every 600 s unless told),
/// so a crash leaves at most the newest file without its summary; a nonsense period is refused
/// before anything starts.
#[test]
fn up_rotates_the_session_log_and_refuses_a_negative_period() {
    if !isolated("up_rotates_the_session_log_and_refuses_a_negative_period") {
        return;
    }
    let logs = temp_dir("stack-rotate");
    let bad = Command::new(workspace_bin("apprentice"))
        .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
        .args(["--only", "sim,logger", "--log-rotate-s=-1", "--logs"])
        .arg(&logs)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--log-rotate-s -1: seconds, 0 or more"),
        "{err}"
    );
    assert!(mcap_files(&logs).is_empty());

    let ok = Command::new(workspace_bin("apprentice"))
        .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
        .args([
            "--only",
            "sim,logger",
            "--log-rotate-s",
            "1",
            "--duration",
            "3.6",
        ])
        .arg("--logs")
        .arg(&logs)
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let files = mcap_files(&logs);
    assert!(
        (3..=5).contains(&files.len()),
        "{} files: {files:?}",
        files.len()
    );
}
