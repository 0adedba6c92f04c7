//! A dense dual active-set QP solver (Goldfarb and Idnani, "A numerically stable dual method for
//! solving strictly convex quadratic programs", Math. Programming 27, 1983) for the controller's
//! small per-tick QPs:
//!
//! ```text
//! min_x  ½ xᵀ P x + qᵀ x     P symmetric positive definite (fixed at construction)
//! s.t.   nᵢᵀ x  = bᵢ          i < meq
//!        nᵢᵀ x >= bᵢ          meq <= i < m
//! ```
//!
//! The method starts at the unconstrained minimum `-P⁻¹ q` and adds violated constraints one at a
//! time, keeping every iterate dual feasible (multipliers of the active inequalities >= 0) and
//! dropping an active inequality whose multiplier would turn negative; it ends when no constraint
//! is violated, so the answer is the exact optimum up to rounding (no tolerance on a duality gap).
//! It keeps `J = L⁻ᵀ Q` (`P = L Lᵀ`, `Q` orthogonal) and the upper triangular `R` with
//! `L⁻¹ N_active = Q [R; 0]`, updated by Givens rotations when a constraint is added or dropped:
//! `L` is factored once, each step costs O(n²).
//!
//! Warm start ([`ActiveSet::warm`], on in the controller): a solve first adds the previous
//! solve's active inequalities (the working set, by row index: the controller's rows keep their
//! positions across ticks) as full steps onto their hyperplanes, then drops, one at a time, the
//! one whose multiplier is most negative (moving to the minimum on the rest), until every
//! multiplier is >= 0; from that dual feasible point the method goes on as from a cold start.
//! When the active set did not change since the last tick, the solve is the equalities and the
//! working set added once and one pass over the rows that finds nothing violated. The result
//! is the same optimum (unique: `P` is positive definite) as a cold start, to rounding.
//!
//! All work space is allocated at construction: a solve allocates nothing.

use nalgebra::DMatrix;

/// Why a solve gave no solution (the status strings are Clarabel's names for the same cases).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// No point satisfies the constraints (a violated constraint that no step can reach, or
    /// equality rows that contradict each other).
    PrimalInfeasible,
    /// More add/drop steps than the cap (cycling on a degenerate problem).
    MaxIterations,
    /// Non-finite data or a breakdown of the factorisation.
    NumericalError,
}

impl Failure {
    pub fn status(self) -> &'static str {
        match self {
            Failure::PrimalInfeasible => "PrimalInfeasible",
            Failure::MaxIterations => "MaxIterations",
            Failure::NumericalError => "NumericalError",
        }
    }
}

/// A warm-start row whose normal lies this close (relative squared size) to the span of the rows
/// added before it is not added (it would be a near-singular step).
const WARM_DEPENDENT: f64 = 1e-12;

/// Relative size below which the part of a constraint normal outside the active constraints'
/// span counts as zero (the constraint is linearly dependent on them).
const DEPENDENT: f64 = 1e-20;

pub struct ActiveSet {
    n: usize,
    /// `L⁻ᵀ`, column-major n x n.
    j0: Vec<f64>,
    /// The Cholesky factor `L` (work space of [`ActiveSet::set_objective`]).
    l: Vec<f64>,
    /// Unconstrained minimum `-P⁻¹ q`.
    x0: Vec<f64>,
    /// `J`, column-major.
    j: Vec<f64>,
    /// `R`, column-major n x n (upper triangle of the leading `nact` block used).
    r: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    rv: Vec<f64>,
    /// Multipliers of the active constraints, by position in `act`.
    u: Vec<f64>,
    /// Active constraint indices, in the order they were added.
    act: Vec<usize>,
    is_act: Vec<bool>,
    nrm: Vec<f64>,
    pub x: Vec<f64>,
    /// Multiplier of every constraint (0 for the inactive ones) after a solve.
    pub lambda: Vec<f64>,
    /// Add and drop steps of the last solve (warm-start adds and drops included).
    pub steps: u32,
    /// Start each solve from the previous solve's active inequalities.
    pub warm: bool,
    /// The active inequalities after the last successful solve (empty after a failure).
    prev: Vec<usize>,
    /// Rows of the working set the last solve added at its start, and how many it dropped again.
    pub warm_added: u32,
    pub warm_dropped: u32,
    /// Passes over the inequality rows looking for a violated one in the last solve (1 when
    /// the warm start's working set was the optimal one).
    pub scans: u32,
}

impl ActiveSet {
    /// A solver for `n` variables with Hessian `p` (n x n, symmetric positive definite), linear
    /// term `q`, and room for `m` constraint rows.
    pub fn new(p: &DMatrix<f64>, q: &[f64], m: usize) -> Result<ActiveSet, Failure> {
        let n = p.nrows();
        if p.ncols() != n {
            return Err(Failure::NumericalError);
        }
        let mut s = ActiveSet {
            n,
            j: vec![0.0; n * n],
            j0: vec![0.0; n * n],
            l: vec![0.0; n * n],
            x0: vec![0.0; n],
            r: vec![0.0; n * n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            rv: vec![0.0; n],
            u: vec![0.0; n + 1],
            act: Vec::with_capacity(n + 1),
            is_act: vec![false; m],
            nrm: vec![0.0; m],
            x: vec![0.0; n],
            lambda: vec![0.0; m],
            steps: 0,
            warm: false,
            prev: Vec::with_capacity(n),
            warm_added: 0,
            warm_dropped: 0,
            scans: 0,
        };
        s.set_objective(p.as_slice(), q)?;
        Ok(s)
    }

    /// Replaces the objective: `p` column-major n x n (symmetric positive definite; its lower
    /// triangle is read), `q` of length n. Factors it (Cholesky, `J₀ = L⁻ᵀ`, O(n³)) without
    /// allocating; the warm start's working set is kept.
    pub fn set_objective(&mut self, p: &[f64], q: &[f64]) -> Result<(), Failure> {
        let n = self.n;
        if p.len() != n * n || q.len() != n || p.iter().chain(q).any(|v| !v.is_finite()) {
            return Err(Failure::NumericalError);
        }
        // L, column-major lower triangular: l[c * n + r] = L(r, c).
        let l = &mut self.l;
        l.fill(0.0);
        for c in 0..n {
            let mut dg = p[c * n + c];
            for k in 0..c {
                dg -= l[k * n + c] * l[k * n + c];
            }
            if dg.is_nan() || dg <= 0.0 {
                return Err(Failure::NumericalError);
            }
            let dg = dg.sqrt();
            l[c * n + c] = dg;
            for r in c + 1..n {
                let mut v = p[c * n + r];
                for k in 0..c {
                    v -= l[k * n + r] * l[k * n + c];
                }
                l[c * n + r] = v / dg;
            }
        }
        // J₀ = L⁻ᵀ: column k of L⁻¹ (forward substitution on e_k) is row k of J₀.
        self.j0.fill(0.0);
        for k in 0..n {
            let col = &mut self.d;
            col.fill(0.0);
            col[k] = 1.0 / l[k * n + k];
            for r in k + 1..n {
                let mut v = 0.0;
                for t in k..r {
                    v -= l[t * n + r] * col[t];
                }
                col[r] = v / l[r * n + r];
            }
            for (r, &v) in col.iter().enumerate().skip(k) {
                // L⁻¹(r, k) = J₀(k, r).
                self.j0[r * n + k] = v;
            }
        }
        // x₀ = -J₀ J₀ᵀ q.
        for c in 0..n {
            self.d[c] = dot(&self.j0[c * n..(c + 1) * n], q);
        }
        self.x0.fill(0.0);
        for c in 0..n {
            let dc = self.d[c];
            for (xi, ji) in self.x0.iter_mut().zip(&self.j0[c * n..(c + 1) * n]) {
                *xi -= dc * ji;
            }
        }
        Ok(())
    }

    /// Solves with constraint rows `c` (row-major, `m` rows of `n`) and right-hand sides `b`;
    /// the first `meq` rows are equalities. `m` must not exceed the size given to [`new`].
    pub fn solve(&mut self, c: &[f64], b: &[f64], meq: usize) -> Result<(), Failure> {
        let res = self.solve_inner(c, b, meq);
        self.prev.clear();
        if res.is_ok() {
            let prev = &mut self.prev;
            prev.extend(self.act.iter().copied().filter(|&i| i >= meq));
        }
        res
    }

    fn solve_inner(&mut self, c: &[f64], b: &[f64], meq: usize) -> Result<(), Failure> {
        let n = self.n;
        let m = b.len();
        if c.len() != m * n || m > self.is_act.len() || meq > m {
            return Err(Failure::NumericalError);
        }
        if c.iter().chain(b).any(|v| !v.is_finite()) {
            return Err(Failure::NumericalError);
        }
        self.x.copy_from_slice(&self.x0);
        self.j.copy_from_slice(&self.j0);
        self.act.clear();
        self.is_act[..m].fill(false);
        self.lambda[..m].fill(0.0);
        self.steps = 0;
        self.warm_added = 0;
        self.warm_dropped = 0;
        self.scans = 0;
        for (i, row) in c.chunks_exact(n).enumerate() {
            self.nrm[i] = dot(row, row).sqrt();
        }
        let cap = 10 * (m + n) as u32 + 10;

        // Equalities first: each one a full step onto its hyperplane; never dropped.
        for i in 0..meq {
            let row = &c[i * n..(i + 1) * n];
            let (dd, d2) = self.direction(row);
            let s = dot(row, &self.x) - b[i];
            if d2 <= DEPENDENT * dd {
                // In the span of the equalities already added: consistent or contradictory.
                if s.abs() > 1e-9 * (1.0 + b[i].abs()) {
                    return Err(Failure::PrimalInfeasible);
                }
                continue;
            }
            self.full_step(i, -s / d2)?;
        }

        if self.warm {
            self.warm_start(c, b, meq, cap)?;
        }

        loop {
            // The most violated inequality, scaled by its normal's length.
            self.scans += 1;
            let mut p = usize::MAX;
            let mut worst = 0.0;
            let xmax = self.x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            for i in meq..m {
                if self.is_act[i] || self.nrm[i] == 0.0 {
                    if self.nrm[i] == 0.0 && b[i] > 1e-12 {
                        // 0 >= b > 0: no x satisfies it.
                        return Err(Failure::PrimalInfeasible);
                    }
                    continue;
                }
                let row = &c[i * n..(i + 1) * n];
                let s = dot(row, &self.x) - b[i];
                let tol = 1e-12 * (1.0 + b[i].abs() + self.nrm[i] * xmax);
                if s < -tol {
                    let v = -s / self.nrm[i];
                    if v > worst {
                        worst = v;
                        p = i;
                    }
                }
            }
            if p == usize::MAX {
                break;
            }
            let row = &c[p * n..(p + 1) * n];
            let mut up = 0.0;
            loop {
                self.steps += 1;
                if self.steps > cap {
                    return Err(Failure::MaxIterations);
                }
                let (dd, d2) = self.direction(row);
                let k = self.act.len();
                // Partial step: the first active inequality whose multiplier reaches zero.
                let mut t1 = f64::INFINITY;
                let mut l = usize::MAX;
                for a in 0..k {
                    if self.act[a] >= meq && self.rv[a] > 0.0 {
                        let t = self.u[a] / self.rv[a];
                        if t < t1 {
                            t1 = t;
                            l = a;
                        }
                    }
                }
                // Full step: onto constraint p.
                let t2 = if d2 > DEPENDENT * dd {
                    -(dot(row, &self.x) - b[p]) / d2
                } else {
                    f64::INFINITY
                };
                if t1.is_infinite() && t2.is_infinite() {
                    return Err(Failure::PrimalInfeasible);
                }
                let t = t1.min(t2);
                if t2.is_finite() {
                    for (xi, zi) in self.x.iter_mut().zip(&self.z) {
                        *xi += t * zi;
                    }
                }
                for a in 0..k {
                    self.u[a] -= t * self.rv[a];
                }
                up += t;
                if t2 <= t1 {
                    self.u[k] = up;
                    self.add(p)?;
                    break;
                }
                self.drop_at(l);
            }
        }
        for a in 0..self.act.len() {
            self.lambda[self.act[a]] = self.u[a];
        }
        Ok(())
    }

    /// Adds the previous solve's active inequalities as full steps (x the minimum on the
    /// equalities and them), then drops the most negative multiplier's row until none is
    /// negative: a dual feasible start for the main loop.
    fn warm_start(&mut self, c: &[f64], b: &[f64], meq: usize, cap: u32) -> Result<(), Failure> {
        let n = self.n;
        let m = b.len();
        for w in 0..self.prev.len() {
            let i = self.prev[w];
            if i >= m || self.is_act[i] || self.act.len() >= n {
                continue;
            }
            let row = &c[i * n..(i + 1) * n];
            let (dd, d2) = self.direction(row);
            if d2 <= WARM_DEPENDENT * dd {
                continue;
            }
            self.full_step(i, -(dot(row, &self.x) - b[i]) / d2)?;
            self.warm_added += 1;
        }
        loop {
            // The active inequality with the most negative multiplier.
            let mut l = usize::MAX;
            let mut most = 0.0;
            for a in 0..self.act.len() {
                if self.act[a] >= meq && self.u[a] < most {
                    most = self.u[a];
                    l = a;
                }
            }
            if l == usize::MAX {
                return Ok(());
            }
            self.steps += 1;
            if self.steps > cap {
                return Err(Failure::MaxIterations);
            }
            // Undo its step: with it dropped, (x, u) = the minimum on the rest stepped by
            // t = u_l along its direction, so step back by -u_l.
            let i = self.act[l];
            let ul = self.u[l];
            self.drop_at(l);
            let row = &c[i * n..(i + 1) * n];
            self.direction(row);
            for (xi, zi) in self.x.iter_mut().zip(&self.z) {
                *xi -= ul * zi;
            }
            for a in 0..self.act.len() {
                self.u[a] += ul * self.rv[a];
            }
            self.warm_dropped += 1;
        }
    }

    /// For normal `row`: `d = Jᵀ row`, the primal step `z = J₂ d₂` and the dual step
    /// `rv = R⁻¹ d₁` (into `self`); returns (|d|², |d₂|²), `|d₂|² = zᵀ row`.
    fn direction(&mut self, row: &[f64]) -> (f64, f64) {
        let n = self.n;
        let k = self.act.len();
        let mut dd = 0.0;
        let mut d2 = 0.0;
        for col in 0..n {
            let v = dot(&self.j[col * n..(col + 1) * n], row);
            self.d[col] = v;
            dd += v * v;
            if col >= k {
                d2 += v * v;
            }
        }
        self.z.fill(0.0);
        for col in k..n {
            let dv = self.d[col];
            if dv != 0.0 {
                for (zi, ji) in self.z.iter_mut().zip(&self.j[col * n..(col + 1) * n]) {
                    *zi += dv * ji;
                }
            }
        }
        // Back substitution R rv = d₁.
        for a in (0..k).rev() {
            let mut s = self.d[a];
            for bcol in a + 1..k {
                s -= self.r[bcol * n + a] * self.rv[bcol];
            }
            self.rv[a] = s / self.r[a * n + a];
        }
        (dd, d2)
    }

    /// A full step of length `t` along the last [`direction`](Self::direction) onto row `i`
    /// with no partial step before it (the equalities, the warm start's rows): x and the active
    /// multipliers move, row `i` joins the active set with multiplier `t`.
    fn full_step(&mut self, i: usize, t: f64) -> Result<(), Failure> {
        let k = self.act.len();
        for (xi, zi) in self.x.iter_mut().zip(&self.z) {
            *xi += t * zi;
        }
        for a in 0..k {
            self.u[a] -= t * self.rv[a];
        }
        self.u[k] = t;
        self.add(i)?;
        self.steps += 1;
        Ok(())
    }

    /// Adds constraint `i` (its `d = Jᵀ nᵢ` is in `self.d`): rotates `d₂` onto its first entry.
    fn add(&mut self, i: usize) -> Result<(), Failure> {
        let n = self.n;
        let k = self.act.len();
        for col in (k + 1..n).rev() {
            let (a, bv) = (self.d[col - 1], self.d[col]);
            if bv == 0.0 {
                continue;
            }
            let h = a.hypot(bv);
            let (cs, sn) = (a / h, bv / h);
            self.d[col - 1] = h;
            self.d[col] = 0.0;
            let (left, right) = self.j.split_at_mut(col * n);
            let left = &mut left[(col - 1) * n..];
            let right = &mut right[..n];
            for (x, y) in left.iter_mut().zip(right.iter_mut()) {
                let (p, q) = (*x, *y);
                *x = cs * p + sn * q;
                *y = -sn * p + cs * q;
            }
        }
        let diag = self.d[k];
        if !diag.is_finite() || diag == 0.0 {
            return Err(Failure::NumericalError);
        }
        for a in 0..=k {
            self.r[k * n + a] = self.d[a];
        }
        self.act.push(i);
        self.is_act[i] = true;
        Ok(())
    }

    /// Drops the active constraint at position `l`, restoring `R`'s triangle with rotations on
    /// its rows (and the same on `J`'s columns).
    fn drop_at(&mut self, l: usize) {
        let n = self.n;
        let k = self.act.len();
        let i = self.act.remove(l);
        self.is_act[i] = false;
        for a in l..k - 1 {
            self.u[a] = self.u[a + 1];
        }
        // Shift R's columns l+1.. left by one.
        for col in l..k - 1 {
            let (dst, src) = self.r.split_at_mut((col + 1) * n);
            dst[col * n..col * n + k].copy_from_slice(&src[..k]);
        }
        // Columns l..k-2 now have one entry below the diagonal (row col + 1).
        for col in l..k - 1 {
            let (a, bv) = (self.r[col * n + col], self.r[col * n + col + 1]);
            if bv == 0.0 {
                continue;
            }
            let h = a.hypot(bv);
            let (cs, sn) = (a / h, bv / h);
            for c2 in col..k - 1 {
                let (p, q) = (self.r[c2 * n + col], self.r[c2 * n + col + 1]);
                self.r[c2 * n + col] = cs * p + sn * q;
                self.r[c2 * n + col + 1] = -sn * p + cs * q;
            }
            self.r[col * n + col + 1] = 0.0;
            let (left, right) = self.j.split_at_mut((col + 1) * n);
            let left = &mut left[col * n..];
            let right = &mut right[..n];
            for (x, y) in left.iter_mut().zip(right.iter_mut()) {
                let (p, q) = (*x, *y);
                *x = cs * p + sn * q;
                *y = -sn * p + cs * q;
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::TestRng as Rng;

    /// Dense SPD P, random rows: the KKT conditions hold at the solution to rounding.
    #[test]
    fn dense_problems_meet_the_kkt_conditions() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for trial in 0..200 {
            let n = 3 + trial % 12;
            let meq = trial % 4;
            let m = meq + 2 * n;
            let a = DMatrix::from_fn(n, n, |_, _| rng.next_f64());
            let p = &a * a.transpose() + DMatrix::identity(n, n) * 0.1;
            let q: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
            let c: Vec<f64> = (0..m * n).map(|_| rng.next_f64()).collect();
            // Feasible by construction: every row holds at a random x_f (inequalities with margin).
            let xf: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
            let b: Vec<f64> = (0..m)
                .map(|i| {
                    let v = dot(&c[i * n..(i + 1) * n], &xf);
                    if i < meq {
                        v
                    } else {
                        v - 0.5 * rng.next_f64().abs()
                    }
                })
                .collect();
            let mut s = ActiveSet::new(&p, &q, m).unwrap();
            s.solve(&c, &b, meq).unwrap();
            // Stationarity: P x + q = Σ λᵢ nᵢ.
            let mut worst: f64 = 0.0;
            for r in 0..n {
                let mut g = q[r];
                for k in 0..n {
                    g += p[(r, k)] * s.x[k];
                }
                for i in 0..m {
                    g -= s.lambda[i] * c[i * n + r];
                }
                worst = worst.max(g.abs());
            }
            assert!(
                worst < 1e-9,
                "trial {trial}: stationarity residual {worst:e}"
            );
            for i in 0..m {
                let sl = dot(&c[i * n..(i + 1) * n], &s.x) - b[i];
                if i < meq {
                    assert!(
                        sl.abs() < 1e-10,
                        "trial {trial}: equality {i} off by {sl:e}"
                    );
                } else {
                    assert!(sl > -1e-10, "trial {trial}: row {i} violated by {sl:e}");
                    assert!(s.lambda[i] >= 0.0, "trial {trial}: λ{i} = {}", s.lambda[i]);
                    assert!(
                        (s.lambda[i] * sl).abs() < 1e-10,
                        "trial {trial}: complementarity {i}: {:e}",
                        s.lambda[i] * sl
                    );
                }
            }
        }
    }

    #[test]
    fn contradictory_rows_are_primal_infeasible() {
        let p = DMatrix::identity(2, 2);
        let mut s = ActiveSet::new(&p, &[0.0, 0.0], 3).unwrap();
        // x0 >= 1 and -x0 >= 0.
        let c = [1.0, 0.0, -1.0, 0.0];
        assert_eq!(s.solve(&c, &[1.0, 0.0], 0), Err(Failure::PrimalInfeasible));
        // x0 + x1 = 1 and 2 x0 + 2 x1 = 3.
        let c = [1.0, 1.0, 2.0, 2.0];
        assert_eq!(s.solve(&c, &[1.0, 3.0], 2), Err(Failure::PrimalInfeasible));
        // The same equality twice is consistent: x = (0.5, 0.5).
        s.solve(&c, &[1.0, 2.0], 2).unwrap();
        assert!((s.x[0] - 0.5).abs() < 1e-15 && (s.x[1] - 0.5).abs() < 1e-15);
        // Non-finite data.
        let c = [f64::NAN, 0.0];
        assert_eq!(s.solve(&c, &[1.0], 0), Err(Failure::NumericalError));
    }

    #[test]
    fn a_box_gives_the_projection() {
        // min ½|x - (2, -3, 0.5)|² s.t. -1 <= x <= 1: x = (1, -1, 0.5), λ = (1, 2) on the bounds.
        let p = DMatrix::identity(3, 3);
        let q = [-2.0, 3.0, -0.5];
        let mut c = Vec::new();
        let mut b = Vec::new();
        for k in 0..3 {
            let mut e = [0.0; 3];
            e[k] = -1.0;
            c.extend(e);
            b.push(-1.0);
            e[k] = 1.0;
            c.extend(e);
            b.push(-1.0);
        }
        let mut s = ActiveSet::new(&p, &q, 6).unwrap();
        s.solve(&c, &b, 0).unwrap();
        assert_eq!(s.x, vec![1.0, -1.0, 0.5]);
        assert_eq!(s.lambda, vec![1.0, 0.0, 0.0, 2.0, 0.0, 0.0]);
    }
}
