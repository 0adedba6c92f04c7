//! Robot-side helpers: the full configuration from a robot state, FK of end-effector frames, and
//! the role -> end-effector map of a robot.

use crate::SequencerError;
use apprentice_contract::{EffectorMap, Pose};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;

/// The full configuration (model order) a robot state describes; coordinates it does not name
/// keep their value in `base`.
pub fn full_q(robot: &Robot, rs: &robot_state_t, base: &[f64]) -> Result<Vec<f64>, SequencerError> {
    if rs.joint_name.len() != rs.joint_position.len() {
        return Err(SequencerError::BadRobotState {
            reason: format!(
                "{} names, {} positions",
                rs.joint_name.len(),
                rs.joint_position.len()
            ),
        });
    }
    let bad = |e: apprentice_robot::NonFinite| SequencerError::BadRobotState {
        reason: format!("joint '{}' is {}", e.name, e.value),
    };
    let mut q = base.to_vec();
    robot
        .model
        .set_named(&mut q, &rs.joint_name, &rs.joint_position)
        .map_err(bad)?;
    let (t, r) = (&rs.pose.translation, &rs.pose.rotation);
    robot
        .model
        .set_floating_base(&mut q, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
        .map_err(bad)?;
    Ok(q)
}

/// World pose of frame `frame` at configuration `q`.
pub fn frame_pose(robot: &Robot, frame: &str, q: &[f64]) -> Result<Pose, SequencerError> {
    let m = &robot.model;
    let id = m
        .frame_id(frame)
        .ok_or_else(|| SequencerError::UnknownFrame {
            frame: frame.to_string(),
        })?;
    let mut st = m.new_state();
    let fk = |e: &dyn std::fmt::Display| SequencerError::Kinematics {
        message: e.to_string(),
    };
    m.forward_kinematics(q, &mut st).map_err(|e| fk(&e))?;
    let iso = st.pose(id).map_err(|e| fk(&e))?.to_isometry();
    Ok(Pose::from_parts(iso.translation.vector, iso.rotation))
}

/// The robot's realisation of the task roles (see [`apprentice_robot::effector_map`]).
pub fn effector_map(robot: &Robot) -> EffectorMap {
    apprentice_robot::effector_map(robot)
}
