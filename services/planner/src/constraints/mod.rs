//! The constraint catalogue, one module each, behind one trait, [`Linearize`]: at an iterate a
//! constraint turns its site (a robot frame seen from its reference frame, or the centre of
//! mass, as a [`FrameEval`]) into linearised pieces ([`Lin`]: value and Jacobian rows), and
//! measures its exact residual there for the report (for the learned constraints, the `residual`
//! of `apprentice_contract::constraints`). The problem and the SQP loop only see `dyn Linearize`;
//! every module has its own value and finite-difference Jacobian tests, through the trait.
//!
//! - [`pose_target`]: position within a ball and orientation within a cone of a target.
//! - [`tsr`]: Berenson's Task Space Region (position box + roll/pitch/yaw box).
//! - [`axis_lock`]: CAD posture, an effector axis parallel / perpendicular to a frame axis.
//! - [`move_in_line`]: lateral distance to a straight line and constant orientation.
//! - [`circle`]: a frame's origin on a circle about an axis (a hand holding a door on its
//!   hinge: distance to the axis and height along it).
//! - [`balance`]: feet fixed, centre of mass inside the shrunk support polygon.
//! - [`collision`]: signed distances of links, held and scene objects above a margin, at knots
//!   and between them (its own entry point: a pair needs two frames and two knots).
//! - [`limits`]: joint position and velocity limits. They are not linearised: they bound every
//!   subproblem's step (`crate::qp`), so an iterate never leaves them; the module measures them
//!   for the report.

pub mod axis_lock;
pub mod balance;
pub mod circle;
pub mod collision;
pub mod limits;
pub mod move_in_line;
pub mod pose_target;
pub mod tsr;

use apprentice_contract::constraints::{Constraint, Residual};
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion};

use crate::eval::Lin;
use crate::geom::{left_jacobian_inv, rot_log, FrameEval};

/// A constraint the SQP linearises at every iterate.
pub trait Linearize {
    /// Its name in the report (`pose_target`, `tsr`, `axis_lock`, `move_in_line`, `circle`,
    /// `foot_fixed`, `com_support`).
    fn name(&self) -> &'static str;

    /// The linearised pieces at `site` (columns: the site's Jacobian columns, i.e. the knot's
    /// coordinates and then the goal's free angle).
    fn linearize(&self, site: &FrameEval) -> Vec<Lin>;

    /// The exact violation at `site` in metres and radians beyond tolerance (0 when satisfied).
    fn residual_at(&self, site: &FrameEval) -> Residual;
}

/// The term of a learned constraint: the catalogue's wire enum, opened once when a problem is
/// built (its variants' types implement [`Linearize`] in their own modules).
pub fn learned(c: &Constraint) -> Box<dyn Linearize> {
    match c {
        Constraint::PoseTarget(p) => Box::new(p.clone()),
        Constraint::Tsr(t) => Box::new(t.clone()),
        Constraint::AxisLock(a) => Box::new(a.clone()),
    }
}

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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use apprentice_contract::constraints::{AxisLock, AxisRelation, Interval, PoseTarget, Tsr};
    use apprentice_contract::Pose;
    use nalgebra::Isometry3;

    /// Each learned constraint becomes its own module's term: same name, same pieces, same
    /// residual as the catalogue's.
    #[test]
    fn learned_constraints_open_into_their_modules_terms() {
        let r = fd::iiwa();
        let q = [0.3, 0.7, -0.2, -1.2, 0.4, 0.9, 0.1];
        let fe = fd::frame_eval(
            &r,
            "iiwa_link_ee",
            &Goal::fixed(Isometry3::translation(0.1, 0.0, 0.2)),
            0.0,
            &q,
        );
        let catalogue = [
            Constraint::PoseTarget(PoseTarget {
                pose: Pose::IDENTITY,
                position_tolerance_m: 0.01,
                orientation_tolerance_rad: Some(0.1),
            }),
            Constraint::Tsr(Tsr {
                origin: Pose::IDENTITY,
                ee_offset: Pose::IDENTITY,
                position_bounds_m: [Interval::symmetric(0.05); 3],
                rpy_bounds_rad: [Interval::symmetric(0.2); 3],
            }),
            Constraint::AxisLock(AxisLock {
                effector_axis: [0.0, 0.0, 1.0],
                frame_axis: [1.0, 0.0, 0.0],
                relation: AxisRelation::Perpendicular,
                tolerance_rad: 0.05,
            }),
        ];
        for c in &catalogue {
            let t = learned(c);
            assert_eq!(t.name(), c.name());
            assert_eq!(t.residual_at(&fe), c.residual(&Pose::from_iso(&fe.pose)));
            let pieces = t.linearize(&fe);
            assert!(!pieces.is_empty());
            assert!(pieces.iter().all(|l| l.violation().is_finite()));
        }
    }
}
