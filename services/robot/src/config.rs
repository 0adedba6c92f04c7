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
    /// Collision geometry beyond the URDF's, and the allowed-collision list. Default: the URDF's
    /// primitives only, every pair of links checked.
    #[serde(default)]
    pub collision: CollisionConfig,
}

/// `[collision]`: primitives for links whose URDF has none, and the pairs of links that are not
/// checked against each other (written by `apprentice robot collision-setup`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionConfig {
    /// `[[collision.shapes]]`: one primitive on one link, added to the URDF's.
    #[serde(default)]
    pub shapes: Vec<ShapeConfig>,
    /// `[collision] replace_urdf`: links whose URDF primitives are dropped and replaced by their
    /// `[[collision.shapes]]` (for URDF envelopes much larger than the real link). Each must have
    /// at least one TOML shape.
    #[serde(default)]
    pub replace_urdf: Vec<String>,
    /// `[[collision.allowed]]`: pairs of links whose contact is not a collision.
    #[serde(default)]
    pub allowed: Vec<AllowedPairConfig>,
}

/// `[[collision.shapes]]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeConfig {
    /// The link (URDF link name) the shape is fixed to.
    pub link: String,
    /// `box`, `cylinder`, `capsule` or `sphere`.
    pub kind: String,
    /// `box`: `[x, y, z]` edge lengths; `cylinder` and `capsule`: `[radius, length]` (the
    /// capsule's length between its two sphere centres, along z); `sphere`: `[radius]`. Metres.
    pub size: Vec<f64>,
    /// Origin of the shape in link coordinates (as a URDF `<origin xyz>`). Default: 0.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Orientation of the shape in link coordinates (as a URDF `<origin rpy>`). Default: 0.
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// `[[collision.allowed]]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllowedPairConfig {
    pub a: String,
    pub b: String,
    /// Why: `adjacent` (joined by a joint), `always` (in contact in every sampled
    /// configuration), `default` (in contact at the nominal posture), `never` (in contact in
    /// none), or `user`.
    pub reason: String,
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
