//! The simulator's collision check: off by default; on, a clean start passes, a hand driven into
//! a container wall and a held cylinder pushed into one fail the `collision` check with the pair
//! named, a hand at an object's grasp region may touch that object, and a reset clears the
//! record.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcmtypes::apprentice::gripper_command_t;
use apprentice_sim::{Sim, PENETRATION_TOLERANCE_M};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::{gripper, step_n, DT};

fn sim(scene: &str) -> Sim {
    common::sim("dual_arm", scene)
}

fn at(p: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p), UnitQuaternion::identity())
}

fn collision_check(sim: &Sim) -> Option<(bool, f64, String)> {
    sim.checks()
        .into_iter()
        .find(|c| c.name == "collision")
        .map(|c| (c.ok, c.value, c.detail))
}

#[test]
fn off_by_default_and_a_clean_start_passes() {
    for scene in ["pick_drop", "extract", "door_button", "tray"] {
        let mut s = sim(scene);
        step_n(&mut s, 10);
        assert_eq!(collision_check(&s), None, "{scene}");
        s.set_collision_check(true);
        step_n(&mut s, 10);
        assert_eq!(
            collision_check(&s),
            Some((true, 0.0, String::new())),
            "{scene}"
        );
        assert!(s.first_collision().is_none());
    }
}

#[test]
fn a_hand_in_a_container_wall_fails_with_the_pair_named_until_the_reset() {
    let mut s = sim("pick_drop");
    s.set_collision_check(true);
    let tcp = s.effector_pose("left").unwrap().translation.vector;
    // The container's +x wall (7-8 cm from its axis, 1-12 cm up) through the tool point.
    s.set_object_pose("container", at(tcp - Vector3::new(0.075, 0.0, 0.06)));
    step_n(&mut s, 1);
    let e = s.first_collision().cloned().expect("a collision");
    assert!(e.a.starts_with("left_gripper_"), "{e:?}");
    assert_eq!(e.b, "container/wall+x", "{e:?}");
    assert!(e.depth_m > PENETRATION_TOLERANCE_M, "{e:?}");
    let (ok, value, detail) = collision_check(&s).unwrap();
    assert!(!ok && value >= e.depth_m, "{value}");
    let deepest = s.deepest_collision().unwrap();
    assert!((deepest.depth_m - value).abs() < 1e-12, "{deepest:?}");
    assert!(
        detail.starts_with(&format!("{} / container/wall+x", e.a)),
        "{detail}"
    );
    assert!(!s.scene_state().success);
    // A reset (objects back at their scene poses) clears the record.
    s.reset(None, true, "r").unwrap();
    step_n(&mut s, 1);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
}

#[test]
fn a_grasp_may_touch_its_object_and_the_held_object_collides() {
    let mut s = sim("pick_drop");
    s.set_collision_check(true);
    let tcp = s.effector_pose("left").unwrap().translation.vector;
    // The cylinder at the tool point: the open fingers around it, the hand at its grasp region.
    s.set_object_pose("cylinder", at(tcp));
    s.command_gripper(&gripper_command_t {
        utime: 0,
        plan_id: String::new(),
        effector: "left".into(),
        close: true,
        ..Default::default()
    })
    .unwrap();
    step_n(&mut s, 100);
    assert_eq!(s.held_by("cylinder"), vec!["left".to_string()]);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
    // The container's +x wall through the lower half of the held cylinder (its top 2.5 cm
    // below the tool point, clear of the fingers).
    s.set_object_pose("container", at(tcp - Vector3::new(0.075, 0.0, 0.145)));
    step_n(&mut s, 1);
    let e = s.first_collision().cloned().expect("a collision");
    assert_eq!(
        (e.a.as_str(), e.b.as_str()),
        ("cylinder", "container/wall+x")
    );
    assert!(e.depth_m > 0.01, "{e:?}");
    assert!(!collision_check(&s).unwrap().0);
}

/// The two-hand tray grasp: the left hand closes a step before the right one. The tray, held by
/// the left hand, is a held object then, and the right hand at its own grasp region may touch it
/// (the hand-at-a-grasp-region rule): before, the held object's check counted only the holding
/// hands, and the right finger in the tray's edge failed the trial.
#[test]
fn the_second_hand_of_a_two_hand_grasp_may_touch_the_held_tray() {
    let mut s = sim("tray");
    s.set_collision_check(true);
    let l = s.effector_pose("left").unwrap().translation.vector;
    let r = s.effector_pose("right").unwrap().translation.vector;
    // The tray's right grasp point (2 cm inside its edge, in the plate's mid-plane) on the right
    // tool point, so the plate runs between the right fingers; its left region moved onto the
    // left tool point.
    let tray = s.object_pose("tray").unwrap();
    let right = Vector3::from(s.scene().object("tray").unwrap().grasps[1].point);
    let pose = Isometry3::from_parts(Translation3::from(r - tray.rotation * right), tray.rotation);
    s.set_object_pose("tray", pose);
    let local = pose.inverse() * nalgebra::Point3::from(l);
    s.scene_mut().objects[0].grasps[0].point = [local.x, local.y, local.z];
    step_n(&mut s, 1);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
    gripper(&mut s, "left", true);
    assert_eq!(s.held_by("tray"), vec!["left".to_string()]);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
    gripper(&mut s, "right", true);
    assert_eq!(s.held_by("tray").len(), 2);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
    // The right hand lets go and its region moves 10 cm away along the tray's x: the right hand
    // is at no grasp region now, and the plate in its fingers is a collision.
    gripper(&mut s, "right", false);
    assert_eq!(s.held_by("tray"), vec!["left".to_string()]);
    s.scene_mut().objects[0].grasps[1].point = [right.x + 0.10, right.y, right.z];
    step_n(&mut s, 1);
    let e = s.first_collision().cloned().expect("a collision");
    assert!(e.a.starts_with("right_gripper_"), "{e:?}");
    assert_eq!(e.b, "tray", "{e:?}");
}

/// The two arms driven into each other: the left palm onto the right one, at the configuration
/// the setup assistant's contact search finds; with no table and the objects far away, the
/// check fails on a pair of the robot's own links.
#[test]
fn the_arms_driven_into_each_other_fail_on_a_self_collision() {
    use apprentice_lcmtypes::apprentice::joint_command_t;
    use apprentice_robot::collision::search_contact;
    let mut s = sim("pick_drop");
    s.scene_mut().table_z = None;
    for o in ["cylinder", "container"] {
        s.set_object_pose(o, at(Vector3::new(5.0, 0.0, 0.0)));
    }
    s.set_collision_check(true);
    let robot = s.robot().clone();
    let palm = |side: &str| {
        robot
            .model
            .frame_id(&format!("{side}_gripper_palm"))
            .unwrap()
    };
    let q = search_contact(
        &robot.model,
        &robot.collision,
        palm("left"),
        palm("right"),
        &robot.nominal,
        &Default::default(),
    )
    .unwrap();
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    s.command_joints(&joint_command_t {
        utime: 0,
        plan_id: "test".into(),
        num_joints: names.len() as i32,
        positions: q.clone(),
        max_velocity: vec![0.0; names.len()],
        joint_names: names,
        ..Default::default()
    })
    .unwrap();
    for _ in 0..3000 {
        s.step(DT).unwrap();
        if s.setpoint() == s.target() {
            break;
        }
    }
    assert_eq!(s.setpoint(), &q[..]);
    let e = s.first_collision().cloned().expect("a collision");
    let link = |n: &str| robot.model.frame_id(n).is_some();
    assert!(link(&e.a) && link(&e.b), "{e:?}");
    assert!(!collision_check(&s).unwrap().0);
}

/// A door's handle and panel are separate solids: the left hand facing the door with its tool
/// point on the handle (the approach the demonstrations teach: the tool's z axis into the
/// face) touches nothing it may not; the same hand 5 mm into the panel, its tool point still
/// within reach of the handle's grasp region, collides with `door/panel`.
#[test]
fn a_hand_at_the_doors_handle_may_touch_the_handle_but_not_the_panel() {
    use nalgebra::{Matrix3, Rotation3};
    let mut s = sim("door_button");
    s.set_object_pose("button", at(Vector3::new(5.0, 0.0, 0.0)));
    s.set_collision_check(true);
    let tcp = s.effector_pose("left").unwrap();
    let r = tcp.rotation.to_rotation_matrix().into_inner();
    // Door axes: x = -tool z (the face towards the hand), y = tool y, z = tool x.
    let door_rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[-r.column(2), r.column(1).into(), r.column(0).into()]),
    ));
    let door_at = |tool_in_door: Vector3<f64>| {
        let t = tcp.translation.vector - door_rot * tool_in_door;
        Isometry3::from_parts(Translation3::from(t), door_rot)
    };
    // On the handle (door_button.toml: the grasp point 4 cm in front of the face).
    let handle = Vector3::from(s.scene().object("door").unwrap().grasps[0].point);
    assert_eq!(handle.x, 0.04);
    s.set_object_pose("door", door_at(handle));
    step_n(&mut s, 1);
    assert_eq!(collision_check(&s), Some((true, 0.0, String::new())));
    // 5 mm into the 2 cm panel, 4.5 mm from the handle's region (within its 3 cm radius + 2 cm).
    s.set_object_pose("door", door_at(Vector3::new(-0.005, handle.y, handle.z)));
    step_n(&mut s, 1);
    let e = s.first_collision().cloned().expect("a collision");
    assert!(e.a.starts_with("left_gripper_"), "{e:?}");
    assert_eq!(e.b, "door/panel", "{e:?}");
    assert!(e.depth_m > PENETRATION_TOLERANCE_M, "{e:?}");
    assert!(!collision_check(&s).unwrap().0);
}
