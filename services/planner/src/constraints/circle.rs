//! A frame's origin on a circle about an axis (a hand holding a door on its hinge): with `v` the
//! origin relative to the axis point, `h = a·v` its height along the unit axis `a` and
//! `ρ = ‖v − a h‖` its distance from the axis, the cone `‖(ρ − r, h − h₀)‖ <= tol` (the distance
//! to the circle). `dρ/dp = ŵᵀ` (`ŵ` the unit radial direction), `dh/dp = aᵀ`; on the axis
//! itself (`ρ = 0`, where `ρ` has no gradient) any radial direction is taken.

use apprentice_contract::constraints::Residual;
use apprentice_contract::CircleConstraint;
use nalgebra::{DMatrix, DVector, Vector3};

use super::Linearize;
use crate::eval::Lin;
use crate::geom::FrameEval;

/// The site is the frame in the world.
impl Linearize for CircleConstraint {
    fn name(&self) -> &'static str {
        "circle"
    }

    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        let a = Vector3::from(self.axis).normalize();
        let p = fe.position();
        let v = p - Vector3::from(self.axis_point);
        let w = v - a * a.dot(&v);
        let radial = if w.norm() > 1e-12 {
            w.normalize()
        } else {
            // any direction perpendicular to the axis
            let seed = if a.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            (seed - a * a.dot(&seed)).normalize()
        };
        let (dr, dh) = self.offsets(&p);
        let rows = DMatrix::from_fn(2, 3, |r, c| if r == 0 { radial[c] } else { a[c] });
        vec![Lin::Cone {
            tol: self.tolerance_m,
            v: DVector::from_column_slice(&[dr, dh]),
            jac: rows * fe.jv(),
        }]
    }

    fn residual_at(&self, fe: &FrameEval) -> Residual {
        self.residual(&fe.position())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use nalgebra::Isometry3;

    fn circle(radius_m: f64, height_m: f64) -> CircleConstraint {
        CircleConstraint {
            target_frame: "hinge:door".into(),
            ee_frame: "iiwa_link_ee".into(),
            axis_point: [0.5, -0.2, 0.1],
            axis: [0.0, 0.3, 1.0],
            radius_m,
            height_m,
            tolerance_m: 0.002,
            knots: Vec::new(),
        }
    }

    /// The cone's value is the contract's offsets, so it is violated exactly when the residual
    /// (distance to the circle beyond the tolerance) is not 0, and by as much.
    #[test]
    fn violation_is_the_distance_to_the_circle_beyond_the_tolerance() {
        let r = fd::iiwa();
        let q = [0.3, 0.7, -0.2, -1.2, 0.4, 0.9, 0.1];
        let fe = fd::flange_eval(&r, &q);
        let p = fe.position();
        let on = CircleConstraint::through(
            "hinge:door",
            "iiwa_link_ee",
            [0.5, -0.2, 0.1],
            [0.0, 0.3, 1.0],
            &p,
            0.002,
        );
        assert!(on.radius_m > 0.05, "{}", on.radius_m);
        assert_eq!(on.residual_at(&fe).position_m, 0.0);
        assert!(on.linearize(&fe)[0].violation() < 1e-12);
        // 3 cm further out and 4 cm lower: 5 cm from the circle, 4.8 cm beyond the tolerance.
        let off = circle(on.radius_m - 0.03, on.height_m + 0.04);
        let res = off.residual_at(&fe).position_m;
        assert!((res - 0.048).abs() < 1e-12, "{res}");
        assert!((off.linearize(&fe)[0].violation() - res).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = fd::iiwa();
        let goal = Goal::fixed(Isometry3::identity());
        let q = [0.1, 0.5, 0.3, -1.4, -0.2, 0.6, 0.4];
        let c = circle(0.3, 0.2);
        let err = fd::check(&r, "iiwa_link_ee", &goal, 0.0, &q, |fe| c.linearize(fe));
        assert!(err < 1e-6, "max error {err}");
    }
}
