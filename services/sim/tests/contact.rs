//! The contact and wrench model, the scripted push and the calibration error, stepped directly:
//! the numbers they must give (series springs against the table, a lateral bore-wall force, zero
//! in free space, a push's deflection and return, a bounded nonzero calibration offset).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcmtypes::apprentice::joint_command_t;
use apprentice_robot::nalgebra::{DMatrix, DVector, Matrix6xX};
use apprentice_robot::Robot;
use apprentice_sim::calibration::first_order_bound;
use apprentice_sim::{CalibrationModel, ContactConfig, Push, Sim, SimConfig, SimError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::{gripper, sim, step_n, DT};

/// Joint targets putting an end effector's tool point `d` from where its setpoint puts it now
/// (damped least squares on the URDF, orientation kept).
fn shift_setpoint(sim: &mut Sim, effector: &str, d: Vector3<f64>) {
    let robot = sim.robot();
    let model = &robot.model;
    let e = robot.end_effector(effector).unwrap();
    let group = robot.joint_group(e.group.as_ref().unwrap()).unwrap();
    let mut q = sim.setpoint().to_vec();
    let mut st = model.new_state();
    let mut jac = Matrix6xX::zeros(model.dof_count());
    model.forward_kinematics(&q, &mut st).unwrap();
    let start = st.pose(e.frame).unwrap().to_isometry();
    let target = start.translation.vector + d;
    for _ in 0..300 {
        model.forward_kinematics(&q, &mut st).unwrap();
        let p = st.pose(e.frame).unwrap().to_isometry();
        let dp = target - p.translation.vector;
        let dr = (start.rotation * p.rotation.inverse()).scaled_axis();
        let err = DVector::from_vec(vec![dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]);
        if err.norm() < 1e-10 {
            break;
        }
        model.frame_jacobian(&st, e.frame, &mut jac).unwrap();
        let j = DMatrix::from_fn(6, group.dofs.len(), |r, c| jac[(r, group.dofs[c])]);
        let a = &j * j.transpose() + DMatrix::identity(6, 6) * 1e-6;
        let dq = j.transpose() * a.try_inverse().unwrap() * err;
        for (c, &k) in group.dofs.iter().enumerate() {
            q[k] += dq[c];
        }
    }
    let names: Vec<String> = group
        .dofs
        .iter()
        .map(|&k| model.dofs()[k].name.clone())
        .collect();
    let cmd = joint_command_t {
        utime: 0,
        plan_id: "test".into(),
        num_joints: names.len() as i32,
        positions: group.dofs.iter().map(|&k| q[k]).collect(),
        max_velocity: vec![0.0; names.len()],
        joint_names: names,
        ..Default::default()
    };
    sim.command_joints(&cmd).unwrap();
    for _ in 0..2000 {
        sim.step(DT).unwrap();
        if sim.setpoint() == sim.target() {
            break;
        }
    }
}

fn f32v(v: &[f32]) -> Vector3<f64> {
    Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

#[test]
fn tool_pressed_1cm_into_the_table_reads_the_series_stiffness_force() {
    let cfg = ContactConfig::default();
    let (k_arm, k_table) = (cfg.arm.stiffness_n_per_m, cfg.table.stiffness_n_per_m);
    let series = k_arm * k_table / (k_arm + k_table);
    let mut s = sim("dual_arm", "pick_drop");
    s.set_contact(cfg).unwrap();
    let start = s.effector_pose("right").unwrap().translation.vector;
    assert!(
        (cfg.table.x[0]..=cfg.table.x[1]).contains(&start.x),
        "the right tool at nominal is over the table's extent: {start:?}"
    );
    // The table 5 mm below the tool, which is then commanded 15 mm down: 1 cm into it.
    let table_z = start.z - 0.005;
    s.scene_mut().table_z = Some(table_z);
    let left_free = s.effector_pose("left").unwrap().translation.vector;
    step_n(&mut s, 10);
    assert_eq!(s.wrench("right").unwrap().force, Vector3::zeros());
    shift_setpoint(&mut s, "right", Vector3::new(0.0, 0.0, -0.015));
    step_n(&mut s, 100);
    let w = s.wrench("right").unwrap();
    let want = 0.01 * series;
    assert!(
        (w.force.z - want).abs() < 2e-3 * want,
        "force {:?}, want {want} N",
        w.force
    );
    assert!(w.force.xy().norm() < 1e-9 && w.torque.norm() < 1e-9);
    assert_eq!(w.contacts, 1);
    // The tool is in the table by force / k_table.
    let now = s.effector_pose("right").unwrap().translation.vector;
    let depth = table_z - now.z;
    assert!((depth - w.force.z / k_table).abs() < 2e-5, "depth {depth}");
    assert!(
        (now.xy() - start.xy()).norm() < 1e-3,
        "{now:?} vs {start:?}"
    );
    // The robot state reports it in the right hand; the left hand, at its own height, reads
    // its own series force (or zero above the table).
    let ft = s.robot_state().force_torque;
    assert!((f32v(&ft.r_hand_force) - w.force).norm() < 1e-4);
    let left_want = (table_z - left_free.z).max(0.0) * series;
    assert!(
        (f32v(&ft.l_hand_force).z as f64 - left_want).abs() < 1e-3 * left_want.max(1.0),
        "left {:?} want {left_want}",
        ft.l_hand_force
    );
    // The encoders show the deflection: the joints are off the setpoint.
    assert!(s.q() != s.setpoint());
    // Lifting the tool 2 cm: free again, zero force, the tool where its setpoint puts it.
    shift_setpoint(&mut s, "right", Vector3::new(0.0, 0.0, 0.02));
    step_n(&mut s, 50);
    assert_eq!(s.wrench("right").unwrap().force, Vector3::zeros());
    let up = s.effector_pose("right").unwrap().translation.vector;
    assert!((up.z - (start.z + 0.005)).abs() < 1e-5, "{up:?}");
}

#[test]
fn no_contact_reads_zero_in_every_scene() {
    for scene in ["pick_drop", "extract", "door_button", "tray"] {
        for robot in ["dual_arm", "iiwa14"] {
            let mut s = sim(robot, scene);
            let before: Vec<Isometry3<f64>> = s
                .robot()
                .end_effectors
                .iter()
                .map(|e| s.effector_pose(&e.name).unwrap())
                .collect();
            s.set_contact(ContactConfig::default()).unwrap();
            step_n(&mut s, 50);
            let ft = s.robot_state().force_torque;
            for v in [
                &ft.l_hand_force,
                &ft.r_hand_force,
                &ft.l_hand_torque,
                &ft.r_hand_torque,
            ] {
                assert_eq!(f32v(v), Vector3::zeros(), "{robot} in {scene}");
            }
            for (e, b) in s.robot().end_effectors.iter().zip(&before) {
                assert_eq!(s.effector_pose(&e.name).unwrap(), *b, "{robot} {scene}");
            }
        }
    }
}

/// The extract scene with the cylinder in the right hand (grasped at its centre) and the box's
/// bore around it, `offset` from coaxial along base y; no table.
fn cylinder_in_bore(offset: f64) -> Sim {
    let mut s = sim("dual_arm", "extract");
    s.scene_mut().table_z = None;
    let tcp = s.effector_pose("right").unwrap().translation.vector;
    s.set_object_pose(
        "cylinder",
        Isometry3::from_parts(Translation3::from(tcp), UnitQuaternion::identity()),
    );
    let b = s.object_pose("box").unwrap();
    s.set_object_pose(
        "box",
        Isometry3::from_parts(
            Translation3::new(tcp.x, tcp.y + offset, tcp.z - 0.02),
            b.rotation,
        ),
    );
    gripper(&mut s, "right", true);
    assert_eq!(s.held_by("cylinder"), vec!["right".to_string()]);
    s.set_contact(ContactConfig::default()).unwrap();
    s
}

#[test]
fn held_cylinder_pushed_sideways_in_its_bore_reads_a_lateral_force() {
    let cfg = ContactConfig::default();
    let (k_arm, k_wall) = (cfg.arm.stiffness_n_per_m, cfg.bore_wall.stiffness_n_per_m);
    // Coaxial: 1 cm clearance all round, nothing touches.
    let mut s = cylinder_in_bore(0.0);
    step_n(&mut s, 50);
    let w = s.wrench("right").unwrap();
    assert_eq!((w.force, w.contacts), (Vector3::zeros(), 0));
    // The bore 1.5 cm off along +y: the cylinder's near side is 5 mm into the wall along its
    // whole length in the bore (two contacts, bottom and mouth), which pushes it towards +y.
    let mut s = cylinder_in_bore(0.015);
    let free_pose = s.effector_pose("right").unwrap();
    let free = free_pose.translation.vector;
    step_n(&mut s, 100);
    let w = s.wrench("right").unwrap();
    let want = 0.005 * k_arm * 2.0 * k_wall / (k_arm + 2.0 * k_wall);
    assert_eq!(w.contacts, 2, "{w:?}");
    assert!(
        (w.force.y - want).abs() < 1e-3 * want,
        "force {:?}, want {want} N along +y",
        w.force
    );
    assert!(w.force.x.abs() < 1e-6 && w.force.z.abs() < 1e-6, "{w:?}");
    // The two contacts sit at different heights about the grasp: a torque about base x.
    assert!(w.torque.x.abs() > 0.01, "{w:?}");
    let moved = s.effector_pose("right").unwrap().translation.vector - free;
    assert!((moved.y - want / k_arm).abs() < 1e-6, "moved {moved:?}");
    // The deflection translates the hand without turning it, so the cylinder is exactly
    // force / (2 k_wall) into the wall: the extraction check sees the touch.
    let turned = s
        .effector_pose("right")
        .unwrap()
        .rotation
        .angle_to(&free_pose.rotation);
    assert!(turned < 1e-9, "turned {turned} rad");
    let c = s.object_pose("cylinder").unwrap().translation.vector;
    let b = s.object_pose("box").unwrap().translation.vector;
    let offset = (c - b).xy().norm();
    assert!(
        (offset - 0.01 - want / (2.0 * k_wall)).abs() < 1e-7,
        "axis offset {offset}"
    );
    // And it is reported by the right hand.
    let ft = s.robot_state().force_torque;
    assert!((f32v(&ft.r_hand_force).y - want).abs() < 1e-3 * want);
}

#[test]
fn cylinder_lowered_onto_the_hole_edge_stands_on_it() {
    let cfg = ContactConfig::default();
    let (k_arm, k_edge) = (cfg.arm.stiffness_n_per_m, cfg.hole_edge.stiffness_n_per_m);
    // The bore 3 cm off: the cylinder (radius 3 cm, hole 4 cm) overlaps the face by 2 cm.
    // Put the box so the mouth is 5 mm above the cylinder's bottom.
    let mut s = sim("dual_arm", "extract");
    s.scene_mut().table_z = None;
    let tcp = s.effector_pose("right").unwrap().translation.vector;
    s.set_object_pose(
        "cylinder",
        Isometry3::from_parts(Translation3::from(tcp), UnitQuaternion::identity()),
    );
    let b = s.object_pose("box").unwrap();
    // cylinder bottom at tcp.z - 0.06; mouth (top_z = 0.05 above the box origin) 5 mm above it
    s.set_object_pose(
        "box",
        Isometry3::from_parts(
            Translation3::new(tcp.x, tcp.y + 0.03, tcp.z - 0.06 + 0.005 - 0.05),
            b.rotation,
        ),
    );
    gripper(&mut s, "right", true);
    s.set_contact(cfg).unwrap();
    step_n(&mut s, 100);
    let w = s.wrench("right").unwrap();
    let want = 0.005 * k_arm * k_edge / (k_arm + k_edge);
    assert_eq!(w.contacts, 1, "{w:?}");
    assert!(
        (w.force.z - want).abs() < 1e-3 * want && w.force.xy().norm() < 1e-6,
        "{w:?} want {want} N up"
    );
}

#[test]
fn a_20n_push_for_half_a_second_deflects_by_force_over_stiffness_and_returns() {
    let k_arm = ContactConfig::default().arm.stiffness_n_per_m;
    let mut s = sim("dual_arm", "pick_drop");
    s.add_push(Push::parse("right:0,20,0:1.0:0.5").unwrap())
        .unwrap();
    assert!(matches!(
        s.add_push(Push::parse("nose:0,20,0:1.0:0.5").unwrap()),
        Err(SimError::PushEffector { .. })
    ));
    let free = s.effector_pose("right").unwrap().translation.vector;
    let left = s.effector_pose("left").unwrap();
    step_n(&mut s, 99); // t = 0.99 s
    assert_eq!(s.effector_pose("right").unwrap().translation.vector, free);
    step_n(&mut s, 50); // t = 1.49 s: pushed for 0.49 s, 24 time constants
    let w = s.wrench("right").unwrap();
    let moved = s.effector_pose("right").unwrap().translation.vector - free;
    assert!(
        (moved - Vector3::new(0.0, 20.0 / k_arm, 0.0)).norm() < 1e-4,
        "moved {moved:?}, want {} m along y",
        20.0 / k_arm
    );
    assert!((w.force - Vector3::new(0.0, 20.0, 0.0)).norm() < 1e-9);
    let ft = s.robot_state().force_torque;
    assert!((f32v(&ft.r_hand_force).y - 20.0).abs() < 1e-4);
    assert_eq!(s.effector_pose("left").unwrap(), left);
    step_n(&mut s, 31); // t = 1.80 s, released at 1.5 s
    let back = s.effector_pose("right").unwrap().translation.vector - free;
    assert!(back.norm() < 1e-5, "still off by {back:?}");
    assert_eq!(s.wrench("right").unwrap().force, Vector3::zeros());
    // A reset restarts the push's clock.
    s.reset(None, true, "again").unwrap();
    step_n(&mut s, 120);
    assert!(s.wrench("right").unwrap().force.y == 20.0);
}

#[test]
fn push_against_the_table_shares_the_load() {
    // Pushing the tool down onto the table: the table takes k_t / (k_arm + k_t) of it.
    let cfg = ContactConfig::default();
    let mut s = sim("dual_arm", "pick_drop");
    s.set_contact(cfg).unwrap();
    let free = s.effector_pose("right").unwrap().translation.vector;
    s.scene_mut().table_z = Some(free.z);
    s.add_push(Push::parse("right:0,0,-30:0:5").unwrap())
        .unwrap();
    step_n(&mut s, 100);
    let w = s.wrench("right").unwrap();
    let (k, kt) = (cfg.arm.stiffness_n_per_m, cfg.table.stiffness_n_per_m);
    // measured = push + table = -30 + 30 kt / (k + kt)
    let want = -30.0 + 30.0 * kt / (k + kt);
    assert!((w.force.z - want).abs() < 1e-6, "{w:?} want {want}");
}

#[test]
fn calibration_error_moves_the_tool_off_the_urdf_fk_of_the_reported_joints() {
    let robot = Robot::load("dual_arm").unwrap();
    let tool_fk = |s: &Sim, eff: &str| {
        // FK of the URDF at the reported joints (all joints of dual_arm are reported).
        let rs = s.robot_state();
        let model = &s.robot().model;
        let mut q = s.q().to_vec();
        for (n, v) in rs.joint_name.iter().zip(&rs.joint_position) {
            q[model.dof_index(n).unwrap()] = *v as f64;
        }
        let mut st = model.new_state();
        model.forward_kinematics(&q, &mut st).unwrap();
        let e = s.robot().end_effector(eff).unwrap();
        (st.pose(e.frame).unwrap().to_isometry(), st)
    };
    for (spec, nonzero) in [("5:5", true), ("0:0", false), ("none", false)] {
        let mut s = Sim::new(
            robot.clone(),
            apprentice_sim::scene::load("pick_drop").unwrap(),
            SimConfig {
                seed: 4,
                ..SimConfig::default()
            },
        )
        .unwrap();
        let model = CalibrationModel::parse(spec).unwrap();
        s.set_calibration(model).unwrap();
        step_n(&mut s, 10);
        for eff in ["left", "right"] {
            let (fk, st) = tool_fk(&s, eff);
            let real = s.effector_pose(eff).unwrap();
            let off = (real.translation.vector - fk.translation.vector).norm();
            let bound =
                first_order_bound(&robot, &st, robot.end_effector(eff).unwrap().frame, model);
            if nonzero {
                // 7-8 joints x (5 mm + 5 mrad x lever): several mm, within the bound.
                assert!(
                    off > 1e-3 && off < 1.05 * bound,
                    "{spec} {eff}: {off} m, bound {bound}"
                );
            } else {
                // f32 joint positions: FK of them matches to float precision.
                assert!(off < 1e-5, "{spec} {eff}: {off}");
            }
        }
        if !nonzero {
            // Off: exactly the URDF (the sim's own joints, no f32 rounding).
            let mut st = s.robot().model.new_state();
            s.robot().model.forward_kinematics(s.q(), &mut st).unwrap();
            let e = s.robot().end_effector("right").unwrap();
            let p = st.pose(e.frame).unwrap().to_isometry();
            assert_eq!(
                s.effector_pose("right").unwrap().translation.vector,
                p.translation.vector
            );
        }
    }
    // Same seed, same arm; another seed, another arm.
    let offset = |seed: u64| {
        let mut s = Sim::new(
            robot.clone(),
            apprentice_sim::scene::load("pick_drop").unwrap(),
            SimConfig {
                seed,
                ..SimConfig::default()
            },
        )
        .unwrap();
        s.set_calibration(CalibrationModel::Offsets { mm: 5.0, mrad: 5.0 })
            .unwrap();
        s.effector_pose("right").unwrap().translation.vector
    };
    assert_eq!(offset(4), offset(4));
    assert!((offset(4) - offset(5)).norm() > 1e-4);
}

#[test]
fn tool_pushed_into_the_closed_door_reads_the_door_spring() {
    let cfg = ContactConfig::default();
    let (k_arm, k_door) = (cfg.arm.stiffness_n_per_m, cfg.door.stiffness_n_per_m);
    let mut s = sim("dual_arm", "door_button");
    s.scene_mut().table_z = None;
    let tcp = s.effector_pose("right").unwrap().translation.vector;
    // The door (2 cm thick along its x, face at x = 0, panel behind it towards -x) turned to
    // face -x and placed so the tool point is 5 mm behind the face: the nearest face is the
    // front one, whose outward normal is base -x after the turn.
    let door = s.scene().object("door").unwrap().clone();
    let vis = Vector3::from(door.visual_offset);
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI);
    // tool at door-local (-0.005, 0.225, 0): 5 mm inside the front face, mid-panel
    let local = Vector3::new(-0.005, vis.y, 0.0);
    let origin = tcp - rot * local;
    s.set_object_pose(
        "door",
        Isometry3::from_parts(Translation3::from(origin), rot),
    );
    s.set_contact(cfg).unwrap();
    step_n(&mut s, 100);
    let w = s.wrench("right").unwrap();
    let want = 0.005 * k_arm * k_door / (k_arm + k_door);
    assert_eq!(w.contacts, 1, "{w:?}");
    assert!(
        (w.force - Vector3::new(-want, 0.0, 0.0)).norm() < 2e-3 * want,
        "{w:?} want {want} N along -x"
    );
    // Opened out of the way (90 degrees about its hinge): nothing.
    assert!(s.set_door_angle("door", std::f64::consts::FRAC_PI_2));
    step_n(&mut s, 50);
    assert_eq!(s.wrench("right").unwrap().force, Vector3::zeros());
}

#[test]
fn the_service_publishes_the_wrench_in_est_robot_state() {
    use apprentice_lcm::Message;
    use apprentice_lcmtypes::bot_core::robot_state_t;
    use apprentice_service::ManualClock;
    use apprentice_sim::service::{Rates, SimService};
    let mut s = sim("dual_arm", "pick_drop");
    s.add_push(Push::parse("left:0,0,-12.5:0.2:1").unwrap())
        .unwrap();
    let mut svc = SimService::new(
        s,
        Rates {
            rate_hz: 100.0,
            camera_hz: 0.0,
            scene_hz: 10.0,
            speed: 1.0,
        },
        std::sync::Arc::new(ManualClock::new(0)),
    )
    .unwrap();
    let mut last = None;
    for _ in 0..50 {
        last = Some(svc.tick().unwrap().robot_state);
    }
    // What goes on the wire decodes to the push in the left hand, nothing in the right.
    let bytes = last.unwrap().encode().unwrap();
    let rs = robot_state_t::decode(&bytes).unwrap();
    assert_eq!(rs.force_torque.l_hand_force, vec![0.0, 0.0, -12.5]);
    assert_eq!(rs.force_torque.r_hand_force, vec![0.0, 0.0, 0.0]);
    assert_eq!(rs.force_torque.l_hand_torque, vec![0.0, 0.0, 0.0]);
}

/// iiwa14 holding the `ppca_insert` peg (tip 10 cm along the flange's z axis), the plate's
/// hole axis along the peg's, its face 1 mm beyond the tip and its axis `offset` to the side;
/// `chamfer` replaces the scene's 5 mm. Returns the sim and the flange's z axis (the peg's
/// "down").
fn peg_over_hole(offset: f64, chamfer: f64) -> (Sim, Vector3<f64>, Isometry3<f64>) {
    let mut s = sim("iiwa14", "ppca_insert");
    s.set_contact(ContactConfig::default()).unwrap();
    step_n(&mut s, 5);
    let flange = s.effector_pose("flange").unwrap();
    s.set_object_pose("peg", flange * Isometry3::translation(0.0, 0.0, 0.05));
    gripper(&mut s, "flange", true);
    assert_eq!(s.held_by("peg"), vec!["flange".to_string()]);
    let down = flange.rotation * Vector3::z();
    let side = flange.rotation * Vector3::x();
    let tip = flange.translation.vector + down * 0.10;
    let face = tip + down * 0.001 + side * offset;
    // Plate frame: z against the peg's down, origin 25 mm below its face.
    let rot = flange.rotation * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let plate = Isometry3::from_parts(Translation3::from(face + down * 0.025), rot);
    s.set_object_pose("plate", plate);
    s.scene_mut().objects[0]
        .container
        .as_mut()
        .unwrap()
        .chamfer_m = chamfer;
    step_n(&mut s, 5);
    assert_eq!(s.wrench("flange").unwrap().contacts, 0);
    (s, down, plate)
}

/// The flange's setpoint moved `metres` along `down` in 0.5 mm steps (a controller's pace: a
/// whole centimetre in one 10 ms step would jump the edge).
fn press(s: &mut Sim, down: Vector3<f64>, metres: f64) {
    let n = (metres / 0.0005).round() as usize;
    for _ in 0..n {
        shift_setpoint(s, "flange", down * (metres / n as f64));
    }
}

/// The peg's tip in the plate's frame (z up out of the face, 0.025 at the face).
fn tip_in_plate(s: &Sim, plate: &Isometry3<f64>) -> Vector3<f64> {
    let f = s.effector_pose("flange").unwrap();
    let tip = f.translation.vector + f.rotation * Vector3::z() * 0.10;
    (plate.inverse() * nalgebra::Point3::from(tip)).coords
}

#[test]
fn a_peg_3mm_off_the_hole_slides_down_the_chamfer_and_stands_on_a_sharp_edge() {
    // 3 mm off axis, pushed 30 mm along its axis: with the 5 mm 45° chamfer the rim meets the
    // cone, slides towards the axis and the peg goes in (no axial force left: the straight wall
    // only pushes sideways), at most the 1 mm clearance off axis.
    let (mut s, down, plate) = peg_over_hole(0.003, 0.005);
    press(&mut s, down, 0.03);
    step_n(&mut s, 50);
    let t = tip_in_plate(&s, &plate);
    let depth = 0.025 - t.z;
    assert!((depth - 0.029).abs() < 1e-3, "tip {depth} m below the face");
    let off = t.xy().norm();
    assert!(off <= 0.001 + 1e-4, "tip {off} m off the axis");
    let w = s.wrench("flange").unwrap();
    let axial = w.force.dot(&down);
    assert!(axial.abs() < 0.5, "axial force {axial} N");
    // The wall holds the 2 mm of lateral setpoint offset: the arm spring's 2000 N/m x ~2 mm.
    let lateral = (w.force - down * axial).norm();
    assert!((2.0..8.0).contains(&lateral), "lateral {lateral} N");
    // Without the chamfer the same peg stands on the face: the springs in series take the
    // 29 mm of setpoint beyond it, along the axis, and the tip stays at the face.
    let (mut s, down, plate) = peg_over_hole(0.003, 0.0);
    press(&mut s, down, 0.03);
    step_n(&mut s, 50);
    let cfg = ContactConfig::default();
    let series = cfg.arm.stiffness_n_per_m * cfg.hole_edge.stiffness_n_per_m
        / (cfg.arm.stiffness_n_per_m + cfg.hole_edge.stiffness_n_per_m);
    let w = s.wrench("flange").unwrap();
    let axial = -w.force.dot(&down);
    assert!(
        (axial - 0.029 * series).abs() < 0.02 * 0.029 * series,
        "axial {axial} N, want {}",
        0.029 * series
    );
    let t = tip_in_plate(&s, &plate);
    assert!((0.025 - t.z).abs() < 2e-3, "tip at {} m", t.z);
    assert!(
        (t.xy().norm() - 0.003).abs() < 5e-4,
        "off axis {}",
        t.xy().norm()
    );
}
