//! The robot TOML (`robots/<name>/<name>.toml`): what the URDF does not say.
//!
//! Every table rejects unknown keys. Joint names in `nominal`, `poses`, `velocity_limits`,
//! `joint_groups` and `gripper_joints` are coordinate names (see [`crate::Dof::name`]): the URDF
//! joint name for revolute, continuous and prismatic joints, `floating_base_{x,y,z,roll,pitch,
//! yaw}` for a floating base. The schema, with defaults, is documented in the crate README.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::error::ConfigError;

/// The file as written. [`crate::Robot`] holds the validated, resolved form.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Robot name, as used by `--robot <name>`.
    pub name: String,
    /// One line describing the robot. Default: empty.
    #[serde(default)]
    pub description: String,
    /// URDF file, relative to the TOML file. Default: `<name>.urdf`.
    #[serde(default)]
    pub urdf: Option<String>,
    /// Give the URDF root link a 6-DoF floating joint (`floating_base_{x,y,z,roll,pitch,yaw}`,
    /// first in `q`). Default: false (root link fixed to the world).
    #[serde(default)]
    pub floating_base: bool,
    /// Frame (link) the camera is mounted on. Default: none (a camera fixed in the world).
    #[serde(default)]
    pub camera_mount: Option<String>,
    /// End effectors by name. Default: none.
    #[serde(default)]
    pub end_effectors: BTreeMap<String, EndEffectorConfig>,
    /// Named lists of coordinates, e.g. `left_arm = ["left_iiwa_joint_1", ...]`. Default: none.
    #[serde(default)]
    pub joint_groups: BTreeMap<String, Vec<String>>,
    /// Nominal posture: coordinate -> value. Coordinates not listed are 0 clamped into limits.
    #[serde(default)]
    pub nominal: BTreeMap<String, f64>,
    /// Named postures: name -> (coordinate -> value). Coordinates not listed take the nominal
    /// value. Default: none.
    #[serde(default)]
    pub poses: BTreeMap<String, BTreeMap<String, f64>>,
    /// Velocity limits (rad/s or m/s) that replace the URDF's. Coordinates not listed keep the
    /// URDF limit (infinite when the URDF gives none).
    #[serde(default)]
    pub velocity_limits: BTreeMap<String, f64>,
    /// Support contacts for legged robots (feet), by name. Default: none.
    #[serde(default)]
    pub support_contacts: BTreeMap<String, SupportContactConfig>,
}

/// `[end_effectors.<name>]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffectorConfig {
    /// Tool frame (a URDF link).
    pub frame: String,
    /// Approach direction of the tool, in tool-frame coordinates. Default: `[0, 0, 1]`.
    #[serde(default = "default_approach")]
    pub approach_axis: [f64; 3],
    /// Direction in which the fingers close, in tool-frame coordinates; must be orthogonal to
    /// the approach axis. Default: `[0, 1, 0]`.
    #[serde(default = "default_closing")]
    pub closing_axis: [f64; 3],
    /// Coordinates of the gripper's fingers. Default: none (no actuated gripper).
    #[serde(default)]
    pub gripper_joints: Vec<String>,
    /// Joint group that moves this end effector (a key of `joint_groups`). Default: none.
    #[serde(default)]
    pub group: Option<String>,
}

/// `[support_contacts.<name>]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportContactConfig {
    /// Frame of the contact surface (e.g. a foot sole); its z axis is the outward surface
    /// normal's opposite (pointing up out of the ground when standing).
    pub frame: String,
    /// Vertices `[x, y]` of the convex support polygon in the frame's x-y plane, in
    /// counter-clockwise order seen from +z. At least 3.
    pub polygon: Vec<[f64; 2]>,
}

fn default_approach() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

fn default_closing() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

impl RobotConfig {
    /// Parses the TOML text; unknown keys and wrong types are [`ConfigError::Toml`] errors whose
    /// message names the key.
    pub fn from_toml_str(text: &str) -> Result<RobotConfig, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Toml {
            message: e.to_string(),
        })
    }
}
