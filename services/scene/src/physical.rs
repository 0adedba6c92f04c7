//! The physical side of a scene file, read by the simulator: the roles an object plays (grasp
//! regions, container, bore, hinge, button), the thresholds of the success checks, the
//! randomisation groups of a reset, and the renderer's image synthesis.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A region an end effector grasps: the tool point within `radius` of the box
/// `point +- half_lengths` (object frame; zero half-lengths make it a sphere).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspRegion {
    /// Name for messages ("handle", "body", ...). Default "".
    #[serde(default)]
    pub name: String,
    /// Centre in the object frame, metres.
    pub point: [f64; 3],
    /// Metres, per object axis. Default zero.
    #[serde(default)]
    pub half_lengths: [f64; 3],
    /// Metres. The gripper must close with its tool point at most this far from the region.
    pub radius: f64,
}

impl GraspRegion {
    /// Distance from a point in the object frame to the region's core box.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let excess = ((p[k] - self.point[k]).abs() - self.half_lengths[k]).max(0.0);
            d2 += excess * excess;
        }
        d2.sqrt()
    }
}

/// An open-topped container: things released above its opening drop onto its floor.
/// Axis = the object's z axis through its origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContainerConfig {
    /// Inner radius of the opening, metres.
    pub inner_radius: f64,
    /// Inner floor height in the object frame, metres.
    pub floor_z: f64,
    /// Rim height in the object frame, metres.
    pub rim_z: f64,
    /// A 45° chamfer around the mouth, metres (the opening is `inner_radius + chamfer_m` wide at
    /// the rim and narrows to `inner_radius` at `chamfer_m` below it; only the simulator's
    /// contact model reads it). Default 0 (a sharp edge).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub chamfer_m: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A cylindrical bore (the extraction task's box): axis = the object's z axis through its origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoreConfig {
    pub radius: f64,
    /// Height of the bore's mouth in the object frame, metres.
    pub top_z: f64,
    /// A 45° chamfer around the mouth, metres (as [`ContainerConfig::chamfer_m`]). Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub chamfer_m: f64,
}

/// A hinge: the object rotates about `axis` (object frame, at its initial pose) through `point`.
/// Angle 0 = closed (the pose in the file); positive angles open it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HingeConfig {
    #[serde(default)]
    pub point: [f64; 3],
    #[serde(default = "default_hinge_axis")]
    pub axis: [f64; 3],
    /// Default 120.
    #[serde(default = "default_max_angle")]
    pub max_angle_deg: f64,
}

fn default_hinge_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn default_max_angle() -> f64 {
    120.0
}

/// A push button whose face is the object's x = 0 plane, facing +x. It is pressed while a tool
/// point is at `x <= press_x` (and `x >= -0.05`) within `radius` of the x axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButtonConfig {
    /// Metres. Default 0.01.
    #[serde(default = "default_press_x")]
    pub press_x: f64,
    /// Metres. Default 0.03.
    #[serde(default = "default_button_radius")]
    pub radius: f64,
    /// A hinged object in front of the button: pressing registers only once it is open past
    /// `unblocked_angle_deg`. Default none.
    #[serde(default)]
    pub blocked_by: Option<String>,
    /// Default 40.
    #[serde(default = "default_unblocked")]
    pub unblocked_angle_deg: f64,
}

fn default_press_x() -> f64 {
    0.01
}
fn default_button_radius() -> f64 {
    0.03
}
fn default_unblocked() -> f64 {
    40.0
}

/// `[[randomize]]`: objects moved together by one random planar transform at a randomised
/// reset, about the first object's origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomizeGroup {
    pub objects: Vec<String>,
    /// Uniform +- this in x and y, metres. Default 0.05.
    #[serde(default = "default_jitter_m")]
    pub position_m: f64,
    /// Uniform +- this about z, degrees. Default 10.
    #[serde(default = "default_jitter_deg")]
    pub yaw_deg: f64,
}

fn default_jitter_m() -> f64 {
    0.05
}
fn default_jitter_deg() -> f64 {
    10.0
}

/// `[checks]`: thresholds of the physical success checks (every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChecksConfig {
    /// door-button: the door must be open at least this far, degrees [35].
    pub door_open_deg: f64,
    /// tray: lifted at least this far above its start, metres [0.08].
    pub tray_lift_m: f64,
    /// tray: tilt from level never above this while lifted (> 1 cm up), degrees [6].
    pub tray_tilt_deg: f64,
    /// extract: the cylinder's bottom must end at least this far above the bore mouth, m [0.01].
    pub extract_clear_m: f64,
    /// Legged robots (every task): no foot may move more than this from where it stood at the
    /// reset, m [0.005]. (Their centre of mass must also stay over the support polygon.)
    pub foot_drift_m: f64,
    /// pour: the end effector holding the cup ("" = the robot's first).
    pub pour_effector: String,
    /// pour: the cup is upright while this axis of the effector frame is within
    /// `pour_upright_deg` of `pour_upright_direction` [x, as the 2018 config's `"axis": "x"`].
    pub pour_effector_axis: [f64; 3],
    /// pour: where that axis points when the cup is upright, base frame [the 2018 Sawyer
    /// config's `upright_pose` applied to x: (0.0156, -0.0202, 0.9997)].
    pub pour_upright_direction: [f64; 3],
    /// pour: the upright threshold, degrees [20, the 2018 config's].
    pub pour_upright_deg: f64,
    /// pour: "over the plate" = the tool point within this distance (x, y) of the plate's
    /// origin, m [0.10].
    pub pour_over_radius_m: f64,
    /// place: the effector carrying the item ("" = the robot's first).
    pub place_effector: String,
    /// place: the tool point may pass over the obstacle's box below its top only within this
    /// distance (x, y) of the zone's origin (the item is set down there), m [0.10].
    pub place_zone_radius_m: f64,
    /// place: the tool point must end within this height of the zone's origin, m [0.05].
    pub place_height_tolerance_m: f64,
}

impl Default for ChecksConfig {
    fn default() -> Self {
        ChecksConfig {
            door_open_deg: 35.0,
            tray_lift_m: 0.08,
            tray_tilt_deg: 6.0,
            foot_drift_m: 0.005,
            extract_clear_m: 0.01,
            pour_effector: String::new(),
            pour_effector_axis: [1.0, 0.0, 0.0],
            pour_upright_direction: [0.015606, -0.020207, 0.999674],
            pour_upright_deg: 20.0,
            pour_over_radius_m: 0.10,
            place_effector: String::new(),
            place_zone_radius_m: 0.10,
            place_height_tolerance_m: 0.05,
        }
    }
}

/// `[render]`: camera image synthesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Sub-samples per pixel side [2].
    pub supersample: u32,
    /// Gaussian blur sigma, pixels [0].
    pub blur_sigma: f64,
    /// Additive noise sigma, grey levels [0] (seeded by the caller's RNG).
    pub noise_sigma: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            supersample: 2,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grasp_distance_is_to_the_core_box() {
        let g = GraspRegion {
            name: "handle".into(),
            point: [0.0, -0.12, 0.05],
            half_lengths: [0.02, 0.0, 0.0],
            radius: 0.03,
        };
        // Inside the core segment: 0; beyond its end along x: the excess.
        assert_eq!(g.distance(&Vector3::new(0.015, -0.12, 0.05)), 0.0);
        assert!((g.distance(&Vector3::new(0.05, -0.12, 0.05)) - 0.03).abs() < 1e-12);
        assert!((g.distance(&Vector3::new(0.0, -0.08, 0.05)) - 0.04).abs() < 1e-12);
    }
}
