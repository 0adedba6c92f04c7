//! Features of a keyframe relative to an object.
//!
//! Each participating end effector's pose is expressed in the object frame. For an object with a
//! rotational symmetry axis `a` the object frame is first *canonicalised*: rotated about `a` so that
//! the first effector lies in the `+u` half-plane (`u` = the object axis closest to x that is
//! perpendicular to `a`) when it is more than `symmetry_radial_m` off the axis, or else so that its
//! approach axis (hand z) points along `-u` when it is more than 60° off the axis; otherwise (hand on
//! the axis and pointing along it, e.g. a top grasp) the perceived frame is kept, whose angle about the
//! axis carries no information. The feature vector is the concatenation of the effectors' positions.

use nalgebra::Vector3;

use crate::KbError;
use apprentice_contract::constraints::Role;
use apprentice_contract::demo::{Keyframe, ObjectState};
use apprentice_contract::pose::{axis_angle, Pose};
use apprentice_contract::ContractError;

/// Relative poses of one keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyframeFeatures {
    /// World pose of the (canonicalised) object frame.
    pub frame: Pose,
    /// Each role's end-effector pose in `frame`, in the order of the roles asked for.
    pub relative: Vec<Pose>,
}

impl KeyframeFeatures {
    /// Concatenated positions (3 per effector).
    pub fn vector(&self) -> Vec<f64> {
        self.relative.iter().flat_map(|p| p.position).collect()
    }
}

/// Two unit vectors `u`, `v` completing `axis` to a right-handed frame (`u` closest to x).
pub fn perpendicular_basis(axis: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = axis.normalize();
    let mut u = Vector3::x() - a * a.x;
    if u.norm() < 1e-6 {
        u = Vector3::y() - a * a.y;
    }
    let u = u.normalize();
    (u, a.cross(&u))
}

/// The canonical object frame for a first-effector pose `ee` (world).
pub fn canonical_frame(object: &ObjectState, ee: &Pose, symmetry_radial_m: f64) -> Pose {
    let Some(axis) = object.symmetry_axis else {
        return object.pose;
    };
    let a = Vector3::from(axis);
    if a.norm() < 1e-9 {
        return object.pose;
    }
    let a = a.normalize();
    let (u, v) = perpendicular_basis(&a);
    let rel = object.pose.relative(ee);
    let p = rel.translation();
    let radial = p - a * p.dot(&a);
    let theta = if radial.norm() > symmetry_radial_m {
        radial.dot(&v).atan2(radial.dot(&u))
    } else {
        let h = rel.rotation() * Vector3::z();
        let proj = h - a * h.dot(&a);
        if proj.norm() > 0.5 {
            (-proj.dot(&v)).atan2(-proj.dot(&u))
        } else {
            0.0
        }
    };
    object.pose.compose(&Pose::from_parts(
        Vector3::zeros(),
        axis_angle(&axis, theta),
    ))
}

/// Features of `kf` relative to object `object` for `roles` (first role drives canonicalisation).
pub fn keyframe_features(
    kf: &Keyframe,
    object: &str,
    roles: &[Role],
    symmetry_radial_m: f64,
) -> Result<KeyframeFeatures, KbError> {
    let obj = kf
        .objects
        .get(object)
        .ok_or_else(|| ContractError::MissingObject {
            demo: String::new(),
            keyframe: 0,
            object: object.to_string(),
        })?;
    let mut poses = Vec::with_capacity(roles.len());
    for role in roles {
        let e = kf
            .effectors
            .get(role)
            .ok_or_else(|| ContractError::MissingEffector {
                demo: String::new(),
                keyframe: 0,
                role: role.clone(),
            })?;
        poses.push(e.pose);
    }
    let frame = match poses.first() {
        Some(first) => canonical_frame(obj, first, symmetry_radial_m),
        None => obj.pose,
    };
    let relative = poses.iter().map(|p| frame.relative(p)).collect();
    Ok(KeyframeFeatures { frame, relative })
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_contract::pose::basis;
    use nalgebra::UnitQuaternion;

    fn cylinder(yaw: f64) -> ObjectState {
        ObjectState {
            object_type: "cylinder".into(),
            pose: Pose::from_parts(Vector3::new(0.5, 0.1, 0.8), axis_angle(&basis(2, 1.0), yaw)),
            symmetry_axis: Some(basis(2, 1.0)),
        }
    }

    #[test]
    fn canonical_frame_puts_offset_effector_on_plus_x() {
        let obj = cylinder(1.3);
        // effector 10 cm from the axis in world direction (-1, 1)/sqrt2, 2 cm up
        let d = Vector3::new(-1.0, 1.0, 0.0).normalize() * 0.1 + Vector3::new(0.0, 0.0, 0.02);
        let ee = Pose::from_parts(obj.pose.translation() + d, UnitQuaternion::identity());
        let frame = canonical_frame(&obj, &ee, 0.015);
        let rel = frame.relative(&ee);
        assert!((rel.position[0] - 0.1).abs() < 1e-9, "{:?}", rel.position);
        assert!(rel.position[1].abs() < 1e-9);
        assert!((rel.position[2] - 0.02).abs() < 1e-9);
    }

    #[test]
    fn canonical_frame_uses_approach_axis_on_the_axis() {
        let obj = cylinder(0.4);
        // at the centre, approach (hand z) pointing along world +y
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::y()).unwrap();
        let ee = Pose::from_parts(obj.pose.translation(), rot);
        let frame = canonical_frame(&obj, &ee, 0.015);
        let hz = frame.relative(&ee).rotation() * Vector3::z();
        assert!((hz - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9, "{hz:?}");
    }
}
