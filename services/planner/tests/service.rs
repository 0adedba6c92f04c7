#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The planner service over memq://: a request gets a plan with its id echoed; malformed and
//! unknown-robot requests get error replies; the service survives them.

use std::sync::Arc;
use std::time::Duration;

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{error_reply_t, plan_request_t, plan_t, request_header_t};
use apprentice_lcmtypes::channels;
use apprentice_planner::service::{run, PlannerService};
use apprentice_robot::Robot;
use apprentice_service::{ManualClock, ServiceStats, Shutdown};

mod support;

fn request(id: &str, robot: &str, json: String) -> plan_request_t {
    plan_request_t {
        header: request_header_t {
            utime: 1,
            request_id: id.into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        robot: robot.into(),
        request_json: json,
    }
}

/// The planner service with `workers` on its own thread, answering on `lcm`; stop it with the
/// returned shutdown, then join.
fn serve(
    lcm: &Lcm,
    svc: PlannerService,
    workers: usize,
) -> (Arc<ServiceStats>, Shutdown, std::thread::JoinHandle<()>) {
    let stats = Arc::new(ServiceStats::default());
    let shutdown = Shutdown::manual();
    let th = {
        let (lcm, stats, shutdown, svc) =
            (lcm.clone(), stats.clone(), shutdown.clone(), Arc::new(svc));
        std::thread::spawn(move || run(&lcm, svc, stats, &shutdown, workers).unwrap())
    };
    std::thread::sleep(Duration::from_millis(50));
    (stats, shutdown, th)
}

#[test]
fn plans_and_error_replies_over_memq() {
    let lcm = Lcm::new("memq://").unwrap();
    let robot = Arc::new(Robot::load("iiwa14").unwrap());
    let plans = lcm.subscribe_on(channels::PLAN, 10).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let svc = PlannerService::new(robot.clone(), Arc::new(ManualClock::new(42)), 5.0);
    let (stats, shutdown, th) = serve(&lcm, svc, 2);
    let req = support::request("pose_targets", 1);
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &request("bad-1", "iiwa14", "{not json".into()),
    )
    .unwrap();
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &request("robot-1", "atlas", "{}".into()),
    )
    .unwrap();
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &request("ok-1", "iiwa14", serde_json::to_string(&req).unwrap()),
    )
    .unwrap();
    let p: plan_t = plans.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    assert_eq!(p.request_id, "ok-1");
    assert_eq!(p.status, plan_t::STATUS_SOLVED);
    assert_eq!((p.num_knots, p.num_joints), (2, 7));
    assert_eq!(p.q.len(), 2);
    assert_eq!(p.q[0], req.start);
    assert_eq!(p.utime, 42);
    assert!(p.max_position_m <= 1e-6);
    let report: serde_json::Value = serde_json::from_str(&p.report_json).unwrap();
    assert_eq!(report["status"]["kind"], "solved");
    let mut got = Vec::new();
    for _ in 0..2 {
        let e = errors.recv_timeout(Duration::from_secs(5)).unwrap().msg;
        got.push((e.request_id, e.code));
    }
    got.sort();
    assert_eq!(
        got,
        vec![
            ("bad-1".to_string(), error_reply_t::CODE_MALFORMED),
            ("robot-1".to_string(), error_reply_t::CODE_UNKNOWN_ROBOT)
        ]
    );
    // Undecodable bytes on the request channel are counted, and the service still answers.
    lcm.publish_raw(channels::PLAN_REQUEST.name(), b"garbage")
        .unwrap();
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &request("ok-2", "", serde_json::to_string(&req).unwrap()),
    )
    .unwrap();
    let p = plans.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    assert_eq!(p.request_id, "ok-2");
    shutdown.request();
    th.join().unwrap();
    assert_eq!(
        stats
            .messages_out
            .load(std::sync::atomic::Ordering::Relaxed),
        4
    );
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 3);
}

/// A request that keeps one worker busy for its whole time budget (1 s): two axis locks 90°
/// apart (infeasible: every start runs every penalty raise, and there are more starts than the
/// budget allows, so how long it takes does not depend on the solver's speed; an out-of-reach
/// target would not do, the reach bound answers it before any start).
fn blocker() -> String {
    use apprentice_contract::constraints::{AxisLock, AxisRelation, Constraint};
    let lock = |axis: [f64; 3]| {
        Constraint::AxisLock(AxisLock {
            effector_axis: [1.0, 0.0, 0.0],
            frame_axis: axis,
            relation: AxisRelation::Parallel,
            tolerance_rad: 0.01,
        })
    };
    let mut req = support::request("pose_targets", 9);
    req.effectors[0].constraints = vec![lock([0.0, 0.0, -1.0]), lock([1.0, 0.0, 0.0])];
    req.options.max_starts = 1_000_000;
    req.options.time_budget_s = 1.0;
    serde_json::to_string(&req).unwrap()
}

fn with_timeout(mut r: plan_request_t, timeout_us: i64) -> plan_request_t {
    r.header.timeout_us = timeout_us;
    r
}

/// Issue 19, finding 8: after heavy requests a trivial one with a 1 s timeout was answered after
/// 20 s, and most answers came after their requester's deadline. Now, with one worker busy: a
/// request whose deadline passes in the queue is answered with an EXPIRED error (code TIMEOUT)
/// and not planned, queued requests are served earliest deadline first, and the queue is bounded.
#[test]
fn expired_requests_are_answered_expired_and_the_queue_serves_deadlines_first() {
    let lcm = Lcm::new("memq://planner-deadlines").unwrap();
    let robot = Arc::new(Robot::load("iiwa14").unwrap());
    let plans = lcm.subscribe_on(channels::PLAN, 100).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100).unwrap();
    let svc = PlannerService::new(robot.clone(), Arc::new(ManualClock::new(42)), 5.0)
        .with_queue_capacity(2);
    let (_stats, shutdown, th) = serve(&lcm, svc, 1);
    let easy = serde_json::to_string(&support::request("pose_targets", 1)).unwrap();
    let send = |r: plan_request_t| lcm.publish_on(channels::PLAN_REQUEST, &r).unwrap();
    let collect = |n: usize| {
        let mut answered = Vec::new();
        let mut errs = std::collections::BTreeMap::new();
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        while answered.len() + errs.len() < n && std::time::Instant::now() < deadline {
            while let Ok(e) = errors.recv_timeout(Duration::ZERO) {
                errs.insert(e.msg.request_id.clone(), e.msg);
            }
            if let Ok(p) = plans.recv_timeout(Duration::from_millis(20)) {
                answered.push(p.msg.request_id.clone());
            }
        }
        (answered, errs)
    };
    // The worker takes the blocker; behind it two with deadlines (the later one sent first),
    // then two more than the queue holds.
    send(request("block", "iiwa14", blocker()));
    std::thread::sleep(Duration::from_millis(50));
    send(with_timeout(
        request("late", "iiwa14", easy.clone()),
        60_000_000,
    ));
    send(with_timeout(
        request("soon", "iiwa14", easy.clone()),
        30_000_000,
    ));
    send(with_timeout(
        request("over-1", "iiwa14", easy.clone()),
        60_000_000,
    ));
    send(with_timeout(
        request("over-2", "iiwa14", easy.clone()),
        60_000_000,
    ));
    let (answered, errs) = collect(5);
    // planned, in this order: the blocker, then the earlier deadline
    assert_eq!(answered, vec!["block", "soon", "late"], "errors {errs:?}");
    for id in ["over-1", "over-2"] {
        let e = &errs[id];
        assert_eq!(e.code, error_reply_t::CODE_BUSY, "{id}");
        assert!(
            e.message.contains("queue is full (2 waiting)"),
            "{}",
            e.message
        );
    }
    assert_eq!(errs.len(), 2, "{errs:?}");
    // A request whose deadline passes while it waits is answered EXPIRED, not planned.
    send(request("block-2", "iiwa14", blocker()));
    std::thread::sleep(Duration::from_millis(50));
    send(with_timeout(
        request("expires", "iiwa14", easy.clone()),
        1_000,
    ));
    let (answered, errs) = collect(2);
    shutdown.request();
    th.join().unwrap();
    assert_eq!(answered, vec!["block-2"], "errors {errs:?}");
    let e = &errs["expires"];
    assert_eq!(e.code, error_reply_t::CODE_TIMEOUT);
    assert!(e.message.starts_with("EXPIRED"), "{}", e.message);
    assert!(e.message.contains("not planned"), "{}", e.message);
}

/// Issue 19, finding 9 (the planner's LCM input): a zero or 1e-13 quaternion as a goal, a
/// constraint or a goal frame was taken as the identity and SOLVED. Over the bus now, each such
/// plan_request_t is answered MALFORMED with the norm and the tolerance named, nothing planned,
/// and the service answers the next good request.
#[test]
fn meaningless_quaternions_in_lcm_plan_requests_are_malformed_by_name() {
    let lcm = Lcm::new("memq://planner-quaternions").unwrap();
    let robot = Arc::new(Robot::load("iiwa14").unwrap());
    let plans = lcm.subscribe_on(channels::PLAN, 10).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let svc = PlannerService::new(robot, Arc::new(ManualClock::new(42)), 5.0);
    let (_stats, shutdown, th) = serve(&lcm, svc, 1);
    let good: serde_json::Value =
        serde_json::to_value(support::request("pose_targets", 1)).unwrap();
    let zero = serde_json::json!({"w": 0.0, "x": 0.0, "y": 0.0, "z": 0.0});
    let tiny = serde_json::json!({"w": 1e-13, "x": 0.0, "y": 0.0, "z": 0.0});
    let fixed_goal = |q: &serde_json::Value| serde_json::json!({"kind": "fixed", "pose": {"position": [0.0, 0.0, 0.0], "orientation": q}});
    let cases: [(&str, &[&str], serde_json::Value, &str); 4] = [
        (
            "zero-target",
            &["effectors", "0", "constraints", "0", "pose", "orientation"],
            zero.clone(),
            "has norm 0.000000",
        ),
        (
            "tiny-target",
            &["effectors", "0", "constraints", "0", "pose", "orientation"],
            tiny,
            "has norm 0.000000",
        ),
        (
            "zero-nominal",
            &["effectors", "0", "nominal_world", "orientation"],
            zero.clone(),
            "has norm 0.000000",
        ),
        (
            "zero-goal-frame",
            &["effectors", "0", "goal", "frame"],
            fixed_goal(&zero),
            "has norm 0.000000",
        ),
    ];
    for (id, path, value, says) in &cases {
        let mut req = good.clone();
        let (last, parents) = path.split_last().unwrap();
        let mut at = &mut req;
        for p in parents {
            at = match p.parse::<usize>() {
                Ok(i) => &mut at[i],
                Err(_) => &mut at[*p],
            };
        }
        at[*last] = value.clone();
        lcm.publish_on(
            channels::PLAN_REQUEST,
            &request(id, "iiwa14", req.to_string()),
        )
        .unwrap();
        let e = errors.recv_timeout(Duration::from_secs(20)).unwrap().msg;
        assert_eq!(
            (e.request_id.as_str(), e.code),
            (*id, error_reply_t::CODE_MALFORMED)
        );
        assert!(e.message.contains(says), "{id}: {}", e.message);
        assert!(
            e.message
                .contains("an orientation must be a unit quaternion (norm 1 within 0.001)"),
            "{id}: {}",
            e.message
        );
    }
    lcm.publish_on(
        channels::PLAN_REQUEST,
        &request("ok-after", "iiwa14", good.to_string()),
    )
    .unwrap();
    let p = plans.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    assert_eq!(
        (p.request_id.as_str(), p.status),
        ("ok-after", plan_t::STATUS_SOLVED)
    );
    assert!(
        plans.recv_timeout(Duration::from_millis(200)).is_err(),
        "no plan for a malformed request"
    );
    shutdown.request();
    th.join().unwrap();
}
