//! The simulator service over an in-process bus (memq): commands in, robot state / clock /
//! scene state / images out, on schedule in simulation time; bad commands answered, not fatal.
//! (That perception reads the simulator's images: tests/sim_perception.rs in the workspace tests.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{joint_command_t, request_header_t, sim_reset_t};
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use apprentice_sim::service::{run, Rates, SimService};
use apprentice_sim::{Sim, SimConfig};
use std::sync::Arc;
use std::time::Duration;

fn service(scene: &str, rates: Rates) -> SimService {
    let sim = Sim::new(
        Robot::load("dual_arm").unwrap(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig {
            start_utime: 1_000_000,
            ..SimConfig::default()
        },
    )
    .unwrap();
    SimService::new(sim, rates, Arc::new(ManualClock::new(42))).unwrap()
}

#[test]
fn ticks_follow_the_rates_in_sim_time() {
    let mut s = service(
        "pick_drop",
        Rates {
            rate_hz: 100.0,
            camera_hz: 10.0,
            scene_hz: 5.0,
            speed: 1.0,
        },
    );
    let cmd = joint_command_t {
        utime: 0,
        plan_id: "p1".into(),
        num_joints: 1,
        joint_names: vec!["right_iiwa_joint_1".into()],
        positions: vec![0.5],
        max_velocity: vec![0.0],
        ..Default::default()
    };
    s.handle_joint_command(&cmd).unwrap();
    let (mut states, mut images, mut scenes) = (0, 0, 0);
    let mut last = 0;
    for _ in 0..200 {
        let out = s.tick().unwrap();
        states += 1;
        assert_eq!(
            out.robot_state.utime - last,
            if last == 0 { 1_010_000 } else { 10_000 }
        );
        last = out.robot_state.utime;
        assert_eq!(out.clock.utime, out.robot_state.utime);
        assert_eq!(out.clock.wall_utime, 42);
        images += usize::from(out.camera.is_some());
        scenes += usize::from(out.scene_state.is_some());
    }
    // 2 simulated seconds: 200 states; images and scene states at the first step, then every
    // 100 ms / 200 ms of sim time up to and including t = 3 s.
    assert_eq!((states, images, scenes), (200, 21, 11));
    assert_eq!(last, 3_000_000);
    let rs = s.sim().robot_state();
    let k = rs
        .joint_name
        .iter()
        .position(|n| n == "right_iiwa_joint_1")
        .unwrap();
    assert!(
        (rs.joint_position[k] - 0.5).abs() < 1e-6,
        "commanded joint reached its target"
    );
}

#[test]
fn bus_loop_serves_commands_resets_and_rejects_bad_input() {
    let lcm = Lcm::new("memq://sim-service-test").unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let clocks = lcm.subscribe_on(channels::SIM_CLOCK, 10_000).unwrap();
    let scene_states = lcm.subscribe_on(channels::SIM_SCENE_STATE, 1000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let images = lcm.subscribe_on(channels::CAMERA_IMAGE, 100).unwrap();
    let mut svc = service(
        "extract",
        Rates {
            rate_hz: 100.0,
            camera_hz: 2.0,
            scene_hz: 10.0,
            speed: 4.0,
        },
    );
    let stats = Arc::new(ServiceStats::default());
    let shutdown = Shutdown::manual();
    let (l2, s2, st2) = (lcm.clone(), shutdown.clone(), stats.clone());
    let h = std::thread::spawn(move || {
        run(&l2, &mut svc, st2, &s2).unwrap();
        svc
    });
    // The loop has subscribed once it publishes.
    let first_state = states
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .msg
        .utime;
    // A bad command (unknown joint) gets an error reply echoing the plan id; the loop goes on.
    let bad = joint_command_t {
        utime: 0,
        plan_id: "plan-7".into(),
        num_joints: 1,
        joint_names: vec!["elbow".into()],
        positions: vec![0.1],
        max_velocity: vec![0.0],
        ..Default::default()
    };
    lcm.publish_on(channels::ROBOT_COMMAND, &bad).unwrap();
    let e = errors.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.service.as_str(), e.code),
        ("plan-7", "sim", 7)
    );
    // Nonsense values (issue 19, finding 6: max_velocity = -5 was taken as 5 rad/s): a named
    // MALFORMED reply, nothing applied.
    let negative = joint_command_t {
        utime: 0,
        plan_id: "plan-8".into(),
        num_joints: 1,
        joint_names: vec!["right_iiwa_joint_1".into()],
        positions: vec![0.1],
        max_velocity: vec![-5.0],
        ..Default::default()
    };
    lcm.publish_on(channels::ROBOT_COMMAND, &negative).unwrap();
    let e = errors.recv_timeout(Duration::from_secs(5)).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.code, e.message.as_str()),
        (
            "plan-8",
            apprentice_lcmtypes::apprentice::error_reply_t::CODE_MALFORMED,
            "joint 'right_iiwa_joint_1': max_velocity -5 is negative (a speed cap is >= 0, 0 = the joint's limit)"
        )
    );
    // Undecodable bytes on the command channels (no plan id to answer) are counted as errors
    // and named in the heartbeat detail; not fatal.
    lcm.publish_raw(channels::ROBOT_COMMAND.name(), b"garbage")
        .unwrap();
    lcm.publish_raw(channels::GRIPPER_COMMAND.name(), b"garbage")
        .unwrap();
    let reset = sim_reset_t {
        header: request_header_t {
            utime: 0,
            request_id: "reset-1".into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        randomize: true,
        seed: 5,
        reset_robot: true,
    };
    lcm.publish_on(channels::SIM_RESET, &reset).unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let mut echoed = false;
    while !echoed && std::time::Instant::now() < deadline {
        if let Ok(m) = scene_states.recv_timeout(Duration::from_millis(100)) {
            echoed = m.msg.last_reset_id == "reset-1";
            if echoed {
                assert_eq!(m.msg.task, "extract");
                assert_eq!(m.msg.nchecks, 2);
            }
        }
    }
    assert!(echoed, "reset answered on SIM_SCENE_STATE");
    // Run ~1 s of wall time at 4x: about 400 steps.
    std::thread::sleep(Duration::from_millis(1000));
    let (_, detail) = stats.state();
    shutdown.request();
    let svc = h.join().unwrap();
    let mut n = 1;
    let (mut first, mut last) = (Some(first_state), first_state);
    while let Ok(m) = states.recv_timeout(Duration::ZERO) {
        first.get_or_insert(m.msg.utime);
        last = m.msg.utime;
        n += 1;
    }
    let mut nclock = 0;
    while clocks.recv_timeout(Duration::ZERO).is_ok() {
        nclock += 1;
    }
    assert_eq!(n, nclock);
    assert_eq!(n as i64, svc.sim().step_count());
    // Every state 10 ms of sim time apart; > 4x real time pace within scheduling slack.
    assert_eq!(last - first.unwrap(), (n as i64 - 1) * 10_000);
    assert!((300..=480).contains(&n), "{n} steps in ~1.1 s wall at 4x");
    // Camera at 2 Hz of sim time: about 2 images per simulated second.
    let mut nimg = 0;
    while images.recv_timeout(Duration::from_millis(300)).is_ok() {
        nimg += 1;
    }
    let sim_s = (last - first.unwrap()) as f64 / 1e6;
    assert!(
        nimg >= 1 && nimg as f64 <= sim_s * 2.0 + 1.0,
        "{nimg} images in {sim_s} s"
    );
    // Unknown joint, negative velocity, two undecodable commands.
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 4);
    assert!(
        detail.contains("2 undecodable commands refused"),
        "{detail}"
    );
}

/// Issue 19, finding 6: any bus peer could move the robot. With a session key, a ROBOT_COMMAND
/// without a tag, with a tag under another key, altered after signing, or replayed (its counter
/// not above the last accepted) is refused with a named REFUSED reply and counted in the
/// heartbeat; the robot does not move. Signed commands move it.
#[test]
fn over_the_bus_only_commands_signed_with_the_session_key_move_the_robot() {
    use apprentice_lcmtypes::apprentice::{error_reply_t, gripper_command_t};
    use apprentice_service::command_auth::{CommandKey, Signer, DEFAULT_MAX_AGE_US};
    use apprentice_service::{Clock, SystemClock};
    let lcm = Lcm::new("memq://sim-auth-test").unwrap();
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 10_000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    let key = CommandKey::from_bytes([9; 32]);
    let sim = Sim::new(
        Robot::load("dual_arm").unwrap(),
        apprentice_sim::scene::load("pick_drop").unwrap(),
        SimConfig {
            start_utime: 1_000_000,
            ..SimConfig::default()
        },
    )
    .unwrap();
    let mut svc = SimService::new(
        sim,
        Rates {
            rate_hz: 100.0,
            camera_hz: 0.0,
            scene_hz: 10.0,
            speed: 4.0,
        },
        Arc::new(SystemClock),
    )
    .unwrap()
    .with_command_key(key.clone(), DEFAULT_MAX_AGE_US);
    let stats = Arc::new(ServiceStats::default());
    let shutdown = Shutdown::manual();
    let (l2, s2, st2) = (lcm.clone(), shutdown.clone(), stats.clone());
    let h = std::thread::spawn(move || {
        run(&l2, &mut svc, st2, &s2).unwrap();
        svc
    });
    states.recv_timeout(Duration::from_secs(5)).unwrap();
    let joint = "right_iiwa_joint_1";
    let cmd = |id: &str, q: f64| joint_command_t {
        plan_id: id.into(),
        num_joints: 1,
        joint_names: vec![joint.into()],
        positions: vec![q],
        max_velocity: vec![0.0],
        ..Default::default()
    };
    let position = |wait_s: f64| {
        // the latest state after `wait_s` of wall time
        std::thread::sleep(Duration::from_secs_f64(wait_s));
        let mut last = None;
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            last = Some(m.msg);
        }
        let s = last.unwrap();
        f64::from(s.joint_position[s.joint_name.iter().position(|n| n == joint).unwrap()])
    };
    let refusal = |id: &str| {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while std::time::Instant::now() < deadline {
            if let Ok(m) = errors.recv_timeout(Duration::from_millis(50)) {
                if m.msg.request_id == id {
                    assert_eq!(m.msg.code, error_reply_t::CODE_REFUSED, "{}", m.msg.message);
                    return m.msg.message;
                }
            }
        }
        panic!("no refusal for {id}");
    };
    let mut signer = Signer::new(key);
    let now = || SystemClock.now_utime();
    let q0 = position(0.1);
    // untagged
    lcm.publish_on(channels::ROBOT_COMMAND, &cmd("untagged", q0 + 0.5))
        .unwrap();
    assert!(refusal("untagged").contains("carries no authentication tag"));
    // tagged under another key
    let mut forged = cmd("forged", q0 + 0.5);
    Signer::new(CommandKey::from_bytes([8; 32])).sign(
        channels::ROBOT_COMMAND.name(),
        &mut forged,
        now(),
    );
    lcm.publish_on(channels::ROBOT_COMMAND, &forged).unwrap();
    assert!(refusal("forged").contains("does not verify"));
    // a wrong gripper tag is refused the same way (nothing closes)
    let mut g = gripper_command_t {
        plan_id: "gripper".into(),
        effector: "right".into(),
        close: true,
        ..Default::default()
    };
    g.auth_tag = "ab".repeat(32);
    g.auth_counter = now();
    lcm.publish_on(channels::GRIPPER_COMMAND, &g).unwrap();
    assert!(refusal("gripper").contains("GRIPPER_COMMAND: authentication tag does not verify"));
    assert!(
        (position(0.3) - q0).abs() < 1e-9,
        "moved by a refused command"
    );
    // signed: moves
    let mut a = cmd("a", q0 + 0.2);
    signer.sign(channels::ROBOT_COMMAND.name(), &mut a, now());
    lcm.publish_on(channels::ROBOT_COMMAND, &a).unwrap();
    assert!((position(0.5) - q0 - 0.2).abs() < 1e-6);
    // altered after signing (same tag, another target)
    let mut altered = a.clone();
    altered.positions[0] = 0.6;
    altered.plan_id = "altered".into();
    lcm.publish_on(channels::ROBOT_COMMAND, &altered).unwrap();
    assert!(refusal("altered").contains("does not verify"));
    let mut b = cmd("b", q0);
    signer.sign(channels::ROBOT_COMMAND.name(), &mut b, now());
    lcm.publish_on(channels::ROBOT_COMMAND, &b).unwrap();
    assert!((position(0.5) - q0).abs() < 1e-6);
    // replay of a: refused, the robot stays at b's target
    lcm.publish_on(channels::ROBOT_COMMAND, &a).unwrap();
    let m = refusal("a");
    assert!(m.contains("is not above the last accepted"), "{m}");
    assert!(
        (position(0.3) - q0).abs() < 1e-6,
        "moved by a replayed command"
    );
    std::thread::sleep(Duration::from_millis(100));
    let (_, detail) = stats.state();
    shutdown.request();
    let svc = h.join().unwrap();
    let c = svc.auth_counts().unwrap();
    assert_eq!((c.untagged, c.bad_tag, c.replayed, c.stale), (1, 3, 1, 0));
    assert!(
        detail.contains(
            "5 unauthenticated commands refused (untagged 1, bad_tag 3, replayed 1, stale 0)"
        ),
        "{detail}"
    );
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 5);
}
