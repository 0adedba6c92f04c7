//! The constraints' curvature in the subproblem's Hessian: `Σ_r w_r ∇²c_r(x)` over the rows
//! `c_r` of the linearised pieces (an inequality's `g`, a cone's `v`), weighted by the last
//! subproblem's multipliers ([`crate::qp::Step::weights`]), i.e. the Lagrangian's Hessian less the
//! cost's. Without it the subproblem has the cost's curvature but not the constraints', and the
//! SQP creeps along a curved constraint (a pose target's sphere of reach) at ratios of 0.3-0.5.
//!
//! By forward differences of the weighted gradient `Σ w_r ∇c_r`, which the pieces carry: a piece
//! of a term at one knot depends on that knot's coordinates only, so moving coordinate `j` at
//! every knot at once gives column `j` of every knot's block (n evaluations, whatever the number
//! of knots). Each knot's block is then projected onto the positive semidefinite cone (negative
//! eigenvalues set to 0) so the subproblem stays convex. Left out (their curvature stays out of
//! the model, as before): the collision pieces (they span two knots and change in number
//! between iterates), the goal's free angle `θ`.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, SymmetricEigen};

use crate::layout::Piece;
use crate::problem::{Evaluation, Problem, Workspace};
use crate::PlanError;

/// Forward-difference step (rad): the pieces' Jacobians are exact, so the error is the step times
/// the third derivative of FK (order 1) plus rounding (1e-16 / step).
const STEP: f64 = 1e-6;

/// `Σ_r w_r ∇c_r` over `pieces`, dense over the `nvar` variables.
fn weighted_gradient(pieces: &[Piece], weights: &[Vec<f64>], nvar: usize) -> Vec<f64> {
    let mut g = vec![0.0; nvar];
    for (p, w) in pieces.iter().zip(weights) {
        match p {
            Piece::Ineq { grad, .. } => {
                for (v, a) in grad {
                    g[*v] += w[0] * a;
                }
            }
            Piece::Cone { rows, .. } => {
                for (row, wr) in rows.iter().zip(w) {
                    for (v, a) in row {
                        g[*v] += wr * a;
                    }
                }
            }
        }
    }
    g
}

/// The curvature at `x` (where `ev` was evaluated) with the multipliers `weights` (one entry per
/// piece of `ev`), as upper-triangle entries over the coordinate variables; empty when every
/// local piece's multiplier is 0 or the pieces changed shape under the differences.
pub(crate) fn lagrangian(
    prob: &Problem,
    ws: &mut Workspace,
    x: &[f64],
    ev: &Evaluation,
    weights: &[Vec<f64>],
) -> Result<BTreeMap<(usize, usize), f64>, PlanError> {
    let mut out = BTreeMap::new();
    let local = ev.local_pieces;
    let l = &prob.layout;
    if weights.len() < local || weights[..local].iter().flatten().all(|w| *w == 0.0) {
        return Ok(out);
    }
    let nq = l.q_vars.len();
    let g0 = weighted_gradient(&ev.pieces[..local], &weights[..local], l.nvar);
    // d[v][c]: ∂²L/∂x_v∂x_c for v, c coordinates of the same knot.
    let mut d = DMatrix::<f64>::zeros(nq, nq);
    for j in 0..l.n {
        let mut xp = x.to_vec();
        let mut moved = false;
        for kk in 1..l.knots {
            if let Some(v) = l.var(kk, j) {
                xp[v] += STEP;
                moved = true;
            }
        }
        if !moved {
            continue;
        }
        let e = prob.evaluate(&xp, ws, false)?;
        if e.local_pieces != local {
            return Ok(BTreeMap::new());
        }
        let g1 = weighted_gradient(&e.pieces[..local], &weights[..local], l.nvar);
        for (v, (kk, _)) in l.q_vars.iter().enumerate() {
            if let Some(c) = l.var(*kk, j) {
                d[(v, c)] = (g1[v] - g0[v]) / STEP;
            }
        }
    }
    // Each knot's block (its coordinates are consecutive variables), symmetrised and clipped.
    let mut v0 = 0;
    while v0 < nq {
        let kk = l.q_vars[v0].0;
        let v1 = (v0..nq).find(|&v| l.q_vars[v].0 != kk).unwrap_or(nq);
        let m = v1 - v0;
        let b = d.view((v0, v0), (m, m));
        let sym = (&b + b.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        if eig.eigenvalues.iter().any(|e| *e > 0.0) {
            let clipped = eig.eigenvalues.map(|e| e.max(0.0));
            let psd = &eig.eigenvectors
                * DMatrix::from_diagonal(&clipped)
                * eig.eigenvectors.transpose();
            for r in 0..m {
                for c in r..m {
                    let h = psd[(r, c)];
                    if h != 0.0 {
                        out.insert((v0 + r, v0 + c), h);
                    }
                }
            }
        }
        v0 = v1;
    }
    Ok(out)
}
