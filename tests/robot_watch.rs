//! Issue 19, finding 4, over a bus: the executor service and the simulator service, each with
//! its own loop on one in-process bus (memq), as the stack runs them. The simulator restarted
//! mid-plan (robot back at nominal) aborts the plan and the robot is held where it is; five
//! spoofed robot states just before an approval do not start a plan that begins where they say
//! the robot is.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_executor::{ExecConfig, Executor};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{exec_status_t, plan_t};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use apprentice_sim::service::{Rates, SimService, SERVICE};
use apprentice_sim::{Sim, SimConfig};
use apprentice_tests::approval;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const JOINT: &str = "left_iiwa_joint_2";

struct SimUp {
    shutdown: Shutdown,
    thread: JoinHandle<()>,
    _heartbeat: Heartbeat,
}

/// A simulator at the nominal posture, its clock the wall clock, heartbeat every 100 ms.
fn start_sim(lcm: &Lcm) -> SimUp {
    let wall: Arc<dyn Clock> = Arc::new(SystemClock);
    let sim = Sim::new(
        Robot::load("dual_arm").unwrap(),
        apprentice_sim::scene::load("pick_drop").unwrap(),
        SimConfig {
            start_utime: wall.now_utime(),
            ..SimConfig::default()
        },
    )
    .unwrap();
    let rates = Rates {
        camera_hz: 0.0,
        ..Rates::default()
    };
    let mut service = SimService::new(sim, rates, wall.clone()).unwrap();
    let stats = Arc::new(ServiceStats::default());
    let heartbeat = Heartbeat::with_period(
        lcm.clone(),
        SERVICE,
        stats.clone(),
        Arc::new(service.time()),
        Duration::from_millis(100),
    );
    let shutdown = Shutdown::manual();
    let (l, s) = (lcm.clone(), shutdown.clone());
    let thread = std::thread::spawn(move || {
        apprentice_sim::service::run(&l, &mut service, stats, &s).unwrap();
    });
    SimUp {
        shutdown,
        thread,
        _heartbeat: heartbeat,
    }
}

fn stop_sim(up: SimUp) {
    up.shutdown.request();
    up.thread.join().unwrap();
}

/// The executor's loop, once it is serving (its first status received).
fn start_executor(lcm: &Lcm) -> (Shutdown, JoinHandle<()>) {
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10).unwrap();
    let mut ex = Executor::new(Robot::load("dual_arm").unwrap(), ExecConfig::default());
    let shutdown = Shutdown::manual();
    let (l, s) = (lcm.clone(), shutdown.clone());
    let thread = std::thread::spawn(move || {
        apprentice_executor::service::run(&l, &mut ex, &SystemClock, &ServiceStats::default(), &s)
            .unwrap();
    });
    statuses.recv_timeout(Duration::from_secs(10)).unwrap();
    (shutdown, thread)
}

/// JOINT's position in the newest robot state received within `within`.
fn joint_now(states: &apprentice_lcm::TypedSubscription<robot_state_t>, within: Duration) -> f64 {
    let deadline = Instant::now() + within;
    let mut last = None;
    while let Ok(m) = states.recv_timeout(Duration::from_millis(30)) {
        let i = m.msg.joint_name.iter().position(|n| n == JOINT).unwrap();
        last = Some(f64::from(m.msg.joint_position[i]));
        if Instant::now() > deadline {
            break;
        }
    }
    // (drained: the newest one)
    while let Ok(m) = states.recv_timeout(Duration::ZERO) {
        let i = m.msg.joint_name.iter().position(|n| n == JOINT).unwrap();
        last = Some(f64::from(m.msg.joint_position[i]));
    }
    last.expect("no robot state")
}

/// JOINT from `a` to `b` in `secs`.
fn plan(id: &str, a: f64, b: f64, secs: f64) -> plan_t {
    plan_t {
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "dual_arm".into(),
        num_joints: 1,
        joint_names: vec![JOINT.into()],
        num_knots: 2,
        q: vec![vec![a], vec![b]],
        t: vec![0.0, secs],
        ..Default::default()
    }
}

/// The first status of `plan_id` in one of `states`, within `within`.
fn wait_status(
    statuses: &apprentice_lcm::TypedSubscription<exec_status_t>,
    plan_id: &str,
    states: &[i8],
    within: Duration,
) -> Option<exec_status_t> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        if let Ok(m) = statuses.recv_timeout(Duration::from_millis(20)) {
            if m.msg.plan_id == plan_id && states.contains(&m.msg.state) {
                return Some(m.msg);
            }
        }
    }
    None
}

#[test]
fn a_simulator_restarted_mid_plan_aborts_it_and_the_robot_is_held() {
    let lcm = Lcm::new("memq://robot-watch-restart").unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10_000).unwrap();
    let sim = start_sim(&lcm);
    let (ex_stop, ex) = start_executor(&lcm);
    let nominal = joint_now(&states, Duration::from_millis(300));
    let p = plan("long", nominal, nominal - 0.8, 2.0);
    lcm.publish_on(channels::PLAN, &p).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish_on(channels::PLAN_APPROVAL, &approval(&p))
        .unwrap();
    let st = wait_status(
        &statuses,
        "long",
        &[exec_status_t::STATE_EXECUTING],
        Duration::from_secs(2),
    );
    assert!(
        st.is_some(),
        "the plan did not start: {:?}",
        statuses.recv_timeout(Duration::ZERO).map(|m| m.msg)
    );
    // A second into the plan the joint has moved (this is the motion the restart interrupts).
    std::thread::sleep(Duration::from_millis(1000));
    let before = joint_now(&states, Duration::from_millis(50));
    assert!(
        before < nominal - 0.25,
        "joint at {before}, nominal {nominal}"
    );
    // The simulator dies and comes back at its nominal posture (a new heartbeat instance).
    stop_sim(sim);
    let sim = start_sim(&lcm);
    let failed = wait_status(
        &statuses,
        "long",
        &[exec_status_t::STATE_FAILED, exec_status_t::STATE_DONE],
        Duration::from_secs(3),
    )
    .expect("the executor did not end the plan");
    assert_eq!(
        failed.state,
        exec_status_t::STATE_FAILED,
        "{}",
        failed.detail
    );
    assert!(
        failed
            .detail
            .contains("robot state jumped during plan 'long'")
            || failed
                .detail
                .contains("robot driver 'sim' restarted during plan 'long'"),
        "{}",
        failed.detail
    );
    // Nothing more commanded: 1.5 s later (the plan would have gone on 0.6 rad) it is still at
    // nominal (before the fix it slewed towards the setpoint).
    std::thread::sleep(Duration::from_millis(1500));
    let after = joint_now(&states, Duration::from_millis(50));
    assert!(
        (after - nominal).abs() < 0.01,
        "joint at {after}, nominal {nominal}"
    );
    ex_stop.request();
    ex.join().unwrap();
    stop_sim(sim);
}

#[test]
fn spoofed_robot_states_before_an_approval_do_not_start_a_plan() {
    let lcm = Lcm::new("memq://robot-watch-spoof").unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 10_000).unwrap();
    let commands = lcm.subscribe_on(channels::ROBOT_COMMAND, 10_000).unwrap();
    let sim = start_sim(&lcm);
    let (ex_stop, ex) = start_executor(&lcm);
    let m = states.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    std::thread::sleep(Duration::from_millis(200));
    let at = joint_now(&states, Duration::from_millis(50));
    // The attacker's plan starts 0.5 rad away (joint 2 is at 1.875 of its 2.094 limit, so below), where its five states say the joint is.
    let p = plan("spoofed", at - 0.5, at - 0.6, 1.0);
    lcm.publish_on(channels::PLAN, &p).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let i = m.joint_name.iter().position(|n| n == JOINT).unwrap();
    let mut fake = m.clone();
    fake.joint_position[i] = (at - 0.5) as f32;
    // The spoofer publishes at 2 kHz (its states outnumber the simulator's 100 Hz twenty to one,
    // so the newest state the executor has at the approval is almost always a spoofed one) from
    // 100 ms before the approval to 20 ms after it.
    let mut spoofing = |ms: u64| {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(ms) {
            fake.utime = SystemClock.now_utime();
            lcm.publish_on(channels::ROBOT_STATE, &fake).unwrap();
            std::thread::sleep(Duration::from_micros(500));
        }
    };
    spoofing(100);
    lcm.publish_on(channels::PLAN_APPROVAL, &approval(&p))
        .unwrap();
    spoofing(20);
    let refused = wait_status(
        &statuses,
        "spoofed",
        &[
            exec_status_t::STATE_REFUSED,
            exec_status_t::STATE_DONE,
            exec_status_t::STATE_FAILED,
        ],
        Duration::from_secs(3),
    )
    .expect("no end of the spoofed plan");
    assert_eq!(
        refused.state,
        exec_status_t::STATE_REFUSED,
        "{}",
        refused.detail
    );
    // The states alternate between the spoofer's and the simulator's: jumps.
    assert!(
        refused.detail.contains("the robot state jumped"),
        "{}",
        refused.detail
    );
    std::thread::sleep(Duration::from_millis(500));
    let after = joint_now(&states, Duration::from_millis(50));
    assert!(
        (after - at).abs() < 1e-3,
        "the joint moved: {at} -> {after}"
    );
    while let Ok(c) = commands.recv_timeout(Duration::ZERO) {
        assert_ne!(c.msg.plan_id, "spoofed", "commanded: {:?}", c.msg.positions);
    }
    // The same executor runs a plan from where the robot really is.
    let ok = plan("real", at, at - 0.1, 0.5);
    lcm.publish_on(channels::PLAN, &ok).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish_on(channels::PLAN_APPROVAL, &approval(&ok))
        .unwrap();
    let done = wait_status(
        &statuses,
        "real",
        &[
            exec_status_t::STATE_DONE,
            exec_status_t::STATE_FAILED,
            exec_status_t::STATE_REFUSED,
        ],
        Duration::from_secs(4),
    )
    .expect("the real plan did not end");
    assert_eq!(done.state, exec_status_t::STATE_DONE, "{}", done.detail);
    ex_stop.request();
    ex.join().unwrap();
    stop_sim(sim);
}
