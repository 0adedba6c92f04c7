//! Task Space Region (Berenson et al. 2011): with `T = origin⁻¹ · E · ee_offset⁻¹` (E in the goal
//! frame), the translation of `T` within `position_bounds_m` and its roll/pitch/yaw (extrinsic
//! x-y-z) within `rpy_bounds_rad`, one linear inequality per finite bound. Free angles (a full
//! `[-π, π]` interval) add nothing.

use apprentice_contract::constraints::{Residual, Tsr};
use apprentice_contract::Pose;
use nalgebra::{DMatrix, DVector, Matrix3};

use super::Linearize;
use crate::eval::Lin;
use crate::geom::{rpy_rate_inv, skew, FrameEval};

/// The site is the end effector in the goal frame.
impl Linearize for Tsr {
    fn name(&self) -> &'static str {
        "tsr"
    }

    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        linearize(self, fe)
    }

    fn residual_at(&self, fe: &FrameEval) -> Residual {
        self.residual(&Pose::from_iso(&fe.pose))
    }
}

fn linearize(c: &Tsr, fe: &FrameEval) -> Vec<Lin> {
    let o = c.origin.iso();
    let x = c.ee_offset.iso();
    let t = o.inverse() * fe.pose * x.inverse();
    let d = t.translation.vector;
    let (r0, r1, r2) = t.rotation.euler_angles();
    let rpy = [r0, r1, r2];
    let ro: Matrix3<f64> = o.rotation.inverse().to_rotation_matrix().into_inner();
    // The point of the effector frame that is T's origin: E · x⁻¹ · 0, offset from E by `arm`.
    let arm = fe.pose.rotation * x.inverse().translation.vector;
    let jv = fe.jv();
    let jw = fe.jw();
    let to_d = |m: Matrix3<f64>| DMatrix::from_fn(3, 3, |r, c| m[(r, c)]);
    let jd = to_d(ro) * (&jv - to_d(skew(&arm)) * &jw);
    let jr = to_d(rpy_rate_inv(&rpy) * ro) * &jw;
    let mut out = Vec::new();
    let mut bound = |val: f64, row: DVector<f64>, lo: f64, hi: f64| {
        if hi.is_finite() {
            out.push(Lin::Ineq {
                g: val - hi,
                grad: row.clone(),
            });
        }
        if lo.is_finite() {
            out.push(Lin::Ineq {
                g: lo - val,
                grad: -row,
            });
        }
    };
    for i in 0..3 {
        let b = c.position_bounds_m[i];
        bound(d[i], jd.row(i).transpose(), b.lo, b.hi);
    }
    for (i, r) in rpy.iter().enumerate() {
        let b = c.rpy_bounds_rad[i];
        if !b.is_free_angle() {
            bound(*r, jr.row(i).transpose(), b.lo, b.hi);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use apprentice_contract::Interval;
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};

    fn tsr() -> Tsr {
        Tsr {
            origin: Pose::from_parts(
                Vector3::new(0.4, 0.0, 0.3),
                UnitQuaternion::from_euler_angles(0.0, 0.3, 0.2),
            ),
            ee_offset: Pose::from_parts(
                Vector3::new(0.0, 0.0, 0.05),
                UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0),
            ),
            position_bounds_m: [
                Interval::symmetric(0.02),
                Interval::symmetric(0.01),
                Interval { lo: 0.0, hi: 0.1 },
            ],
            rpy_bounds_rad: [
                Interval::FREE_ANGLE,
                Interval::symmetric(0.1),
                Interval::symmetric(0.2),
            ],
        }
    }

    #[test]
    fn worst_bound_excess_matches_the_kb_residual_per_axis() {
        let r = fd::iiwa();
        let q = [0.1, 0.5, 0.3, -1.4, -0.2, 0.6, 0.4];
        let fe = fd::flange_eval(&r, &q);
        let c = tsr();
        let l = c.linearize(&fe);
        // 3 position axes x 2 bounds + 2 constrained angles x 2 bounds.
        assert_eq!(l.len(), 10);
        let pos: f64 = l[..6]
            .iter()
            .map(|p| p.violation().powi(2))
            .sum::<f64>()
            .sqrt();
        let rot: f64 = l[6..]
            .iter()
            .map(|p| p.violation().powi(2))
            .sum::<f64>()
            .sqrt();
        let res = c.residual_at(&fe);
        assert_eq!(res, c.residual(&Pose::from_iso(&fe.pose)));
        assert!((pos - res.position_m).abs() < 1e-12, "{pos} {res:?}");
        assert!((rot - res.rotation_rad).abs() < 1e-9, "{rot} {res:?}");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = fd::iiwa();
        let goal = Goal {
            pose: Isometry3::translation(0.0, 0.1, 0.0),
            free_axis: Some(Vector3::x_axis()),
        };
        let q = [0.1, 0.5, 0.3, -1.4, -0.2, 0.6, 0.4];
        let c = tsr();
        let err = fd::check(&r, "iiwa_link_ee", &goal, -0.2, &q, |fe| c.linearize(fe));
        assert!(err < 1e-6, "max error {err}");
    }
}
