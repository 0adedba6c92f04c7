//! Forward kinematics, frame Jacobians, centre of mass and its Jacobian.
//!
//! All of it works on a caller-owned [`KinematicState`], allocated once per model with
//! [`Model::new_state`]; none of the functions here allocate.
//!
//! Conventions: poses are of a frame in the base frame (the URDF root link, or the world for a
//! floating-base robot). A 6xN frame Jacobian maps `q̇` to the frame origin's linear velocity
//! (rows 0..3) and the frame's angular velocity (rows 3..6), both in base coordinates (what
//! Pinocchio calls LOCAL_WORLD_ALIGNED).

use nalgebra::{Isometry3, Matrix3, Matrix3xX, Matrix6xX, Translation3, UnitQuaternion, Vector3};

use crate::error::KinematicsError;
use crate::model::{Axis, FrameId, Model, Motion, NO_PARENT};

/// A rigid transform: `x_parent = rotation * x_child + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    pub fn identity() -> Pose {
        Pose {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The rotation as a unit quaternion.
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_matrix(&self.rotation)
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.quaternion())
    }

    /// Maps a point from this frame's coordinates to the parent's.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// `self * other`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }
}

/// Per-configuration results of [`Model::forward_kinematics`], and scratch space for the other
/// calls. Make one per model (and per thread) and reuse it.
#[derive(Debug, Clone)]
pub struct KinematicState {
    rot: Vec<Matrix3<f64>>,
    pos: Vec<Vector3<f64>>,
    /// Scratch: mass-weighted centre-of-mass sums per subtree.
    mc: Vec<Vector3<f64>>,
    frame_body: Vec<usize>,
}

impl KinematicState {
    /// Pose of `frame` in the base frame, as of the last `forward_kinematics`.
    #[inline]
    pub fn pose(&self, frame: FrameId) -> Result<Pose, KinematicsError> {
        let b = self.body(frame)?;
        Ok(Pose {
            rotation: self.rot[b],
            translation: self.pos[b],
        })
    }

    /// Position of `frame`'s origin in the base frame.
    #[inline]
    pub fn translation(&self, frame: FrameId) -> Result<Vector3<f64>, KinematicsError> {
        Ok(self.pos[self.body(frame)?])
    }

    /// Poses of all frames, in [`Model::frames`] order.
    pub fn poses(&self) -> impl Iterator<Item = Pose> + '_ {
        self.frame_body.iter().map(|&b| Pose {
            rotation: self.rot[b],
            translation: self.pos[b],
        })
    }

    #[inline]
    fn body(&self, frame: FrameId) -> Result<usize, KinematicsError> {
        self.frame_body
            .get(frame.0)
            .copied()
            .ok_or(KinematicsError::FrameOutOfRange {
                frame: frame.0,
                count: self.frame_body.len(),
            })
    }
}

/// `m * R(axis, c, s)` for a principal axis, without forming R.
#[inline(always)]
fn mul_principal_rotation(m: &Matrix3<f64>, axis: &Axis, c: f64, s: f64) -> Matrix3<f64> {
    let (c0, c1, c2) = (m.column(0), m.column(1), m.column(2));
    match axis {
        // Rx = [1 0 0; 0 c -s; 0 s c]
        Axis::X => Matrix3::from_columns(&[c0.into(), c1 * c + c2 * s, c2 * c - c1 * s]),
        // Ry = [c 0 s; 0 1 0; -s 0 c]
        Axis::Y => Matrix3::from_columns(&[c0 * c - c2 * s, c1.into(), c0 * s + c2 * c]),
        // Rz = [c -s 0; s c 0; 0 0 1]
        Axis::Z => Matrix3::from_columns(&[c0 * c + c1 * s, c1 * c - c0 * s, c2.into()]),
        Axis::General(a) => {
            // Rodrigues: R = c I + s [a]x + (1 - c) a a^T
            let k = Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0);
            let r = Matrix3::identity() * c + k * s + (a * a.transpose()) * (1.0 - c);
            m * r
        }
    }
}

impl Model {
    /// A state sized for this model (the only allocation in this module).
    pub fn new_state(&self) -> KinematicState {
        let n = self.bodies.len();
        KinematicState {
            rot: vec![Matrix3::identity(); n],
            pos: vec![Vector3::zeros(); n],
            mc: vec![Vector3::zeros(); n],
            frame_body: self.frame_body.clone(),
        }
    }

    fn check_state(&self, state: &KinematicState) -> Result<(), KinematicsError> {
        if state.rot.len() != self.bodies.len() {
            return Err(KinematicsError::StateMismatch {
                expected: self.bodies.len(),
                got: state.rot.len(),
            });
        }
        Ok(())
    }

    /// Computes the pose of every frame for configuration `q` into `state`.
    pub fn forward_kinematics(
        &self,
        q: &[f64],
        state: &mut KinematicState,
    ) -> Result<(), KinematicsError> {
        if q.len() != self.dofs.len() {
            return Err(KinematicsError::ConfigurationLength {
                expected: self.dofs.len(),
                got: q.len(),
            });
        }
        self.check_state(state)?;
        for (i, b) in self.bodies.iter().enumerate() {
            let (lr, lp) = match b.motion {
                Motion::Fixed => (b.origin_rot, b.origin_pos),
                Motion::Revolute { axis, sign } => {
                    let t = sign * b.dof.map_or(0.0, |d| q[d]);
                    let (s, c) = t.sin_cos();
                    (
                        mul_principal_rotation(&b.origin_rot, &axis, c, s),
                        b.origin_pos,
                    )
                }
                Motion::Prismatic { .. } => {
                    let d = b.dof.map_or(0.0, |d| q[d]);
                    (b.origin_rot, b.origin_pos + b.origin_rot * (b.axis * d))
                }
            };
            if b.parent == NO_PARENT {
                state.rot[i] = lr;
                state.pos[i] = lp;
            } else {
                let pr = state.rot[b.parent];
                let pp = state.pos[b.parent];
                state.rot[i] = pr * lr;
                state.pos[i] = pp + pr * lp;
            }
        }
        Ok(())
    }

    /// The 6xN Jacobian of `frame`'s origin (see the module docs for the row layout), as of the
    /// last `forward_kinematics` on `state`. `out` must have [`Model::dof_count`] columns.
    #[inline]
    pub fn frame_jacobian(
        &self,
        state: &KinematicState,
        frame: FrameId,
        out: &mut Matrix6xX<f64>,
    ) -> Result<(), KinematicsError> {
        self.point_jacobian(state, frame, &Vector3::zeros(), out)
    }

    /// The 6xN Jacobian of the point `point` (in `frame` coordinates) rigidly attached to
    /// `frame`: linear velocity of that point in rows 0..3, angular velocity in rows 3..6.
    pub fn point_jacobian(
        &self,
        state: &KinematicState,
        frame: FrameId,
        point: &Vector3<f64>,
        out: &mut Matrix6xX<f64>,
    ) -> Result<(), KinematicsError> {
        self.check_state(state)?;
        if out.ncols() != self.dofs.len() {
            return Err(KinematicsError::OutputColumns {
                expected: self.dofs.len(),
                got: out.ncols(),
            });
        }
        let mut b = state.body(frame)?;
        let target = state.pos[b] + state.rot[b] * point;
        out.fill(0.0);
        while b != NO_PARENT {
            let body = &self.bodies[b];
            if let Some(d) = body.dof {
                let a = state.rot[b] * body.axis;
                let mut col = out.column_mut(d);
                match body.motion {
                    Motion::Revolute { .. } => {
                        let lin = a.cross(&(target - state.pos[b]));
                        col[0] = lin.x;
                        col[1] = lin.y;
                        col[2] = lin.z;
                        col[3] = a.x;
                        col[4] = a.y;
                        col[5] = a.z;
                    }
                    Motion::Prismatic { .. } => {
                        col[0] = a.x;
                        col[1] = a.y;
                        col[2] = a.z;
                    }
                    Motion::Fixed => {}
                }
            }
            b = body.parent;
        }
        Ok(())
    }

    /// Centre of mass of the whole robot in the base frame, as of the last
    /// `forward_kinematics` on `state`.
    pub fn center_of_mass(&self, state: &KinematicState) -> Result<Vector3<f64>, KinematicsError> {
        self.check_state(state)?;
        if self.total_mass.is_nan() || self.total_mass <= 0.0 {
            return Err(KinematicsError::ZeroMass);
        }
        let mut sum = Vector3::zeros();
        for (i, b) in self.bodies.iter().enumerate() {
            if b.mass > 0.0 {
                sum += (state.pos[i] + state.rot[i] * b.com) * b.mass;
            }
        }
        Ok(sum / self.total_mass)
    }

    /// The 3xN Jacobian of the centre of mass into `out`; returns the centre of mass. Uses
    /// `state` as scratch, so it takes it mutably; the poses are left unchanged.
    pub fn com_jacobian(
        &self,
        state: &mut KinematicState,
        out: &mut Matrix3xX<f64>,
    ) -> Result<Vector3<f64>, KinematicsError> {
        self.check_state(state)?;
        if out.ncols() != self.dofs.len() {
            return Err(KinematicsError::OutputColumns {
                expected: self.dofs.len(),
                got: out.ncols(),
            });
        }
        if self.total_mass.is_nan() || self.total_mass <= 0.0 {
            return Err(KinematicsError::ZeroMass);
        }
        // mc[i] = sum over the subtree of body i of m_k * c_k (c_k the body's CoM in base frame).
        for (i, b) in self.bodies.iter().enumerate() {
            state.mc[i] = (state.pos[i] + state.rot[i] * b.com) * b.mass;
        }
        for i in (1..self.bodies.len()).rev() {
            let p = self.bodies[i].parent;
            if p != NO_PARENT {
                let v = state.mc[i];
                state.mc[p] += v;
            }
        }
        let inv_m = 1.0 / self.total_mass;
        out.fill(0.0);
        for (i, b) in self.bodies.iter().enumerate() {
            let Some(d) = b.dof else { continue };
            let a = state.rot[i] * b.axis;
            let v = match b.motion {
                Motion::Revolute { .. } => {
                    a.cross(&(state.mc[i] - state.pos[i] * self.subtree_mass[i])) * inv_m
                }
                Motion::Prismatic { .. } => a * (self.subtree_mass[i] * inv_m),
                Motion::Fixed => continue,
            };
            out.set_column(d, &v);
        }
        Ok(state.mc.first().copied().unwrap_or_else(Vector3::zeros) * inv_m)
    }
}
