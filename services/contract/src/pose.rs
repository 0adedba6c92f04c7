//! Poses and the few rotation helpers every skill family needs.
//!
//! One convention everywhere a person or a peer reads or writes JSON: a [`Pose`] is
//! `{"position": [x, y, z], "orientation": {"w": w, "x": x, "y": y, "z": z}}`, metres and a unit
//! quaternion with *named* components. A quaternion written as an array is refused, because
//! `[w, x, y, z]` and `[x, y, z, w]` (the two orders in use in robotics software) cannot be told
//! apart from the numbers; one whose norm is off by more than [`Quat::NORM_TOLERANCE`] (a zero or
//! 1e-13 quaternion, a typo) is refused too, and one within it is normalised on reading.
//! Arithmetic is done in nalgebra's `Isometry3`.

use std::fmt;

use nalgebra::{Isometry3, Quaternion, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use schemars::JsonSchema;
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

/// A unit quaternion `w + xi + yj + zk` with named components (JSON: `{"w", "x", "y", "z"}`).
///
/// Its norm must be 1 within 0.001 (it is normalised on reading); arrays are refused because
/// their component order is ambiguous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Quat {
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    /// A quaternion read from JSON is accepted when `| |q| - 1 | <= NORM_TOLERANCE`, then normalised.
    /// 0.001 accepts four typed decimals (`0.7071`) and refuses a zero or unnormalised one.
    pub const NORM_TOLERANCE: f64 = 1e-3;

    pub fn norm(&self) -> f64 {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }

    /// The quaternion normalised (unchanged when it is unit to 1e-12), or why it cannot be taken
    /// as a rotation.
    pub fn checked(self) -> Result<Quat, String> {
        let n = self.norm();
        if !n.is_finite() {
            return Err(format!("quaternion {self} is not finite"));
        }
        if (n - 1.0).abs() > Self::NORM_TOLERANCE {
            return Err(format!(
                "quaternion {self} has norm {n:.6}; an orientation must be a unit quaternion (norm 1 within {})",
                Self::NORM_TOLERANCE
            ));
        }
        if (n - 1.0).abs() <= 1e-12 {
            // Unit to rounding: kept bit for bit, so a logged request reads back identical.
            return Ok(self);
        }
        Ok(Quat {
            w: self.w / n,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        })
    }

    pub fn unit(&self) -> UnitQuaternion<f64> {
        let q = Quaternion::new(self.w, self.x, self.y, self.z);
        if q.norm() > 1e-12 {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        }
    }

    pub fn from_unit(q: &UnitQuaternion<f64>) -> Quat {
        Quat {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        }
    }
}

impl fmt::Display for Quat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{{w: {}, x: {}, y: {}, z: {}}}",
            self.w, self.x, self.y, self.z
        )
    }
}

impl<'de> Deserialize<'de> for Quat {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Quat, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Quat;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(r#"a unit quaternion {"w": .., "x": .., "y": .., "z": ..}"#)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, _: A) -> Result<Quat, A::Error> {
                Err(de::Error::custom(
                    r#"a quaternion written as an array is ambiguous ([w, x, y, z] or [x, y, z, w]?): write it as {"w": .., "x": .., "y": .., "z": ..}"#,
                ))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Quat, A::Error> {
                let mut c: [Option<f64>; 4] = [None; 4];
                while let Some(key) = map.next_key::<String>()? {
                    let slot = match key.as_str() {
                        "w" => 0,
                        "x" => 1,
                        "y" => 2,
                        "z" => 3,
                        other => {
                            return Err(de::Error::unknown_field(other, &["w", "x", "y", "z"]));
                        }
                    };
                    if c[slot].is_some() {
                        return Err(de::Error::custom(format!(
                            "quaternion component `{key}` given twice"
                        )));
                    }
                    c[slot] = Some(map.next_value()?);
                }
                let get = |i: usize, name: &'static str| c[i].ok_or(de::Error::missing_field(name));
                Quat {
                    w: get(0, "w")?,
                    x: get(1, "x")?,
                    y: get(2, "y")?,
                    z: get(3, "z")?,
                }
                .checked()
                .map_err(de::Error::custom)
            }
        }
        d.deserialize_any(V)
    }
}

/// A rigid transform: `position` in metres, `orientation` a unit quaternion.
///
/// Which frame it is expressed in is always stated by the field that holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub position: [f64; 3],
    pub orientation: Quat,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: Quat::IDENTITY,
    };

    /// Converts to an isometry (the quaternion normalised; a zero one, which no reader accepts,
    /// becomes the identity).
    pub fn iso(&self) -> Isometry3<f64> {
        let [px, py, pz] = self.position;
        Isometry3::from_parts(Translation3::new(px, py, pz), self.orientation.unit())
    }

    pub fn from_iso(iso: &Isometry3<f64>) -> Pose {
        let t = iso.translation.vector;
        Pose {
            position: [t.x, t.y, t.z],
            orientation: Quat::from_unit(&iso.rotation),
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
        self.orientation.unit()
    }

    /// Every component finite.
    pub fn is_finite(&self) -> bool {
        let q = &self.orientation;
        self.position.iter().all(|v| v.is_finite())
            && [q.w, q.x, q.y, q.z].iter().all(|v| v.is_finite())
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

    #[test]
    fn pose_json_names_the_quaternion_components() {
        let p = Pose::from_parts(
            Vector3::new(0.1, 0.2, 0.3),
            axis_angle(&[0.0, 0.0, 1.0], 1.0),
        );
        let v = serde_json::to_value(p).unwrap();
        let q = &v["orientation"];
        assert!((q["w"].as_f64().unwrap() - 0.5f64.cos()).abs() < 1e-15);
        assert!((q["z"].as_f64().unwrap() - 0.5f64.sin()).abs() < 1e-15);
        assert_eq!(q["x"].as_f64(), Some(0.0));
        let back: Pose = serde_json::from_value(v).unwrap();
        assert!(back.rotation().angle_to(&p.rotation()) < 1e-15);
    }

    #[test]
    fn an_array_quaternion_is_refused_as_ambiguous() {
        let e =
            serde_json::from_str::<Pose>(r#"{"position": [0, 0, 0], "orientation": [0, 0, 0, 1]}"#)
                .unwrap_err()
                .to_string();
        assert!(e.contains("ambiguous"), "{e}");
    }

    #[test]
    fn an_unnormalised_or_zero_quaternion_is_refused_and_a_nearly_unit_one_normalised() {
        for bad in [
            r#"{"w": 0, "x": 0, "y": 0, "z": 0}"#,
            r#"{"w": 1e-13, "x": 0, "y": 0, "z": 0}"#,
            r#"{"w": 1, "x": 1, "y": 0, "z": 0}"#,
        ] {
            let e = serde_json::from_str::<Quat>(bad).unwrap_err().to_string();
            assert!(e.contains("unit quaternion"), "{bad}: {e}");
        }
        let q: Quat =
            serde_json::from_str(r#"{"w": 0.7071, "x": 0, "y": 0, "z": 0.7071}"#).unwrap();
        assert!((q.norm() - 1.0).abs() < 1e-15);
        for bad in [
            r#"{"w": 1, "x": 0, "y": 0}"#,
            r#"{"w": 1, "x": 0, "y": 0, "z": 0, "q": 0}"#,
        ] {
            assert!(serde_json::from_str::<Quat>(bad).is_err(), "{bad}");
        }
    }
}
