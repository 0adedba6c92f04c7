//! The operator console in a real browser: Debian's chromium, headless, driven through
//! playwright-core (`services/console/web/test-driver.mjs`), against the real stack (simulator,
//! perception, planner, executor, console as separate processes on udpm) in a private network
//! namespace.
//!
//! Why playwright-core rather than WebDriver (chromium-driver): it reports the page's console
//! messages and uncaught errors as events (classic WebDriver has no console log without vendor
//! extensions), takes element screenshots, and is pinned in the same npm lock file as three.js
//! and esbuild, so one `npm ci` in tools/setup.sh installs everything the page and its tests
//! need. It drives the system chromium; no browser is downloaded.
//!
//! Screenshots are kept in target/console-artifacts/ (the README's come from there).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{
    exec_control_t, exec_status_t, plan_request_t, plan_t, request_header_t, sequencer_command_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_tests::{isolated, repo_root, run_ok, workspace_bin, ChildGuard};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";
const CONSOLE: &str = "http://127.0.0.1:8642/";

/// The browser, through test-driver.mjs.
struct Browser {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Browser {
    fn start() -> Browser {
        let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
        assert!(
            std::path::Path::new(&chromium).exists(),
            "{chromium} missing: the console's browser tests need Debian's chromium; run tools/setup.sh (installs chromium and the npm packages)"
        );
        let web = repo_root().join("services/console/web");
        assert!(
            web.join("node_modules/playwright-core/package.json").exists(),
            "services/console/web/node_modules/playwright-core missing: run tools/setup.sh (npm ci in services/console/web)"
        );
        let mut child = Command::new("node")
            .arg(web.join("test-driver.mjs"))
            .env("CHROMIUM", &chromium)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("run node (tools/setup.sh installs nodejs)");
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Browser {
            child,
            stdin,
            stdout,
        }
    }

    fn try_cmd(&mut self, c: Value) -> Result<Value, String> {
        writeln!(self.stdin, "{c}").unwrap();
        self.stdin.flush().unwrap();
        let mut line = String::new();
        self.stdout.read_line(&mut line).unwrap();
        let v: Value = serde_json::from_str(&line)
            .unwrap_or_else(|e| panic!("driver answered {line:?} to {c}: {e}"));
        if v["ok"] == true {
            Ok(v["value"].clone())
        } else {
            Err(v["error"].as_str().unwrap_or("?").to_string())
        }
    }

    fn cmd(&mut self, c: Value) -> Value {
        let shown = c.to_string();
        self.try_cmd(c)
            .unwrap_or_else(|e| panic!("browser: {shown}: {e}"))
    }

    fn eval(&mut self, js: &str) -> Value {
        self.cmd(json!({"cmd": "eval", "js": js}))
    }

    fn wait(&mut self, js: &str, ms: u64) -> Value {
        let state = json!({"cmd": "eval", "js": "JSON.stringify(window.__console)"});
        match self.try_cmd(json!({"cmd": "wait", "js": js, "ms": ms})) {
            Ok(v) => v,
            Err(e) => {
                let s = self.try_cmd(state);
                panic!("browser: waiting for {js}: {e}\npage state: {s:?}")
            }
        }
    }

    fn click(&mut self, selector: &str) {
        self.cmd(json!({"cmd": "click", "selector": selector}));
    }

    fn key(&mut self, key: &str) {
        self.cmd(json!({"cmd": "key", "key": key}));
    }

    fn screenshot(&mut self, name: &str, selector: Option<&str>) -> PathBuf {
        let dir = repo_root().join("target/console-artifacts");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        let mut c = json!({"cmd": "screenshot", "path": path});
        if let Some(s) = selector {
            c["selector"] = s.into();
        }
        self.cmd(c);
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
        path
    }

    fn text(&mut self, id: &str) -> String {
        self.eval(&format!("document.getElementById('{id}').textContent"))
            .as_str()
            .unwrap()
            .to_string()
    }
}

/// Where the drag handle is on the screen once it stands still (two reads 300 ms apart within
/// 0.5 px; it follows the hand, which may still be settling from a nudge).
fn handle_still(b: &mut Browser) -> (f64, f64) {
    let still = Instant::now() + Duration::from_secs(15);
    loop {
        let a = b.wait("__console.handleScreen()", 10_000);
        std::thread::sleep(Duration::from_millis(300));
        let c = b.wait("__console.handleScreen()", 10_000);
        let (ax, ay) = (a[0].as_f64().unwrap(), a[1].as_f64().unwrap());
        let (cx, cy) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
        if (ax - cx).hypot(ay - cy) < 0.5 {
            break (cx, cy);
        }
        assert!(
            Instant::now() < still,
            "the drag handle kept moving: {a} then {c}"
        );
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"cmd": "close"}));
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The joint vector (model order) of a robot state.
fn q_of(robot: &Robot, s: &robot_state_t) -> Vec<f64> {
    let mut q = robot.nominal.clone();
    robot
        .model
        .set_named(&mut q, &s.joint_name, &s.joint_position)
        .unwrap();
    q
}

/// Where the left gripper's tool frame is at `q`, and its orientation (w, x, y, z).
fn left_tcp(robot: &Robot, q: &[f64]) -> ([f64; 3], [f64; 4]) {
    let f = robot.model.frame_id("left_gripper_tcp").unwrap();
    let mut st = robot.model.new_state();
    robot.model.forward_kinematics(q, &mut st).unwrap();
    let p = st.pose(f).unwrap();
    let r = nalgebra::UnitQuaternion::from_matrix(&p.rotation);
    (
        [p.translation.x, p.translation.y, p.translation.z],
        [r.w, r.i, r.j, r.k],
    )
}

/// A request moving the left gripper by `d` (m, base frame), orientation kept, over `secs`.
fn move_request(robot: &Robot, q: &[f64], d: [f64; 3], secs: f64, id: &str) -> plan_request_t {
    let (p, o) = left_tcp(robot, q);
    let goal = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
    let pose = json!({
        "position": goal,
        "orientation": {"w": o[0], "x": o[1], "y": o[2], "z": o[3]},
    });
    let req = json!({
        "robot": "dual_arm",
        "start": q,
        "num_knots": 8,
        "duration_s": secs,
        "effectors": [{
            "role": "left",
            "ee_frame": "left_gripper_tcp",
            "goal": {"frame": {"kind": "fixed", "pose": pose.clone()}},
            "nominal_world": pose,
            "gripper": "open",
            "hold": false,
            "constraints": [{
                "type": "pose_target",
                "pose": {"position": [0.0, 0.0, 0.0], "orientation": {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0}},
                "position_tolerance_m": 0.001,
            }],
        }],
    });
    plan_request_t {
        header: request_header_t {
            utime: 1,
            request_id: id.into(),
            sender: "console-test".into(),
            timeout_us: 0,
        },
        robot: "dual_arm".into(),
        request_json: req.to_string(),
    }
}

/// The KB's reply to request `id` (others skipped), each within 10 s.
fn kb_reply_to(
    replies: &apprentice_lcm::TypedSubscription<apprentice_lcmtypes::apprentice::kb_reply_t>,
    id: &str,
) -> apprentice_lcmtypes::apprentice::kb_reply_t {
    loop {
        let r = replies.recv_timeout(Duration::from_secs(10)).unwrap().msg;
        if r.request_id == id {
            return r;
        }
    }
}

#[test]
fn the_console_in_chromium_previews_approves_stops_and_nudges_on_the_real_stack() {
    if !isolated("the_console_in_chromium_previews_approves_stops_and_nudges_on_the_real_stack") {
        return;
    }
    let robot = Robot::load("dual_arm").unwrap();
    let lcm = Lcm::new(URL).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100_000).unwrap();
    let plans = lcm.subscribe_on(channels::PLAN, 100).unwrap();
    let approvals = lcm.subscribe_on(channels::PLAN_APPROVAL, 100).unwrap();
    let controls = lcm.subscribe_on(channels::EXEC_CONTROL, 100).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10_000).unwrap();
    let seq_commands = lcm.subscribe_on(channels::SEQUENCER_COMMAND, 100).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    // The planner's answer to `id`: its plan, or the test fails with its error reply.
    let plan_for = |id: &str, secs: u64| -> plan_t {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < deadline {
            if let Ok(p) = plans.recv_timeout(Duration::from_millis(100)) {
                if p.msg.request_id == id {
                    return p.msg;
                }
            }
            if let Ok(e) = errors.recv_timeout(Duration::ZERO) {
                assert_ne!(e.msg.request_id, id, "{}: {}", e.msg.service, e.msg.message);
            }
        }
        panic!("no plan for {id} within {secs} s");
    };
    let scene = repo_root().join("services/sim/scenes/pick_drop.toml");
    let scene = scene.to_str().unwrap();
    let state_dir = apprentice_tests::temp_dir("console-state");
    let spawn = |bin: &str, args: &[&str]| {
        ChildGuard(Some(
            Command::new(workspace_bin(bin))
                .args(args)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        ))
    };
    let _services = [
        // A quarter of real time: the page's key handling under a loaded 2-core machine
        // (software WebGL) takes a wall-clock second or more, which must not let the motion
        // finish before the STOP arrives; the halt is measured in simulated time.
        spawn(
            "apprentice-sim",
            &["--robot", "dual_arm", "--scene", scene, "--speed", "0.25"],
        ),
        spawn("apprentice-perception", &["--scene", scene]),
        spawn("apprentice-planner", &["--robot", "dual_arm"]),
        spawn(
            "apprentice-executor",
            &[
                "--robot",
                "dual_arm",
                "--state-dir",
                state_dir.to_str().unwrap(),
            ],
        ),
        spawn("apprentice-console", &["--robot", "dual_arm"]),
    ];
    let latest_state = |timeout: Duration| {
        let mut last = states.recv_timeout(timeout).unwrap().msg;
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            last = m.msg;
        }
        last
    };
    let s0 = latest_state(Duration::from_secs(20));

    // ---- the page loads, draws the robot, hears every service, logs no error
    let mut b = Browser::start();
    b.cmd(json!({"cmd": "open", "url": CONSOLE}));
    b.wait(
        "window.__console && __console.robotLoaded && __console.wsOpen && __console.robotState \
         && ['console','executor','planner','sim'].every(s => (__console.services || []).includes(s))",
        20_000,
    );
    assert_eq!(b.eval("__console.links"), json!(robot.model.frame_count()));
    // dual_arm's URDF has collision primitives and no visuals: every link is drawn from them or
    // as capsules
    let stats = b.eval("__console.linkStats");
    assert!(stats["drawn"].as_u64().unwrap() >= 14, "{stats}");
    let page_q = b.eval("__console.robotState.q");
    assert_eq!(page_q.as_array().unwrap().len(), s0.joint_position.len());
    b.wait("__console.frames > 3", 20_000);
    let px = b.cmd(json!({"cmd": "canvas"}));
    assert!(
        px["colors"].as_u64().unwrap() >= 50 && px["non_background"].as_f64().unwrap() > 0.05,
        "the 3D view looks blank: {px}"
    );
    b.screenshot("console.png", None);
    // channel rates, as the console receives them (the simulator's state at its rate, every
    // service's 1 Hz heartbeat)
    b.wait(
        "__console.rates && __console.rates.EST_ROBOT_STATE > 5 && __console.rates.HEARTBEAT >= 2",
        20_000,
    );
    let rows = b.eval("document.querySelectorAll('#rates tr').length");
    assert!(rows.as_u64().unwrap() >= 5, "{rows} rate rows");
    b.screenshot("status-panel.png", Some("#status-panel"));

    // ---- a plan arrives: panel, residuals, ghost, end-effector paths
    let s1 = latest_state(Duration::from_secs(2));
    let q1 = q_of(&robot, &s1);
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &move_request(&robot, &q1, [0.0, 0.0, 0.15], 6.0, "console-test-1"),
    )
    .unwrap();
    let p1 = plan_for("console-test-1", 60);
    assert_eq!(
        (p1.request_id.as_str(), p1.status),
        ("console-test-1", plan_t::STATUS_SOLVED)
    );
    let digest1 = apprentice_service::plan_digest(&p1).unwrap();
    b.wait(
        &format!(
            "__console.selectedPlan === '{}' && __console.ghostVisible && __console.ghostTime > 0.3",
            p1.plan_id
        ),
        30_000,
    );
    assert_eq!(b.text("plan-id"), p1.plan_id);
    assert_eq!(b.text("plan-digest"), digest1);
    assert_eq!(b.text("plan-status"), "solved");
    let rows = b.eval("[...document.querySelectorAll('#plan-residuals tr')].map(r => [r.className, r.cells[0].textContent])");
    let rows = rows.as_array().unwrap();
    assert!(rows.iter().any(|r| r[1] == "pose_target"), "{rows:?}");
    assert!(
        rows.iter().all(|r| r[0] == ""),
        "a solved plan shows a violated row: {rows:?}"
    );
    let paths = b.eval("__console.pathPoints");
    assert_eq!(paths.as_array().unwrap().len(), 2, "{paths}");
    assert!(paths
        .as_array()
        .unwrap()
        .iter()
        .all(|n| n.as_u64().unwrap() > 8));
    b.screenshot("plan-preview.png", None);
    b.screenshot("plan-panel.png", Some("#plan-panel"));
    assert!(approvals.recv_timeout(Duration::from_millis(300)).is_err());

    // ---- Ctrl+Enter approves it (the previewed digest), the executor runs it, Space stops it
    while statuses.recv_timeout(Duration::ZERO).is_ok() {}
    b.key("Control+Enter");
    let a = approvals.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (
            a.plan_id.as_str(),
            a.plan_digest.as_str(),
            a.approve,
            a.header.sender.as_str()
        ),
        (p1.plan_id.as_str(), digest1.as_str(), true, "console")
    );
    // Mid-motion: once the gripper has risen 3 cm of the 15 (measured on the bus), press Space.
    let z0 = left_tcp(&robot, &q1).0[2];
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut before: Vec<robot_state_t> = Vec::new();
    loop {
        let m = states.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        let rise = left_tcp(&robot, &q_of(&robot, &m)).0[2] - z0;
        before.push(m);
        if rise > 0.03 {
            break;
        }
        if let Ok(s) = statuses.recv_timeout(Duration::ZERO) {
            assert!(
                s.msg.state != exec_status_t::STATE_REFUSED,
                "refused: {}",
                s.msg.detail
            );
        }
        assert!(
            Instant::now() < deadline,
            "the approved plan did not lift the gripper 3 cm"
        );
    }
    while let Ok(m) = states.recv_timeout(Duration::ZERO) {
        before.push(m.msg);
    }
    let keep = before.len().saturating_sub(20);
    before.drain(..keep);
    let key_wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64;
    b.key("Space");
    let c = controls.recv_timeout(Duration::from_secs(10)).unwrap();
    println!(
        "Space to STOP on the bus: {:.0} ms wall clock",
        (c.recv_utime - key_wall) as f64 / 1e3
    );
    assert_eq!(c.msg.command, exec_control_t::STOP);
    // The robot's states from the STOP on (state utimes are simulated time).
    let stop_wall = c.recv_utime;
    let mut after: Vec<robot_state_t> = Vec::new();
    let t_end = Instant::now() + Duration::from_millis(1500);
    while let Some(left) = t_end.checked_duration_since(Instant::now()) {
        if let Ok(m) = states.recv_timeout(left) {
            if m.recv_utime >= stop_wall {
                after.push(m.msg);
            } else {
                before.push(m.msg);
            }
        }
    }
    // How fast it moved just before the STOP (printed; that it was mid-motion is checked below:
    // it had risen part of the way, and the executor was executing).
    let speed = |a: &robot_state_t, b: &robot_state_t| {
        let d = a
            .joint_position
            .iter()
            .zip(&b.joint_position)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        f64::from(d) / ((b.utime - a.utime).max(1) as f64 / 1e6)
    };
    assert!(before.len() >= 2, "{} states before the STOP", before.len());
    let v_before = speed(&before[0], before.last().unwrap());
    assert!(after.len() > 10, "{} states after the stop", after.len());
    let last = after.last().unwrap().clone();
    let moving = |s: &robot_state_t| {
        s.joint_position
            .iter()
            .zip(&last.joint_position)
            .any(|(a, b)| (a - b).abs() > 1e-5)
    };
    let t_stop = after[0].utime;
    let t_still = after
        .iter()
        .rposition(moving)
        .map_or(t_stop, |i| after[(i + 1).min(after.len() - 1)].utime);
    let halt_ms = (t_still - t_stop) as f64 / 1e3;
    println!(
        "moving at {v_before:.3} rad/s (fastest joint) before Space; halted {halt_ms:.1} ms of simulated time after the STOP reached the bus ({} states after)",
        after.len()
    );
    assert!(
        halt_ms <= 100.0,
        "the robot moved for {halt_ms} ms after Stop"
    );
    let q_stopped = q_of(&robot, &last);
    let z_moved = left_tcp(&robot, &q_stopped).0[2] - left_tcp(&robot, &q1).0[2];
    println!("the gripper rose {z_moved:.4} m of 0.15 before it stopped");
    assert!(
        z_moved > 0.005 && z_moved < 0.145,
        "stopped after {z_moved} m of 0.15"
    );
    let st = (0..50)
        .filter_map(|_| statuses.recv_timeout(Duration::from_millis(100)).ok())
        .map(|m| m.msg)
        .find(|s| s.state == exec_status_t::STATE_STOPPED);
    assert!(st.is_some(), "the executor did not report stopped");
    b.wait(
        "document.getElementById('exec-state').textContent === 'stopped'",
        30_000,
    );
    b.screenshot("executor-stopped.png", Some("#exec-panel"));

    // ---- clear the stop, plan from where it stopped, click Approve: it runs to the goal
    b.click("#clear-stop");
    b.wait("__console.lastReply && __console.lastReply.action === 'clear_stop' && __console.lastReply.ok", 15_000);
    std::thread::sleep(Duration::from_millis(300));
    let s2 = latest_state(Duration::from_secs(2));
    let q2 = q_of(&robot, &s2);
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &move_request(&robot, &q2, [0.0, 0.05, 0.0], 1.5, "console-test-2"),
    )
    .unwrap();
    let p2 = plan_for("console-test-2", 60);
    assert_eq!(p2.status, plan_t::STATUS_SOLVED);
    b.wait(
        &format!("__console.selectedPlan === '{}'", p2.plan_id),
        10_000,
    );
    b.click("#approve");
    let a = approvals.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(a.plan_id, p2.plan_id);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let s = statuses.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        if s.plan_id == p2.plan_id && s.state == exec_status_t::STATE_DONE {
            break;
        }
        assert!(
            !(s.plan_id == p2.plan_id && s.state >= exec_status_t::STATE_STOPPED),
            "plan 2 ended {}: {}",
            s.state,
            s.detail
        );
        assert!(Instant::now() < deadline, "plan 2 did not finish");
    }
    std::thread::sleep(Duration::from_millis(300));
    let q3 = q_of(&robot, &latest_state(Duration::from_secs(2)));
    let (p_before, p_after) = (left_tcp(&robot, &q2).0, left_tcp(&robot, &q3).0);
    let dy = p_after[1] - p_before[1];
    assert!(
        (dy - 0.05).abs() < 0.01,
        "the gripper moved {dy} m in y, not 0.05"
    );

    // ---- a plan that is not solved: marked, and approving it needs the override
    let s4 = latest_state(Duration::from_secs(2));
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &move_request(
            &robot,
            &q_of(&robot, &s4),
            [3.0, 0.0, 0.0],
            2.0,
            "console-test-far",
        ),
    )
    .unwrap();
    let p3 = plan_for("console-test-far", 90);
    assert_ne!(p3.status, plan_t::STATUS_SOLVED);
    b.wait(
        &format!("__console.selectedPlan === '{}'", p3.plan_id),
        10_000,
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#plan-residuals tr.violated').length > 0"),
        json!(true)
    );
    assert_eq!(
        b.eval("document.getElementById('approve').disabled"),
        json!(true)
    );
    b.key("Control+Enter");
    assert!(b.text("action-result").contains("tick the override"));
    assert!(approvals.recv_timeout(Duration::from_millis(500)).is_err());
    b.screenshot("plan-unsolved.png", Some("#plan-panel"));
    b.click("#override");
    assert_eq!(
        b.eval("document.getElementById('approve').disabled"),
        json!(false)
    );
    b.click("#reject");
    let a = approvals.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (a.plan_id.as_str(), a.approve),
        (p3.plan_id.as_str(), false)
    );

    // ---- the stop button, and a nudge of the right hand 2 cm down
    while controls.recv_timeout(Duration::ZERO).is_ok() {}
    b.click("#stop");
    assert_eq!(
        controls
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .msg
            .command,
        exec_control_t::STOP
    );
    b.eval("document.getElementById('nudge-effector').value = 'right'");
    b.eval("document.getElementById('nudge-step').value = '0.02'");
    b.click("[data-nudge='-z']");
    let n = seq_commands
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .msg;
    assert_eq!(
        (
            n.command,
            n.effector.as_str(),
            n.displacement.clone(),
            n.header.sender.as_str()
        ),
        (
            sequencer_command_t::NUDGE,
            "right",
            vec![0.0, 0.0, -0.02],
            "console"
        )
    );
    // a rotation: +roll by 5 degrees about the hand's own x axis
    b.eval("document.getElementById('nudge-frame').value = 'tool'");
    b.eval("document.getElementById('nudge-angle').value = '0.0872665'");
    b.click("[data-nudge='+roll']");
    let n = seq_commands
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .msg;
    assert_eq!(
        (
            n.command,
            n.effector.as_str(),
            n.displacement.clone(),
            n.rotation.clone(),
            n.nudge_frame
        ),
        (
            sequencer_command_t::NUDGE,
            "right",
            vec![0.0; 3],
            vec![0.0872665, 0.0, 0.0],
            sequencer_command_t::FRAME_TOOL
        )
    );
    b.screenshot("nudge-panel.png", Some("#nudge-panel"));
    // the drag handle on the right hand: a mouse drag of 16 px to the right and 8 up nudges the
    // hand by the drag (base frame), in the plane facing the camera
    b.click("#nudge-drag");
    // The handle follows the hand, which may still be settling from the turn just nudged: press
    // it once it stands still on the screen (two reads 300 ms apart within 0.5 px), or the press
    // misses a handle that moved since its position was read.
    let (x, y) = handle_still(&mut b);
    b.cmd(json!({"cmd": "drag", "from": [x, y], "to": [x + 16.0, y - 8.0]}));
    let n = match seq_commands.recv_timeout(Duration::from_secs(5)) {
        Ok(n) => n.msg,
        Err(e) => panic!(
            "no nudge after the drag ({e:?}): drag {}, page says {:?}",
            b.eval("__console.lastDrag"),
            b.text("action-result")
        ),
    };
    let dragged = b.eval("__console.lastDrag");
    let want: Vec<f64> = dragged["base"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let len = want.iter().map(|v| v * v).sum::<f64>().sqrt();
    println!("dragged the handle {len:.4} m: nudge {:?}", n.displacement);
    assert!((0.005..=0.1).contains(&len), "dragged {len} m");
    assert_eq!(
        (n.command, n.effector.as_str(), n.nudge_frame),
        (
            sequencer_command_t::NUDGE,
            "right",
            sequencer_command_t::FRAME_BASE
        )
    );
    for (a, b) in n.displacement.iter().zip(&want) {
        assert!((a - b).abs() < 1e-12, "{:?} vs {want:?}", n.displacement);
    }
    // to the right and up on the screen: not along the view
    let view = b.eval("(() => { const c = __console.cameraDirection(); return c; })()");
    let dot: f64 = (0..3).map(|k| view[k].as_f64().unwrap() * want[k]).sum();
    assert!(
        dot.abs() < 1e-6 * len.max(1.0),
        "drag along the view: {dot}"
    );
    // a drag of more than 10 cm is refused on the page: nothing on the bus (pressed once the
    // handle stands still again: the hand moves with the nudge just sent)
    let (x, y) = handle_still(&mut b);
    b.cmd(json!({"cmd": "drag", "from": [x, y], "to": [x + 80.0, y]}));
    b.wait(
        "(__console.lastDrag && Math.hypot(...__console.lastDrag.base) > 0.1)",
        10_000,
    );
    assert!(b.text("action-result").contains("at most 10 cm per nudge"));
    assert!(seq_commands
        .recv_timeout(Duration::from_millis(500))
        .is_err());
    // the rings around the handle: dragging the z (blue) ring from 0.6 to 0.95 rad of it turns the
    // hand by the angle swept about the base z, a rotation nudge in the base frame
    // (a point of a ring on the screen, which must be the 3D view's canvas there: a panel over
    // it would take the press)
    let ring = |b: &mut Browser, axis: &str, theta: f64| {
        let p = b.wait(&format!("__console.ringScreen('{axis}', {theta})"), 10_000);
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        let on = b.eval(&format!(
            "(() => {{ const e = document.elementFromPoint({x}, {y}); return e ? e.tagName : null; }})()"
        ));
        assert_eq!(
            on, "CANVAS",
            "the {axis} ring at {theta} rad is under {on} at ({x}, {y})"
        );
        [x, y]
    };
    let replies_before = b.eval("__console.replies.length").as_u64().unwrap();
    let (from, to) = (ring(&mut b, "z", 0.6), ring(&mut b, "z", 0.95));
    b.cmd(json!({"cmd": "drag", "from": from, "to": to}));
    let n = match seq_commands.recv_timeout(Duration::from_secs(5)) {
        Ok(n) => n.msg,
        Err(e) => panic!(
            "no nudge after the ring drag ({e:?}): {}, page says {:?}",
            b.eval("__console.lastTurn"),
            b.text("action-result")
        ),
    };
    let turned = b.eval("__console.lastTurn");
    let angle = turned["angle"].as_f64().unwrap();
    println!(
        "dragged the z ring 0.35 rad: the page turns {angle:.4} rad, nudge {:?}",
        n.rotation
    );
    assert_eq!(turned["axis"], "z");
    assert!((angle - 0.35).abs() < 0.02, "swept {angle} rad");
    assert_eq!(
        (
            n.command,
            n.effector.as_str(),
            n.nudge_frame,
            n.displacement.clone()
        ),
        (
            sequencer_command_t::NUDGE,
            "right",
            sequencer_command_t::FRAME_BASE,
            vec![0.0; 3]
        )
    );
    assert_eq!(n.rotation, vec![0.0, 0.0, angle]);
    // more than 0.5 rad is refused on the page: nothing on the bus. First the page shows the
    // reply to the z nudge (it changes the result line, and the layout with it), so the x ring's
    // points are read off the page as it will be when the press comes.
    b.wait(
        &format!("__console.replies.length > {replies_before}"),
        10_000,
    );
    let (from, to) = (ring(&mut b, "x", 0.6), ring(&mut b, "x", 1.4));
    b.cmd(json!({"cmd": "drag", "from": from, "to": to}));
    b.wait(
        "__console.lastTurn && __console.lastTurn.axis === 'x' && Math.abs(__console.lastTurn.angle) > 0.5",
        10_000,
    );
    assert!(
        b.text("action-result").contains("at most 29 deg per nudge"),
        "{}",
        b.text("action-result")
    );
    assert!(seq_commands
        .recv_timeout(Duration::from_millis(500))
        .is_err());
    b.screenshot("nudge-rings.png", Some("#view"));

    // ---- the camera image with the detected tags drawn on it
    b.wait(
        "__console.cameraFrames > 0 && __console.tagsDrawn > 0",
        60_000,
    );
    let cam = b.eval("(() => { const c = document.getElementById('camera'); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let lit = 0; for (let i = 0; i < d.length; i += 4) if (d[i] + d[i+1] + d[i+2] > 60) lit++; return lit / (c.width * c.height); })()");
    assert!(
        cam.as_f64().unwrap() > 0.05,
        "the camera view is dark: {cam}"
    );
    b.screenshot("camera-panel.png", Some("#camera-panel"));

    let errors = b.cmd(json!({"cmd": "errors"}));
    assert_eq!(errors, json!([]), "the page logged errors");
}

/// GET `path` from the console; (status code, whole answer).
fn http_get(path: &str) -> (u16, String) {
    use std::io::Read;
    let mut s = std::net::TcpStream::connect("127.0.0.1:8642").unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    (out[9..12].parse().unwrap(), out)
}

#[test]
fn up_starts_the_console_by_default_and_status_shows_its_url() {
    use apprentice_lcmtypes::apprentice::heartbeat_t;
    if !isolated("up_starts_the_console_by_default_and_status_shows_its_url") {
        return;
    }
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000).unwrap();
    let console_heartbeat = |secs: u64| {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < deadline {
            if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(100)) {
                if h.msg.service == "console" && h.msg.state == heartbeat_t::STATE_OK {
                    return Some(h.msg);
                }
            }
        }
        None
    };
    let up = |extra: &[&str], logs: &std::path::Path| {
        ChildGuard(Some(
            Command::new(workspace_bin("apprentice"))
                .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
                .args(["--only", "sim,console", "--logs"])
                .arg(logs)
                .args(extra)
                .stdout(Stdio::piped())
                .spawn()
                .unwrap(),
        ))
    };
    let logs = apprentice_tests::temp_dir("console-up");
    let mut launcher = up(&[], &logs);
    let out = launcher.0.as_mut().unwrap().stdout.take().unwrap();
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let l2 = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            l2.lock().unwrap().push(line.unwrap());
        }
    });
    let h = console_heartbeat(30).unwrap_or_else(|| {
        panic!(
            "no console heartbeat; launcher said:\n{}",
            lines.lock().unwrap().join("\n")
        )
    });
    assert_eq!(h.detail, CONSOLE);
    let (code, body) = http_get("/");
    assert_eq!(code, 200);
    assert!(body.contains("<script src=\"app.js\">"));
    let (code, body) = http_get("/api/robot");
    assert_eq!(code, 200);
    let robot: Value = serde_json::from_str(body.split("\r\n\r\n").nth(1).unwrap()).unwrap();
    assert_eq!(robot["name"], "dual_arm");
    assert_eq!(robot["end_effectors"][0]["frame"], "left_gripper_tcp");
    let status = Command::new(workspace_bin("apprentice"))
        .args(["status", "--listen", "2"])
        .output()
        .unwrap();
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.lines().any(|l| l == format!("console: {CONSOLE}")),
        "{status}"
    );
    assert!(launcher.terminate(10).is_some_and(|s| s.success()));
    let said = lines.lock().unwrap().join("\n");
    assert!(
        said.contains(&format!("[console] console: {CONSOLE}")),
        "{said}"
    );

    // --no-console leaves it out
    while heartbeats.recv_timeout(Duration::ZERO).is_ok() {}
    let logs = apprentice_tests::temp_dir("console-up-none");
    let mut launcher = up(&["--no-console"], &logs);
    assert!(console_heartbeat(4).is_none());
    assert!(std::net::TcpStream::connect("127.0.0.1:8642").is_err());
    assert!(launcher.terminate(10).is_some_and(|s| s.success()));
}

/// Where tool frame `frame` is at `q` (base = world for the fixed-base dual_arm).
fn tcp(robot: &Robot, q: &[f64], frame: &str) -> [f64; 3] {
    let f = robot.model.frame_id(frame).unwrap();
    let mut st = robot.model.new_state();
    robot.model.forward_kinematics(q, &mut st).unwrap();
    let p = st.pose(f).unwrap();
    [p.translation.x, p.translation.y, p.translation.z]
}

/// Knot `k` of a plan as a configuration (model order).
fn knot(robot: &Robot, p: &plan_t, k: usize) -> Vec<f64> {
    let mut q = robot.nominal.clone();
    robot
        .model
        .set_named(&mut q, &p.joint_names, &p.q[k])
        .unwrap();
    q
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Shared autonomy entirely from the page: `apprentice up --task pick-drop` starts the
/// sequencer, which fetches the learned model from the KB and waits; the page names the steps,
/// Continue starts the task, every plan is previewed and approved on the page (the Approve
/// button and Ctrl+Enter in turn), one motion is paused from the task panel and the hand
/// nudged 2 cm up: a new plan arrives as a ghost whose goal is the paused hand moved by the
/// step; approved, the rest of the step is replanned, and the task ends passing every check of
/// the simulator.
#[test]
fn a_task_started_by_up_runs_from_the_page_with_one_nudge_and_passes_the_simulators_checks() {
    use apprentice_lcmtypes::apprentice::{task_status_t, task_step_t};
    if !isolated(
        "a_task_started_by_up_runs_from_the_page_with_one_nudge_and_passes_the_simulators_checks",
    ) {
        return;
    }
    // Teach (as tests/e2e.rs): generated demos, the KB, the task from one demo; the model goes
    // into the store the stack's KB serves (<logs>/kb).
    let dir = apprentice_tests::temp_dir("console-task");
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    apprentice_tests::learn_pick_drop_task(&dir);
    run_ok(&["kb", "import", "--store", &d("logs/kb"), &d("pick.json")]);
    let model: Value =
        serde_json::from_str(&std::fs::read_to_string(d("pick.json")).unwrap()).unwrap();
    assert_eq!(model["roles"], json!(["right"]), "{}", model["roles"]);
    let role = "right";

    let robot = Robot::load("dual_arm").unwrap();
    let lcm = Lcm::new(URL).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100_000).unwrap();
    let plans = lcm.subscribe_on(channels::PLAN, 100).unwrap();
    let steps = lcm.subscribe_on(channels::TASK_STEP, 1000).unwrap();
    let task_status = lcm.subscribe_on(channels::TASK_STATUS, 1000).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10_000).unwrap();
    let seq_commands = lcm.subscribe_on(channels::SEQUENCER_COMMAND, 100).unwrap();
    let approvals = lcm.subscribe_on(channels::PLAN_APPROVAL, 100).unwrap();
    let scene_states = lcm.subscribe_on(channels::SIM_SCENE_STATE, 100).unwrap();
    // Half of real time: room to pause a motion from the page on a loaded machine.
    let mut up = ChildGuard(Some(
        Command::new(workspace_bin("apprentice"))
            .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
            .args([
                "--task",
                "pick-drop",
                "--speed",
                "0.5",
                "--logs",
                &d("logs"),
            ])
            .args([
                "--only",
                "logger,kb,perception,planner,sim,executor,sequencer,console",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let out = up.0.as_mut().unwrap().stdout.take().unwrap();
    let said = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let said2 = said.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            said2.lock().unwrap().push(line);
        }
    });
    let launcher_said = || said.lock().unwrap().join("\n");

    // ---- the page names the learned steps and prompts for Continue
    let mut b = Browser::start();
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::net::TcpStream::connect("127.0.0.1:8642").is_err() {
        assert!(
            Instant::now() < deadline,
            "no console; the launcher said:\n{}",
            launcher_said()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    b.cmd(json!({"cmd": "open", "url": CONSOLE}));
    b.wait(
        "__console.task && __console.task.modelLoaded && __console.task.state === 'idle'",
        60_000,
    );
    let task = b.eval("__console.task");
    assert_eq!(task["name"], "pick-drop", "{task}");
    assert_eq!(task["num_steps"], 6, "{task}");
    let labels: Vec<String> = task["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap().to_string())
        .collect();
    assert!(
        labels
            .iter()
            .any(|l| l.contains("right: cylinder/side-grasp#0 on cylinder, open"))
            && labels.iter().all(|l| l != "step 1"),
        "steps not named from the model: {labels:?}"
    );
    assert_eq!(task["prompt"], "press Continue to start the task");
    // the status panel names the logger's file
    b.wait("(__console.logFile || '').includes('.mcap')", 30_000);
    b.screenshot("task-panel.png", Some("#task-panel"));
    b.click("#task-continue");
    let start = seq_commands
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    assert_eq!(
        (start.command, start.header.sender.as_str()),
        (sequencer_command_t::START, "console")
    );

    // ---- every preview approved on the page; one motion paused and nudged
    let mut approved: Vec<String> = Vec::new();
    let mut known: std::collections::BTreeMap<String, plan_t> = Default::default();
    let mut nudged: Option<(String, String)> = None; // (paused plan, nudge plan)
    let mut nudge_goal: Option<(String, [f64; 3])> = None; // (tool frame, expected goal)
    let mut pause_tried: Vec<String> = Vec::new();
    let mut executing: Option<String> = None;
    let deadline = Instant::now() + Duration::from_secs(900);
    let finished = loop {
        assert!(
            Instant::now() < deadline,
            "the task did not end in 900 s; approved {approved:?}; launcher:\n{}",
            launcher_said()
        );
        while let Ok(p) = plans.recv_timeout(Duration::ZERO) {
            known.insert(p.msg.plan_id.clone(), p.msg);
        }
        if let Ok(s) = task_status.recv_timeout(Duration::ZERO) {
            match s.msg.state {
                task_status_t::STATE_FINISHED => break s.msg,
                task_status_t::STATE_ABORTED | task_status_t::STATE_WAITING_OPERATOR => panic!(
                    "the task stopped at step {}: {} (approved {approved:?})",
                    s.msg.step, s.msg.detail
                ),
                _ => {}
            }
        }
        // a motion of a task step, under way: pause it from the page, nudge the hand up
        if nudged.is_none() {
            while let Ok(s) = statuses.recv_timeout(Duration::ZERO) {
                let s = s.msg;
                if s.state == exec_status_t::STATE_EXECUTING
                    && Some(&s.plan_id) == executing.as_ref()
                    && s.progress > 0.05
                    && s.progress < 0.6
                    && !pause_tried.contains(&s.plan_id)
                {
                    pause_tried.push(s.plan_id.clone());
                    b.click("#task-pause");
                    let t = Instant::now() + Duration::from_secs(20);
                    let mut paused = false;
                    while Instant::now() < t {
                        let Ok(m) = statuses.recv_timeout(Duration::from_millis(200)) else {
                            continue;
                        };
                        if m.msg.plan_id != s.plan_id {
                            continue;
                        }
                        if m.msg.state == exec_status_t::STATE_PAUSED {
                            paused = true;
                            break;
                        }
                        if m.msg.state >= exec_status_t::STATE_DONE {
                            break; // it ended first: try the next step's motion
                        }
                    }
                    if !paused {
                        continue;
                    }
                    b.wait(
                        "__console.exec && __console.exec.state === 'paused'",
                        20_000,
                    );
                    // the task's hand (pick-drop is learned for one role, "right")
                    let e = robot
                        .end_effectors
                        .iter()
                        .find(|e| e.name == role)
                        .unwrap_or_else(|| panic!("dual_arm has no effector {role}"));
                    let frame = robot.model.frame(e.frame).unwrap().name.clone();
                    std::thread::sleep(Duration::from_millis(300));
                    let mut last = states.recv_timeout(Duration::from_secs(5)).unwrap().msg;
                    while let Ok(m) = states.recv_timeout(Duration::ZERO) {
                        last = m.msg;
                    }
                    let here = tcp(&robot, &q_of(&robot, &last), &frame);
                    b.eval(&format!(
                        "document.getElementById('nudge-effector').value = '{}'",
                        e.name
                    ));
                    b.eval("document.getElementById('nudge-step').value = '0.02'");
                    b.click("[data-nudge='+z']");
                    nudged = Some((s.plan_id.clone(), String::new()));
                    nudge_goal = Some((frame, [here[0], here[1], here[2] + 0.02]));
                    break;
                }
            }
        }
        let Ok(step) = steps.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let step = step.msg;
        if step.phase == task_step_t::PHASE_EXECUTING {
            executing = Some(step.plan_id.clone());
        }
        if step.phase != task_step_t::PHASE_PREVIEW || approved.contains(&step.plan_id) {
            continue;
        }
        // The plan of this preview, shown on the page.
        let plan_id = step.plan_id.clone();
        b.wait(
            &format!(
                "__console.selectedPlan === '{plan_id}' && __console.ghostVisible \
                 && __console.task.plan_id === '{plan_id}'"
            ),
            60_000,
        );
        while !known.contains_key(&plan_id) {
            let p = plans.recv_timeout(Duration::from_secs(10)).unwrap().msg;
            known.insert(p.plan_id.clone(), p);
        }
        if let Some((paused, nudge_plan)) = nudged.as_mut() {
            if nudge_plan.is_empty() {
                // the first preview after the nudge is the nudge's own plan
                assert_ne!(&plan_id, paused);
                *nudge_plan = plan_id.clone();
                let (frame, goal) = nudge_goal.clone().unwrap();
                let p = &known[&plan_id];
                assert_eq!(p.status, plan_t::STATUS_SOLVED);
                let end = tcp(&robot, &knot(&robot, p, p.q.len() - 1), &frame);
                println!(
                    "nudge plan {plan_id}: goal {end:?}, expected {goal:?} ({:.4} m off)",
                    dist(end, goal)
                );
                assert!(
                    dist(end, goal) < 0.003,
                    "the nudge plan ends at {end:?}, not the paused hand + 2 cm up {goal:?}"
                );
                assert!(
                    b.text("plan-step").contains("nudge"),
                    "{}",
                    b.text("plan-step")
                );
                b.screenshot("nudge-plan.png", None);
            }
        }
        while approvals.recv_timeout(Duration::ZERO).is_ok() {}
        if approved.len().is_multiple_of(2) {
            b.click("#approve");
        } else {
            b.key("Control+Enter");
        }
        let a = approvals.recv_timeout(Duration::from_secs(10)).unwrap().msg;
        assert_eq!(
            (a.plan_id.as_str(), a.approve, a.header.sender.as_str()),
            (plan_id.as_str(), true, "console")
        );
        approved.push(plan_id);
    };
    println!(
        "task finished: {} plans approved from the page, {} nudges, {} interventions",
        approved.len(),
        finished.nudges,
        finished.interventions
    );
    let (_, nudge_plan) = nudged.expect("no motion could be paused from the page");
    assert!(!nudge_plan.is_empty(), "the nudge produced no plan");
    assert!(approved.contains(&nudge_plan));
    assert_eq!(finished.nudges, 1);
    // (the launcher starts the sequencer again, idle: the panel keeps the last run's outcome)
    b.wait(
        "__console.task && __console.task.lastOutcome === 'finished'",
        30_000,
    );
    b.screenshot("task-finished.png", Some("#task-panel"));

    // the simulator's physical checks, on a scene state published after the task
    while scene_states.recv_timeout(Duration::ZERO).is_ok() {}
    let s = scene_states
        .recv_timeout(Duration::from_secs(10))
        .unwrap()
        .msg;
    let checks: Vec<(&str, bool)> = s.checks.iter().map(|c| (c.name.as_str(), c.ok)).collect();
    println!(
        "simulator checks: {:?}",
        s.checks
            .iter()
            .map(|c| (c.name.as_str(), c.ok, c.value))
            .collect::<Vec<_>>()
    );
    assert!(!checks.is_empty() && s.success, "checks: {checks:?}");
    b.wait(
        "document.getElementById('sim-checks').textContent.startsWith('SUCCESS')",
        20_000,
    );
    let errors = b.cmd(json!({"cmd": "errors"}));
    assert_eq!(errors, json!([]), "the page logged errors");
    drop(b);
    // every service stops cleanly (the sequencer started again, waiting for START, too)
    let st = up.terminate(20);
    assert!(
        st.is_some_and(|s| s.success()),
        "apprentice up ended {st:?}:\n{}",
        launcher_said()
    );
}

/// Every shipped robot, and one added by configuration only (a folder with a URDF and a TOML,
/// no code), drawn by the page at a robot state the test publishes: every link present, each
/// end effector's drawn frame where the robot's forward kinematics puts it (atlas's through its
/// floating base's pose), the canvas not blank. One screenshot per robot.
#[test]
fn every_shipped_robot_and_one_added_by_config_only_is_drawn_at_its_state() {
    use apprentice_lcmtypes::bot_core::{position_3d_t, quaternion_t, vector_3d_t};
    if !isolated("every_shipped_robot_and_one_added_by_config_only_is_drawn_at_its_state") {
        return;
    }
    // The robot added by config: the iiwa14's URDF under another name, its own TOML.
    let extra = apprentice_tests::temp_dir("console-robots");
    std::fs::create_dir_all(extra.join("arm7")).unwrap();
    std::fs::copy(
        repo_root().join("robots/iiwa14/iiwa14.urdf"),
        extra.join("arm7/arm7.urdf"),
    )
    .unwrap();
    let toml = std::fs::read_to_string(repo_root().join("robots/iiwa14/iiwa14.toml"))
        .unwrap()
        .replace("name = \"iiwa14\"", "name = \"arm7\"")
        .replace("[end_effectors.flange]", "[end_effectors.tool]");
    std::fs::write(extra.join("arm7/arm7.toml"), toml).unwrap();
    let arm7 = extra.join("arm7/arm7.toml");
    let robots: Vec<(String, String)> = ["sawyer", "iiwa14", "dual_arm", "atlas"]
        .iter()
        .map(|r| (r.to_string(), r.to_string()))
        .chain([("arm7".to_string(), arm7.to_str().unwrap().to_string())])
        .collect();
    let lcm = Lcm::new(URL).unwrap();
    let mut b = Browser::start();
    for (i, (name, arg)) in robots.iter().enumerate() {
        let robot = Robot::load(arg).unwrap();
        assert_eq!(&robot.name, name);
        // A configuration off the nominal one: every coordinate but the floating base's moved
        // by 0.15 rad (clamped to its limits); a floating base placed and turned.
        let mut q = robot.nominal.clone();
        let floating = robot.model.floating_base();
        let fb: Vec<usize> = floating.map(|f| f.to_vec()).unwrap_or_default();
        let dofs = robot.model.dofs();
        for (k, d) in dofs.iter().enumerate() {
            if !fb.contains(&k) {
                q[k] = (q[k] + 0.15).clamp(d.lower, d.upper);
            }
        }
        let (t, r) = (
            [0.3, -0.2, 0.95],
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        );
        if !fb.is_empty() {
            robot
                .model
                .set_floating_base(&mut q, t, [r.w, r.i, r.j, r.k])
                .unwrap();
        }
        let joints: Vec<usize> = (0..dofs.len()).filter(|k| !fb.contains(k)).collect();
        let state = robot_state_t {
            utime: 1,
            pose: position_3d_t {
                translation: if fb.is_empty() {
                    vector_3d_t::default()
                } else {
                    vector_3d_t {
                        x: t[0],
                        y: t[1],
                        z: t[2],
                    }
                },
                rotation: if fb.is_empty() {
                    quaternion_t {
                        w: 1.0,
                        ..Default::default()
                    }
                } else {
                    quaternion_t {
                        w: r.w,
                        x: r.i,
                        y: r.j,
                        z: r.k,
                    }
                },
            },
            num_joints: joints.len() as i16,
            joint_name: joints.iter().map(|&k| dofs[k].name.clone()).collect(),
            joint_position: joints.iter().map(|&k| q[k] as f32).collect(),
            joint_velocity: vec![0.0; joints.len()],
            joint_effort: vec![0.0; joints.len()],
            ..Default::default()
        };
        // what the page is shown, as f32 on the wire
        let mut q_wire = q.clone();
        for &k in &joints {
            q_wire[k] = f64::from(q[k] as f32);
        }
        let addr = format!("127.0.0.1:{}", 8650 + i);
        let _console = ChildGuard(Some(
            Command::new(workspace_bin("apprentice-console"))
                .args(["--robot", arg, "--console-addr", &addr])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        ));
        let deadline = Instant::now() + Duration::from_secs(30);
        while std::net::TcpStream::connect(&addr).is_err() {
            assert!(Instant::now() < deadline, "{name}: no console at {addr}");
            std::thread::sleep(Duration::from_millis(100));
        }
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let publisher = {
            let (lcm, stop, state) = (lcm.clone(), stop.clone(), state.clone());
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    lcm.publish_on(channels::ROBOT_STATE, &state).unwrap();
                    std::thread::sleep(Duration::from_millis(100));
                }
            })
        };
        b.cmd(json!({"cmd": "open", "url": format!("http://{addr}/")}));
        b.wait(
            "window.__console && __console.robotLoaded && __console.robotState && __console.frames >= 1",
            30_000,
        );
        assert_eq!(
            b.eval("__console.links"),
            json!(robot.model.frame_count()),
            "{name}"
        );
        let mut st = robot.model.new_state();
        robot.model.forward_kinematics(&q_wire, &mut st).unwrap();
        for e in &robot.end_effectors {
            let frame = robot.model.frame(e.frame).unwrap().name.clone();
            let want = st.pose(e.frame).unwrap().translation;
            // the page draws at the newest state: wait until the drawn frame got there
            let js = format!(
                "(() => {{ const p = __console.framePosition('{frame}'); return p && Math.hypot(p[0] - {}, p[1] - {}, p[2] - {}) < 1e-3 ? p : null; }})()",
                want.x, want.y, want.z
            );
            match b.try_cmd(json!({"cmd": "wait", "js": js, "ms": 10_000})) {
                Ok(_) => {}
                Err(e) => panic!(
                    "{name}: {frame} drawn at {} not at {:?}: {e}",
                    b.eval(&format!("__console.framePosition('{frame}')")),
                    [want.x, want.y, want.z]
                ),
            }
        }
        let px = b.cmd(json!({"cmd": "canvas"}));
        assert!(
            px["colors"].as_u64().unwrap() >= 20 && px["non_background"].as_f64().unwrap() > 0.02,
            "{name}: the 3D view looks blank: {px}"
        );
        println!(
            "{name}: {} links, end effectors where FK puts them, canvas {px}",
            robot.model.frame_count()
        );
        b.screenshot(&format!("robot-{name}.png"), Some("#view"));
        let errors = b.cmd(json!({"cmd": "errors"}));
        assert_eq!(errors, json!([]), "{name}: the page logged errors");
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        publisher.join().unwrap();
    }
}

/// `apprentice-sequencer --kb` (what `apprentice up --task` runs): a task the KB does not hold
/// ends it with the KB's refusal, and without a KB on the bus it says so after --kb-timeout.
#[test]
fn the_sequencer_names_the_kbs_refusal_or_its_absence() {
    if !isolated("the_sequencer_names_the_kbs_refusal_or_its_absence") {
        return;
    }
    let seq = |timeout: &str| {
        Command::new(workspace_bin("apprentice-sequencer"))
            .args(["--robot", "dual_arm", "--task", "no-such-task", "--kb"])
            .args(["--kb-timeout", timeout, "--wait-start"])
            .output()
            .unwrap()
    };
    let out = seq("3");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("no answer from apprentice-kb for task 'no-such-task' within 3 s"),
        "{err}"
    );
    let store = apprentice_tests::temp_dir("console-kb-refusal");
    let _kb = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-kb"))
            .args(["--store", store.to_str().unwrap(), "--robot", "dual_arm"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let out = seq("30");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("the KB refused task 'no-such-task'") && err.contains("no-such-task"),
        "{err}"
    );
    println!("{}", err.lines().last().unwrap_or(""));
}

/// The world pose of a perceived object (OBJECT_POSES: the robot base frame, the world for the
/// fixed-base dual_arm).
fn object_pose(o: &apprentice_lcmtypes::apprentice::object_pose_t) -> nalgebra::Isometry3<f64> {
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        o.orientation[0],
        o.orientation[1],
        o.orientation[2],
        o.orientation[3],
    ));
    let p = nalgebra::Vector3::new(o.position[0], o.position[1], o.position[2]);
    nalgebra::Isometry3::from_parts(p.into(), q)
}

/// Teach mode on the page, then a task demonstrated on the page, learned from that demo and run
/// from the page. On `apprentice up` without `--task` (KB store: the generated KB demos and
/// entries, no task demo): teach moves of the right hand (a nudge button in teach mode and the
/// move fields) are planned by the console, previewed, approved and executed; two keyframes are
/// marked (open, closed: the console closes the gripper through the executor), named container /
/// touch and sent: the KB stores the demo (its keyframes are the measured hand poses, in the
/// canonical hand frame); the entry is learned from it on the page and previewed;
/// cylinder/side-grasp is learned from its stored demos and its TSR boxes and axis cones are drawn
/// on the perceived cylinder where the entry puts them. Stopped, the Open button's request is
/// refused by the executor and the panel says why. Then pick-drop is demonstrated on the page:
/// teach moves to the cylinder, keyframes marked (start, pre-grasp, grasp closed: the simulated
/// hand holds the cylinder; lift; over the container; release: it falls in, the simulator's
/// checks pass), sent as a task demo, the task learned from it (6 steps, the grasp matched to
/// cylinder/side-grasp), the scene reset from the page, the task listed, started from the page
/// (TASK_START: the launcher starts the sequencer), every preview approved on the page: it ends
/// passing the simulator's checks.
#[test]
fn teach_mode_records_a_demo_into_the_kb_and_a_task_learned_on_the_page_is_started_from_it() {
    use apprentice_lcmtypes::apprentice::{
        kb_query_t, object_poses_t, request_header_t, task_status_t, task_step_t,
    };
    if !isolated(
        "teach_mode_records_a_demo_into_the_kb_and_a_task_learned_on_the_page_is_started_from_it",
    ) {
        return;
    }
    let dir = apprentice_tests::temp_dir("console-teach");
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    apprentice_tests::learn_pick_drop_task(&dir);
    // the KB store the stack serves: the side-grasp demos and every entry; no task demo (the task
    // is demonstrated on the page)
    let mut files: Vec<String> = std::fs::read_dir(dir.join("demos/kb/cylinder__side-grasp"))
        .unwrap()
        .map(|e| e.unwrap().path().to_str().unwrap().to_string())
        .collect();
    assert_eq!(files.len(), 7, "{files:?}");
    files.push(d("kb.json"));
    let mut args = vec!["kb", "import", "--store"];
    let store = d("logs/kb");
    args.push(&store);
    args.extend(files.iter().map(String::as_str));
    run_ok(&args);

    let robot = Robot::load("dual_arm").unwrap();
    let map = apprentice_robot::effector_map(&robot);
    let lcm = Lcm::new(URL).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100_000).unwrap();
    let objects = lcm.subscribe_on(channels::OBJECT_POSES, 1000).unwrap();
    let requests = lcm.subscribe_on(channels::PLAN_REQUEST, 100).unwrap();
    let plans = lcm.subscribe_on(channels::PLAN, 100).unwrap();
    let approvals = lcm.subscribe_on(channels::PLAN_APPROVAL, 100).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10_000).unwrap();
    let demos = lcm.subscribe_on(channels::KB_DEMO, 10).unwrap();
    let replies = lcm.subscribe_on(channels::KB_REPLY, 100).unwrap();
    let starts = lcm.subscribe_on(channels::TASK_START, 10).unwrap();
    let steps = lcm.subscribe_on(channels::TASK_STEP, 1000).unwrap();
    let task_status = lcm.subscribe_on(channels::TASK_STATUS, 1000).unwrap();
    let seq_commands = lcm.subscribe_on(channels::SEQUENCER_COMMAND, 100).unwrap();
    let scene_states = lcm.subscribe_on(channels::SIM_SCENE_STATE, 100).unwrap();
    let grip_requests = lcm.subscribe_on(channels::GRIPPER_REQUEST, 100).unwrap();
    let grip_commands = lcm.subscribe_on(channels::GRIPPER_COMMAND, 100).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    let task_models = lcm.subscribe_on(channels::KB_TASK_MODEL, 100).unwrap();
    let mut up = ChildGuard(Some(
        Command::new(workspace_bin("apprentice"))
            .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
            // (no logger: on a loaded 2-core machine it once took more than 20 s to stop after
            // this session, failing the clean stop checked below; the task test keeps it)
            .args([
                "--speed",
                "0.5",
                "--stop-timeout",
                "20",
                "--logs",
                &d("logs"),
            ])
            .args([
                "--only",
                "kb,perception,planner,sim,executor,sequencer,console",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let out = up.0.as_mut().unwrap().stdout.take().unwrap();
    let said = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let said2 = said.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            said2.lock().unwrap().push(line);
        }
    });
    let launcher_said = || said.lock().unwrap().join("\n");
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::net::TcpStream::connect("127.0.0.1:8642").is_err() {
        assert!(
            Instant::now() < deadline,
            "no console; the launcher said:\n{}",
            launcher_said()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let mut b = Browser::start();
    b.cmd(json!({"cmd": "open", "url": CONSOLE}));
    b.wait(
        "__console.robotLoaded && __console.wsOpen && __console.robotState \
         && __console.teach.roles.length === 2 \
         && document.querySelectorAll('#teach-object option').length >= 2",
        60_000,
    );
    let latest = |timeout: Duration| {
        let mut last = states.recv_timeout(timeout).unwrap().msg;
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            last = m.msg;
        }
        last
    };
    let right = &map.effectors["right"];
    // the right hand (canonical hand frame) at a robot state
    let hand = |s: &robot_state_t| {
        let q = q_of(&robot, s);
        let f = robot.model.frame_id(&right.frame).unwrap();
        let mut st = robot.model.new_state();
        robot.model.forward_kinematics(&q, &mut st).unwrap();
        st.pose(f).unwrap().to_isometry() * right.hand_to_ee.iso().inverse()
    };
    // One teach move: the console's request (task "teach"), its plan previewed on the page,
    // approved there, run to its end; returns the hand's displacement.
    let run_move = |b: &mut Browser, click: &dyn Fn(&mut Browser)| -> nalgebra::Vector3<f64> {
        while requests.recv_timeout(Duration::ZERO).is_ok() {}
        std::thread::sleep(Duration::from_millis(300));
        let before = hand(&latest(Duration::from_secs(5)));
        click(b);
        let r = requests.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        assert_eq!(r.header.sender, "console");
        let req: Value = serde_json::from_str(&r.request_json).unwrap();
        assert_eq!(req["task"], "teach", "{req}");
        let plan = loop {
            let p = plans.recv_timeout(Duration::from_secs(60)).unwrap().msg;
            if p.request_id == r.header.request_id {
                break p;
            }
        };
        assert_eq!(plan.status, plan_t::STATUS_SOLVED, "{}", plan.report_json);
        b.wait(
            &format!("__console.selectedPlan === '{}'", plan.plan_id),
            20_000,
        );
        while approvals.recv_timeout(Duration::ZERO).is_ok() {}
        b.click("#approve");
        let a = approvals.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        assert_eq!(a.plan_id, plan.plan_id);
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let s = statuses.recv_timeout(Duration::from_secs(10)).unwrap().msg;
            if s.plan_id == plan.plan_id && s.state == exec_status_t::STATE_DONE {
                break;
            }
            assert!(
                !(s.plan_id == plan.plan_id && s.state >= exec_status_t::STATE_STOPPED),
                "teach move ended {}: {}",
                s.state,
                s.detail
            );
            assert!(Instant::now() < deadline, "the teach move did not finish");
        }
        std::thread::sleep(Duration::from_millis(500));
        hand(&latest(Duration::from_secs(5))).translation.vector - before.translation.vector
    };

    // ---- teach: a nudge button in teach mode, then the move fields
    b.eval("document.getElementById('teach-mode').checked = true");
    b.eval("document.getElementById('nudge-effector').value = 'right'");
    b.eval("document.getElementById('nudge-step').value = '0.02'");
    let moved = run_move(&mut b, &|b| b.click("[data-nudge='+z']"));
    println!("teach nudge +z 2 cm: the hand moved {moved:?}");
    assert!((moved - nalgebra::Vector3::new(0.0, 0.0, 0.02)).norm() < 0.003);
    assert!(seq_commands.recv_timeout(Duration::ZERO).is_err());
    let mark = |b: &mut Browser, right_gripper: &str, n: u64| {
        b.eval(&format!(
            "document.getElementById('teach-gripper-right').value = '{right_gripper}'"
        ));
        std::thread::sleep(Duration::from_millis(300));
        let s = latest(Duration::from_secs(5));
        b.click("#teach-mark");
        b.wait(&format!("__console.teach.keyframes === {n}"), 10_000);
        hand(&s)
    };
    let kf1 = mark(&mut b, "open", 1);
    b.eval("document.getElementById('teach-effector').value = 'right'");
    b.eval("document.getElementById('teach-dx').value = '0.03'");
    b.eval("document.getElementById('teach-rz').value = '10'");
    let moved = run_move(&mut b, &|b| b.click("#teach-move"));
    println!("teach move 3 cm in x, 10 degrees about z: the hand moved {moved:?}");
    assert!((moved - nalgebra::Vector3::new(0.03, 0.0, 0.0)).norm() < 0.003);
    while grip_requests.recv_timeout(Duration::ZERO).is_ok() {}
    let kf2 = mark(&mut b, "closed", 2);
    // the keyframe's gripper state: the console asks the executor to close the hand, which it
    // forwards to the simulated robot
    let g = grip_requests
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    assert_eq!(
        (
            g.header.sender.as_str(),
            g.effector.as_str(),
            g.close,
            g.plan_id.as_str()
        ),
        ("console", "right", true, "")
    );
    let c = grip_commands
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    assert_eq!((c.effector.as_str(), c.close), ("right", true));
    b.wait("__console.teach.grippers.right === 'closed'", 10_000);
    let turned = kf1.rotation.angle_to(&kf2.rotation);
    assert!(
        (turned - 10f64.to_radians()).abs() < 0.02,
        "turned {turned}"
    );
    b.screenshot("teach-panel.png", Some("#teach-panel"));

    // ---- the demo goes to the KB
    let id = "container__touch__page";
    b.eval(&format!(
        "document.getElementById('teach-id').value = '{id}'"
    ));
    b.eval("document.getElementById('teach-object').value = 'container'");
    b.eval("document.getElementById('teach-type').value = 'container'");
    b.eval("document.getElementById('teach-mode-name').value = 'touch'");
    b.eval("document.getElementById('teach-roles').value = 'right'");
    b.click("#teach-send");
    let sent = demos.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    let demo: Value = serde_json::from_str(&sent.demo_json).unwrap();
    assert_eq!(
        (sent.header.sender.as_str(), demo["id"].as_str()),
        ("console", Some(id))
    );
    assert_eq!(
        demo["label"],
        json!({"object_type": "container", "mode": "touch", "object": "container", "roles": ["right"]})
    );
    let kfs = demo["keyframes"].as_array().unwrap();
    assert_eq!(kfs.len(), 2);
    for (k, (want, gripper)) in kfs.iter().zip([(kf1, "open"), (kf2, "closed")]) {
        let e = &k["effectors"]["right"];
        assert_eq!(e["gripper"], gripper);
        let p: Vec<f64> = e["pose"]["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let off = (nalgebra::Vector3::new(p[0], p[1], p[2]) - want.translation.vector).norm();
        assert!(off < 1e-3, "keyframe hand {p:?} vs measured {want:?}");
        assert!(k["objects"]["container"]["pose"]["position"].is_array());
        assert!(k["effectors"].get("left").is_none());
    }
    let stored = kb_reply_to(&replies, &sent.header.request_id);
    assert_eq!(stored.keys, vec![id.to_string()]);
    b.wait(
        &format!("__console.teach.sent.includes('{id}') && __console.teach.keyframes === 0"),
        10_000,
    );
    // the KB lists it
    lcm.publish_on(
        channels::KB_QUERY,
        &kb_query_t {
            header: request_header_t {
                utime: 1,
                request_id: "console-test-q1".into(),
                sender: "console-test".into(),
                timeout_us: 0,
            },
            kind: kb_query_t::KIND_DEMO,
            filter: id.into(),
        },
    )
    .unwrap();
    let listed = kb_reply_to(&replies, "console-test-q1");
    assert_eq!(listed.keys, vec![id.to_string()]);

    // ---- the entry learned from it on the page, previewed
    b.click("#teach-learn-entry");
    b.wait(
        "__console.teach.learned.includes('container/touch') && __console.preview && __console.preview.key === 'container/touch'",
        30_000,
    );
    let pv = b.eval("__console.preview");
    println!(
        "container/touch preview: {} boxes, {} cones, {} rings, {} spheres",
        pv["boxes"].as_array().unwrap().len(),
        pv["cones"].as_array().unwrap().len(),
        pv["rings"].as_array().unwrap().len(),
        pv["spheres"].as_array().unwrap().len()
    );
    assert_eq!(
        pv["boxes"].as_array().unwrap().len() + pv["spheres"].as_array().unwrap().len(),
        2,
        "{pv}"
    );

    // ---- cylinder/side-grasp learned from its 7 stored demos: its TSR boxes and axis cones on
    // the perceived cylinder
    b.eval("document.getElementById('teach-object').value = 'cylinder'");
    b.eval("document.getElementById('teach-type').value = 'cylinder'");
    b.eval("document.getElementById('teach-mode-name').value = 'side-grasp'");
    while replies.recv_timeout(Duration::ZERO).is_ok() {}
    b.click("#teach-learn-entry");
    let entry: Value = loop {
        let r = replies.recv_timeout(Duration::from_secs(30)).unwrap().msg;
        if r.keys == vec!["cylinder/side-grasp".to_string()] && r.nitems == 1 {
            break serde_json::from_str(&r.items_json[0]).unwrap();
        }
    };
    assert_eq!(entry["demos"], 7);
    b.wait(
        "__console.preview && __console.preview.key === 'cylinder/side-grasp'",
        30_000,
    );
    let pv = b.eval("__console.preview");
    let cyl = loop {
        let m: object_poses_t = objects.recv_timeout(Duration::from_secs(10)).unwrap().msg;
        if let Some(o) = m.objects.iter().find(|o| o.name == "cylinder") {
            break o.clone();
        }
    };
    let page_pose = &pv["objectPose"];
    let cyl_pose = object_pose(&cyl);
    let page_pos = nalgebra::Vector3::new(
        page_pose["position"][0].as_f64().unwrap(),
        page_pose["position"][1].as_f64().unwrap(),
        page_pose["position"][2].as_f64().unwrap(),
    );
    // (the cylinder stands still: the page drew on the same perceived pose, within perception's
    // noise)
    assert!(
        (page_pos - cyl_pose.translation.vector).norm() < 0.005,
        "{page_pos} vs {cyl_pose}"
    );
    let quat = |v: &Value| {
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            v["w"].as_f64().unwrap(),
            v["x"].as_f64().unwrap(),
            v["y"].as_f64().unwrap(),
            v["z"].as_f64().unwrap(),
        ))
    };
    let drawn_on =
        nalgebra::Isometry3::from_parts(page_pos.into(), quat(&page_pose["orientation"]));
    // every TSR of the entry, where the entry puts it on the drawn object pose
    let mut want_boxes = Vec::new();
    let mut want_cones = 0;
    for k in entry["keyframes"].as_array().unwrap() {
        for e in k["effectors"].as_array().unwrap() {
            for c in e["constraints"].as_array().unwrap() {
                match c["type"].as_str().unwrap() {
                    "tsr" => {
                        let o = &c["origin"];
                        let origin = nalgebra::Isometry3::from_parts(
                            nalgebra::Vector3::new(
                                o["position"][0].as_f64().unwrap(),
                                o["position"][1].as_f64().unwrap(),
                                o["position"][2].as_f64().unwrap(),
                            )
                            .into(),
                            quat(&o["orientation"]),
                        );
                        let b = c["position_bounds_m"].as_array().unwrap();
                        let mid: Vec<f64> = b
                            .iter()
                            .map(|i| (i[0].as_f64().unwrap() + i[1].as_f64().unwrap()) / 2.0)
                            .collect();
                        let p = drawn_on * origin * nalgebra::Point3::new(mid[0], mid[1], mid[2]);
                        want_boxes.push(p.coords);
                    }
                    "axis_lock" if c["relation"] == "parallel" => want_cones += 1,
                    _ => {}
                }
            }
        }
    }
    let boxes = pv["boxes"].as_array().unwrap();
    assert_eq!(boxes.len(), want_boxes.len(), "{pv}");
    assert!(!boxes.is_empty());
    for (got, want) in boxes.iter().zip(&want_boxes) {
        let g = nalgebra::Vector3::new(
            got["center"][0].as_f64().unwrap(),
            got["center"][1].as_f64().unwrap(),
            got["center"][2].as_f64().unwrap(),
        );
        assert!(
            (g - want).norm() < 1e-6,
            "box at {g}, the entry puts it at {want}"
        );
    }
    assert_eq!(pv["cones"].as_array().unwrap().len(), want_cones, "{pv}");
    assert!(want_cones > 0);
    println!(
        "cylinder/side-grasp preview: {} TSR boxes, {want_cones} axis cones on the cylinder",
        boxes.len()
    );
    b.wait("__console.frames > 3", 10_000);
    b.screenshot("teach-preview.png", Some("#view"));

    // ---- the gripper through the executor: stopped, the Open button's request is refused by
    // name, nothing reaches the hand
    b.click("#stop");
    b.wait(
        "__console.exec && __console.exec.state === 'stopped'",
        10_000,
    );
    while grip_requests.recv_timeout(Duration::ZERO).is_ok() {}
    while grip_commands.recv_timeout(Duration::ZERO).is_ok() {}
    b.click("#teach-open-right");
    let g = grip_requests
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg;
    assert_eq!(
        (g.header.sender.as_str(), g.effector.as_str(), g.close),
        ("console", "right", false)
    );
    let refusal = loop {
        let e = errors.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        if e.request_id == g.header.request_id {
            break e;
        }
    };
    assert_eq!(refusal.service, "executor");
    assert!(
        refusal
            .message
            .contains("(right open) refused: executor is stopped"),
        "{}",
        refusal.message
    );
    b.wait("__console.teach.gripRefusals.length === 1", 10_000);
    let shown = b.text("teach-result");
    assert!(
        shown.contains("right gripper open refused by the executor")
            && shown.contains("send CLEAR_STOP first"),
        "{shown}"
    );
    assert_eq!(b.text("teach-grip-state-right"), "closed (open refused)");
    assert!(grip_commands
        .recv_timeout(Duration::from_millis(500))
        .is_err());
    b.screenshot("teach-gripper-refused.png", Some("#teach-panel"));
    b.click("#clear-stop");
    b.wait(
        "__console.exec && __console.exec.state !== 'stopped'",
        10_000,
    );

    // ---- pick-drop demonstrated on the page: teach moves, the gripper closed and opened by the
    // keyframes, the cylinder carried into the container by the simulated hand
    let perceived = |name: &str| loop {
        let m: object_poses_t = objects.recv_timeout(Duration::from_secs(10)).unwrap().msg;
        if let Some(o) = m.objects.iter().find(|o| o.name == name) {
            break object_pose(o);
        }
    };
    let scene_now = || {
        while scene_states.recv_timeout(Duration::ZERO).is_ok() {}
        scene_states
            .recv_timeout(Duration::from_secs(10))
            .unwrap()
            .msg
    };
    // Teach moves (the move fields, base frame) until the hand is at `goal` (canonical hand
    // frame) within 3 mm and 0.03 rad (a teach move asks for 0.5 mm and 0.01 rad): each
    // at most 0.24 m per axis and 0.9 rad, as an operator types them.
    let teach_to = |b: &mut Browser, goal: nalgebra::Isometry3<f64>, what: &str, torso: bool| {
        b.eval(&format!(
            "document.getElementById('teach-shared').checked = {torso}"
        ));
        let goal_ee = goal * right.hand_to_ee.iso();
        for n in 0..5 {
            let ee = hand(&latest(Duration::from_secs(5))) * right.hand_to_ee.iso();
            let d = goal_ee.translation.vector - ee.translation.vector;
            let w = (goal_ee.rotation * ee.rotation.inverse()).scaled_axis();
            if d.norm() < 0.003 && w.norm() < 0.03 {
                println!("{what}: {n} teach moves");
                return;
            }
            let scale = 1f64.max(d.amax() / 0.24).max(w.norm() / 0.9);
            let (d, w) = (d / scale, w.map(f64::to_degrees) / scale);
            for (f, v) in ["dx", "dy", "dz", "rx", "ry", "rz"]
                .iter()
                .zip(d.iter().chain(w.iter()))
            {
                b.eval(&format!(
                    "document.getElementById('teach-{f}').value = '{v:.6}'"
                ));
            }
            b.eval("document.getElementById('teach-frame').value = 'base'");
            run_move(b, &|b| b.click("#teach-move"));
        }
        let h = hand(&latest(Duration::from_secs(5)));
        panic!("{what}: the hand is at {h}, not at {goal} after 5 teach moves");
    };
    b.click("#teach-clear");
    b.wait("__console.teach.keyframes === 0", 10_000);
    b.eval("document.getElementById('teach-effector').value = 'right'");
    // (the Open / Close buttons and a keyframe's gripper: GRIPPER_REQUEST, forwarded)
    let grip = |close: bool| {
        let g = grip_requests
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .msg;
        assert_eq!(
            (g.header.sender.as_str(), g.effector.as_str(), g.close),
            ("console", "right", close)
        );
        let c = grip_commands
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .msg;
        assert_eq!((c.effector.as_str(), c.close), ("right", close));
    };
    let mut marked = Vec::new();
    // 0: where the hand is, open (it is closed: the keyframe opens it)
    marked.push(mark(&mut b, "open", 1));
    grip(false);
    let cyl0 = perceived("cylinder");
    // the side grasp as the entry has it: the hand 10 cm from the axis on the robot's side,
    // approaching along +x (hand z), hand x up
    let grasp_rot = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
            nalgebra::Vector3::z(),
            -nalgebra::Vector3::y(),
            nalgebra::Vector3::x(),
        ])),
    );
    let at = |p: nalgebra::Vector3<f64>| nalgebra::Isometry3::from_parts(p.into(), grasp_rot);
    let c = cyl0.translation.vector;
    teach_to(
        &mut b,
        at(c - nalgebra::Vector3::new(0.10, 0.0, 0.0)),
        "to the pre-grasp",
        false,
    );
    marked.push(mark(&mut b, "open", 2));
    teach_to(&mut b, at(c), "to the grasp", false);
    marked.push(mark(&mut b, "closed", 3));
    grip(true);
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let s = scene_now();
        if s.effectors
            .iter()
            .any(|e| e.name == "right" && e.holding == "cylinder")
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the right hand does not hold the cylinder: {:?}",
            s.effectors
        );
    }
    teach_to(
        &mut b,
        at(c + nalgebra::Vector3::new(0.0, 0.0, 0.15)),
        "lift",
        false,
    );
    marked.push(mark(&mut b, "closed", 4));
    let cont = perceived("container").translation.vector;
    let over = nalgebra::Vector3::new(cont.x, cont.y, c.z + 0.15 + 0.08);
    // (across the body: the torso turns too, "torso too" ticked)
    teach_to(&mut b, at(over), "over the container", true);
    marked.push(mark(&mut b, "closed", 5));
    marked.push(mark(&mut b, "open", 6));
    grip(false);
    // the demonstration itself passes the simulator's checks
    let deadline = Instant::now() + Duration::from_secs(20);
    let demo_checks = loop {
        let s = scene_now();
        if s.success {
            break s.checks;
        }
        assert!(
            Instant::now() < deadline,
            "the demonstration did not pass: {:?}",
            s.checks
        );
    };
    println!(
        "demonstrated on the page: {:?}",
        demo_checks
            .iter()
            .map(|c| (c.name.as_str(), c.value))
            .collect::<Vec<_>>()
    );
    b.wait("__console.teach.grippers.right === 'open'", 10_000);
    b.screenshot("teach-task-demo.png", Some("#teach-panel"));

    // ---- sent as a task demo: the KB stores the measured hand poses and the gripper states
    let task_demo = "pick-drop__page";
    b.eval(&format!(
        "document.getElementById('teach-id').value = '{task_demo}'"
    ));
    b.eval("document.getElementById('teach-kind').value = 'task'");
    b.eval("document.getElementById('teach-task').value = 'pick-drop'");
    b.eval("document.getElementById('teach-object').value = 'cylinder'");
    b.eval("document.getElementById('teach-type').value = 'cylinder'");
    b.eval("document.getElementById('teach-sym').checked = true");
    b.eval("document.getElementById('teach-roles').value = 'right'");
    while demos.recv_timeout(Duration::ZERO).is_ok() {}
    b.click("#teach-send");
    let sent = demos.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    let demo: Value = serde_json::from_str(&sent.demo_json).unwrap();
    assert_eq!(
        (demo["id"].as_str(), demo["task"].as_str()),
        (Some(task_demo), Some("pick-drop"))
    );
    assert!(demo["label"].is_null(), "{}", demo["label"]);
    let kfs = demo["keyframes"].as_array().unwrap();
    assert_eq!(kfs.len(), 6);
    let grippers: Vec<&str> = kfs
        .iter()
        .map(|k| k["effectors"]["right"]["gripper"].as_str().unwrap())
        .collect();
    assert_eq!(
        grippers,
        ["open", "open", "closed", "closed", "closed", "open"]
    );
    let mut worst = 0f64;
    for (k, want) in kfs.iter().zip(&marked) {
        assert!(k["effectors"].get("left").is_none());
        let p: Vec<f64> = k["effectors"]["right"]["pose"]["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let off = (nalgebra::Vector3::new(p[0], p[1], p[2]) - want.translation.vector).norm();
        assert!(off < 1e-3, "keyframe hand {p:?} vs measured {want}");
        worst = worst.max(off);
        assert_eq!(
            k["objects"]["cylinder"]["symmetry_axis"],
            json!([0.0, 0.0, 1.0])
        );
        assert_eq!(k["objects"]["container"]["object_type"], "container");
    }
    println!(
        "task demo: 6 keyframes, hands within {:.4} mm of the measured ones",
        worst * 1e3
    );
    let stored = kb_reply_to(&replies, &sent.header.request_id);
    assert_eq!(stored.keys, vec![task_demo.to_string()]);

    // ---- the task learned on the page from that demo
    b.wait(
        &format!("document.getElementById('teach-learn-demo').value === '{task_demo}'"),
        10_000,
    );
    b.eval("document.getElementById('teach-learn-name').value = 'pick-page'");
    while task_models.recv_timeout(Duration::ZERO).is_ok() {}
    b.click("#teach-learn-task");
    let model: Value = loop {
        let m = task_models
            .recv_timeout(Duration::from_secs(30))
            .unwrap()
            .msg;
        if m.name == "pick-page" {
            break serde_json::from_str(&m.model_json).unwrap();
        }
    };
    let learned_steps = model["steps"].as_array().unwrap();
    assert_eq!(learned_steps.len(), 6, "{model}");
    let matched = &model["matches"][0];
    assert_eq!(
        (
            matched["entry"].as_str(),
            matched["object"].as_str(),
            matched["first_keyframe"].as_u64(),
            matched["last_keyframe"].as_u64()
        ),
        (
            Some("cylinder/side-grasp"),
            Some("cylinder"),
            Some(1),
            Some(2)
        ),
        "{model}"
    );
    // the release is placed relative to the container
    assert_eq!(
        learned_steps[5]["effectors"][0]["goal"]["frame"],
        json!({"kind": "object", "name": "container"}),
        "{model}"
    );
    println!(
        "learned pick-page from the page's demo: 6 steps, grasp matched to cylinder/side-grasp at {:.1} mm",
        matched["distance_m"].as_f64().unwrap() * 1e3
    );
    b.wait(
        "__console.teach.tasks.includes('pick-page') && __console.preview.key === 'pick-page'",
        30_000,
    );

    // ---- the scene put back from the page (the cylinder is in the container)
    b.click("#sim-reset");
    b.wait("!!__console.simReset", 10_000);
    let reset_id = b.eval("__console.simReset").as_str().unwrap().to_string();
    let deadline = Instant::now() + Duration::from_secs(20);
    let reset = loop {
        let s = scene_now();
        if s.last_reset_id == reset_id {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the simulator did not answer the reset"
        );
    };
    assert!(!reset.success);
    let cyl = reset.objects.iter().find(|o| o.name == "cylinder").unwrap();
    assert!(
        (nalgebra::Vector3::from_column_slice(&cyl.position)
            - nalgebra::Vector3::new(0.62, -0.15, 0.86))
        .norm()
            < 1e-6,
        "{:?}",
        cyl.position
    );
    // perception sees it back
    let deadline = Instant::now() + Duration::from_secs(30);
    while (perceived("cylinder").translation.vector - cyl0.translation.vector).norm() > 0.01 {
        assert!(
            Instant::now() < deadline,
            "perception does not see the cylinder back"
        );
    }

    // ---- the task learned from the page's demo: listed, loaded, started from the page
    b.click("#task-refresh");
    b.wait("(__console.taskList || []).includes('pick-page')", 10_000);
    b.eval("document.getElementById('task-list').value = 'pick-page'");
    b.click("#task-load");
    b.wait(
        "__console.loadedTask && __console.loadedTask.name === 'pick-page'",
        10_000,
    );
    assert_eq!(b.eval("__console.loadedTask.steps.length"), json!(6));
    b.click("#task-start");
    let st = starts.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (st.task_name.as_str(), st.header.sender.as_str()),
        ("pick-page", "console")
    );
    // the launcher starts the sequencer; once it is idle, the page sends START
    let start = loop {
        let c = seq_commands
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|e| panic!("no START ({e:?}); launcher:\n{}", launcher_said()))
            .msg;
        if c.command == sequencer_command_t::START {
            break c;
        }
    };
    assert_eq!(start.header.sender, "console");
    let mut approved: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(900);
    let finished = loop {
        assert!(
            Instant::now() < deadline,
            "the task did not end in 900 s; approved {approved:?}; launcher:\n{}",
            launcher_said()
        );
        if let Ok(s) = task_status.recv_timeout(Duration::ZERO) {
            assert_eq!(s.msg.task, "pick-page");
            match s.msg.state {
                task_status_t::STATE_FINISHED => break s.msg,
                task_status_t::STATE_ABORTED | task_status_t::STATE_WAITING_OPERATOR => panic!(
                    "the task stopped at step {}: {} (approved {approved:?})",
                    s.msg.step, s.msg.detail
                ),
                _ => {}
            }
        }
        let Ok(step) = steps.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let step = step.msg;
        if step.phase != task_step_t::PHASE_PREVIEW || approved.contains(&step.plan_id) {
            continue;
        }
        b.wait(
            &format!(
                "__console.selectedPlan === '{}' && __console.task && __console.task.plan_id === '{}'",
                step.plan_id, step.plan_id
            ),
            60_000,
        );
        while approvals.recv_timeout(Duration::ZERO).is_ok() {}
        b.click("#approve");
        let a = approvals.recv_timeout(Duration::from_secs(10)).unwrap().msg;
        assert_eq!(a.plan_id, step.plan_id);
        approved.push(step.plan_id);
    };
    println!(
        "task pick-page started from the page: {} plans approved, {} interventions",
        approved.len(),
        finished.interventions
    );
    while scene_states.recv_timeout(Duration::ZERO).is_ok() {}
    let s = scene_states
        .recv_timeout(Duration::from_secs(10))
        .unwrap()
        .msg;
    let checks: Vec<(&str, bool)> = s.checks.iter().map(|c| (c.name.as_str(), c.ok)).collect();
    println!(
        "simulator checks: {:?}",
        s.checks
            .iter()
            .map(|c| (c.name.as_str(), c.ok, c.value))
            .collect::<Vec<_>>()
    );
    assert!(!checks.is_empty() && s.success, "checks: {checks:?}");
    b.wait(
        "__console.task && __console.task.lastOutcome === 'finished'",
        30_000,
    );
    b.screenshot("task-started-from-page.png", Some("#task-panel"));
    // the scene after the run of the task taught on the page: the cylinder in the container
    b.click("[data-view='iso']");
    std::thread::sleep(Duration::from_millis(500));
    b.screenshot("task-taught-on-page.png", Some("#view"));
    let errors = b.cmd(json!({"cmd": "errors"}));
    assert_eq!(errors, json!([]), "the page logged errors");
    drop(b);
    let st = up.terminate(60);
    assert!(
        st.is_some_and(|s| s.success()),
        "apprentice up ended {st:?}:\n{}",
        launcher_said()
    );
    // the demo as the KB stored it
    let out = Command::new(workspace_bin("apprentice"))
        .args(["kb", "show", "--store", &store, "--kind", "demo", id])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kept: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(kept["keyframes"].as_array().unwrap().len(), 2);
    assert_eq!(kept["label"]["mode"], "touch");
    assert_eq!(
        kept["keyframes"][1]["effectors"]["right"]["gripper"],
        "closed"
    );
}
