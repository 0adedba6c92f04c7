//! Rotation helpers for linearising constraints: the rotation-vector logarithm, the inverse of
//! SO(3)'s left Jacobian, the rate matrix of roll/pitch/yaw, and the linearisation of a frame in a
//! reference frame ([`FrameEval`]).

use nalgebra::{DMatrix, Isometry3, Matrix3, Matrix3xX, UnitQuaternion, Vector3};

/// The pose of a robot frame in a reference frame with its Jacobian: a 6 x (dofs + 1) matrix whose
/// rows 0..3 map coordinate rates to the origin's linear velocity and rows 3..6 to the angular
/// velocity, both in reference-frame coordinates. The last column belongs to the goal's free
/// rotation angle `θ` (zero when the goal has no free axis).
///
/// It is the site every constraint is linearised at ([`crate::constraints::Linearize`]); the
/// centre of mass is one too, as a point ([`FrameEval::centre_of_mass`]).
#[derive(Debug, Clone)]
pub struct FrameEval {
    pub pose: Isometry3<f64>,
    pub jac: DMatrix<f64>,
}

impl FrameEval {
    /// The centre of mass `com` (world) with its Jacobian `jcom` (3 x dofs) as a site of `cols`
    /// columns: identity rotation, zero angular rows and zero extra columns (a point has no
    /// orientation, and no goal frame rotates it).
    pub fn centre_of_mass(com: &Vector3<f64>, jcom: &Matrix3xX<f64>, cols: usize) -> FrameEval {
        let mut jac = DMatrix::zeros(6, cols);
        for j in 0..jcom.ncols().min(cols) {
            for r in 0..3 {
                jac[(r, j)] = jcom[(r, j)];
            }
        }
        FrameEval {
            pose: Isometry3::translation(com.x, com.y, com.z),
            jac,
        }
    }

    pub fn cols(&self) -> usize {
        self.jac.ncols()
    }
    pub fn position(&self) -> Vector3<f64> {
        self.pose.translation.vector
    }
    pub fn rotation(&self) -> Matrix3<f64> {
        self.pose.rotation.to_rotation_matrix().into_inner()
    }
    /// Rows 0..3.
    pub fn jv(&self) -> DMatrix<f64> {
        self.jac.rows(0, 3).into_owned()
    }
    /// Rows 3..6.
    pub fn jw(&self) -> DMatrix<f64> {
        self.jac.rows(3, 3).into_owned()
    }
}

pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation vector `φ` with `exp([φ]×) = r`, `|φ| <= π`.
pub fn rot_log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    r.scaled_axis()
}

/// Inverse of the left Jacobian of SO(3) at `φ`: `dφ = J_l⁻¹(φ) ω` for a left perturbation `ω`.
pub fn left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let th = phi.norm();
    let k = skew(phi);
    let c = if th < 1e-5 {
        1.0 / 12.0 + th * th / 720.0
    } else {
        1.0 / (th * th) - (1.0 + th.cos()) / (2.0 * th * th.sin())
    };
    Matrix3::identity() - 0.5 * k + c * k * k
}

/// Inverse of the map from roll/pitch/yaw rates to angular velocity (extrinsic x-y-z,
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`), so `d(rpy) = E⁻¹ ω`. Singular at pitch = ±π/2 (a tiny floor
/// on cos(pitch) keeps it finite).
pub fn rpy_rate_inv(rpy: &[f64; 3]) -> Matrix3<f64> {
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    let cp = if cp.abs() < 1e-9 {
        1e-9_f64.copysign(cp)
    } else {
        cp
    };
    // E = [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]]
    Matrix3::new(
        cy / cp,
        sy / cp,
        0.0,
        -sy,
        cy,
        0.0,
        cy * sp / cp,
        sy * sp / cp,
        1.0,
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn left_jacobian_inverse_matches_finite_differences() {
        let phi = Vector3::new(0.4, -0.9, 0.3);
        let r = UnitQuaternion::from_scaled_axis(phi);
        let ji = left_jacobian_inv(&phi);
        let h = 1e-7;
        for i in 0..3 {
            let mut w = Vector3::zeros();
            w[i] = h;
            let rp = UnitQuaternion::from_scaled_axis(w) * r;
            let fd = (rot_log(&rp) - phi) / h;
            let an = ji.column(i);
            assert!((fd - an).norm() < 1e-5, "{fd} vs {an}");
        }
    }

    #[test]
    fn rpy_rate_inverse_matches_finite_differences() {
        let rpy = [0.3, -0.5, 1.2];
        let r = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        let e = rpy_rate_inv(&rpy);
        let h = 1e-7;
        for i in 0..3 {
            let mut w = Vector3::zeros();
            w[i] = h;
            let (a, b, c) = (UnitQuaternion::from_scaled_axis(w) * r).euler_angles();
            let fd = (Vector3::new(a, b, c) - Vector3::from(rpy)) / h;
            assert!((fd - e.column(i)).norm() < 1e-5);
        }
    }
}
