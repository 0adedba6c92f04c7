//! Every shipped robot loads, and its TOML says what the issue asks for.

use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::{list_robots, resolve_robot, DofKind, Robot};

#[test]
fn every_shipped_robot_loads() {
    let names = list_robots();
    for expected in ["atlas", "dual_arm", "iiwa14", "sawyer"] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} missing from {names:?}"
        );
    }
    for name in &names {
        let robot = Robot::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&robot.name, name);
        let m = &robot.model;
        assert!(m.within_limits(&robot.nominal, 0.0), "{name} nominal");
        for pose in &robot.poses {
            assert!(m.within_limits(&pose.q, 0.0), "{name} pose {}", pose.name);
        }
        assert!(!robot.end_effectors.is_empty(), "{name}");
        assert!(m.total_mass() > 10.0, "{name}");
    }
}

#[test]
fn shipped_robots_have_the_expected_structure() {
    // (name, coordinates, frames, end effectors, support contacts)
    let expected = [
        ("iiwa14", 7, 12, 1, 0),
        ("sawyer", 8, 25, 1, 0),
        ("dual_arm", 19, 34, 2, 0),
        ("atlas", 36, 66, 2, 2),
    ];
    for (name, dofs, frames, ees, contacts) in expected {
        let r = Robot::load(name).unwrap();
        assert_eq!(r.model.dof_count(), dofs, "{name}");
        assert_eq!(r.model.frame_count(), frames, "{name}");
        assert_eq!(r.end_effectors.len(), ees, "{name}");
        assert_eq!(r.support_contacts.len(), contacts, "{name}");
    }
    let dual = Robot::load("dual_arm").unwrap();
    for g in ["left_arm", "right_arm"] {
        assert_eq!(dual.joint_group(g).unwrap().dofs.len(), 7);
    }
    assert_eq!(dual.end_effector("left").unwrap().gripper_dofs.len(), 2);
    let k = dual
        .model
        .dof_index("left_gripper_left_finger_joint")
        .unwrap();
    assert_eq!(dual.model.dofs()[k].kind, DofKind::Prismatic);
    assert!(dual.camera_mount.is_some());
}

#[test]
fn atlas_stands_on_its_soles_at_nominal() {
    let atlas = Robot::load("atlas").unwrap();
    let m = &atlas.model;
    assert_eq!(m.dofs()[0].name, "floating_base_x");
    assert_eq!(m.dofs()[5].name, "floating_base_yaw");
    let mut state = m.new_state();
    // The nominal, the straight legs and the table scenes' start (`over_table`: arms raised).
    for q in [
        &atlas.nominal,
        &atlas.pose("straight_legs").unwrap().q,
        &atlas.pose("over_table").unwrap().q,
    ] {
        m.forward_kinematics(q, &mut state).unwrap();
        // No checked pair of links in contact (the nearest two pairs are 2.3 mm apart).
        let close = atlas.collision.self_contacts(&state, 0.0);
        assert!(
            close.is_empty(),
            "{:?}",
            close
                .iter()
                .map(|(a, b, p)| (a, b, p.distance))
                .collect::<Vec<_>>()
        );
        let mut corners = Vec::new();
        for contact in &atlas.support_contacts {
            let pose = state.pose(contact.frame).unwrap();
            // Sole flat and on the ground.
            assert!((pose.rotation[(2, 2)] - 1.0).abs() < 1e-6);
            assert!(pose.translation.z.abs() < 1e-4, "{}", pose.translation.z);
            for [x, y] in &contact.polygon {
                corners.push(pose.transform_point(&Vector3::new(*x, *y, 0.0)));
            }
        }
        // Centre of mass above the support region (the box around both feet).
        let com = m.center_of_mass(&state).unwrap();
        let (xmin, xmax) = corners
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c.x), b.max(c.x)));
        let (ymin, ymax) = corners
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c.y), b.max(c.y)));
        assert!(
            com.x > xmin && com.x < xmax && com.y > ymin && com.y < ymax,
            "{com:?}"
        );
        assert!(com.z > 0.5, "{com:?}");
    }
}

#[test]
fn nominal_end_effectors_are_where_the_tomls_say() {
    let dual = Robot::load("dual_arm").unwrap();
    let m = &dual.model;
    let mut state = m.new_state();
    m.forward_kinematics(&dual.nominal, &mut state).unwrap();
    for (ee, y) in [("left", 0.25), ("right", -0.25)] {
        let ee = dual.end_effector(ee).unwrap();
        let pose = state.pose(ee.frame).unwrap();
        let p = pose.translation;
        assert!((p - Vector3::new(0.6, y, 0.95)).norm() < 0.05, "{p:?}");
        let approach = pose.rotation * ee.approach_axis;
        assert!(approach.x > 0.4 && approach.z < -0.7, "{approach:?}");
    }
    let iiwa = Robot::load("iiwa14").unwrap();
    let mut state = iiwa.model.new_state();
    iiwa.model
        .forward_kinematics(&iiwa.nominal, &mut state)
        .unwrap();
    let ee = iiwa.end_effector("flange").unwrap();
    let approach = state.pose(ee.frame).unwrap().rotation * ee.approach_axis;
    assert!(approach.z < -0.99, "{approach:?}");
}

#[test]
fn robots_resolve_by_name_directory_or_file() {
    let by_name = resolve_robot("iiwa14").unwrap();
    assert!(by_name.ends_with("iiwa14/iiwa14.toml"));
    let dir = by_name.parent().unwrap();
    assert_eq!(resolve_robot(dir.to_str().unwrap()).unwrap(), by_name);
    assert_eq!(resolve_robot(by_name.to_str().unwrap()).unwrap(), by_name);
    match resolve_robot("no_such_robot") {
        Err(apprentice_robot::RobotError::NotFound { name, searched }) => {
            assert_eq!(name, "no_such_robot");
            // The checkout's robots/, found from the test's working directory.
            assert!(
                searched
                    .iter()
                    .any(|d| d.exists && d.path.join("iiwa14/iiwa14.toml").is_file()),
                "{searched:?}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn robots_dir_env_var_is_searched_first() {
    let tmp = std::env::temp_dir().join(format!("apprentice-robots-{}", std::process::id()));
    let dir = tmp.join("mini");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("mini.urdf"),
        r#"<robot name="mini"><link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link><link name="b"/>
        <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>"#,
    )
    .unwrap();
    std::fs::write(dir.join("mini.toml"), "name = \"mini\"\n").unwrap();
    // Only this test touches the variable, and the other tests resolve shipped names, which the
    // built-in directory still provides.
    std::env::set_var(apprentice_robot::ROBOTS_DIR_ENV, &tmp);
    let robot = Robot::load("mini");
    let listed = list_robots();
    std::env::remove_var(apprentice_robot::ROBOTS_DIR_ENV);
    let _ = std::fs::remove_dir_all(&tmp);
    let robot = robot.unwrap();
    assert_eq!(robot.model.dof_count(), 1);
    assert!(listed.contains(&"mini".to_string()));
    assert!(listed.contains(&"atlas".to_string()));
}

#[test]
fn floating_base_coordinates_are_found_by_name() {
    let atlas = apprentice_robot::Robot::load("atlas").unwrap();
    assert_eq!(atlas.model.floating_base(), Some([0, 1, 2, 3, 4, 5]));
    assert_eq!(atlas.model.dofs()[5].name, "floating_base_yaw");
    let iiwa = apprentice_robot::Robot::load("iiwa14").unwrap();
    assert_eq!(iiwa.model.floating_base(), None);
}

#[test]
fn named_values_and_floating_base_go_into_q_or_nothing_changes() {
    let atlas = apprentice_robot::Robot::load("atlas").unwrap();
    let m = &atlas.model;
    let mut q = atlas.nominal.clone();
    let names = vec!["back_bkz".to_string(), "no_such_joint".to_string()];
    assert_eq!(m.set_named(&mut q, &names, &[0.25f32, 9.0]), Ok(1));
    assert_eq!(q[m.dof_index("back_bkz").unwrap()], 0.25);
    let before = q.clone();
    let err = m
        .set_named(&mut q, &names, &[0.5f32, f32::NAN])
        .unwrap_err();
    assert_eq!(err.name, "no_such_joint");
    assert_eq!(q, before, "nothing written on a NaN");
    let yaw = 0.3f64;
    let quat = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    assert_eq!(m.set_floating_base(&mut q, [1.0, 2.0, 0.9], quat), Ok(true));
    assert_eq!(&q[0..3], &[1.0, 2.0, 0.9]);
    assert!((q[5] - yaw).abs() < 1e-12 && q[3].abs() < 1e-12 && q[4].abs() < 1e-12);
    let before = q.clone();
    assert!(m
        .set_floating_base(&mut q, [f64::NAN, 0.0, 0.0], quat)
        .is_err());
    assert_eq!(q, before);
    // A fixed-base robot ignores the pose, whatever it holds.
    let iiwa = apprentice_robot::Robot::load("iiwa14").unwrap();
    let mut q = iiwa.nominal.clone();
    assert_eq!(
        iiwa.model
            .set_floating_base(&mut q, [f64::NAN; 3], [0.0; 4]),
        Ok(false)
    );
    assert_eq!(q, iiwa.nominal);
}
