//! Plain serde pose type and the few rotation helpers the learner needs.
//!
//! Poses travel between crates and over JSON as [`Pose`] (position + unit quaternion `[w, x, y, z]`);
//! arithmetic is done in nalgebra's `Isometry3`.

use nalgebra::{Isometry3, Quaternion, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform: `position` in metres, `orientation` as a unit quaternion `[w, x, y, z]`.
///
/// Which frame it is expressed in is always stated by the field that holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: [1.0, 0.0, 0.0, 0.0],
    };

    /// Converts to an isometry; the quaternion is normalised (a zero quaternion becomes identity).
    pub fn iso(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.orientation;
        let q = Quaternion::new(w, x, y, z);
        let rot = if q.norm() > 1e-12 {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        };
        let [px, py, pz] = self.position;
        Isometry3::from_parts(Translation3::new(px, py, pz), rot)
    }

    pub fn from_iso(iso: &Isometry3<f64>) -> Pose {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Pose {
            position: [t.x, t.y, t.z],
            orientation: [q.w, q.i, q.j, q.k],
        }
    }

    pub fn from_parts(position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Pose {
        Pose::from_iso(&Isometry3::from_parts(
            Translation3::from(position),
            rotation,
        ))
    }

    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.position)
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.iso().rotation
    }

    /// `self * other` (other expressed in self's frame).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::from_iso(&(self.iso() * other.iso()))
    }

    /// `self⁻¹ * other`: `other` expressed in the frame `self`.
    pub fn relative(&self, other: &Pose) -> Pose {
        Pose::from_iso(&(self.iso().inverse() * other.iso()))
    }

    pub fn inverse(&self) -> Pose {
        Pose::from_iso(&self.iso().inverse())
    }
}

/// Unit basis vector `i` (0 = x, 1 = y, 2 = z) with a sign.
pub fn basis(i: usize, sign: f64) -> [f64; 3] {
    let mut v = [0.0; 3];
    if let Some(c) = v.get_mut(i) {
        *c = sign;
    }
    v
}

/// Rotation by `angle` about the (normalised) `axis`; identity for a zero axis.
pub fn axis_angle(axis: &[f64; 3], angle: f64) -> UnitQuaternion<f64> {
    let v = Vector3::from(*axis);
    if v.norm() < 1e-12 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::from_axis_angle(&Unit::new_normalize(v), angle)
}

/// Angle in radians between two vectors (0 for degenerate input).
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let na = a.norm();
    let nb = b.norm();
    if na < 1e-12 || nb < 1e-12 {
        return 0.0;
    }
    (a.dot(b) / (na * nb)).clamp(-1.0, 1.0).acos()
}

/// Chordal mean of rotations: quaternions sign-aligned to the first, averaged, normalised.
pub fn mean_rotation(rots: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let Some(first) = rots.first() else {
        return UnitQuaternion::identity();
    };
    let mut acc = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for r in rots {
        let q = r.quaternion();
        if q.dot(first.quaternion()) < 0.0 {
            acc -= *q;
        } else {
            acc += *q;
        }
    }
    if acc.norm() < 1e-12 {
        *first
    } else {
        UnitQuaternion::from_quaternion(acc)
    }
}

/// Roll/pitch/yaw (extrinsic x, y, z) of a rotation.
pub fn rpy(r: &UnitQuaternion<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [roll, pitch, yaw]
}

/// Rotation from roll/pitch/yaw (extrinsic x, then y, then z).
pub fn from_rpy(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_then_compose_round_trips() {
        let a = Pose::from_parts(
            Vector3::new(1.0, 2.0, 3.0),
            axis_angle(&[0.0, 0.0, 1.0], 0.7),
        );
        let b = Pose::from_parts(
            Vector3::new(-1.0, 0.5, 0.2),
            axis_angle(&[1.0, 1.0, 0.0], 1.1),
        );
        let back = a.compose(&a.relative(&b));
        for i in 0..3 {
            assert!((back.position[i] - b.position[i]).abs() < 1e-12);
        }
        assert!(back.rotation().angle_to(&b.rotation()) < 1e-12);
    }

    #[test]
    fn rpy_round_trips() {
        let r = from_rpy([0.1, -0.3, 2.0]);
        let v = rpy(&r);
        assert!(
            (v[0] - 0.1).abs() < 1e-12 && (v[1] + 0.3).abs() < 1e-12 && (v[2] - 2.0).abs() < 1e-12
        );
    }

    #[test]
    fn mean_rotation_handles_quaternion_sign() {
        let a = axis_angle(&[0.0, 0.0, 1.0], 0.2);
        let b = UnitQuaternion::new_unchecked(-*axis_angle(&[0.0, 0.0, 1.0], 0.4).quaternion());
        let m = mean_rotation(&[a, b]);
        assert!((m.angle() - 0.3).abs() < 1e-3, "angle {}", m.angle());
    }
}
