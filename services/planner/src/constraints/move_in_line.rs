//! Move-in-line: at every knot of the segment the end-effector origin lies within
//! `lateral_tolerance_m` of the straight line from the start to the goal position (a cone on
//! `(I - u uᵀ)(p - a)`), between the two ends (`0 <= u·(p - a) <= L`, which makes the projected
//! distance equal to the kb's clamped one), and, with `orientation_tolerance_rad`, within that
//! angle of the start orientation (a rotation cone).

use apprentice_contract::constraints::Residual;
use apprentice_contract::request::LineRequest;
use apprentice_contract::Pose;
use nalgebra::{DMatrix, DVector, Matrix3};

use super::{rotation_cone, Linearize};
use crate::eval::Lin;
use crate::geom::FrameEval;

/// The site is the effector in the frame the line is given in (the world).
impl Linearize for LineRequest {
    fn name(&self) -> &'static str {
        "move_in_line"
    }

    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        linearize(self, fe)
    }

    /// The kb's clamped distance to the segment and the rotation from the start.
    fn residual_at(&self, fe: &FrameEval) -> Residual {
        self.constraint
            .residual(&self.start, &self.end, &Pose::from_iso(&fe.pose))
    }
}

fn linearize(line: &LineRequest, fe: &FrameEval) -> Vec<Lin> {
    let s = line.start.iso();
    let a = s.translation.vector;
    let ab = line.end.translation() - a;
    let len = ab.norm();
    let p = fe.position();
    let jv = fe.jv();
    let mut out = Vec::new();
    if len > 1e-12 {
        let u = ab / len;
        let proj = Matrix3::identity() - u * u.transpose();
        out.push(Lin::Cone {
            tol: line.constraint.lateral_tolerance_m,
            v: DVector::from_column_slice((proj * (p - a)).as_slice()),
            jac: DMatrix::from_fn(3, 3, |r, c| proj[(r, c)]) * &jv,
        });
        let along = u.dot(&(p - a));
        let grad: DVector<f64> = jv.transpose() * DVector::from_column_slice(u.as_slice());
        out.push(Lin::Ineq {
            g: -along,
            grad: -grad.clone(),
        });
        out.push(Lin::Ineq {
            g: along - len,
            grad,
        });
    } else {
        out.push(super::position_cone(
            fe,
            &a,
            line.constraint.lateral_tolerance_m,
        ));
    }
    if let Some(tol) = line.constraint.orientation_tolerance_rad {
        out.push(rotation_cone(fe, &s.rotation, tol));
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use crate::fixtures;
    use nalgebra::Isometry3;

    fn line() -> LineRequest {
        fixtures::line(0.002, 0.01)
    }

    #[test]
    fn values_match_the_kb_residual() {
        let r = fd::iiwa();
        let q = [0.2, 0.6, 0.1, -1.5, 0.1, 0.9, 0.0];
        let fe = fd::flange_eval(&r, &q);
        let l = line();
        let pieces = l.linearize(&fe);
        let res = l.residual_at(&fe);
        assert_eq!(
            res,
            l.constraint
                .residual(&l.start, &l.end, &Pose::from_iso(&fe.pose))
        );
        // The knot projects inside the segment, so the clamped and projected distances agree.
        assert_eq!(pieces[1].violation() + pieces[2].violation(), 0.0);
        assert!((pieces[0].violation() - res.position_m).abs() < 1e-12);
        assert!((pieces[3].violation() - res.rotation_rad).abs() < 1e-9);
        assert!(res.position_m > 0.01);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = fd::iiwa();
        let q = [0.2, 0.6, 0.1, -1.5, 0.1, 0.9, 0.0];
        let l = line();
        let err = fd::check(
            &r,
            "iiwa_link_ee",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            &q,
            |fe| l.linearize(fe),
        );
        assert!(err < 1e-6, "max error {err}");
    }
}
