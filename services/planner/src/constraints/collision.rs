//! Collision avoidance (`PlanRequest.collision`), linearised as TrajOpt does (Schulman et al.,
//! 2014, sec. IV): at an iterate every pair closer than the margin plus the check distance gives
//! one inequality `margin − d(q) <= 0` with the signed distance `d` and witness points from parry
//! (GJK apart, EPA in penetration) and its gradient through the witness points' Jacobians,
//! `∇d = nᵀ (J_b(p_b) − J_a(p_a))` (`n` the unit normal from `a` to `b`).
//!
//! Pairs: every robot link with geometry and every held object against every world object,
//! held objects against the links that do not hold them, and (with `self_collision`) the robot's
//! links against each other (its allowed-collision list applies). Contacts a step needs are
//! allowed by the request's `allowed` entries at their knots only.
//!
//! Between two knots the motion is checked at interpolated configurations
//! `q(s) = (1 − s) q_{k−1} + s q_k`, as many as keep every shape's motion between two checks under
//! `max_step_m` (bounded by its origin's displacement plus its bounding radius times the rotation
//! angle), so a fast motion cannot jump through a thin wall; such a check's gradient is split
//! between the two knots by `1 − s` and `s`.
//!
//! Unlike the other modules this term is not measured at one frame site (the [`super::Linearize`]
//! trait's [`crate::geom::FrameEval`]): a pair needs two frames' Jacobians at the witness points,
//! and a between-knot check two knots' columns. It produces the same pieces
//! ([`crate::layout::Piece::Ineq`]) and report entries (`collision`, per pair and knot).

use apprentice_contract::collision::{AllowedContact, CollisionRequest, CollisionShape};
use apprentice_contract::{PlanRequest, ResidualEntry};
use apprentice_robot::collision::parry::shape::SharedShape;
use apprentice_robot::collision::{proximity, Primitive, Proximity};
use apprentice_robot::nalgebra::{Matrix6xX, UnitQuaternion};
use apprentice_robot::{FrameId, KinematicState, Pose, Robot};

use crate::layout::{Layout, Piece};
use crate::{PlanError, REPORT_TOLERANCE};

/// Most checks between two knots.
const MAX_SUBSTEPS: usize = 64;

/// A scene object: fixed in the world or held by a link.
pub(crate) struct Object {
    pub name: String,
    shape: SharedShape,
    /// Primitive-to-parry fix composed with the request's pose (world, or in `holder`'s frame).
    pose: Pose,
    radius: f64,
    pub holder: Option<FrameId>,
}

/// One side of a pair.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Body {
    Link(FrameId),
    Object(usize),
}

/// The collision term of one request.
pub(crate) struct CollisionTerm {
    margin: f64,
    check: f64,
    max_step: f64,
    objects: Vec<Object>,
    /// Pairs to check, with the allowed entries (indices into `allowed`) that may lift them.
    pairs: Vec<(Body, Body, Vec<usize>)>,
    allowed: Vec<AllowedContact>,
    links: Vec<FrameId>,
}

fn invalid(field: String, reason: impl Into<String>) -> PlanError {
    PlanError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn primitive(s: &CollisionShape) -> Primitive {
    match *s {
        CollisionShape::Box { size } => Primitive::Box { size },
        CollisionShape::Cylinder { radius, length } => Primitive::Cylinder { radius, length },
        CollisionShape::Capsule { radius, length } => Primitive::Capsule { radius, length },
        CollisionShape::Sphere { radius } => Primitive::Sphere { radius },
    }
}

fn shape_ok(s: &CollisionShape) -> bool {
    let pos = |x: f64| x.is_finite() && x > 0.0;
    match *s {
        CollisionShape::Box { size } => size.iter().all(|&x| pos(x)),
        CollisionShape::Cylinder { radius, length } => pos(radius) && pos(length),
        CollisionShape::Capsule { radius, length } => {
            pos(radius) && length.is_finite() && length >= 0.0
        }
        CollisionShape::Sphere { radius } => pos(radius),
    }
}

fn to_pose(p: &apprentice_contract::Pose) -> Pose {
    let iso = p.iso();
    Pose {
        rotation: iso.rotation.to_rotation_matrix().into_inner(),
        translation: iso.translation.vector,
    }
}

impl CollisionTerm {
    /// The term of `req` (None without `collision`), every field checked.
    pub fn new(robot: &Robot, req: &PlanRequest) -> Result<Option<CollisionTerm>, PlanError> {
        let Some(c) = &req.collision else {
            return Ok(None);
        };
        let m = &robot.model;
        let cm = &robot.collision;
        check_request(c)?;
        let mut objects = Vec::new();
        for (i, o) in c.objects.iter().enumerate() {
            let field = |f: &str| format!("collision.objects[{i}].{f}");
            if o.name.is_empty() {
                return Err(invalid(field("name"), "must not be empty"));
            }
            if c.objects[..i].iter().any(|p| p.name == o.name) || m.frame_id(&o.name).is_some() {
                return Err(invalid(
                    field("name"),
                    format!(
                        "`{}` is used twice (objects and robot links need distinct names)",
                        o.name
                    ),
                ));
            }
            if !shape_ok(&o.shape) {
                return Err(invalid(field("shape"), "sizes must be finite and positive"));
            }
            let pose = to_pose(&o.pose);
            if pose
                .translation
                .iter()
                .chain(pose.rotation.iter())
                .any(|x| !x.is_finite())
            {
                return Err(PlanError::NonFinite {
                    field: field("pose"),
                });
            }
            let holder = match &o.attached_to {
                Some(l) => Some(
                    m.frame_id(l)
                        .ok_or_else(|| PlanError::UnknownFrame { frame: l.clone() })?,
                ),
                None => None,
            };
            let prim = primitive(&o.shape);
            let (shape, fix) = prim.parry_shape();
            objects.push(Object {
                name: o.name.clone(),
                shape,
                pose: pose.compose(&fix),
                radius: prim.bounding_radius(),
                holder,
            });
        }
        let link_name = |f: FrameId| m.frame(f).map(|x| x.name.as_str()).unwrap_or("");
        for (i, a) in c.allowed.iter().enumerate() {
            for (side, pat) in [("a", &a.a), ("b", &a.b)] {
                let known = |name: &str| match pat.strip_suffix('*') {
                    Some(p) => name.starts_with(p),
                    None => name == pat.as_str(),
                };
                let any = objects.iter().any(|o| known(&o.name))
                    || m.frames().iter().any(|f| known(&f.name));
                if !any {
                    return Err(invalid(
                        format!("collision.allowed[{i}].{side}"),
                        format!("`{pat}` names no robot link and no object"),
                    ));
                }
            }
            if let Some(&k) = a.knots.iter().find(|&&k| k == 0 || k >= req.num_knots) {
                return Err(invalid(
                    format!("collision.allowed[{i}].knots"),
                    format!("knot {k} is not in 1..{}", req.num_knots),
                ));
            }
        }
        let links = cm.links().to_vec();
        let mut pairs = Vec::new();
        let world: Vec<usize> = (0..objects.len())
            .filter(|&i| objects[i].holder.is_none())
            .collect();
        let held: Vec<usize> = (0..objects.len())
            .filter(|&i| objects[i].holder.is_some())
            .collect();
        for &l in &links {
            for &o in &world {
                pairs.push((Body::Link(l), Body::Object(o)));
            }
        }
        for &h in &held {
            for &o in &world {
                pairs.push((Body::Object(h), Body::Object(o)));
            }
            for &l in &links {
                if Some(l) != objects[h].holder {
                    pairs.push((Body::Object(h), Body::Link(l)));
                }
            }
        }
        if c.self_collision {
            for (a, b) in cm.checked_pairs() {
                pairs.push((Body::Link(a), Body::Link(b)));
            }
        }
        let name_of = |b: Body| match b {
            Body::Link(f) => link_name(f).to_string(),
            Body::Object(i) => objects[i].name.clone(),
        };
        let pairs = pairs
            .into_iter()
            .map(|(a, b)| {
                let (na, nb) = (name_of(a), name_of(b));
                let lifts = c
                    .allowed
                    .iter()
                    .enumerate()
                    .filter(|(_, e)| e.matches(&na, &nb))
                    .map(|(i, _)| i)
                    .collect();
                (a, b, lifts)
            })
            .collect();
        Ok(Some(CollisionTerm {
            margin: c.margin_m,
            check: c.check_distance_m,
            max_step: c.max_step_m,
            objects,
            pairs,
            allowed: c.allowed.clone(),
            links,
        }))
    }

    fn name(&self, robot: &Robot, b: Body) -> String {
        match b {
            Body::Link(f) => robot
                .model
                .frame(f)
                .map(|x| x.name.clone())
                .unwrap_or_default(),
            Body::Object(i) => self.objects[i].name.clone(),
        }
    }

    /// The pose of an object at the state (base frame).
    fn object_pose(&self, st: &KinematicState, i: usize) -> Option<Pose> {
        let o = &self.objects[i];
        Some(match o.holder {
            Some(f) => st.pose(f).ok()?.compose(&o.pose),
            None => o.pose,
        })
    }

    /// The signed distance of a pair at the state, when below `max`.
    fn pair(
        &self,
        robot: &Robot,
        st: &KinematicState,
        a: Body,
        b: Body,
        max: f64,
    ) -> Option<Proximity> {
        let cm = &robot.collision;
        match (a, b) {
            (Body::Link(x), Body::Link(y)) => cm.link_proximity(st, x, y, max),
            (Body::Link(x), Body::Object(o)) => {
                let ob = &self.objects[o];
                cm.link_shape_proximity(st, x, &ob.shape, &self.object_pose(st, o)?, ob.radius, max)
            }
            (Body::Object(o), Body::Link(x)) => {
                let ob = &self.objects[o];
                let p = cm.link_shape_proximity(
                    st,
                    x,
                    &ob.shape,
                    &self.object_pose(st, o)?,
                    ob.radius,
                    max,
                )?;
                Some(Proximity {
                    distance: p.distance,
                    point_a: p.point_b,
                    point_b: p.point_a,
                    normal: -p.normal,
                })
            }
            (Body::Object(i), Body::Object(j)) => {
                let (pi, pj) = (self.object_pose(st, i)?, self.object_pose(st, j)?);
                let (oi, oj) = (&self.objects[i], &self.objects[j]);
                if (pi.translation - pj.translation).norm() > oi.radius + oj.radius + max {
                    return None;
                }
                proximity(&oi.shape, &pi, &oj.shape, &pj, max)
            }
        }
    }

    /// The frame that moves a body (None: fixed in the world).
    fn mover(&self, b: Body) -> Option<FrameId> {
        match b {
            Body::Link(f) => Some(f),
            Body::Object(i) => self.objects[i].holder,
        }
    }

    /// `∇d` over the coordinates at the state: `nᵀ (J_b(p_b) − J_a(p_a))`.
    fn gradient(
        &self,
        robot: &Robot,
        st: &KinematicState,
        a: Body,
        b: Body,
        p: &Proximity,
        jac: &mut Matrix6xX<f64>,
    ) -> Result<Vec<f64>, PlanError> {
        let m = &robot.model;
        let mut g = vec![0.0; m.dof_count()];
        for (body, point, sign) in [(a, &p.point_a, -1.0), (b, &p.point_b, 1.0)] {
            let Some(f) = self.mover(body) else { continue };
            let fp = st.pose(f)?;
            let local = fp.rotation.transpose() * (point - fp.translation);
            m.point_jacobian(st, f, &local, jac)?;
            for (j, gj) in g.iter_mut().enumerate() {
                let col = jac.column(j);
                *gj += sign * (p.normal.x * col[0] + p.normal.y * col[1] + p.normal.z * col[2]);
            }
        }
        Ok(g)
    }

    /// How many checks the motion from `qa` to `qb` needs (1: the knot alone).
    fn substeps(&self, robot: &Robot, sa: &KinematicState, sb: &KinematicState) -> usize {
        if self.max_step <= 0.0 {
            return 1;
        }
        let cm = &robot.collision;
        let mut sweep: f64 = 0.0;
        let mut moved = |f: FrameId, r: f64| {
            if let (Ok(pa), Ok(pb)) = (sa.pose(f), sb.pose(f)) {
                let rot = UnitQuaternion::from_matrix(&(pa.rotation.transpose() * pb.rotation));
                sweep = sweep.max((pb.translation - pa.translation).norm() + r * rot.angle());
            }
        };
        for &l in &self.links {
            let r = cm
                .shapes_of(l)
                .iter()
                .map(|&i| {
                    let s = &cm.shapes()[i];
                    s.origin.translation.norm() + s.primitive.bounding_radius()
                })
                .fold(0.0, f64::max);
            moved(l, r);
        }
        for o in &self.objects {
            if let Some(h) = o.holder {
                moved(h, o.pose.translation.norm() + o.radius);
            }
        }
        ((sweep / self.max_step).ceil() as usize).clamp(1, MAX_SUBSTEPS)
    }

    /// Appends the pieces at every knot and between knots, and (with `report`) one `collision`
    /// entry per pair and knot within the check distance: at the knot, or at the closest
    /// between-knot check of the motion into it when that is closer.
    pub fn evaluate(
        &self,
        robot: &Robot,
        layout: &Layout,
        traj: &[Vec<f64>],
        st: &mut KinematicState,
        pieces: &mut Vec<Piece>,
        report: Option<&mut Vec<ResidualEntry>>,
    ) -> Result<(), PlanError> {
        let m = &robot.model;
        let n = m.dof_count();
        let mut jac = Matrix6xX::zeros(n);
        let mut prev = m.new_state();
        let mut entries = Vec::new();
        let max = self.margin + self.check;
        m.forward_kinematics(&traj[0], &mut prev)?;
        let mut q = vec![0.0; n];
        for kk in 1..traj.len() {
            m.forward_kinematics(&traj[kk], st)?;
            let steps = self.substeps(robot, &prev, st);
            // Closest check of each pair on the motion into this knot: (distance, s).
            let mut closest: Vec<Option<(f64, f64)>> = vec![None; self.pairs.len()];
            for i in 1..=steps {
                let s = i as f64 / steps as f64;
                if i < steps {
                    for (j, x) in q.iter_mut().enumerate() {
                        *x = (1.0 - s) * traj[kk - 1][j] + s * traj[kk][j];
                    }
                    m.forward_kinematics(&q, &mut prev)?;
                }
                let at = if i < steps { &prev } else { &*st };
                for (pi, (a, b, lifts)) in self.pairs.iter().enumerate() {
                    if lifts.iter().any(|&e| self.allowed[e].at_knot(kk)) {
                        continue;
                    }
                    let Some(p) = self.pair(robot, at, *a, *b, max) else {
                        continue;
                    };
                    let g = self.gradient(robot, at, *a, *b, &p, &mut jac)?;
                    let mut grad = Vec::new();
                    for (knot, w) in [(kk - 1, 1.0 - s), (kk, s)] {
                        if w == 0.0 {
                            continue;
                        }
                        for (j, gj) in g.iter().enumerate() {
                            if *gj != 0.0 {
                                if let Some(v) = layout.var(knot, j) {
                                    grad.push((v, -w * gj));
                                }
                            }
                        }
                    }
                    pieces.push(Piece::Ineq {
                        g: self.margin - p.distance,
                        grad,
                    });
                    let c = &mut closest[pi];
                    if c.is_none_or(|(d, _)| p.distance < d) {
                        *c = Some((p.distance, s));
                    }
                }
            }
            if report.is_some() {
                for (pi, c) in closest.iter().enumerate() {
                    let Some((d, s)) = *c else { continue };
                    let (a, b, _) = &self.pairs[pi];
                    let excess = (self.margin - d).max(0.0);
                    let between = if s < 1.0 {
                        format!(" between knots {} and {kk} (s = {s:.3})", kk - 1)
                    } else {
                        String::new()
                    };
                    entries.push(ResidualEntry {
                        constraint: "collision".into(),
                        effector: String::new(),
                        frame: self.name(robot, *a),
                        target_frame: self.name(robot, *b),
                        knot: kk,
                        position_m: excess,
                        rotation_rad: 0.0,
                        detail: format!("distance {d:.4} m, margin {:.4} m{between}", self.margin),
                        satisfied: excess <= REPORT_TOLERANCE,
                    });
                }
            }
            m.forward_kinematics(&traj[kk], &mut prev)?;
        }
        if let Some(r) = report {
            r.extend(entries);
        }
        Ok(())
    }
}

fn check_request(c: &CollisionRequest) -> Result<(), PlanError> {
    for (field, v) in [
        ("collision.margin_m", c.margin_m),
        ("collision.check_distance_m", c.check_distance_m),
        ("collision.max_step_m", c.max_step_m),
    ] {
        if !v.is_finite() {
            return Err(PlanError::NonFinite {
                field: field.into(),
            });
        }
        if v < 0.0 {
            return Err(invalid(field.into(), format!("{v} is negative")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::fixtures;
    use apprentice_contract::collision::CollisionObject;
    use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};

    /// The TrajOpt gradient `nᵀ (J_b − J_a)` is the derivative of the signed distance: central
    /// differences over every coordinate, apart and in penetration, link-object and link-link.
    #[test]
    fn distance_gradient_matches_finite_differences() {
        let r = Robot::load("iiwa14").unwrap();
        let m = &r.model;
        let q = vec![0.3, 0.6, -0.2, -1.4, 0.4, 0.9, 0.1];
        let mut st = m.new_state();
        m.forward_kinematics(&q, &mut st).unwrap();
        let l4 = m.frame_id("iiwa_link_4").unwrap();
        let l4p = st.translation(l4).unwrap();
        let l0 = m.frame_id("iiwa_link_0").unwrap();
        let l7 = m.frame_id("iiwa_link_7").unwrap();
        for offset in [0.15, 0.05] {
            let mut req = fixtures::request();
            req.collision = Some(CollisionRequest {
                objects: vec![CollisionObject {
                    name: "box".into(),
                    shape: CollisionShape::Box {
                        size: [0.1, 0.2, 0.3],
                    },
                    pose: apprentice_contract::Pose::from_parts(
                        l4p + Vector3::new(offset, 0.02, 0.01),
                        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
                    ),
                    attached_to: None,
                }],
                ..Default::default()
            });
            let term = CollisionTerm::new(&r, &req).unwrap().unwrap();
            for (a, b) in [
                (Body::Link(l4), Body::Object(0)),
                (Body::Link(l0), Body::Link(l7)),
            ] {
                let d = |qq: &[f64]| {
                    let mut s2 = m.new_state();
                    m.forward_kinematics(qq, &mut s2).unwrap();
                    term.pair(&r, &s2, a, b, 5.0).unwrap().distance
                };
                let p = term.pair(&r, &st, a, b, 5.0).unwrap();
                let mut jac = Matrix6xX::zeros(7);
                let g = term.gradient(&r, &st, a, b, &p, &mut jac).unwrap();
                let h = 1e-6;
                for j in 0..7 {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[j] += h;
                    qm[j] -= h;
                    let fd = (d(&qp) - d(&qm)) / (2.0 * h);
                    assert!(
                        (fd - g[j]).abs() < 1e-4,
                        "{a:?} {b:?} d={} j={j}: fd {fd} vs {}",
                        p.distance,
                        g[j]
                    );
                }
            }
        }
    }
}
