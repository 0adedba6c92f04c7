//! Teach mode and the KB actions through the bridge on an in-process bus (memq): keyframes from
//! the robot state and perceived objects, the demo on KB_DEMO, teach moves on PLAN_REQUEST, the
//! KB requests and TASK_START as the bus carries them; the gripper requests through the real
//! executor (forwarded, or refused while stopped).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use apprentice_console::bridge::{Action, ActionError, Bridge, NudgeFrame};
use apprentice_console::teach::{DemoSpec, ObjectInfo, TeachError};
use apprentice_contract::{DemoLabel, Demonstration, Gripper, PlanRequest};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{kb_query_t, object_pose_t, object_poses_t};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod common;

fn bridge(bus: &str, teach: bool) -> (Lcm, Arc<Bridge>, Shutdown) {
    let lcm = Lcm::new(&format!("memq://{bus}")).unwrap();
    let shutdown = Shutdown::manual();
    let b = Bridge::with_teacher(
        lcm.clone(),
        Arc::new(ManualClock::new(1_000_000)),
        Arc::new(ServiceStats::default()),
        "tester",
        json!({"name": "dual_arm"}),
        teach.then(|| Robot::load("dual_arm").unwrap()),
    );
    b.start(&shutdown).unwrap();
    (lcm, b, shutdown)
}

fn state(robot: &Robot) -> robot_state_t {
    common::robot_state(robot, [1.0, 0.0, 0.0, 0.0])
}

fn objects() -> object_poses_t {
    let o = |name: &str, p: [f64; 3]| object_pose_t {
        name: name.into(),
        position: p.to_vec(),
        orientation: vec![1.0, 0.0, 0.0, 0.0],
        camera_position: vec![0.0; 3],
        camera_orientation: vec![1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    object_poses_t {
        utime: 1,
        frame: "base".into(),
        nobjects: 2,
        objects: vec![
            o("cylinder", [0.62, -0.15, 0.86]),
            o("container", [0.6, 0.25, 0.8]),
        ],
        ..Default::default()
    }
}

/// The TEACH envelope the bridge keeps for late pages.
fn teach_snapshot(b: &Bridge) -> Value {
    b.snapshot()
        .iter()
        .filter_map(|t| serde_json::from_str::<Value>(t).ok())
        .find(|v| v["channel"] == "TEACH")
        .expect("no TEACH in the snapshot")
}

/// Act until the teach thread has seen the state and objects published (it polls the bus).
fn act_when_ready(b: &Bridge, a: &Action) -> String {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match b.act(a) {
            Ok(id) => return id,
            Err(ActionError::Teach(TeachError::NoRobotState | TeachError::NoObjects))
                if Instant::now() < deadline =>
            {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => panic!("{a:?}: {e}"),
        }
    }
}

#[test]
fn keyframes_from_the_live_state_go_to_the_kb_as_one_demonstration() {
    let (lcm, b, _sd) = bridge("console-teach-demo", true);
    let demos = lcm.subscribe_on(channels::KB_DEMO, 10).unwrap();
    let robot = Robot::load("dual_arm").unwrap();
    assert_eq!(teach_snapshot(&b)["msg"]["keyframes"], json!([]));
    assert_eq!(
        teach_snapshot(&b)["msg"]["roles"],
        json!({"left": "left_gripper_tcp", "right": "right_gripper_tcp"})
    );
    // nothing heard yet: refused, by name
    assert_eq!(
        b.act(&Action::TeachMark {
            grippers: BTreeMap::new()
        }),
        Err(ActionError::Teach(TeachError::NoRobotState))
    );
    lcm.publish_on(channels::ROBOT_STATE, &state(&robot))
        .unwrap();
    lcm.publish_on(channels::OBJECT_POSES, &objects()).unwrap();
    act_when_ready(
        &b,
        &Action::TeachMark {
            grippers: BTreeMap::from([("right".into(), "open".into())]),
        },
    );
    b.act(&Action::TeachMark {
        grippers: BTreeMap::from([("right".into(), "closed".into())]),
    })
    .unwrap();
    let t = teach_snapshot(&b);
    assert_eq!(t["msg"]["keyframes"].as_array().unwrap().len(), 2);
    assert_eq!(
        t["msg"]["keyframes"][1]["effectors"]["right"]["gripper"],
        "closed"
    );
    let spec = DemoSpec {
        id: "cylinder__side-grasp__page".into(),
        label: Some(DemoLabel {
            object_type: "cylinder".into(),
            mode: "side-grasp".into(),
            object: "cylinder".into(),
            roles: vec!["right".into()],
        }),
        task: None,
        roles: None,
        objects: BTreeMap::from([(
            "cylinder".into(),
            ObjectInfo {
                object_type: "cylinder".into(),
                symmetry_axis: Some([0.0, 0.0, 1.0]),
            },
        )]),
    };
    let id = b.act(&Action::TeachSend { demo: spec }).unwrap();
    let m = demos.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(m.header.request_id, id);
    assert_eq!(m.header.sender, "console");
    let d = Demonstration::from_json(&m.demo_json).unwrap();
    assert_eq!(d.id, "cylinder__side-grasp__page");
    assert_eq!(d.keyframes.len(), 2);
    assert_eq!(d.keyframes[1].effectors["right"].gripper, Gripper::Closed);
    assert_eq!(d.keyframes[0].objects["container"].object_type, "container");
    assert_eq!(
        d.keyframes[0].objects["cylinder"].symmetry_axis,
        Some([0.0, 0.0, 1.0])
    );
    // the keyframes stay until the page clears them (after the KB's answer)
    b.act(&Action::TeachUndo).unwrap();
    assert_eq!(
        teach_snapshot(&b)["msg"]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    b.act(&Action::TeachClear).unwrap();
    assert_eq!(teach_snapshot(&b)["msg"]["keyframes"], json!([]));
    let empty = DemoSpec {
        id: "x".into(),
        label: None,
        task: Some("t".into()),
        roles: None,
        objects: BTreeMap::new(),
    };
    assert_eq!(
        b.act(&Action::TeachSend { demo: empty }),
        Err(ActionError::Teach(TeachError::NoKeyframes))
    );
    assert!(demos.recv_timeout(Duration::from_millis(200)).is_err());
}

#[test]
fn a_teach_move_is_a_plan_request_and_the_kb_requests_and_task_start_go_on_the_bus() {
    let (lcm, b, _sd) = bridge("console-teach-requests", true);
    let requests = lcm.subscribe_on(channels::PLAN_REQUEST, 10).unwrap();
    let queries = lcm.subscribe_on(channels::KB_QUERY, 10).unwrap();
    let learns = lcm.subscribe_on(channels::KB_LEARN_ENTRY, 10).unwrap();
    let tasks = lcm.subscribe_on(channels::KB_TASK_LEARN, 10).unwrap();
    let starts = lcm.subscribe_on(channels::TASK_START, 10).unwrap();
    let robot = Robot::load("dual_arm").unwrap();
    lcm.publish_on(channels::ROBOT_STATE, &state(&robot))
        .unwrap();
    let mv = Action::TeachMove {
        effector: "right".into(),
        displacement: [0.0, 0.0, 0.05],
        rotation: [0.0; 3],
        frame: NudgeFrame::Base,
        shared: false,
    };
    let id = act_when_ready(&b, &mv);
    let r = requests.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (r.header.request_id.as_str(), r.robot.as_str()),
        (id.as_str(), "dual_arm")
    );
    let req: PlanRequest = serde_json::from_str(&r.request_json).unwrap();
    assert_eq!(req.task, "teach");
    assert_eq!(req.effectors[0].ee_frame, "right_gripper_tcp");
    assert_eq!(req.start.len(), robot.nominal.len());
    let too_far = Action::TeachMove {
        effector: "right".into(),
        displacement: [0.0, 0.0, 0.5],
        rotation: [0.0; 3],
        frame: NudgeFrame::Base,
        shared: false,
    };
    assert!(matches!(
        b.act(&too_far),
        Err(ActionError::Teach(TeachError::BadMove(_)))
    ));
    assert!(requests.recv_timeout(Duration::from_millis(200)).is_err());

    b.act(&Action::KbQuery {
        kind: "task".into(),
        filter: String::new(),
    })
    .unwrap();
    let q = queries.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!((q.kind, q.filter.as_str()), (kb_query_t::KIND_TASK, ""));
    assert!(matches!(
        b.act(&Action::KbQuery {
            kind: "tasks".into(),
            filter: String::new()
        }),
        Err(ActionError::BadKbRequest(m)) if m.contains("tasks")
    ));
    b.act(&Action::KbLearnEntry {
        object_type: "cylinder".into(),
        mode: "side-grasp".into(),
        seed: 3,
    })
    .unwrap();
    let l = learns.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (l.object_type.as_str(), l.mode.as_str(), l.seed),
        ("cylinder", "side-grasp", 3)
    );
    b.act(&Action::KbLearnTask {
        demo_id: "pick-drop__000".into(),
        task_name: "pick-page".into(),
    })
    .unwrap();
    let t = tasks.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (t.demo_id.as_str(), t.task_name.as_str()),
        ("pick-drop__000", "pick-page")
    );
    let id = b
        .act(&Action::StartTask {
            name: "pick-page".into(),
        })
        .unwrap();
    let s = starts.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (s.task_name.as_str(), s.header.request_id.as_str()),
        ("pick-page", id.as_str())
    );
    assert_eq!(
        b.act(&Action::StartTask { name: " ".into() }),
        Err(ActionError::NoTaskName)
    );
    // the page's JSON form of the actions
    let a: Action =
        serde_json::from_value(json!({"action": "teach_mark", "grippers": {"right": "closed"}}))
            .unwrap();
    assert!(matches!(a, Action::TeachMark { .. }));
    let a: Action = serde_json::from_value(json!({"action": "start_task", "name": "x"})).unwrap();
    assert_eq!(a, Action::StartTask { name: "x".into() });
}

#[test]
fn a_console_without_the_robot_model_refuses_teach_actions() {
    let (_lcm, b, _sd) = bridge("console-teach-none", false);
    assert_eq!(b.act(&Action::TeachUndo), Err(ActionError::NoTeacher));
    assert_eq!(
        b.act(&Action::TeachMark {
            grippers: BTreeMap::new()
        }),
        Err(ActionError::NoTeacher)
    );
}

/// The Open / Close buttons and a keyframe's gripper state: GRIPPER_REQUEST to the executor (the
/// real one, in process on the same bus), byte for byte the request the console names; the
/// executor forwards it as GRIPPER_COMMAND and the console then knows the hand's state. While
/// stopped the executor refuses it by name (ERROR_REPLY with the request id, code REFUSED), a
/// keyframe is still recorded and the state stays; after CLEAR_STOP the keyframe's state is
/// asked for again and forwarded; a keyframe in the state the hand is in asks for nothing.
#[test]
fn gripper_requests_reach_the_executor_and_are_refused_while_it_is_stopped() {
    use apprentice_lcm::Message;
    use apprentice_lcmtypes::apprentice::{error_reply_t, gripper_request_t, request_header_t};
    let (lcm, b, sd) = bridge("console-teach-grip", true);
    let robot = Robot::load("dual_arm").unwrap();
    let raw = lcm.subscribe_raw("GRIPPER_REQUEST", 20).unwrap();
    let commands = lcm.subscribe_on(channels::GRIPPER_COMMAND, 20).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 20).unwrap();
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 1000).unwrap();
    let mut ex = apprentice_executor::Executor::new(
        robot.clone(),
        apprentice_executor::ExecConfig::default(),
    );
    let (elcm, esd) = (lcm.clone(), sd.clone());
    let exec = std::thread::spawn(move || {
        apprentice_executor::service::run(
            &elcm,
            &mut ex,
            &apprentice_service::SystemClock,
            &ServiceStats::default(),
            &esd,
        )
        .unwrap();
    });
    // the request on the bus, as bytes, and what it must be
    let expect = |id: &str, close: bool| gripper_request_t {
        header: request_header_t {
            utime: 1_000_000,
            request_id: id.into(),
            sender: "console".into(),
            timeout_us: 5_000_000,
        },
        plan_id: String::new(),
        effector: "right".into(),
        close,
    };
    let next_request = || {
        let m = raw.recv_timeout(Duration::from_secs(2)).unwrap();
        gripper_request_t::decode(&m.data).unwrap();
        m.data
    };
    let grippers = |b: &Bridge| teach_snapshot(b)["msg"]["grippers"].clone();
    assert_eq!(grippers(&b), json!({"left": "open", "right": "open"}));
    // (the executor is serving once it reports its state)
    statuses.recv_timeout(Duration::from_secs(5)).unwrap();

    // Close (by role): forwarded
    let id = b
        .act(&Action::TeachGripper {
            effector: "right".into(),
            close: true,
        })
        .unwrap();
    assert_eq!(*next_request(), expect(&id, true).encode().unwrap());
    let c = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (c.effector.as_str(), c.close, c.plan_id.as_str()),
        ("right", true, "")
    );
    let deadline = Instant::now() + Duration::from_secs(2);
    while grippers(&b)["right"] != "closed" {
        assert!(Instant::now() < deadline, "{}", grippers(&b));
        std::thread::sleep(Duration::from_millis(10));
    }
    let t = teach_snapshot(&b);
    assert_eq!(
        t["msg"]["grip_requests"],
        json!([{"request_id": id, "role": "right", "effector": "right", "close": true}])
    );
    assert!(matches!(
        b.act(&Action::TeachGripper {
            effector: "nose".into(),
            close: true
        }),
        Err(ActionError::Teach(TeachError::UnknownEffector(..)))
    ));

    // Stopped: refused by name, nothing reaches the gripper
    b.act(&Action::Stop).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let id = b
        .act(&Action::TeachGripper {
            effector: "right".into(),
            close: false,
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(*next_request(), expect(&id, false).encode().unwrap());
    let e = loop {
        let e = errors.recv_timeout(Duration::from_secs(2)).unwrap().msg;
        if e.request_id == id {
            break e;
        }
    };
    assert_eq!(
        (e.service.as_str(), e.code),
        ("executor", error_reply_t::CODE_REFUSED)
    );
    assert_eq!(
        e.message,
        format!(
            "gripper request '{id}' (right open) refused: executor is stopped (stopped by operator): send CLEAR_STOP first"
        )
    );
    assert!(commands.recv_timeout(Duration::from_millis(300)).is_err());
    assert_eq!(grippers(&b)["right"], "closed");

    // A keyframe marked open while stopped: recorded, its grip refused too
    lcm.publish_on(channels::ROBOT_STATE, &state(&robot))
        .unwrap();
    lcm.publish_on(channels::OBJECT_POSES, &objects()).unwrap();
    let open = BTreeMap::from([("right".to_string(), "open".to_string())]);
    let id = act_when_ready(
        &b,
        &Action::TeachMark {
            grippers: open.clone(),
        },
    );
    assert_eq!(*next_request(), expect(&id, false).encode().unwrap());
    let e = loop {
        let e = errors.recv_timeout(Duration::from_secs(2)).unwrap().msg;
        if e.request_id == id {
            break e;
        }
    };
    assert!(
        e.message.contains("refused: executor is stopped"),
        "{}",
        e.message
    );
    assert_eq!(
        teach_snapshot(&b)["msg"]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        1
    );

    // CLEAR_STOP: the same keyframe state asks again and is forwarded; then nothing to ask
    b.act(&Action::ClearStop).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let id = b
        .act(&Action::TeachMark {
            grippers: open.clone(),
        })
        .unwrap();
    assert_eq!(*next_request(), expect(&id, false).encode().unwrap());
    let c = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!((c.effector.as_str(), c.close), ("right", false));
    let deadline = Instant::now() + Duration::from_secs(2);
    while grippers(&b)["right"] != "open" {
        assert!(Instant::now() < deadline, "{}", grippers(&b));
        std::thread::sleep(Duration::from_millis(10));
    }
    b.act(&Action::TeachMark { grippers: open }).unwrap();
    assert!(raw.recv_timeout(Duration::from_millis(300)).is_err());
    assert_eq!(
        teach_snapshot(&b)["msg"]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    sd.request();
    exec.join().unwrap();
}

/// The page's "Reset sim scene": SIM_RESET, objects not randomised, the robot too unless kept.
#[test]
fn the_scene_reset_goes_to_the_simulator() {
    let (lcm, b, _sd) = bridge("console-sim-reset", false);
    let resets = lcm.subscribe_on(channels::SIM_RESET, 10).unwrap();
    let a: Action = serde_json::from_value(json!({"action": "sim_reset"})).unwrap();
    let id = b.act(&a).unwrap();
    let r = resets.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (
            r.header.request_id.as_str(),
            r.header.sender.as_str(),
            r.randomize,
            r.reset_robot
        ),
        (id.as_str(), "console", false, true)
    );
    b.act(&Action::SimReset { keep_robot: true }).unwrap();
    assert!(
        !resets
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .msg
            .reset_robot
    );
}
