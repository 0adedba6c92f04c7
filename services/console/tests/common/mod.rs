//! Fixtures shared by the console's integration tests.
#![allow(dead_code)]
use apprentice_lcmtypes::bot_core::{position_3d_t, quaternion_t, robot_state_t};
use apprentice_robot::Robot;

/// `robot` at its nominal posture, its base (if floating) at the origin turned by the
/// quaternion `base` (w, x, y, z), as the simulator would publish it.
pub fn robot_state(robot: &Robot, base: [f64; 4]) -> robot_state_t {
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    robot_state_t {
        utime: 1,
        pose: position_3d_t {
            rotation: quaternion_t {
                w: base[0],
                x: base[1],
                y: base[2],
                z: base[3],
            },
            ..Default::default()
        },
        num_joints: names.len() as i16,
        joint_position: robot.nominal.iter().map(|v| *v as f32).collect(),
        joint_velocity: vec![0.0; names.len()],
        joint_effort: vec![0.0; names.len()],
        joint_name: names,
        ..Default::default()
    }
}
