//! Quasi-static balance of a legged robot: every support contact (foot) stays at its start pose
//! (position and rotation cones with zero tolerance), and the centre of mass projected on the
//! ground lies inside the support polygon (the convex hull of the feet's sole polygons at the start)
//! shrunk by a margin: one linear inequality `n·c_xy <= b - margin` per hull edge.

pub use apprentice_robot::support::SupportPolygon;
use nalgebra::{DVector, Isometry3, Matrix3xX, Vector3};

use super::{position_cone, rotation_cone};
use crate::eval::Lin;
use crate::geom::FrameEval;

/// One inequality `n·c_xy <= b` per edge of `poly` for the CoM `com` with Jacobian `jcom`
/// (3 x dofs); the pieces get `cols` columns (the extra ones, e.g. a free goal angle, are zero).
pub fn com_inside(
    poly: &SupportPolygon,
    com: &Vector3<f64>,
    jcom: &Matrix3xX<f64>,
    cols: usize,
) -> Vec<Lin> {
    poly.halfplanes
        .iter()
        .map(|(n, b)| {
            let mut grad = DVector::zeros(cols);
            for j in 0..jcom.ncols().min(cols) {
                grad[j] = n.x * jcom[(0, j)] + n.y * jcom[(1, j)];
            }
            Lin::Ineq {
                g: n.x * com.x + n.y * com.y - b,
                grad,
            }
        })
        .collect()
}

/// The foot (`fe` in the world) held at `start`: position and orientation cones of zero radius.
pub fn foot_fixed(fe: &FrameEval, start: &Isometry3<f64>) -> Vec<Lin> {
    vec![
        position_cone(fe, &start.translation.vector, 0.0),
        rotation_cone(fe, &start.rotation, 0.0),
    ]
}

/// Drift of a foot from its start pose: (metres, radians).
pub fn foot_drift(now: &Isometry3<f64>, start: &Isometry3<f64>) -> (f64, f64) {
    (
        (now.translation.vector - start.translation.vector).norm(),
        now.rotation.angle_to(&start.rotation),
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use apprentice_robot::Robot;
    use nalgebra::Vector2;

    #[test]
    fn com_and_foot_jacobians_match_finite_differences() {
        let r = Robot::load("atlas").unwrap();
        let m = &r.model;
        let n = m.dof_count();
        let mut q = r.nominal.clone();
        q[10] += 0.2;
        q[20] -= 0.3;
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
        let eval = |q: &[f64]| {
            let mut st = m.new_state();
            m.forward_kinematics(q, &mut st).unwrap();
            let mut j = Matrix3xX::zeros(n);
            let c = m.com_jacobian(&mut st, &mut j).unwrap();
            com_inside(&poly, &c, &j, n + 1)
        };
        let base = eval(&q);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for j in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            let (p, mm) = (eval(&qp), eval(&qm));
            for i in 0..base.len() {
                let (Lin::Ineq { g: gp, .. }, Lin::Ineq { g: gm, .. }, Lin::Ineq { grad, .. }) =
                    (&p[i], &mm[i], &base[i])
                else {
                    panic!("not an inequality")
                };
                worst = worst.max(((gp - gm) / (2.0 * h) - grad[j]).abs());
            }
        }
        assert!(worst < 1e-6, "com {worst}");
        let start = fd::frame_eval(
            &r,
            "l_foot_sole",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            &r.nominal,
        )
        .pose;
        let err = fd::check(
            &r,
            "l_foot_sole",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            &q,
            |fe| foot_fixed(fe, &start),
        );
        assert!(err < 1e-6, "foot {err}");
    }
}
