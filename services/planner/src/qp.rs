//! The convex subproblem of one SQP step, solved by Clarabel:
//!
//! ```text
//! min_{dx, s}  ½ dxᵀ H dx + ∇f(x)ᵀ dx + μ Σ s
//! s.t.  g_i + ∇g_iᵀ dx <= s_i                    (linearised inequalities)
//!       ‖v_c + J_c dx‖ <= tol_c + s_c              (linearised cones: a second-order cone each)
//!       s >= 0,  max(-Δ, lo - x) <= dx <= min(Δ, hi - x),  |Δq between knots| <= v_max dt
//! ```
//!
//! one sparse problem over all knots (H is banded by the knot coupling of the cost).

use std::collections::BTreeMap;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::layout::Piece;
use crate::problem::Problem;

/// A slack above this is in use: the step leaves its piece violated.
const SLACK_IN_USE: f64 = 1e-9;

pub(crate) struct QpData<'a> {
    pub problem: &'a Problem<'a>,
    pub hessian: &'a BTreeMap<(usize, usize), f64>,
    pub x: &'a [f64],
    pub grad: &'a [f64],
    pub pieces: &'a [Piece],
    pub trust_radius: f64,
    pub penalty: f64,
    pub time_limit_s: f64,
}

/// A solved subproblem: the step and, per piece, the multipliers of its linearised rows as
/// weights on the piece's functions (the Lagrangian's `Σ w_r c_r(x)`): for an inequality
/// `g <= 0` its one multiplier (>= 0); for a cone `‖v‖ <= tol` the weight of each `v_r`, minus
/// the cone dual's vector part (`z_v = -z_0 v/‖v‖` at an active cone, so `Σ w_r v_r` has
/// gradient `z_0 ∇‖v‖`). [`crate::sqp`] weights the pieces' curvature with them.
pub(crate) struct Step {
    pub dx: Vec<f64>,
    pub weights: Vec<Vec<f64>>,
}

/// The step with its multipliers, or None when Clarabel did not solve the subproblem.
pub(crate) fn solve(d: &QpData) -> Option<Step> {
    let p = d.problem;
    let l = &p.layout;
    let nv = l.nvar;
    let ns = d.pieces.len();
    let ncol = nv + ns;
    // Objective.
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for (&(i, j), &v) in d.hessian {
        pi.push(i);
        pj.push(j);
        pv.push(v);
    }
    let mut q = d.grad.to_vec();
    q.extend(std::iter::repeat_n(d.penalty, ns));
    // Constraints: rows of A z + s = b, first the nonnegative block, then one SOC per cone.
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut row = 0usize;
    let mut push = |ai: &mut Vec<usize>, r: usize, c: usize, v: f64| {
        ai.push(r);
        aj.push(c);
        av.push(v);
    };
    // Box: trust region and joint limits.
    for v in 0..nv {
        let (mut lo, mut hi) = (-d.trust_radius, d.trust_radius);
        // q variables come first, free goal angles after them.
        if let Some(&(_, j)) = l.q_vars.get(v) {
            lo = lo.max(p.lo[j] - d.x[v]);
            hi = hi.min(p.hi[j] - d.x[v]);
        }
        push(&mut ai, row, v, 1.0);
        b.push(hi.max(0.0));
        row += 1;
        push(&mut ai, row, v, -1.0);
        b.push((-lo).max(0.0));
        row += 1;
    }
    // Velocity bounds between consecutive knots.
    if p.velocity_bounded {
        for kk in 0..l.knots - 1 {
            for j in 0..l.n {
                let a = l.var(kk, j);
                let c = l.var(kk + 1, j);
                if a.is_none() && c.is_none() {
                    continue;
                }
                let qa = a.map_or(l.start[j], |v| d.x[v]);
                let qc = c.map_or(l.start[j], |v| d.x[v]);
                let lim = p.vmax[j] * p.dt;
                if !lim.is_finite() {
                    continue;
                }
                for sign in [1.0, -1.0] {
                    if let Some(v) = c {
                        push(&mut ai, row, v, sign);
                    }
                    if let Some(v) = a {
                        push(&mut ai, row, v, -sign);
                    }
                    b.push((lim - sign * (qc - qa)).max(0.0));
                    row += 1;
                }
            }
        }
    }
    // Linearised inequalities with their slacks, and slack signs.
    // The first row of each piece (inequality: its row; cone: the row after its slack row).
    let mut first_row = vec![0usize; ns];
    for (s, pc) in d.pieces.iter().enumerate() {
        if let Piece::Ineq { g, grad } = pc {
            first_row[s] = row;
            for (v, a) in grad {
                push(&mut ai, row, *v, *a);
            }
            push(&mut ai, row, l.slack(s), -1.0);
            b.push(-g);
            row += 1;
        }
    }
    for s in 0..ns {
        push(&mut ai, row, l.slack(s), -1.0);
        b.push(0.0);
        row += 1;
    }
    let mut cones = vec![SupportedConeT::NonnegativeConeT(row)];
    for (s, pc) in d.pieces.iter().enumerate() {
        if let Piece::Cone { tol, v, rows } = pc {
            push(&mut ai, row, l.slack(s), -1.0);
            b.push(*tol);
            row += 1;
            first_row[s] = row;
            for (vi, r) in v.iter().zip(rows) {
                for (c, a) in r {
                    push(&mut ai, row, *c, -a);
                }
                b.push(*vi);
                row += 1;
            }
            cones.push(SupportedConeT::SecondOrderConeT(1 + v.len()));
        }
    }
    let pm = CscMatrix::new_from_triplets(ncol, ncol, pi, pj, pv);
    let am = CscMatrix::new_from_triplets(row, ncol, ai, aj, av);
    let settings = DefaultSettings {
        verbose: false,
        time_limit: d.time_limit_s.max(1e-3),
        max_iter: 100,
        equilibrate_enable: std::env::var("EQ").as_deref() != Ok("0"),
        presolve_enable: std::env::var("PRE").as_deref() != Ok("0"),
        iterative_refinement_max_iter: std::env::var("REF").ok().and_then(|v| v.parse().ok()).unwrap_or(10),
        iterative_refinement_reltol: std::env::var("RTOL").ok().and_then(|v| v.parse().ok()).unwrap_or(1e-13),
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let z = &solver.solution.z;
            let x = &solver.solution.x;
            let weights = d
                .pieces
                .iter()
                .zip(&first_row)
                .enumerate()
                .map(|(s, (pc, &r))| match pc {
                    // Not met by the step (its slack in use): its multiplier is the penalty's,
                    // not the constraint's.
                    _ if std::env::var("CURV").as_deref() == Ok("2") && x.get(l.slack(s)).is_none_or(|v| *v > SLACK_IN_USE) => {
                        vec![0.0; pc.rows()]
                    }
                    Piece::Ineq { .. } => z.get(r).map_or(vec![0.0], |w| vec![*w]),
                    Piece::Cone { v, .. } => {
                        (r..r + v.len()).map(|i| -z.get(i).copied().unwrap_or(0.0)).collect()
                    }
                })
                .collect();
            Some(Step {
                dx: solver.solution.x.get(..nv)?.to_vec(),
                weights,
            })
        }
        _ => None,
    }
}
