//! A validated request turned into optimisation data: variables, the eq. 1 cost, the constraint
//! terms, and their evaluation at an iterate.

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};

use apprentice_contract::constraints::{AxisRelation, Constraint, FrameRef, GoalFrame};
use apprentice_contract::request::LineRequest;
use apprentice_contract::Pose;
use apprentice_robot::nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3xX, Matrix6xX, Unit, UnitQuaternion, Vector3,
};
use apprentice_robot::{FrameId, KinematicState, Model, Robot};

use crate::constraints::balance::{ComSupport, FootFixed, SupportPolygon};
use crate::constraints::{learned, limits, position_cone, rotation_cone, Linearize};
use crate::eval::{Goal, Lin};
use crate::geom::FrameEval;
use crate::{PlanError, REPORT_TOLERANCE};
use apprentice_contract::{PlanRequest, ResidualEntry};

/// What a constraint term is measured on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Site {
    /// A robot frame seen from goal `goal` (an index into `Problem::goals`, whose free angle is
    /// a variable) or, with None, from the world.
    Frame { frame: FrameId, goal: Option<usize> },
    /// The centre of mass (a point: [`FrameEval::centre_of_mass`]).
    CentreOfMass,
}

/// One constraint applied at a site and some knots, with its labels for the report.
pub(crate) struct Term {
    pub effector: String,
    pub frame_name: String,
    pub target: String,
    pub site: Site,
    pub knots: Vec<usize>,
    pub constraint: Box<dyn Linearize>,
}

/// A linearised piece with its columns mapped to optimisation variables.
#[derive(Debug, Clone)]
pub(crate) enum Piece {
    Ineq {
        g: f64,
        grad: Vec<(usize, f64)>,
    },
    Cone {
        tol: f64,
        v: Vec<f64>,
        rows: Vec<Vec<(usize, f64)>>,
    },
}

impl Piece {
    pub fn violation(&self) -> f64 {
        match self {
            Piece::Ineq { g, .. } => g.max(0.0),
            Piece::Cone { tol, v, .. } => {
                (v.iter().map(|x| x * x).sum::<f64>().sqrt() - tol).max(0.0)
            }
        }
    }
    pub fn model_violation(&self, dx: &[f64]) -> f64 {
        let dot = |r: &[(usize, f64)]| r.iter().map(|(i, a)| a * dx[*i]).sum::<f64>();
        match self {
            Piece::Ineq { g, grad } => (g + dot(grad)).max(0.0),
            Piece::Cone { tol, v, rows } => {
                let n2: f64 = v
                    .iter()
                    .zip(rows)
                    .map(|(vi, r)| (vi + dot(r)).powi(2))
                    .sum();
                (n2.sqrt() - tol).max(0.0)
            }
        }
    }
}

/// One squared residual of the cost: `weight · (c + Σ a_i x_i)²`.
#[derive(Debug, Clone)]
pub(crate) struct CostRow {
    pub c: f64,
    pub a: Vec<(usize, f64)>,
    pub weight: f64,
}

/// A nonlinear cost term pulling a frame to the centre of what its constraints allow: at the
/// final knot in the goal frame `F(θ)` (`goal`), or at every knot in the world (a line).
pub(crate) struct Attract {
    pub frame: FrameId,
    pub goal: Option<usize>,
    pub every_knot: bool,
    pub kind: AttractKind,
    pub weight: f64,
}

impl Attract {
    /// The residual vectors (as zero-tolerance cones: value and Jacobian) and their weights.
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        let jw = fe.jac.rows(3, 3);
        let cone = |v: Vec<f64>, jac: DMatrix<f64>| Lin::Cone {
            tol: 0.0,
            v: DVector::from_vec(v),
            jac,
        };
        // d(R a) = ω × (R a) = -[R a]× ω.
        match &self.kind {
            AttractKind::Position(p) => vec![(position_cone(fe, p, 0.0), self.weight)],
            AttractKind::Orientation(r) => vec![(rotation_cone(fe, r, 0.0), self.weight)],
            AttractKind::Parallel { a, b } => {
                let u = fe.pose.rotation * a;
                let j = -(u.cross_matrix() * jw);
                vec![(
                    cone(
                        (u - b).iter().copied().collect(),
                        DMatrix::from_fn(3, j.ncols(), |r, c| j[(r, c)]),
                    ),
                    self.weight,
                )]
            }
            AttractKind::Perpendicular { a, b } => {
                let u = fe.pose.rotation * a;
                let g = u.cross(b).transpose() * jw;
                vec![(
                    cone(vec![u.dot(b)], DMatrix::from_fn(1, g.ncols(), |_, c| g[c])),
                    self.weight,
                )]
            }
            AttractKind::Line {
                line,
                rotation_weight,
            } => {
                // The constraint's own cones at zero tolerance: lateral offset, then rotation
                // from the start orientation.
                let mut centre = line.clone();
                centre.constraint.lateral_tolerance_m = 0.0;
                centre.constraint.orientation_tolerance_rad =
                    line.constraint.orientation_tolerance_rad.map(|_| 0.0);
                centre
                    .linearize(fe)
                    .into_iter()
                    .filter(|l| matches!(l, Lin::Cone { .. }))
                    .enumerate()
                    .map(|(i, l)| {
                        (
                            l,
                            if i == 0 {
                                self.weight
                            } else {
                                *rotation_weight
                            },
                        )
                    })
                    .collect()
            }
        }
    }
}

pub(crate) enum AttractKind {
    /// `‖p_ee − p‖²`: the demonstrated mean position.
    Position(Vector3<f64>),
    /// `‖log(R⁻¹ R_ee)‖²`: the demonstrated mean orientation.
    Orientation(UnitQuaternion<f64>),
    /// `‖R_ee a − b‖²`: a parallel CAD lock at its exact direction.
    Parallel { a: Vector3<f64>, b: Vector3<f64> },
    /// `((R_ee a)·b)²`: a perpendicular CAD lock at exactly 90°.
    Perpendicular { a: Vector3<f64>, b: Vector3<f64> },
    /// Lateral offset from a move-in-line's line (weight) and rotation from its start
    /// orientation (`rotation_weight`), at every knot.
    Line {
        line: LineRequest,
        rotation_weight: f64,
    },
}

/// The constraint pieces and nonlinear cost rows linearised at an iterate, and the report.
pub(crate) struct Evaluation {
    pub pieces: Vec<Piece>,
    /// Gauss-Newton rows of the nonlinear cost terms: exact in value at the iterate.
    pub cost_rows: Vec<CostRow>,
    pub report: Vec<ResidualEntry>,
}

pub(crate) struct Problem<'r> {
    pub robot: &'r Robot,
    pub n: usize,
    pub knots: usize,
    pub dt: f64,
    pub velocity_bounded: bool,
    pub start: Vec<f64>,
    /// `var_of[k * n + j]`: the variable of coordinate j at knot k (None: held constant).
    pub var_of: Vec<Option<usize>>,
    /// (knot, coordinate) of each q variable.
    pub q_vars: Vec<(usize, usize)>,
    pub goals: Vec<Goal>,
    pub goal_theta: Vec<Option<usize>>,
    pub nvar: usize,
    pub terms: Vec<Term>,
    pub cost_rows: Vec<CostRow>,
    /// The goal-position cost terms (nonlinear: linearised at every evaluation).
    pub attract: Vec<Attract>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub vmax: Vec<f64>,
    pub needs_com: bool,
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
fn pose_finite(p: &Pose, field: &str) -> Result<(), PlanError> {
    finite(&p.position, field)?;
    p.orientation
        .checked()
        .map(|_| ())
        .map_err(|reason| PlanError::Invalid {
            field: field.into(),
            reason,
        })
}

fn resolve_goal(g: &GoalFrame, role: &str) -> Result<Goal, PlanError> {
    let pose = match &g.frame {
        FrameRef::World => Isometry3::identity(),
        FrameRef::Fixed { pose } => {
            pose_finite(pose, &format!("effector {role} goal pose"))?;
            pose.iso()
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

fn check_constraint(c: &Constraint, field: &str) -> Result<(), PlanError> {
    let bad = |reason: &str| PlanError::Invalid {
        field: field.into(),
        reason: reason.into(),
    };
    match c {
        Constraint::PoseTarget(p) => {
            pose_finite(&p.pose, field)?;
            if !nonneg(p.position_tolerance_m)
                || p.orientation_tolerance_rad.is_some_and(|t| !nonneg(t))
            {
                return Err(bad("tolerances must be >= 0"));
            }
        }
        Constraint::AxisLock(a) => {
            finite(&a.effector_axis, field)?;
            finite(&a.frame_axis, field)?;
            if Vector3::from(a.effector_axis).norm() < 1e-9
                || Vector3::from(a.frame_axis).norm() < 1e-9
            {
                return Err(bad("axis is a zero vector"));
            }
            if !nonneg(a.tolerance_rad) {
                return Err(bad("tolerance must be >= 0"));
            }
        }
        Constraint::Tsr(t) => {
            pose_finite(&t.origin, field)?;
            pose_finite(&t.ee_offset, field)?;
            for i in t.position_bounds_m.iter().chain(t.rpy_bounds_rad.iter()) {
                if i.lo.is_nan() || i.hi.is_nan() || i.lo > i.hi {
                    return Err(bad("bound with lo > hi"));
                }
            }
        }
    }
    Ok(())
}

impl<'r> Problem<'r> {
    pub fn new(robot: &'r Robot, req: &PlanRequest) -> Result<Problem<'r>, PlanError> {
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
        let (lo, hi) = (m.lower_limits().to_vec(), m.upper_limits().to_vec());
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
        if !(2..=200).contains(&k) {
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
        let w = &req.weights;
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
        let o = &req.options;
        if !(o.time_budget_s > 0.0
            && o.trust_radius > 0.0
            && o.penalty > 0.0
            && o.penalty_factor > 1.0
            && o.feasibility_tol > 0.0
            && o.max_penalty >= o.penalty)
        {
            return Err(PlanError::Invalid {
                field: "options".into(),
                reason:
                    "budgets, radius, penalties and tolerance must be positive (penalty_factor > 1)"
                        .into(),
            });
        }
        let fixed = limits::resolve_fixed(robot, &req.fixed_joints, &req.fixed_groups)?;
        let mut is_fixed = vec![false; n];
        for i in fixed {
            is_fixed[i] = true;
        }
        let mut var_of = vec![None; k * n];
        let mut q_vars = Vec::new();
        for kk in 1..k {
            for j in 0..n {
                if !is_fixed[j] {
                    var_of[kk * n + j] = Some(q_vars.len());
                    q_vars.push((kk, j));
                }
            }
        }
        let mut nvar = q_vars.len();
        let frame = |name: &str| {
            m.frame_id(name).ok_or_else(|| PlanError::UnknownFrame {
                frame: name.to_string(),
            })
        };
        let mut goals = Vec::new();
        let mut goal_theta = Vec::new();
        let mut terms = Vec::new();
        let all_knots: Vec<usize> = (1..k).collect();
        let mut add_goal = |g: Goal, nvar: &mut usize| {
            goal_theta.push(if g.free_axis.is_some() {
                *nvar += 1;
                Some(*nvar - 1)
            } else {
                None
            });
            goals.push(g);
            goals.len() - 1
        };
        let mut attract = Vec::new();
        for e in &req.effectors {
            let f = frame(&e.ee_frame)?;
            let goal = resolve_goal(&e.goal, &e.role)?;
            pose_finite(
                &e.nominal_world,
                &format!("effector {} nominal_world", e.role),
            )?;
            let nominal = goal.pose.inverse() * e.nominal_world.iso();
            let point = nominal.translation.vector;
            let g = add_goal(goal, &mut nvar);
            if w.goal_position > 0.0 && !e.constraints.is_empty() {
                attract.push(Attract {
                    frame: f,
                    goal: Some(g),
                    every_knot: false,
                    kind: AttractKind::Position(point),
                    weight: w.goal_position,
                });
            }
            // Only where no CAD lock shapes the orientation: with one lock the spin about it was
            // demonstrated free (its mean is arbitrary), with two the locks' own terms hold it.
            let locked = e
                .constraints
                .iter()
                .any(|c| matches!(c, Constraint::AxisLock(_)));
            if w.goal_orientation > 0.0 && !e.constraints.is_empty() && !locked {
                attract.push(Attract {
                    frame: f,
                    goal: Some(g),
                    every_knot: false,
                    kind: AttractKind::Orientation(nominal.rotation),
                    weight: w.goal_orientation,
                });
            }
            if w.goal_axis > 0.0 {
                for c in &e.constraints {
                    if let Constraint::AxisLock(l) = c {
                        let a = Vector3::from(l.effector_axis).normalize();
                        let b = Vector3::from(l.frame_axis).normalize();
                        attract.push(Attract {
                            frame: f,
                            goal: Some(g),
                            every_knot: false,
                            kind: match l.relation {
                                AxisRelation::Parallel => AttractKind::Parallel { a, b },
                                AxisRelation::Perpendicular => AttractKind::Perpendicular { a, b },
                            },
                            weight: w.goal_axis,
                        });
                    }
                }
            }
            for (ci, c) in e.constraints.iter().enumerate() {
                check_constraint(c, &format!("effector {} constraint {ci}", e.role))?;
                terms.push(Term {
                    effector: e.role.clone(),
                    frame_name: e.ee_frame.clone(),
                    target: format!("goal:{}", e.role),
                    site: Site::Frame {
                        frame: f,
                        goal: Some(g),
                    },
                    knots: vec![k - 1],
                    constraint: learned(c),
                });
            }
            if let Some(line) = &e.line {
                pose_finite(&line.start, "line start")?;
                pose_finite(&line.end, "line end")?;
                let lc = &line.constraint;
                if !nonneg(lc.lateral_tolerance_m)
                    || lc.orientation_tolerance_rad.is_some_and(|t| !nonneg(t))
                {
                    return Err(PlanError::Invalid {
                        field: format!("effector {} line", e.role),
                        reason: "tolerances must be >= 0".into(),
                    });
                }
                if w.goal_position > 0.0 {
                    attract.push(Attract {
                        frame: f,
                        goal: None,
                        every_knot: true,
                        kind: AttractKind::Line {
                            line: line.clone(),
                            rotation_weight: w.goal_axis,
                        },
                        weight: w.goal_position,
                    });
                }
                terms.push(Term {
                    effector: e.role.clone(),
                    frame_name: e.ee_frame.clone(),
                    target: format!("line:{}", e.role),
                    site: Site::Frame {
                        frame: f,
                        goal: None,
                    },
                    knots: all_knots.clone(),
                    constraint: Box::new(line.clone()),
                });
            }
        }
        for (ki, kc) in req.knot_constraints.iter().enumerate() {
            let f = frame(&kc.ee_frame)?;
            let g = add_goal(resolve_goal(&kc.goal, &kc.target_frame)?, &mut nvar);
            let knots = if kc.knots.is_empty() {
                all_knots.clone()
            } else {
                if let Some(bad) = kc.knots.iter().find(|x| **x == 0 || **x >= k) {
                    return Err(PlanError::Invalid {
                        field: format!("knot_constraints[{ki}].knots"),
                        reason: format!("knot {bad} is not in 1..{k}"),
                    });
                }
                kc.knots.clone()
            };
            for (ci, c) in kc.constraints.iter().enumerate() {
                check_constraint(c, &format!("knot_constraints[{ki}] constraint {ci}"))?;
                terms.push(Term {
                    effector: kc.ee_frame.clone(),
                    frame_name: kc.ee_frame.clone(),
                    target: kc.target_frame.clone(),
                    site: Site::Frame {
                        frame: f,
                        goal: Some(g),
                    },
                    knots: knots.clone(),
                    constraint: learned(c),
                });
            }
        }
        let mut needs_com = false;
        if let Some(b) = &req.balance {
            if !(b.margin_m.is_finite() && b.margin_m >= 0.0) {
                return Err(PlanError::Invalid {
                    field: "balance.margin_m".into(),
                    reason: "must be >= 0".into(),
                });
            }
            let contacts: Vec<_> = if b.contacts.is_empty() {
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
            let mut st = m.new_state();
            m.forward_kinematics(&req.start, &mut st)?;
            let pts = robot.support_points(contacts.iter().copied(), &st)?;
            for c in &contacts {
                let p = st.pose(c.frame)?;
                terms.push(Term {
                    effector: c.name.clone(),
                    frame_name: m.frame(c.frame).map(|f| f.name.clone()).unwrap_or_default(),
                    target: "world".into(),
                    site: Site::Frame {
                        frame: c.frame,
                        goal: None,
                    },
                    knots: all_knots.clone(),
                    constraint: Box::new(FootFixed {
                        start: p.to_isometry(),
                    }),
                });
            }
            let poly =
                SupportPolygon::new(&pts, b.margin_m).ok_or_else(|| PlanError::NoSupport {
                    robot: robot.name.clone(),
                })?;
            terms.push(Term {
                effector: String::new(),
                frame_name: "centre_of_mass".into(),
                target: "support_polygon".into(),
                site: Site::CentreOfMass,
                knots: all_knots.clone(),
                constraint: Box::new(ComSupport { polygon: poly }),
            });
            needs_com = true;
        }
        // Eq. 1 cost as weighted squared residuals, constants folded in.
        let mut cost_rows = Vec::new();
        let start = req.start.clone();
        let lin = |terms: &[(usize, usize, f64)]| {
            let mut c = 0.0;
            let mut a = Vec::new();
            for &(kk, j, coef) in terms {
                match var_of[kk * n + j] {
                    Some(v) => a.push((v, coef)),
                    None => c += coef * start[j],
                }
            }
            (c, a)
        };
        for kk in 1..k {
            for (j, nom) in nominal.iter().enumerate() {
                let (c, a) = lin(&[(kk, j, 1.0)]);
                if !a.is_empty() && w.nominal > 0.0 {
                    cost_rows.push(CostRow {
                        c: c - nom,
                        a,
                        weight: w.nominal,
                    });
                }
            }
        }
        for kk in 0..k - 1 {
            for j in 0..n {
                let (c, a) = lin(&[(kk + 1, j, 1.0 / dt), (kk, j, -1.0 / dt)]);
                if !a.is_empty() && w.velocity > 0.0 {
                    cost_rows.push(CostRow {
                        c,
                        a,
                        weight: w.velocity,
                    });
                }
            }
        }
        for kk in 1..k.saturating_sub(1) {
            for j in 0..n {
                let s = 1.0 / (dt * dt);
                let (c, a) = lin(&[(kk + 1, j, s), (kk, j, -2.0 * s), (kk - 1, j, s)]);
                if !a.is_empty() && w.acceleration > 0.0 {
                    cost_rows.push(CostRow {
                        c,
                        a,
                        weight: w.acceleration,
                    });
                }
            }
        }
        Ok(Problem {
            robot,
            n,
            knots: k,
            dt,
            velocity_bounded,
            start,
            var_of,
            q_vars,
            goals,
            goal_theta,
            nvar,
            terms,
            cost_rows,
            attract,
            lo,
            hi,
            vmax: robot.velocity_limits().to_vec(),
            needs_com,
        })
    }

    /// The full trajectory `q[knot][coordinate]` of `x`.
    pub fn trajectory(&self, x: &[f64]) -> Vec<Vec<f64>> {
        (0..self.knots)
            .map(|kk| {
                (0..self.n)
                    .map(|j| match self.var_of[kk * self.n + j] {
                        Some(v) => x[v],
                        None => self.start[j],
                    })
                    .collect()
            })
            .collect()
    }

    /// `x` of a full trajectory.
    pub fn vars_of(&self, traj: &[Vec<f64>], thetas: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.nvar];
        for (i, (kk, j)) in self.q_vars.iter().enumerate() {
            x[i] = traj[*kk][*j];
        }
        for (g, t) in self.goal_theta.iter().enumerate() {
            if let Some(v) = t {
                x[*v] = thetas.get(g).copied().unwrap_or(0.0);
            }
        }
        x
    }

    pub fn theta(&self, x: &[f64], goal: usize) -> f64 {
        self.goal_theta[goal].map_or(0.0, |v| x[v])
    }

    /// Eq. 1 cost at `x` plus the nonlinear rows `nl` linearised at `x` (exact there).
    pub fn cost(&self, x: &[f64], nl: &[CostRow]) -> f64 {
        self.cost_rows
            .iter()
            .chain(nl)
            .map(|r| r.weight * (r.c + r.a.iter().map(|(i, a)| a * x[*i]).sum::<f64>()).powi(2))
            .sum()
    }

    /// Gradient of the cost at `x` (with the nonlinear rows linearised at `x`).
    pub fn cost_gradient(&self, x: &[f64], nl: &[CostRow]) -> Vec<f64> {
        let mut g = vec![0.0; self.nvar];
        for r in self.cost_rows.iter().chain(nl) {
            let v = r.c + r.a.iter().map(|(i, a)| a * x[*i]).sum::<f64>();
            for (i, a) in &r.a {
                g[*i] += 2.0 * r.weight * v * a;
            }
        }
        g
    }

    /// Adds the (Gauss-Newton) Hessian `Σ 2w aaᵀ` of `rows` to `into` (upper-triangle triplets).
    pub fn add_hessian(rows: &[CostRow], into: &mut BTreeMap<(usize, usize), f64>) {
        for r in rows {
            for (i, a) in &r.a {
                for (j, b) in &r.a {
                    if i <= j {
                        *into.entry((*i, *j)).or_insert(0.0) += 2.0 * r.weight * a * b;
                    }
                }
            }
        }
    }

    /// Hessian of the constant eq. 1 part.
    pub fn cost_hessian(&self) -> BTreeMap<(usize, usize), f64> {
        let mut h = BTreeMap::new();
        Self::add_hessian(&self.cost_rows, &mut h);
        h
    }

    fn map_lin(&self, l: Lin, knot: usize, theta_var: Option<usize>) -> Piece {
        let n = self.n;
        let map_row = |row: &mut dyn Iterator<Item = f64>| {
            let mut out = Vec::new();
            for (c, a) in row.enumerate() {
                if a == 0.0 {
                    continue;
                }
                let v = if c < n {
                    self.var_of[knot * n + c]
                } else {
                    theta_var
                };
                if let Some(v) = v {
                    out.push((v, a));
                }
            }
            out
        };
        match l {
            Lin::Ineq { g, grad } => Piece::Ineq {
                g,
                grad: map_row(&mut grad.iter().copied()),
            },
            Lin::Cone { tol, v, jac } => Piece::Cone {
                tol,
                v: v.iter().copied().collect(),
                rows: (0..jac.nrows())
                    .map(|r| map_row(&mut jac.row(r).iter().copied()))
                    .collect(),
            },
        }
    }

    /// All constraint pieces at `x`, and the per-term per-knot residuals for the report.
    pub fn evaluate(
        &self,
        x: &[f64],
        ws: &mut Workspace,
        want_report: bool,
    ) -> Result<Evaluation, PlanError> {
        let traj = self.trajectory(x);
        let m = &self.robot.model;
        let mut pieces = Vec::new();
        let mut report = Vec::new();
        let mut cost_rows = Vec::new();
        for kk in 1..self.knots {
            m.forward_kinematics(&traj[kk], &mut ws.state)?;
            ws.jac_cache.clear();
            let com = if self.needs_com {
                let c = m.com_jacobian(&mut ws.state, &mut ws.jcom)?;
                Some(FrameEval::centre_of_mass(&c, &ws.jcom, self.n + 1))
            } else {
                None
            };
            for t in &self.terms {
                if !t.knots.contains(&kk) {
                    continue;
                }
                let frame_site;
                let (fe, theta_var) = match t.site {
                    Site::Frame { frame, goal } => {
                        let (pose, jac) = ws.frame(m, frame)?;
                        frame_site = match goal {
                            Some(g) => self.goals[g].eval(self.theta(x, g), pose, jac),
                            None => Goal::fixed(Isometry3::identity()).eval(0.0, pose, jac),
                        };
                        (&frame_site, goal.and_then(|g| self.goal_theta[g]))
                    }
                    Site::CentreOfMass => match &com {
                        Some(c) => (c, None),
                        None => continue,
                    },
                };
                for l in t.constraint.linearize(fe) {
                    pieces.push(self.map_lin(l, kk, theta_var));
                }
                if want_report {
                    let r = t.constraint.residual_at(fe);
                    report.push(ResidualEntry {
                        constraint: t.constraint.name().to_string(),
                        effector: t.effector.clone(),
                        frame: t.frame_name.clone(),
                        target_frame: t.target.clone(),
                        knot: kk,
                        position_m: r.position_m,
                        rotation_rad: r.rotation_rad,
                        detail: String::new(),
                        satisfied: r.is_satisfied(REPORT_TOLERANCE),
                    });
                }
            }
            for a in &self.attract {
                if !(a.every_knot || kk == self.knots - 1) {
                    continue;
                }
                let (pose, jac) = ws.frame(m, a.frame)?;
                let (fe, theta_var) = match a.goal {
                    Some(g) => (
                        self.goals[g].eval(self.theta(x, g), pose, jac),
                        self.goal_theta[g],
                    ),
                    None => (
                        Goal::fixed(Isometry3::identity()).eval(0.0, pose, jac),
                        None,
                    ),
                };
                for (lin, weight) in a.residuals(&fe) {
                    if let Piece::Cone { v, rows, .. } = self.map_lin(lin, kk, theta_var) {
                        for (vi, a_row) in v.into_iter().zip(rows) {
                            let at_x: f64 = a_row.iter().map(|(i, c)| c * x[*i]).sum();
                            cost_rows.push(CostRow {
                                c: vi - at_x,
                                a: a_row,
                                weight,
                            });
                        }
                    }
                }
            }
            if want_report {
                let (e, j) = limits::position_excess(&traj[kk], &self.lo, &self.hi);
                report.push(self.limit_entry("joint_limits", kk, e, j));
                if self.velocity_bounded {
                    let (e, j) =
                        limits::velocity_excess(&traj[kk - 1], &traj[kk], self.dt, &self.vmax);
                    report.push(self.limit_entry("joint_velocity", kk, e, j));
                }
            }
        }
        Ok(Evaluation {
            pieces,
            cost_rows,
            report,
        })
    }

    fn limit_entry(&self, name: &str, knot: usize, e: f64, j: usize) -> ResidualEntry {
        let dof = self
            .robot
            .model
            .dofs()
            .get(j)
            .map(|d| d.name.clone())
            .unwrap_or_default();
        ResidualEntry {
            constraint: name.to_string(),
            effector: String::new(),
            frame: String::new(),
            target_frame: String::new(),
            knot,
            position_m: 0.0,
            rotation_rad: e,
            detail: if e > 0.0 { dof } else { String::new() },
            satisfied: e <= REPORT_TOLERANCE,
        }
    }
}

/// Buffers reused across evaluations.
pub(crate) struct Workspace {
    pub state: KinematicState,
    pub jac: Matrix6xX<f64>,
    pub jcom: Matrix3xX<f64>,
    pub jac_cache: HashMap<FrameId, (Isometry3<f64>, Matrix6xX<f64>)>,
}

impl Workspace {
    pub fn new(robot: &Robot) -> Workspace {
        let n = robot.model.dof_count();
        Workspace {
            state: robot.model.new_state(),
            jac: Matrix6xX::zeros(n),
            jcom: Matrix3xX::zeros(n),
            jac_cache: HashMap::new(),
        }
    }

    /// Pose and Jacobian of `frame` at the current state, computed on first use.
    fn frame(
        &mut self,
        m: &Model,
        frame: FrameId,
    ) -> Result<&(Isometry3<f64>, Matrix6xX<f64>), PlanError> {
        Ok(match self.jac_cache.entry(frame) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(v) => {
                m.frame_jacobian(&self.state, frame, &mut self.jac)?;
                let p = self.state.pose(frame)?.to_isometry();
                v.insert((p, self.jac.clone()))
            }
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::fd;
    use apprentice_contract::MoveInLine;

    /// Every attraction residual's Jacobian (the coordinates and the goal's free angle) equals
    /// central differences.
    #[test]
    fn attraction_jacobians_match_finite_differences() {
        let r = fd::iiwa();
        let frame = r.model.frame_id("iiwa_link_ee").unwrap();
        let goal = Goal {
            pose: Isometry3::translation(0.5, 0.1, 0.4),
            free_axis: Some(Unit::new_normalize(Vector3::new(0.0, 0.3, 1.0))),
        };
        let a = Vector3::new(0.0, 0.0, 1.0);
        let b = Vector3::new(-0.6, 0.0, -0.8);
        let line = LineRequest {
            start: Pose::from_parts(
                Vector3::new(0.5, -0.2, 0.4),
                UnitQuaternion::from_euler_angles(0.0, 3.0, 0.0),
            ),
            end: Pose::from_parts(Vector3::new(0.5, 0.2, 0.5), UnitQuaternion::identity()),
            constraint: MoveInLine {
                lateral_tolerance_m: 0.01,
                orientation_tolerance_rad: Some(0.05),
            },
        };
        let kinds = [
            AttractKind::Position(Vector3::new(0.1, -0.2, 0.3)),
            AttractKind::Orientation(UnitQuaternion::from_euler_angles(0.4, -0.2, 1.0)),
            AttractKind::Parallel { a, b },
            AttractKind::Perpendicular { a, b },
            AttractKind::Line {
                line,
                rotation_weight: 2.0,
            },
        ];
        for kind in kinds {
            let name = format!("{:?}", std::mem::discriminant(&kind));
            let at = Attract {
                frame,
                goal: Some(0),
                every_knot: false,
                kind,
                weight: 1.0,
            };
            for q in [
                [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
                [0.3, 0.2, -0.4, -1.0, 0.5, 0.3, 0.2],
            ] {
                let err = fd::check(&r, "iiwa_link_ee", &goal, 0.7, &q, |fe| {
                    at.residuals(fe).into_iter().map(|(l, _)| l).collect()
                });
                assert!(err < 1e-5, "{name}: {err}");
            }
        }
    }
}
