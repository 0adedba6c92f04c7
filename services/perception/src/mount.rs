//! The camera mount from the robot config: the camera is the robot's `camera_mount` frame (an
//! optical frame: z forward, x right, y down), moved by the robot's joints. Each robot state
//! (bot_core `robot_state_t`) gives the camera pose in the robot base frame by forward
//! kinematics.

use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::{KinematicState, Robot};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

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
}

pub struct RobotMount {
    robot: Robot,
    state: KinematicState,
    q: Vec<f64>,
    /// Indices of the six floating-base coordinates (x, y, z, roll, pitch, yaw), if any.
    floating: Option<[usize; 6]>,
}

impl RobotMount {
    pub fn new(robot: Robot) -> Result<RobotMount, MountError> {
        if robot.camera_mount.is_none() {
            return Err(MountError::NoCameraMount {
                robot: robot.name.clone(),
            });
        }
        let floating = robot.model.floating_base();
        Ok(RobotMount {
            state: robot.model.new_state(),
            q: robot.nominal.clone(),
            floating,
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
        let mut known = 0;
        for (name, &v) in rs.joint_name.iter().zip(&rs.joint_position) {
            if !v.is_finite() {
                return Err(MountError::NotFinite {
                    joint: name.clone(),
                });
            }
            if let Some(i) = self.robot.model.dof_index(name) {
                self.q[i] = v as f64;
                known += 1;
            }
        }
        if known == 0 && !rs.joint_name.is_empty() {
            return Err(MountError::NoKnownJoint {
                first: rs.joint_name[0].clone(),
            });
        }
        if let Some(ix) = self.floating {
            let t = &rs.pose.translation;
            let r = &rs.pose.rotation;
            let vals = [t.x, t.y, t.z, r.w, r.x, r.y, r.z];
            if let Some(bad) = vals.iter().position(|v| !v.is_finite()) {
                return Err(MountError::NotFinite {
                    joint: format!("pose[{bad}]"),
                });
            }
            let q = Quaternion::new(r.w, r.x, r.y, r.z);
            if q.norm() > 1e-9 {
                let (roll, pitch, yaw) = UnitQuaternion::from_quaternion(q).euler_angles();
                for (k, v) in ix.iter().zip([t.x, t.y, t.z, roll, pitch, yaw]) {
                    self.q[*k] = v;
                }
            }
        }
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
