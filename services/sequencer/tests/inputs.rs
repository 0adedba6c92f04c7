//! Issue 19 input audit of the sequencer: every pose a peer can send it (OBJECT_POSES,
//! SIM_SCENE_STATE, a floating base's rotation in EST_ROBOT_STATE) is checked: the quaternion
//! unit within the contract's tolerance (0.001; a zero or 1e-13 one was normalised into NaN or
//! some rotation before), positions finite, names non-empty, and an object given twice in one
//! message is not overwritten silently (the second is refused, by name).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcmtypes::apprentice::{
    object_pose_t, object_poses_t, sim_object_t, sim_scene_state_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use apprentice_sequencer::kin;
use apprentice_sequencer::service::{checked_perceived_poses, checked_scene_poses};

fn object(name: &str, p: [f64; 3], q: [f64; 4]) -> object_pose_t {
    object_pose_t {
        name: name.into(),
        position: p.to_vec(),
        orientation: q.to_vec(),
        ..Default::default()
    }
}

#[test]
fn object_poses_from_perception_are_checked_one_by_one() {
    let msg = object_poses_t {
        objects: vec![
            object("cylinder", [0.5, 0.1, 0.2], [0.7072, 0.0, 0.7072, 0.0]),
            object("zero", [0.5, 0.1, 0.2], [0.0; 4]),
            object("tiny", [0.5, 0.1, 0.2], [1e-13, 0.0, 0.0, 0.0]),
            object("long", [0.5, 0.1, 0.2], [1.01, 0.0, 0.0, 0.0]),
            object("nan", [f64::NAN, 0.1, 0.2], [1.0, 0.0, 0.0, 0.0]),
            object("", [0.5, 0.1, 0.2], [1.0, 0.0, 0.0, 0.0]),
            object("cylinder", [9.0, 9.0, 9.0], [1.0, 0.0, 0.0, 0.0]),
            {
                let mut o = object("old", [0.0; 3], [0.0; 4]);
                o.stale = true; // stale ones are not read at all
                o
            },
        ],
        ..Default::default()
    };
    let c = checked_perceived_poses(&msg);
    assert_eq!(c.poses.keys().collect::<Vec<_>>(), ["cylinder"]);
    let p = c.poses["cylinder"];
    assert!(
        (p.translation().x - 0.5).abs() < 1e-15,
        "the first one kept"
    );
    let q = p.rotation();
    assert!(
        (q.norm() - 1.0).abs() < 1e-12,
        "normalised within the tolerance"
    );
    assert_eq!(c.refused.len(), 6, "{:#?}", c.refused);
    assert!(c.refused[0].starts_with("OBJECT_POSES: object 'zero' refused: quaternion"));
    assert!(
        c.refused[0].contains("has norm 0.000000"),
        "{}",
        c.refused[0]
    );
    assert!(c.refused[1].contains("'tiny'"));
    assert!(c.refused[2].contains("'long'") && c.refused[2].contains("norm 1.010000"));
    assert_eq!(
        c.refused[3],
        "OBJECT_POSES: object 'nan' refused: position NaN is not finite"
    );
    assert_eq!(
        c.refused[4],
        "OBJECT_POSES: an object with an empty name refused"
    );
    assert_eq!(
        c.refused[5],
        "OBJECT_POSES: object 'cylinder' given twice in one message: the second refused"
    );
}

#[test]
fn ground_truth_poses_are_checked_the_same_way() {
    let msg = sim_scene_state_t {
        objects: vec![
            sim_object_t {
                name: "box".into(),
                position: vec![0.1, 0.2, 0.3],
                orientation: vec![1.0, 0.0, 0.0, 0.0],
                ..Default::default()
            },
            sim_object_t {
                name: "door".into(),
                position: vec![0.1, 0.2, 0.3],
                orientation: vec![0.0; 4],
                ..Default::default()
            },
        ],
        nobjects: 2,
        ..Default::default()
    };
    let c = checked_scene_poses(&msg);
    assert_eq!(c.poses.keys().collect::<Vec<_>>(), ["box"]);
    assert_eq!(c.refused.len(), 1);
    assert!(c.refused[0].starts_with("SIM_SCENE_STATE: object 'door' refused"));
}

#[test]
fn a_floating_base_rotation_must_be_a_unit_quaternion() {
    let atlas = Robot::load("atlas").unwrap();
    let mut rs = robot_state_t::default();
    let e = kin::full_q(&atlas, &rs, &atlas.nominal)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "robot state: base rotation: quaternion {w: 0, x: 0, y: 0, z: 0} has norm 0.000000"
        ),
        "{e}"
    );
    rs.pose.rotation.w = 1e-13;
    assert!(kin::full_q(&atlas, &rs, &atlas.nominal).is_err());
    rs.pose.rotation.w = 1.0;
    kin::full_q(&atlas, &rs, &atlas.nominal).unwrap();
    // a fixed-base robot ignores the base pose (bot_core's default state has a zero rotation)
    let dual = Robot::load("dual_arm").unwrap();
    kin::full_q(&dual, &robot_state_t::default(), &dual.nominal).unwrap();
}
