//! The simulator's model, stepped directly: joint integration, commands, grasping, door, button,
//! tray, extraction, the success checks both ways, tracking error, resets, robot state layout.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcmtypes::apprentice::{gripper_command_t, joint_command_t};
use apprentice_robot::nalgebra::{DMatrix, DVector, Matrix6xX};
use apprentice_robot::Robot;
use apprentice_sim::{CommandError, Sim, SimConfig, TrackingModel};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::{gripper, sim, step_n, DT};

fn joints(names: &[&str], q: &[f64], vmax: &[f64]) -> joint_command_t {
    joint_command_t {
        utime: 0,
        plan_id: "test".into(),
        num_joints: names.len() as i32,
        joint_names: names.iter().map(|s| s.to_string()).collect(),
        positions: q.to_vec(),
        max_velocity: vmax.to_vec(),
        ..Default::default()
    }
}

/// Damped least-squares IK of one end effector's pose over its joint group (test helper).
fn ik(sim: &Sim, effector: &str, target: &Isometry3<f64>) -> (Vec<String>, Vec<f64>) {
    let robot = sim.robot();
    let model = &robot.model;
    let e = robot.end_effector(effector).unwrap();
    let group = robot.joint_group(e.group.as_ref().unwrap()).unwrap();
    let mut q = sim.setpoint().to_vec();
    let mut st = model.new_state();
    let mut jac = Matrix6xX::zeros(model.dof_count());
    for _ in 0..300 {
        model.forward_kinematics(&q, &mut st).unwrap();
        let p = st.pose(e.frame).unwrap().to_isometry();
        let dp = target.translation.vector - p.translation.vector;
        let dr = (target.rotation * p.rotation.inverse()).scaled_axis();
        let err = DVector::from_vec(vec![dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]);
        if err.norm() < 1e-9 {
            break;
        }
        model.frame_jacobian(&st, e.frame, &mut jac).unwrap();
        let j = DMatrix::from_fn(6, group.dofs.len(), |r, c| jac[(r, group.dofs[c])]);
        let a = &j * j.transpose() + DMatrix::identity(6, 6) * 1e-6;
        let dq = j.transpose() * a.try_inverse().unwrap() * err;
        for (c, &d) in group.dofs.iter().enumerate() {
            q[d] += dq[c];
        }
    }
    let names = group
        .dofs
        .iter()
        .map(|&d| model.dofs()[d].name.clone())
        .collect();
    (names, group.dofs.iter().map(|&d| q[d]).collect())
}

/// Move an end effector to `target` and wait until the setpoint is there.
fn move_to(sim: &mut Sim, effector: &str, target: &Isometry3<f64>) {
    let (names, q) = ik(sim, effector, target);
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    sim.command_joints(&joints(&refs, &q, &vec![0.0; q.len()]))
        .unwrap();
    for _ in 0..2000 {
        sim.step(DT).unwrap();
        if sim.setpoint() == sim.target() {
            break;
        }
    }
    let got = sim.effector_pose(effector).unwrap();
    assert!(
        (got.translation.vector - target.translation.vector).norm() < 1e-6,
        "{effector} did not reach its target"
    );
}

/// Move in a straight line in `n` IK waypoints (a single joint-space move would curve).
fn move_line(sim: &mut Sim, effector: &str, d: [f64; 3], n: usize) {
    let start = sim.effector_pose(effector).unwrap();
    for k in 1..=n {
        let f = k as f64 / n as f64;
        move_to(
            sim,
            effector,
            &shifted(&start, [d[0] * f, d[1] * f, d[2] * f]),
        );
    }
}

fn shifted(p: &Isometry3<f64>, d: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p.translation.vector + Vector3::from(d)),
        p.rotation,
    )
}

/// Put `object` so that its grasp region `region` is centred on the hand's tool point (object
/// rotation kept), moving `also` (e.g. the box around a cylinder) rigidly with it.
fn place_at_hand(sim: &mut Sim, object: &str, region: usize, hand: &str, also: &[&str]) {
    let tcp = sim.effector_pose(hand).unwrap().translation.vector;
    let pose = sim.object_pose(object).unwrap();
    let g = Point3::from(sim.scene().object(object).unwrap().grasps[region].point);
    let shift = tcp - (pose * g).coords;
    for name in std::iter::once(&object).chain(also) {
        let p = sim.object_pose(name).unwrap();
        sim.set_object_pose(name, shifted(&p, [shift.x, shift.y, shift.z]));
    }
}

fn check(sim: &Sim, name: &str) -> (bool, f64) {
    let c = sim
        .checks()
        .into_iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no check {name}"));
    (c.ok, c.value)
}

#[test]
fn joints_move_within_velocity_limits_and_caps() {
    let mut s = sim("dual_arm", "pick_drop");
    let j = "left_iiwa_joint_1";
    let i = s.robot().model.dof_index(j).unwrap();
    let vmax = s.robot().velocity_limits()[i];
    let q0 = s.q()[i];
    s.command_joints(&joints(&[j], &[q0 + 1.0], &[0.0]))
        .unwrap();
    let mut steps = 0;
    let mut prev = q0;
    while (s.q()[i] - (q0 + 1.0)).abs() > 1e-12 {
        s.step(DT).unwrap();
        let dq = s.q()[i] - prev;
        assert!(
            dq <= vmax * 0.01 + 1e-12,
            "moved {dq} in 10 ms, limit {vmax} rad/s"
        );
        prev = s.q()[i];
        steps += 1;
        assert!(steps < 10_000);
    }
    assert_eq!(steps, (1.0 / (vmax * 0.01)).ceil() as usize);
    // The reported velocity is the limit while moving.
    assert_eq!(s.utime(), steps as i64 * DT);
    // A smaller cap from the command.
    s.command_joints(&joints(&[j], &[q0], &[0.25])).unwrap();
    s.step(DT).unwrap();
    let rs = s.robot_state();
    let k = rs.joint_name.iter().position(|n| n == j).unwrap();
    assert!((rs.joint_velocity[k] as f64 + 0.25).abs() < 1e-4);
    // Targets beyond the joint limit are clamped to it.
    let upper = s.robot().model.upper_limits()[i];
    s.command_joints(&joints(&[j], &[upper + 5.0], &[0.0]))
        .unwrap();
    assert_eq!(s.target()[i], upper);
}

#[test]
fn bad_commands_are_rejected_whole() {
    let mut s = sim("dual_arm", "pick_drop");
    let before = s.target().to_vec();
    let e = s
        .command_joints(&joints(
            &["left_iiwa_joint_1", "elbow"],
            &[0.1, 0.2],
            &[0.0, 0.0],
        ))
        .unwrap_err();
    assert_eq!(
        e,
        CommandError::UnknownJoint {
            name: "elbow".into()
        }
    );
    let mut short = joints(&["left_iiwa_joint_1"], &[0.1], &[0.0]);
    short.positions.clear();
    assert!(matches!(
        s.command_joints(&short),
        Err(CommandError::Lengths {
            field: "positions",
            got: 0,
            num_joints: 1
        })
    ));
    assert!(matches!(
        s.command_joints(&joints(&["left_iiwa_joint_1"], &[f64::NAN], &[0.0])),
        Err(CommandError::NotFinite {
            field: "positions",
            ..
        })
    ));
    assert_eq!(s.target(), &before[..]);
    let g = gripper_command_t {
        utime: 0,
        plan_id: String::new(),
        effector: "middle".into(),
        close: true,
        ..Default::default()
    };
    assert!(matches!(
        s.command_gripper(&g),
        Err(CommandError::UnknownEffector { ref name, .. }) if name == "middle"
    ));
}

/// Issue 19, finding 6: `max_velocity = -5` was taken (as 5 rad/s); a joint named twice was
/// taken (the last one won). Each is now refused by name and nothing is applied.
#[test]
fn nonsense_in_commands_is_refused_by_name() {
    let mut s = sim("dual_arm", "pick_drop");
    let j = "left_iiwa_joint_1";
    let before = s.target().to_vec();
    let refused = |s: &mut Sim, cmd: &joint_command_t| -> String {
        s.command_joints(cmd)
            .expect_err("nonsense command refused")
            .to_string()
    };
    assert_eq!(
        refused(&mut s, &joints(&[j], &[0.1], &[-5.0])),
        "joint 'left_iiwa_joint_1': max_velocity -5 is negative (a speed cap is >= 0, 0 = the joint's limit)"
    );
    assert_eq!(
        refused(&mut s, &joints(&["right_iiwa_joint_2", j], &[0.0, 0.1], &[0.0, -1e-9])),
        "joint 'left_iiwa_joint_1': max_velocity -0.000000001 is negative (a speed cap is >= 0, 0 = the joint's limit)"
    );
    assert_eq!(
        refused(&mut s, &joints(&[j], &[0.1], &[f64::NEG_INFINITY])),
        "joint 'left_iiwa_joint_1': max_velocity is NaN or infinite"
    );
    assert_eq!(
        refused(&mut s, &joints(&[j], &[f64::INFINITY], &[0.0])),
        "joint 'left_iiwa_joint_1': positions is NaN or infinite"
    );
    assert_eq!(
        refused(
            &mut s,
            &joints(&[j, "right_iiwa_joint_1", j], &[0.1, 0.0, 0.2], &[0.0; 3])
        ),
        "joint 'left_iiwa_joint_1' named twice (entries 0 and 2)"
    );
    let mut negative = joints(&[], &[], &[]);
    negative.num_joints = -1;
    assert_eq!(
        refused(&mut s, &negative),
        "joint_names has 0 entries for num_joints = -1"
    );
    assert_eq!(s.target(), &before[..]);
    // -0.0 is zero (the joint's limit), and an empty command changes nothing.
    s.command_joints(&joints(&[j], &[0.1], &[-0.0])).unwrap();
    s.command_joints(&joints(&[], &[], &[])).unwrap();
}

#[test]
fn grasped_object_follows_the_hand_and_falls_when_released() {
    let mut s = sim("dual_arm", "pick_drop");
    // Too far: closing 6 cm from the region grasps nothing.
    place_at_hand(&mut s, "cylinder", 0, "right", &[]);
    let p = s.object_pose("cylinder").unwrap();
    s.set_object_pose("cylinder", shifted(&p, [0.0, 0.06, 0.0]));
    gripper(&mut s, "right", true);
    assert!(s.held_by("cylinder").is_empty());
    gripper(&mut s, "right", false);
    // At the hand: grasped.
    place_at_hand(&mut s, "cylinder", 0, "right", &[]);
    gripper(&mut s, "right", true);
    assert_eq!(s.held_by("cylinder"), vec!["right".to_string()]);
    let hand0 = s.effector_pose("right").unwrap();
    let rel0 = hand0.inverse() * s.object_pose("cylinder").unwrap();
    move_to(&mut s, "right", &shifted(&hand0, [0.0, -0.05, 0.12]));
    let hand1 = s.effector_pose("right").unwrap();
    let rel1 = hand1.inverse() * s.object_pose("cylinder").unwrap();
    assert!((rel0.translation.vector - rel1.translation.vector).norm() < 1e-9);
    assert!(rel0.rotation.angle_to(&rel1.rotation) < 1e-9);
    // Released away from the container: drops onto the table (bottom at table_z = 0.80).
    gripper(&mut s, "right", false);
    assert!(s.held_by("cylinder").is_empty());
    let z = s.object_pose("cylinder").unwrap().translation.z;
    assert!((z - 0.86).abs() < 1e-3, "cylinder at z = {z}");
    let after = s.object_pose("cylinder").unwrap();
    step_n(&mut s, 50);
    assert_eq!(s.object_pose("cylinder").unwrap(), after);
    // Not in the container: the pick-drop check fails on the radial offset.
    let (ok, off) = check(&s, "cylinder_radial_offset_m");
    assert!(!ok && off > 0.1, "offset {off}");
    assert!(!s.scene_state().success);
}

#[test]
fn cylinder_released_over_the_container_drops_in_and_passes() {
    let mut s = sim("dual_arm", "pick_drop");
    place_at_hand(&mut s, "cylinder", 0, "right", &[]);
    gripper(&mut s, "right", true);
    let hand = s.effector_pose("right").unwrap();
    move_to(&mut s, "right", &shifted(&hand, [0.0, 0.0, 0.15]));
    // Holding: the cylinder is not released yet, so the check fails.
    let cyl = s.object_pose("cylinder").unwrap().translation.vector;
    s.set_object_pose(
        "container",
        Isometry3::translation(cyl.x + 0.01, cyl.y - 0.01, 0.80),
    );
    assert_eq!(check(&s, "cylinder_released"), (false, 1.0));
    gripper(&mut s, "right", false);
    let z = s.object_pose("cylinder").unwrap().translation.z;
    assert!(
        (z - (0.80 + 0.01 + 0.06)).abs() < 1e-3,
        "on the container floor: z = {z}"
    );
    let st = s.scene_state();
    assert!(st.success, "{:?}", st.checks);
    let (_, radial) = check(&s, "cylinder_radial_offset_m");
    assert!((radial - 0.01 * 2f64.sqrt()).abs() < 1e-3);
}

fn torso_axis_point(s: &Sim, height: f64) -> Vector3<f64> {
    let model = &s.robot().model;
    let i = model.dof_index("torso_yaw").unwrap();
    let mut st = model.new_state();
    model.forward_kinematics(s.q(), &mut st).unwrap();
    let t = st.pose(model.dofs()[i].frame).unwrap().translation;
    Vector3::new(t.x, t.y, height)
}

/// The door placed with its handle at the left hand and its hinge on the torso axis, so that a
/// torso rotation moves the hand on the hinge circle.
fn door_on_torso_axis(s: &mut Sim) {
    let tcp = s.effector_pose("left").unwrap().translation.vector;
    let door = s.object_pose("door").unwrap();
    let handle = Vector3::from(s.scene().object("door").unwrap().grasps[0].point);
    let origin = tcp - door.rotation * handle;
    s.set_object_pose(
        "door",
        Isometry3::from_parts(Translation3::from(origin), door.rotation),
    );
    let hinge_world = torso_axis_point(s, origin.z);
    let local = (s.object_pose("door").unwrap().inverse() * Point3::from(hinge_world)).coords;
    s.scene_mut().objects[0].hinge.as_mut().unwrap().point = [local.x, local.y, local.z];
}

#[test]
fn door_turns_with_the_grasped_handle_and_clamps_closed() {
    let mut s = sim("dual_arm", "door_button");
    door_on_torso_axis(&mut s);
    gripper(&mut s, "left", true);
    assert_eq!(s.held_by("door"), vec!["left".to_string()]);
    let yaw0 = s.q()[s.robot().model.dof_index("torso_yaw").unwrap()];
    // The torso turns the hand about base +z; the door opens about its hinge axis (base -z in
    // door_button.toml: hinged on its left), so a turn of that axis' sign opens it.
    let door = s.object_pose("door").unwrap();
    let axis = door.rotation * Vector3::from(s.scene().objects[0].hinge.unwrap().axis);
    let open = axis.z.signum();
    s.command_joints(&joints(&["torso_yaw"], &[yaw0 + open * 0.7], &[0.0]))
        .unwrap();
    step_n(&mut s, 1000);
    let a = s.door_angle("door").unwrap();
    assert!((a - 0.7).abs() < 1e-6, "door angle {a}");
    assert_eq!(s.held_by("door"), vec!["left".to_string()]);
    assert!(check(&s, "door_angle_deg").0);
    // Pushing it past closed: it stops at 0 and the hand slips off.
    s.command_joints(&joints(&["torso_yaw"], &[yaw0 - open * 0.3], &[0.0]))
        .unwrap();
    step_n(&mut s, 1000);
    assert_eq!(s.door_angle("door"), Some(0.0));
    assert!(s.held_by("door").is_empty());
    let (ok, deg) = check(&s, "door_angle_deg");
    assert!(!ok && deg == 0.0);
}

#[test]
fn button_presses_only_with_the_door_open() {
    let mut s = sim("dual_arm", "door_button");
    // Button face 5 mm in front of the right tool point, facing it.
    let tcp = s.effector_pose("right").unwrap().translation.vector;
    let b = s.object_pose("button").unwrap();
    let face_normal = b.rotation * Vector3::x();
    let at = tcp - face_normal * 0.005;
    s.set_object_pose(
        "button",
        Isometry3::from_parts(Translation3::from(at), b.rotation),
    );
    step_n(&mut s, 1);
    assert_eq!(
        s.button("button"),
        Some((false, false)),
        "blocked by the closed door"
    );
    assert_eq!(check(&s, "button_pressed"), (false, 0.0));
    assert!(s.set_door_angle("door", 0.8));
    step_n(&mut s, 1);
    assert_eq!(s.button("button"), Some((true, true)));
    assert!(s.scene_state().success, "door open and button pressed");
    // Hand 3 cm off the face: released, but it was pressed.
    s.set_object_pose(
        "button",
        Isometry3::from_parts(Translation3::from(tcp - face_normal * 0.04), b.rotation),
    );
    s.set_door_angle("door", 0.8);
    step_n(&mut s, 1);
    assert_eq!(s.button("button"), Some((false, true)));
}

/// Tray grasp regions moved onto the hands (the test robot's hands are 51 cm apart).
fn tray_at_hands(s: &mut Sim) {
    let l = s.effector_pose("left").unwrap().translation.vector;
    let r = s.effector_pose("right").unwrap().translation.vector;
    let tray = s.object_pose("tray").unwrap();
    let mid = (l + r) / 2.0;
    let pose = Isometry3::from_parts(Translation3::from(mid), tray.rotation);
    s.set_object_pose("tray", pose);
    for (k, p) in [(0, l), (1, r)] {
        let local = (pose.inverse() * Point3::from(p)).coords;
        s.scene_mut().objects[0].grasps[k].point = [local.x, local.y, local.z];
    }
}

#[test]
fn tray_lifted_level_passes_and_uneven_hands_tilt_it() {
    let mut s = sim("dual_arm", "tray");
    tray_at_hands(&mut s);
    gripper(&mut s, "left", true);
    gripper(&mut s, "right", true);
    assert_eq!(s.held_by("tray").len(), 2);
    let (l, r) = (
        s.effector_pose("left").unwrap(),
        s.effector_pose("right").unwrap(),
    );
    let z0 = s.object_pose("tray").unwrap().translation.z;
    move_to(&mut s, "left", &shifted(&l, [0.0, 0.0, 0.10]));
    move_to(&mut s, "right", &shifted(&r, [0.0, 0.0, 0.10]));
    // Lifting one hand after the other tilted it on the way: atan(0.10 / 0.51) ~ 11 degrees.
    let (ok, tilt) = check(&s, "max_tilt_deg");
    assert!(!ok && tilt > 9.0 && tilt < 13.0, "tilt {tilt}");
    let lift = s.object_pose("tray").unwrap().translation.z - z0;
    assert!((lift - 0.10).abs() < 1e-6);
    assert!(check(&s, "tray_lift_m").0);

    // Both hands together in small steps: level throughout.
    let mut s = sim("dual_arm", "tray");
    tray_at_hands(&mut s);
    gripper(&mut s, "left", true);
    gripper(&mut s, "right", true);
    let (l, r) = (
        s.effector_pose("left").unwrap(),
        s.effector_pose("right").unwrap(),
    );
    for k in 1..=20 {
        let dz = 0.005 * k as f64;
        let (ln, lq) = ik(&s, "left", &shifted(&l, [0.0, 0.0, dz]));
        let (rn, rq) = ik(&s, "right", &shifted(&r, [0.0, 0.0, dz]));
        let names: Vec<&str> = ln.iter().chain(&rn).map(String::as_str).collect();
        let q: Vec<f64> = lq.iter().chain(&rq).copied().collect();
        s.command_joints(&joints(&names, &q, &vec![0.0; q.len()]))
            .unwrap();
        step_n(&mut s, 30);
    }
    let st = s.scene_state();
    assert!(st.success, "{:?}", st.checks);
    let (_, tilt) = check(&s, "max_tilt_deg");
    assert!(tilt < 1.0, "tilt {tilt}");
}

/// The tray scene's table is under the stand (`table_z` 0.80, the stand's foot; its top is at
/// 0.84): a tray released over the stand lands on the stand's top, one released beside it on
/// the table.
#[test]
fn a_released_tray_lands_on_the_stand_or_beside_it_on_the_table() {
    let mut s = sim("dual_arm", "tray");
    assert_eq!(s.scene().table_z, Some(0.80));
    for (dy, want_bottom) in [(0.0, 0.84), (-0.15, 0.80)] {
        s.reset(None, true, "r").unwrap();
        let start = s.object_pose("tray").unwrap();
        s.set_object_pose("tray", shifted(&start, [0.0, 0.0, 0.15]));
        tray_at_hands(&mut s);
        gripper(&mut s, "left", true);
        assert_eq!(s.held_by("tray"), vec!["left".to_string()]);
        let l = s.effector_pose("left").unwrap();
        let z_held = s.object_pose("tray").unwrap().translation.z;
        let stand = s.object_pose("stand").unwrap().translation.vector;
        let tray = s.object_pose("tray").unwrap().translation.vector;
        // Over the stand's centre (or 15 cm to its right, beyond its 8 cm half-width).
        move_to(
            &mut s,
            "left",
            &shifted(&l, [stand.x - tray.x, stand.y - tray.y + dy, 0.0]),
        );
        gripper(&mut s, "left", false);
        assert!(s.held_by("tray").is_empty());
        let z = s.object_pose("tray").unwrap().translation.z;
        println!("dy {dy}: held at z = {z_held}, released onto z = {z}");
        assert!(z < z_held - 0.01, "dropped from {z_held} to {z}");
        assert!((z - (want_bottom + 0.01)).abs() < 1e-6, "dy {dy}: z = {z}");
    }
}

#[test]
fn extraction_coaxial_passes_and_sideways_touches_the_wall() {
    for (sideways, want) in [(0.0, true), (0.03, false)] {
        let mut s = sim("dual_arm", "extract");
        place_at_hand(&mut s, "cylinder", 0, "right", &["box"]);
        // Cylinder grasped at 5 cm above its centre (top grasp height).
        let c = s.object_pose("cylinder").unwrap();
        let down = [0.0, 0.0, -0.05];
        s.set_object_pose("cylinder", shifted(&c, down));
        let b = s.object_pose("box").unwrap();
        s.set_object_pose("box", shifted(&b, down));
        gripper(&mut s, "right", true);
        assert_eq!(s.held_by("cylinder"), vec!["right".to_string()]);
        assert!(!check(&s, "cylinder_above_bore_m").0);
        if sideways > 0.0 {
            move_line(&mut s, "right", [0.0, sideways, 0.02], 10);
        }
        move_line(&mut s, "right", [0.0, 0.0, 0.20], 40);
        let st = s.scene_state();
        assert!(check(&s, "cylinder_above_bore_m").0, "{:?}", st.checks);
        let (ok, off) = check(&s, "max_wall_offset_m");
        assert_eq!(ok, want, "wall offset {off}");
        assert_eq!(st.success, want);
        if want {
            assert!(off < 1e-6);
        } else {
            assert!((off - 0.03).abs() < 2e-3, "offset {off}");
        }
    }
}

#[test]
fn tracking_error_is_deterministic_per_seed_and_varies_over_the_workspace() {
    let run = |seed: u64| {
        let cfg = SimConfig {
            tracking: TrackingModel::Field {
                rms_m: 0.02,
                length_m: 0.4,
            },
            seed,
            start_utime: 0,
        };
        let mut s = Sim::new(
            Robot::load("dual_arm").unwrap(),
            apprentice_sim::scene::load("pick_drop").unwrap(),
            cfg,
        )
        .unwrap();
        let mut errors = Vec::new();
        for k in 0..5 {
            let hand = s.effector_pose("right").unwrap();
            let _ = hand;
            let j = s.robot().model.dof_index("right_iiwa_joint_1").unwrap();
            let q = s.setpoint()[j] + 0.15 * (k as f64 + 1.0);
            s.command_joints(&joints(&["right_iiwa_joint_1"], &[q], &[0.0]))
                .unwrap();
            step_n(&mut s, 200);
            let st = s.scene_state();
            errors.push(
                st.effectors
                    .iter()
                    .find(|e| e.name == "right")
                    .unwrap()
                    .tracking_error_m,
            );
        }
        (s.q().to_vec(), errors)
    };
    let (qa, ea) = run(3);
    let (qb, eb) = run(3);
    let (qc, _) = run(4);
    assert_eq!(qa, qb);
    assert_eq!(ea, eb);
    assert_ne!(qa, qc);
    // Errors of centimetre size that differ from place to place.
    assert!(ea.iter().all(|e| *e > 1e-4 && *e < 0.1), "{ea:?}");
    let spread = ea.iter().cloned().fold(0.0, f64::max) - ea.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 1e-3, "{ea:?}");
    // Without the model the setpoint is reached exactly.
    let mut s = sim("dual_arm", "pick_drop");
    s.command_joints(&joints(&["right_iiwa_joint_1"], &[0.5], &[0.0]))
        .unwrap();
    step_n(&mut s, 300);
    assert_eq!(s.q(), s.setpoint());
}

#[test]
fn randomised_reset_is_seeded_and_bounded() {
    let mut s = sim("dual_arm", "extract");
    let box0 = s.object_pose("box").unwrap();
    let cyl0 = s.object_pose("cylinder").unwrap();
    s.reset(Some(11), true, "r1").unwrap();
    let a = (
        s.object_pose("box").unwrap(),
        s.object_pose("cylinder").unwrap(),
    );
    s.reset(Some(11), true, "r2").unwrap();
    let b = (
        s.object_pose("box").unwrap(),
        s.object_pose("cylinder").unwrap(),
    );
    s.reset(Some(12), true, "r3").unwrap();
    let c = s.object_pose("box").unwrap();
    assert_eq!(a, b);
    assert_ne!(a.0, c);
    let d = a.0.translation.vector - box0.translation.vector;
    assert!(d.x.abs() <= 0.05 + 1e-9 && d.y.abs() <= 0.05 + 1e-9 && d.z == 0.0);
    assert!(a.0.rotation.angle_to(&box0.rotation) <= 10f64.to_radians() + 1e-9);
    // The group moves rigidly: the cylinder stays in the bore.
    let rel0 = box0.inverse() * cyl0;
    let rel = a.0.inverse() * a.1;
    assert!((rel0.translation.vector - rel.translation.vector).norm() < 1e-9);
    assert_eq!(s.scene_state().last_reset_id, "r3");
    s.reset(None, true, "r4").unwrap();
    assert_eq!(s.object_pose("box").unwrap(), box0);
}

#[test]
fn robot_state_layout_fixed_and_floating_base_and_virtual_grippers() {
    let s = sim("dual_arm", "pick_drop");
    let rs = s.robot_state();
    assert_eq!(rs.num_joints as usize, s.robot().model.dof_count());
    assert_eq!(rs.joint_name.len(), rs.joint_position.len());
    assert_eq!((rs.pose.rotation.w, rs.pose.translation.z), (1.0, 0.0));

    let mut a = sim("atlas", "tray");
    let rs = a.robot_state();
    assert_eq!(rs.num_joints, 30);
    assert!(rs
        .joint_name
        .iter()
        .all(|n| !n.starts_with("floating_base")));
    assert!((rs.pose.translation.z - 0.8643).abs() < 1e-9);
    // Moving the floating base moves the reported pose.
    a.command_joints(&joints(&["floating_base_z"], &[0.80], &[0.0]))
        .unwrap();
    step_n(&mut a, 100);
    assert!((a.robot_state().pose.translation.z - 0.80).abs() < 1e-9);
    // Atlas hands have no finger joints: the virtual gripper closes at once.
    a.command_gripper(&gripper_command_t {
        utime: 0,
        plan_id: String::new(),
        effector: "left_hand".into(),
        close: true,
        ..Default::default()
    })
    .unwrap();
    a.step(DT).unwrap();
    assert_eq!(a.gripper_is_closed("left_hand"), Some(true));
    let st = a.scene_state();
    assert!(st
        .effectors
        .iter()
        .any(|e| e.name == "left_hand" && e.closed));
    let _ = UnitQuaternion::<f64>::identity();
}

#[test]
fn atlas_stands_where_the_scene_says_and_its_balance_is_checked() {
    // door_button has [stand.atlas] 0.3 m ahead; the dual-arm robot ignores it.
    let mut a = sim("atlas", "door_button");
    let rs = a.robot_state();
    assert!((rs.pose.translation.x - 0.3).abs() < 1e-9, "{:?}", rs.pose);
    assert!((rs.pose.translation.z - 0.8643).abs() < 1e-9);
    let d = sim("dual_arm", "door_button");
    assert_eq!(d.robot_state().pose.translation.x, 0.0);
    // Standing still: both balance checks pass with zeros.
    step_n(&mut a, 10);
    assert_eq!(check(&a, "max_com_outside_support_m"), (true, 0.0));
    assert_eq!(check(&a, "max_foot_drift_m"), (true, 0.0));
    // Sliding the pelvis 2 cm with the legs as they are drags both feet 2 cm.
    a.command_joints(&joints(&["floating_base_y"], &[0.02], &[0.0]))
        .unwrap();
    step_n(&mut a, 300);
    let (ok, drift) = check(&a, "max_foot_drift_m");
    assert!(!ok && (drift - 0.02).abs() < 1e-6, "{drift}");
    // Pitching the pelvis 0.6 rad forward (legs as they are) puts the centre of mass ahead of
    // the toes (8 mm).
    a.reset(None, true, "r").unwrap();
    assert_eq!(check(&a, "max_foot_drift_m"), (true, 0.0));
    a.command_joints(&joints(&["floating_base_pitch"], &[0.6], &[0.0]))
        .unwrap();
    step_n(&mut a, 200);
    let (ok, out) = check(&a, "max_com_outside_support_m");
    assert!(!ok && out > 0.005, "{out}");
    // The fixed-base robot has no balance checks.
    assert!(d.checks().iter().all(|c| !c.name.contains("foot")));
}

#[test]
fn a_stand_that_tilts_the_robot_is_refused() {
    let mut scene = apprentice_sim::scene::load("door_button").unwrap();
    scene.stand.get_mut("atlas").unwrap().rpy_deg[0] = 5.0;
    let e = Sim::new(Robot::load("atlas").unwrap(), scene, SimConfig::default())
        .err()
        .expect("a tilted stand must be refused");
    assert!(e.to_string().contains("stand.atlas.rpy_deg[0]"), "{e}");
}
