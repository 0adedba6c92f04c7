//! Pose target: the end-effector origin within `position_tolerance_m` of the target position
//! (a second-order cone) and, when `orientation_tolerance_rad` is set, its orientation within that
//! angle of the target orientation (a cone on the rotation vector `log(R_tᵀ R)`): the
//! "orientation within a cone of a target" constraint.

use apprentice_contract::constraints::{PoseTarget, Residual};
use apprentice_contract::Pose;

use super::{position_cone, rotation_cone, Linearize};
use crate::eval::Lin;
use crate::geom::FrameEval;

/// The site is the end effector in the goal frame.
impl Linearize for PoseTarget {
    fn name(&self) -> &'static str {
        "pose_target"
    }

    fn linearize(&self, fe: &FrameEval) -> Vec<Lin> {
        let t = self.pose.iso();
        let mut out = vec![position_cone(
            fe,
            &t.translation.vector,
            self.position_tolerance_m,
        )];
        if let Some(tol) = self.orientation_tolerance_rad {
            out.push(rotation_cone(fe, &t.rotation, tol));
        }
        out
    }

    fn residual_at(&self, fe: &FrameEval) -> Residual {
        self.residual(&Pose::from_iso(&fe.pose))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::{fd, Goal};
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};

    fn target() -> PoseTarget {
        PoseTarget {
            pose: Pose::from_parts(
                Vector3::new(0.5, 0.1, 0.4),
                UnitQuaternion::from_euler_angles(0.2, 2.5, -0.4),
            ),
            position_tolerance_m: 0.01,
            orientation_tolerance_rad: Some(0.05),
        }
    }

    #[test]
    fn values_match_the_kb_residual() {
        let r = fd::iiwa();
        let goal = Goal::fixed(Isometry3::translation(0.1, 0.0, 0.2));
        let q = [0.3, 0.7, -0.2, -1.2, 0.4, 0.9, 0.1];
        let fe = fd::frame_eval(&r, "iiwa_link_ee", &goal, 0.0, &q);
        let c = target();
        let l = c.linearize(&fe);
        let res = c.residual_at(&fe);
        assert_eq!(res, c.residual(&Pose::from_iso(&fe.pose)));
        assert!((l[0].violation() - res.position_m).abs() < 1e-12);
        assert!((l[1].violation() - res.rotation_rad).abs() < 1e-9);
        assert!(res.position_m > 0.1 && res.rotation_rad > 0.1);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = fd::iiwa();
        let goal = Goal {
            pose: Isometry3::translation(0.1, 0.0, 0.2),
            free_axis: Some(nalgebra::Vector3::z_axis()),
        };
        let q = [0.3, 0.7, -0.2, -1.2, 0.4, 0.9, 0.1];
        let c = target();
        let err = fd::check(&r, "iiwa_link_ee", &goal, 0.3, &q, |fe| c.linearize(fe));
        assert!(err < 1e-6, "max error {err}");
    }
}
