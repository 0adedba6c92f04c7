//! Small geometry the task functions need: orthonormal bases, polylines, rotation errors, the
//! trapezoidal speed profile on the path coordinate.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The given directions normalised, followed by unit vectors completing them to a right-handed
/// orthonormal basis of R³; None when two directions are not orthogonal (to 1e-6) or one is zero.
pub fn orthonormal_basis(dirs: &[[f64; 3]]) -> Option<Vec<Vector3<f64>>> {
    let mut out: Vec<Vector3<f64>> = Vec::with_capacity(3);
    for d in dirs {
        let v = Vector3::from(*d);
        let n = v.norm();
        if n.is_nan() || n <= 1e-9 {
            return None;
        }
        let u = v / n;
        if out.iter().any(|o| o.dot(&u).abs() > 1e-6) {
            return None;
        }
        out.push(u);
    }
    if out.len() > 3 {
        return None;
    }
    // Complete with the standard axes least aligned with what is there (Gram-Schmidt).
    for k in 0..3 {
        if out.len() == 3 {
            break;
        }
        let mut e = Vector3::zeros();
        e[k] = 1.0;
        for o in &out {
            e -= *o * o.dot(&e);
        }
        if e.norm() > 0.5 {
            out.push(e.normalize());
        }
    }
    (out.len() == 3).then_some(out)
}

/// A polyline parameterised by arc length.
#[derive(Debug, Clone)]
pub struct Polyline {
    points: Vec<Vector3<f64>>,
    /// Arc length at each point.
    cum: Vec<f64>,
}

impl Polyline {
    /// At least two points, not all equal (checked by the task validation).
    pub fn new(points: &[[f64; 3]]) -> Polyline {
        let points: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::from(*p)).collect();
        let mut cum = Vec::with_capacity(points.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for w in points.windows(2) {
            acc += (w[1] - w[0]).norm();
            cum.push(acc);
        }
        Polyline { points, cum }
    }

    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Point and unit tangent at arc length `s` (clamped to [0, length]).
    pub fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let s = s.clamp(0.0, self.length());
        let mut i = 0;
        // The segment containing s, skipping zero-length ones.
        while i + 2 < self.points.len() && (s > self.cum[i + 1] || self.cum[i + 1] <= self.cum[i]) {
            i += 1;
        }
        let seg = self.cum[i + 1] - self.cum[i];
        let d = self.points[i + 1] - self.points[i];
        if seg <= 1e-12 {
            return (self.points[i], Vector3::x());
        }
        let t = d / seg;
        (self.points[i] + t * (s - self.cum[i]), t)
    }

    /// The segment holding arc length `s` (as [`Polyline::at`] picks it) and the fraction of it
    /// at `s`, in [0, 1].
    pub fn segment_at(&self, s: f64) -> (usize, f64) {
        let s = s.clamp(0.0, self.length());
        let mut i = 0;
        while i + 2 < self.points.len() && (s > self.cum[i + 1] || self.cum[i + 1] <= self.cum[i]) {
            i += 1;
        }
        let seg = self.cum[i + 1] - self.cum[i];
        if seg <= 1e-12 {
            return (i, 1.0);
        }
        (i, ((s - self.cum[i]) / seg).clamp(0.0, 1.0))
    }

    /// Arc length at fraction `a` of segment `i` (the inverse of [`Polyline::segment_at`]).
    pub fn arc_at(&self, i: usize, a: f64) -> f64 {
        let i = i.min(self.cum.len().saturating_sub(2));
        (self.cum[i] + a.clamp(0.0, 1.0) * self.segment_length(i)).clamp(0.0, self.length())
    }

    /// Length of segment `i` (0 beyond the last).
    pub fn segment_length(&self, i: usize) -> f64 {
        match (self.cum.get(i), self.cum.get(i + 1)) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Distance from `p` to the polyline.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.points
            .windows(2)
            .map(|w| {
                let ab = w[1] - w[0];
                let t = if ab.norm_squared() > 1e-18 {
                    ((p - w[0]).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (p - (w[0] + ab * t)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Position-based trapezoidal speed on a path of length `len`: accelerate from `v0` at `a`,
/// cruise at `vmax`, decelerate at `a` to 0 at the end.
pub fn trapezoid_speed(s: f64, len: f64, v0: f64, vmax: f64, a: f64) -> f64 {
    let up = (v0 * v0 + 2.0 * a * s.max(0.0)).sqrt();
    let down = (2.0 * a * (len - s).max(0.0)).sqrt();
    up.min(down).min(vmax)
}

/// The rotation vector `log(R_a R_bᵀ)` (base frame): how far `a` is rotated past `b`.
pub fn rotation_error(a: &Matrix3<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
    let ra = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*a));
    (ra * b.inverse()).scaled_axis()
}

/// Skew-symmetric cross-product matrix.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn basis_completes_and_refuses_oblique() {
        let b = orthonormal_basis(&[[0.0, 0.0, 2.0]]).unwrap();
        assert_eq!(b.len(), 3);
        assert!((b[0] - Vector3::z()).norm() < 1e-12);
        for i in 0..3 {
            for j in 0..3 {
                let d = b[i].dot(&b[j]);
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!(orthonormal_basis(&[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]).is_none());
        assert!(orthonormal_basis(&[[0.0, 0.0, 0.0]]).is_none());
        assert_eq!(orthonormal_basis(&[]).unwrap().len(), 3);
    }

    #[test]
    fn polyline_arc_length() {
        let p = Polyline::new(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]]);
        assert!((p.length() - 3.0).abs() < 1e-12);
        let (x, t) = p.at(2.0);
        assert!((x - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((t - Vector3::y()).norm() < 1e-12);
        let (x, t) = p.at(0.5);
        assert!((x - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        assert!((t - Vector3::x()).norm() < 1e-12);
        assert!((p.distance(&Vector3::new(0.5, 0.3, 0.0)) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn trapezoid_shape() {
        // Long path: start speed, cruise, zero at the end.
        assert!((trapezoid_speed(0.0, 1.0, 0.01, 0.1, 0.5) - 0.01).abs() < 1e-12);
        assert!((trapezoid_speed(0.5, 1.0, 0.01, 0.1, 0.5) - 0.1).abs() < 1e-12);
        assert_eq!(trapezoid_speed(1.0, 1.0, 0.01, 0.1, 0.5), 0.0);
        // Decelerating: sqrt(2 a d) with d = 0.004 -> 0.0632...
        let v = trapezoid_speed(0.996, 1.0, 0.01, 0.1, 0.5);
        assert!((v - (2.0f64 * 0.5 * 0.004).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rotation_error_is_the_relative_rotation_vector() {
        let b = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let delta = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.2));
        let a = (delta * b).to_rotation_matrix().into_inner();
        let e = rotation_error(&a, &b);
        assert!((e - Vector3::new(0.0, 0.0, 0.2)).norm() < 1e-12);
    }
}
