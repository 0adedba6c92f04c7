//! Request validation: every check a plan request must pass before anything is built from it,
//! each failing with its named [`PlanError`], and the request's names resolved against the robot
//! (frames, goal frames, fixed coordinates, support contacts). What comes out ([`Checked`]) is
//! what the variable layout, the cost and the constraint terms are built from; they check nothing
//! themselves.
//!
//! The checks run in the request's order (robot, start, nominal, knots, duration, weights,
//! options, fixed coordinates, then each effector, each knot constraint and the balance), so the
//! first malformed field is the one reported.

use apprentice_contract::constraints::{
    AxisLock, Constraint, FrameRef, GoalFrame, PoseTarget, Tsr,
};
use apprentice_contract::request::{
    CircleConstraint, EffectorRequest, KnotConstraint, LineRequest,
};
use apprentice_contract::{Balance, Pose};
use apprentice_contract::{PlanRequest, SolverOptions, Weights};
use apprentice_robot::nalgebra::{Isometry3, Unit, Vector3};
use apprentice_robot::{FrameId, Robot, SupportContact};

use crate::constraints::balance::SupportPolygon;
use crate::constraints::limits;
use crate::eval::Goal;
use crate::PlanError;

/// Knots a request may ask for (the start included).
const KNOTS: std::ops::RangeInclusive<usize> = 2..=200;

/// A valid request's resolved parts.
pub(crate) struct Checked<'r> {
    /// The posture of the eq. 1 nominal term (the start unless given).
    pub nominal: Vec<f64>,
    /// Knot spacing (s): `duration_s / (K − 1)`, 1 without a duration.
    pub dt: f64,
    /// Whether joint velocity limits bind between knots (a duration was given).
    pub velocity_bounded: bool,
    /// Coordinates held at their start value, sorted, no duplicates.
    pub fixed: Vec<usize>,
    /// One per `req.effectors`, in order.
    pub effectors: Vec<Target>,
    /// One per `req.knot_constraints`, in order.
    pub knot_constraints: Vec<KnotTarget>,
    /// One per `req.circles`, in order: the frame and the knots (world frame, no goal).
    pub circles: Vec<(FrameId, Vec<usize>)>,
    pub balance: Option<Support<'r>>,
}

/// An effector's frame and its resolved goal frame.
pub(crate) struct Target {
    pub frame: FrameId,
    pub goal: Goal,
}

/// A knot constraint's frame, goal frame and knots (every optimised knot when the request names
/// none).
pub(crate) struct KnotTarget {
    pub frame: FrameId,
    pub goal: Goal,
    pub knots: Vec<usize>,
}

/// The balance request resolved at the start configuration.
pub(crate) struct Support<'r> {
    pub contacts: Vec<&'r SupportContact>,
    /// Each contact's frame pose at the start (world), as `contacts`.
    pub start_poses: Vec<Isometry3<f64>>,
    /// The convex hull of the soles at the start, shrunk by the margin.
    pub polygon: SupportPolygon,
}

/// Checks `req` against `robot` and resolves its names.
pub(crate) fn check<'r>(robot: &'r Robot, req: &PlanRequest) -> Result<Checked<'r>, PlanError> {
    let m = &robot.model;
    let n = m.dof_count();
    if !req.robot.is_empty() && req.robot != robot.name {
        return Err(PlanError::WrongRobot {
            requested: req.robot.clone(),
            served: robot.name.clone(),
        });
    }
    if req.start.len() != n {
        return Err(PlanError::StartLength {
            robot: robot.name.clone(),
            expected: n,
            got: req.start.len(),
        });
    }
    finite(&req.start, "start")?;
    let (lo, hi) = (m.lower_limits(), m.upper_limits());
    for i in 0..n {
        if limits::excess(req.start[i], lo[i], hi[i]) > 1e-9 {
            return Err(PlanError::StartOutsideLimits {
                name: m.dofs()[i].name.clone(),
                value: req.start[i],
                lo: lo[i],
                hi: hi[i],
            });
        }
    }
    let nominal = match &req.nominal {
        Some(v) if v.len() != n => {
            return Err(PlanError::NominalLength {
                expected: n,
                got: v.len(),
            })
        }
        Some(v) => {
            finite(v, "nominal")?;
            v.clone()
        }
        None => req.start.clone(),
    };
    let k = req.num_knots;
    if !KNOTS.contains(&k) {
        return Err(PlanError::Invalid {
            field: "num_knots".into(),
            reason: format!("{k} is not in 2..=200"),
        });
    }
    let (dt, velocity_bounded) = match req.duration_s {
        Some(d) if d.is_finite() && d > 0.0 => (d / (k - 1) as f64, true),
        Some(d) => {
            return Err(PlanError::Invalid {
                field: "duration_s".into(),
                reason: format!("{d} is not a positive duration"),
            })
        }
        None => (1.0, false),
    };
    weights(&req.weights)?;
    options(&req.options)?;
    let fixed = fixed_coordinates(robot, &req.fixed_joints, &req.fixed_groups)?;
    let effectors = req
        .effectors
        .iter()
        .map(|e| effector(robot, e))
        .collect::<Result<_, _>>()?;
    let knot_constraints = req
        .knot_constraints
        .iter()
        .enumerate()
        .map(|(i, kc)| knot_constraint(robot, i, kc, k))
        .collect::<Result<_, _>>()?;
    let circles = req
        .circles
        .iter()
        .enumerate()
        .map(|(i, c)| circle(robot, i, c, k))
        .collect::<Result<_, _>>()?;
    let balance = match &req.balance {
        Some(b) => Some(support(robot, b, &req.start)?),
        None => None,
    };
    Ok(Checked {
        nominal,
        dt,
        velocity_bounded,
        fixed,
        effectors,
        knot_constraints,
        circles,
        balance,
    })
}

fn weights(w: &Weights) -> Result<(), PlanError> {
    for (f, v) in [
        ("weights.nominal", w.nominal),
        ("weights.velocity", w.velocity),
        ("weights.acceleration", w.acceleration),
        ("weights.goal_position", w.goal_position),
        ("weights.goal_axis", w.goal_axis),
        ("weights.goal_orientation", w.goal_orientation),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(PlanError::Invalid {
                field: f.into(),
                reason: "must be finite and >= 0".into(),
            });
        }
    }
    Ok(())
}

fn options(o: &SolverOptions) -> Result<(), PlanError> {
    if o.time_budget_s > 0.0
        && o.trust_radius > 0.0
        && o.penalty > 0.0
        && o.penalty_factor > 1.0
        && o.feasibility_tol > 0.0
        && o.max_penalty >= o.penalty
        && o.joint_limit_margin.is_finite()
        && (0.0..=0.5).contains(&o.joint_limit_margin)
    {
        Ok(())
    } else {
        Err(PlanError::Invalid {
            field: "options".into(),
            reason:
                "budgets, radius, penalties and tolerance must be positive (penalty_factor > 1), joint_limit_margin in [0, 0.5]"
                    .into(),
        })
    }
}

/// Coordinates held at their start value: named coordinates plus every coordinate of the named
/// joint groups, sorted and without duplicates.
pub(crate) fn fixed_coordinates(
    robot: &Robot,
    joints: &[String],
    groups: &[String],
) -> Result<Vec<usize>, PlanError> {
    let mut out = Vec::new();
    for j in joints {
        out.push(
            robot
                .model
                .dof_index(j)
                .ok_or_else(|| PlanError::UnknownJoint { name: j.clone() })?,
        );
    }
    for g in groups {
        let grp = robot
            .joint_group(g)
            .ok_or_else(|| PlanError::UnknownGroup { name: g.clone() })?;
        out.extend(grp.dofs.iter().copied());
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

fn frame(robot: &Robot, name: &str) -> Result<FrameId, PlanError> {
    robot
        .model
        .frame_id(name)
        .ok_or_else(|| PlanError::UnknownFrame {
            frame: name.to_string(),
        })
}

fn effector(robot: &Robot, e: &EffectorRequest) -> Result<Target, PlanError> {
    let frame = frame(robot, &e.ee_frame)?;
    let goal = goal(&e.goal, &e.role)?;
    pose(
        &e.nominal_world,
        &format!("effector {} nominal_world", e.role),
    )?;
    for (ci, c) in e.constraints.iter().enumerate() {
        constraint(c, &format!("effector {} constraint {ci}", e.role))?;
    }
    if let Some(l) = &e.line {
        line(l, &e.role)?;
    }
    Ok(Target { frame, goal })
}

fn knot_constraint(
    robot: &Robot,
    index: usize,
    kc: &KnotConstraint,
    num_knots: usize,
) -> Result<KnotTarget, PlanError> {
    let frame = frame(robot, &kc.ee_frame)?;
    let goal = goal(&kc.goal, &kc.target_frame)?;
    let knots = knot_list(
        &kc.knots,
        num_knots,
        format!("knot_constraints[{index}].knots"),
    )?;
    for (ci, c) in kc.constraints.iter().enumerate() {
        constraint(c, &format!("knot_constraints[{index}] constraint {ci}"))?;
    }
    Ok(KnotTarget { frame, goal, knots })
}

/// Knot indices of a per-knot constraint: every optimised knot when none are named, else each
/// in `1..num_knots`.
fn knot_list(knots: &[usize], num_knots: usize, field: String) -> Result<Vec<usize>, PlanError> {
    if knots.is_empty() {
        return Ok((1..num_knots).collect());
    }
    if let Some(bad) = knots.iter().find(|x| **x == 0 || **x >= num_knots) {
        return Err(PlanError::Invalid {
            field,
            reason: format!("knot {bad} is not in 1..{num_knots}"),
        });
    }
    Ok(knots.to_vec())
}

fn circle(
    robot: &Robot,
    index: usize,
    c: &CircleConstraint,
    num_knots: usize,
) -> Result<(FrameId, Vec<usize>), PlanError> {
    let field = format!("circles[{index}]");
    let frame = frame(robot, &c.ee_frame)?;
    finite(&c.axis_point, &format!("{field}.axis_point"))?;
    finite(&c.axis, &format!("{field}.axis"))?;
    if Vector3::from(c.axis).norm() < 1e-9 {
        return Err(invalid(&format!("{field}.axis"), "zero vector"));
    }
    if !(c.radius_m.is_finite() && c.radius_m > 0.0) {
        return Err(invalid(
            &format!("{field}.radius_m"),
            &format!("{} is not a positive radius", c.radius_m),
        ));
    }
    finite(&[c.height_m], &format!("{field}.height_m"))?;
    if !nonneg(c.tolerance_m) {
        return Err(invalid(&format!("{field}.tolerance_m"), "must be >= 0"));
    }
    let knots = knot_list(&c.knots, num_knots, format!("{field}.knots"))?;
    Ok((frame, knots))
}

fn support<'r>(robot: &'r Robot, b: &Balance, start: &[f64]) -> Result<Support<'r>, PlanError> {
    if !(b.margin_m.is_finite() && b.margin_m >= 0.0) {
        return Err(PlanError::Invalid {
            field: "balance.margin_m".into(),
            reason: "must be >= 0".into(),
        });
    }
    let contacts: Vec<&SupportContact> = if b.contacts.is_empty() {
        robot.support_contacts.iter().collect()
    } else {
        b.contacts
            .iter()
            .map(|c| {
                robot
                    .support_contacts
                    .iter()
                    .find(|s| &s.name == c)
                    .ok_or_else(|| PlanError::UnknownContact { name: c.clone() })
            })
            .collect::<Result<_, _>>()?
    };
    let m = &robot.model;
    let mut st = m.new_state();
    m.forward_kinematics(start, &mut st)?;
    let points = robot.support_points(contacts.iter().copied(), &st)?;
    let start_poses = contacts
        .iter()
        .map(|c| Ok(st.pose(c.frame)?.to_isometry()))
        .collect::<Result<_, PlanError>>()?;
    let polygon = SupportPolygon::new(&points, b.margin_m).ok_or_else(|| PlanError::NoSupport {
        robot: robot.name.clone(),
    })?;
    Ok(Support {
        contacts,
        start_poses,
        polygon,
    })
}

fn finite(v: &[f64], field: &str) -> Result<(), PlanError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(PlanError::NonFinite {
            field: field.into(),
        })
    }
}

/// Finite position, unit quaternion (as every JSON reader of the contract demands; a request
/// built in process gets the same check).
fn pose(p: &Pose, field: &str) -> Result<(), PlanError> {
    finite(&p.position, field)?;
    p.orientation
        .checked()
        .map(|_| ())
        .map_err(|reason| PlanError::Invalid {
            field: field.into(),
            reason,
        })
}

/// A goal frame the planner can use: the world or a fixed pose (the sequencer resolves object
/// and keyframe references before it asks), and a non-zero free axis.
fn goal(g: &GoalFrame, role: &str) -> Result<Goal, PlanError> {
    let pose = match &g.frame {
        FrameRef::World => Isometry3::identity(),
        FrameRef::Fixed { pose: p } => {
            pose(p, &format!("effector {role} goal pose"))?;
            p.iso()
        }
        other => {
            let kind = match other {
                FrameRef::EntryObject => "entry_object".to_string(),
                FrameRef::Object { name } => format!("object {name}"),
                FrameRef::PreviousKeyframe { role } => format!("previous_keyframe of {role}"),
                _ => "unresolved".to_string(),
            };
            return Err(PlanError::UnresolvedFrame {
                role: role.into(),
                kind,
            });
        }
    };
    let free_axis = match g.free_axis {
        Some(a) => {
            finite(&a, &format!("effector {role} free_axis"))?;
            let v = Vector3::from(a);
            if v.norm() < 1e-9 {
                return Err(PlanError::Invalid {
                    field: format!("effector {role} free_axis"),
                    reason: "zero vector".into(),
                });
            }
            Some(Unit::new_normalize(v))
        }
        None => None,
    };
    Ok(Goal { pose, free_axis })
}

/// `v >= 0` and not NaN.
fn nonneg(v: f64) -> bool {
    v >= 0.0 && v.is_finite()
}

fn invalid(field: &str, reason: &str) -> PlanError {
    PlanError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// A learned constraint's own data (the catalogue's types, each checked by its own function).
fn constraint(c: &Constraint, field: &str) -> Result<(), PlanError> {
    match c {
        Constraint::PoseTarget(p) => pose_target(p, field),
        Constraint::AxisLock(a) => axis_lock(a, field),
        Constraint::Tsr(t) => tsr(t, field),
    }
}

fn pose_target(p: &PoseTarget, field: &str) -> Result<(), PlanError> {
    pose(&p.pose, field)?;
    if !nonneg(p.position_tolerance_m) || p.orientation_tolerance_rad.is_some_and(|t| !nonneg(t)) {
        return Err(invalid(field, "tolerances must be >= 0"));
    }
    Ok(())
}

fn axis_lock(a: &AxisLock, field: &str) -> Result<(), PlanError> {
    finite(&a.effector_axis, field)?;
    finite(&a.frame_axis, field)?;
    if Vector3::from(a.effector_axis).norm() < 1e-9 || Vector3::from(a.frame_axis).norm() < 1e-9 {
        return Err(invalid(field, "axis is a zero vector"));
    }
    if !nonneg(a.tolerance_rad) {
        return Err(invalid(field, "tolerance must be >= 0"));
    }
    Ok(())
}

fn tsr(t: &Tsr, field: &str) -> Result<(), PlanError> {
    pose(&t.origin, field)?;
    pose(&t.ee_offset, field)?;
    for i in t.position_bounds_m.iter().chain(t.rpy_bounds_rad.iter()) {
        if i.lo.is_nan() || i.hi.is_nan() || i.lo > i.hi {
            return Err(invalid(field, "bound with lo > hi"));
        }
    }
    Ok(())
}

fn line(l: &LineRequest, role: &str) -> Result<(), PlanError> {
    pose(&l.start, "line start")?;
    pose(&l.end, "line end")?;
    let lc = &l.constraint;
    if !nonneg(lc.lateral_tolerance_m) || lc.orientation_tolerance_rad.is_some_and(|t| !nonneg(t)) {
        return Err(invalid(
            &format!("effector {role} line"),
            "tolerances must be >= 0",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::fixtures::{self, request};
    use apprentice_contract::constraints::Interval;
    use apprentice_contract::Quat;

    fn iiwa() -> Robot {
        Robot::load("iiwa14").unwrap()
    }

    fn error(r: &Robot, change: impl FnOnce(&mut PlanRequest)) -> PlanError {
        let mut req = request();
        change(&mut req);
        match check(r, &req) {
            Ok(_) => panic!("accepted"),
            Err(e) => e,
        }
    }

    /// `Invalid` or `NonFinite` naming `field`.
    fn names(e: &PlanError, field: &str) -> bool {
        matches!(e, PlanError::Invalid { field: f, .. } | PlanError::NonFinite { field: f } if f == field)
    }

    #[test]
    fn a_valid_request_resolves_its_names() {
        let r = iiwa();
        let c = check(&r, &request()).unwrap();
        // No duration: knots 1 s apart, velocities free.
        assert_eq!((c.dt, c.velocity_bounded), (1.0, false));
        assert_eq!(c.nominal, request().start);
        assert!(c.fixed.is_empty() && c.balance.is_none());
        assert_eq!(
            c.effectors[0].frame,
            r.model.frame_id("iiwa_link_ee").unwrap()
        );
        assert_eq!(c.effectors[0].goal.pose, Isometry3::identity());
        let k = &c.knot_constraints[0];
        assert_eq!(k.frame, r.model.frame_id("iiwa_link_7").unwrap());
        assert_eq!(k.goal.pose.translation.vector, Vector3::new(0.3, 0.0, 0.5));
        // The free axis is normalised.
        assert_eq!(k.goal.free_axis.unwrap().into_inner(), Vector3::z());
        assert_eq!(k.knots, [1, 2]);
        // No knots named: every optimised knot; a duration spreads over the K − 1 intervals.
        let mut req = request();
        req.knot_constraints[0].knots.clear();
        req.duration_s = Some(1.5);
        let c = check(&r, &req).unwrap();
        assert_eq!(c.knot_constraints[0].knots, [1, 2, 3]);
        assert!((c.dt - 0.5).abs() < 1e-15);
        assert!(c.velocity_bounded);
    }

    #[test]
    fn every_malformed_part_is_a_named_error() {
        let r = iiwa();
        let e = error(&r, |q| q.robot = "atlas".into());
        assert!(matches!(e, PlanError::WrongRobot { ref requested, .. } if requested == "atlas"));
        let e = error(&r, |q| {
            q.start.pop();
        });
        assert!(matches!(
            e,
            PlanError::StartLength {
                expected: 7,
                got: 6,
                ..
            }
        ));
        assert!(names(&error(&r, |q| q.start[2] = f64::NAN), "start"));
        let e = error(&r, |q| q.start[3] = 5.0);
        assert!(
            matches!(e, PlanError::StartOutsideLimits { ref name, .. } if name == "iiwa_joint_4")
        );
        let e = error(&r, |q| q.nominal = Some(vec![0.0; 3]));
        assert!(matches!(
            e,
            PlanError::NominalLength {
                expected: 7,
                got: 3
            }
        ));
        assert!(names(
            &error(&r, |q| q.nominal = Some(vec![f64::INFINITY; 7])),
            "nominal"
        ));
        for k in [1, 201] {
            assert!(names(&error(&r, |q| q.num_knots = k), "num_knots"));
        }
        for d in [0.0, -1.0, f64::NAN] {
            assert!(names(&error(&r, |q| q.duration_s = Some(d)), "duration_s"));
        }
        assert!(names(
            &error(&r, |q| q.weights.velocity = -1.0),
            "weights.velocity"
        ));
        assert!(names(
            &error(&r, |q| q.options.penalty_factor = 1.0),
            "options"
        ));
        let e = error(&r, |q| q.fixed_joints = vec!["nope".into()]);
        assert!(matches!(e, PlanError::UnknownJoint { ref name } if name == "nope"));
        let e = error(&r, |q| q.fixed_groups = vec!["nope".into()]);
        assert!(matches!(e, PlanError::UnknownGroup { ref name } if name == "nope"));
        let e = error(&r, |q| q.effectors[0].ee_frame = "no_link".into());
        assert!(matches!(e, PlanError::UnknownFrame { ref frame } if frame == "no_link"));
        let e = error(&r, |q| {
            q.effectors[0].goal.frame = FrameRef::Object { name: "cup".into() }
        });
        assert!(
            matches!(e, PlanError::UnresolvedFrame { ref role, ref kind } if role == "flange" && kind == "object cup")
        );
        assert!(names(
            &error(&r, |q| q.effectors[0].goal.free_axis = Some([0.0; 3])),
            "effector flange free_axis"
        ));
        // A knot constraint's goal is named by its target frame.
        assert!(names(
            &error(&r, |q| q.knot_constraints[0].goal.free_axis =
                Some([0.0; 3])),
            "effector cup free_axis"
        ));
        let unnormalised = Quat {
            w: 2.0,
            ..Quat::IDENTITY
        };
        assert!(names(
            &error(&r, |q| {
                q.effectors[0].goal.frame = FrameRef::Fixed {
                    pose: Pose {
                        position: [0.0; 3],
                        orientation: unnormalised,
                    },
                }
            }),
            "effector flange goal pose"
        ));
        assert!(names(
            &error(&r, |q| q.effectors[0].nominal_world.position[1] = f64::NAN),
            "effector flange nominal_world"
        ));
        // Each learned constraint by its index.
        let e = error(&r, |q| {
            if let Constraint::PoseTarget(p) = &mut q.effectors[0].constraints[0] {
                p.orientation_tolerance_rad = Some(-0.1);
            }
        });
        assert!(names(&e, "effector flange constraint 0"), "{e}");
        let e = error(&r, |q| {
            if let Constraint::AxisLock(a) = &mut q.effectors[0].constraints[1] {
                a.frame_axis = [0.0; 3];
            }
        });
        assert!(
            matches!(e, PlanError::Invalid { ref field, ref reason } if field == "effector flange constraint 1" && reason == "axis is a zero vector")
        );
        let e = error(&r, |q| {
            if let Some(l) = &mut q.effectors[0].line {
                l.constraint.lateral_tolerance_m = -0.01;
            }
        });
        assert!(names(&e, "effector flange line"), "{e}");
        let e = error(&r, |q| {
            if let Some(l) = &mut q.effectors[0].line {
                l.start.orientation = unnormalised;
            }
        });
        assert!(names(&e, "line start"), "{e}");
        for bad in [0, 4] {
            let e = error(&r, |q| q.knot_constraints[0].knots = vec![1, bad]);
            assert!(names(&e, "knot_constraints[0].knots"), "{e}");
        }
        for bad in [
            Interval { lo: 0.1, hi: 0.0 },
            Interval {
                lo: f64::NAN,
                hi: 0.1,
            },
        ] {
            let e = error(&r, |q| {
                if let Constraint::Tsr(t) = &mut q.knot_constraints[0].constraints[0] {
                    t.position_bounds_m[1] = bad;
                }
            });
            assert!(names(&e, "knot_constraints[0] constraint 0"), "{e}");
        }
        let balance = |margin_m: f64, contacts: &[&str]| {
            Some(Balance {
                margin_m,
                contacts: contacts.iter().map(|c| c.to_string()).collect(),
            })
        };
        assert!(names(
            &error(&r, |q| q.balance = balance(-0.01, &[])),
            "balance.margin_m"
        ));
        // The iiwa has no feet.
        let e = error(&r, |q| q.balance = balance(0.02, &[]));
        assert!(matches!(e, PlanError::NoSupport { ref robot } if robot == "iiwa14"));
        let e = error(&r, |q| q.balance = balance(0.02, &["left_foot"]));
        assert!(matches!(e, PlanError::UnknownContact { ref name } if name == "left_foot"));
    }

    fn circle() -> CircleConstraint {
        CircleConstraint {
            target_frame: "hinge:door".into(),
            ee_frame: "iiwa_link_ee".into(),
            axis_point: [0.5, 0.0, 0.4],
            axis: [0.0, 0.0, 2.0],
            radius_m: 0.35,
            height_m: 0.1,
            tolerance_m: 0.0,
            knots: Vec::new(),
        }
    }

    /// A circle resolves its frame and its knots (none named: every optimised knot).
    #[test]
    fn a_circle_resolves_its_frame_and_knots() {
        let r = iiwa();
        let mut req = request();
        req.circles = vec![
            circle(),
            CircleConstraint {
                ee_frame: "iiwa_link_7".into(),
                knots: vec![3, 1],
                ..circle()
            },
        ];
        let c = check(&r, &req).unwrap();
        let ee = r.model.frame_id("iiwa_link_ee").unwrap();
        let l7 = r.model.frame_id("iiwa_link_7").unwrap();
        assert_eq!(c.circles, [(ee, vec![1, 2, 3]), (l7, vec![3, 1])]);
    }

    /// Every field of a circle the planner cannot use is refused by name and kind.
    #[test]
    fn a_malformed_circle_is_a_named_error() {
        let r = iiwa();
        let with = |change: &dyn Fn(&mut CircleConstraint)| {
            error(&r, |q| {
                let mut c = circle();
                change(&mut c);
                q.circles = vec![circle(), c];
            })
        };
        let e = with(&|c| c.axis = [0.0; 3]);
        assert!(
            matches!(e, PlanError::Invalid { ref field, ref reason } if field == "circles[1].axis" && reason == "zero vector"),
            "{e}"
        );
        for radius in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let e = with(&|c| c.radius_m = radius);
            assert!(
                matches!(e, PlanError::Invalid { ref field, .. } if field == "circles[1].radius_m"),
                "{radius}: {e}"
            );
        }
        for tol in [-1e-3, f64::NAN] {
            let e = with(&|c| c.tolerance_m = tol);
            assert!(
                matches!(e, PlanError::Invalid { ref field, ref reason } if field == "circles[1].tolerance_m" && reason == "must be >= 0"),
                "{tol}: {e}"
            );
        }
        // knots in 1..num_knots (4 here)
        for bad in [0, 4, 9] {
            let e = with(&|c| c.knots = vec![1, bad]);
            assert!(
                matches!(e, PlanError::Invalid { ref field, ref reason } if field == "circles[1].knots" && *reason == format!("knot {bad} is not in 1..4")),
                "{bad}: {e}"
            );
        }
        let e = with(&|c| c.axis_point[1] = f64::NAN);
        assert!(
            matches!(e, PlanError::NonFinite { ref field } if field == "circles[1].axis_point"),
            "{e}"
        );
        let e = with(&|c| c.axis[2] = f64::INFINITY);
        assert!(
            matches!(e, PlanError::NonFinite { ref field } if field == "circles[1].axis"),
            "{e}"
        );
        let e = with(&|c| c.height_m = f64::NAN);
        assert!(
            matches!(e, PlanError::NonFinite { ref field } if field == "circles[1].height_m"),
            "{e}"
        );
        let e = with(&|c| c.ee_frame = "no_link".into());
        assert!(
            matches!(e, PlanError::UnknownFrame { ref frame } if frame == "no_link"),
            "{e}"
        );
    }

    #[test]
    fn balance_resolves_contacts_start_poses_and_the_shrunk_polygon() {
        let r = Robot::load("atlas").unwrap();
        let m = &r.model;
        let req = PlanRequest {
            fixed_groups: vec!["floating_base".into()],
            ..fixtures::standing(&r)
        };
        let c = check(&r, &req).unwrap();
        assert_eq!(c.fixed, [0, 1, 2, 3, 4, 5]);
        let s = c.balance.unwrap();
        let names: Vec<&str> = s.contacts.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["left_foot", "right_foot"]);
        let mut st = m.new_state();
        m.forward_kinematics(&r.nominal, &mut st).unwrap();
        for (c, p) in s.contacts.iter().zip(&s.start_poses) {
            assert_eq!(*p, st.pose(c.frame).unwrap().to_isometry());
        }
        assert_eq!(s.polygon.margin_m, 0.02);
        // The shrunk polygon is the hull of both soles shrunk by 2 cm.
        let pts = r.support_points(s.contacts.iter().copied(), &st).unwrap();
        assert_eq!(
            s.polygon.halfplanes,
            SupportPolygon::new(&pts, 0.02).unwrap().halfplanes
        );
        let one = PlanRequest {
            balance: Some(Balance {
                margin_m: 0.0,
                contacts: vec!["right_foot".into()],
            }),
            ..req
        };
        let s = check(&r, &one).unwrap().balance.unwrap();
        assert_eq!(s.contacts.len(), 1);
        assert_eq!(s.contacts[0].name, "right_foot");
    }

    #[test]
    fn fixed_joints_and_groups_resolve_to_sorted_coordinates() {
        let r = Robot::load("atlas").unwrap();
        let f = fixed_coordinates(&r, &["back_bkz".into()], &["floating_base".into()]).unwrap();
        assert_eq!(f.len(), 7);
        assert_eq!(&f[..6], &[0, 1, 2, 3, 4, 5]);
        let e = fixed_coordinates(&r, &["nope".into()], &[]).unwrap_err();
        assert!(matches!(e, PlanError::UnknownJoint { ref name } if name == "nope"));
        let e = fixed_coordinates(&r, &[], &["arms".into()]).unwrap_err();
        assert!(matches!(e, PlanError::UnknownGroup { .. }));
    }
}
