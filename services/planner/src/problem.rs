//! A plan request as optimisation data, assembled from the planner's parts: the request checked
//! and resolved ([`crate::validate`]), its variables ([`crate::layout`]), the eq. 1 cost
//! ([`crate::cost`]) and goal attraction ([`crate::attraction`]), and the constraint terms (each
//! a [`Linearize`] from [`crate::constraints`] at a site and at some knots). [`Problem::evaluate`]
//! linearises every term at an iterate through the trait, with no knowledge of the kinds.

use std::collections::hash_map::Entry;
use std::collections::HashMap;

use apprentice_contract::{PlanRequest, ResidualEntry};
use apprentice_robot::nalgebra::{Isometry3, Matrix3xX, Matrix6xX};
use apprentice_robot::{FrameId, KinematicState, Model, Robot};

use crate::attraction::{self, AttractionTerm};
use crate::constraints::balance::{ComSupport, FootFixed};
use crate::constraints::collision::CollisionTerm;
use crate::constraints::{learned, limits, Linearize};
use crate::cost::{Cost, CostRow};
use crate::eval::Goal;
use crate::geom::FrameEval;
use crate::layout::{Layout, Piece};
use crate::validate;
use crate::{PlanError, REPORT_TOLERANCE};

/// What a constraint term is measured on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Site {
    /// A robot frame seen from goal `goal` (an index into [`Problem::goals`], whose free angle is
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

/// The constraint pieces and nonlinear cost rows linearised at an iterate, and the report.
pub(crate) struct Evaluation {
    pub pieces: Vec<Piece>,
    /// Gauss-Newton rows of the nonlinear cost terms: exact in value at the iterate.
    pub cost_rows: Vec<CostRow>,
    pub report: Vec<ResidualEntry>,
}

pub(crate) struct Problem<'r> {
    pub robot: &'r Robot,
    pub layout: Layout,
    /// Knot spacing (s).
    pub dt: f64,
    /// Joint velocity limits bind between knots.
    pub velocity_bounded: bool,
    /// Effector goals (in request order), then knot-constraint goals.
    pub goals: Vec<Goal>,
    pub terms: Vec<Term>,
    /// Eq. 1 (constant).
    pub cost: Cost,
    /// The goal attraction terms (nonlinear: linearised at every evaluation).
    pub attractions: Vec<AttractionTerm>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub vmax: Vec<f64>,
    needs_com: bool,
    /// Collision avoidance, when the request asks for it.
    pub collision: Option<CollisionTerm>,
    /// Position targets certified out of reach before any solve ([`crate::reach`]).
    pub unreachable: Vec<ResidualEntry>,
}

impl<'r> Problem<'r> {
    pub fn new(robot: &'r Robot, req: &PlanRequest) -> Result<Problem<'r>, PlanError> {
        let checked = validate::check(robot, req)?;
        let goals: Vec<Goal> = checked
            .effectors
            .iter()
            .map(|t| t.goal.clone())
            .chain(checked.knot_constraints.iter().map(|t| t.goal.clone()))
            .collect();
        let layout = Layout::new(&req.start, req.num_knots, &checked.fixed, &goals);
        let terms = constraint_terms(robot, req, &checked);
        let attractions = req
            .effectors
            .iter()
            .zip(&checked.effectors)
            .enumerate()
            .flat_map(|(g, (e, t))| attraction::for_effector(e, t.frame, g, &t.goal, &req.weights))
            .collect();
        let cost = Cost::eq1(&layout, &checked.nominal, &req.weights, checked.dt);
        let collision = CollisionTerm::new(robot, req)?;
        let unreachable = crate::reach::unreachable(robot, req, &checked)?;
        let m = &robot.model;
        let (lo, hi) = limits::with_margin(
            m.lower_limits(),
            m.upper_limits(),
            &req.start,
            req.options.joint_limit_margin,
            &robot
                .gripper_dofs()
                .into_iter()
                .chain(m.floating_base().into_iter().flatten())
                .collect::<Vec<usize>>(),
        );
        Ok(Problem {
            robot,
            needs_com: terms.iter().any(|t| t.site == Site::CentreOfMass),
            layout,
            dt: checked.dt,
            velocity_bounded: checked.velocity_bounded,
            goals,
            terms,
            cost,
            attractions,
            lo,
            hi,
            vmax: robot.velocity_limits().to_vec(),
            collision,
            unreachable,
        })
    }

    /// A robot frame (pose and Jacobian in `ws`, computed once per knot) seen from goal `goal`
    /// (None: the world), and the variable of that goal's free angle.
    fn frame_site(
        &self,
        ws: &mut Workspace,
        frame: FrameId,
        goal: Option<usize>,
        x: &[f64],
    ) -> Result<(FrameEval, Option<usize>), PlanError> {
        let (pose, jac) = ws.frame(&self.robot.model, frame)?;
        Ok(match goal {
            Some(g) => (
                self.goals[g].eval(self.layout.theta(x, g), pose, jac),
                self.layout.theta_var(g),
            ),
            None => (
                Goal::fixed(Isometry3::identity()).eval(0.0, pose, jac),
                None,
            ),
        })
    }

    /// All constraint pieces and attraction rows at `x`, and (with `want_report`) the per-term
    /// per-knot residuals and the limits' for the report.
    pub fn evaluate(
        &self,
        x: &[f64],
        ws: &mut Workspace,
        want_report: bool,
    ) -> Result<Evaluation, PlanError> {
        let traj = self.layout.trajectory(x);
        let m = &self.robot.model;
        let n = self.layout.n;
        let last = self.layout.knots - 1;
        let mut pieces = Vec::new();
        let mut report = Vec::new();
        let mut cost_rows = Vec::new();
        for (kk, q) in traj.iter().enumerate().skip(1) {
            m.forward_kinematics(q, &mut ws.state)?;
            ws.jac_cache.clear();
            let com = if self.needs_com {
                let c = m.com_jacobian(&mut ws.state, &mut ws.jcom)?;
                Some(FrameEval::centre_of_mass(&c, &ws.jcom, n + 1))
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
                        let (f, theta_var) = self.frame_site(ws, frame, goal, x)?;
                        frame_site = f;
                        (&frame_site, theta_var)
                    }
                    Site::CentreOfMass => match &com {
                        Some(c) => (c, None),
                        None => continue,
                    },
                };
                for l in t.constraint.linearize(fe) {
                    pieces.push(self.layout.map(l, kk, theta_var));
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
            for a in &self.attractions {
                if !(a.every_knot || kk == last) {
                    continue;
                }
                let (fe, theta_var) = self.frame_site(ws, a.frame, a.goal, x)?;
                attraction::gauss_newton_rows(
                    a.pull
                        .residuals(&fe)
                        .into_iter()
                        .map(|(l, w)| (self.layout.map(l, kk, theta_var), w)),
                    x,
                    &mut cost_rows,
                );
            }
            if want_report {
                let dof = |j: usize| m.dofs().get(j).map(|d| d.name.as_str()).unwrap_or("");
                let (e, j) = limits::position_excess(q, &self.lo, &self.hi);
                report.push(limits::entry("joint_limits", kk, e, dof(j)));
                if self.velocity_bounded {
                    let (e, j) = limits::velocity_excess(&traj[kk - 1], q, self.dt, &self.vmax);
                    report.push(limits::entry("joint_velocity", kk, e, dof(j)));
                }
            }
        }
        if let Some(c) = &self.collision {
            c.evaluate(
                self.robot,
                &self.layout,
                &traj,
                &mut pieces,
                want_report.then_some(&mut report),
            )?;
        }
        Ok(Evaluation {
            pieces,
            cost_rows,
            report,
        })
    }
}

/// The constraint terms of a checked request, in this order: each effector's learned
/// constraints (at the last knot, in its goal frame) and its line (every knot, world), each knot
/// constraint's (at its knots, in its goal frame), the feet and the centre of mass. Goal indices
/// follow [`Problem::goals`].
fn constraint_terms(robot: &Robot, req: &PlanRequest, checked: &validate::Checked) -> Vec<Term> {
    let k = req.num_knots;
    let all_knots: Vec<usize> = (1..k).collect();
    let mut terms = Vec::new();
    for (g, (e, t)) in req.effectors.iter().zip(&checked.effectors).enumerate() {
        let label = |target: String, site, knots: &[usize], constraint| Term {
            effector: e.role.clone(),
            frame_name: e.ee_frame.clone(),
            target,
            site,
            knots: knots.to_vec(),
            constraint,
        };
        let at_goal = Site::Frame {
            frame: t.frame,
            goal: Some(g),
        };
        for c in &e.constraints {
            terms.push(label(
                format!("goal:{}", e.role),
                at_goal,
                &[k - 1],
                learned(c),
            ));
        }
        if let Some(line) = &e.line {
            let in_world = Site::Frame {
                frame: t.frame,
                goal: None,
            };
            terms.push(label(
                format!("line:{}", e.role),
                in_world,
                &all_knots,
                Box::new(line.clone()),
            ));
        }
    }
    let first_goal = req.effectors.len();
    for (i, (kc, t)) in req
        .knot_constraints
        .iter()
        .zip(&checked.knot_constraints)
        .enumerate()
    {
        for c in &kc.constraints {
            terms.push(Term {
                effector: kc.ee_frame.clone(),
                frame_name: kc.ee_frame.clone(),
                target: kc.target_frame.clone(),
                site: Site::Frame {
                    frame: t.frame,
                    goal: Some(first_goal + i),
                },
                knots: t.knots.clone(),
                constraint: learned(c),
            });
        }
    }
    if let Some(support) = &checked.balance {
        let m = &robot.model;
        for (c, start) in support.contacts.iter().zip(&support.start_poses) {
            terms.push(Term {
                effector: c.name.clone(),
                frame_name: m.frame(c.frame).map(|f| f.name.clone()).unwrap_or_default(),
                target: "world".into(),
                site: Site::Frame {
                    frame: c.frame,
                    goal: None,
                },
                knots: all_knots.clone(),
                constraint: Box::new(FootFixed { start: *start }),
            });
        }
        terms.push(Term {
            effector: String::new(),
            frame_name: "centre_of_mass".into(),
            target: "support_polygon".into(),
            site: Site::CentreOfMass,
            knots: all_knots,
            constraint: Box::new(ComSupport {
                polygon: support.polygon.clone(),
            }),
        });
    }
    terms
}

/// Buffers reused across evaluations.
pub(crate) struct Workspace {
    pub state: KinematicState,
    pub jac: Matrix6xX<f64>,
    pub jcom: Matrix3xX<f64>,
    /// Each frame's pose and Jacobian at the current knot.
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
    use crate::fixtures::{self, request};
    use apprentice_contract::Pose;

    #[test]
    fn terms_sites_and_knots_follow_the_request() {
        let r = fd::iiwa();
        let p = Problem::new(&r, &request()).unwrap();
        let names: Vec<&str> = p.terms.iter().map(|t| t.constraint.name()).collect();
        assert_eq!(names, ["pose_target", "axis_lock", "move_in_line", "tsr"]);
        let knots: Vec<&[usize]> = p.terms.iter().map(|t| t.knots.as_slice()).collect();
        assert_eq!(knots, [&[3][..], &[3], &[1, 2, 3], &[1, 2]]);
        let ee = r.model.frame_id("iiwa_link_ee").unwrap();
        let l7 = r.model.frame_id("iiwa_link_7").unwrap();
        let sites: Vec<Site> = p.terms.iter().map(|t| t.site).collect();
        let site = |frame, goal| Site::Frame { frame, goal };
        assert_eq!(
            sites,
            [
                site(ee, Some(0)),
                site(ee, Some(0)),
                site(ee, None),
                site(l7, Some(1))
            ]
        );
        let targets: Vec<&str> = p.terms.iter().map(|t| t.target.as_str()).collect();
        assert_eq!(
            targets,
            ["goal:flange", "goal:flange", "line:flange", "cup"]
        );
        // 3 knots x 7 coordinates, then the knot constraint's free angle.
        assert_eq!(p.layout.nvar, 22);
        assert_eq!(p.layout.theta_var(1), Some(21));
        // Attraction: position and the lock's direction (no orientation with a lock), the line.
        let every: Vec<bool> = p.attractions.iter().map(|a| a.every_knot).collect();
        assert_eq!(every, [false, false, true]);
        assert!(!p.needs_com);
    }

    /// One report entry per term per knot it applies at, plus the limits, in term order; the
    /// pieces and rows are what each term's trait object gives at its site.
    #[test]
    fn evaluation_goes_through_each_term_at_its_knots() {
        let r = fd::iiwa();
        let req = request();
        let p = Problem::new(&r, &req).unwrap();
        let x = p.layout.vars_of(&vec![req.start.clone(); 4], &[0.0, 0.3]);
        let mut ws = Workspace::new(&r);
        let ev = p.evaluate(&x, &mut ws, true).unwrap();
        let rows: Vec<(usize, &str)> = ev
            .report
            .iter()
            .map(|e| (e.knot, e.constraint.as_str()))
            .collect();
        assert_eq!(
            rows,
            [
                (1, "move_in_line"),
                (1, "tsr"),
                (1, "joint_limits"),
                (2, "move_in_line"),
                (2, "tsr"),
                (2, "joint_limits"),
                (3, "pose_target"),
                (3, "axis_lock"),
                (3, "move_in_line"),
                (3, "joint_limits"),
            ]
        );
        // Pieces: pose target 2 cones, perpendicular lock 2 inequalities, line 4 per knot, TSR
        // 6 position + 2 yaw bounds per knot.
        assert_eq!(ev.pieces.len(), 2 + 2 + 3 * 4 + 2 * 8);
        // Attraction rows: position 3 and lock 1 at the last knot, line 3 + 3 at every knot.
        assert_eq!(ev.cost_rows.len(), 3 + 1 + 3 * 6);
        // Every knot is the start: the report's residuals are the catalogue's at the start's FK,
        // the TSR's in the goal frame turned by θ = 0.3.
        let fe =
            |frame: &str, goal: &Goal, theta| fd::frame_eval(&r, frame, goal, theta, &req.start);
        let world = Goal::fixed(Isometry3::identity());
        let ee = Pose::from_iso(&fe("iiwa_link_ee", &world, 0.0).pose);
        let e = &req.effectors[0];
        let expect = [
            e.constraints[0].residual(&ee),
            e.constraints[1].residual(&ee),
        ];
        for (entry, want) in ev.report[6..8].iter().zip(expect) {
            assert_eq!(
                (entry.position_m, entry.rotation_rad),
                (want.position_m, want.rotation_rad)
            );
        }
        let line = e.line.as_ref().unwrap();
        let want = line.constraint.residual(&line.start, &line.end, &ee);
        assert_eq!(ev.report[0].position_m, want.position_m);
        let tsr_pose = Pose::from_iso(&fe("iiwa_link_7", &p.goals[1], 0.3).pose);
        let want = req.knot_constraints[0].constraints[0].residual(&tsr_pose);
        assert_eq!(
            (ev.report[1].position_m, ev.report[1].rotation_rad),
            (want.position_m, want.rotation_rad)
        );
        // The start is 20+ cm from the target: not satisfied; the limits are.
        assert!(!ev.report[6].satisfied && ev.report[2].satisfied);
    }

    #[test]
    fn balance_adds_fixed_feet_and_the_centre_of_mass() {
        let r = Robot::load("atlas").unwrap();
        let req = fixtures::standing(&r);
        let p = Problem::new(&r, &req).unwrap();
        let names: Vec<(&str, &str)> = p
            .terms
            .iter()
            .map(|t| (t.constraint.name(), t.frame_name.as_str()))
            .collect();
        assert_eq!(
            names,
            [
                ("foot_fixed", "l_foot_sole"),
                ("foot_fixed", "r_foot_sole"),
                ("com_support", "centre_of_mass")
            ]
        );
        assert_eq!(p.terms[2].site, Site::CentreOfMass);
        assert!(p.needs_com);
        let x = p.layout.vars_of(&vec![req.start.clone(); 4], &[]);
        let mut ws = Workspace::new(&r);
        let ev = p.evaluate(&x, &mut ws, true).unwrap();
        // At the start the feet have not moved and the nominal stance is balanced.
        for e in ev.report.iter().filter(|e| e.constraint != "joint_limits") {
            assert_eq!((e.position_m, e.rotation_rad), (0.0, 0.0), "{e:?}");
        }
        // Per knot: two feet x (position + rotation cone), one inequality per hull edge.
        let Some(support) = validate::check(&r, &req).unwrap().balance else {
            panic!("balance expected")
        };
        let edges = support.polygon.halfplanes.len();
        assert_eq!(ev.pieces.len(), 3 * (4 + edges));
    }
}
