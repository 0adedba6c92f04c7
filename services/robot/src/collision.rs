//! Collision geometry: primitives per link (the URDF's `<collision>` boxes, cylinders, capsules
//! and spheres, plus `[[collision.shapes]]` from the TOML for links the URDF leaves bare), the
//! allowed-collision list (`[[collision.allowed]]`), and signed distances with witness points
//! from [parry3d](https://parry.rs) (GJK for separated shapes, EPA for penetrating ones).
//!
//! Shapes are fixed to frames: a shape's pose in the base frame is the frame's pose (from
//! [`Model::forward_kinematics`]) times its origin. Cylinders and capsules run along their local
//! z axis, as in URDF.
//!
//! [`allowed_by_sampling`] is the setup assistant: it samples the configuration space and lists
//! the pairs of links that are adjacent, in contact in every sample, or in none.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use parry3d_f64::glamx::{DPose3, DQuat, DVec3};
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, SharedShape};
use rand::{Rng, SeedableRng};

use crate::config::CollisionConfig;
use crate::error::ConfigError;
use crate::kinematics::{KinematicState, Pose};
use crate::model::{FrameId, Model};

pub use parry3d_f64 as parry;

/// A convex primitive, in its own coordinates (cylinders and capsules along z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// Edge lengths.
    Box {
        size: [f64; 3],
    },
    /// Length along z.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Length between the two sphere centres, along z.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
}

impl Primitive {
    /// The parry shape and the fixed transform from the primitive's coordinates to the parry
    /// shape's (parry's cylinder runs along y).
    pub fn parry_shape(&self) -> (SharedShape, Pose) {
        match *self {
            Primitive::Box { size } => (
                SharedShape::new(Cuboid::new(DVec3::new(
                    size[0] / 2.0,
                    size[1] / 2.0,
                    size[2] / 2.0,
                ))),
                Pose::identity(),
            ),
            Primitive::Cylinder { radius, length } => (
                SharedShape::new(Cylinder::new(length / 2.0, radius)),
                // Rx(90 deg) maps parry's y axis onto z.
                Pose {
                    rotation: Rotation3::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0)
                        .into_inner(),
                    translation: Vector3::zeros(),
                },
            ),
            Primitive::Capsule { radius, length } => (
                SharedShape::new(Capsule::new_z(length / 2.0, radius)),
                Pose::identity(),
            ),
            Primitive::Sphere { radius } => (SharedShape::new(Ball::new(radius)), Pose::identity()),
        }
    }

    /// Half the largest extent from the shape's origin (a bounding-sphere radius).
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Primitive::Box { size } => {
                0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt()
            }
            Primitive::Cylinder { radius, length } => {
                (radius * radius + length * length / 4.0).sqrt()
            }
            Primitive::Capsule { radius, length } => radius + length / 2.0,
            Primitive::Sphere { radius } => radius,
        }
    }

    fn check(&self, key: &str) -> Result<(), ConfigError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        let good = match *self {
            Primitive::Box { size } => size.iter().all(|&x| ok(x)),
            Primitive::Cylinder { radius, length } => ok(radius) && ok(length),
            Primitive::Capsule { radius, length } => {
                ok(radius) && length.is_finite() && length >= 0.0
            }
            Primitive::Sphere { radius } => ok(radius),
        };
        if good {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                key: key.to_string(),
                detail: format!("{self:?}: sizes must be finite and positive"),
            })
        }
    }
}

/// Where a shape came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeSource {
    Urdf,
    Toml,
}

/// One primitive fixed to one frame.
#[derive(Debug, Clone)]
pub struct LinkShape {
    pub frame: FrameId,
    /// Pose of the primitive in frame coordinates.
    pub origin: Pose,
    pub primitive: Primitive,
    pub source: ShapeSource,
    shape: SharedShape,
    /// `origin` times the primitive-to-parry fix.
    parry_origin: Pose,
}

impl LinkShape {
    pub fn new(frame: FrameId, origin: Pose, primitive: Primitive, source: ShapeSource) -> Self {
        let (shape, fix) = primitive.parry_shape();
        LinkShape {
            frame,
            origin,
            primitive,
            source,
            shape,
            parry_origin: origin.compose(&fix),
        }
    }

    /// The parry shape (in parry's own coordinates; see [`LinkShape::parry_pose`]).
    pub fn shape(&self) -> &SharedShape {
        &self.shape
    }

    /// Pose of the parry shape in the base frame, for the frame at `frame_pose`.
    pub fn parry_pose(&self, frame_pose: &Pose) -> Pose {
        frame_pose.compose(&self.parry_origin)
    }
}

/// Why a pair of links is not checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum AllowedReason {
    /// Joined by a joint (parent and child, across frames without geometry).
    Adjacent,
    /// In contact in every sampled configuration.
    Always,
    /// In contact at the robot's nominal posture (overlapping shells of one assembly).
    Default,
    /// In contact in none of the sampled configurations.
    Never,
    /// Written by hand.
    User,
}

impl AllowedReason {
    pub fn as_str(self) -> &'static str {
        match self {
            AllowedReason::Adjacent => "adjacent",
            AllowedReason::Always => "always",
            AllowedReason::Default => "default",
            AllowedReason::Never => "never",
            AllowedReason::User => "user",
        }
    }

    pub fn parse(s: &str) -> Option<AllowedReason> {
        Some(match s {
            "adjacent" => AllowedReason::Adjacent,
            "always" => AllowedReason::Always,
            "default" => AllowedReason::Default,
            "never" => AllowedReason::Never,
            "user" => AllowedReason::User,
            _ => return None,
        })
    }
}

/// Signed distance between two shapes with its witness points, in base-frame coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Positive apart, negative penetrating (minus the penetration depth). Metres.
    pub distance: f64,
    /// Witness point on the first shape.
    pub point_a: Vector3<f64>,
    /// Witness point on the second shape.
    pub point_b: Vector3<f64>,
    /// Unit normal pointing from the first shape towards the second: moving the second shape
    /// along it increases the distance.
    pub normal: Vector3<f64>,
}

/// The parry pose of a [`Pose`]. Its rotation is taken as orthonormal (Shepperd's direct
/// conversion, then normalised): `UnitQuaternion::from_matrix`'s iterative nearest-rotation
/// search took a third of a collision-aware plan's time.
pub fn to_parry(p: &Pose) -> DPose3 {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(p.rotation));
    DPose3::from_parts(
        DVec3::new(p.translation.x, p.translation.y, p.translation.z),
        DQuat::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn from_dvec(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// The signed distance of two parry shapes at base-frame poses, when it is below `max_distance`
/// (None beyond it, and for a pair of shapes parry cannot query).
pub fn proximity(
    a: &SharedShape,
    pose_a: &Pose,
    b: &SharedShape,
    pose_b: &Pose,
    max_distance: f64,
) -> Option<Proximity> {
    let (pa, pb) = (to_parry(pose_a), to_parry(pose_b));
    let c = parry3d_f64::query::contact(&pa, a.as_ref(), &pb, b.as_ref(), max_distance)
        .ok()
        .flatten()?;
    Some(Proximity {
        distance: c.dist,
        point_a: from_dvec(c.point1),
        point_b: from_dvec(c.point2),
        normal: from_dvec(c.normal1),
    })
}

/// A robot's collision geometry and the pairs of links checked against each other.
#[derive(Debug, Clone)]
pub struct CollisionModel {
    shapes: Vec<LinkShape>,
    /// Shape indices of each frame (empty for frames without geometry).
    by_frame: Vec<Vec<usize>>,
    allowed: BTreeMap<(FrameId, FrameId), AllowedReason>,
    /// Frames with geometry, in frame order.
    links: Vec<FrameId>,
}

fn ordered(a: FrameId, b: FrameId) -> (FrameId, FrameId) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

fn rpy_pose(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Pose {
        rotation: Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).into_inner(),
        translation: Vector3::from(xyz),
    }
}

impl CollisionModel {
    /// The URDF's primitives and the TOML's `[collision]`, checked: every link named exists, sizes
    /// are finite and positive, a link with only mesh geometry in the URDF has TOML primitives,
    /// allowed pairs name two different links with geometry and a known reason.
    pub fn build(
        urdf: &urdf_rs::Robot,
        model: &Model,
        config: &CollisionConfig,
    ) -> Result<CollisionModel, ConfigError> {
        let mut shapes = Vec::new();
        let mut mesh_only = Vec::new();
        for (i, name) in config.replace_urdf.iter().enumerate() {
            let key = format!("collision.replace_urdf[{i}]");
            if model.frame_id(name).is_none() {
                return Err(ConfigError::UnknownLink {
                    key,
                    link: name.clone(),
                });
            }
            if !config.shapes.iter().any(|s| &s.link == name) {
                return Err(ConfigError::Invalid {
                    key,
                    detail: format!(
                        "link `{name}` replaces its URDF primitives but has no [[collision.shapes]]"
                    ),
                });
            }
        }
        for link in &urdf.links {
            let Some(frame) = model.frame_id(&link.name) else {
                continue;
            };
            if config.replace_urdf.contains(&link.name) {
                continue;
            }
            let mut any_mesh = false;
            for (i, c) in link.collision.iter().enumerate() {
                let key = format!("urdf link `{}` collision {i}", link.name);
                let primitive = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => Primitive::Box { size: size.0 },
                    urdf_rs::Geometry::Cylinder { radius, length } => Primitive::Cylinder {
                        radius: *radius,
                        length: *length,
                    },
                    urdf_rs::Geometry::Capsule { radius, length } => Primitive::Capsule {
                        radius: *radius,
                        length: *length,
                    },
                    // A zero-radius sphere is a contact point (Drake's feet), not a volume.
                    urdf_rs::Geometry::Sphere { radius } if *radius == 0.0 => continue,
                    urdf_rs::Geometry::Sphere { radius } => Primitive::Sphere { radius: *radius },
                    urdf_rs::Geometry::Mesh { .. } => {
                        any_mesh = true;
                        continue;
                    }
                };
                primitive.check(&key)?;
                let origin = rpy_pose(c.origin.xyz.0, c.origin.rpy.0);
                if origin.translation.iter().any(|x| !x.is_finite())
                    || origin.rotation.iter().any(|x| !x.is_finite())
                {
                    return Err(ConfigError::Invalid {
                        key,
                        detail: "origin is not finite".into(),
                    });
                }
                shapes.push(LinkShape::new(frame, origin, primitive, ShapeSource::Urdf));
            }
            if any_mesh {
                mesh_only.push((frame, link.name.clone()));
            }
        }
        for (i, s) in config.shapes.iter().enumerate() {
            let key = |f: &str| format!("collision.shapes[{i}].{f}");
            let frame = model
                .frame_id(&s.link)
                .ok_or_else(|| ConfigError::UnknownLink {
                    key: key("link"),
                    link: s.link.clone(),
                })?;
            let n = |want: usize| -> Result<(), ConfigError> {
                if s.size.len() == want {
                    Ok(())
                } else {
                    Err(ConfigError::Invalid {
                        key: key("size"),
                        detail: format!("a {} needs {want} numbers, got {}", s.kind, s.size.len()),
                    })
                }
            };
            let primitive = match s.kind.as_str() {
                "box" => {
                    n(3)?;
                    Primitive::Box {
                        size: [s.size[0], s.size[1], s.size[2]],
                    }
                }
                "cylinder" => {
                    n(2)?;
                    Primitive::Cylinder {
                        radius: s.size[0],
                        length: s.size[1],
                    }
                }
                "capsule" => {
                    n(2)?;
                    Primitive::Capsule {
                        radius: s.size[0],
                        length: s.size[1],
                    }
                }
                "sphere" => {
                    n(1)?;
                    Primitive::Sphere { radius: s.size[0] }
                }
                other => {
                    return Err(ConfigError::Invalid {
                        key: key("kind"),
                        detail: format!(
                            "unknown shape kind `{other}` (box, cylinder, capsule, sphere)"
                        ),
                    })
                }
            };
            primitive.check(&key("size"))?;
            if s.xyz.iter().chain(s.rpy.iter()).any(|x| !x.is_finite()) {
                return Err(ConfigError::Invalid {
                    key: key("xyz"),
                    detail: "origin must be finite".into(),
                });
            }
            shapes.push(LinkShape::new(
                frame,
                rpy_pose(s.xyz, s.rpy),
                primitive,
                ShapeSource::Toml,
            ));
        }
        let mut by_frame = vec![Vec::new(); model.frame_count()];
        for (i, s) in shapes.iter().enumerate() {
            by_frame[s.frame.index()].push(i);
        }
        for (frame, name) in mesh_only {
            if by_frame[frame.index()].is_empty() {
                return Err(ConfigError::Invalid {
                    key: "collision.shapes".into(),
                    detail: format!(
                        "link `{name}` has only mesh collision geometry in the URDF; give it primitives in [[collision.shapes]]"
                    ),
                });
            }
        }
        let links: Vec<FrameId> = (0..model.frame_count())
            .filter(|&f| !by_frame[f].is_empty())
            .map(FrameId)
            .collect();
        let mut allowed = BTreeMap::new();
        for (i, p) in config.allowed.iter().enumerate() {
            let key = |f: &str| format!("collision.allowed[{i}].{f}");
            let get = |f: &str, name: &str| -> Result<FrameId, ConfigError> {
                let id = model
                    .frame_id(name)
                    .ok_or_else(|| ConfigError::UnknownLink {
                        key: key(f),
                        link: name.to_string(),
                    })?;
                if by_frame[id.index()].is_empty() {
                    return Err(ConfigError::Invalid {
                        key: key(f),
                        detail: format!("link `{name}` has no collision geometry"),
                    });
                }
                Ok(id)
            };
            let (a, b) = (get("a", &p.a)?, get("b", &p.b)?);
            if a == b {
                return Err(ConfigError::Invalid {
                    key: key("b"),
                    detail: format!("a link cannot be paired with itself (`{}`)", p.a),
                });
            }
            let reason = AllowedReason::parse(&p.reason).ok_or_else(|| ConfigError::Invalid {
                key: key("reason"),
                detail: format!(
                    "unknown reason `{}` (adjacent, always, default, never, user)",
                    p.reason
                ),
            })?;
            if allowed.insert(ordered(a, b), reason).is_some() {
                return Err(ConfigError::Invalid {
                    key: key("b"),
                    detail: format!("the pair `{}` / `{}` is listed twice", p.a, p.b),
                });
            }
        }
        Ok(CollisionModel {
            shapes,
            by_frame,
            allowed,
            links,
        })
    }

    pub fn shapes(&self) -> &[LinkShape] {
        &self.shapes
    }

    /// Indices into [`CollisionModel::shapes`] of the shapes on `frame`.
    pub fn shapes_of(&self, frame: FrameId) -> &[usize] {
        self.by_frame
            .get(frame.index())
            .map_or(&[], |v| v.as_slice())
    }

    /// Frames that carry geometry, in frame order.
    pub fn links(&self) -> &[FrameId] {
        &self.links
    }

    /// Why the pair is not checked, if it is not.
    pub fn allowed(&self, a: FrameId, b: FrameId) -> Option<AllowedReason> {
        self.allowed.get(&ordered(a, b)).copied()
    }

    /// The allowed pairs.
    pub fn allowed_pairs(&self) -> impl Iterator<Item = (FrameId, FrameId, AllowedReason)> + '_ {
        self.allowed.iter().map(|(&(a, b), &r)| (a, b, r))
    }

    /// Pairs of links checked for self-collision: both carry geometry, different, not allowed.
    pub fn checked_pairs(&self) -> Vec<(FrameId, FrameId)> {
        let mut out = Vec::new();
        for (i, &a) in self.links.iter().enumerate() {
            for &b in &self.links[i + 1..] {
                if self.allowed(a, b).is_none() {
                    out.push((a, b));
                }
            }
        }
        out
    }

    /// The closest pair of shapes between the links `a` and `b` when closer than `max_distance`.
    pub fn link_proximity(
        &self,
        state: &KinematicState,
        a: FrameId,
        b: FrameId,
        max_distance: f64,
    ) -> Option<Proximity> {
        let (pa, pb) = (state.pose(a).ok()?, state.pose(b).ok()?);
        let mut best: Option<Proximity> = None;
        for &i in self.shapes_of(a) {
            let si = &self.shapes[i];
            let posei = si.parry_pose(&pa);
            for &j in self.shapes_of(b) {
                let sj = &self.shapes[j];
                let posej = sj.parry_pose(&pb);
                let reach = si.primitive.bounding_radius() + sj.primitive.bounding_radius();
                if (posei.translation - posej.translation).norm() > reach + max_distance {
                    continue;
                }
                if let Some(p) = proximity(&si.shape, &posei, &sj.shape, &posej, max_distance) {
                    if best.is_none_or(|b| p.distance < b.distance) {
                        best = Some(p);
                    }
                }
            }
        }
        best
    }

    /// The closest pair of shapes between link `a` and a shape at `pose_b` (base frame), when
    /// closer than `max_distance`.
    pub fn link_shape_proximity(
        &self,
        state: &KinematicState,
        a: FrameId,
        b: &SharedShape,
        pose_b: &Pose,
        radius_b: f64,
        max_distance: f64,
    ) -> Option<Proximity> {
        let pa = state.pose(a).ok()?;
        let mut best: Option<Proximity> = None;
        for &i in self.shapes_of(a) {
            let si = &self.shapes[i];
            let posei = si.parry_pose(&pa);
            let reach = si.primitive.bounding_radius() + radius_b;
            if (posei.translation - pose_b.translation).norm() > reach + max_distance {
                continue;
            }
            if let Some(p) = proximity(&si.shape, &posei, b, pose_b, max_distance) {
                if best.is_none_or(|b| p.distance < b.distance) {
                    best = Some(p);
                }
            }
        }
        best
    }

    /// The smallest gap between the bounding spheres of a shape of `a` and one of `b` at the
    /// state (negative when they overlap; infinite when either has no geometry).
    pub fn sphere_gap(&self, state: &KinematicState, a: FrameId, b: FrameId) -> f64 {
        let (Ok(pa), Ok(pb)) = (state.pose(a), state.pose(b)) else {
            return f64::INFINITY;
        };
        let mut best = f64::INFINITY;
        for &i in self.shapes_of(a) {
            let si = &self.shapes[i];
            let ci = si.parry_pose(&pa).translation;
            for &j in self.shapes_of(b) {
                let sj = &self.shapes[j];
                let cj = sj.parry_pose(&pb).translation;
                let gap = (ci - cj).norm()
                    - si.primitive.bounding_radius()
                    - sj.primitive.bounding_radius();
                best = best.min(gap);
            }
        }
        best
    }

    /// Pairs of checked links closer than `margin` at the state (negative = penetrating).
    pub fn self_contacts(
        &self,
        state: &KinematicState,
        margin: f64,
    ) -> Vec<(FrameId, FrameId, Proximity)> {
        self.checked_pairs()
            .into_iter()
            .filter_map(|(a, b)| {
                self.link_proximity(state, a, b, margin)
                    .filter(|p| p.distance < margin)
                    .map(|p| (a, b, p))
            })
            .collect()
    }
}

/// One generated entry of the allowed-collision list.
#[derive(Debug, Clone, PartialEq)]
pub struct AllowedPair {
    pub a: String,
    pub b: String,
    pub reason: AllowedReason,
    /// In how many of the samples the pair was in contact.
    pub contacts: usize,
}

/// What [`allowed_by_sampling`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupReport {
    pub samples: usize,
    /// Pairs of links with geometry considered.
    pub pairs: usize,
    pub allowed: Vec<AllowedPair>,
    /// Pairs in contact in none of the samples that the contact search
    /// ([`search_contact`]) brought into contact: they stay checked. Names.
    pub found_by_search: Vec<(String, String)>,
}

/// Descent steps of [`search_contact`] from one start.
const SEARCH_STEPS: usize = 40;
/// Starts of the contact search per pair (the samples where it came closest).
const SEARCH_STARTS: usize = 3;

/// A local search for a configuration where links `a` and `b` touch, from `start`: Gauss-Newton
/// steps on the pair's signed distance `d(q)` towards `d = -5 mm`, with the gradient through the
/// witness points' Jacobians (`∇d = nᵀ (J_b(p_b) − J_a(p_a))`, as the planner's collision term
/// linearises it), each step at most 0.2 rad per coordinate, clamped to the joint limits;
/// `frozen` coordinates (a floating base) do not move. The configuration in contact, if one is
/// reached within [`SEARCH_STEPS`] steps.
///
/// Uniform sampling misses contacts that need several joints at once: on the dual-arm robot both
/// arms must reach across the mid-plane, and in 10 000 samples ten pairs of its 121 cross-arm
/// pairs touched once each, the others never (several came within 6 mm), so every cross-arm pair
/// was listed `never` and nothing kept the arms apart.
pub fn search_contact(
    model: &Model,
    collision: &CollisionModel,
    a: FrameId,
    b: FrameId,
    start: &[f64],
    frozen: &BTreeSet<usize>,
) -> Option<Vec<f64>> {
    let n = model.dof_count();
    let mut q = start.to_vec();
    let mut state = model.new_state();
    let mut ja = nalgebra::Matrix6xX::zeros(n);
    let mut jb = nalgebra::Matrix6xX::zeros(n);
    for _ in 0..=SEARCH_STEPS {
        model.forward_kinematics(&q, &mut state).ok()?;
        let p = collision.link_proximity(&state, a, b, 100.0)?;
        if p.distance < 0.0 {
            return Some(q);
        }
        let (fa, fb) = (state.pose(a).ok()?, state.pose(b).ok()?);
        let la = fa.inverse().transform_point(&p.point_a);
        let lb = fb.inverse().transform_point(&p.point_b);
        model.point_jacobian(&state, a, &la, &mut ja).ok()?;
        model.point_jacobian(&state, b, &lb, &mut jb).ok()?;
        let mut g = vec![0.0; n];
        let mut g2 = 0.0;
        for (d, gd) in g.iter_mut().enumerate() {
            if frozen.contains(&d) {
                continue;
            }
            let col = jb.fixed_view::<3, 1>(0, d) - ja.fixed_view::<3, 1>(0, d);
            *gd = p.normal.dot(&col);
            g2 += *gd * *gd;
        }
        if g2 < 1e-12 {
            return None;
        }
        let scale = (p.distance + 0.005) / g2;
        for (d, x) in q.iter_mut().enumerate() {
            let step = (scale * g[d]).clamp(-0.2, 0.2);
            *x -= step;
            let (lo, hi) = (model.lower_limits()[d], model.upper_limits()[d]);
            if lo.is_finite() && hi.is_finite() {
                *x = x.clamp(lo, hi);
            }
        }
    }
    None
}

/// The setup assistant: samples `samples` configurations uniformly within the joint limits
/// (coordinates without finite limits: within ±π, a floating base at its zero pose) with a seeded
/// ChaCha generator, and lists the pairs of links (with geometry) that are adjacent (joined by a
/// joint, across frames without geometry), in contact at the `nominal` posture (`default`), in
/// every sample (`always`), or in none (`never`), as MoveIt's setup assistant does. A contact is
/// a signed distance below zero. A pair in contact in none of the samples is `never` only when
/// [`search_contact`], started from the three samples where the pair came closest, cannot bring it into
/// contact either (rare contacts, such as the two arms of the dual-arm robot reaching across,
/// escape uniform sampling). Hand-written `user` pairs of the model's current list are kept.
/// Deterministic for a seed.
pub fn allowed_by_sampling(
    model: &Model,
    collision: &CollisionModel,
    nominal: &[f64],
    samples: usize,
    seed: u64,
) -> SetupReport {
    let links = collision.links().to_vec();
    let has_geom: BTreeSet<FrameId> = links.iter().copied().collect();
    // Adjacent: the nearest ancestor with geometry, through frames without.
    let mut adjacent = BTreeSet::new();
    for &l in &links {
        let mut p = model.frames()[l.index()].parent;
        while let Some(f) = p {
            if has_geom.contains(&f) {
                adjacent.insert(ordered(f, l));
                break;
            }
            p = model.frames()[f.index()].parent;
        }
    }
    let mut pairs = Vec::new();
    for (i, &a) in links.iter().enumerate() {
        for &b in &links[i + 1..] {
            pairs.push((a, b));
        }
    }
    let mut contacts = vec![0usize; pairs.len()];
    // Per pair, the samples whose shapes came closest (bounding spheres' gap), closest first:
    // where the contact search starts for a pair never in contact.
    let mut closest: Vec<Vec<(f64, Vec<f64>)>> = vec![Vec::new(); pairs.len()];
    let mut at_nominal = vec![false; pairs.len()];
    let mut state = model.new_state();
    if model.forward_kinematics(nominal, &mut state).is_ok() {
        for (k, &(a, b)) in pairs.iter().enumerate() {
            at_nominal[k] = collision
                .link_proximity(&state, a, b, 0.0)
                .is_some_and(|p| p.distance < 0.0);
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut q = nominal.to_vec();
    let floating: BTreeSet<usize> = model.floating_base().into_iter().flatten().collect();
    for _ in 0..samples {
        for (d, x) in q.iter_mut().enumerate() {
            if floating.contains(&d) {
                *x = 0.0;
                continue;
            }
            let (lo, hi) = (model.lower_limits()[d], model.upper_limits()[d]);
            let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                (lo, hi)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            *x = if hi > lo { rng.gen_range(lo..=hi) } else { lo };
        }
        if model.forward_kinematics(&q, &mut state).is_err() {
            continue;
        }
        for (k, &(a, b)) in pairs.iter().enumerate() {
            if collision
                .link_proximity(&state, a, b, 0.0)
                .is_some_and(|p| p.distance < 0.0)
            {
                contacts[k] += 1;
            } else if contacts[k] == 0 {
                let gap = collision.sphere_gap(&state, a, b);
                let c = &mut closest[k];
                if c.len() < SEARCH_STARTS || gap < c[c.len() - 1].0 {
                    let at = c.partition_point(|(g, _)| *g <= gap);
                    c.insert(at, (gap, q.clone()));
                    c.truncate(SEARCH_STARTS);
                }
            }
        }
    }
    let mut found_by_search = Vec::new();
    let mut searched = vec![false; pairs.len()];
    for (k, &(a, b)) in pairs.iter().enumerate() {
        if samples == 0 || contacts[k] > 0 || adjacent.contains(&(a, b)) || at_nominal[k] {
            continue;
        }
        searched[k] = closest[k]
            .iter()
            .any(|(_, start)| search_contact(model, collision, a, b, start, &floating).is_some());
    }
    let name = |f: FrameId| model.frames()[f.index()].name.clone();
    let mut allowed = Vec::new();
    for (k, &(a, b)) in pairs.iter().enumerate() {
        let reason = if adjacent.contains(&(a, b)) {
            Some(AllowedReason::Adjacent)
        } else if collision.allowed(a, b) == Some(AllowedReason::User) {
            Some(AllowedReason::User)
        } else if samples > 0 && contacts[k] == samples {
            Some(AllowedReason::Always)
        } else if at_nominal[k] {
            Some(AllowedReason::Default)
        } else if contacts[k] == 0 && !searched[k] {
            Some(AllowedReason::Never)
        } else {
            if searched[k] {
                found_by_search.push((name(a), name(b)));
            }
            None
        };
        if let Some(reason) = reason {
            allowed.push(AllowedPair {
                a: name(a),
                b: name(b),
                reason,
                contacts: contacts[k],
            });
        }
    }
    SetupReport {
        samples,
        pairs: pairs.len(),
        allowed,
        found_by_search,
    }
}

/// Marks the generated block in a robot TOML.
pub const SETUP_BEGIN: &str = "# BEGIN collision-setup: generated by `apprentice robot collision-setup`; edits are lost when it runs again";
pub const SETUP_END: &str = "# END collision-setup";

/// The TOML text with its generated `[[collision.allowed]]` block replaced by `report`'s (or the
/// block appended at the end when there is none). Everything outside the block is kept byte for
/// byte. A `[[collision.allowed]]` entry outside the block is an error (it would be listed
/// twice).
pub fn write_setup_block(toml_text: &str, report: &SetupReport) -> Result<String, ConfigError> {
    let mut block = String::new();
    block.push_str(SETUP_BEGIN);
    block.push('\n');
    block.push_str(&format!(
        "# {} samples, {} pairs of links with geometry, {} not checked.\n",
        report.samples,
        report.pairs,
        report.allowed.len()
    ));
    for p in &report.allowed {
        block.push_str(&format!(
            "[[collision.allowed]]\na = \"{}\"\nb = \"{}\"\nreason = \"{}\"\n",
            p.a,
            p.b,
            p.reason.as_str()
        ));
    }
    block.push_str(SETUP_END);
    block.push('\n');
    let (before, after) = match (toml_text.find(SETUP_BEGIN), toml_text.find(SETUP_END)) {
        (Some(b), Some(e)) if e > b => {
            let end = toml_text[e..]
                .find('\n')
                .map_or(toml_text.len(), |n| e + n + 1);
            (&toml_text[..b], &toml_text[end..])
        }
        (None, None) => (toml_text, ""),
        _ => {
            return Err(ConfigError::Invalid {
                key: "collision.allowed".into(),
                detail: format!(
                    "the file has one of `{SETUP_BEGIN}` / `{SETUP_END}` without the other"
                ),
            })
        }
    };
    if before.contains("[[collision.allowed]]") || after.contains("[[collision.allowed]]") {
        return Err(ConfigError::Invalid {
            key: "collision.allowed".into(),
            detail: "[[collision.allowed]] entries outside the generated block; mark hand-written pairs with reason = \"user\" inside it, or remove them".into(),
        });
    }
    let mut out = before.to_string();
    if !out.is_empty() && !out.ends_with('\n') {
        out.push('\n');
    }
    if !out.is_empty() && !out.ends_with("\n\n") {
        out.push('\n');
    }
    out.push_str(&block);
    out.push_str(after);
    Ok(out)
}

/// The rotation taking z onto `dir` (for drawing and for placing capsules between two points).
pub fn z_to(dir: &Vector3<f64>) -> Matrix3<f64> {
    let n = dir.norm();
    if n < 1e-12 {
        return Matrix3::identity();
    }
    UnitQuaternion::rotation_between(&Vector3::z(), &(dir / n))
        .unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
        .to_rotation_matrix()
        .into_inner()
}
