//! Quasi-static balance of a legged robot: every support contact (foot) stays at its start pose
//! (position and rotation cones with zero tolerance), and the centre of mass projected on the
//! ground lies inside the support polygon (the convex hull of the feet's sole polygons at the start)
//! shrunk by a margin: one linear inequality `n·c_xy <= b - margin` per hull edge.

use apprentice_contract::constraints::Residual;
pub use apprentice_robot::support::SupportPolygon;
use nalgebra::{DVector, Isometry3, Vector2};

use super::{position_cone, rotation_cone, Linearize};
use crate::eval::Lin;
use crate::geom::FrameEval;

/// A support contact (foot) held at its start pose; the site is the contact frame in the world.
#[derive(Debug, Clone)]
pub struct FootFixed {
    pub start: Isometry3<f64>,
}

impl Linearize for FootFixed {
    fn name(&self) -> &'static str {
        "foot_fixed"
    }

    /// Position and orientation cones of zero radius.
    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        vec![
            position_cone(fe, &self.start.translation.vector, 0.0),
            rotation_cone(fe, &self.start.rotation, 0.0),
        ]
    }

    /// Drift from the start pose (metres, radians).
    fn residual_at(&self, fe: &FrameEval) -> Residual {
        Residual {
            position_m: (fe.pose.translation.vector - self.start.translation.vector).norm(),
            rotation_rad: fe.pose.rotation.angle_to(&self.start.rotation),
        }
    }
}

/// The centre of mass inside `polygon` (already shrunk by the margin); the site is the centre of
/// mass ([`FrameEval::centre_of_mass`]).
#[derive(Debug, Clone)]
pub struct ComSupport {
    pub polygon: SupportPolygon,
}

impl Linearize for ComSupport {
    fn name(&self) -> &'static str {
        "com_support"
    }

    /// One inequality `n·c_xy <= b` per edge, over the site's columns.
    fn linearize(&self, com: &FrameEval) -> Vec<Lin> {
        let c = com.position();
        self.polygon
            .halfplanes
            .iter()
            .map(|(n, b)| {
                let grad = DVector::from_fn(com.cols(), |j, _| {
                    n.x * com.jac[(0, j)] + n.y * com.jac[(1, j)]
                });
                Lin::Ineq {
                    g: n.x * c.x + n.y * c.y - b,
                    grad,
                }
            })
            .collect()
    }

    /// How far the ground projection lies outside the shrunk polygon (m).
    fn residual_at(&self, com: &FrameEval) -> Residual {
        let c = com.position();
        Residual {
            position_m: self.polygon.excess(&Vector2::new(c.x, c.y)),
            rotation_rad: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use apprentice_robot::Robot;
    use nalgebra::Matrix3xX;

    fn atlas_q(r: &Robot) -> Vec<f64> {
        let mut q = r.nominal.clone();
        q[10] += 0.2;
        q[20] -= 0.3;
        q
    }

    /// The centre of mass of `r` at `q` as a site (FK and CoM Jacobian).
    fn com_site(r: &Robot, q: &[f64]) -> FrameEval {
        let m = &r.model;
        let n = m.dof_count();
        let mut st = m.new_state();
        m.forward_kinematics(q, &mut st).unwrap();
        let mut j = Matrix3xX::zeros(n);
        let c = m.com_jacobian(&mut st, &mut j).unwrap();
        FrameEval::centre_of_mass(&c, &j, n + 1)
    }

    #[test]
    fn com_and_foot_jacobians_match_finite_differences() {
        let r = Robot::load("atlas").unwrap();
        let q = atlas_q(&r);
        let poly = SupportPolygon::new(
            &[
                Vector2::new(-0.1, -0.2),
                Vector2::new(0.2, -0.2),
                Vector2::new(0.2, 0.2),
                Vector2::new(-0.1, 0.2),
            ],
            0.01,
        )
        .unwrap();
        let com = ComSupport { polygon: poly };
        let err = fd::check_site(&q, 0.0, |q, _| com_site(&r, q), |s| com.linearize(s));
        assert!(err < 1e-6, "com {err}");
        let start = fd::frame_eval(
            &r,
            "l_foot_sole",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            &r.nominal,
        )
        .pose;
        let foot = FootFixed { start };
        let err = fd::check(
            &r,
            "l_foot_sole",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            &q,
            |fe| foot.linearize(fe),
        );
        assert!(err < 1e-6, "foot {err}");
    }

    /// The CoM's residual is the polygon's excess, which is also its worst halfplane; a foot's is
    /// its drift, zero at the start.
    #[test]
    fn residuals_are_the_excess_and_the_drift() {
        let r = Robot::load("atlas").unwrap();
        let site = com_site(&r, &atlas_q(&r));
        let c = site.position();
        // A polygon 5 cm to the side of the CoM: 5 cm outside.
        let square = |x0: f64| {
            SupportPolygon::new(
                &[
                    Vector2::new(x0, c.y - 0.1),
                    Vector2::new(x0 + 0.2, c.y - 0.1),
                    Vector2::new(x0 + 0.2, c.y + 0.1),
                    Vector2::new(x0, c.y + 0.1),
                ],
                0.0,
            )
            .unwrap()
        };
        let out = ComSupport {
            polygon: square(c.x + 0.05),
        };
        let res = out.residual_at(&site);
        assert!((res.position_m - 0.05).abs() < 1e-12, "{res:?}");
        assert_eq!(res.rotation_rad, 0.0);
        let worst = out
            .linearize(&site)
            .iter()
            .map(Lin::violation)
            .fold(0.0, f64::max);
        assert!((worst - res.position_m).abs() < 1e-12);
        let inside = ComSupport {
            polygon: square(c.x - 0.1),
        };
        assert_eq!(inside.residual_at(&site).position_m, 0.0);
        let world = Goal::fixed(Isometry3::identity());
        let at_start = fd::frame_eval(&r, "r_foot_sole", &world, 0.0, &r.nominal);
        let foot = FootFixed {
            start: at_start.pose,
        };
        assert_eq!(foot.residual_at(&at_start), Residual::default());
        // The floating base 3 cm along x and 0.1 rad about z.
        let mut q = r.nominal.clone();
        q[0] += 0.03;
        q[5] += 0.1;
        let moved = fd::frame_eval(&r, "r_foot_sole", &world, 0.0, &q);
        let drift = foot.residual_at(&moved);
        let d = (moved.pose.translation.vector - at_start.pose.translation.vector).norm();
        assert!(
            d > 0.01 && (drift.position_m - d).abs() < 1e-15,
            "{drift:?}"
        );
        assert!(
            (drift.rotation_rad - moved.pose.rotation.angle_to(&at_start.pose.rotation)).abs()
                < 1e-15
        );
        let names = [foot.name(), inside.name()];
        assert_eq!(names, ["foot_fixed", "com_support"]);
    }
}
