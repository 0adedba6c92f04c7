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

/// The step `dx`, or None when Clarabel did not solve the subproblem.
pub(crate) fn solve(d: &QpData) -> Option<Vec<f64>> {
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
    for (s, pc) in d.pieces.iter().enumerate() {
        if let Piece::Ineq { g, grad } = pc {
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
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Some(solver.solution.x.get(..nv)?.to_vec())
        }
        _ => None,
    }
}
