//! Linearised constraint pieces and the evaluation of a robot frame in a goal frame.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6xX, Unit, UnitQuaternion, Vector3};

use crate::geom::FrameEval;

/// One linearised piece of a constraint, over the columns of a [`FrameEval`] (the coordinates of
/// one knot plus the goal's free angle) or of a 3xN CoM Jacobian.
#[derive(Debug, Clone)]
pub enum Lin {
    /// `g(x) <= 0`, with gradient `grad`.
    Ineq { g: f64, grad: DVector<f64> },
    /// `‖v(x)‖ <= tol` (a second-order cone in the subproblem), with Jacobian `jac` of `v`.
    Cone {
        tol: f64,
        v: DVector<f64>,
        jac: DMatrix<f64>,
    },
}

impl Lin {
    /// By how much the piece is violated at the linearisation point (0 when satisfied).
    pub fn violation(&self) -> f64 {
        match self {
            Lin::Ineq { g, .. } => g.max(0.0),
            Lin::Cone { tol, v, .. } => (v.norm() - tol).max(0.0),
        }
    }

    /// Violation of the linear model after a step `dx` (same columns).
    pub fn model_violation(&self, dx: &DVector<f64>) -> f64 {
        match self {
            Lin::Ineq { g, grad } => (g + grad.dot(dx)).max(0.0),
            Lin::Cone { tol, v, jac } => ((v + jac * dx).norm() - tol).max(0.0),
        }
    }
}

/// A goal frame: a fixed pose in the robot's base (world) frame, optionally free to rotate about
/// `free_axis` (in its own coordinates) by the angle `θ` the optimiser chooses.
#[derive(Debug, Clone)]
pub struct Goal {
    pub pose: Isometry3<f64>,
    pub free_axis: Option<Unit<Vector3<f64>>>,
}

impl Goal {
    pub fn fixed(pose: Isometry3<f64>) -> Goal {
        Goal {
            pose,
            free_axis: None,
        }
    }

    /// `F(θ) = pose · Rot(free_axis, θ)`.
    pub fn frame_at(&self, theta: f64) -> Isometry3<f64> {
        match &self.free_axis {
            Some(a) => self.pose * UnitQuaternion::from_axis_angle(a, theta),
            None => self.pose,
        }
    }

    /// The end-effector pose `ee_world` (with its base-frame Jacobian `jac`, 6 x dofs) seen from
    /// `F(θ)`: pose `F(θ)⁻¹ E` and a 6 x (dofs + 1) Jacobian, the last column for `θ`.
    pub fn eval(&self, theta: f64, ee_world: &Isometry3<f64>, jac: &Matrix6xX<f64>) -> FrameEval {
        let f = self.frame_at(theta);
        let pose = f.inverse() * ee_world;
        let n = jac.ncols();
        let rt = f.rotation.inverse().to_rotation_matrix().into_inner();
        let mut out = DMatrix::zeros(6, n + 1);
        for j in 0..n {
            let v = rt * Vector3::new(jac[(0, j)], jac[(1, j)], jac[(2, j)]);
            let w = rt * Vector3::new(jac[(3, j)], jac[(4, j)], jac[(5, j)]);
            for r in 0..3 {
                out[(r, j)] = v[r];
                out[(r + 3, j)] = w[r];
            }
        }
        if let Some(a) = &self.free_axis {
            // Rotating the goal frame by dθ about a moves every point seen from it by -a × p.
            let p = pose.translation.vector;
            let dv = -a.cross(&p);
            for r in 0..3 {
                out[(r, n)] = dv[r];
                out[(r + 3, n)] = -a[r];
            }
        }
        FrameEval { pose, jac: out }
    }
}

#[cfg(test)]
pub(crate) mod fd {
    //! Finite-difference checks of constraint linearisations on a real robot model.
    #![allow(clippy::unwrap_used)]
    use super::*;
    use apprentice_robot::Robot;

    pub fn iiwa() -> Robot {
        Robot::load("iiwa14").unwrap()
    }

    pub fn frame_eval(robot: &Robot, frame: &str, goal: &Goal, theta: f64, q: &[f64]) -> FrameEval {
        let m = &robot.model;
        let id = m.frame_id(frame).unwrap();
        let mut st = m.new_state();
        m.forward_kinematics(q, &mut st).unwrap();
        let mut j = Matrix6xX::zeros(m.dof_count());
        m.frame_jacobian(&st, id, &mut j).unwrap();
        goal.eval(theta, &st.pose(id).unwrap().to_isometry(), &j)
    }

    /// The iiwa14 flange (`iiwa_link_ee`) at `q` in the world frame.
    pub fn flange_eval(robot: &Robot, q: &[f64]) -> FrameEval {
        frame_eval(
            robot,
            "iiwa_link_ee",
            &Goal::fixed(Isometry3::identity()),
            0.0,
            q,
        )
    }

    fn values(l: &[Lin]) -> Vec<f64> {
        let mut out = Vec::new();
        for p in l {
            match p {
                Lin::Ineq { g, .. } => out.push(*g),
                Lin::Cone { v, .. } => out.extend(v.iter()),
            }
        }
        out
    }

    fn jac_rows(l: &[Lin]) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        for p in l {
            match p {
                Lin::Ineq { grad, .. } => out.push(grad.iter().copied().collect()),
                Lin::Cone { jac, .. } => {
                    for r in 0..jac.nrows() {
                        out.push(jac.row(r).iter().copied().collect())
                    }
                }
            }
        }
        out
    }

    /// Checks every piece's value derivative against central differences over each coordinate
    /// and `θ`; returns the largest absolute error.
    pub fn check(
        robot: &Robot,
        frame: &str,
        goal: &Goal,
        theta: f64,
        q: &[f64],
        f: impl Fn(&FrameEval) -> Vec<Lin>,
    ) -> f64 {
        check_site(q, theta, |q, t| frame_eval(robot, frame, goal, t, q), f)
    }

    /// [`check`] at any site: `site(q, θ)` evaluates it (its Jacobian has a column per
    /// coordinate and one for `θ`).
    pub fn check_site(
        q: &[f64],
        theta: f64,
        site: impl Fn(&[f64], f64) -> FrameEval,
        f: impl Fn(&FrameEval) -> Vec<Lin>,
    ) -> f64 {
        let base = f(&site(q, theta));
        let rows = jac_rows(&base);
        assert!(!rows.is_empty());
        let n = q.len();
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for j in 0..=n {
            let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
            let (mut tp, mut tm) = (theta, theta);
            if j < n {
                qp[j] += h;
                qm[j] -= h;
            } else {
                tp += h;
                tm -= h;
            }
            let vp = values(&f(&site(&qp, tp)));
            let vm = values(&f(&site(&qm, tm)));
            for (r, row) in rows.iter().enumerate() {
                let fd = (vp[r] - vm[r]) / (2.0 * h);
                worst = worst.max((fd - row[j]).abs());
            }
        }
        worst
    }
}
