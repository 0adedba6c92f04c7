//! The convex subproblem of one SQP step:
//!
//! ```text
//! min_{dx, s}  ½ dxᵀ H dx + ∇f(x)ᵀ dx + μ Σ s
//! s.t.  g_i + ∇g_iᵀ dx <= s_i                    (linearised inequalities)
//!       ‖v_c + J_c dx‖ <= tol_c + s_c              (linearised cones: a second-order cone each)
//!       s >= 0,  max(-Δ, lo - x) <= dx <= min(Δ, hi - x),  |Δq between knots| <= v_max dt
//! ```
//!
//! solved by one of two methods ([`SubproblemSolver`]):
//!
//! - **Clarabel** (interior point): one sparse problem over all knots (H is banded by the knot
//!   coupling of the cost), the cones as second-order cones.
//! - **the dense dual active-set method** of `apprentice-qp` (Goldfarb-Idnani), for small
//!   subproblems (at most [`DENSE_MAX_COLUMNS`] columns: every two-knot IK request of one arm):
//!   each cone `‖w‖ <= tol + s` (`w = v + J dx`) by Newton's method on its linearisation: the
//!   outer box `|w_i| <= tol + s` and the plane tangent at the origin's `v/‖v‖`, then rounds
//!   of: solve; move each cone's plane to the tangent at the answer's `w/‖w‖` and put the cone's
//!   curvature `ν Jᵀ(I - d dᵀ)J/‖w‖` (`ν` its multiplier), centred at the answer, into the
//!   objective; until every cone's `w` is inside its ball to [`CUT_TOL`] (a thousandth of the
//!   iterate's worst violation while that is larger, at most 1e-5). Each round is warm
//!   started from the last one's active set. The first round takes the curvature with the
//!   multiplier of the previous SQP iteration's subproblem ([`Memory`]). Kept planes (Kelley's
//!   cutting planes) gained a constant factor per round: 30-37 rounds on a pose IK against 2-7.
//!   The slacks get a small curvature `½ ε μ s²` (ε = [`SLACK_CURVATURE`]) so that the QP is
//!   strictly convex, as the method needs: its derivative at `s = 0` is `μ`, so a solution that
//!   needs no slack is the l1 penalty's (the penalty stays exact), and a violated row's slack
//!   costs at most `ε s / 2` more than with the l1 penalty alone. When the method fails (it
//!   should not: the slacks make every subproblem feasible), Clarabel solves the subproblem.
//!
//! Why the second method: callgrind put 91 % of a pose IK's instructions in Clarabel, about
//! 1.2 M per subproblem of 7 coordinates (services/planner/README.md); the active-set solve of
//! the same subproblem takes a few thousand.

use std::collections::BTreeMap;

use apprentice_qp::ActiveSet;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;

use crate::layout::Piece;
use crate::problem::Problem;

/// Which method solves the SQP's subproblems ([`crate::plan_with`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SubproblemSolver {
    /// The dense active-set method when the subproblem has at most [`DENSE_MAX_COLUMNS`]
    /// columns (variables and slacks), Clarabel otherwise (the default).
    #[default]
    Auto,
    /// Clarabel for every subproblem (the planner before the active-set method; the bench's
    /// second line).
    Clarabel,
    /// The dense active-set method for every subproblem (falls back to Clarabel only when it
    /// fails).
    ActiveSet,
}

/// Columns (variables + slacks) up to which [`SubproblemSolver::Auto`] takes the dense method:
/// its Cholesky factor costs n³/3 and each added row n², against Clarabel's sparse
/// factorisations, which win on the larger, banded problems (measured in the planner bench).
pub const DENSE_MAX_COLUMNS: usize = 32;

/// A cone's linearised `‖v + J dx‖` may exceed `tol + s` by this (metres or radians) in the
/// dense method's answer (the planner's feasibility tolerance is 1e-7; with 1e-11 the IK sets
/// took about 6 rounds per subproblem against 3.9, the same plans).
pub const CUT_TOL: f64 = 1e-9;

/// Newton rounds per subproblem at most (the IK sets take 2-7).
const MAX_CUT_ROUNDS: usize = 40;

/// The slacks' curvature in the dense method, relative to the penalty `μ`.
pub const SLACK_CURVATURE: f64 = 1e-3;

pub(crate) struct QpData<'a> {
    pub problem: &'a Problem<'a>,
    pub hessian: &'a BTreeMap<(usize, usize), f64>,
    pub x: &'a [f64],
    pub grad: &'a [f64],
    pub pieces: &'a [Piece],
    pub trust_radius: f64,
    pub penalty: f64,
    pub time_limit_s: f64,
    pub solver: SubproblemSolver,
}

/// A row `a · z <= b` over the columns (variables, then one slack per piece).
type Row = (Vec<(usize, f64)>, f64);

/// What one start's subproblems hand to the next one: per cone (in piece order), its multiplier
/// in the last subproblem, so that the next one's first round already has the cone's curvature
/// (the linearisation moves little between SQP iterations). Only a first guess: when the pieces
/// change between iterations it may belong to another cone, and the rounds correct it.
#[derive(Debug, Default)]
pub(crate) struct Memory {
    multipliers: Vec<f64>,
}

/// The step `dx`, or None when the subproblem was not solved.
pub(crate) fn solve(d: &QpData, mem: &mut Memory) -> Option<Vec<f64>> {
    let ncol = d.problem.layout.nvar + d.pieces.len();
    let dense = match d.solver {
        SubproblemSolver::Auto => ncol <= DENSE_MAX_COLUMNS,
        SubproblemSolver::Clarabel => false,
        SubproblemSolver::ActiveSet => true,
    };
    let rows = linear_rows(d);
    if dense {
        if let Some(dx) = solve_dense(d, &rows, mem) {
            return Some(dx);
        }
        log::debug!("active-set subproblem failed; Clarabel solves it");
    }
    solve_clarabel(d, &rows)
}

/// Every linear row: box (trust region and joint limits), velocity bounds between knots, the
/// linearised inequalities with their slacks, and the slacks' signs.
fn linear_rows(d: &QpData) -> Vec<Row> {
    let p = d.problem;
    let l = &p.layout;
    let nv = l.nvar;
    let mut rows: Vec<Row> = Vec::new();
    for v in 0..nv {
        let (mut lo, mut hi) = (-d.trust_radius, d.trust_radius);
        // q variables come first, free goal angles after them.
        if let Some(&(_, j)) = l.q_vars.get(v) {
            lo = lo.max(p.lo[j] - d.x[v]);
            hi = hi.min(p.hi[j] - d.x[v]);
        }
        rows.push((vec![(v, 1.0)], hi.max(0.0)));
        rows.push((vec![(v, -1.0)], (-lo).max(0.0)));
    }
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
                    let mut r = Vec::with_capacity(2);
                    if let Some(v) = c {
                        r.push((v, sign));
                    }
                    if let Some(v) = a {
                        r.push((v, -sign));
                    }
                    rows.push((r, (lim - sign * (qc - qa)).max(0.0)));
                }
            }
        }
    }
    for (s, pc) in d.pieces.iter().enumerate() {
        if let Piece::Ineq { g, grad } = pc {
            let mut r = grad.clone();
            r.push((l.slack(s), -1.0));
            rows.push((r, -g));
        }
    }
    for s in 0..d.pieces.len() {
        rows.push((vec![(l.slack(s), -1.0)], 0.0));
    }
    rows
}

fn solve_clarabel(d: &QpData, rows: &[Row]) -> Option<Vec<f64>> {
    let l = &d.problem.layout;
    let nv = l.nvar;
    let ncol = nv + d.pieces.len();
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for (&(i, j), &v) in d.hessian {
        pi.push(i);
        pj.push(j);
        pv.push(v);
    }
    let mut q = d.grad.to_vec();
    q.extend(std::iter::repeat_n(d.penalty, d.pieces.len()));
    // Rows of A z + s = b: first the nonnegative block, then one SOC per cone.
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    for (r, (a, rhs)) in rows.iter().enumerate() {
        for &(c, v) in a {
            ai.push(r);
            aj.push(c);
            av.push(v);
        }
        b.push(*rhs);
    }
    let mut row = rows.len();
    let mut cones = vec![SupportedConeT::NonnegativeConeT(row)];
    for (s, pc) in d.pieces.iter().enumerate() {
        if let Piece::Cone { tol, v, rows } = pc {
            ai.push(row);
            aj.push(l.slack(s));
            av.push(-1.0);
            b.push(*tol);
            row += 1;
            for (vi, r) in v.iter().zip(rows) {
                for (c, a) in r {
                    ai.push(row);
                    aj.push(*c);
                    av.push(-a);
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

/// One cone of the dense method: its slack's column, tolerance, value and Jacobian rows.
struct DenseCone<'a> {
    slack: usize,
    tol: f64,
    v: &'a [f64],
    rows: &'a [Vec<(usize, f64)>],
}

impl DenseCone<'_> {
    /// `w = v + J dx` at the columns `z`.
    fn w(&self, z: &[f64]) -> Vec<f64> {
        self.v
            .iter()
            .zip(self.rows)
            .map(|(vi, r)| vi + r.iter().map(|(c, a)| a * z[*c]).sum::<f64>())
            .collect()
    }

    /// The plane `dᵀ(v + J dx) <= tol + s` (`d` a unit vector) as a row `a·z >= b` of the
    /// active-set method: `-(dᵀJ) dx + s >= dᵀv - tol`.
    fn cut(&self, dir: &[f64], ncol: usize, c: &mut Vec<f64>, b: &mut Vec<f64>) {
        let start = c.len();
        c.resize(start + ncol, 0.0);
        b.push(0.0);
        self.cut_into(dir, &mut c[start..], b.last_mut().unwrap_or(&mut 0.0));
    }

    /// [`DenseCone::cut`] written over an existing row and right-hand side.
    fn cut_into(&self, dir: &[f64], row: &mut [f64], rhs: &mut f64) {
        row.fill(0.0);
        for (di, r) in dir.iter().zip(self.rows) {
            for &(col, a) in r {
                row[col] -= di * a;
            }
        }
        row[self.slack] += 1.0;
        *rhs = dir.iter().zip(self.v).map(|(di, vi)| di * vi).sum::<f64>() - self.tol;
    }
}

fn solve_dense(d: &QpData, rows: &[Row], mem: &mut Memory) -> Option<Vec<f64>> {
    let l = &d.problem.layout;
    let nv = l.nvar;
    let ncol = nv + d.pieces.len();
    // The objective, dense; a tiny ridge keeps a coordinate the cost does not see (a free goal
    // angle without attraction) strictly convex, as the method needs (the trust region bounds
    // it in any case).
    let mut p = DMatrix::<f64>::zeros(ncol, ncol);
    for (&(i, j), &v) in d.hessian {
        p[(i, j)] += v;
        if i != j {
            p[(j, i)] += v;
        }
    }
    let hmax = (0..nv).map(|i| p[(i, i)].abs()).fold(1.0, f64::max);
    for i in 0..nv {
        p[(i, i)] += 1e-10 * hmax;
    }
    let mut q = d.grad.to_vec();
    for s in nv..ncol {
        p[(s, s)] = SLACK_CURVATURE * d.penalty;
        q.push(d.penalty);
    }
    let cones: Vec<DenseCone> = d
        .pieces
        .iter()
        .enumerate()
        .filter_map(|(s, pc)| match pc {
            Piece::Cone { tol, v, rows } => Some(DenseCone {
                slack: l.slack(s),
                tol: *tol,
                v,
                rows,
            }),
            Piece::Ineq { .. } => None,
        })
        .collect();
    // Rows `a·z >= b`: the linear rows negated.
    let mut c = Vec::with_capacity((rows.len() + 8 * cones.len()) * ncol);
    let mut b = Vec::with_capacity(rows.len() + 8 * cones.len());
    for (a, rhs) in rows {
        let start = c.len();
        c.resize(start + ncol, 0.0);
        for &(col, v) in a {
            c[start + col] -= v;
        }
        b.push(-rhs);
    }
    // Far from feasible the subproblem's step is one of many and need not be exact: the cones
    // to a thousandth of the current worst violation, down to CUT_TOL (the ratio test uses
    // the exact model either way; 14-15 % fewer instructions on the IK sets, the same plans).
    let worst = d.pieces.iter().map(Piece::violation).fold(0.0, f64::max);
    let cut_tol = (1e-3 * worst).clamp(CUT_TOL, 1e-5);
    let (z, _) = cone_qp(p, q, c, b, &cones, mem, cut_tol)?;
    Some(z[..nv].to_vec())
}

/// Rounds and active-set steps of one [`cone_qp`] solve.
#[derive(Debug, Clone, Copy, Default)]
struct ConeQpStats {
    rounds: usize,
    steps: u32,
}

/// `min ½ zᵀ P z + qᵀ z` s.t. `c z >= b` (row-major rows) and the cones, by the active-set
/// method and Newton rounds on the cones (the module's text): the answer and the rounds taken.
/// `ν`, a cone's multiplier, is the sum of its planes' multipliers.
fn cone_qp(
    p: DMatrix<f64>,
    q: Vec<f64>,
    mut c: Vec<f64>,
    mut b: Vec<f64>,
    cones: &[DenseCone],
    mem: &mut Memory,
    cut_tol: f64,
) -> Option<(Vec<f64>, ConeQpStats)> {
    let ncol = q.len();
    // The cone of each row (None: a linear row), and each cone's moving plane: the row that
    // holds its linearisation at the current answer, rewritten every round (the planes of
    // earlier rounds, kept, would meet the current one in a corner outside the ball that
    // holds the answer back: Kelley's method's constant factor per round).
    let mut owner: Vec<Option<usize>> = vec![None; b.len()];
    let mut slot = vec![usize::MAX; cones.len()];
    let mut p0 = p.clone();
    let mut q0 = q.clone();
    for (ci, cone) in cones.iter().enumerate() {
        let k = cone.v.len();
        let mut dir = vec![0.0; k];
        for i in 0..k {
            for sign in [1.0, -1.0] {
                dir.fill(0.0);
                dir[i] = sign;
                cone.cut(&dir, ncol, &mut c, &mut b);
                owner.push(Some(ci));
            }
        }
        let nrm = norm(cone.v);
        if nrm > 0.0 {
            // The cone's linearisation at the subproblem's origin, with the curvature of the
            // last subproblem's multiplier.
            let dir: Vec<f64> = cone.v.iter().map(|x| x / nrm).collect();
            slot[ci] = b.len();
            cone.cut(&dir, ncol, &mut c, &mut b);
            owner.push(Some(ci));
            if let Some(&nu) = mem.multipliers.get(ci).filter(|nu| **nu > 0.0) {
                add_cone_curvature(cone, &dir, nrm, nu, p0.as_mut_slice(), &mut q0, None);
            }
        }
    }
    let capacity = b.len() + cones.len();
    let mut solver = ActiveSet::new(&p0, &q0, capacity).ok()?;
    solver.warm = true;
    let mut stats = ConeQpStats::default();
    let mut nus = vec![0.0; cones.len()];
    for _ in 0..=MAX_CUT_ROUNDS {
        stats.rounds += 1;
        let r = solver.solve(&c, &b, 0);
        stats.steps += solver.steps;
        r.ok()?;
        let z = solver.x.clone();
        let mut added = false;
        let mut pn = p.clone();
        let mut qn = q.clone();
        for (ci, cone) in cones.iter().enumerate() {
            let w = cone.w(&z);
            let nrm = norm(&w);
            let nu: f64 = owner
                .iter()
                .enumerate()
                .filter(|(_, o)| **o == Some(ci))
                .map(|(i, _)| solver.lambda[i])
                .sum();
            nus[ci] = nu;
            if nrm == 0.0 {
                continue;
            }
            // Every cone moves its plane and gives its curvature, the satisfied ones too (left
            // out, a satisfied cone's answer moves off its ball in the next round).
            added |= nrm - cone.tol - z[cone.slack] > cut_tol;
            let dir: Vec<f64> = w.iter().map(|x| x / nrm).collect();
            if slot[ci] == usize::MAX {
                slot[ci] = b.len();
                cone.cut(&dir, ncol, &mut c, &mut b);
                owner.push(Some(ci));
            } else {
                let r = slot[ci];
                cone.cut_into(&dir, &mut c[r * ncol..(r + 1) * ncol], &mut b[r]);
            }
            if nu > 0.0 {
                add_cone_curvature(cone, &dir, nrm, nu, pn.as_mut_slice(), &mut qn, Some(&z));
            }
        }
        if !added {
            break;
        }
        solver.set_objective(pn.as_slice(), &qn).ok()?;
    }
    mem.multipliers = nus;
    // Rounds exhausted: the last answer, its cones outside by more than CUT_TOL (the SQP's
    // ratio test judges the step by the true merit either way).
    Some((solver.x.clone(), stats))
}

/// Adds the curvature of `ν ‖v + J z‖` at `w = v + J z₀ = ‖w‖ d`, `M = ν Jᵀ (I - d dᵀ) J / ‖w‖
/// = (ν/‖w‖) (JᵀJ - u uᵀ)` with `u = Jᵀd`, to the column-major `ncol x ncol` matrix `p`, and
/// `-M z₀` to `q` (the term `½ (z - z₀)ᵀ M (z - z₀)`, centred at the current answer; `z₀ = 0`
/// leaves `q`). The rows of `J` are sparse: a knot's coordinates and its goal's angle.
fn add_cone_curvature(
    cone: &DenseCone,
    dir: &[f64],
    wnorm: f64,
    nu: f64,
    p: &mut [f64],
    q: &mut [f64],
    z0: Option<&[f64]>,
) {
    let ncol = q.len();
    let f = nu / wnorm;
    let mut u: Vec<(usize, f64)> = Vec::new();
    for (row, di) in cone.rows.iter().zip(dir) {
        for &(i, a) in row {
            for &(j, bv) in row {
                p[j * ncol + i] += f * a * bv;
            }
            match u.iter_mut().find(|(c, _)| *c == i) {
                Some((_, v)) => *v += a * di,
                None => u.push((i, a * di)),
            }
        }
    }
    for &(i, ui) in &u {
        for &(j, uj) in &u {
            p[j * ncol + i] -= f * ui * uj;
        }
    }
    if let Some(z) = z0 {
        // M z = f (Jᵀ (J z) - u (uᵀ z)).
        for row in cone.rows {
            let jz: f64 = row.iter().map(|&(c, a)| a * z[c]).sum();
            for &(c, a) in row {
                q[c] -= f * a * jz;
            }
        }
        let uz: f64 = u.iter().map(|&(c, ui)| ui * z[c]).sum();
        for &(c, ui) in &u {
            q[c] += f * ui * uz;
        }
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The projection of `a` onto the ball of radius `r` about `-v` in the coordinates `x`
    /// (`‖v + x‖ <= r`), with a slack at a high penalty: the answer to 1e-10, in a few rounds.
    #[test]
    fn a_projection_onto_a_ball_converges_in_a_few_rounds() {
        for (a, v, r) in [
            ([3.0, 0.0, 1.0], [0.0, 0.0, 0.0], 1.0),
            ([0.2, -0.7, 0.4], [0.1, 0.0, -0.05], 5e-4),
            ([1e-3, 2e-3, -1e-3], [0.0, 0.0, 0.0], 5e-4),
        ] {
            let n = 4;
            let mut p = DMatrix::<f64>::identity(n, n);
            p[(3, 3)] = SLACK_CURVATURE * 1e4;
            let q = vec![-a[0], -a[1], -a[2], 1e4];
            // s >= 0.
            let c = vec![0.0, 0.0, 0.0, 1.0];
            let b = vec![0.0];
            let rows: Vec<Vec<(usize, f64)>> = (0..3).map(|i| vec![(i, 1.0)]).collect();
            let cone = DenseCone {
                slack: 3,
                tol: r,
                v: &v,
                rows: &rows,
            };
            let (z, st) = cone_qp(p, q, c, b, &[cone], &mut Memory::default(), CUT_TOL).unwrap();
            // The exact answer x* = -v + r (a + v)/‖a + v‖: the answer is inside the ball to
            // CUT_TOL and its objective ½‖x‖² - aᵀx within 1e-9 of x*'s (Newton's last step
            // leaves an error along the sphere of the order of the root of the radial one).
            let av: Vec<f64> = (0..3).map(|i| a[i] + v[i]).collect();
            let nav = norm(&av);
            let xs: Vec<f64> = (0..3).map(|i| -v[i] + r * av[i] / nav).collect();
            let f = |x: &[f64]| (0..3).map(|i| 0.5 * x[i] * x[i] - a[i] * x[i]).sum::<f64>();
            let radial = norm(&[z[0] + v[0], z[1] + v[1], z[2] + v[2]]) - r;
            assert!(
                radial <= CUT_TOL,
                "{a:?} {v:?} {r}: outside by {radial:e} ({st:?})"
            );
            let gap = f(&z[..3]) - f(&xs);
            assert!(
                gap.abs() < 1e-9 * (1.0 + f(&xs).abs()),
                "{a:?} {v:?} {r}: objective off by {gap:e} ({st:?})"
            );
            assert!(z[3].abs() < 1e-12, "slack {}", z[3]);
            assert!(st.rounds <= 6, "{st:?}");
        }
    }
}
