//! The executor's rules: approved plans only, every refusal reason, interpolation, pause/resume,
//! stop, arrival and failure; and the same over the bus.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_executor::{ExecConfig, Executor, Refusal};
use apprentice_lcmtypes::apprentice::{exec_control_t, exec_status_t, plan_t};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;

const ARM: [&str; 7] = [
    "iiwa_joint_1",
    "iiwa_joint_2",
    "iiwa_joint_3",
    "iiwa_joint_4",
    "iiwa_joint_5",
    "iiwa_joint_6",
    "iiwa_joint_7",
];

fn robot() -> Robot {
    Robot::load("iiwa14").unwrap()
}

fn state(q: &[f64]) -> robot_state_t {
    state_at(q, 0)
}

fn state_at(q: &[f64], utime: i64) -> robot_state_t {
    robot_state_t {
        utime,
        num_joints: q.len() as i16,
        joint_name: ARM.iter().map(|s| s.to_string()).collect(),
        joint_position: q.iter().map(|&v| v as f32).collect(),
        joint_velocity: vec![0.0; q.len()],
        joint_effort: vec![0.0; q.len()],
        ..Default::default()
    }
}

/// Joint 1 from `a` to `b` over `secs`, other joints at the iiwa14 nominal posture.
fn plan(id: &str, a: f64, b: f64, secs: f64) -> plan_t {
    let nominal = robot().nominal;
    let knot = |j1: f64| {
        let mut q = nominal.clone();
        q[0] = j1;
        q
    };
    plan_t {
        utime: 0,
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "iiwa14".into(),
        num_joints: 7,
        joint_names: ARM.iter().map(|s| s.to_string()).collect(),
        num_knots: 3,
        q: vec![knot(a), knot((a + b) / 2.0), knot(b)],
        t: vec![0.0, secs / 2.0, secs],
        ..Default::default()
    }
}

/// The operator's approval (or reject) of the plan held under `id`, naming its digest.
fn approve(ex: &mut Executor, id: &str, yes: bool, now: i64) -> Result<(), Refusal> {
    let digest = ex.held_digest(id).unwrap_or_default().to_string();
    ex.on_approval(id, &digest, yes, now)
}

fn start_q() -> Vec<f64> {
    robot().nominal
}

fn ready(ex: &mut Executor) {
    ex.on_robot_state(&state(&start_q())).unwrap();
}

/// The arm's measured joints (the iiwa14 has no others).
fn arm(ex: &Executor) -> Vec<f64> {
    ex.measured().unwrap()[..ARM.len()].to_vec()
}

/// The robot reports, at `now`, that it is where it was (a robot standing still).
fn hold_state(ex: &mut Executor, now: i64) {
    let q = arm(ex);
    ex.on_robot_state(&state_at(&q, now)).unwrap();
}

#[test]
fn every_refusal_reason() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    let n0 = start_q()[0];
    assert_eq!(
        approve(&mut ex, "nope", true, 0),
        Err(Refusal::UnknownPlan("nope".into()))
    );
    ex.on_plan(plan("p", n0, n0 + 0.5, 2.0)).unwrap();
    assert_eq!(approve(&mut ex, "p", true, 0), Err(Refusal::NoRobotState));
    ready(&mut ex);

    let mut p = plan("unsolved", n0, n0 + 0.5, 2.0);
    p.status = plan_t::STATUS_INFEASIBLE;
    ex.on_plan(p).unwrap();
    assert!(matches!(
        approve(&mut ex, "unsolved", true, 0),
        Err(Refusal::NotSolved { status: 1, .. })
    ));
    let mut p = plan("other", n0, n0 + 0.5, 2.0);
    p.robot = "sawyer".into();
    ex.on_plan(p).unwrap();
    assert!(matches!(
        approve(&mut ex, "other", true, 0),
        Err(Refusal::WrongRobot { .. })
    ));
    let mut p = plan("joint", n0, n0 + 0.5, 2.0);
    p.joint_names[3] = "elbow".into();
    ex.on_plan(p).unwrap();
    assert!(
        matches!(approve(&mut ex, "joint", true, 0), Err(Refusal::UnknownJoint { ref joint, .. }) if joint == "elbow")
    );
    ex.on_plan(plan("limits", n0, 3.5, 20.0)).unwrap(); // iiwa joint 1 limit is +-2.967 rad
    match approve(&mut ex, "limits", true, 0) {
        Err(Refusal::OutsideLimits {
            joint,
            knot,
            value,
            upper,
            ..
        }) => {
            assert_eq!((joint.as_str(), knot, value), ("iiwa_joint_1", 2, 3.5));
            assert!((upper - 2.967).abs() < 1e-3);
        }
        other => panic!("{other:?}"),
    }
    ex.on_plan(plan("fast", n0, n0 + 2.0, 0.5)).unwrap(); // 4 rad/s > 1.48 rad/s
    assert!(matches!(
        approve(&mut ex, "fast", true, 0),
        Err(Refusal::TooFast {
            knot: 0,
            next: 1,
            ..
        })
    ));
    ex.on_plan(plan("stale", n0 + 0.1, n0 + 0.5, 2.0)).unwrap();
    match approve(&mut ex, "stale", true, 0) {
        Err(Refusal::Stale {
            joint,
            start,
            current,
            ..
        }) => {
            assert_eq!(joint, "iiwa_joint_1");
            assert!((start - current - 0.1).abs() < 1e-6);
        }
        other => panic!("{other:?}"),
    }
    let mut p = plan("times", n0, n0 + 0.5, 2.0);
    p.t[2] = p.t[1];
    ex.on_plan(p).unwrap();
    assert!(matches!(
        approve(&mut ex, "times", true, 0),
        Err(Refusal::Malformed { .. })
    ));
    ex.on_plan(plan("no", n0, n0 + 0.5, 2.0)).unwrap();
    assert!(matches!(
        approve(&mut ex, "no", false, 0),
        Err(Refusal::Rejected { .. })
    ));
    assert!(matches!(
        approve(&mut ex, "no", true, 0),
        Err(Refusal::UnknownPlan(_))
    ));

    ex.on_plan(plan("ok", n0, n0 + 0.5, 2.0)).unwrap();
    ex.on_plan(plan("second", n0, n0 + 0.5, 2.0)).unwrap();
    assert_eq!(approve(&mut ex, "ok", true, 0), Ok(()));
    assert_eq!(
        approve(&mut ex, "second", true, 0),
        Err(Refusal::Busy {
            running: "ok".into()
        })
    );
    ex.on_control(exec_control_t::STOP, 10).unwrap();
    assert!(!ex.is_executing());
    assert_eq!(
        approve(&mut ex, "second", true, 20),
        Err(Refusal::Stopped {
            why: "stopped by operator".into()
        })
    );
    ex.on_control(exec_control_t::CLEAR_STOP, 30).unwrap();
    assert_eq!(approve(&mut ex, "second", true, 40), Ok(()));
    // A refusal shows in the status.
    ex.on_control(exec_control_t::STOP, 50).unwrap();
    let (cmd, st) = ex.tick(60);
    assert!(cmd.is_none());
    assert_eq!(st.state, exec_status_t::STATE_STOPPED);
}

/// Tick at 100 Hz; the robot follows the command exactly with `lag` ticks of delay.
fn follow(
    ex: &mut Executor,
    from: i64,
    until: i64,
    lag: usize,
) -> Vec<(i64, exec_status_t, Option<Vec<f64>>)> {
    let mut out = Vec::new();
    let mut queue: std::collections::VecDeque<Vec<f64>> = Default::default();
    let mut now = from;
    let mut robot = arm(ex);
    while now <= until {
        let (cmd, st) = ex.tick(now);
        if let Some(c) = &cmd {
            // Only the joints the plan moves are commanded; the others hold their setpoints.
            let mut q = queue.back().cloned().unwrap_or_else(|| robot.clone());
            for (n, v) in c.joint_names.iter().zip(&c.positions) {
                let i = ARM.iter().position(|a| a == n).unwrap();
                q[i] = *v;
            }
            queue.push_back(q);
        }
        while queue.len() > lag {
            robot = queue.pop_front().unwrap();
        }
        // The robot reports at every tick (the first one after an approval confirms the start).
        ex.on_robot_state(&state_at(&robot, now)).unwrap();
        let done = matches!(
            st.state,
            exec_status_t::STATE_DONE | exec_status_t::STATE_FAILED
        );
        out.push((now, st, cmd.map(|c| c.positions)));
        if done {
            break;
        }
        now += 10_000;
    }
    out
}

#[test]
fn executes_with_interpolation_and_arrives() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    ex.on_plan(plan("go", n0, n0 + 0.6, 2.0)).unwrap();
    approve(&mut ex, "go", true, 1_000_000).unwrap();
    let trace = follow(&mut ex, 1_000_000, 10_000_000, 1);
    // Half way through the first segment: a quarter of the way.
    let at = |t: i64| trace.iter().find(|(now, _, _)| *now == t).unwrap();
    let q = at(1_500_000).2.as_ref().unwrap();
    assert!((q[0] - (n0 + 0.15)).abs() < 1e-9, "{}", q[0]);
    assert!((at(1_500_000).1.progress - 0.25).abs() < 1e-9);
    let (end, last, _) = trace.last().unwrap();
    assert_eq!(last.state, exec_status_t::STATE_DONE, "{}", last.detail);
    assert!(*end >= 3_000_000 && *end < 3_100_000, "done at {end}");
    assert!(last.max_tracking_error < 0.01);
    assert!(!ex.is_executing());
}

#[test]
fn pause_holds_and_resume_continues() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    ex.on_plan(plan("p", n0, n0 + 0.6, 2.0)).unwrap();
    approve(&mut ex, "p", true, 0).unwrap();
    follow(&mut ex, 0, 500_000, 0);
    ex.on_control(exec_control_t::PAUSE, 500_000).unwrap();
    hold_state(&mut ex, 1_500_000);
    let (c1, s1) = ex.tick(1_500_000);
    assert_eq!(s1.state, exec_status_t::STATE_PAUSED);
    assert!((s1.progress - 0.25).abs() < 1e-9);
    assert!((c1.unwrap().positions[0] - (n0 + 0.15)).abs() < 1e-9);
    assert!(ex.on_control(exec_control_t::PAUSE, 1_600_000).is_err());
    hold_state(&mut ex, 2_000_000);
    ex.on_control(exec_control_t::RESUME, 2_000_000).unwrap();
    let trace = follow(&mut ex, 2_000_000, 10_000_000, 0);
    let (end, last, _) = trace.last().unwrap();
    assert_eq!(last.state, exec_status_t::STATE_DONE);
    // 2 s of plan + 1.5 s paused.
    assert!((3_500_000..3_600_000).contains(end), "{end}");
}

#[test]
fn a_robot_that_does_not_follow_fails_after_the_settle_timeout() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    ex.on_plan(plan("stuck", n0, n0 + 0.3, 1.0)).unwrap();
    approve(&mut ex, "stuck", true, 0).unwrap();
    let mut now = 0;
    let st = loop {
        // the robot reports, standing still
        hold_state(&mut ex, now);
        let (_, st) = ex.tick(now);
        if st.state != exec_status_t::STATE_EXECUTING {
            break st;
        }
        now += 10_000;
        assert!(now < 10_000_000);
    };
    assert_eq!(st.state, exec_status_t::STATE_FAILED);
    assert!((3_000_000..3_100_000).contains(&now), "{now}");
    assert!((st.max_tracking_error - 0.3).abs() < 1e-6);
}

#[test]
fn over_the_bus_approval_commands_and_refusals() {
    use apprentice_lcm::Lcm;
    use apprentice_lcmtypes::apprentice::{error_reply_t, plan_approval_t, request_header_t};
    use apprentice_lcmtypes::channels;
    use apprentice_service::{ServiceStats, Shutdown, SystemClock};
    use std::time::Duration;
    let lcm = Lcm::new("memq://executor-test").unwrap();
    let commands = lcm.subscribe_on(channels::ROBOT_COMMAND, 1000).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let shutdown = Shutdown::manual();
    let server = {
        let (lcm, shutdown) = (lcm.clone(), shutdown.clone());
        std::thread::spawn(move || {
            let mut ex = Executor::new(robot(), ExecConfig::default());
            apprentice_executor::service::run(
                &lcm,
                &mut ex,
                &SystemClock,
                &ServiceStats::default(),
                &shutdown,
            )
        })
    };
    // Serving once its first status is out.
    statuses.recv_timeout(Duration::from_secs(10)).unwrap();
    let n0 = start_q()[0];
    // A robot that reports at 100 Hz and does not move.
    let robot_up = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let reporter = {
        let (lcm, up) = (lcm.clone(), robot_up.clone());
        std::thread::spawn(move || {
            let t0 = std::time::Instant::now();
            while up.load(std::sync::atomic::Ordering::SeqCst) {
                let t = t0.elapsed().as_micros() as i64;
                lcm.publish_on(channels::ROBOT_STATE, &state_at(&start_q(), t))
                    .unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };
    std::thread::sleep(Duration::from_millis(50));
    let previewed = [
        plan("bus-1", n0, n0 + 0.2, 0.3),
        plan("bus-stale", n0 + 0.5, n0 + 0.6, 0.3),
    ];
    for p in &previewed {
        lcm.publish_on(channels::PLAN, p).unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    let approve = |id: &str, req: &str| plan_approval_t {
        header: request_header_t {
            utime: 0,
            request_id: req.into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        plan_id: id.into(),
        plan_digest: previewed
            .iter()
            .find(|p| p.plan_id == id)
            .map(|p| apprentice_service::plan_digest(p).unwrap())
            .unwrap(),
        approve: true,
        operator_name: "test".into(),
    };
    lcm.publish_on(channels::PLAN_APPROVAL, &approve("bus-stale", "a1"))
        .unwrap();
    let e = errors.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.code, e.service.as_str()),
        ("a1", error_reply_t::CODE_REFUSED, "executor")
    );
    assert!(e.message.contains("stale"), "{}", e.message);
    lcm.publish_on(channels::PLAN_APPROVAL, &approve("bus-1", "a2"))
        .unwrap();
    let c = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    // joint 1 is the only one the plan moves, so the only one commanded
    assert_eq!((c.plan_id.as_str(), c.num_joints), ("bus-1", 1));
    assert_eq!(c.joint_names, vec!["iiwa_joint_1".to_string()]);
    let mut saw_request = false;
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    let mut final_state = -1;
    while std::time::Instant::now() < deadline {
        if let Ok(s) = statuses.recv_timeout(Duration::from_millis(50)) {
            saw_request |=
                s.msg.request_id == "a2" && s.msg.state == exec_status_t::STATE_EXECUTING;
            final_state = s.msg.state;
        }
    }
    robot_up.store(false, std::sync::atomic::Ordering::SeqCst);
    reporter.join().unwrap();
    shutdown.request();
    server.join().unwrap().unwrap();
    assert!(saw_request);
    // The arm reports but does not move: FAILED after the settle time.
    assert_eq!(final_state, exec_status_t::STATE_FAILED);
}

/// A legged robot's floating base comes from the state's pose: a plan that starts where the
/// pelvis is is accepted, one that starts where it was before is stale.
#[test]
fn floating_base_is_read_from_the_state_pose() {
    let atlas = Robot::load("atlas").unwrap();
    let m = &atlas.model;
    let fb = m.floating_base().unwrap();
    let joints: Vec<usize> = (0..m.dof_count()).filter(|i| !fb.contains(i)).collect();
    let mut q = atlas.nominal.clone();
    q[fb[0]] = 0.3; // standing 0.3 m ahead
    let mut rs = robot_state_t {
        num_joints: joints.len() as i16,
        joint_name: joints.iter().map(|&i| m.dofs()[i].name.clone()).collect(),
        joint_position: joints.iter().map(|&i| q[i] as f32).collect(),
        joint_velocity: vec![0.0; joints.len()],
        joint_effort: vec![0.0; joints.len()],
        ..Default::default()
    };
    rs.pose.translation.x = 0.3;
    rs.pose.translation.z = q[fb[2]];
    rs.pose.rotation.w = 1.0;
    let mut ex = Executor::new(atlas.clone(), ExecConfig::default());
    ex.on_robot_state(&rs).unwrap();
    let names: Vec<String> = m.dofs().iter().map(|d| d.name.clone()).collect();
    let mk = |id: &str, start: &[f64]| plan_t {
        request_id: format!("req-{id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: id.into(),
        robot: "atlas".into(),
        num_joints: names.len() as i32,
        joint_names: names.clone(),
        num_knots: 2,
        q: vec![start.to_vec(), start.to_vec()],
        t: vec![0.0, 1.0],
        ..Default::default()
    };
    let mut ex2 = Executor::new(atlas.clone(), ExecConfig::default());
    ex2.on_robot_state(&rs).unwrap();
    ex.on_plan(mk("here", &q)).unwrap();
    assert_eq!(approve(&mut ex, "here", true, 0), Ok(()));
    let mut ex = ex2;
    ex.on_plan(mk("origin", &atlas.nominal)).unwrap();
    match approve(&mut ex, "origin", true, 0) {
        Err(Refusal::Stale { .. }) => {}
        other => panic!("expected stale, got {other:?}"),
    }
    rs.pose.translation.y = f64::NAN;
    let e = ex.on_robot_state(&rs).unwrap_err();
    assert!(e.contains("pose[1]") && e.contains("NaN"), "{e}");
}

/// Tick at 100 Hz with a robot that settles `bias` short of the command on joint 1 (a
/// position-biased controller); the first command of the run is returned with the trace's end.
fn follow_biased(ex: &mut Executor, from: i64, bias: f64) -> (f64, f64, exec_status_t, i64) {
    let mut first = None;
    let mut last = f64::NAN;
    let mut now = from;
    // (the state that confirms the start, so that the first tick commands the first knot)
    hold_state(ex, now);
    loop {
        let (cmd, st) = ex.tick(now);
        let mut q = arm(ex);
        if let Some(c) = &cmd {
            q[0] = c.positions[0] - bias;
            first.get_or_insert(c.positions[0]);
            last = c.positions[0];
        }
        ex.on_robot_state(&state_at(&q, now)).unwrap();
        if matches!(
            st.state,
            exec_status_t::STATE_DONE | exec_status_t::STATE_FAILED
        ) {
            return (first.unwrap(), last, st, now);
        }
        now += 10_000;
        assert!(now < from + 10_000_000, "never finished");
    }
}

#[test]
fn plans_are_streamed_relative_to_the_last_command() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    let bias = 0.004;
    // First plan: nothing commanded before, so commanded as planned; it settles 4 mrad short.
    ex.on_plan(plan("a", n0, n0 + 0.3, 1.0)).unwrap();
    approve(&mut ex, "a", true, 0).unwrap();
    let (first, last, st, now) = follow_biased(&mut ex, 0, bias);
    assert_eq!(st.state, exec_status_t::STATE_DONE, "{}", st.detail);
    assert!((first - n0).abs() < 1e-9 && (last - (n0 + 0.3)).abs() < 1e-9);
    // The next plan starts where the robot is (measured, f32 on the wire), but its first command
    // is the last one (no step of the setpoint by the bias) and every knot is shifted by it.
    let measured = f64::from((n0 + 0.3 - bias) as f32);
    ex.on_plan(plan("b", measured, n0 + 0.5, 1.0)).unwrap();
    approve(&mut ex, "b", true, now).unwrap();
    let (first, last, st, now) = follow_biased(&mut ex, now, bias);
    assert_eq!(st.state, exec_status_t::STATE_DONE, "{}", st.detail);
    assert!((first - (n0 + 0.3)).abs() < 1e-6, "first command {first}");
    assert!(
        (last - (n0 + 0.5 + (n0 + 0.3 - measured))).abs() < 1e-6,
        "last command {last}"
    );
    // The robot settles at the plan's end, not the end minus the bias.
    assert!(((last - bias) - (n0 + 0.5)).abs() < 1e-6, "{}", last - bias);
    // Moved behind the executor's back while it was idle (a reset): the last commands are
    // forgotten, so the plan is commanded as planned.
    let mut q = start_q();
    q[0] = n0 + 0.7;
    ex.on_robot_state(&state_at(&q, now + 1_000_000)).unwrap();
    let now = now + 1_000_000;
    ex.on_plan(plan("c", n0 + 0.7, n0 + 0.8, 1.0)).unwrap();
    approve(&mut ex, "c", true, now).unwrap();
    let (first, _, _, _) = follow_biased(&mut ex, now, 0.0);
    assert!((first - (n0 + 0.7)).abs() < 1e-6, "first command {first}");
}

#[test]
fn a_paused_plan_gives_way_to_the_next_approved_one() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    ex.on_plan(plan("long", n0, n0 + 0.6, 2.0)).unwrap();
    ex.on_plan(plan("early", n0, n0 - 0.1, 1.0)).unwrap();
    approve(&mut ex, "long", true, 0).unwrap();
    hold_state(&mut ex, 0);
    // Running: another approval is refused.
    assert_eq!(
        approve(&mut ex, "early", true, 10_000),
        Err(Refusal::Busy {
            running: "long".into()
        })
    );
    // Paused 0.1 s in, where the robot is: a correction from there replaces the paused plan.
    let (cmd, _) = ex.tick(100_000);
    let at = cmd.unwrap().positions[0];
    let mut q = start_q();
    q[0] = at;
    ex.on_robot_state(&state_at(&q, 100_000)).unwrap();
    ex.on_control(exec_control_t::PAUSE, 100_000).unwrap();
    assert_eq!(ex.tick(200_000).1.state, exec_status_t::STATE_PAUSED);
    let at = f64::from(at as f32);
    ex.on_plan(plan("fix", at, at - 0.1, 1.0)).unwrap();
    approve(&mut ex, "fix", true, 300_000).unwrap();
    hold_state(&mut ex, 300_000);
    hold_state(&mut ex, 800_000);
    let (cmd, st) = ex.tick(800_000);
    assert_eq!(
        (st.state, st.plan_id.as_str()),
        (exec_status_t::STATE_EXECUTING, "fix")
    );
    let c = cmd.unwrap().positions[0];
    assert!((c - (at - 0.05)).abs() < 1e-6, "{c} vs {}", at - 0.05);
    // The replaced plan is gone: resuming now resumes nothing paused.
    assert!(ex.on_control(exec_control_t::RESUME, 540_000).is_err());
}

/// Issue 19, finding 1: STOP did not survive an executor crash (the restarted executor came up
/// idle and ran the next approved plan). With the latch the new executor starts stopped, says
/// why, refuses approvals until CLEAR_STOP, and the clear is durable too.
#[test]
fn a_stop_survives_a_restart_until_clear_stop() {
    use apprentice_executor::latch::StopLatch;
    let dir = std::env::temp_dir().join(format!("apprentice-exec-latch-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let n0 = start_q()[0];
    let latch = StopLatch::new(&dir).unwrap();
    let mut ex = Executor::new(robot(), ExecConfig::default()).with_stop_latch(latch.clone());
    assert_eq!(ex.stopped(), None);
    ready(&mut ex);
    ex.on_plan(plan("a", n0, n0 + 0.5, 2.0)).unwrap();
    approve(&mut ex, "a", true, 0).unwrap();
    ex.on_control(exec_control_t::STOP, 1_234_567).unwrap();
    assert!(dir.join("executor-stop.json").exists());
    drop(ex); // the crash: nothing of the process survives but the file

    let mut ex = Executor::new(robot(), ExecConfig::default()).with_stop_latch(latch.clone());
    let why = ex.stopped().unwrap().to_string();
    assert!(
        why.contains("stopped by operator at utime 1234567")
            && why.contains(&dir.join("executor-stop.json").display().to_string()),
        "{why}"
    );
    let (cmd, st) = ex.tick(2_000_000);
    assert!(cmd.is_none());
    assert_eq!(
        (st.state, st.detail.as_str()),
        (exec_status_t::STATE_STOPPED, why.as_str())
    );
    ready(&mut ex);
    ex.on_plan(plan("b", n0, n0 + 0.3, 1.0)).unwrap();
    let r = approve(&mut ex, "b", true, 2_000_000).unwrap_err();
    assert_eq!(r, Refusal::Stopped { why: why.clone() });
    assert!(r.to_string().contains("send CLEAR_STOP first"), "{r}");
    ex.on_control(exec_control_t::CLEAR_STOP, 3_000_000)
        .unwrap();
    assert!(!dir.join("executor-stop.json").exists());
    assert_eq!(approve(&mut ex, "b", true, 3_000_000), Ok(()));
    drop(ex);

    // cleared durably: the next start is not stopped
    let ex = Executor::new(robot(), ExecConfig::default()).with_stop_latch(latch.clone());
    assert_eq!(ex.stopped(), None);
    // a latch file that does not read is not a cleared stop
    std::fs::write(dir.join("executor-stop.json"), b"{\"stopped\": tr").unwrap();
    let ex = Executor::new(robot(), ExecConfig::default()).with_stop_latch(latch);
    let why = ex.stopped().unwrap();
    assert!(
        why.contains("unreadable") && why.contains("not JSON"),
        "{why}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, finding 5: re-publishing PLAN under the previewed id replaced the plan, and the
/// approval (naming only the id) moved a different joint by 0.3 rad. Now the approval names the
/// previewed plan's digest; the republished plan is refused and the previewed one runs.
#[test]
fn an_approval_runs_only_the_previewed_plan_content() {
    use apprentice_executor::PlanRefusal;
    use apprentice_service::plan_digest;
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    let previewed = plan("p", n0, n0 + 0.3, 1.0);
    let digest = plan_digest(&previewed).unwrap();
    ex.on_plan(previewed.clone()).unwrap();
    assert_eq!(ex.held_digest("p"), Some(digest.as_str()));
    // the same plan again (a duplicate datagram) is fine
    ex.on_plan(previewed.clone()).unwrap();
    // the attack: same id, joint 2 moved by 0.3 rad instead
    let mut evil = previewed.clone();
    for k in &mut evil.q {
        k[0] = n0;
    }
    evil.q[1][1] += 0.15;
    evil.q[2][1] += 0.3;
    let evil_digest = plan_digest(&evil).unwrap();
    let r = ex.on_plan(evil.clone()).unwrap_err();
    assert_eq!(
        r,
        PlanRefusal::Republished {
            plan: "p".into(),
            first: digest.clone(),
            new: evil_digest.clone(),
            ran: false
        }
    );
    assert!(
        r.to_string().contains("refused, the first plan is kept"),
        "{r}"
    );
    assert_eq!(ex.held_digest("p"), Some(digest.as_str()));
    // approvals that do not name the previewed content are refused
    assert_eq!(
        ex.on_approval("p", "", true, 0),
        Err(Refusal::NoDigest { plan: "p".into() })
    );
    assert_eq!(
        ex.on_approval("p", &evil_digest, true, 0),
        Err(Refusal::DigestMismatch {
            plan: "p".into(),
            approved: evil_digest.clone(),
            held: digest.clone()
        })
    );
    // the previewed approval runs the previewed plan: joint 1 moves, joint 2 is not commanded
    ex.on_approval("p", &digest.to_uppercase(), true, 0)
        .unwrap();
    hold_state(&mut ex, 0);
    hold_state(&mut ex, 1_000_000);
    let (cmd, _) = ex.tick(1_000_000);
    let cmd = cmd.unwrap();
    assert_eq!(cmd.joint_names, vec!["iiwa_joint_1".to_string()]);
    assert!(
        (cmd.positions[0] - (n0 + 0.3)).abs() < 1e-9,
        "{:?}",
        cmd.positions
    );
    // once approved, the id is used: republishing under it is refused too
    let r = ex.on_plan(evil).unwrap_err();
    assert!(
        matches!(r, PlanRefusal::Republished { ran: true, .. }),
        "{r}"
    );
    assert!(r.to_string().contains("already approved"), "{r}");
    // a reject needs no digest, and uses the id up as well
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    ex.on_plan(plan("q", n0, n0 + 0.1, 1.0)).unwrap();
    assert_eq!(
        ex.on_approval("q", "", false, 0),
        Err(Refusal::Rejected { plan: "q".into() })
    );
    assert!(ex.on_plan(plan("q", n0, n0 + 0.2, 1.0)).is_err());
}

/// Issue 19, finding 10 (executor): 40 unsolicited 32 MB plans raised the executor to 414 MB;
/// only a count (32) bounded the plans held for approval. The default byte budget (64 MiB)
/// keeps two 24 MiB plans of three, the oldest dropped and counted; a held plan still runs.
#[test]
fn unapproved_plans_are_kept_within_a_byte_budget() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let big = |id: &str| {
        let mut p = plan(id, start_q()[0], start_q()[0] + 0.1, 1.0);
        p.report_json = "x".repeat(24 << 20);
        p
    };
    for id in ["big-1", "big-2", "big-3"] {
        ex.on_plan(big(id)).unwrap();
    }
    assert!(ex.held_digest("big-1").is_none(), "oldest dropped");
    assert!(ex.held_digest("big-2").is_some() && ex.held_digest("big-3").is_some());
    assert_eq!(ex.plans_dropped(), (1, 0));
    let held = ex.held_plan_bytes();
    assert!(held > 48 << 20 && held <= 64 << 20, "{held} bytes held");
    // The newest kept plan can still be approved and run.
    approve(&mut ex, "big-3", true, 1).unwrap();
    let (_, st) = ex.tick(2);
    assert_eq!(st.state, exec_status_t::STATE_EXECUTING);
    assert!(ex.held_plan_bytes() < 25 << 20);

    // A configured budget: a plan larger than it alone is refused by name, nothing held.
    let small = plan("small", start_q()[0], start_q()[0] + 0.1, 1.0);
    let size = apprentice_service::plan_digest_and_size(&small).unwrap().1;
    let mut ex = Executor::new(
        robot(),
        ExecConfig {
            max_plan_bytes: 2 * size,
            ..ExecConfig::default()
        },
    );
    let mut huge = small.clone();
    huge.plan_id = "huge".into();
    huge.report_json = "x".repeat(2 * size);
    let huge_size = apprentice_service::plan_digest_and_size(&huge).unwrap().1;
    assert!(huge_size > 2 * size);
    let e = ex.on_plan(huge).unwrap_err();
    assert_eq!(
        e,
        apprentice_executor::PlanRefusal::TooLarge {
            plan: "huge".into(),
            bytes: huge_size,
            budget: 2 * size
        },
        "{e}"
    );
    assert_eq!((ex.held_plan_bytes(), ex.plans_dropped()), (0, (0, 1)));
    // Two small plans fit, a third drops the first.
    for id in ["a", "b", "c"] {
        let mut p = small.clone();
        p.plan_id = id.into();
        ex.on_plan(p).unwrap();
    }
    assert!(ex.held_digest("a").is_none() && ex.held_digest("c").is_some());
    assert_eq!(ex.plans_dropped(), (1, 1));
}

/// The plan budget over the bus: a plan over it alone is answered REFUSED naming the budget, and
/// the heartbeat detail counts the refused and the dropped plans.
#[test]
fn over_the_bus_the_plan_budget_is_counted_in_the_heartbeat() {
    use apprentice_lcm::Lcm;
    use apprentice_lcmtypes::apprentice::error_reply_t;
    use apprentice_lcmtypes::channels;
    use apprentice_service::{ServiceStats, Shutdown, SystemClock};
    use std::sync::Arc;
    use std::time::{Duration, Instant};
    let small = plan("p-0", start_q()[0], start_q()[0] + 0.1, 1.0);
    let size = apprentice_service::plan_digest_and_size(&small).unwrap().1;
    let lcm = Lcm::new("memq://executor-budget-test").unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let serving = lcm.subscribe_on(channels::EXEC_STATUS, 10).unwrap();
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let server = {
        let (lcm, shutdown, stats) = (lcm.clone(), shutdown.clone(), stats.clone());
        std::thread::spawn(move || {
            let mut ex = Executor::new(
                robot(),
                ExecConfig {
                    max_plan_bytes: 2 * size,
                    ..ExecConfig::default()
                },
            );
            apprentice_executor::service::run(&lcm, &mut ex, &SystemClock, &stats, &shutdown)
        })
    };
    // Serving once its first status is out (a fixed sleep lost the plan on a loaded machine).
    serving.recv_timeout(Duration::from_secs(10)).unwrap();
    let mut huge = small.clone();
    huge.plan_id = "p-huge".into();
    huge.request_id = "req-huge".into();
    huge.report_json = "x".repeat(2 * size);
    lcm.publish_on(channels::PLAN, &huge).unwrap();
    let e = errors.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.code),
        ("req-huge", error_reply_t::CODE_REFUSED)
    );
    assert!(
        e.message.contains(&format!(
            "more than the {}-byte budget for plans awaiting approval",
            2 * size
        )),
        "{}",
        e.message
    );
    for id in ["p-1", "p-2", "p-3"] {
        let mut p = small.clone();
        p.plan_id = id.into();
        lcm.publish_on(channels::PLAN, &p).unwrap();
    }
    let want = "plans awaiting approval: 1 dropped unapproved, 1 refused as too large";
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut detail = String::new();
    while Instant::now() < deadline && !detail.contains(want) {
        std::thread::sleep(Duration::from_millis(20));
        detail = stats.state().1;
    }
    shutdown.request();
    server.join().unwrap().unwrap();
    assert!(detail.contains(want), "{detail}");
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 1);
}

/// Issue 19, finding 4: the executor watches the robot. A robot that leaves the setpoint by
/// more than the tracking bound (here pushed back by 0.5 rad mid-plan, slowly enough not to be a
/// jump) aborts the plan FAILED with a named tracking fault, and the moving joint is held where
/// it is measured.
#[test]
fn a_robot_that_leaves_the_setpoint_is_held_where_it_is() {
    use apprentice_executor::Fault;
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    let n0 = start_q()[0];
    // default bound: joint 1's velocity limit (1.4835 rad/s) x 0.25 s
    assert!((ex.tracking_bound(0) - 1.4835298641951802 * 0.25).abs() < 1e-12);
    ex.on_plan(plan("drift", n0, n0 + 0.8, 2.0)).unwrap();
    approve(&mut ex, "drift", true, 0).unwrap();
    hold_state(&mut ex, 0);
    // The robot stays at the start (something holds it) and reports every tick.
    let mut now = 0;
    let (cmd, st) = loop {
        now += 10_000;
        hold_state(&mut ex, now);
        let (cmd, st) = ex.tick(now);
        if st.state != exec_status_t::STATE_EXECUTING {
            break (cmd, st);
        }
        assert!(now < 5_000_000);
    };
    assert_eq!(st.state, exec_status_t::STATE_FAILED, "{}", st.detail);
    // The setpoint moves 0.4 rad/s: the bound 0.3709 is passed at 0.93 s.
    assert!((920_000..=940_000).contains(&now), "{now}");
    match ex.faults().2 {
        Some(Fault::Tracking {
            plan, joint, error, ..
        }) => {
            assert_eq!((plan.as_str(), joint.as_str()), ("drift", "iiwa_joint_1"));
            assert!(*error > 0.3709 && *error < 0.38, "{error}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        st.detail.starts_with("tracking fault in plan 'drift'"),
        "{}",
        st.detail
    );
    // Held: the moving joint commanded once to the measured position, then nothing.
    let hold = cmd.unwrap();
    assert_eq!(hold.joint_names, vec!["iiwa_joint_1".to_string()]);
    assert!((hold.positions[0] - f64::from(n0 as f32)).abs() < 1e-12);
    assert!(ex.tick(now + 10_000).0.is_none());
    assert!(!ex.is_executing());
}

/// Issue 19, finding 4 (the simulator restarted mid-plan, robot back at nominal 0.75 rad from
/// the setpoint; the plan went on to DONE): a state that jumps faster than the velocity limits
/// allow, a state stream that goes silent, a driver whose heartbeat instance changes, each abort
/// the running plan by name; nothing more is commanded.
#[test]
fn a_jumping_silent_or_restarted_robot_aborts_the_plan() {
    use apprentice_executor::Fault;
    let n0 = start_q()[0];
    let running = |id: &str| {
        let mut ex = Executor::new(robot(), ExecConfig::default());
        ready(&mut ex);
        ex.on_driver_heartbeat("sim", "sim-1", 0);
        ex.on_plan(plan(id, n0, n0 + 0.8, 1.0)).unwrap();
        approve(&mut ex, id, true, 0).unwrap();
        let trace = follow(&mut ex, 0, 900_000, 0);
        assert_eq!(
            trace.last().unwrap().1.state,
            exec_status_t::STATE_EXECUTING
        );
        ex
    };
    // back at nominal, 0.72 rad from where it was 10 ms earlier
    let mut ex = running("jump");
    let (t, q) = (910_000, start_q());
    ex.on_robot_state(&state_at(&q, t)).unwrap();
    let (cmd, st) = ex.tick(t);
    assert_eq!(st.state, exec_status_t::STATE_FAILED);
    assert!(
        st.detail.contains("robot state jumped during plan 'jump'")
            && st.detail.contains("'iiwa_joint_1' moved 0.72"),
        "{}",
        st.detail
    );
    assert!(matches!(ex.faults().2, Some(Fault::Jump { .. })));
    // (a jumped state is not trusted: nothing more is commanded)
    assert!(cmd.is_none());
    // time going backwards (a restarted driver's clock), positions unchanged
    let mut ex = running("clock");
    let q = arm(&ex);
    ex.on_robot_state(&state_at(&q, 5_000)).unwrap();
    let st = ex.tick(910_000).1;
    assert!(
        st.detail
            .contains("its time went backwards from utime 900000 to 5000"),
        "{}",
        st.detail
    );
    // silence: no state for more than 0.5 s
    let mut ex = running("silent");
    assert_eq!(ex.tick(1_400_000).1.state, exec_status_t::STATE_EXECUTING);
    let st = ex.tick(1_410_000).1;
    assert_eq!(st.state, exec_status_t::STATE_FAILED);
    assert!(
        st.detail
            .starts_with("robot state stale during plan 'silent': none for 0.510 s"),
        "{}",
        st.detail
    );
    // the driver's heartbeat instance changes; another service's heartbeat is ignored
    let mut ex = running("restart");
    ex.on_driver_heartbeat("planner", "planner-9", 900_000);
    ex.on_driver_heartbeat("sim", "sim-1", 900_000);
    assert!(ex.is_executing());
    ex.on_driver_heartbeat("sim", "sim-2", 905_000);
    let (cmd, st) = ex.tick(910_000);
    assert_eq!(st.state, exec_status_t::STATE_FAILED);
    // (a stale position sent to a restarted driver would move it: nothing is commanded)
    assert!(cmd.is_none());
    assert_eq!(
        ex.faults().2,
        Some(&Fault::DriverRestart {
            plan: "restart".into(),
            service: "sim".into(),
            old: "sim-1".into(),
            new: "sim-2".into()
        })
    );
    assert_eq!(ex.faults().0, 1);
}

/// Issue 19, finding 4 (five spoofed robot states just before an approval let a plan starting
/// 0.5 rad away run): nothing is commanded until a robot state newer than the approval confirms
/// the start, and the states must be consistent (no jump within 30 ms before the approval or the
/// start). Spoofed states just before the approval: refused at once. Spoofed states that pass
/// the approval's check: the real state after it is a jump, refused, nothing commanded. A robot
/// that was reset while idle (a jump, then consistent states) starts normally.
#[test]
fn spoofed_states_before_an_approval_do_not_start_a_plan() {
    let mut ex = Executor::new(robot(), ExecConfig::default());
    let n0 = start_q()[0];
    let real = start_q();
    let mut spoof = start_q();
    spoof[0] = n0 + 0.5;
    for k in 0..10 {
        ex.on_robot_state(&state_at(&real, k * 10_000)).unwrap();
    }
    ex.on_plan(plan("far", n0 + 0.5, n0 + 0.6, 1.0)).unwrap();
    for k in 0..5 {
        ex.on_robot_state(&state_at(&spoof, 95_000 + k * 100))
            .unwrap();
    }
    // the jump to the spoofed states arrived 1 ms before the approval
    match approve(&mut ex, "far", true, 96_000) {
        Err(Refusal::Inconsistent { plan, jump }) => {
            assert_eq!(plan, "far");
            assert!(
                jump.starts_with("'iiwa_joint_1' moved 0.5000 in 0.0050 s"),
                "{jump}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(!ex.is_executing());
    // 40 ms later, the spoofed states consistent among themselves since: the approval's check
    // sees the spoofed start and passes
    ex.on_plan(plan("far2", n0 + 0.5, n0 + 0.6, 1.0)).unwrap();
    ex.on_robot_state(&state_at(&spoof, 135_000)).unwrap();
    approve(&mut ex, "far2", true, 136_000).unwrap();
    let (cmd, st) = ex.tick(136_000);
    assert!(cmd.is_none());
    assert_eq!(
        (st.state, st.detail.as_str()),
        (
            exec_status_t::STATE_EXECUTING,
            "starting: waiting for a robot state newer than the approval"
        )
    );
    // the real robot reports
    ex.on_robot_state(&state_at(&real, 140_000)).unwrap();
    let (cmd, st) = ex.tick(140_000);
    assert!(cmd.is_none());
    assert_eq!(st.state, exec_status_t::STATE_REFUSED);
    assert!(
        st.detail.starts_with(
            "plan 'far2' not started: the robot state jumped ('iiwa_joint_1' moved 0.5000"
        ),
        "{}",
        st.detail
    );
    assert_eq!(ex.faults().1, 1);
    // No state after the approval at all: refused after the state timeout, nothing commanded.
    ex.on_plan(plan("mute", n0, n0 + 0.1, 1.0)).unwrap();
    approve(&mut ex, "mute", true, 200_000).unwrap();
    assert!(ex.tick(700_000).0.is_none());
    let (cmd, st) = ex.tick(710_000);
    assert!(cmd.is_none());
    assert_eq!(
        st.detail,
        "plan 'mute' not started: no robot state newer than the approval within 0.5 s"
    );
    // Reset while idle: one jump, then consistent states for 30 ms; a plan from there runs.
    for t in [800_000, 810_000, 820_000, 830_000] {
        ex.on_robot_state(&state_at(&spoof, t)).unwrap();
    }
    ex.on_plan(plan("after-reset", n0 + 0.5, n0 + 0.6, 1.0))
        .unwrap();
    approve(&mut ex, "after-reset", true, 835_000).unwrap();
    ex.on_robot_state(&state_at(&spoof, 840_000)).unwrap();
    let (cmd, st) = ex.tick(850_000);
    assert_eq!(st.state, exec_status_t::STATE_EXECUTING, "{}", st.detail);
    assert!(cmd.is_some());
}

/// Issue 19, finding 9 (audit beyond demos): a plan with an empty id is refused when it arrives
/// (an approval of "" could otherwise run it), and a legged robot's state whose base rotation is
/// not a unit quaternion within the contract's tolerance (zero, 1e-13, a typo) is refused by
/// name instead of keeping the previous orientation.
#[test]
fn empty_plan_ids_and_meaningless_base_rotations_are_refused() {
    use apprentice_executor::PlanRefusal;
    let mut ex = Executor::new(robot(), ExecConfig::default());
    let n0 = start_q()[0];
    let mut p = plan("", n0, n0 + 0.1, 1.0);
    p.plan_id = " ".into();
    assert_eq!(
        ex.on_plan(p.clone()),
        Err(PlanRefusal::Malformed {
            plan: " ".into(),
            reason: "empty plan id: a plan must be named to be approved".into()
        })
    );
    assert!(ex.held_digest(" ").is_none());
    let atlas = Robot::load("atlas").unwrap();
    let m = &atlas.model;
    let fb = m.floating_base().unwrap();
    let joints: Vec<usize> = (0..m.dof_count()).filter(|i| !fb.contains(i)).collect();
    let mut rs = robot_state_t {
        num_joints: joints.len() as i16,
        joint_name: joints.iter().map(|&i| m.dofs()[i].name.clone()).collect(),
        joint_position: joints.iter().map(|&i| atlas.nominal[i] as f32).collect(),
        joint_velocity: vec![0.0; joints.len()],
        joint_effort: vec![0.0; joints.len()],
        ..Default::default()
    };
    rs.pose.translation.z = atlas.nominal[fb[2]];
    let mut ex = Executor::new(atlas.clone(), ExecConfig::default());
    for (w, x) in [(0.0, 0.0), (1e-13, 0.0), (0.9, 0.0), (0.7072, 0.7)] {
        rs.pose.rotation.w = w;
        rs.pose.rotation.x = x;
        let e = ex.on_robot_state(&rs).unwrap_err();
        assert!(
            e.starts_with("robot state: the base rotation (w, x, y, z) = (")
                && e.contains("is not a unit quaternion (norm")
                && e.contains("tolerance 0.001"),
            "{e}"
        );
    }
    assert!(ex.measured().is_none(), "a refused state was taken");
    // within the tolerance: taken (normalised)
    rs.pose.rotation.w = 0.7072;
    rs.pose.rotation.x = 0.7072;
    ex.on_robot_state(&rs).unwrap();
    assert!((ex.measured().unwrap()[fb[3]] - std::f64::consts::FRAC_PI_2).abs() < 1e-3);
    // a fixed-base robot's state pose is not its base: not checked (a driver may leave it zero)
    let mut ex = Executor::new(robot(), ExecConfig::default());
    let mut s = state(&start_q());
    s.pose.rotation.w = 0.0;
    ex.on_robot_state(&s).unwrap();
}

#[test]
fn gripper_requests_are_refused_while_stopped_or_paused_and_counted() {
    use apprentice_executor::GripperRefusal;
    use apprentice_lcmtypes::apprentice::{gripper_request_t, request_header_t};
    let req = |id: &str, effector: &str, close: bool| gripper_request_t {
        header: request_header_t {
            request_id: id.into(),
            ..Default::default()
        },
        plan_id: "p".into(),
        effector: effector.into(),
        close,
    };
    let mut ex = Executor::new(robot(), ExecConfig::default());
    ready(&mut ex);
    // Idle: forwarded as the command the driver obeys (unsigned here; the service signs it).
    let c = ex
        .on_gripper_request(&req("g1", "flange", true), 5)
        .unwrap();
    assert_eq!(
        (c.utime, c.plan_id.as_str(), c.effector.as_str(), c.close),
        (5, "p", "flange", true)
    );
    assert!(c.auth_tag.is_empty());
    // Unknown effector: named, with the known ones.
    let e = ex
        .on_gripper_request(&req("g2", "left", true), 6)
        .unwrap_err();
    assert_eq!(e.kind(), "unknown_effector");
    assert_eq!(
        e.to_string(),
        "gripper request 'g2': end effector 'left' unknown to robot 'iiwa14' (known: flange)"
    );
    // Stopped: refused, naming the stop; CLEAR_STOP lets it through again.
    ex.on_control(exec_control_t::STOP, 10).unwrap();
    let e = ex
        .on_gripper_request(&req("g3", "flange", false), 11)
        .unwrap_err();
    assert!(matches!(e, GripperRefusal::Stopped { .. }));
    assert_eq!(
        e.to_string(),
        "gripper request 'g3' (flange open) refused: executor is stopped (stopped by operator): send CLEAR_STOP first"
    );
    ex.on_control(exec_control_t::CLEAR_STOP, 12).unwrap();
    assert!(ex
        .on_gripper_request(&req("g4", "flange", false), 13)
        .is_ok());
    // Paused: refused, naming the plan; RESUME lets it through.
    let n0 = start_q()[0];
    ex.on_plan(plan("p", n0, n0 + 0.6, 2.0)).unwrap();
    approve(&mut ex, "p", true, 0).unwrap();
    follow(&mut ex, 0, 500_000, 0);
    ex.on_control(exec_control_t::PAUSE, 500_000).unwrap();
    let e = ex
        .on_gripper_request(&req("g5", "flange", true), 600_000)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "gripper request 'g5' (flange close) refused: plan 'p' is paused: RESUME or STOP it first"
    );
    ex.on_control(exec_control_t::RESUME, 700_000).unwrap();
    assert!(ex
        .on_gripper_request(&req("g6", "flange", true), 700_001)
        .is_ok());
    let (forwarded, refused, last) = ex.gripper_counts();
    assert_eq!((forwarded, refused), (3, 3));
    assert_eq!(last.map(|r| r.kind()), Some("paused"));
}

#[test]
fn a_latched_stop_refuses_gripper_requests_after_a_restart() {
    use apprentice_executor::latch::StopLatch;
    use apprentice_lcmtypes::apprentice::gripper_request_t;
    let dir = std::env::temp_dir().join(format!("exec-grip-latch-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut ex = Executor::new(robot(), ExecConfig::default())
        .with_stop_latch(StopLatch::new(&dir).unwrap());
    ex.on_control(exec_control_t::STOP, 42).unwrap();
    drop(ex);
    // (a restarted executor: the latch says stopped)
    let mut ex = Executor::new(robot(), ExecConfig::default())
        .with_stop_latch(StopLatch::new(&dir).unwrap());
    let r = gripper_request_t {
        effector: "flange".into(),
        close: true,
        ..Default::default()
    };
    let e = ex.on_gripper_request(&r, 50).unwrap_err();
    assert!(
        e.to_string()
            .contains("refused: executor is stopped (stopped by operator at utime 42, latched in"),
        "{e}"
    );
    ex.on_control(exec_control_t::CLEAR_STOP, 60).unwrap();
    assert!(ex.on_gripper_request(&r, 61).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}
