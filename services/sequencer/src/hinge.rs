//! A hand holding a hinged object (a door) turns it about its hinge, and stays on the handle only
//! while it keeps its distance to the hinge axis and its height along it: the circle through the
//! tool point where the gripper closed ([`circle_at_grasp`]), asked of every knot of the step
//! plans while the hand holds it (`PlanRequest.circles`). Without it a pull planned as a chord
//! left the circle by 8 cm in 2 of 10 door-button trials, and the simulator's door slipped out of
//! the hand (2 grasp radii + 2 cm from the handle).

use apprentice_contract::CircleConstraint;
use apprentice_scene::Scene;
use nalgebra::{Isometry3, Point3, Vector3};

/// Distance from the circle a planned knot may have (m): well under the simulator's slip
/// distance (8 cm for the shipped handle), and room for the learned goal of a pull. A pull is
/// learned relative to the hand (its keyframe's pose target, 1 cm, in the frame of the hand at
/// the step's start), so a hand that grasped a few degrees turned from the demo's carries the
/// demonstrated arc tilted: in door-button (seed 0) the second pull's target centre lies
/// 1.3-1.9 cm off the trial's circle, mostly in height (1.1-1.8 cm; the handle is 6 cm tall).
/// At 5 mm the circle and that target did not meet (the step infeasible by 2.7-3.7 mm in 8 of
/// 10 trials).
pub const HINGE_CIRCLE_TOLERANCE_M: f64 = 0.02;

/// The circle about `object`'s hinge (the scene's hinge at the object's world pose `object_pose`)
/// through the world point `tool` of frame `ee_frame`, or None when the object has no hinge or
/// the point is on the axis.
pub fn circle_at_grasp(
    scene: &Scene,
    object: &str,
    object_pose: &Isometry3<f64>,
    ee_frame: &str,
    tool: &Vector3<f64>,
) -> Option<CircleConstraint> {
    let h = scene.object(object)?.hinge?;
    let point = object_pose * Point3::from(h.point);
    let axis = object_pose.rotation * Vector3::from(h.axis);
    if axis.norm() < 1e-9 {
        return None;
    }
    let c = CircleConstraint::through(
        &format!("hinge:{object}"),
        ee_frame,
        [point.x, point.y, point.z],
        [axis.x, axis.y, axis.z],
        tool,
        HINGE_CIRCLE_TOLERANCE_M,
    );
    (c.radius_m > 1e-3).then_some(c)
}

/// The circle `c` (its axis, frames and tolerance) through the world point `tool` instead: its
/// radius and height those of `tool`; None when `tool` is on the axis.
pub fn through(c: &CircleConstraint, tool: &Vector3<f64>) -> Option<CircleConstraint> {
    let mut at = CircleConstraint::through(
        &c.target_frame,
        &c.ee_frame,
        c.axis_point,
        c.axis,
        tool,
        c.tolerance_m,
    );
    at.knots.clone_from(&c.knots);
    (at.radius_m > 1e-3).then_some(at)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use apprentice_scene::Scene;
    use nalgebra::{Translation3, UnitQuaternion};

    fn scene() -> Scene {
        Scene::from_toml_str(
            r#"
tag_size = 0.05
[camera]
width = 640
height = 480
fx = 500.0
fy = 500.0
cx = 320.0
cy = 240.0
[[objects]]
name = "door"
type = "door"
size = [0.02, 0.45, 0.60]
pose = { translation = [0.85, 0.60, 1.0], rpy_deg = [0.0, 0.0, 180.0] }
hinge = { point = [0.0, 0.0, 0.1], axis = [0.0, 0.0, -1.0] }
grasps = [{ name = "handle", point = [0.04, 0.35, 0.0], radius = 0.03 }]
[[objects]]
name = "box"
type = "box"
size = [0.1, 0.1, 0.1]
pose = { translation = [0.5, 0.0, 0.9] }
"#,
            std::path::Path::new("t.toml"),
        )
        .unwrap()
    }

    /// The circle is the hinge's (the object's pose applied to the scene's hinge point and
    /// axis) through the tool point: its radius the point's distance from the axis, its height
    /// its coordinate along the axis from the hinge point.
    #[test]
    fn the_circle_goes_through_the_grasp_about_the_hinge_axis() {
        let s = scene();
        let pose = Isometry3::from_parts(
            Translation3::new(0.85, 0.60, 1.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI),
        );
        // the handle: door-frame (0.04, 0.35, 0) is world (0.81, 0.25, 1.0); 2 cm above it
        let tool = Vector3::new(0.81, 0.25, 1.02);
        let c = circle_at_grasp(&s, "door", &pose, "left_tool", &tool).unwrap();
        assert_eq!(c.target_frame, "hinge:door");
        assert_eq!(c.ee_frame, "left_tool");
        assert!((Vector3::from(c.axis_point) - Vector3::new(0.85, 0.60, 1.1)).norm() < 1e-12);
        assert!((Vector3::from(c.axis) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(
            (c.radius_m - 0.04f64.hypot(0.35)).abs() < 1e-12,
            "{}",
            c.radius_m
        );
        // 2 cm above the handle is 8 cm below the hinge point along -z
        assert!((c.height_m - 0.08).abs() < 1e-12, "{}", c.height_m);
        assert_eq!(c.tolerance_m, HINGE_CIRCLE_TOLERANCE_M);
        assert_eq!(c.residual(&tool).position_m, 0.0);
        // no hinge, no object, a point on the axis: no circle
        assert!(circle_at_grasp(&s, "box", &pose, "left_tool", &tool).is_none());
        assert!(circle_at_grasp(&s, "nothing", &pose, "left_tool", &tool).is_none());
        let on_axis = Vector3::new(0.85, 0.60, 0.9);
        assert!(circle_at_grasp(&s, "door", &pose, "left_tool", &on_axis).is_none());
        // The same circle through a point 3 cm further out and 1 cm lower: the axis kept, the
        // radius and height the point's.
        let out = Vector3::new(0.85, 0.60, 1.01)
            + Vector3::new(-0.04, -0.35, 0.0).normalize() * (c.radius_m + 0.03);
        let moved = through(&c, &out).unwrap();
        assert_eq!((moved.axis_point, moved.axis), (c.axis_point, c.axis));
        assert_eq!(moved.tolerance_m, c.tolerance_m);
        assert!(
            (moved.radius_m - (c.radius_m + 0.03)).abs() < 1e-12,
            "{}",
            moved.radius_m
        );
        assert!((moved.height_m - 0.09).abs() < 1e-12, "{}", moved.height_m);
        assert!(through(&c, &on_axis).is_none());
    }
}
