//! A stop is never forgotten, for the grippers too (issue 19): gripper requests go through the
//! executor (GRIPPER_REQUEST), which forwards them signed on GRIPPER_COMMAND only when it is not
//! stopped or paused. Over udpm in a private namespace, with `apprentice up --only sim,executor`
//! (the session's command key, the durable stop latch): STOP, then a gripper request -> an
//! ERROR_REPLY naming the stop, the simulator's finger joints do not move, the refusal counted in
//! the executor's heartbeat; kill -9 of the executor under the stop -> the restarted executor
//! still refuses (the latch); an unsigned GRIPPER_COMMAND sent straight to the simulator does not
//! move the fingers either; CLEAR_STOP -> the same request closes the gripper.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::{Lcm, TypedSubscription};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, gripper_command_t, gripper_request_t,
    heartbeat_t, request_header_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_tests::{isolated, spawn_up, temp_dir};
use std::process::Command;
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

fn header(id: &str) -> request_header_t {
    request_header_t {
        utime: 0,
        request_id: id.into(),
        sender: "gripper-stop-test".into(),
        timeout_us: 2_000_000,
    }
}

fn control(lcm: &Lcm, command: i8, id: &str) {
    lcm.publish_on(
        channels::EXEC_CONTROL,
        &exec_control_t {
            header: header(id),
            command,
        },
    )
    .unwrap();
}

/// Waits for the executor's status answering `id` and returns its state.
fn answer(status: &TypedSubscription<exec_status_t>, id: &str) -> i8 {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(m) = status.recv_timeout(Duration::from_millis(100)) {
            if m.msg.request_id == id {
                return m.msg.state;
            }
        }
    }
    panic!("no EXEC_STATUS answering {id}");
}

fn refusal(errors: &TypedSubscription<error_reply_t>, id: &str, secs: u64) -> Option<String> {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < deadline {
        if let Ok(m) = errors.recv_timeout(Duration::from_millis(100)) {
            if m.msg.request_id == id {
                return Some(format!(
                    "{} {}: {}",
                    m.msg.service, m.msg.code, m.msg.message
                ));
            }
        }
    }
    None
}

/// The right gripper's finger positions in `secs` of robot states: (first, last, largest change).
fn fingers_over(
    states: &TypedSubscription<robot_state_t>,
    names: &[String],
    secs: f64,
) -> (Vec<f64>, Vec<f64>, f64) {
    while states.recv_timeout(Duration::ZERO).is_ok() {}
    let t0 = Instant::now();
    let (mut first, mut last): (Option<Vec<f64>>, Vec<f64>) = (None, vec![]);
    let mut moved = 0.0f64;
    while t0.elapsed().as_secs_f64() < secs {
        if let Ok(m) = states.recv_timeout(Duration::from_millis(100)) {
            let q: Vec<f64> = names
                .iter()
                .map(|n| {
                    let k = m.msg.joint_name.iter().position(|j| j == n).unwrap();
                    m.msg.joint_position[k] as f64
                })
                .collect();
            let f = first.get_or_insert_with(|| q.clone());
            moved = moved.max(
                q.iter()
                    .zip(f.iter())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max),
            );
            last = q;
        }
    }
    (first.expect("robot states"), last, moved)
}

#[test]
fn a_stop_blocks_gripper_requests_across_an_executor_restart_until_cleared() {
    if !isolated("a_stop_blocks_gripper_requests_across_an_executor_restart_until_cleared") {
        return;
    }
    let robot = Robot::load("dual_arm").unwrap();
    let right = robot.end_effector("right").unwrap();
    let names: Vec<String> = right
        .gripper_dofs
        .iter()
        .map(|&d| robot.model.dofs()[d].name.clone())
        .collect();
    assert_eq!(names.len(), 2);
    let logs = temp_dir("gripper-stop-logs");
    let lcm = Lcm::new(URL).unwrap();
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000).unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let status = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    let (mut up, lines, reader) = spawn_up("sim,executor", &logs);
    let executor_pid = |nth: usize| -> Option<u32> {
        lines
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.starts_with("[up] executor started (pid "))
            .nth(nth)
            .and_then(|l| l.split("(pid ").nth(1)?.split(')').next()?.parse().ok())
    };
    // A heartbeat past STARTING: the service has subscribed (its heartbeat thread beats from
    // before the loop's subscriptions, so a request sent on the first beat could be missed).
    let heartbeat_of = |service: &str, pid: Option<u32>, secs: u64| -> Option<heartbeat_t> {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < deadline {
            if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(200)) {
                if h.msg.service == service
                    && h.msg.state != heartbeat_t::STATE_STARTING
                    && pid.is_none_or(|p| h.msg.pid == p as i32)
                {
                    return Some(h.msg);
                }
            }
        }
        None
    };
    assert!(heartbeat_of("sim", None, 30).is_some(), "no sim heartbeat");
    assert!(
        heartbeat_of("executor", None, 30).is_some(),
        "no executor heartbeat:\n{}",
        lines.lock().unwrap().join("\n")
    );
    let request = |id: &str, close: bool| {
        lcm.publish_on(
            channels::GRIPPER_REQUEST,
            &gripper_request_t {
                header: header(id),
                plan_id: String::new(),
                effector: "right".into(),
                close,
            },
        )
        .unwrap();
    };
    // Open at the start (the nominal posture).
    let (open, _, _) = fingers_over(&states, &names, 0.2);

    // STOP, then a request to close: refused by name, the fingers stay.
    control(&lcm, exec_control_t::STOP, "stop-1");
    assert_eq!(answer(&status, "stop-1"), exec_status_t::STATE_STOPPED);
    request("grip-1", true);
    let why = refusal(&errors, "grip-1", 5).expect("a refusal of grip-1");
    assert!(
        why.starts_with(&format!("executor {}:", error_reply_t::CODE_REFUSED))
            && why.contains("gripper request 'grip-1' (right close) refused: executor is stopped"),
        "{why}"
    );
    let (_, _, moved) = fingers_over(&states, &names, 1.0);
    assert!(moved < 1e-9, "fingers moved {moved} under the stop");
    // The refusal is counted in the executor's heartbeat.
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut counted = None;
    while counted.is_none() && Instant::now() < deadline {
        counted = heartbeat_of("executor", None, 2).filter(|h| {
            h.detail
                .contains("gripper requests refused: 1 (last: stopped:")
        });
    }
    assert!(counted.is_some(), "refusal not counted in the heartbeat");

    // Straight to the simulator, unsigned: refused there (the executor is the only sender).
    lcm.publish_on(
        channels::GRIPPER_COMMAND,
        &gripper_command_t {
            plan_id: "gripper-stop-direct".into(),
            effector: "right".into(),
            close: true,
            ..Default::default()
        },
    )
    .unwrap();
    let why = refusal(&errors, "gripper-stop-direct", 5).expect("the simulator's refusal");
    assert!(why.contains("no authentication tag"), "{why}");

    // kill -9 of the executor under the stop: the restarted one refuses as well (latched).
    let first = executor_pid(0).expect("executor start line");
    assert!(Command::new("kill")
        .args(["-KILL", &first.to_string()])
        .status()
        .unwrap()
        .success());
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut second = None;
    while second.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
        second = executor_pid(1);
    }
    let second = second.expect("executor restarted");
    assert!(heartbeat_of("executor", Some(second), 15).is_some());
    request("grip-2", true);
    let why = refusal(&errors, "grip-2", 5).expect("a refusal of grip-2");
    assert!(
        why.contains("refused: executor is stopped (stopped by operator at utime")
            && why.contains("latched in"),
        "{why}"
    );
    let (_, last, moved) = fingers_over(&states, &names, 1.0);
    assert!(moved < 1e-9, "fingers moved {moved} after the restart");
    assert_eq!(last, open);

    // CLEAR_STOP: the same request closes the gripper (signed by the executor).
    control(&lcm, exec_control_t::CLEAR_STOP, "clear-1");
    assert_eq!(answer(&status, "clear-1"), exec_status_t::STATE_IDLE);
    request("grip-3", true);
    assert_eq!(refusal(&errors, "grip-3", 1), None);
    let closed: Vec<f64> = right
        .gripper_dofs
        .iter()
        .map(|&d| robot.model.dofs()[d].lower)
        .collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut reached = false;
    let mut last = vec![];
    while !reached && Instant::now() < deadline {
        let (_, l, _) = fingers_over(&states, &names, 0.2);
        reached = l.iter().zip(&closed).all(|(a, b)| (a - b).abs() < 1e-3);
        last = l;
    }
    assert!(reached, "fingers at {last:?}, closed is {closed:?}");

    let _ = up.terminate(30);
    reader.join().unwrap();
}
