//! `apprentice-robot`: robot models and kinematics.
//!
//! A robot is a URDF (kinematics, limits, inertials) plus a TOML (end effectors, joint groups,
//! postures, camera mount, support contacts), found under `<robots dir>/<name>/` ([`search`]). [`Robot::load`] reads
//! both and checks every TOML reference against the URDF.
//!
//! The kinematics ([`Model`], [`KinematicState`]) evaluate forward kinematics of all frames,
//! 6xN frame Jacobians, the centre of mass and its 3xN Jacobian without allocating, so that a
//! planner can call them in its inner loop:
//!
//! ```
//! use apprentice_robot::{Robot, nalgebra::Matrix6xX};
//! let robot = Robot::load("iiwa14")?;
//! let model = &robot.model;
//! let ee = model.frame_id("iiwa_link_ee").ok_or("no frame")?;
//! let mut state = model.new_state();
//! let mut jac = Matrix6xX::zeros(model.dof_count());
//! model.forward_kinematics(&robot.nominal, &mut state)?;
//! model.frame_jacobian(&state, ee, &mut jac)?;
//! let pose = state.pose(ee)?;
//! assert!(pose.translation.norm() > 0.1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod clearance;
pub mod collision;
mod config;
mod error;
mod kinematics;
mod model;
mod robot;
mod roles;
pub mod search;
pub mod support;

pub use nalgebra;

pub use collision::{CollisionModel, Primitive, Proximity};
pub use config::{
    AllowedPairConfig, CollisionConfig, EndEffectorConfig, RobotConfig, ShapeConfig,
    SupportContactConfig,
};
pub use error::{ConfigError, KinematicsError, ModelError, NonFinite, RobotError};
pub use kinematics::{KinematicState, Pose};
pub use model::{Dof, DofKind, Frame, FrameId, LimitViolation, Model};
pub use robot::{EndEffector, JointGroup, NamedPose, Robot, SupportContact};
pub use roles::effector_map;
pub use search::{
    find_robots, list_robots, resolve_robot, robot_search_dirs, set_robots_dirs, DirSource,
    FoundRobot, RobotsDirArgs, SearchDir, ROBOTS_DIR_ENV,
};
