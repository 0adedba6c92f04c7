//! The trust-region SQP with l1 penalties (Schulman et al., TrajOpt, 2014, algorithm 1): convexify
//! at the iterate (exact quadratic cost, linearised constraints), solve the subproblem inside a
//! trust region, accept the step when the true merit `f + μ Σ violations` improves by at least a
//! tenth of the model's prediction, otherwise shrink the region; at convergence raise μ while
//! constraints remain violated. Optional further starts within the time budget.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use apprentice_robot::Robot;

use crate::cost::{add_hessian, CostRow};
use crate::layout::Piece;
use crate::problem::{Evaluation, Problem, Workspace};
use crate::qp::{self, QpData, SubproblemSolver};
use crate::{PlanError, Stopwatch};
use apprentice_contract::{Plan, PlanRequest, Report, SqpIteration, Status};

const ACCEPT_RATIO: f64 = 0.1;
const SHRINK: f64 = 0.3;
const GROW: f64 = 2.0;
const MIN_TRUST: f64 = 1e-7;
const MAX_TRUST: f64 = 1.0;
/// Converged at this penalty: predicted merit decrease below this fraction of the merit. Once
/// feasible only the cost's last digits remain; while violated the penalty is raised next, so
/// they are not worth subproblems either (1e-8 there cost 5-8 QPs per raise on the bench's IK
/// sets, with the same plans).
const IMPROVE_REL: f64 = 1e-6;
const IMPROVE_ABS: f64 = 1e-11;

struct StartResult {
    x: Vec<f64>,
    status: Status,
    violation: f64,
    cost: f64,
}

fn total_violation(p: &[Piece]) -> f64 {
    p.iter().map(Piece::violation).sum()
}

fn max_violation(p: &[Piece]) -> f64 {
    p.iter().map(Piece::violation).fold(0.0, f64::max)
}

struct Counters {
    qp_solves: usize,
    penalty_raises: usize,
    history: Vec<SqpIteration>,
}

/// What every start of one plan shares.
struct Run<'a> {
    prob: &'a Problem<'a>,
    req: &'a PlanRequest,
    clock: &'a dyn Stopwatch,
    solver: SubproblemSolver,
}

fn run_start(
    run: &Run,
    x0: Vec<f64>,
    start_no: usize,
    ws: &mut Workspace,
    ctr: &mut Counters,
) -> Result<StartResult, PlanError> {
    let Run {
        prob,
        req,
        clock,
        solver,
    } = *run;
    let o = &req.options;
    let hess0 = prob.cost.hessian();
    let mut x = x0;
    let Evaluation {
        mut pieces,
        cost_rows: mut nl,
        ..
    } = prob.evaluate(&x, ws, false)?;
    let mut mu = o.penalty;
    let mut delta = o.trust_radius;
    let qp_budget = ctr.qp_solves + o.max_qp_solves;
    let mut memory = qp::Memory::default();
    let finish = |x: Vec<f64>, pieces: &[Piece], nl: &[CostRow], status: Status| StartResult {
        violation: max_violation(pieces),
        cost: prob.cost.value(&x, nl),
        x,
        status,
    };
    loop {
        // Inner loop at fixed penalty.
        let mut merit = prob.cost.value(&x, &nl) + mu * total_violation(&pieces);
        'sqp: loop {
            let grad = prob.cost.gradient(&x, &nl);
            let hess_nl;
            let hess = if nl.is_empty() {
                &hess0
            } else {
                let mut h = hess0.clone();
                add_hessian(&nl, &mut h);
                hess_nl = h;
                &hess_nl
            };
            loop {
                if clock.elapsed_s() >= o.time_budget_s {
                    return Ok(finish(x, &pieces, &nl, Status::Timeout));
                }
                if ctr.qp_solves >= qp_budget {
                    return Ok(finish(x, &pieces, &nl, Status::IterationLimit));
                }
                ctr.qp_solves += 1;
                let step = qp::solve(
                    &QpData {
                        problem: prob,
                        hessian: hess,
                        x: &x,
                        grad: &grad,
                        pieces: &pieces,
                        trust_radius: delta,
                        penalty: mu,
                        time_limit_s: o.time_budget_s - clock.elapsed_s(),
                        solver,
                    },
                    &mut memory,
                );
                let Some(dx) = step else {
                    delta *= SHRINK;
                    if delta < MIN_TRUST {
                        break 'sqp;
                    }
                    continue;
                };
                let quad: f64 = hess
                    .iter()
                    .map(|(&(i, j), &h)| {
                        if i == j {
                            0.5 * h * dx[i] * dx[i]
                        } else {
                            h * dx[i] * dx[j]
                        }
                    })
                    .sum();
                let lin: f64 = grad.iter().zip(&dx).map(|(g, d)| g * d).sum();
                let model = prob.cost.value(&x, &nl)
                    + lin
                    + quad
                    + mu * pieces.iter().map(|p| p.model_violation(&dx)).sum::<f64>();
                let predicted = merit - model;
                // Converged: nothing left to gain at this penalty.
                if predicted < IMPROVE_ABS + IMPROVE_REL * merit.abs() {
                    break 'sqp;
                }
                let mut xn: Vec<f64> = x.iter().zip(&dx).map(|(a, b)| a + b).collect();
                for (v, (_, j)) in prob.layout.q_vars.iter().enumerate() {
                    xn[v] = xn[v].clamp(prob.lo[*j], prob.hi[*j]);
                }
                let Evaluation {
                    pieces: pn,
                    cost_rows: nln,
                    ..
                } = prob.evaluate(&xn, ws, false)?;
                let cost_n = prob.cost.value(&xn, &nln);
                let merit_n = cost_n + mu * total_violation(&pn);
                let ratio = (merit - merit_n) / predicted;
                let accepted = ratio > ACCEPT_RATIO;
                ctr.history.push(SqpIteration {
                    start: start_no,
                    qp: ctr.qp_solves,
                    merit: merit_n,
                    cost: cost_n,
                    violation: max_violation(&pn),
                    trust_radius: delta,
                    penalty: mu,
                    ratio,
                    accepted,
                });
                if accepted {
                    x = xn;
                    pieces = pn;
                    nl = nln;
                    merit = merit_n;
                    if ratio > 0.75 {
                        delta = (delta * GROW).min(MAX_TRUST);
                    }
                    break;
                }
                delta *= SHRINK;
                if delta < MIN_TRUST {
                    break 'sqp;
                }
            }
        }
        if max_violation(&pieces) <= o.feasibility_tol {
            return Ok(finish(x, &pieces, &nl, Status::Solved));
        }
        if mu * o.penalty_factor > o.max_penalty * (1.0 + 1e-12) {
            return Ok(finish(
                x,
                &pieces,
                &nl,
                Status::Infeasible {
                    violated: Vec::new(),
                },
            ));
        }
        mu *= o.penalty_factor;
        ctr.penalty_raises += 1;
        // The radius grown while converging (up to 1) overshoots at the new penalty: the
        // first two or three steps after a raise were rejected. Back to at most the initial.
        delta = delta.min(o.trust_radius).max(o.trust_radius * 0.1);
    }
}

/// A seed trajectory for start `i` (0: the start configuration at every knot; later: a ramp
/// towards a random configuration, clamped to the limits and, when bounded, to the velocities).
fn seed(prob: &Problem, i: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let l = &prob.layout;
    let mut traj = vec![l.start.clone(); l.knots];
    if i > 0 {
        let target: Vec<f64> = (0..l.n)
            .map(|j| {
                let (lo, hi) = (prob.lo[j], prob.hi[j]);
                if lo.is_finite() && hi.is_finite() {
                    rng.gen_range(lo..=hi)
                } else {
                    l.start[j] + rng.gen_range(-0.05..=0.05)
                }
            })
            .collect();
        for (kk, q) in traj.iter_mut().enumerate().skip(1) {
            let s = kk as f64 / (l.knots - 1) as f64;
            for j in 0..l.n {
                let mut d = s * 0.5 * (target[j] - l.start[j]);
                if prob.velocity_bounded {
                    let lim = 0.9 * prob.vmax[j] * prob.dt * kk as f64;
                    d = d.clamp(-lim, lim);
                }
                q[j] = (l.start[j] + d).clamp(prob.lo[j], prob.hi[j]);
            }
        }
    }
    let thetas: Vec<f64> = l
        .free_angles()
        .map(|free| {
            if free && i > 0 {
                rng.gen_range(-3.1..3.1)
            } else {
                0.0
            }
        })
        .collect();
    l.vars_of(&traj, &thetas)
}

/// Solves one request on `robot`. `Err` only when the request is malformed; every solver outcome
/// is a [`Status`] with the report.
pub fn plan(robot: &Robot, req: &PlanRequest, clock: &dyn Stopwatch) -> Result<Plan, PlanError> {
    plan_with(robot, req, clock, SubproblemSolver::Auto)
}

/// [`plan`] with the subproblems solved by `solver` (the bench compares them).
pub fn plan_with(
    robot: &Robot,
    req: &PlanRequest,
    clock: &dyn Stopwatch,
    solver: SubproblemSolver,
) -> Result<Plan, PlanError> {
    let margin = req.options.joint_limit_margin;
    let first = plan_once(robot, req, clock, solver)?;
    // Out of reach by the bound: the joint limits play no part in it.
    let certified = first.report.starts == 0;
    if margin == 0.0 || first.status.is_solved() || certified {
        return Ok(first);
    }
    // Without the margin (a goal that needs a joint near its limit, e.g. the door pulled open
    // with the elbow bent to 2.05 of its 2.09 rad).
    let mut bare = req.clone();
    bare.options.joint_limit_margin = 0.0;
    let second = plan_once(robot, &bare, clock, solver)?;
    log::debug!(
        "not solved {margin} rad inside the joint limits; without the margin: {}",
        if second.status.is_solved() {
            "solved"
        } else {
            "not solved either"
        }
    );
    Ok(second)
}

/// The answer to a request with a target out of reach ([`crate::reach`]): no start runs; the
/// trajectory stays at the start, whose residuals are the report's; `Infeasible` names the
/// targets, each with the distance it is at least missed by and why.
fn unreachable(
    robot: &Robot,
    req: &PlanRequest,
    prob: &Problem,
    ws: &mut Workspace,
) -> Result<Plan, PlanError> {
    let x = seed(prob, 0, &mut ChaCha8Rng::seed_from_u64(req.options.seed));
    let Evaluation {
        report: residuals,
        cost_rows,
        ..
    } = prob.evaluate(&x, ws, true)?;
    Ok(Plan {
        status: Status::Infeasible {
            violated: prob.unreachable.clone(),
        },
        joint_names: robot.model.dofs().iter().map(|d| d.name.clone()).collect(),
        q: prob.layout.trajectory(&x),
        t: (0..prob.layout.knots).map(|k| k as f64 * prob.dt).collect(),
        report: Report {
            max_position_m: residuals.iter().map(|r| r.position_m).fold(0.0, f64::max),
            max_rotation_rad: residuals.iter().map(|r| r.rotation_rad).fold(0.0, f64::max),
            cost: prob.cost.value(&x, &cost_rows),
            residuals,
            starts: 0,
            qp_solves: 0,
            penalty_raises: 0,
            seed: req.options.seed,
            history: Vec::new(),
        },
    })
}

/// [`plan`] with the request's joint-limit margin as it is.
fn plan_once(
    robot: &Robot,
    req: &PlanRequest,
    clock: &dyn Stopwatch,
    solver: SubproblemSolver,
) -> Result<Plan, PlanError> {
    let prob = Problem::new(robot, req)?;
    let mut ws = Workspace::new(robot);
    if !prob.unreachable.is_empty() {
        return unreachable(robot, req, &prob, &mut ws);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(req.options.seed);
    let mut ctr = Counters {
        qp_solves: 0,
        penalty_raises: 0,
        history: Vec::new(),
    };
    let mut best: Option<StartResult> = None;
    let run = Run {
        prob: &prob,
        req,
        clock,
        solver,
    };
    let starts = req.options.max_starts.max(1);
    let mut used = 0;
    for i in 0..starts {
        if i > 0 && clock.elapsed_s() >= req.options.time_budget_s {
            break;
        }
        used += 1;
        let x0 = seed(&prob, i, &mut rng);
        let r = run_start(&run, x0, i, &mut ws, &mut ctr)?;
        let better = match &best {
            None => true,
            Some(b) => {
                (r.status.is_solved() && !b.status.is_solved())
                    || (r.status.is_solved() == b.status.is_solved()
                        && (r.violation, r.cost) < (b.violation, b.cost))
            }
        };
        let solved = r.status.is_solved();
        if better {
            best = Some(r);
        }
        if solved {
            break;
        }
    }
    let Some(best) = best else {
        return Err(PlanError::Invalid {
            field: "options.max_starts".into(),
            reason: "no start ran".into(),
        });
    };
    let residuals = prob.evaluate(&best.x, &mut ws, true)?.report;
    let status = match best.status {
        Status::Infeasible { .. } => {
            let mut violated: Vec<_> = residuals.iter().filter(|r| !r.satisfied).cloned().collect();
            violated.sort_by(|a, b| {
                (b.position_m + b.rotation_rad).total_cmp(&(a.position_m + a.rotation_rad))
            });
            Status::Infeasible { violated }
        }
        s => s,
    };
    let report = Report {
        max_position_m: residuals.iter().map(|r| r.position_m).fold(0.0, f64::max),
        max_rotation_rad: residuals.iter().map(|r| r.rotation_rad).fold(0.0, f64::max),
        residuals,
        cost: best.cost,
        starts: used,
        qp_solves: ctr.qp_solves,
        penalty_raises: ctr.penalty_raises,
        seed: req.options.seed,
        history: ctr.history,
    };
    Ok(Plan {
        status,
        joint_names: robot.model.dofs().iter().map(|d| d.name.clone()).collect(),
        q: prob.layout.trajectory(&best.x),
        t: (0..prob.layout.knots).map(|k| k as f64 * prob.dt).collect(),
        report,
    })
}
