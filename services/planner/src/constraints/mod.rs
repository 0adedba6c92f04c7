//! The constraint catalogue, one module each. Every module turns a constraint into linearised
//! pieces ([`crate::eval::Lin`]) at the current iterate and has its own value and
//! finite-difference Jacobian tests. Residuals for the report come from the exact metric of each
//! constraint (for the learned constraints, the `residual` of `apprentice_contract::constraints`).
//!
//! - [`pose_target`]: position within a ball and orientation within a cone of a target.
//! - [`tsr`]: Berenson's Task Space Region (position box + roll/pitch/yaw box).
//! - [`axis_lock`]: CAD posture, an effector axis parallel / perpendicular to a frame axis.
//! - [`move_in_line`]: lateral distance to a straight line and constant orientation.
//! - [`balance`]: feet fixed, centre of mass inside the shrunk support polygon.
//! - [`limits`]: joint position and velocity limits (hard constraints of every subproblem) and
//!   fixed joints / groups.

pub mod axis_lock;
pub mod balance;
pub mod limits;
pub mod move_in_line;
pub mod pose_target;
pub mod tsr;

use nalgebra::{DMatrix, DVector, Matrix3};

use crate::eval::Lin;
use crate::geom::{left_jacobian_inv, rot_log, FrameEval};
use nalgebra::UnitQuaternion;

/// The rotation cone `‖log(R_tᵀ R)‖ <= tol`: the frame's orientation within `tol` radians of
/// `target` (both in the reference frame of `fe`).
pub(crate) fn rotation_cone(fe: &FrameEval, target: &UnitQuaternion<f64>, tol: f64) -> Lin {
    let err = target.inverse() * fe.pose.rotation;
    let phi = rot_log(&err);
    let rt: Matrix3<f64> = target.inverse().to_rotation_matrix().into_inner();
    let m = left_jacobian_inv(&phi) * rt;
    let jac: DMatrix<f64> = DMatrix::from_fn(3, 3, |r, c| m[(r, c)]) * fe.jw();
    Lin::Cone {
        tol,
        v: DVector::from_column_slice(phi.as_slice()),
        jac,
    }
}

/// The position cone `‖p - target‖ <= tol`.
pub(crate) fn position_cone(fe: &FrameEval, target: &nalgebra::Vector3<f64>, tol: f64) -> Lin {
    let d = fe.position() - target;
    Lin::Cone {
        tol,
        v: DVector::from_column_slice(d.as_slice()),
        jac: fe.jv(),
    }
}
