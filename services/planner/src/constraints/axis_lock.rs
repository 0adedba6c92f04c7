//! CAD posture: the effector axis `a = R e` parallel to the frame axis `b` within `tol`, as the
//! cone `‖a - b‖ <= 2 sin(tol / 2)` (exact for unit vectors, and its gradient does not vanish at
//! alignment as `a·b >= cos tol` would), or perpendicular within `tol`, as `|a·b| <= sin tol`
//! (two linear inequalities).

use apprentice_contract::constraints::{AxisLock, AxisRelation, Residual};
use apprentice_contract::Pose;
use nalgebra::{DMatrix, DVector, Vector3};

use super::Linearize;
use crate::eval::Lin;
use crate::geom::{skew, FrameEval};

/// The site is the end effector in the goal frame.
impl Linearize for AxisLock {
    fn name(&self) -> &'static str {
        "axis_lock"
    }

    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        linearize(self, fe)
    }

    fn residual_at(&self, fe: &FrameEval) -> Residual {
        self.residual(&Pose::from_iso(&fe.pose))
    }
}

fn linearize(c: &AxisLock, fe: &FrameEval) -> Vec<Lin> {
    let e = Vector3::from(c.effector_axis).normalize();
    let b = Vector3::from(c.frame_axis).normalize();
    let a = fe.pose.rotation * e;
    let jw = fe.jw();
    match c.relation {
        AxisRelation::Parallel => {
            // da = ω × a = -[a]× ω
            let m = -skew(&a);
            let jac = DMatrix::from_fn(3, 3, |r, c| m[(r, c)]) * jw;
            vec![Lin::Cone {
                tol: 2.0 * (0.5 * c.tolerance_rad).sin(),
                v: DVector::from_column_slice((a - b).as_slice()),
                jac,
            }]
        }
        AxisRelation::Perpendicular => {
            // d(a·b) = (a × b)·ω
            let axb = a.cross(&b);
            let grad: DVector<f64> = jw.transpose() * DVector::from_column_slice(axb.as_slice());
            let s = c.tolerance_rad.sin();
            let ab = a.dot(&b);
            vec![
                Lin::Ineq {
                    g: ab - s,
                    grad: grad.clone(),
                },
                Lin::Ineq {
                    g: -ab - s,
                    grad: -grad,
                },
            ]
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use nalgebra::Isometry3;

    fn lock(rel: AxisRelation) -> AxisLock {
        AxisLock {
            effector_axis: [1.0, 0.0, 0.0],
            frame_axis: [0.0, 0.0, -1.0],
            relation: rel,
            tolerance_rad: 0.05,
        }
    }

    #[test]
    fn satisfied_exactly_when_the_kb_residual_is_zero() {
        let r = fd::iiwa();
        let goal = Goal::fixed(Isometry3::identity());
        for q in [
            [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
            [0.3, 0.2, -0.4, -1.0, 0.5, 0.3, 0.2],
        ] {
            let fe = fd::frame_eval(&r, "iiwa_link_ee", &goal, 0.0, &q);
            for rel in [AxisRelation::Parallel, AxisRelation::Perpendicular] {
                let c = lock(rel);
                let res = c.residual_at(&fe).rotation_rad;
                assert_eq!(res, c.residual(&Pose::from_iso(&fe.pose)).rotation_rad);
                let v: f64 = c.linearize(&fe).iter().map(Lin::violation).sum();
                assert_eq!(res > 1e-9, v > 1e-9, "{rel:?} {res} {v}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = fd::iiwa();
        let goal = Goal {
            pose: Isometry3::rotation(nalgebra::Vector3::new(0.2, 0.1, 0.0)),
            free_axis: Some(nalgebra::Vector3::y_axis()),
        };
        let q = [0.3, 0.2, -0.4, -1.0, 0.5, 0.3, 0.2];
        for rel in [AxisRelation::Parallel, AxisRelation::Perpendicular] {
            let c = lock(rel);
            let err = fd::check(&r, "iiwa_link_ee", &goal, 0.4, &q, |fe| c.linearize(fe));
            assert!(err < 1e-6, "{rel:?} max error {err}");
        }
    }
}
