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
