//! The camera mount from the robot config: the camera is the robot's `camera_mount` frame (an
//! optical frame: z forward, x right, y down), moved by the robot's joints. Each robot state
//! (bot_core `robot_state_t`) gives the camera pose in the robot base frame by forward
//! kinematics.

use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::{KinematicState, Robot};
use nalgebra::{Isometry3, Translation3};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MountError {
    #[error("robot '{robot}' has no camera_mount frame in its config")]
    NoCameraMount { robot: String },
    #[error("robot state: {field} has {got} entries for num_joints = {num_joints}")]
    Lengths {
        field: &'static str,
        got: usize,
        num_joints: i16,
    },
    #[error("robot state: joint '{joint}' is NaN or infinite")]
    NotFinite { joint: String },
    #[error("robot state names none of the robot's joints (first: '{first}')")]
    NoKnownJoint { first: String },
    #[error("forward kinematics: {0}")]
    Kinematics(String),
    #[error("robot state: base rotation {quat:?} (w, x, y, z) has norm {norm:.6}; a unit quaternion is required (norm 1 within {tolerance})")]
    BaseRotation {
        quat: [f64; 4],
        norm: f64,
        tolerance: f64,
    },
}

pub struct RobotMount {
    robot: Robot,
    state: KinematicState,
    q: Vec<f64>,
}

impl RobotMount {
    pub fn new(robot: Robot) -> Result<RobotMount, MountError> {
        if robot.camera_mount.is_none() {
            return Err(MountError::NoCameraMount {
                robot: robot.name.clone(),
            });
        }
        Ok(RobotMount {
            state: robot.model.new_state(),
            q: robot.nominal.clone(),
            robot,
        })
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The camera pose in the base frame for this robot state. Joints the state does not name
    /// keep their last value (nominal at first); unknown names are ignored.
    pub fn base_from_camera(&mut self, rs: &robot_state_t) -> Result<Isometry3<f64>, MountError> {
        let n = rs.num_joints;
        for (field, got) in [
            ("joint_name", rs.joint_name.len()),
            ("joint_position", rs.joint_position.len()),
        ] {
            if got as i64 != n as i64 {
                return Err(MountError::Lengths {
                    field,
                    got,
                    num_joints: n,
                });
            }
        }
        let model = &self.robot.model;
        let not_finite = |e: apprentice_robot::NonFinite| MountError::NotFinite { joint: e.name };
        // Check the whole state before changing the last good configuration.
        let mut q = self.q.clone();
        let known = model
            .set_named(&mut q, &rs.joint_name, &rs.joint_position)
            .map_err(not_finite)?;
        if known == 0 && !rs.joint_name.is_empty() {
            return Err(MountError::NoKnownJoint {
                first: rs.joint_name[0].clone(),
            });
        }
        let (t, r) = (&rs.pose.translation, &rs.pose.rotation);
        if model.floating_base().is_some() {
            let quat = [r.w, r.x, r.y, r.z];
            let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
            let tolerance = crate::service::QUAT_NORM_TOLERANCE;
            if norm.is_nan() || (norm - 1.0).abs() > tolerance {
                return Err(MountError::BaseRotation {
                    quat,
                    norm,
                    tolerance,
                });
            }
        }
        model
            .set_floating_base(&mut q, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
            .map_err(not_finite)?;
        self.q = q;
        self.robot
            .model
            .forward_kinematics(&self.q, &mut self.state)
            .map_err(|e| MountError::Kinematics(e.to_string()))?;
        let frame = self
            .robot
            .camera_mount
            .ok_or_else(|| MountError::NoCameraMount {
                robot: self.robot.name.clone(),
            })?;
        let p = self
            .state
            .pose(frame)
            .map_err(|e| MountError::Kinematics(e.to_string()))?;
        let iso = p.to_isometry();
        Ok(Isometry3::from_parts(
            Translation3::from(iso.translation.vector),
            iso.rotation,
        ))
    }
}
