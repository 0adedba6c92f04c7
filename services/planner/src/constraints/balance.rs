//! Quasi-static balance of a legged robot: every support contact (foot) stays at its start pose
//! (position and rotation cones with zero tolerance), and the centre of mass projected on the
//! ground lies inside the support polygon (the convex hull of the feet's sole polygons at the start)
//! shrunk by a margin: one linear inequality `n·c_xy <= b - margin` per hull edge.

use nalgebra::{DVector, Isometry3, Matrix3xX, Vector2, Vector3};

use super::{position_cone, rotation_cone};
use crate::eval::Lin;
use crate::geom::FrameEval;

/// `n·x <= b` for each edge, `n` the unit outward normal; already shrunk by the margin.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportPolygon {
    pub halfplanes: Vec<(Vector2<f64>, f64)>,
    /// Hull vertices, counter-clockwise (before shrinking).
    pub hull: Vec<Vector2<f64>>,
    pub margin_m: f64,
}

impl SupportPolygon {
    /// Convex hull (Andrew's monotone chain) of `points`, each edge moved inwards by `margin_m`.
    /// Fewer than three non-collinear points give no halfplanes' interior (`None`).
    pub fn new(points: &[Vector2<f64>], margin_m: f64) -> Option<SupportPolygon> {
        let mut pts: Vec<Vector2<f64>> = points.to_vec();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        pts.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
        if pts.len() < 3 {
            return None;
        }
        let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
            (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
        };
        let mut hull: Vec<Vector2<f64>> = Vec::new();
        for p in &pts {
            while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-15
            {
                hull.pop();
            }
            hull.push(*p);
        }
        let lower = hull.len() + 1;
        for p in pts.iter().rev().skip(1) {
            while hull.len() >= lower
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-15
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
        if hull.len() < 3 {
            return None;
        }
        let mut halfplanes = Vec::with_capacity(hull.len());
        for i in 0..hull.len() {
            let a = hull[i];
            let b = hull[(i + 1) % hull.len()];
            let e = b - a;
            let n = Vector2::new(e.y, -e.x).normalize();
            halfplanes.push((n, n.dot(&a) - margin_m));
        }
        Some(SupportPolygon {
            halfplanes,
            hull,
            margin_m,
        })
    }

    /// How far (m) the point lies outside the shrunk polygon, 0 inside (the largest halfplane
    /// excess: exact outside the faces, a lower bound near vertices).
    pub fn excess(&self, p: &Vector2<f64>) -> f64 {
        self.halfplanes
            .iter()
            .map(|(n, b)| n.dot(p) - b)
            .fold(0.0, f64::max)
    }

    /// One inequality per edge for the CoM `com` with Jacobian `jcom` (3 x dofs); the pieces get
    /// `cols` columns (the extra ones, e.g. a free goal angle, are zero).
    pub fn linearize(&self, com: &Vector3<f64>, jcom: &Matrix3xX<f64>, cols: usize) -> Vec<Lin> {
        self.halfplanes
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

    #[test]
    fn hull_of_two_rectangles_and_margin() {
        // Two 0.2 x 0.1 feet 0.3 apart in y: the hull is 0.2 x 0.4; 8 points, 4 of them inside.
        let mut pts = Vec::new();
        for y0 in [-0.2, 0.1] {
            for (x, y) in [(-0.1, 0.0), (0.1, 0.0), (0.1, 0.1), (-0.1, 0.1)] {
                pts.push(Vector2::new(x, y0 + y));
            }
        }
        let poly = SupportPolygon::new(&pts, 0.02).unwrap();
        assert_eq!(poly.hull.len(), 4);
        assert_eq!(poly.excess(&Vector2::new(0.0, 0.0)), 0.0);
        assert!((poly.excess(&Vector2::new(0.09, 0.0)) - 0.01).abs() < 1e-12);
        assert!((poly.excess(&Vector2::new(0.0, -0.25)) - 0.07).abs() < 1e-12);
        assert!(SupportPolygon::new(&pts[..2], 0.0).is_none());
    }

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
            poly.linearize(&c, &j, n + 1)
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
