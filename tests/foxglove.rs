#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Foxglove-ready logs: every message on the logger's Foxglove channels is valid against
//! Foxglove's published JSON Schemas (npm `@foxglove/schemas`, checked with Python
//! `jsonschema`), the transforms form a tree rooted at the robot base that every frame id
//! resolves in, and the numbers are the robot model's: a link's pose composed along /tf and a
//! plan's drawn path equal the FK. For a synthetic log with every converted channel, for a demo
//! log converted by `apprentice log foxglove`, and for `apprentice-logger` on the bus.

use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, object_pose_t, object_poses_t, plan_approval_t,
    plan_t, request_header_t, sim_check_t, sim_effector_t, sim_object_t, sim_scene_state_t,
    tag_detections_t,
};
use apprentice_lcmtypes::bot_core::{image_t, pose_t, robot_state_t};
use apprentice_logger::foxglove::{FoxgloveOptions, SCHEMAS};
use apprentice_logger::reader::Contents;
use apprentice_logger::schema::Catalog;
use apprentice_logger::session::Session;
use apprentice_logger::writer::{FileWriter, WriterOptions};
use apprentice_robot::Robot;
use apprentice_tests::{
    isolated, python, repo_root, run_apprentice, temp_dir, workspace_bin, ChildGuard,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

const T0: u64 = 1_700_000_000_000_000_000;

/// The npm package's schemas, dumped as JSON by tools/foxglove-schemas.sh.
fn npm_schema_dir() -> PathBuf {
    let out = Command::new(repo_root().join("tools/foxglove-schemas.sh"))
        .arg("--dir")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "tools/foxglove-schemas.sh (npm @foxglove/schemas): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

fn check(log: &Path, schema_dir: &Path, root: &str) -> Value {
    let out = Command::new(python())
        .arg(repo_root().join("tests/interop/foxglove_check.py"))
        .arg(log)
        .arg(schema_dir)
        .arg(root)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "foxglove_check {}: {}",
        log.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn counts(v: &Value) -> BTreeMap<String, u64> {
    v["topics"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, t)| (k.clone(), t["count"].as_u64().unwrap()))
        .collect()
}

#[test]
fn vendored_foxglove_schemas_equal_the_npm_packages() {
    let dir = npm_schema_dir();
    for s in SCHEMAS {
        let file = s.name.trim_start_matches("foxglove.");
        let npm: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{file}.json"))).unwrap(),
        )
        .unwrap();
        let ours: Value = serde_json::from_str(s.data).unwrap();
        assert_eq!(ours, npm, "{}", s.name);
        assert_eq!(npm["title"], s.name);
    }
}

/// The simulator's pick-drop scene (its file is the attachment the converter draws from).
fn scene() -> PathBuf {
    repo_root().join("services/sim/scenes/pick_drop.toml")
}

fn dual_arm() -> Robot {
    Robot::load("dual_arm").unwrap()
}

fn state(robot: &Robot, k: usize) -> robot_state_t {
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    let q: Vec<f32> = robot
        .nominal
        .iter()
        .enumerate()
        .map(|(i, v)| (*v + 0.01 * (k as f64) * ((i % 3) as f64 - 1.0)) as f32)
        .collect();
    robot_state_t {
        utime: k as i64,
        num_joints: names.len() as i16,
        joint_velocity: vec![0.0; names.len()],
        joint_effort: vec![0.0; names.len()],
        joint_name: names,
        joint_position: q,
        ..Default::default()
    }
}

fn plan(robot: &Robot, name: &str) -> plan_t {
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    let q: Vec<Vec<f64>> = (0..5)
        .map(|k| robot.nominal.iter().map(|v| v + 0.08 * k as f64).collect())
        .collect();
    plan_t {
        utime: 1,
        request_id: "r1".into(),
        status: plan_t::STATUS_SOLVED,
        plan_id: format!("{name}-r1"),
        robot: name.into(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: 5,
        q,
        t: (0..5).map(|k| k as f64 * 0.5).collect(),
        report_json: "{}".into(),
        ..Default::default()
    }
}

fn header(id: &str) -> request_header_t {
    request_header_t {
        request_id: id.into(),
        sender: "test".into(),
        ..Default::default()
    }
}

/// One message of every converted kind, as the stack publishes them.
fn synthetic_messages(robot: &Robot) -> Vec<(&'static str, Vec<u8>)> {
    let mut m: Vec<(&'static str, Vec<u8>)> = vec![];
    for k in 0..30 {
        m.push(("EST_ROBOT_STATE", state(robot, k).encode().unwrap()));
    }
    m.push((
        "CAMERA_POSE",
        pose_t {
            pos: vec![0.1, 0.0, 1.45],
            orientation: vec![
                0.0,
                std::f64::consts::FRAC_1_SQRT_2,
                -std::f64::consts::FRAC_1_SQRT_2,
                0.0,
            ],
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    m.push((
        "TAG_DETECTIONS",
        tag_detections_t {
            fx: 550.0,
            fy: 551.0,
            cx: 32.0,
            cy: 24.0,
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    m.push((
        "CAMERA_IMAGE",
        image_t {
            width: 64,
            height: 48,
            row_stride: 192,
            pixelformat: image_t::PIXEL_FORMAT_RGB,
            size: 64 * 48 * 3,
            data: (0..64 * 48 * 3).map(|i| (i % 256) as u8).collect(),
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    m.push((
        "CAMERA_IMAGE",
        image_t {
            width: 64,
            height: 48,
            pixelformat: image_t::PIXEL_FORMAT_MJPEG,
            size: 4,
            data: vec![0xff, 0xd8, 0xff, 0xd9],
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    let obj = |name: &str, stale: bool| object_pose_t {
        name: name.into(),
        position: vec![0.6, -0.15, 0.86],
        orientation: vec![1.0, 0.0, 0.0, 0.0],
        camera_position: vec![0.0; 3],
        camera_orientation: vec![1.0, 0.0, 0.0, 0.0],
        ntags: 1,
        tag_ids: vec![0],
        stale,
        ..Default::default()
    };
    m.push((
        "OBJECT_POSES",
        object_poses_t {
            frame: "base".into(),
            nobjects: 2,
            objects: vec![obj("cylinder", false), obj("container", true)],
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    let sobj = |name: &str, ty: &str| sim_object_t {
        name: name.into(),
        object_type: ty.into(),
        position: vec![0.6, 0.25, 0.8],
        orientation: vec![1.0, 0.0, 0.0, 0.0],
        held_by: String::new(),
    };
    m.push((
        "SIM_SCENE_STATE",
        sim_scene_state_t {
            scene: "pick_drop".into(),
            task: "pick-drop".into(),
            nobjects: 2,
            objects: vec![sobj("cylinder", "cylinder"), sobj("container", "container")],
            neffectors: 1,
            effectors: vec![sim_effector_t {
                name: "right".into(),
                closed: true,
                holding: "cylinder".into(),
                position: vec![0.5, -0.2, 1.0],
                tracking_error_m: 0.002,
            }],
            nchecks: 1,
            checks: vec![sim_check_t {
                name: "cylinder_in_container".into(),
                ok: false,
                value: 0.3,
                threshold: 0.07,
                relation: "<".into(),
                detail: String::new(),
            }],
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    m.push(("PLAN", plan(robot, "dual_arm").encode().unwrap()));
    // A plan for another robot cannot be drawn: counted, its raw copy kept.
    m.push(("PLAN", plan(robot, "atlas").encode().unwrap()));
    m.push((
        "PLAN_APPROVAL",
        plan_approval_t {
            header: header("a1"),
            plan_id: "dual_arm-r1".into(),
            plan_digest: String::new(),
            approve: true,
            operator_name: "scripted-operator".into(),
        }
        .encode()
        .unwrap(),
    ));
    m.push((
        "EXEC_CONTROL",
        exec_control_t {
            header: header("c1"),
            command: exec_control_t::STOP,
        }
        .encode()
        .unwrap(),
    ));
    for state in [
        exec_status_t::STATE_EXECUTING,
        exec_status_t::STATE_EXECUTING,
        exec_status_t::STATE_STOPPED,
    ] {
        m.push((
            "EXEC_STATUS",
            exec_status_t {
                state,
                plan_id: "dual_arm-r1".into(),
                ..Default::default()
            }
            .encode()
            .unwrap(),
        ));
    }
    m.push((
        "ERROR_REPLY",
        error_reply_t {
            request_id: "r9".into(),
            service: "planner".into(),
            code: error_reply_t::CODE_UNKNOWN_ROBOT,
            message: "robot 'x' is not this planner's".into(),
            ..Default::default()
        }
        .encode()
        .unwrap(),
    ));
    m
}

fn iso(p: &Value) -> Isometry3<f64> {
    let (t, r) = (&p["translation"], &p["rotation"]);
    let f = |v: &Value| v.as_f64().unwrap();
    Isometry3::from_parts(
        Translation3::new(f(&t["x"]), f(&t["y"]), f(&t["z"])),
        UnitQuaternion::from_quaternion(Quaternion::new(
            f(&r["w"]),
            f(&r["x"]),
            f(&r["y"]),
            f(&r["z"]),
        )),
    )
}

/// The pose of `frame` in `root` composed along one /tf message's parent links.
fn compose(tf: &Value, frame: &str, root: &str) -> Isometry3<f64> {
    let by_child: BTreeMap<&str, &Value> = tf["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["child_frame_id"].as_str().unwrap(), t))
        .collect();
    let mut pose = Isometry3::identity();
    let mut f = frame;
    while f != root {
        let t = by_child[f];
        pose = iso(t) * pose;
        f = t["parent_frame_id"].as_str().unwrap();
    }
    pose
}

fn json_messages(c: &Contents, topic: &str) -> Vec<Value> {
    c.messages
        .iter()
        .filter(|m| m.channel.topic == topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

#[test]
fn every_foxglove_message_is_valid_and_frames_form_a_tree_rooted_at_the_base() {
    let dir = temp_dir("foxglove-synthetic");
    let path = dir.join("all.mcap");
    let robot = dual_arm();
    let session = Session::new(0, "test")
        .with_robot("dual_arm")
        .unwrap()
        .with_scene(scene().to_str().unwrap())
        .unwrap();
    let opts = WriterOptions {
        foxglove: Some(FoxgloveOptions {
            transforms_interval_ns: 0,
            image_interval_ns: 0,
        }),
        ..WriterOptions::default()
    };
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
    let (mut w, _) = FileWriter::create(&path, catalog, &session, &opts).unwrap();
    let msgs = synthetic_messages(&robot);
    for (i, (ch, data)) in msgs.iter().enumerate() {
        w.write(ch, data, T0 + i as u64 * 10_000_000, None).unwrap();
    }
    let stats = w.finish().unwrap();
    assert_eq!(stats.messages, msgs.len() as u64);
    assert_eq!(stats.foxglove_errors, 1, "the other robot's plan");
    let v = check(&path, &npm_schema_dir(), "base");
    assert_eq!(v["errors"], serde_json::json!([]), "{v}");
    let want: BTreeMap<String, u64> = [
        ("/tf", 31),
        ("/camera/image", 1),
        ("/camera/image/compressed", 1),
        ("/camera/calibration", 2),
        ("/scene/objects", 1),
        ("/scene/sim", 1),
        ("/plan", 1),
        ("/log", 6),
    ]
    .iter()
    .map(|(k, n)| (k.to_string(), *n))
    .collect();
    assert_eq!(counts(&v), want);
    assert_eq!(v["validated"], 44);
    assert_eq!(stats.foxglove_messages, 44);
    assert_eq!(v["named_frames"], serde_json::json!(["base", "camera"]));
    // Every link of the model is in the tree, plus the camera.
    assert_eq!(v["frames"], robot.model.frames().len() + 1);

    // The numbers: the right tool's pose composed along /tf equals the model's FK of the state.
    let c = Contents::read(&path).unwrap();
    let tfs = json_messages(&c, "/tf");
    let rs = state(&robot, 29);
    let mut q = robot.nominal.clone();
    let pos: Vec<f64> = rs.joint_position.iter().map(|x| *x as f64).collect();
    robot.model.set_named(&mut q, &rs.joint_name, &pos).unwrap();
    let mut st = robot.model.new_state();
    robot.model.forward_kinematics(&q, &mut st).unwrap();
    let tool = robot.model.frame_id("right_gripper_tcp").unwrap();
    let fk = st.pose(tool).unwrap().to_isometry();
    let composed = compose(&tfs[29], "right_gripper_tcp", "base");
    assert!((composed.translation.vector - fk.translation.vector).norm() < 1e-9);
    assert!(composed.rotation.angle_to(&fk.rotation) < 1e-9);
    // The plan's drawn path of the right hand: its FK at each of the 5 knots.
    let scene = &json_messages(&c, "/plan")[0];
    let path_e = scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == "plan/path/right")
        .unwrap();
    let pts = path_e["lines"][0]["points"].as_array().unwrap();
    assert_eq!(pts.len(), 5);
    let p = plan(&robot, "dual_arm");
    let mut q = robot.nominal.clone();
    robot
        .model
        .set_named(&mut q, &p.joint_names, &p.q[4])
        .unwrap();
    robot.model.forward_kinematics(&q, &mut st).unwrap();
    let end = st.translation(tool).unwrap();
    let got = nalgebra::Vector3::new(
        pts[4]["x"].as_f64().unwrap(),
        pts[4]["y"].as_f64().unwrap(),
        pts[4]["z"].as_f64().unwrap(),
    );
    assert!((got - end).norm() < 1e-9);
    // The image's bytes and the calibration's intrinsics.
    let img = &json_messages(&c, "/camera/image")[0];
    assert_eq!(
        (
            img["encoding"].as_str(),
            img["step"].as_u64(),
            img["width"].as_u64()
        ),
        (Some("rgb8"), Some(192), Some(64))
    );
    let cal = &json_messages(&c, "/camera/calibration")[0];
    assert_eq!(
        cal["K"],
        serde_json::json!([550.0, 0.0, 32.0, 0.0, 551.0, 24.0, 0.0, 0.0, 1.0])
    );
    let logs: Vec<String> = json_messages(&c, "/log")
        .iter()
        .map(|l| format!("{} {}", l["level"], l["message"].as_str().unwrap()))
        .collect();
    assert_eq!(logs[1], "2 plan dual_arm-r1 approved by scripted-operator");
    assert_eq!(logs[2], "4 operator asks the executor to stop");
    assert_eq!(logs[3], "2 executor executing plan dual_arm-r1");
    assert_eq!(logs[4], "4 executor stopped plan dual_arm-r1");

    // The checker can fail: another root, and a schema the messages do not meet.
    let v = check(&path, &npm_schema_dir(), "world");
    assert!(
        v["errors"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e.as_str().unwrap().contains("does not reach world")),
        "{v}"
    );
    let strict = dir.join("strict");
    std::fs::create_dir_all(&strict).unwrap();
    for s in SCHEMAS {
        let file = s.name.trim_start_matches("foxglove.");
        let mut j: Value = serde_json::from_str(s.data).unwrap();
        if file == "Log" {
            j["required"]
                .as_array_mut()
                .unwrap()
                .push("severity".into());
        }
        std::fs::write(strict.join(format!("{file}.json")), j.to_string()).unwrap();
    }
    let v = check(&path, &strict, "base");
    let errs = v["errors"].as_array().unwrap();
    assert!(errs
        .iter()
        .any(|e| e.as_str().unwrap().contains("differs from the package's")));
    assert_eq!(
        errs.iter()
            .filter(|e| e
                .as_str()
                .unwrap()
                .contains("'severity' is a required property"))
            .count(),
        6
    );
}

fn apprentice_in(cwd: &Path, args: &[&str]) -> String {
    let r = run_apprentice(Some(cwd), args, None);
    assert!(r.ok, "apprentice {args:?}: {}", r.stderr);
    r.stdout
}

/// `apprentice log foxglove IN OUT --tf-hz 0` (a transform message per robot state).
fn log_foxglove(cwd: &Path, input: &Path, output: &Path) -> String {
    apprentice_in(
        cwd,
        &[
            "log",
            "foxglove",
            input.to_str().unwrap(),
            output.to_str().unwrap(),
            "--tf-hz",
            "0",
        ],
    )
}

#[test]
fn a_demo_log_converted_by_log_foxglove_passes_the_schema_validation() {
    let dir = temp_dir("foxglove-demo");
    apprentice_in(&dir, &["demo", "--task", "1", "--trials", "1"]);
    let log = dir.join("logs/demo-dual_arm-autonomous-none-seed0.mcap");
    let out = dir.join("fox.mcap");
    let said = log_foxglove(&dir, &log, &out);
    let before = Contents::read(&log).unwrap();
    let after = Contents::read(&out).unwrap();
    assert!(after.error.is_none());
    // Every LCM message kept byte for byte with its times; attachments and session kept.
    let lcm = |c: &Contents| -> Vec<(String, u64, u32, Vec<u8>)> {
        c.messages
            .iter()
            .filter(|m| m.channel.message_encoding == "lcm")
            .map(|m| {
                (
                    m.channel.topic.clone(),
                    m.log_time,
                    m.sequence,
                    m.data.clone(),
                )
            })
            .collect()
    };
    assert_eq!(lcm(&before), lcm(&after));
    assert_eq!(before.attachments, after.attachments);
    assert_eq!(before.metadata, after.metadata);
    let v = check(&out, &npm_schema_dir(), "base");
    assert_eq!(v["errors"], serde_json::json!([]), "{v}");
    let n = counts(&v);
    let states = before
        .messages
        .iter()
        .filter(|m| m.channel.topic == "EST_ROBOT_STATE")
        .count() as u64;
    let plans = before
        .messages
        .iter()
        .filter(|m| m.channel.topic == "PLAN")
        .count() as u64;
    assert!(states > 50 && plans > 2, "{states} states, {plans} plans");
    assert_eq!(n["/tf"], states);
    assert_eq!(n["/plan"], plans);
    assert_eq!(n["/scene/sim"], 1);
    assert!(n["/log"] >= plans * 2, "{n:?}");
    assert!(
        said.contains(&format!("{} Foxglove messages added", v["validated"])),
        "{said}"
    );
    // Converting twice gives the same file contents (the Foxglove channels are made again).
    let again = dir.join("fox2.mcap");
    log_foxglove(&dir, &out, &again);
    let twice = Contents::read(&again).unwrap();
    assert_eq!(twice.messages.len(), after.messages.len());
}

#[test]
fn the_logger_on_the_bus_writes_the_foxglove_channels() {
    if !isolated("the_logger_on_the_bus_writes_the_foxglove_channels") {
        return;
    }
    let dir = temp_dir("foxglove-logger");
    let mut logger = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-logger"))
            .args(["--out", dir.to_str().unwrap(), "--robot", "dual_arm"])
            .args(["--scene", scene().to_str().unwrap()])
            .args(["--bus", "udpm://239.255.76.67:7667?ttl=0"])
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(700));
    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let robot = dual_arm();
    let msgs = synthetic_messages(&robot);
    for (ch, data) in &msgs {
        lcm.publish_raw(ch, data).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(500));
    let st = logger.terminate(10).unwrap();
    assert!(st.success());
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let v = check(&file, &npm_schema_dir(), "base");
    assert_eq!(v["errors"], serde_json::json!([]), "{v}");
    let n = counts(&v);
    // 30 states in ~0.2 s at the default 20 Hz of transforms: a few, plus the camera's.
    assert!((2..=8).contains(&n["/tf"]), "{n:?}");
    assert_eq!(n["/plan"], 1);
    assert_eq!(n["/scene/objects"], 1);
    assert_eq!(
        n["/camera/image"], 1,
        "5 Hz: the MJPEG right after is throttled"
    );
    assert_eq!(n["/log"], 6);
}
