//! Task-file validation: unknown keys, out-of-range values and names the robot lacks are refused
//! with the field named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_control::{ControlError, Controller, TaskConfig, TaskError};
use apprentice_robot::Robot;

fn err(text: &str) -> String {
    TaskConfig::from_toml_str(text).unwrap_err().to_string()
}

#[test]
fn unknown_keys_are_refused_with_their_name() {
    let e = err("[limits]\nforce_limit = 3.0\n");
    assert!(e.contains("force_limit"), "{e}");
    let e = err("[[path]]\neffector = \"flange\"\nwaypoints = [[0,0,0],[1,0,0]]\nmax_speed_mps = 0.1\nmax_accel_mps2 = 1.0\nspeed = 2\n");
    assert!(e.contains("speed"), "{e}");
    let e = err("[[nonsense]]\n");
    assert!(e.contains("nonsense"), "{e}");
}

#[test]
fn out_of_range_values_name_the_field() {
    let cases: &[(&str, &str)] = &[
        ("[limits]\nforce_limit_n = -1.0\n", "limits.force_limit_n"),
        ("[limits]\nvelocity_scale = 1.5\n", "limits.velocity_scale"),
        ("[solver]\nmax_iter = 0\n", "solver.max_iter"),
        ("[solver]\njoint_weight = 0.0\n", "solver.joint_weight"),
        ("[solver]\ntube_facets = 3\n", "solver.tube_facets"),
        ("[solver]\ntube_facets = 257\n", "solver.tube_facets"),
        (
            "[[path]]\neffector = \"f\"\nwaypoints = [[0,0,0],[1,0,0]]\nmax_speed_mps = -0.1\nmax_accel_mps2 = 1.0\n",
            "path[0].max_speed_mps",
        ),
        (
            "[[path]]\neffector = \"f\"\nwaypoints = [[0,0,0]]\nmax_speed_mps = 0.1\nmax_accel_mps2 = 1.0\n",
            "path[0].waypoints",
        ),
        (
            "[[path]]\neffector = \"f\"\nwaypoints = [[0,0,0],[0,0,0]]\nmax_speed_mps = 0.1\nmax_accel_mps2 = 1.0\n",
            "path[0].waypoints",
        ),
        (
            "[[admittance]]\neffector = \"f\"\ndirections = [[0,0,1]]\nforce_n = [1.0, 2.0]\ngain_mps_per_n = 0.01\n",
            "admittance[0].force_n",
        ),
        (
            "[[admittance]]\neffector = \"f\"\ndirections = [[0,0,1],[0,1,1]]\nforce_n = [1.0, 2.0]\ngain_mps_per_n = 0.01\n",
            "admittance[0].directions",
        ),
        (
            "[[workspace]]\neffector = \"f\"\nmin = [0,0,1]\nmax = [1,1,1]\n",
            "workspace[0].max",
        ),
        (
            "[[axis_lock]]\neffector = \"f\"\n[axis_lock.constraint]\neffector_axis = [1,0,0]\nframe_axis = [0,0,1]\nrelation = \"parallel\"\ntolerance_rad = 2.0\n",
            "axis_lock[0].constraint.tolerance_rad",
        ),
        (
            "[[line_tube]]\neffector = \"f\"\nstart = [0,0,0]\nend = [0,0,1]\n[line_tube.constraint]\nlateral_tolerance_m = 0.0\n",
            "line_tube[0].constraint.lateral_tolerance_m",
        ),
        (
            "[[orientation]]\neffector = \"f\"\ngain = -2.0\n",
            "orientation[0].gain",
        ),
    ];
    for (text, field) in cases {
        let e = TaskConfig::from_toml_str(text).unwrap_err();
        match &e {
            TaskError::Invalid { field: f, .. } => assert_eq!(f, field, "{text}"),
            other => panic!("{text}: expected Invalid for {field}, got {other}"),
        }
        assert!(e.to_string().contains(field), "{e}");
    }
}

#[test]
fn the_solver_backend_is_one_of_two_names() {
    use apprentice_control::Backend;
    assert_eq!(
        TaskConfig::from_toml_str("").unwrap().solver.backend,
        Backend::ActiveSet
    );
    let t = TaskConfig::from_toml_str("[solver]\nbackend = \"clarabel\"\n").unwrap();
    assert_eq!(t.solver.backend, Backend::Clarabel);
    let e = err("[solver]\nbackend = \"osqp\"\n");
    assert!(
        e.contains("backend") && e.contains("osqp") && e.contains("active_set"),
        "{e}"
    );
}

#[test]
fn a_quaternion_array_is_refused() {
    let e = err("[[orientation]]\neffector = \"f\"\norientation = [1.0, 0.0, 0.0, 0.0]\n");
    assert!(e.contains("ambiguous"), "{e}");
}

#[test]
fn names_the_robot_lacks_are_refused() {
    let robot = Robot::load("iiwa14").unwrap();
    let task = TaskConfig::from_toml_str("[[orientation]]\neffector = \"left\"\n").unwrap();
    let e = Controller::new(&robot, task).err().unwrap();
    match e {
        ControlError::Task(TaskError::Unknown { field, name, robot }) => {
            assert_eq!(
                (field.as_str(), name.as_str(), robot.as_str()),
                ("orientation[0].effector", "left", "iiwa14")
            );
        }
        other => panic!("{other}"),
    }
    let task = TaskConfig::from_toml_str(
        "[limits]\njoints = [\"arm\", \"elbow\"]\n[[orientation]]\neffector = \"flange\"\n",
    )
    .unwrap();
    let e = Controller::new(&robot, task).err().unwrap().to_string();
    assert!(e.contains("limits.joints[1]") && e.contains("elbow"), "{e}");
    // dual_arm: the right arm's effector with only the left arm active.
    let dual = Robot::load("dual_arm").unwrap();
    let task = TaskConfig::from_toml_str(
        "[limits]\njoints = [\"left_arm\"]\n[[target]]\neffector = \"right\"\n",
    )
    .unwrap();
    let e = Controller::new(&dual, task).err().unwrap().to_string();
    assert!(
        e.contains("target[0].effector") && e.contains("none of the active joints"),
        "{e}"
    );
}

#[test]
fn a_task_file_is_read_from_disk_and_a_missing_one_named() {
    let dir = std::env::temp_dir().join(format!("apprentice-control-task-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("task.toml");
    std::fs::write(&p, "[limits]\nforce_limit_n = 25.0\n").unwrap();
    let t = TaskConfig::from_file(&p).unwrap();
    assert_eq!(t.limits.force_limit_n, 25.0);
    let missing = dir.join("nope.toml");
    let e = TaskConfig::from_file(&missing).unwrap_err().to_string();
    assert!(e.contains("nope.toml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
