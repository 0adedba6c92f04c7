//! The unobservable kinematic calibration error (`--calibration-error MM:MRAD`): the simulated
//! arm is built like the URDF except that the origin of every moving joint (revolute,
//! continuous, prismatic) is off by a seeded rigid offset: a translation of exactly `MM`
//! millimetres in a random direction (in the parent link's frame) and a rotation of exactly
//! `MRAD` milliradians about a random axis (composed after the URDF origin's rotation). The
//! encoders read the true joint angles, so the robot state is exact, but forward kinematics of
//! the URDF puts the tool elsewhere than it is: an error the joint state cannot reveal (unlike
//! the tracking field, which the joint state shows).
//!
//! To first order the tool is off by at most `sum_j (MM + MRAD * |tool - joint_j|)` over the
//! moving joints `j` of its chain ([`first_order_bound`]).

use crate::error::SimError;
use apprentice_robot::{FrameId, KinematicState, Model, Robot};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// ChaCha stream of the calibration offsets (separate from the tracking field's streams, which
/// are the end effector indices, so turning it on changes no other random draw).
pub const STREAM: u64 = 0xCA11B;

/// The `--calibration-error` model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum CalibrationModel {
    /// The arm is the URDF.
    #[default]
    None,
    /// Every moving joint's origin off by `mm` millimetres and `mrad` milliradians.
    Offsets { mm: f64, mrad: f64 },
}

impl CalibrationModel {
    /// `none` | `MM:MRAD` (both finite, >= 0; `0:0` is `None`, the URDF exactly).
    pub fn parse(spec: &str) -> Result<CalibrationModel, SimError> {
        match parse_magnitudes(spec) {
            Ok(None) => Ok(CalibrationModel::None),
            Ok(Some((mm, mrad))) => Ok(CalibrationModel::Offsets { mm, mrad }),
            Err(reason) => Err(SimError::Calibration {
                spec: spec.to_string(),
                reason,
            }),
        }
    }

    pub fn is_none(&self) -> bool {
        *self == CalibrationModel::None
    }
}

/// An error model's two magnitudes, `none` | `A:B` (both finite, >= 0): `None` for `none`, the
/// empty string and `0:0`; otherwise the reason it does not read. Shared by the error models of
/// the experiments (`--calibration-error`, `--perception-noise`).
pub fn parse_magnitudes(spec: &str) -> Result<Option<(f64, f64)>, &'static str> {
    if spec.is_empty() || spec == "none" {
        return Ok(None);
    }
    let parts: Vec<&str> = spec.split(':').collect();
    if parts.len() != 2 {
        return Err("expected two ':'-separated numbers");
    }
    let num = |s: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or("not a finite number >= 0")
    };
    let (a, b) = (num(parts[0])?, num(parts[1])?);
    if a == 0.0 && b == 0.0 {
        return Ok(None);
    }
    Ok(Some((a, b)))
}

/// A direction drawn uniformly on the unit sphere (rejection sampling in the cube).
pub fn random_unit<R: Rng>(rng: &mut R) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The true arm of `robot` under `model` with offsets drawn from `seed`: `None` for
/// [`CalibrationModel::None`]. Same frames and coordinates as `robot.model`, in the same order.
pub fn true_model(
    robot: &Robot,
    model: CalibrationModel,
    seed: u64,
) -> Result<Option<Model>, SimError> {
    let CalibrationModel::Offsets { mm, mrad } = model else {
        return Ok(None);
    };
    let err = |message: String| SimError::Robot {
        robot: robot.name.clone(),
        message,
    };
    let mut urdf = urdf_rs::read_from_string(&robot.urdf).map_err(|e| err(e.to_string()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(STREAM);
    for j in &mut urdf.joints {
        use urdf_rs::JointType as T;
        if !matches!(j.joint_type, T::Revolute | T::Continuous | T::Prismatic) {
            continue;
        }
        let dp = random_unit(&mut rng) * (mm * 1e-3);
        let axis = Unit::new_normalize(random_unit(&mut rng));
        let o = &mut j.origin;
        for (k, v) in o.xyz.0.iter_mut().enumerate() {
            *v += dp[k];
        }
        let r = Rotation3::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2])
            * Rotation3::from_axis_angle(&axis, mrad * 1e-3);
        let (roll, pitch, yaw) = r.euler_angles();
        o.rpy.0 = [roll, pitch, yaw];
    }
    let floating = robot.model.floating_base().is_some();
    let m = Model::from_urdf(&urdf, floating).map_err(|e| err(e.to_string()))?;
    let same = m.frame_count() == robot.model.frame_count()
        && m.frames()
            .iter()
            .zip(robot.model.frames())
            .all(|(a, b)| a.name == b.name)
        && m.dofs()
            .iter()
            .zip(robot.model.dofs())
            .all(|(a, b)| a.name == b.name)
        && m.dof_count() == robot.model.dof_count();
    if !same {
        return Err(err(
            "the calibrated model's frames or coordinates differ from the robot's".into(),
        ));
    }
    Ok(Some(m))
}

/// First-order bound of the tool offset of `frame` at `q` (state `st` of the URDF model): the
/// sum over the moving joints on its chain of `mm + mrad * distance(joint frame, tool)`, metres.
pub fn first_order_bound(
    robot: &Robot,
    st: &KinematicState,
    frame: FrameId,
    model: CalibrationModel,
) -> f64 {
    let CalibrationModel::Offsets { mm, mrad } = model else {
        return 0.0;
    };
    let Ok(tool) = st.translation(frame) else {
        return f64::INFINITY;
    };
    let dofs = robot.model.dofs();
    robot
        .model
        .chain_dofs(frame)
        .iter()
        .filter_map(|&d| st.translation(dofs[d].frame).ok())
        .map(|p| mm * 1e-3 + mrad * 1e-3 * (tool - p).norm())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_models() {
        assert_eq!(
            CalibrationModel::parse("none").unwrap(),
            CalibrationModel::None
        );
        assert_eq!(
            CalibrationModel::parse("5:2.5").unwrap(),
            CalibrationModel::Offsets { mm: 5.0, mrad: 2.5 }
        );
        assert_eq!(
            CalibrationModel::parse("0:0").unwrap(),
            CalibrationModel::None
        );
        for bad in ["5", "5:", "a:1", "-1:1", "1:inf", "1:2:3", "field:1"] {
            assert!(
                matches!(
                    CalibrationModel::parse(bad),
                    Err(SimError::Calibration { .. })
                ),
                "{bad}"
            );
        }
    }
}
