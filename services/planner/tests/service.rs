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

#[test]
fn plans_and_error_replies_over_memq() {
    let lcm = Lcm::new("memq://").unwrap();
    let robot = Arc::new(Robot::load("iiwa14").unwrap());
    let svc = Arc::new(PlannerService::new(
        robot.clone(),
        Arc::new(ManualClock::new(42)),
        5.0,
    ));
    let stats = Arc::new(ServiceStats::default());
    let shutdown = Shutdown::manual();
    let plans = lcm.subscribe_on(channels::PLAN, 10).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let th = {
        let (lcm, stats, shutdown) = (lcm.clone(), stats.clone(), shutdown.clone());
        std::thread::spawn(move || run(&lcm, svc, stats, &shutdown, 2).unwrap())
    };
    std::thread::sleep(Duration::from_millis(50));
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
