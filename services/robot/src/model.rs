//! The kinematic model: a tree of bodies built from a URDF.
//!
//! Every URDF link is a *frame* (addressed by [`FrameId`]). Internally the tree is a list of
//! *bodies* in topological order (parent before child), each moved by at most one scalar degree of
//! freedom. A URDF joint maps to one body, except a floating joint, which maps to six (translation
//! along x, y, z of its parent, then rotation about z, y, x: roll-pitch-yaw as in URDF `rpy`).
//! So the configuration `q` and the velocity have the same size ([`Model::dof_count`]).

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::{ModelError, NonFinite};

/// Index of a frame (a URDF link) in a [`Model`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FrameId(pub(crate) usize);

impl FrameId {
    /// Position of the frame in [`Model::frames`].
    pub fn index(self) -> usize {
        self.0
    }
}

/// How a degree of freedom moves its body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DofKind {
    /// Rotation about an axis (URDF revolute or continuous, or a floating base's roll/pitch/yaw).
    Revolute,
    /// Translation along an axis (URDF prismatic, or a floating base's x/y/z).
    Prismatic,
}

/// One scalar degree of freedom, i.e. one entry of `q`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dof {
    /// The coordinate's name: the URDF joint name, or `<joint>_{x,y,z,roll,pitch,yaw}` for the
    /// six coordinates of a floating joint.
    pub name: String,
    /// The URDF joint this coordinate belongs to.
    pub joint: String,
    pub kind: DofKind,
    /// Position limits (rad or m); infinite for continuous joints and floating bases.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit (rad/s or m/s) from the URDF; infinite when the URDF gives none (0).
    pub velocity: f64,
    /// Effort limit from the URDF (N m or N); infinite when the URDF gives none (0).
    pub effort: f64,
    /// The frame this coordinate moves (the joint's child link).
    pub frame: FrameId,
}

/// A URDF link as a frame, with its mass properties.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub name: String,
    /// The frame's parent frame (None for the root link).
    pub parent: Option<FrameId>,
    /// Name of the URDF joint connecting it to its parent (None for the root).
    pub joint: Option<String>,
    pub mass: f64,
    /// Centre of mass in the frame's coordinates.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the frame's coordinates.
    pub inertia: Matrix3<f64>,
}

/// Joint-limit violation found by [`Model::limit_violations`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// Index into `q`.
    pub dof: usize,
    pub value: f64,
    pub lower: f64,
    pub upper: f64,
    /// Distance outside the interval (positive).
    pub by: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Axis {
    X,
    Y,
    Z,
    General(Vector3<f64>),
}

impl Axis {
    fn from_unit(v: Vector3<f64>) -> (Axis, f64) {
        const EPS: f64 = 1e-12;
        for (i, axis) in [Axis::X, Axis::Y, Axis::Z].into_iter().enumerate() {
            let others = (0..3).filter(|&j| j != i).all(|j| v[j].abs() < EPS);
            if others && (v[i].abs() - 1.0).abs() < EPS {
                return (axis, v[i].signum());
            }
        }
        (Axis::General(v), 1.0)
    }

    pub(crate) fn vector(&self) -> Vector3<f64> {
        match self {
            Axis::X => Vector3::x(),
            Axis::Y => Vector3::y(),
            Axis::Z => Vector3::z(),
            Axis::General(v) => *v,
        }
    }
}

/// How a body moves relative to its parent, after its fixed origin transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Motion {
    Fixed,
    /// Rotation by `sign * q` about `axis`.
    Revolute {
        axis: Axis,
        sign: f64,
    },
    /// Translation by `sign * q` along `axis`.
    Prismatic {
        axis: Axis,
        sign: f64,
    },
}

/// One rigid body of the internal tree.
#[derive(Debug, Clone)]
pub(crate) struct Body {
    /// Parent body index; `usize::MAX` for the root.
    pub parent: usize,
    pub origin_rot: Matrix3<f64>,
    pub origin_pos: Vector3<f64>,
    pub motion: Motion,
    /// Index into `q`, if this body moves.
    pub dof: Option<usize>,
    /// Unit axis of the motion in the body's own coordinates, sign included.
    pub axis: Vector3<f64>,
    pub mass: f64,
    pub com: Vector3<f64>,
}

pub(crate) const NO_PARENT: usize = usize::MAX;

/// A kinematic tree built from a URDF. Immutable; evaluate it with a
/// [`KinematicState`](crate::KinematicState).
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) bodies: Vec<Body>,
    pub(crate) frames: Vec<Frame>,
    /// Body index of each frame.
    pub(crate) frame_body: Vec<usize>,
    pub(crate) dofs: Vec<Dof>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    pub(crate) velocity: Vec<f64>,
    /// Mass of the subtree rooted at each body.
    pub(crate) subtree_mass: Vec<f64>,
    pub(crate) total_mass: f64,
    frame_index: HashMap<String, FrameId>,
    dof_index: HashMap<String, usize>,
    joint_dofs: HashMap<String, Vec<usize>>,
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn rpy_matrix(rpy: &[f64; 3]) -> Matrix3<f64> {
    // URDF: R = Rz(yaw) * Ry(pitch) * Rx(roll); nalgebra's from_euler_angles is the same.
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).into_inner()
}

fn limit_or_inf(x: f64) -> f64 {
    if x > 0.0 && x.is_finite() {
        x
    } else {
        f64::INFINITY
    }
}

impl Model {
    /// Parses a URDF document. Its root link is fixed to the base frame.
    pub fn from_urdf_str(urdf: &str) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse {
            message: e.to_string(),
        })?;
        Model::from_urdf(&robot, false)
    }

    /// Reads and parses a URDF file. See [`Model::from_urdf_str`].
    pub fn from_urdf_file(path: &Path) -> Result<Model, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Model::from_urdf_str(&text)
    }

    /// Builds the model from a parsed URDF. With `floating_base`, the root link gets a floating
    /// joint named `floating_base` (six coordinates, placed first in `q`).
    pub fn from_urdf(robot: &urdf_rs::Robot, floating_base: bool) -> Result<Model, ModelError> {
        let mut link_index: HashMap<&str, usize> = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateLink {
                    link: link.name.clone(),
                });
            }
        }
        // Parent joint of each link, and children (joint indices) of each link in file order.
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        let mut joint_names: HashMap<&str, ()> = HashMap::new();
        for (j, joint) in robot.joints.iter().enumerate() {
            if joint_names.insert(joint.name.as_str(), ()).is_some() {
                return Err(ModelError::DuplicateJoint {
                    joint: joint.name.clone(),
                });
            }
            let lookup = |name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| ModelError::UnknownLink {
                        joint: joint.name.clone(),
                        link: name.to_string(),
                    })
            };
            let parent = lookup(&joint.parent.link)?;
            let child = lookup(&joint.child.link)?;
            if let Some(prev) = parent_joint[child] {
                return Err(ModelError::SeveralParents {
                    link: joint.child.link.clone(),
                    first: robot.joints[prev].name.clone(),
                    second: joint.name.clone(),
                });
            }
            parent_joint[child] = Some(j);
            children[parent].push(j);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(ModelError::NotATree {
                    detail: "no root link (every link has a parent, or there are no links)".into(),
                })
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&l| robot.links[l].name.as_str()).collect();
                return Err(ModelError::NotATree {
                    detail: format!("several root links: {}", names.join(", ")),
                });
            }
        };

        let mut b = Builder::default();
        // Depth-first from the root, children in file order (the order Pinocchio and k use).
        let root_parent = if floating_base {
            b.floating(
                "floating_base",
                NO_PARENT,
                Matrix3::identity(),
                Vector3::zeros(),
            )
        } else {
            NO_PARENT
        };
        let mut stack: Vec<(usize, usize, Option<FrameId>)> = vec![(root, root_parent, None)];
        while let Some((link, parent_body, parent_frame)) = stack.pop() {
            let l = &robot.links[link];
            let frame = FrameId(b.frames.len());
            let body = match parent_joint[link] {
                None => b.push_body(parent_body, Matrix3::identity(), Vector3::zeros(), None),
                Some(j) => b.joint(&robot.joints[j], parent_body, frame)?,
            };
            let (mass, com, inertia) = inertial(l)?;
            b.bodies[body].mass = mass;
            b.bodies[body].com = com;
            b.frames.push(Frame {
                name: l.name.clone(),
                parent: parent_frame,
                joint: parent_joint[link].map(|j| robot.joints[j].name.clone()),
                mass,
                com,
                inertia,
            });
            b.frame_body.push(body);
            for &j in children[link].iter().rev() {
                if let Some(&child) = link_index.get(robot.joints[j].child.link.as_str()) {
                    stack.push((child, body, Some(frame)));
                }
            }
        }
        if b.frames.len() != robot.links.len() {
            return Err(ModelError::NotATree {
                detail: "some links are not reachable from the root (a cycle)".into(),
            });
        }
        Ok(b.finish(robot.name.clone()))
    }

    /// The URDF robot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of scalar coordinates (length of `q`).
    pub fn dof_count(&self) -> usize {
        self.dofs.len()
    }

    /// The coordinates, in `q` order.
    pub fn dofs(&self) -> &[Dof] {
        &self.dofs
    }

    /// All frames (URDF links), in depth-first order from the root.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// The frame called `name`, if the URDF has that link.
    pub fn frame_id(&self, name: &str) -> Option<FrameId> {
        self.frame_index.get(name).copied()
    }

    /// The frame's data. Ids come from this model, so this only fails for a foreign id.
    pub fn frame(&self, id: FrameId) -> Option<&Frame> {
        self.frames.get(id.0)
    }

    /// Index into `q` of the coordinate called `name` (a revolute/prismatic/continuous joint name,
    /// or `<floating joint>_{x,y,z,roll,pitch,yaw}`).
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dof_index.get(name).copied()
    }

    /// Indices into `q` of a floating base's six coordinates (x, y, z, roll, pitch, yaw), if the
    /// model has a floating joint.
    pub fn floating_base(&self) -> Option<[usize; 6]> {
        let i = self
            .dofs
            .iter()
            .position(|d| d.name == format!("{}_x", d.joint))?;
        let j = &self.dofs[i].joint;
        let idx = |s: &str| self.dof_index(&format!("{j}_{s}"));
        Some([
            idx("x")?,
            idx("y")?,
            idx("z")?,
            idx("roll")?,
            idx("pitch")?,
            idx("yaw")?,
        ])
    }

    /// Write named coordinate values (e.g. a robot state's joint names and positions) into `q`;
    /// names the model lacks are skipped. Returns how many names were known. All values are
    /// checked first, so on a NaN or infinite value `q` is left unchanged.
    pub fn set_named<V: Copy + Into<f64>>(
        &self,
        q: &mut [f64],
        names: &[String],
        values: &[V],
    ) -> Result<usize, NonFinite> {
        let pairs = names.iter().zip(values.iter().map(|&v| v.into()));
        if let Some((n, v)) = pairs.clone().find(|(_, v)| !v.is_finite()) {
            return Err(NonFinite {
                name: n.clone(),
                value: v,
            });
        }
        let mut known = 0;
        for (n, v) in pairs {
            if let Some(i) = self.dof_index(n).filter(|&i| i < q.len()) {
                q[i] = v;
                known += 1;
            }
        }
        Ok(known)
    }

    /// Set a floating base's six coordinates in `q` from a pose (position, quaternion w, x, y,
    /// z; the rotation as URDF roll, pitch, yaw). Returns false, changing nothing, for a model
    /// without a floating base (whatever the pose holds). A zero quaternion leaves the
    /// orientation as it is; a NaN or infinite value is an error and changes nothing.
    pub fn set_floating_base(
        &self,
        q: &mut [f64],
        translation: [f64; 3],
        quat_wxyz: [f64; 4],
    ) -> Result<bool, NonFinite> {
        let Some(ix) = self
            .floating_base()
            .filter(|ix| ix.iter().all(|&i| i < q.len()))
        else {
            return Ok(false);
        };
        let vals = translation.iter().chain(quat_wxyz.iter());
        if let Some((i, &v)) = vals.enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(NonFinite {
                name: format!("pose[{i}]"),
                value: v,
            });
        }
        let [w, x, y, z] = quat_wxyz;
        for (k, v) in translation.into_iter().enumerate() {
            q[ix[k]] = v;
        }
        let quat = nalgebra::Quaternion::new(w, x, y, z);
        if quat.norm() > 1e-9 {
            let (roll, pitch, yaw) = nalgebra::UnitQuaternion::from_quaternion(quat).euler_angles();
            q[ix[3]] = roll;
            q[ix[4]] = pitch;
            q[ix[5]] = yaw;
        }
        Ok(true)
    }

    /// Indices into `q` of the coordinates of URDF joint `joint` (empty for fixed joints).
    pub fn joint_dofs(&self, joint: &str) -> Option<&[usize]> {
        self.joint_dofs.get(joint).map(Vec::as_slice)
    }

    /// The coordinates that move `frame` (those on its path from the base), in `q` order, which
    /// is base-to-tip order. Empty for a foreign id.
    pub fn chain_dofs(&self, frame: FrameId) -> Vec<usize> {
        let mut out = Vec::new();
        let mut b = self.frame_body.get(frame.0).copied().unwrap_or(NO_PARENT);
        while b != NO_PARENT {
            if let Some(d) = self.bodies[b].dof {
                out.push(d);
            }
            b = self.bodies[b].parent;
        }
        out.sort_unstable();
        out
    }

    /// Lever arms of the points rigidly attached to `frame` within `reach` of its origin: per
    /// coordinate on its chain (in `q` order), a bound `L_j` on `|∂p/∂q_j|` valid in every
    /// configuration (for a revolute coordinate the largest distance such a point can have from
    /// its axis, by the triangle inequality over the chain's origin offsets and the prismatic
    /// coordinates' ranges; 1 for a prismatic one). Along the straight joint-space motion
    /// `q(s) = q_a + s (q_b − q_a)` every such point moves by at most `s Σ_j |Δq_j| L_j`, the
    /// bound of conservative advancement (Schwarzer, Saha and Latombe, 2005). Infinite when a
    /// prismatic coordinate between the axis and the frame is unbounded. Empty for a foreign id.
    pub fn lever_arms(&self, frame: FrameId, reach: f64) -> Vec<(usize, f64)> {
        let mut out = Vec::new();
        let mut b = self.frame_body.get(frame.0).copied().unwrap_or(NO_PARENT);
        let mut arm = reach;
        while b != NO_PARENT {
            let body = &self.bodies[b];
            if let Some(d) = body.dof {
                match body.motion {
                    Motion::Revolute { .. } => out.push((d, arm)),
                    Motion::Prismatic { .. } => {
                        out.push((d, 1.0));
                        arm += self.lower[d].abs().max(self.upper[d].abs());
                    }
                    Motion::Fixed => {}
                }
            }
            arm += body.origin_pos.norm();
            b = body.parent;
        }
        out.sort_unstable_by_key(|&(d, _)| d);
        out
    }

    /// Lower position limits, in `q` order.
    pub fn lower_limits(&self) -> &[f64] {
        &self.lower
    }

    /// Upper position limits, in `q` order.
    pub fn upper_limits(&self) -> &[f64] {
        &self.upper
    }

    /// Velocity limits from the URDF, in `q` order (infinite where the URDF gives none).
    pub fn velocity_limits(&self) -> &[f64] {
        &self.velocity
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// True when every coordinate is within its limits widened by `tol`. A `q` of the wrong
    /// length is not within limits.
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        q.len() == self.dofs.len()
            && q.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(&x, (&lo, &hi))| x >= lo - tol && x <= hi + tol)
    }

    /// The coordinates outside their limits widened by `tol`, in `q` order. Entries of `q`
    /// beyond the model's coordinates are ignored.
    pub fn limit_violations<'a>(
        &'a self,
        q: &'a [f64],
        tol: f64,
    ) -> impl Iterator<Item = LimitViolation> + 'a {
        q.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .enumerate()
            .filter_map(move |(dof, (&value, (&lower, &upper)))| {
                let by = if value < lower - tol {
                    lower - value
                } else if value > upper + tol {
                    value - upper
                } else if value.is_nan() {
                    f64::NAN
                } else {
                    return None;
                };
                Some(LimitViolation {
                    dof,
                    value,
                    lower,
                    upper,
                    by,
                })
            })
    }

    /// Clamps each coordinate of `q` into its limits (entries beyond the model's are untouched).
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for (x, (&lo, &hi)) in q.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *x = x.clamp(lo, hi);
        }
    }

    /// A configuration with every coordinate at 0 clamped into its limits.
    pub fn zero_configuration(&self) -> Vec<f64> {
        let mut q = vec![0.0; self.dofs.len()];
        self.clamp_to_limits(&mut q);
        q
    }

    pub(crate) fn set_velocity_limit(&mut self, dof: usize, limit: f64) {
        if let (Some(v), Some(d)) = (self.velocity.get_mut(dof), self.dofs.get_mut(dof)) {
            *v = limit;
            d.velocity = limit;
        }
    }
}

fn inertial(link: &urdf_rs::Link) -> Result<(f64, Vector3<f64>, Matrix3<f64>), ModelError> {
    let bad = |detail: &str| ModelError::BadInertial {
        link: link.name.clone(),
        detail: detail.to_string(),
    };
    let inert = &link.inertial;
    let mass = inert.mass.value;
    if !mass.is_finite() || mass < 0.0 {
        return Err(bad("mass must be finite and not negative"));
    }
    if !finite3(&inert.origin.xyz.0) || !finite3(&inert.origin.rpy.0) {
        return Err(bad("inertial origin is not finite"));
    }
    let i = &inert.inertia;
    let local = Matrix3::new(
        i.ixx, i.ixy, i.ixz, //
        i.ixy, i.iyy, i.iyz, //
        i.ixz, i.iyz, i.izz,
    );
    if local.iter().any(|x| !x.is_finite()) {
        return Err(bad("inertia is not finite"));
    }
    let r = rpy_matrix(&inert.origin.rpy.0);
    Ok((
        mass,
        Vector3::from(inert.origin.xyz.0),
        r * local * r.transpose(),
    ))
}

#[derive(Default)]
struct Builder {
    bodies: Vec<Body>,
    frames: Vec<Frame>,
    frame_body: Vec<usize>,
    dofs: Vec<Dof>,
}

impl Builder {
    fn push_body(
        &mut self,
        parent: usize,
        origin_rot: Matrix3<f64>,
        origin_pos: Vector3<f64>,
        motion: Option<(Motion, usize)>,
    ) -> usize {
        let (motion, dof, axis) = match motion {
            None => (Motion::Fixed, None, Vector3::zeros()),
            Some((m, dof)) => {
                let axis = match m {
                    Motion::Fixed => Vector3::zeros(),
                    Motion::Revolute { axis, sign } | Motion::Prismatic { axis, sign } => {
                        axis.vector() * sign
                    }
                };
                (m, Some(dof), axis)
            }
        };
        self.bodies.push(Body {
            parent,
            origin_rot,
            origin_pos,
            motion,
            dof,
            axis,
            mass: 0.0,
            com: Vector3::zeros(),
        });
        self.bodies.len() - 1
    }

    #[allow(clippy::too_many_arguments)]
    fn push_dof(
        &mut self,
        name: String,
        joint: &str,
        kind: DofKind,
        limits: (f64, f64, f64, f64),
        frame: FrameId,
    ) -> usize {
        let (lower, upper, velocity, effort) = limits;
        self.dofs.push(Dof {
            name,
            joint: joint.to_string(),
            kind,
            lower,
            upper,
            velocity,
            effort,
            frame,
        });
        self.dofs.len() - 1
    }

    /// Six bodies for a floating joint; returns the last one (the child link's body).
    fn floating(
        &mut self,
        joint: &str,
        parent: usize,
        rot: Matrix3<f64>,
        pos: Vector3<f64>,
    ) -> usize {
        let inf = f64::INFINITY;
        let free = (-inf, inf, inf, inf);
        let frame = FrameId(self.frames.len());
        let parts = [
            ("x", DofKind::Prismatic, Axis::X),
            ("y", DofKind::Prismatic, Axis::Y),
            ("z", DofKind::Prismatic, Axis::Z),
            ("yaw", DofKind::Revolute, Axis::Z),
            ("pitch", DofKind::Revolute, Axis::Y),
            ("roll", DofKind::Revolute, Axis::X),
        ];
        let mut body = parent;
        for (i, (suffix, kind, axis)) in parts.into_iter().enumerate() {
            let dof = self.push_dof(format!("{joint}_{suffix}"), joint, kind, free, frame);
            let motion = match kind {
                DofKind::Prismatic => Motion::Prismatic { axis, sign: 1.0 },
                DofKind::Revolute => Motion::Revolute { axis, sign: 1.0 },
            };
            let (r, p) = if i == 0 {
                (rot, pos)
            } else {
                (Matrix3::identity(), Vector3::zeros())
            };
            body = self.push_body(body, r, p, Some((motion, dof)));
        }
        // Keep q in the conventional x, y, z, roll, pitch, yaw order: the bodies apply yaw first
        // (outermost) but the coordinates are listed roll, pitch, yaw.
        let n = self.dofs.len();
        self.dofs[n - 3..].reverse();
        let (b_yaw, b_roll) = (self.bodies.len() - 3, self.bodies.len() - 1);
        self.bodies[b_yaw].dof = Some(n - 1);
        self.bodies[b_roll].dof = Some(n - 3);
        body
    }

    fn joint(
        &mut self,
        joint: &urdf_rs::Joint,
        parent: usize,
        frame: FrameId,
    ) -> Result<usize, ModelError> {
        use urdf_rs::JointType as J;
        if joint.mimic.is_some() {
            return Err(ModelError::UnsupportedMimic {
                joint: joint.name.clone(),
            });
        }
        let o = &joint.origin;
        if !finite3(&o.xyz.0) || !finite3(&o.rpy.0) {
            return Err(ModelError::Parse {
                message: format!("joint `{}` has a non-finite origin", joint.name),
            });
        }
        let rot = rpy_matrix(&o.rpy.0);
        let pos = Vector3::from(o.xyz.0);
        let axis = || -> Result<(Axis, f64), ModelError> {
            let v = Vector3::from(joint.axis.xyz.0);
            let norm = v.norm();
            if !norm.is_finite() || norm <= 1e-9 {
                return Err(ModelError::ZeroAxis {
                    joint: joint.name.clone(),
                });
            }
            Ok(Axis::from_unit(v / norm))
        };
        let lim = &joint.limit;
        let bounded = || -> Result<(f64, f64, f64, f64), ModelError> {
            if lim.lower > lim.upper {
                return Err(ModelError::InvertedLimits {
                    joint: joint.name.clone(),
                    lower: lim.lower,
                    upper: lim.upper,
                });
            }
            Ok((
                lim.lower,
                lim.upper,
                limit_or_inf(lim.velocity),
                limit_or_inf(lim.effort),
            ))
        };
        let name = joint.name.clone();
        Ok(match joint.joint_type {
            J::Fixed => self.push_body(parent, rot, pos, None),
            J::Revolute | J::Continuous => {
                let (axis, sign) = axis()?;
                let limits = if joint.joint_type == J::Continuous {
                    let inf = f64::INFINITY;
                    (
                        -inf,
                        inf,
                        limit_or_inf(lim.velocity),
                        limit_or_inf(lim.effort),
                    )
                } else {
                    bounded()?
                };
                let dof = self.push_dof(name, &joint.name, DofKind::Revolute, limits, frame);
                self.push_body(
                    parent,
                    rot,
                    pos,
                    Some((Motion::Revolute { axis, sign }, dof)),
                )
            }
            J::Prismatic => {
                let (axis, sign) = axis()?;
                let limits = bounded()?;
                let dof = self.push_dof(name, &joint.name, DofKind::Prismatic, limits, frame);
                self.push_body(
                    parent,
                    rot,
                    pos,
                    Some((Motion::Prismatic { axis, sign }, dof)),
                )
            }
            J::Floating => self.floating(&joint.name, parent, rot, pos),
            J::Planar | J::Spherical => {
                return Err(ModelError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{:?}", joint.joint_type).to_lowercase(),
                })
            }
        })
    }

    fn finish(self, name: String) -> Model {
        let n = self.bodies.len();
        let mut subtree_mass: Vec<f64> = self.bodies.iter().map(|b| b.mass).collect();
        for i in (0..n).rev() {
            let p = self.bodies[i].parent;
            if p != NO_PARENT {
                subtree_mass[p] += subtree_mass[i];
            }
        }
        let total_mass = self.bodies.iter().map(|b| b.mass).sum();
        let frame_index = self
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.name.clone(), FrameId(i)))
            .collect();
        let dof_index = self
            .dofs
            .iter()
            .enumerate()
            .map(|(i, d)| (d.name.clone(), i))
            .collect();
        let mut joint_dofs: HashMap<String, Vec<usize>> = HashMap::new();
        for f in &self.frames {
            if let Some(j) = &f.joint {
                joint_dofs.entry(j.clone()).or_default();
            }
        }
        for (i, d) in self.dofs.iter().enumerate() {
            joint_dofs.entry(d.joint.clone()).or_default().push(i);
        }
        Model {
            name,
            lower: self.dofs.iter().map(|d| d.lower).collect(),
            upper: self.dofs.iter().map(|d| d.upper).collect(),
            velocity: self.dofs.iter().map(|d| d.velocity).collect(),
            bodies: self.bodies,
            frames: self.frames,
            frame_body: self.frame_body,
            dofs: self.dofs,
            subtree_mass,
            total_mass,
            frame_index,
            dof_index,
            joint_dofs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6xX;

    const INERTIA: &str = r#"<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>"#;

    fn urdf(joints: &str) -> String {
        let links: String = ["a", "b", "c", "d"]
            .iter()
            .map(|l| format!(r#"<link name="{l}">{INERTIA}</link>"#))
            .collect();
        format!(r#"<robot name="t">{links}{joints}</robot>"#)
    }

    fn chain(kinds: [&str; 3]) -> String {
        let pairs = [("a", "b"), ("b", "c"), ("c", "d")];
        let joints: String = kinds
            .iter()
            .zip(pairs)
            .enumerate()
            .map(|(i, (k, (p, c)))| {
                format!(
                    r#"<joint name="j{i}" type="{k}"><parent link="{p}"/><child link="{c}"/>
                    <origin xyz="0 0 0.5" rpy="0.1 0.2 0.3"/><axis xyz="0 1 1"/>
                    <limit lower="-1" upper="2" effort="3" velocity="4"/></joint>"#
                )
            })
            .collect();
        urdf(&joints)
    }

    #[test]
    fn joint_types_map_to_coordinates() {
        let m = Model::from_urdf_str(&chain(["revolute", "continuous", "prismatic"])).unwrap();
        assert_eq!(m.dof_count(), 3);
        assert_eq!(m.frame_count(), 4);
        assert_eq!(m.lower_limits(), &[-1.0, f64::NEG_INFINITY, -1.0]);
        assert_eq!(m.upper_limits(), &[2.0, f64::INFINITY, 2.0]);
        assert_eq!(m.velocity_limits(), &[4.0, 4.0, 4.0]);
        assert_eq!(m.dofs()[2].kind, DofKind::Prismatic);
        assert_eq!(m.total_mass(), 4.0);
        let fixed = Model::from_urdf_str(&chain(["fixed", "revolute", "fixed"])).unwrap();
        assert_eq!(fixed.dof_count(), 1);
        assert_eq!(fixed.joint_dofs("j0"), Some(&[][..]));
        assert_eq!(fixed.joint_dofs("j1"), Some(&[0][..]));
    }

    #[test]
    fn floating_joint_is_six_coordinates_xyz_rpy() {
        let m = Model::from_urdf_str(&chain(["floating", "revolute", "fixed"])).unwrap();
        let names: Vec<&str> = m.dofs().iter().map(|d| d.name.as_str()).collect();
        assert_eq!(
            names,
            ["j0_x", "j0_y", "j0_z", "j0_roll", "j0_pitch", "j0_yaw", "j1"]
        );
        let b = m.frame_id("b").unwrap();
        let a = m.frame_id("a").unwrap();
        let mut s = m.new_state();
        let q = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 0.0];
        m.forward_kinematics(&q, &mut s).unwrap();
        // Child pose = origin * translation(x, y, z) * R(roll, pitch, yaw).
        let origin = Pose {
            rotation: Rotation3::from_euler_angles(0.1, 0.2, 0.3).into_inner(),
            translation: Vector3::new(0.0, 0.0, 0.5),
        };
        let free = Pose {
            rotation: Rotation3::from_euler_angles(0.4, -0.5, 0.6).into_inner(),
            translation: Vector3::new(0.1, -0.2, 0.3),
        };
        let expected = s.pose(a).unwrap().compose(&origin).compose(&free);
        let got = s.pose(b).unwrap();
        assert!((got.rotation - expected.rotation).amax() < 1e-12);
        assert!((got.translation - expected.translation).amax() < 1e-12);
        // The x, y, z columns of the base Jacobian are the origin's axes.
        let mut j = Matrix6xX::zeros(7);
        m.frame_jacobian(&s, b, &mut j).unwrap();
        for k in 0..3 {
            let axis = origin.rotation.column(k);
            assert!((j.fixed_view::<3, 1>(0, k) - axis).amax() < 1e-12);
            assert_eq!(j.fixed_view::<3, 1>(3, k).amax(), 0.0);
        }
    }

    use crate::kinematics::Pose;

    #[test]
    fn malformed_trees_are_errors() {
        let two_roots =
            urdf(r#"<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>"#);
        assert!(matches!(
            Model::from_urdf_str(&two_roots),
            Err(ModelError::NotATree { .. })
        ));
        let two_parents = chain(["fixed", "fixed", "fixed"]).replace(
            r#"<parent link="b"/><child link="c"/>"#,
            r#"<parent link="a"/><child link="b"/>"#,
        );
        match Model::from_urdf_str(&two_parents) {
            Err(ModelError::SeveralParents {
                link,
                first,
                second,
            }) => {
                assert_eq!(
                    (link.as_str(), first.as_str(), second.as_str()),
                    ("b", "j0", "j1")
                );
            }
            other => panic!("{other:?}"),
        }
        let cycle = chain(["fixed", "fixed", "fixed"]).replace(
            r#"<parent link="a"/><child link="b"/>"#,
            r#"<parent link="d"/><child link="b"/>"#,
        );
        assert!(matches!(
            Model::from_urdf_str(&cycle),
            Err(ModelError::NotATree { .. })
        ));
    }

    #[test]
    fn unsupported_and_invalid_joints_are_errors() {
        match Model::from_urdf_str(&chain(["revolute", "planar", "fixed"])) {
            Err(ModelError::UnsupportedJoint { joint, kind }) => {
                assert_eq!((joint.as_str(), kind.as_str()), ("j1", "planar"));
            }
            other => panic!("{other:?}"),
        }
        let mimic = chain(["revolute", "revolute", "fixed"]).replace(
            r#"<child link="c"/>"#,
            r#"<child link="c"/><mimic joint="j0" multiplier="1"/>"#,
        );
        assert!(matches!(
            Model::from_urdf_str(&mimic),
            Err(ModelError::UnsupportedMimic { joint }) if joint == "j1"
        ));
        let zero_axis = chain(["revolute", "fixed", "fixed"]).replace("0 1 1", "0 0 0");
        assert!(matches!(
            Model::from_urdf_str(&zero_axis),
            Err(ModelError::ZeroAxis { joint }) if joint == "j0"
        ));
        let inverted =
            chain(["revolute", "fixed", "fixed"]).replace(r#"upper="2""#, r#"upper="-2""#);
        assert!(matches!(
            Model::from_urdf_str(&inverted),
            Err(ModelError::InvertedLimits { .. })
        ));
        assert!(matches!(
            Model::from_urdf_str("<robot"),
            Err(ModelError::Parse { .. })
        ));
    }

    #[test]
    fn chain_dofs_are_the_ancestors_in_q_order() {
        let branch = chain(["revolute", "revolute", "revolute"]).replace(
            r#"<parent link="c"/><child link="d"/>"#,
            r#"<parent link="b"/><child link="d"/>"#,
        );
        let m = Model::from_urdf_str(&branch).unwrap();
        let idx = |j: &str| m.dof_index(j).unwrap();
        assert_eq!(
            m.chain_dofs(m.frame_id("c").unwrap()),
            vec![idx("j0"), idx("j1")]
        );
        assert_eq!(
            m.chain_dofs(m.frame_id("d").unwrap()),
            vec![idx("j0"), idx("j2")]
        );
        assert_eq!(m.chain_dofs(m.frame_id("a").unwrap()), Vec::<usize>::new());
    }

    #[test]
    fn limit_queries() {
        let m = Model::from_urdf_str(&chain(["revolute", "continuous", "prismatic"])).unwrap();
        assert!(m.within_limits(&[0.0, 100.0, 1.0], 0.0));
        assert!(!m.within_limits(&[0.0, 0.0], 0.0));
        assert!(!m.within_limits(&[2.05, 0.0, 0.0], 0.01));
        assert!(m.within_limits(&[2.05, 0.0, 0.0], 0.1));
        let v: Vec<LimitViolation> = m.limit_violations(&[-1.5, 1e9, 2.25], 0.0).collect();
        assert_eq!(v.len(), 2);
        assert_eq!((v[0].dof, v[0].by), (0, 0.5));
        assert_eq!((v[1].dof, v[1].by), (2, 0.25));
        let mut q = [-1.5, 1e9, 2.25];
        m.clamp_to_limits(&mut q);
        assert_eq!(q, [-1.0, 1e9, 2.0]);
        assert_eq!(m.zero_configuration(), vec![0.0, 0.0, 0.0]);
    }
}
