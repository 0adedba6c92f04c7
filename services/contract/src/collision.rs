//! Collision avoidance in a plan request ([`CollisionRequest`], `PlanRequest.collision`): the
//! objects of the scene (fixed in the world, or held by a robot link and moving with it), the
//! required clearance, and the contacts a step needs (grasping, pushing the button, the cylinder
//! in its bore), allowed pair by pair and knot by knot rather than by turning collisions off.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// A convex primitive; cylinders and capsules run along their local z axis (as in URDF).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CollisionShape {
    /// Edge lengths (m).
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// `length` between the two sphere centres.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
}

/// One object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CollisionObject {
    /// Its name in the report (`table`, `container`, `cylinder`, ...). Unique in the request.
    pub name: String,
    pub shape: CollisionShape,
    /// The shape's pose: in the world, or in the frame of `attached_to`.
    pub pose: Pose,
    /// A robot link holding the object (it moves with the link; its contact with that link is
    /// allowed). Default: none, fixed in the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attached_to: Option<String>,
}

/// A contact the step needs. `a` and `b` are robot links or object names; a trailing `*` matches
/// every name with that prefix (`left_gripper_*`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AllowedContact {
    pub a: String,
    pub b: String,
    /// Knots (1..num_knots) at which the contact is allowed, and on the motion into each of them
    /// from the knot before. Default: empty, the whole segment.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub knots: Vec<usize>,
}

/// Collision avoidance for one segment: every robot link with geometry and every held object
/// keep `margin_m` from every world object, and (with `self_collision`) the robot's links from
/// each other (the robot's allowed-collision list applies), at every knot and on the motion
/// between knots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CollisionRequest {
    /// Required clearance (m) [0.01].
    #[serde(default = "default_margin")]
    pub margin_m: f64,
    /// Pairs closer than `margin_m` plus this are linearised at an iterate (TrajOpt's check
    /// distance; m) [0.05].
    #[serde(default = "default_check")]
    pub check_distance_m: f64,
    /// Between two knots the motion is checked at interpolated configurations, so many that no
    /// shape moves more than this between two checks (m) [0.01]; 0 checks the knots only.
    #[serde(default = "default_step")]
    pub max_step_m: f64,
    /// Check the robot's links against each other [true].
    #[serde(default = "default_true")]
    pub self_collision: bool,
    #[serde(default)]
    pub objects: Vec<CollisionObject>,
    #[serde(default)]
    pub allowed: Vec<AllowedContact>,
}

fn default_margin() -> f64 {
    0.01
}

fn default_check() -> f64 {
    0.05
}

fn default_step() -> f64 {
    0.01
}

fn default_true() -> bool {
    true
}

impl Default for CollisionRequest {
    fn default() -> Self {
        CollisionRequest {
            margin_m: default_margin(),
            check_distance_m: default_check(),
            max_step_m: default_step(),
            self_collision: true,
            objects: Vec::new(),
            allowed: Vec::new(),
        }
    }
}

impl AllowedContact {
    /// Whether the entry covers the pair (`x`, `y`) in either order.
    pub fn matches(&self, x: &str, y: &str) -> bool {
        let m = |pat: &str, name: &str| match pat.strip_suffix('*') {
            Some(prefix) => name.starts_with(prefix),
            None => pat == name,
        };
        (m(&self.a, x) && m(&self.b, y)) || (m(&self.a, y) && m(&self.b, x))
    }

    /// Whether the entry applies at `knot` (and on the motion into it).
    pub fn at_knot(&self, knot: usize) -> bool {
        self.knots.is_empty() || self.knots.contains(&knot)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn defaults_and_json() {
        let c: CollisionRequest = serde_json::from_str("{}").unwrap();
        assert_eq!(c, CollisionRequest::default());
        assert_eq!(
            (c.margin_m, c.check_distance_m, c.max_step_m),
            (0.01, 0.05, 0.01)
        );
        let o: CollisionObject = serde_json::from_str(
            r#"{"name": "box", "shape": {"kind": "box", "size": [0.1, 0.2, 0.3]},
                "pose": {"position": [0.5, 0, 0.1], "orientation": {"w": 1, "x": 0, "y": 0, "z": 0}}}"#,
        )
        .unwrap();
        assert_eq!(
            o.shape,
            CollisionShape::Box {
                size: [0.1, 0.2, 0.3]
            }
        );
        assert!(
            serde_json::from_str::<CollisionShape>(r#"{"kind": "cone", "radius": 1}"#).is_err()
        );
        assert!(serde_json::from_str::<CollisionRequest>(r#"{"margin": 1}"#).is_err());
    }

    #[test]
    fn allowed_contacts_match_both_orders_prefixes_and_knots() {
        let a = AllowedContact {
            a: "left_gripper_*".into(),
            b: "cylinder".into(),
            knots: vec![3],
        };
        assert!(a.matches("left_gripper_palm", "cylinder"));
        assert!(a.matches("cylinder", "left_gripper_left_finger"));
        assert!(!a.matches("right_gripper_palm", "cylinder"));
        assert!(!a.matches("left_gripper_palm", "container"));
        assert!(a.at_knot(3) && !a.at_knot(2));
    }
}
