//! Robot-side helpers: the full configuration from a robot state, its forward kinematics
//! ([`Measured`]), and the role -> end-effector map of a robot.

use crate::SequencerError;
use apprentice_contract::{EffectorMap, Pose};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::{KinematicState, Robot};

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
    // A floating base's rotation must be a unit quaternion within the contract's tolerance (a
    // zero or 1e-13 one was taken as some rotation, or ignored); fixed-base robots ignore it.
    if robot.model.floating_base().is_some() {
        apprentice_contract::Quat {
            w: r.w,
            x: r.x,
            y: r.y,
            z: r.z,
        }
        .checked()
        .map_err(|e| SequencerError::BadRobotState {
            reason: format!("base rotation: {e}"),
        })?;
    }
    robot
        .model
        .set_floating_base(&mut q, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
        .map_err(bad)?;
    Ok(q)
}

/// A configuration with the forward kinematics of every frame, computed once (when a robot state
/// arrives, or once per planned knot checked): frame poses are then looked up, not recomputed
/// per effector and check.
#[derive(Debug, Clone)]
pub struct Measured {
    q: Vec<f64>,
    fk: KinematicState,
}

impl Measured {
    /// FK of `robot` at `q` (model order).
    pub fn new(robot: &Robot, q: Vec<f64>) -> Result<Measured, SequencerError> {
        let mut fk = robot.model.new_state();
        robot
            .model
            .forward_kinematics(&q, &mut fk)
            .map_err(|e| kinematics(&e))?;
        Ok(Measured { q, fk })
    }

    /// The configuration (model order).
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// World pose of frame `frame` (a URDF link of `robot`, the robot this was computed for).
    pub fn pose(&self, robot: &Robot, frame: &str) -> Result<Pose, SequencerError> {
        let id = robot
            .model
            .frame_id(frame)
            .ok_or_else(|| SequencerError::UnknownFrame {
                frame: frame.to_string(),
            })?;
        let iso = self.fk.pose(id).map_err(|e| kinematics(&e))?.to_isometry();
        Ok(Pose::from_parts(iso.translation.vector, iso.rotation))
    }
}

fn kinematics(e: &dyn std::fmt::Display) -> SequencerError {
    SequencerError::Kinematics {
        message: e.to_string(),
    }
}

/// World pose of frame `frame` at configuration `q` (FK for this one lookup: for several frames
/// of one configuration use [`Measured`]).
pub fn frame_pose(robot: &Robot, frame: &str, q: &[f64]) -> Result<Pose, SequencerError> {
    Measured::new(robot, q.to_vec())?.pose(robot, frame)
}

/// The robot's realisation of the task roles (see [`apprentice_robot::effector_map`]).
pub fn effector_map(robot: &Robot) -> EffectorMap {
    apprentice_robot::effector_map(robot)
}
