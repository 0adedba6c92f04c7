//! Issue 19, finding 9 (the console's LCM inputs): the teacher builds demonstrations from the
//! robot state and the perceived objects it hears on the bus. A zero or 1e-13 quaternion there
//! (an object's orientation, a floating base's rotation) must not become a rotation in a demo:
//! marking a keyframe is refused by name, nothing is recorded, and a good message afterwards is
//! taken.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use apprentice_console::teach::{TeachError, Teacher};
use apprentice_lcmtypes::apprentice::{object_pose_t, object_poses_t};
use apprentice_robot::Robot;
use std::collections::BTreeMap;

mod common;
use common::robot_state as state;

fn objects(cylinder: [f64; 4]) -> object_poses_t {
    let o = |name: &str, q: [f64; 4]| object_pose_t {
        name: name.into(),
        position: vec![0.6, 0.0, 0.85],
        orientation: q.to_vec(),
        camera_position: vec![0.0; 3],
        camera_orientation: vec![1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    object_poses_t {
        utime: 1,
        frame: "base".into(),
        nobjects: 2,
        objects: vec![
            o("cylinder", cylinder),
            o("container", [1.0, 0.0, 0.0, 0.0]),
        ],
        ..Default::default()
    }
}

const UNIT: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn refused(t: &mut Teacher) -> String {
    match t.mark(2, &BTreeMap::new()) {
        Err(TeachError::BadState(why)) => why,
        other => panic!("expected BadState, got {other:?}"),
    }
}

#[test]
fn an_object_with_a_zero_or_tiny_quaternion_is_refused_by_name() {
    let robot = Robot::load("dual_arm").unwrap();
    let mut t = Teacher::new(robot.clone());
    t.on_state(state(&robot, UNIT));
    for q in [[0.0; 4], [1e-13, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.6]] {
        t.on_objects(objects(q));
        let why = refused(&mut t);
        assert!(why.starts_with("object cylinder: quaternion "), "{why}");
        assert!(
            why.contains("an orientation must be a unit quaternion (norm 1 within 0.001)"),
            "{why}"
        );
        assert!(t.keyframes().is_empty());
    }
    // a quaternion unit within the tolerance (norm 1.00032) is taken, normalised
    t.on_objects(objects([0.6, 0.0, 0.0, 0.8004]));
    let k = t.mark(3, &BTreeMap::new()).unwrap();
    let q = k.objects["cylinder"].orientation;
    assert!((q.norm() - 1.0).abs() < 1e-12, "{q:?}");
    assert_eq!(t.keyframes().len(), 1);
}

#[test]
fn a_floating_base_with_a_zero_rotation_is_refused_by_name() {
    let robot = Robot::load("atlas").unwrap();
    assert!(robot.model.floating_base().is_some());
    let mut t = Teacher::new(robot.clone());
    t.on_objects(objects(UNIT));
    for base in [[0.0; 4], [1e-13, 0.0, 0.0, 0.0]] {
        t.on_state(state(&robot, base));
        let why = refused(&mut t);
        assert!(why.starts_with("base rotation: quaternion "), "{why}");
        assert!(why.contains("has norm 0.000000"), "{why}");
        assert!(t.keyframes().is_empty());
    }
    t.on_state(state(&robot, UNIT));
    t.mark(3, &BTreeMap::new()).unwrap();
    assert_eq!(t.keyframes().len(), 1);
}
