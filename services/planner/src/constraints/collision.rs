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
//! Between two knots the motion `q(s) = (1 − s) q_{k−1} + s q_k` is checked per pair, with a
//! broad phase first (conservative advancement, Schwarzer, Saha and Latombe, 2005): every body's
//! points move by at most `s Σ_j |Δq_j| L_j` along the segment ([`apprentice_robot::Model::lever_arms`], a bound
//! valid in every configuration), so a pair whose lower bound (bounding spheres, or a sphere's
//! distance to a world object) at both knots stays beyond the margin plus the check distance
//! over the whole segment is not queried at all. The other pairs are checked at as many
//! interpolated configurations as keep their own motion between two checks under `max_step_m`
//! (a power of two, at most 64, shared grid), skipping each check whose lower bound from the
//! last one is still out of range; a check's gradient is split between the two knots by `1 − s`
//! and `s`. Of a pair's checks on a segment the subproblem gets the one at the knot and each
//! closer local minimum between knots (TrajOpt's one constraint per pair and step, not one per
//! check), so a fast motion still cannot jump through a thin wall.
//!
//! A pair that starts (at knot 0, which the plan cannot move) closer than the margin keeps the
//! distance it starts at instead ("do not get worse"): an arm the step holds still beside a wall
//! would otherwise make every plan infeasible.
//!
//! Unlike the other modules this term is not measured at one frame site (the [`super::Linearize`]
//! trait's [`crate::geom::FrameEval`]): a pair needs two frames' Jacobians at the witness points,
//! and a between-knot check two knots' columns. It produces the same pieces
//! ([`crate::layout::Piece::Ineq`]) and report entries (`collision`, per pair and knot).

use apprentice_contract::collision::{AllowedContact, CollisionRequest, CollisionShape};
use apprentice_contract::{PlanRequest, ResidualEntry};
use apprentice_robot::collision::parry::glamx::{DPose3, DVec3};
use apprentice_robot::collision::parry::shape::SharedShape;
use apprentice_robot::collision::{proximity, to_parry, Primitive, Proximity};
use apprentice_robot::nalgebra::{Matrix6xX, Vector3};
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
    /// `pose` as parry's, for the broad phase of a world object.
    parry_pose: DPose3,
    radius: f64,
    pub holder: Option<FrameId>,
}

/// What the broad phase knows of one body (a link with geometry or an object).
struct Bounds {
    /// The frame that moves it (None: fixed in the world).
    frame: Option<FrameId>,
    /// Lever arms of its points ([`apprentice_robot::Model::lever_arms`]).
    levers: Vec<(usize, f64)>,
    /// Bounding spheres (centre in the frame's coordinates, or the world's; radius).
    spheres: Vec<(Vector3<f64>, f64)>,
}

/// A checked pair.
struct Pair {
    a: Body,
    b: Body,
    /// Indices into [`CollisionTerm::bounds`].
    ba: usize,
    bb: usize,
    /// The allowed entries (indices into `allowed`) that may lift it.
    lifts: Vec<usize>,
    /// The distance it keeps: the margin, or its distance at the start when that is smaller.
    floor: f64,
}

/// One check of a pair on a segment.
struct Check {
    /// Grid index (the knot is the grid's size).
    i: usize,
    s: f64,
    p: Proximity,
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
    pairs: Vec<Pair>,
    allowed: Vec<AllowedContact>,
    /// Per link of the robot's collision model (in its order), then per object.
    bounds: Vec<Bounds>,
}

fn invalid(field: String, reason: impl Into<String>) -> PlanError {
    PlanError::Invalid {
        field,
        reason: reason.into(),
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
            let prim = Primitive::from(&o.shape);
            let (shape, fix) = prim.parry_shape();
            let pose = pose.compose(&fix);
            objects.push(Object {
                name: o.name.clone(),
                shape,
                parry_pose: to_parry(&pose),
                pose,
                radius: prim.bounding_radius(),
                holder,
            });
        }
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
        let mut bounds: Vec<Bounds> = links
            .iter()
            .map(|&l| {
                let spheres: Vec<(Vector3<f64>, f64)> = cm
                    .shapes_of(l)
                    .iter()
                    .map(|&i| {
                        let s = &cm.shapes()[i];
                        (s.origin.translation, s.primitive.bounding_radius())
                    })
                    .collect();
                let reach = spheres
                    .iter()
                    .map(|(c, r)| c.norm() + r)
                    .fold(0.0, f64::max);
                Bounds {
                    frame: Some(l),
                    levers: m.lever_arms(l, reach),
                    spheres,
                }
            })
            .collect();
        for o in &objects {
            let centre = o.pose.translation;
            bounds.push(Bounds {
                frame: o.holder,
                levers: o
                    .holder
                    .map(|h| m.lever_arms(h, centre.norm() + o.radius))
                    .unwrap_or_default(),
                spheres: vec![(centre, o.radius)],
            });
        }
        let bound_of = |b: Body| match b {
            Body::Link(f) => links.iter().position(|&l| l == f).unwrap_or(0),
            Body::Object(i) => links.len() + i,
        };
        let mut term = CollisionTerm {
            margin: c.margin_m,
            check: c.check_distance_m,
            max_step: c.max_step_m,
            objects,
            pairs: Vec::new(),
            allowed: c.allowed.clone(),
            bounds,
        };
        let mut start = m.new_state();
        m.forward_kinematics(&req.start, &mut start)?;
        for (a, b) in pairs {
            let (na, nb) = (term.name(robot, a), term.name(robot, b));
            let lifts = c
                .allowed
                .iter()
                .enumerate()
                .filter(|(_, e)| e.matches(&na, &nb))
                .map(|(i, _)| i)
                .collect();
            let floor = term
                .pair(robot, &start, a, b, term.margin)
                .map_or(term.margin, |p| p.distance.min(term.margin));
            term.pairs.push(Pair {
                a,
                b,
                ba: bound_of(a),
                bb: bound_of(b),
                lifts,
                floor,
            });
        }
        Ok(Some(term))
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

    /// A lower bound of the pair's distance at the state: a world object's distance to each
    /// bounding sphere of the other body, or the gap between the two bodies' bounding spheres.
    fn lower_bound(&self, st: &KinematicState, pair: &Pair) -> f64 {
        let centre = |b: &Bounds, c: &Vector3<f64>| match b.frame {
            Some(f) => st.pose(f).map_or(*c, |p| p.translation + p.rotation * c),
            None => *c,
        };
        let (ba, bb) = (&self.bounds[pair.ba], &self.bounds[pair.bb]);
        let world = |b: Body| match b {
            Body::Object(i) if self.objects[i].holder.is_none() => Some(&self.objects[i]),
            _ => None,
        };
        let (obj, other) = match (world(pair.a), world(pair.b)) {
            (Some(o), _) => (Some(o), bb),
            (_, Some(o)) => (Some(o), ba),
            _ => (None, bb),
        };
        if let Some(o) = obj {
            return other
                .spheres
                .iter()
                .map(|(c, r)| {
                    let w = centre(other, c);
                    o.shape
                        .distance_to_point(&o.parry_pose, DVec3::new(w.x, w.y, w.z), true)
                        - r
                })
                .fold(f64::INFINITY, f64::min);
        }
        let mut best = f64::INFINITY;
        for (ca, ra) in &ba.spheres {
            let wa = centre(ba, ca);
            for (cb, rb) in &bb.spheres {
                best = best.min((wa - centre(bb, cb)).norm() - ra - rb);
            }
        }
        best
    }

    /// Appends the pieces at every knot and between knots, and (with `report`) one `collision`
    /// entry per pair and knot within the check distance: at the knot, or at the closest
    /// between-knot check of the motion into it when that is closer.
    pub fn evaluate(
        &self,
        robot: &Robot,
        layout: &Layout,
        traj: &[Vec<f64>],
        pieces: &mut Vec<Piece>,
        report: Option<&mut Vec<ResidualEntry>>,
    ) -> Result<(), PlanError> {
        let m = &robot.model;
        let n = m.dof_count();
        let mut jac = Matrix6xX::zeros(n);
        let mut entries = Vec::new();
        let range = self.margin + self.check;
        let mut knots = Vec::with_capacity(traj.len());
        for q in traj {
            let mut st = m.new_state();
            m.forward_kinematics(q, &mut st)?;
            knots.push(st);
        }
        let mut q = vec![0.0; n];
        let mut active = Vec::new();
        let mut checks = Vec::new();
        for kk in 1..traj.len() {
            let (sa, sb) = (&knots[kk - 1], &knots[kk]);
            let motion: Vec<f64> = self
                .bounds
                .iter()
                .map(|b| {
                    b.levers
                        .iter()
                        .map(|&(d, l)| (traj[kk][d] - traj[kk - 1][d]).abs() * l)
                        .sum()
                })
                .collect();
            // Broad phase: the pairs that can come within range on this segment, with their
            // lower bounds at both knots, motion bound and number of checks.
            active.clear();
            let mut grid = 1;
            for (pi, pair) in self.pairs.iter().enumerate() {
                if pair.lifts.iter().any(|&e| self.allowed[e].at_knot(kk)) {
                    continue;
                }
                let mm = motion[pair.ba] + motion[pair.bb];
                let g1 = self.lower_bound(sb, pair);
                let (g0, checks_needed) = if self.max_step > 0.0 {
                    let g0 = self.lower_bound(sa, pair);
                    let need = (mm / self.max_step).ceil();
                    let need = if need.is_finite() {
                        (need as usize).clamp(1, MAX_SUBSTEPS)
                    } else {
                        MAX_SUBSTEPS
                    };
                    (g0, need.next_power_of_two())
                } else {
                    (f64::NEG_INFINITY, 1)
                };
                if segment_lower_bound(g0, g1, mm) > range {
                    continue;
                }
                grid = grid.max(checks_needed);
                active.push((pi, g0, g1, mm, checks_needed));
            }
            let mut mids: Vec<Option<KinematicState>> = (0..grid).map(|_| None).collect();
            for &(pi, g0, g1, mm, count) in &active {
                let pair = &self.pairs[pi];
                let stride = grid / count;
                checks.clear();
                let (mut last_s, mut last_d) = (0.0, g0);
                for i in (stride..=grid).step_by(stride) {
                    let s = i as f64 / grid as f64;
                    let lb = if mm.is_finite() {
                        (g1 - mm * (1.0 - s))
                            .max(g0 - mm * s)
                            .max(last_d - mm * (s - last_s))
                    } else {
                        f64::NEG_INFINITY
                    };
                    if lb > range {
                        continue;
                    }
                    let st = if i == grid {
                        sb
                    } else {
                        let slot = &mut mids[i];
                        if slot.is_none() {
                            for (j, x) in q.iter_mut().enumerate() {
                                *x = (1.0 - s) * traj[kk - 1][j] + s * traj[kk][j];
                            }
                            let mut st = m.new_state();
                            m.forward_kinematics(&q, &mut st)?;
                            *slot = Some(st);
                        }
                        slot.as_ref().unwrap_or(sb)
                    };
                    last_s = s;
                    match self.pair(robot, st, pair.a, pair.b, range) {
                        Some(p) => {
                            last_d = p.distance;
                            checks.push(Check { i, s, p });
                        }
                        None => last_d = range,
                    }
                }
                // The knot's check and each closer local minimum between knots.
                let d_at = |j: usize, i: usize| -> f64 {
                    checks
                        .get(j)
                        .filter(|c: &&Check| c.i == i)
                        .map_or(f64::INFINITY, |c| c.p.distance)
                };
                for (j, c) in checks.iter().enumerate() {
                    let keep = c.i == grid || {
                        let before = if j > 0 && c.i >= stride {
                            d_at(j - 1, c.i - stride)
                        } else {
                            f64::INFINITY
                        };
                        let after = d_at(j + 1, c.i + stride);
                        c.p.distance <= before && c.p.distance < after
                    };
                    if !keep {
                        continue;
                    }
                    let st = if c.i == grid {
                        sb
                    } else {
                        mids[c.i].as_ref().unwrap_or(sb)
                    };
                    let g = self.gradient(robot, st, pair.a, pair.b, &c.p, &mut jac)?;
                    let mut grad = Vec::new();
                    for (knot, w) in [(kk - 1, 1.0 - c.s), (kk, c.s)] {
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
                        g: pair.floor - c.p.distance,
                        grad,
                    });
                }
                if report.is_none() {
                    continue;
                }
                let Some(c) = checks
                    .iter()
                    .min_by(|x, y| x.p.distance.total_cmp(&y.p.distance))
                else {
                    continue;
                };
                let (d, s) = (c.p.distance, c.s);
                let excess = (pair.floor - d).max(0.0);
                let between = if s < 1.0 {
                    format!(" between knots {} and {kk} (s = {s:.3})", kk - 1)
                } else {
                    String::new()
                };
                let floor = if pair.floor < self.margin {
                    format!(" (starts at {:.4} m: kept no closer)", pair.floor)
                } else {
                    String::new()
                };
                entries.push(ResidualEntry {
                    constraint: "collision".into(),
                    effector: String::new(),
                    frame: self.name(robot, pair.a),
                    target_frame: self.name(robot, pair.b),
                    knot: kk,
                    position_m: excess,
                    rotation_rad: 0.0,
                    detail: format!(
                        "distance {d:.4} m, margin {:.4} m{floor}{between}",
                        self.margin
                    ),
                    satisfied: excess <= REPORT_TOLERANCE,
                });
            }
        }
        if let Some(r) = report {
            entries.sort_by_key(|e| e.knot);
            r.extend(entries);
        }
        Ok(())
    }
}

/// The smallest value over `s` in [0, 1] of the best lower bound a pair can have at `s` from
/// its bounds `g0` at `s = 0` and `g1` at `s = 1`, its points closing in at most `mm` per unit
/// of `s`: `min_s max(g0 − mm s, g1 − mm (1 − s))`.
fn segment_lower_bound(g0: f64, g1: f64, mm: f64) -> f64 {
    if !mm.is_finite() {
        return f64::NEG_INFINITY;
    }
    if g0 == f64::NEG_INFINITY {
        return g1;
    }
    let at = |s: f64| (g0 - mm * s).max(g1 - mm * (1.0 - s));
    if mm <= 0.0 {
        return g0.min(g1);
    }
    at(((g0 - g1 + mm) / (2.0 * mm)).clamp(0.0, 1.0))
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
