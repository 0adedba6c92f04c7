//! Services as separate processes on a real udpm bus (private network namespace), with a Python
//! liblcm peer on the same bus.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_lcmtypes::channels;
use apprentice_scene::{Renderer, Scene};
use apprentice_tests::{
    isolated, lcm_files, python, repo_root, temp_dir, workspace_bin, ChildGuard,
};
use rand::SeedableRng;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

#[test]
fn kb_and_perception_serve_rust_and_python_peers() {
    if !isolated("kb_and_perception_serve_rust_and_python_peers") {
        return;
    }
    let dir = temp_dir("services");
    let scene_path = repo_root().join("services/perception/scenes/three_objects.toml");
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 100).unwrap();
    let replies = lcm.subscribe_on(channels::KB_REPLY, 10).unwrap();
    let mut kb = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-kb"))
            .arg("--store")
            .arg(dir.join("store"))
            .spawn()
            .unwrap(),
    ));
    let mut perception = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-perception"))
            .arg("--scene")
            .arg(&scene_path)
            .spawn()
            .unwrap(),
    ));

    // Both services announce themselves within a few seconds.
    let mut seen = BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while seen.len() < 2 && Instant::now() < deadline {
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
            if h.msg.state == heartbeat_t::STATE_OK {
                seen.insert(h.msg.service.clone());
            }
        }
    }
    assert_eq!(
        seen,
        BTreeSet::from(["kb".to_string(), "perception".to_string()])
    );

    // Python (reference liblcm) asks the KB for its (empty) entry list.
    let pydir = temp_dir("services-py");
    let mut gen = Command::new(python());
    gen.current_dir(repo_root())
        .args([
            "tests/interop/lcm_gen_python.py",
            "fingerprints",
            pydir.to_str().unwrap(),
        ])
        .args(lcm_files());
    assert!(gen.output().unwrap().status.success());
    let mut py = Command::new(python())
        .current_dir(repo_root())
        .args([
            "tests/interop/lcm_gen_python.py",
            "pub",
            pydir.to_str().unwrap(),
            "KB_QUERY",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let q = json!({"type": "apprentice.kb_query_t", "value": {
        "header": {"utime": 1, "request_id": "py-1", "sender": "python", "timeout_us": 0},
        "kind": 1, "filter": ""}});
    writeln!(py.stdin.take().unwrap(), "{q}").unwrap();
    assert!(py.wait().unwrap().success());
    let r = replies.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!((r.request_id.as_str(), r.nkeys), ("py-1", 0));

    // The CLI talks to the same service.
    let cli = |args: &[&str]| {
        Command::new(workspace_bin("apprentice"))
            .args(["kb", "remote", "--timeout", "5"])
            .args(args)
            .output()
            .unwrap()
    };
    let out = cli(&["query", "entry"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v, json!({"keys": [], "items": []}));
    let out = cli(&["fetch-task", "nope"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("kb refused request") && err.contains("code 7"),
        "{err}"
    );

    // A demo under a stored id is refused (issue 19, finding 9: it was replaced silently);
    // `submit --replace` deletes and submits.
    let data = repo_root().join("services/kb/tests/data/extract-seed5/kb/button__push");
    let first = data.join("button__push__000.json");
    let mut other: Value = serde_json::from_str(
        &std::fs::read_to_string(data.join("button__push__001.json")).unwrap(),
    )
    .unwrap();
    other["id"] = "button__push__000".into();
    let second = dir.join("second.json");
    std::fs::write(&second, other.to_string()).unwrap();
    let out = cli(&["submit", first.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = cli(&["submit", second.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err
                .contains("(code 8): ALREADY_EXISTS: demo \"button__push__000\" is already stored"),
        "{err}"
    );
    // What the store holds (a read-only look, beside the running service).
    let store_dir = dir.join("store");
    let shown = |key: &str| -> Value {
        let out = Command::new(workspace_bin("apprentice"))
            .args([
                "kb",
                "show",
                "--store",
                store_dir.to_str().unwrap(),
                "--kind",
                "demo",
                key,
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let want_first: Value =
        serde_json::from_str(&std::fs::read_to_string(&first).unwrap()).unwrap();
    assert_eq!(
        shown("button__push__000")["keyframes"],
        want_first["keyframes"]
    );
    let out = cli(&["submit", "--replace", second.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(shown("button__push__000")["keyframes"], other["keyframes"]);

    // A rendered camera image in; a Python subscriber decodes the object poses.
    let mut sub = Command::new(python())
        .current_dir(repo_root())
        .env("LCM_DEFAULT_URL", format!("{URL}&recv_buf_size=4194304"))
        .args([
            "tests/interop/lcm_gen_python.py",
            "sub",
            pydir.to_str().unwrap(),
            "OBJECT_POSES",
            "1",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(sub.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "READY");
    let scene = Scene::load(&scene_path).unwrap();
    let img = Renderer::new(scene.render_settings())
        .unwrap()
        .render(
            &scene.render_objects(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(4),
        )
        .unwrap();
    let msg = image_t {
        utime: 555,
        width: img.width() as i32,
        height: img.height() as i32,
        row_stride: img.width() as i32,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: img.as_bytes().len() as i32,
        data: img.as_bytes().to_vec(),
        nmetadata: 0,
        metadata: vec![],
    };
    lcm.publish_on(channels::CAMERA_IMAGE, &msg).unwrap();
    let got: Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
    assert!(sub.wait().unwrap().success());
    assert_eq!(got["type"], "apprentice.object_poses_t");
    assert_eq!(got["msg"]["image_utime"], 555);
    let names: BTreeSet<String> = got["msg"]["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap().to_string())
        .collect();
    let want: BTreeSet<String> = scene.objects.iter().map(|o| o.name.clone()).collect();
    assert_eq!(names, want);

    // SIGTERM: both stop cleanly.
    assert!(kb.terminate(5).unwrap().success());
    assert!(perception.terminate(5).unwrap().success());
}

#[test]
fn planner_plans_and_executor_runs_only_the_approved_plan() {
    use apprentice_lcmtypes::apprentice::{
        exec_status_t, plan_request_t, plan_t, request_header_t,
    };
    use apprentice_lcmtypes::bot_core::robot_state_t;
    if !isolated("planner_plans_and_executor_runs_only_the_approved_plan") {
        return;
    }
    let lcm = Lcm::new(URL).unwrap();
    let plans = lcm.subscribe_on(channels::PLAN, 10).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let commands = lcm.subscribe_on(channels::ROBOT_COMMAND, 1000).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    let mut planner = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-planner"))
            .args(["--robot", "iiwa14"])
            .spawn()
            .unwrap(),
    ));
    let mut executor = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-executor"))
            .args(["--robot", "iiwa14"])
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(1500));

    // The robot is at the request's start posture.
    let request_json =
        std::fs::read_to_string(repo_root().join("services/planner/examples/iiwa_grasp.json"))
            .unwrap();
    let req: Value = serde_json::from_str(&request_json).unwrap();
    let start: Vec<f32> = req["start"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let names: Vec<String> = (1..=7).map(|i| format!("iiwa_joint_{i}")).collect();
    let rs = robot_state_t {
        num_joints: 7,
        joint_name: names.clone(),
        joint_position: start.clone(),
        joint_velocity: vec![0.0; 7],
        joint_effort: vec![0.0; 7],
        ..Default::default()
    };
    // A robot that reports at 100 Hz and does not move (the executor starts a plan only on a
    // state newer than the approval).
    let _robot = RobotReporter::start(&lcm, rs);

    let header = |id: &str| request_header_t {
        utime: 1,
        request_id: id.into(),
        sender: "test".into(),
        timeout_us: 0,
    };
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &plan_request_t {
            header: header("plan-1"),
            robot: "iiwa14".into(),
            request_json,
        },
    )
    .unwrap();
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &plan_request_t {
            header: header("plan-bad"),
            robot: "iiwa14".into(),
            request_json: "{".into(),
        },
    )
    .unwrap();
    let p = plans.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    assert_eq!(
        (p.request_id.as_str(), p.status, p.num_joints, p.num_knots),
        ("plan-1", plan_t::STATUS_SOLVED, 7, 8)
    );
    assert!(p.max_position_m < 1e-6 && p.max_rotation_rad < 1e-6);
    let e = errors.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.service.as_str()),
        ("plan-bad", "planner")
    );

    // Nothing moves before the approval.
    std::thread::sleep(Duration::from_millis(300));
    assert!(commands.recv_timeout(Duration::ZERO).is_err());
    let cli = |args: &[&str]| {
        Command::new(workspace_bin("apprentice"))
            .args(args)
            .output()
            .unwrap()
    };
    let zeros = "0".repeat(64);
    let out = cli(&[
        "approve",
        "no-such-plan",
        "--digest",
        &zeros,
        "--timeout",
        "3",
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("unknown plan"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let digest = apprentice_service::plan_digest(&p).unwrap();
    // an approval that does not name the previewed content is refused
    let out = cli(&["approve", &p.plan_id, "--timeout", "3"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("approve needs --digest"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = cli(&["approve", &p.plan_id, "--digest", &zeros, "--timeout", "3"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not the plan that was previewed"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = cli(&["approve", &p.plan_id, "--digest", &digest, "--timeout", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("executing"));
    let c = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    // Only the joints the plan moves are commanded (held ones keep their setpoints).
    let moving: Vec<String> = names
        .iter()
        .enumerate()
        .filter(|(j, _)| p.q.iter().any(|k| (k[*j] - p.q[0][*j]).abs() > 1e-12))
        .map(|(_, n)| n.clone())
        .collect();
    assert!(!moving.is_empty());
    assert_eq!(
        (c.plan_id.as_str(), c.joint_names.clone()),
        (p.plan_id.as_str(), moving)
    );
    // Stop: commands cease, approvals are refused until clear-stop.
    let out = cli(&["stop", "--timeout", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut stopped = false;
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline && !stopped {
        if let Ok(s) = statuses.recv_timeout(Duration::from_millis(50)) {
            stopped = s.msg.state == exec_status_t::STATE_STOPPED;
        }
    }
    assert!(stopped);
    while commands.recv_timeout(Duration::from_millis(100)).is_ok() {}
    std::thread::sleep(Duration::from_millis(200));
    assert!(commands.recv_timeout(Duration::ZERO).is_err());
    assert!(planner.terminate(5).unwrap().success());
    assert!(executor.terminate(5).unwrap().success());
}

/// Issue 19, finding 1: STOP, kill -9 of the executor, a restart: the restarted executor came up
/// idle and ran the next approved plan without a CLEAR_STOP. With `--state-dir` it starts
/// stopped, its heartbeat says why, an approval is refused naming the latch, nothing is
/// commanded; after `apprentice clear-stop` the same approval runs.
#[test]
fn a_stop_survives_kill_9_of_the_executor() {
    use apprentice_lcmtypes::apprentice::plan_t;
    use apprentice_lcmtypes::bot_core::robot_state_t;
    if !isolated("a_stop_survives_kill_9_of_the_executor") {
        return;
    }
    let state_dir = temp_dir("exec-latch");
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000).unwrap();
    let commands = lcm.subscribe_on(channels::ROBOT_COMMAND, 1000).unwrap();
    let start = || {
        ChildGuard(Some(
            Command::new(workspace_bin("apprentice-executor"))
                .args(["--robot", "iiwa14", "--state-dir"])
                .arg(&state_dir)
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        ))
    };
    let cli = |args: &[&str]| {
        let out = Command::new(workspace_bin("apprentice"))
            .args(args)
            .args(["--timeout", "3"])
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // a heartbeat of the executor with `pid`, in `state`
    let heartbeat = |pid: u32, state: i8| {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(100)) {
                if h.msg.service == "executor" && h.msg.pid == pid as i32 && h.msg.state == state {
                    return h.msg;
                }
            }
        }
        panic!("no executor heartbeat from pid {pid} in state {state}");
    };
    let mut executor = start();
    heartbeat(executor.0.as_ref().unwrap().id(), heartbeat_t::STATE_OK);
    let (ok, _, stderr) = cli(&["stop"]);
    assert!(ok, "{stderr}");
    // the crash
    let mut c = executor.0.take().unwrap();
    c.kill().unwrap();
    c.wait().unwrap();
    let mut executor = start();
    let pid = executor.0.as_ref().unwrap().id();
    let h = heartbeat(pid, heartbeat_t::STATE_DEGRADED);
    assert!(
        h.detail.contains("stopped by operator at utime")
            && h.detail.contains("before this executor started"),
        "{}",
        h.detail
    );

    let robot = apprentice_robot::Robot::load("iiwa14").unwrap();
    let names: Vec<String> = (1..=7).map(|i| format!("iiwa_joint_{i}")).collect();
    let q0 = robot.nominal.clone();
    let _robot = RobotReporter::start(
        &lcm,
        robot_state_t {
            num_joints: 7,
            joint_name: names.clone(),
            joint_position: q0.iter().map(|&v| v as f32).collect(),
            joint_velocity: vec![0.0; 7],
            joint_effort: vec![0.0; 7],
            ..Default::default()
        },
    );
    let mut q1 = q0.clone();
    q1[0] += 0.3;
    let after = plan_t {
        request_id: "r".into(),
        status: plan_t::STATUS_SOLVED,
        plan_id: "after-restart".into(),
        robot: "iiwa14".into(),
        num_joints: 7,
        joint_names: names,
        num_knots: 2,
        q: vec![q0, q1],
        t: vec![0.0, 2.0],
        ..Default::default()
    };
    lcm.publish_on(channels::PLAN, &after).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let digest = apprentice_service::plan_digest(&after).unwrap();
    let (ok, stdout, stderr) = cli(&["approve", "after-restart", "--digest", &digest]);
    assert!(!ok, "approved after a restart without CLEAR_STOP: {stdout}");
    assert!(
        stderr.contains("executor is stopped (stopped by operator at utime")
            && stderr.contains("executor-stop.json before this executor started")
            && stderr.contains("send CLEAR_STOP first"),
        "{stderr}"
    );
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        commands.recv_timeout(Duration::ZERO).is_err(),
        "the robot was commanded"
    );
    let (ok, _, stderr) = cli(&["clear-stop"]);
    assert!(ok, "{stderr}");
    assert!(!state_dir.join("executor-stop.json").exists());
    let (ok, stdout, stderr) = cli(&["approve", "after-restart", "--digest", &digest]);
    assert!(ok && stdout.starts_with("executing"), "{stdout} {stderr}");
    let c = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(c.plan_id, "after-restart");
    assert!(executor.terminate(5).unwrap().success());
    let _ = std::fs::remove_dir_all(&state_dir);
}

/// Issue 19, finding 12: a robot TOML error was printed twice. Every binary that loads a robot
/// prints one `error:` line saying the TOML error once and the file once (the services are LCM
/// programs, so this runs in the namespace too).
#[test]
fn a_robot_toml_error_is_said_once_by_every_binary() {
    if !isolated("a_robot_toml_error_is_said_once_by_every_binary") {
        return;
    }
    let dir = temp_dir("robot-toml-once");
    std::fs::create_dir_all(dir.join("x")).unwrap();
    let toml = dir.join("x/x.toml");
    std::fs::write(&toml, "name = \"x\"\nbogus = 1\n").unwrap();
    let t = toml.to_str().unwrap();
    let store = dir.join("store");
    let runs: Vec<(&str, Vec<&str>)> = vec![
        ("apprentice-executor", vec!["--robot", t]),
        ("apprentice-planner", vec!["--robot", t]),
        ("apprentice-sim", vec!["--robot", t, "--scene", "pick_drop"]),
        (
            "apprentice-kb",
            vec!["--store", store.to_str().unwrap(), "--robot", t],
        ),
        ("apprentice", vec!["robot", "show", t]),
        (
            "apprentice",
            vec!["plan", "--robot", t, "--request", "/nonexistent.json"],
        ),
    ];
    for (bin, args) in runs {
        let out = Command::new(workspace_bin(bin))
            .args(&args)
            .env("RUST_LOG", "off")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bin} {args:?}");
        assert_eq!(stderr.matches("error:").count(), 1, "{bin}: {stderr}");
        assert_eq!(
            stderr.matches("unknown field `bogus`").count(),
            1,
            "{bin}: {stderr}"
        );
        assert_eq!(stderr.matches(t).count(), 1, "{bin}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Publishes one robot state at 100 Hz, stamped with the wall clock, until dropped: a robot that
/// stands still and reports (the executor confirms a plan's start on a state newer than the
/// approval, and aborts a plan whose state stream goes silent).
struct RobotReporter {
    up: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RobotReporter {
    fn start(
        lcm: &apprentice_lcm::Lcm,
        mut rs: apprentice_lcmtypes::bot_core::robot_state_t,
    ) -> RobotReporter {
        use apprentice_service::Clock;
        let up = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        let (lcm, flag) = (lcm.clone(), up.clone());
        let thread = std::thread::spawn(move || {
            while flag.load(std::sync::atomic::Ordering::SeqCst) {
                rs.utime = apprentice_service::SystemClock.now_utime();
                let _ = lcm.publish_on(apprentice_lcmtypes::channels::ROBOT_STATE, &rs);
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        });
        RobotReporter {
            up,
            thread: Some(thread),
        }
    }
}

impl Drop for RobotReporter {
    fn drop(&mut self) {
        self.up.store(false, std::sync::atomic::Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
