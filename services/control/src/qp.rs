//! The per-tick QP, with a structure fixed at construction, and its two backends
//! (`[solver] backend`): the dense dual active-set solver of `apprentice-qp` (the default; warm
//! started from the last tick's active set, the slacks eliminated exactly, each line tube's cone
//! as an inscribed polygon, see [`Qp::solve_dense`]) and Clarabel (below).
//!
//!
//! ```text
//! min_x  ½ xᵀ P x          x = [q̇ (active joints), χ̇ (feature variables), σ (slacks)]
//! s.t.   A_eq x = b_eq       soft task rows  J q̇ + J_χ χ̇ + σ = -k e   (zero cone)
//!        A_in x <= b_in      hard rows       (nonnegative cone)
//!        b_c - A_c x ∈ SOC   line tubes      (second-order cones of dimension 3)
//! ```
//!
//! `P` is diagonal and constant (regularisation and slack weights). `A` is filled per tick into a
//! dense row-major buffer; the sparsity pattern (which entries a row may ever touch) is recorded
//! once, so every tick hands Clarabel the same structure through its data-update calls and the
//! KKT system's symbolic factorisation is reused: one solver lives across ticks. A tick that
//! writes an entry outside the pattern widens it and sets the solver up again (counted in
//! [`Qp::setups`], reported per tick). Clarabel 0.11 has no warm start (no API sets the initial
//! iterate), so each tick starts its interior-point iterations afresh.
//!
//! Settings: Clarabel's defaults (tolerances 1e-8) except presolve, equilibration and the
//! dropping of explicit zeros (all off, as the data-update API requires) and iterative
//! refinement of the KKT solves (off: on the benchmark's QPs it took a third of the solve time
//! and moved the solution by at most 2.5e-7; the termination test is on the true residuals,
//! so the tolerances hold either way). Tolerances 1e-6 (the peers') were measured and not
//! taken: one iteration fewer, but the solution 9e-4 away (the duality gap is a loose test
//! when the objective is ~1e-5). See the crate README.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;

use crate::task::Backend;
use apprentice_qp::ActiveSet;

/// A dense snapshot of one tick's QP (for the benchmark's peers and for replay).
#[derive(Debug, Clone, PartialEq)]
pub struct QpSnapshot {
    /// Number of variables.
    pub n: usize,
    /// Diagonal of P.
    pub p_diag: Vec<f64>,
    /// Equality rows (row-major, `n` columns) and right-hand side.
    pub a_eq: Vec<f64>,
    pub b_eq: Vec<f64>,
    /// Inequality rows `G x <= h` (row-major).
    pub g: Vec<f64>,
    pub h: Vec<f64>,
    /// Number of second-order cones (3 rows each after the inequalities); the peers' QPs have none.
    pub soc_count: usize,
    /// The controller's solution of it (its backend's).
    pub x: Vec<f64>,
}

impl QpSnapshot {
    /// Solves this snapshot's QP afresh with `backend` (for cross-checks of the two backends on
    /// the same matrices): the solution, or the failure's status.
    pub fn solve(&self, backend: Backend) -> Result<Vec<f64>, String> {
        let n = self.n;
        let neq = self.b_eq.len();
        let nin = self.h.len();
        if self.soc_count > 0 {
            return Err("the snapshot's second-order cones are not exported".into());
        }
        if self.p_diag.len() != n || self.a_eq.len() != neq * n || self.g.len() != nin * n {
            return Err("snapshot sizes disagree".into());
        }
        let mut qp =
            Qp::new(n, neq, nin, 0, self.p_diag.clone(), 200, backend, 16).map_err(|f| f.status)?;
        qp.a[..neq * n].copy_from_slice(&self.a_eq);
        qp.a[neq * n..].copy_from_slice(&self.g);
        qp.b[..neq].copy_from_slice(&self.b_eq);
        qp.b[neq..].copy_from_slice(&self.h);
        for r in 0..neq + nin {
            for c in 0..n {
                qp.declare(r, c);
            }
        }
        qp.freeze();
        qp.solve().map_err(|f| f.status)?;
        Ok(qp.x)
    }
}

/// The active-set backend's state: the solver and its constraint rows `nᵢᵀ x >= bᵢ` (the
/// equalities, the inequalities negated, each cone's polygon facets), and the same for the
/// reduced QP without the slacks (see [`Qp::solve_dense`]).
struct Dense {
    solver: ActiveSet,
    c: Vec<f64>,
    d: Vec<f64>,
    /// The QP over the first `n - neq` variables with the slacks eliminated (None when there
    /// are no equality rows).
    reduced: Option<Reduced>,
    /// Ticks solved on the reduced QP and on the full one (its structure did not hold).
    reduced_solves: u64,
    full_solves: u64,
    /// Facet normals `(cos θⱼ, sin θⱼ)`, `θⱼ = 2π j / N`.
    dirs: Vec<(f64, f64)>,
    /// `cos(π / N)`: the polygon's apothem over the disc's radius.
    apothem: f64,
}

/// The slack-free QP: `nr = n - neq` variables, dense Hessian `p` and linear term `q` rebuilt
/// per tick, rows the inequalities and the facets.
struct Reduced {
    nr: usize,
    solver: ActiveSet,
    /// Column-major nr x nr.
    p: Vec<f64>,
    q: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
    /// Each equality row's slack coefficient this tick.
    coef: Vec<f64>,
}

pub(crate) struct Qp {
    pub n: usize,
    pub neq: usize,
    pub nin: usize,
    pub nsoc: usize,
    p_diag: Vec<f64>,
    q: Vec<f64>,
    /// Row-major m x n.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    mask: Vec<bool>,
    /// For each nonzero of the CSC matrix (column-major order), its index in `a`.
    pattern: Vec<usize>,
    nz: Vec<f64>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// The active-set backend (None: Clarabel).
    dense: Option<Dense>,
    /// The pattern grew during this tick's fill (the solver is set up again).
    widened: bool,
    /// Clarabel solvers set up so far (1 after the first tick while the pattern holds).
    pub setups: u32,
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub iterations: u32,
    /// Active-set backend: passes over the rows for a violated one in the last solve (0 on
    /// Clarabel).
    pub scans: u32,
}

/// The backend did not return a usable solution.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFailure {
    pub status: String,
}

impl Qp {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        n: usize,
        neq: usize,
        nin: usize,
        nsoc: usize,
        p_diag: Vec<f64>,
        max_iter: u32,
        backend: Backend,
        tube_facets: usize,
    ) -> Result<Qp, SolveFailure> {
        let m = neq + nin + 3 * nsoc;
        let dense = match backend {
            Backend::Clarabel => None,
            Backend::ActiveSet => {
                let mg = neq + nin + tube_facets * nsoc;
                let p = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&p_diag));
                let mut solver =
                    ActiveSet::new(&p, &vec![0.0; n], mg).map_err(|f| SolveFailure {
                        status: format!("setup: {}", f.status()),
                    })?;
                solver.warm = true;
                let reduced = if neq > 0 && n > neq {
                    let nr = n - neq;
                    let mr = nin + tube_facets * nsoc;
                    let p = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
                        &p_diag[..nr],
                    ));
                    let mut solver =
                        ActiveSet::new(&p, &vec![0.0; nr], mr).map_err(|f| SolveFailure {
                            status: format!("setup: {}", f.status()),
                        })?;
                    solver.warm = true;
                    Some(Reduced {
                        nr,
                        solver,
                        p: vec![0.0; nr * nr],
                        q: vec![0.0; nr],
                        c: vec![0.0; mr * nr],
                        d: vec![0.0; mr],
                        coef: vec![0.0; neq],
                    })
                } else {
                    None
                };
                Some(Dense {
                    solver,
                    c: vec![0.0; mg * n],
                    d: vec![0.0; mg],
                    reduced,
                    reduced_solves: 0,
                    full_solves: 0,
                    dirs: (0..tube_facets)
                        .map(|j| {
                            let th = std::f64::consts::TAU * j as f64 / tube_facets as f64;
                            (th.cos(), th.sin())
                        })
                        .collect(),
                    apothem: (std::f64::consts::PI / tube_facets.max(1) as f64).cos(),
                })
            }
        };
        let mut cones = Vec::new();
        if neq > 0 {
            cones.push(SupportedConeT::ZeroConeT(neq));
        }
        if nin > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(nin));
        }
        for _ in 0..nsoc {
            cones.push(SupportedConeT::SecondOrderConeT(3));
        }
        Ok(Qp {
            n,
            neq,
            nin,
            nsoc,
            p_diag,
            q: vec![0.0; n],
            a: vec![0.0; m * n],
            b: vec![0.0; m],
            mask: vec![false; m * n],
            pattern: Vec::new(),
            nz: Vec::new(),
            colptr: Vec::new(),
            rowval: Vec::new(),
            cones,
            settings: DefaultSettings {
                verbose: false,
                presolve_enable: false,
                equilibrate_enable: false,
                input_sparse_dropzeros: false,
                iterative_refinement_enable: false,
                max_iter,
                ..DefaultSettings::default()
            },
            solver: None,
            dense,
            widened: false,
            setups: 0,
            x: vec![0.0; n],
            z: vec![0.0; m],
            iterations: 0,
            scans: 0,
        })
    }

    /// Active-set backend: solves on the slack-free reduced QP and on the full one so far.
    #[cfg(test)]
    pub fn dense_solves(&self) -> Option<(u64, u64)> {
        self.dense
            .as_ref()
            .map(|d| (d.reduced_solves, d.full_solves))
    }

    pub fn rows(&self) -> usize {
        self.neq + self.nin + 3 * self.nsoc
    }

    /// Marks entry (r, c) as structurally present (construction only).
    pub fn declare(&mut self, r: usize, c: usize) {
        self.mask[r * self.n + c] = true;
    }

    pub fn is_declared(&self, r: usize, c: usize) -> bool {
        self.mask[r * self.n + c]
    }

    /// Adds entry (r, c) to a frozen pattern: the next solve freezes the wider pattern and sets
    /// Clarabel up again.
    pub fn widen(&mut self, r: usize, c: usize) {
        self.mask[r * self.n + c] = true;
        self.widened = true;
    }

    /// Freezes the pattern after the declaring pass.
    pub fn freeze(&mut self) {
        let m = self.rows();
        self.colptr.clear();
        self.rowval.clear();
        self.pattern.clear();
        self.colptr.push(0);
        for c in 0..self.n {
            for r in 0..m {
                if self.mask[r * self.n + c] {
                    self.rowval.push(r);
                    self.pattern.push(r * self.n + c);
                }
            }
            self.colptr.push(self.rowval.len());
        }
        self.nz = vec![0.0; self.pattern.len()];
        self.solver = None;
        self.widened = false;
    }

    /// Clears `A` and `b` before a tick's fill.
    pub fn clear(&mut self) {
        self.a.fill(0.0);
        self.b.fill(0.0);
    }

    /// A new Clarabel solver on the current data (pattern, values, settings).
    fn setup(&self) -> Result<DefaultSolver<f64>, SolveFailure> {
        let pm = CscMatrix::new(
            self.n,
            self.n,
            (0..=self.n).collect(),
            (0..self.n).collect(),
            self.p_diag.clone(),
        );
        let am = CscMatrix::new(
            self.rows(),
            self.n,
            self.colptr.clone(),
            self.rowval.clone(),
            self.nz.clone(),
        );
        DefaultSolver::new(
            &pm,
            &self.q,
            &am,
            &self.b,
            &self.cones,
            self.settings.clone(),
        )
        .map_err(|e| SolveFailure {
            status: format!("setup: {e}"),
        })
    }

    /// Solves the current data with a solver set up for it alone (what [`Qp::solve`] must
    /// match): the solution and the iteration count.
    #[cfg(test)]
    pub fn solve_fresh(&mut self) -> Result<(Vec<f64>, u32), SolveFailure> {
        self.gather();
        let mut s = self.setup()?;
        s.solve();
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok((s.solution.x.clone(), s.solution.iterations))
            }
            other => Err(SolveFailure {
                status: format!("{other:?}"),
            }),
        }
    }

    /// The pattern's values from the dense buffer.
    fn gather(&mut self) {
        for (v, &k) in self.nz.iter_mut().zip(&self.pattern) {
            *v = self.a[k];
        }
    }

    /// The active-set backend only: solves the current data from a cold start (no working set
    /// carried over; what the warm-started [`Qp::solve`] must match), leaving `x`, `z` and the
    /// warm start as they were: the solution and its passes over the rows ([`Qp::scans`]).
    #[cfg(test)]
    pub fn solve_cold(&mut self) -> Result<(Vec<f64>, u32), SolveFailure> {
        let (x, z, it, sc) = (self.x.clone(), self.z.clone(), self.iterations, self.scans);
        let warm = |q: &mut Qp, on: bool| {
            if let Some(d) = q.dense.as_mut() {
                d.solver.warm = on;
                if let Some(r) = d.reduced.as_mut() {
                    r.solver.warm = on;
                }
            }
        };
        warm(self, false);
        let res = self.solve_dense();
        warm(self, true);
        let out = res.map(|()| (self.x.clone(), self.scans));
        (self.x, self.z, self.iterations, self.scans) = (x, z, it, sc);
        out
    }

    pub fn solve(&mut self) -> Result<(), SolveFailure> {
        if self.dense.is_some() {
            return self.solve_dense();
        }
        if self.widened {
            self.freeze();
        }
        self.gather();
        match self.solver.as_mut() {
            Some(s) => {
                s.update_A(&self.nz).map_err(|e| SolveFailure {
                    status: format!("data update: {e}"),
                })?;
                s.update_b(&self.b).map_err(|e| SolveFailure {
                    status: format!("data update: {e}"),
                })?;
            }
            None => {
                self.solver = Some(self.setup()?);
                self.setups += 1;
            }
        }
        let Some(s) = self.solver.as_mut() else {
            return Err(SolveFailure {
                status: "no solver".into(),
            });
        };
        s.solve();
        self.iterations = s.solution.iterations;
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                self.x.copy_from_slice(&s.solution.x);
                self.z.copy_from_slice(&s.solution.z);
                Ok(())
            }
            other => Err(SolveFailure {
                status: format!("{other:?}"),
            }),
        }
    }

    /// The active-set backend: rows as `nᵀ x >= b` (each cone `‖(s₁, s₂)‖ <= s₀` as the
    /// polygon of `facets` sides inscribed in its disc, `(cos θⱼ, sin θⱼ)·(s₁, s₂) <= cos(π/N) s₀`,
    /// a conservative inner approximation), warm started from the last tick's active set; `z`
    /// as Clarabel's (`P x + Aᵀ z = 0`: the inequalities' multipliers, each cone's dual vector
    /// summed over its facets).
    ///
    /// When every equality row `i` has its own slack (column `n - neq + i`, coefficient `cᵢ ≠ 0`,
    /// in no other row: the controller's soft rows), the slacks are eliminated exactly,
    /// `σᵢ = (bᵢ - aᵢᵀ y) / cᵢ` for the first `nr = n - neq` variables `y`, and the QP over `y`
    /// is solved: `min ½ yᵀ (P_y + Σ wᵢ/cᵢ² aᵢ aᵢᵀ) y - (Σ wᵢ/cᵢ² bᵢ aᵢ)ᵀ y` subject to the
    /// inequalities and facets alone (iiwa14: 8 variables and 29 rows instead of 18 and 39 with
    /// 10 equalities). The optimum is the same point (the same strictly convex QP with `σ`
    /// substituted); the reduced Hessian is factored per tick (O(nr³)). Otherwise the full QP.
    fn solve_dense(&mut self) -> Result<(), SolveFailure> {
        let n = self.n;
        let (neq, nin, nsoc) = (self.neq, self.nin, self.nsoc);
        let Some(dn) = self.dense.as_mut() else {
            return Err(SolveFailure {
                status: "no solver".into(),
            });
        };
        let a = &self.a;
        let b = &self.b;
        let nf = dn.dirs.len();
        let apothem = dn.apothem;
        let fail = |f: apprentice_qp::Failure| SolveFailure {
            status: f.status().into(),
        };
        let slack = dn
            .reduced
            .as_mut()
            .is_some_and(|rd| slack_form(a, n, neq, rd));
        if let (true, Some(rd)) = (slack, dn.reduced.as_mut()) {
            dn.reduced_solves += 1;
            let nr = rd.nr;
            // P_y = diag(P[..nr]) + Σ wᵢ/cᵢ² aᵢ aᵢᵀ (lower triangle), q_y = -Σ wᵢ/cᵢ² bᵢ aᵢ.
            rd.p.fill(0.0);
            rd.q.fill(0.0);
            for k in 0..nr {
                rd.p[k * nr + k] = self.p_diag[k];
            }
            for i in 0..neq {
                let w = self.p_diag[nr + i] / (rd.coef[i] * rd.coef[i]);
                let ai = &a[i * n..i * n + nr];
                for (c, &ac) in ai.iter().enumerate() {
                    if ac == 0.0 {
                        continue;
                    }
                    let wa = w * ac;
                    for (r, &ar) in ai.iter().enumerate().skip(c) {
                        rd.p[c * nr + r] += wa * ar;
                    }
                    rd.q[c] -= wa * b[i];
                }
            }
            rd.solver.set_objective(&rd.p, &rd.q).map_err(fail)?;
            fill_rows(
                a, b, n, nr, neq, nin, nsoc, &dn.dirs, apothem, &mut rd.c, &mut rd.d,
            );
            let mr = nin + nf * nsoc;
            let res = rd.solver.solve(&rd.c[..mr * nr], &rd.d[..mr], 0);
            self.iterations = rd.solver.steps;
            self.scans = rd.solver.scans;
            res.map_err(fail)?;
            self.x[..nr].copy_from_slice(&rd.solver.x);
            for i in 0..neq {
                let ay: f64 = a[i * n..i * n + nr]
                    .iter()
                    .zip(&rd.solver.x)
                    .map(|(u, v)| u * v)
                    .sum();
                let sigma = (b[i] - ay) / rd.coef[i];
                self.x[nr + i] = sigma;
                // Stationarity in σᵢ: wᵢ σᵢ + cᵢ zᵢ = 0.
                self.z[i] = -self.p_diag[nr + i] * sigma / rd.coef[i];
            }
            set_ineq_duals(
                &mut self.z,
                &rd.solver.lambda,
                0,
                neq,
                nin,
                nsoc,
                &dn.dirs,
                apothem,
            );
        } else {
            dn.full_solves += 1;
            dn.c[..neq * n].copy_from_slice(&a[..neq * n]);
            dn.d[..neq].copy_from_slice(&b[..neq]);
            fill_rows(
                a,
                b,
                n,
                n,
                neq,
                nin,
                nsoc,
                &dn.dirs,
                apothem,
                &mut dn.c[neq * n..],
                &mut dn.d[neq..],
            );
            let mg = neq + nin + nf * nsoc;
            let res = dn.solver.solve(&dn.c[..mg * n], &dn.d[..mg], neq);
            self.iterations = dn.solver.steps;
            self.scans = dn.solver.scans;
            res.map_err(fail)?;
            self.x.copy_from_slice(&dn.solver.x);
            // The solver's equality multipliers are for nᵀx >= b: Clarabel's sign is the other.
            for i in 0..neq {
                self.z[i] = -dn.solver.lambda[i];
            }
            let lam = &dn.solver.lambda;
            set_ineq_duals(&mut self.z, lam, neq, neq, nin, nsoc, &dn.dirs, apothem);
        }
        self.setups = 1;
        Ok(())
    }

    pub fn snapshot(&self) -> QpSnapshot {
        let n = self.n;
        let eq_end = self.neq * n;
        let in_end = (self.neq + self.nin) * n;
        QpSnapshot {
            n,
            p_diag: self.p_diag.clone(),
            a_eq: self.a[..eq_end].to_vec(),
            b_eq: self.b[..self.neq].to_vec(),
            g: self.a[eq_end..in_end].to_vec(),
            h: self.b[self.neq..self.neq + self.nin].to_vec(),
            soc_count: self.nsoc,
            x: self.x.clone(),
        }
    }
}

#[cfg(test)]
impl Qp {
    /// Drops entry (r, c) from the declared pattern but not from the live solver: the next
    /// fill that writes it is a structure change.
    pub fn forget(&mut self, r: usize, c: usize) {
        self.mask[r * self.n + c] = false;
    }

    /// The first declared entry of row `r`.
    pub fn first_declared(&self, r: usize) -> Option<usize> {
        (0..self.n).find(|&c| self.mask[r * self.n + c])
    }
}

/// Whether this tick's equality rows are in slack form (see [`Qp::solve_dense`]): row `i` has a
/// nonzero in slack column `nr + i` (recorded in `rd.coef`) and none in the other slack
/// columns, and no inequality or cone row touches a slack column.
fn slack_form(a: &[f64], n: usize, neq: usize, rd: &mut Reduced) -> bool {
    let nr = rd.nr;
    let m = a.len() / n;
    for r in 0..m {
        let slacks = &a[r * n + nr..(r + 1) * n];
        for (j, &v) in slacks.iter().enumerate() {
            if r < neq && j == r {
                if v == 0.0 || !v.is_finite() {
                    return false;
                }
                rd.coef[r] = v;
            } else if v != 0.0 {
                return false;
            }
        }
    }
    true
}

/// The inequality rows as `-gᵀ y >= -h` and each cone's facets, over the first `cols` columns
/// of `a` (row-major, `n` columns), into `c` (row-major, `cols` columns) and `d`.
#[allow(clippy::too_many_arguments)]
fn fill_rows(
    a: &[f64],
    b: &[f64],
    n: usize,
    cols: usize,
    neq: usize,
    nin: usize,
    nsoc: usize,
    dirs: &[(f64, f64)],
    apothem: f64,
    c: &mut [f64],
    d: &mut [f64],
) {
    for k in 0..nin {
        let r = neq + k;
        for (o, v) in c[k * cols..(k + 1) * cols]
            .iter_mut()
            .zip(&a[r * n..r * n + cols])
        {
            *o = -v;
        }
        d[k] = -b[r];
    }
    let nf = dirs.len();
    for i in 0..nsoc {
        let r0 = neq + nin + 3 * i;
        for (j, &(cs, sn)) in dirs.iter().enumerate() {
            let k = nin + nf * i + j;
            for col in 0..cols {
                c[k * cols + col] = -apothem * a[r0 * n + col]
                    + cs * a[(r0 + 1) * n + col]
                    + sn * a[(r0 + 2) * n + col];
            }
            d[k] = -apothem * b[r0] + cs * b[r0 + 1] + sn * b[r0 + 2];
        }
    }
}

/// Clarabel-convention duals of the inequalities and cones from the solver's multipliers
/// (`lam[off..]`: the inequalities, then each cone's facets).
#[allow(clippy::too_many_arguments)]
fn set_ineq_duals(
    z: &mut [f64],
    lam: &[f64],
    off: usize,
    neq: usize,
    nin: usize,
    nsoc: usize,
    dirs: &[(f64, f64)],
    apothem: f64,
) {
    z[neq..neq + nin].copy_from_slice(&lam[off..off + nin]);
    let nf = dirs.len();
    for i in 0..nsoc {
        let z0 = neq + nin + 3 * i;
        let (mut t, mut u, mut v) = (0.0, 0.0, 0.0);
        for (j, &(cs, sn)) in dirs.iter().enumerate() {
            let l = lam[off + nin + nf * i + j];
            t += apothem * l;
            u -= cs * l;
            v -= sn * l;
        }
        z[z0] = t;
        z[z0 + 1] = u;
        z[z0 + 2] = v;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    use apprentice_qp::TestRng as Rng;

    fn snapshot(rng: &mut Rng, n: usize, neq: usize, nin: usize) -> QpSnapshot {
        let row = |rng: &mut Rng| (0..n).map(|_| rng.next_f64()).collect::<Vec<f64>>();
        // Feasible: every row holds at x_f (the inequalities with a margin in [0, 0.3]), and
        // the optimum is not 0 (the right-hand sides are away from it).
        let xf: Vec<f64> = (0..n).map(|_| 2.0 * rng.next_f64()).collect();
        let dot = |a: &[f64]| a.iter().zip(&xf).map(|(x, y)| x * y).sum::<f64>();
        let mut s = QpSnapshot {
            n,
            p_diag: (0..n).map(|_| 0.01 + rng.next_f64().abs()).collect(),
            a_eq: Vec::new(),
            b_eq: Vec::new(),
            g: Vec::new(),
            h: Vec::new(),
            soc_count: 0,
            x: Vec::new(),
        };
        for _ in 0..neq {
            let r = row(rng);
            s.b_eq.push(dot(&r));
            s.a_eq.extend(r);
        }
        for _ in 0..nin {
            let r = row(rng);
            s.h.push(dot(&r) + 0.3 * rng.next_f64().abs());
            s.g.extend(r);
        }
        s
    }

    /// Random strictly convex QPs (6-35 variables, up to n/2 equalities, 2n inequalities, P's
    /// diagonal in [0.01, 1.01]): the active-set solution is feasible to 1e-10, its objective is
    /// never above Clarabel's (tolerances 1e-8) by more than 1e-9 relative (Clarabel's point may
    /// violate a row by ~1e-10: measured 1e-11 below, once in 100) and Clarabel's at most 1e-7
    /// relative above it (Clarabel stops at a small duality gap, mostly strictly inside the
    /// active rows: the gap is Clarabel's), and the two are within 5e-5 (the bench's bar;
    /// measured: 4.3e-5 at worst, on a 33-variable trial where both objectives agree to 5e-9).
    #[test]
    fn the_active_set_backend_agrees_with_clarabel_on_random_qps() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let mut worst = 0.0f64;
        let mut active = 0;
        for trial in 0..100 {
            let n = 6 + trial % 30;
            let neq = trial % (n / 2);
            let nin = 2 * n;
            let s = snapshot(&mut rng, n, neq, nin);
            let xa = s.solve(Backend::ActiveSet).unwrap();
            let xc = s.solve(Backend::Clarabel).unwrap();
            let obj = |x: &[f64]| {
                x.iter()
                    .zip(&s.p_diag)
                    .map(|(x, p)| 0.5 * p * x * x)
                    .sum::<f64>()
            };
            let (oa, oc) = (obj(&xa), obj(&xc));
            assert!(
                oa <= oc * (1.0 + 1e-9),
                "trial {trial}: active-set objective {oa} above Clarabel's {oc}"
            );
            assert!(
                oc <= oa * (1.0 + 1e-7),
                "trial {trial}: Clarabel's objective {oc}, active set {oa}"
            );
            let d = xa
                .iter()
                .zip(&xc)
                .map(|(a, c)| (a - c).abs())
                .fold(0.0, f64::max);
            worst = worst.max(d);
            for k in 0..neq {
                let ax: f64 = s.a_eq[k * n..(k + 1) * n]
                    .iter()
                    .zip(&xa)
                    .map(|(g, x)| g * x)
                    .sum();
                assert!((ax - s.b_eq[k]).abs() < 1e-10, "trial {trial}: eq {k}");
            }
            for (k, hk) in s.h.iter().enumerate() {
                let gx: f64 = s.g[k * n..(k + 1) * n]
                    .iter()
                    .zip(&xa)
                    .map(|(g, x)| g * x)
                    .sum();
                assert!(
                    gx <= hk + 1e-10,
                    "trial {trial}: row {k} violated by {}",
                    gx - hk
                );
                active += usize::from(gx > hk - 1e-9);
            }
        }
        assert!(worst <= 5e-5, "active-set and Clarabel {worst:e} apart");
        assert!(
            active > 100,
            "only {active} inequalities active over the trials"
        );
    }

    /// One cone `‖(x₀, x₁)‖ <= 1` and a soft pull of the point 10 along direction φ: Clarabel
    /// puts it on the circle (1 from the centre to 1e-6), the active-set backend's inscribed
    /// N-gon on the polygon: its reach along φ is within [cos(π/N), 1], cos(π/N) exactly (1e-6)
    /// on a facet's normal and 1 on a vertex, and it never leaves the disc (conservative).
    #[test]
    fn the_tube_polygon_reaches_cos_pi_over_n_of_the_cone_in_every_direction() {
        let solve = |backend: Backend, facets: usize, phi: f64| {
            let mut qp = Qp::new(3, 1, 0, 1, vec![1.0, 1.0, 1e6], 50, backend, facets).unwrap();
            let (c, s) = (phi.cos(), phi.sin());
            // Row 0: c x0 + s x1 + σ = 10. Cone: s = b - A x = (1, x0, x1).
            let a = [c, s, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0];
            qp.a.copy_from_slice(&a);
            qp.b.copy_from_slice(&[10.0, 1.0, 0.0, 0.0]);
            for (k, v) in a.iter().enumerate() {
                if *v != 0.0 {
                    qp.declare(k / 3, k % 3);
                }
            }
            qp.freeze();
            qp.solve().unwrap();
            (qp.x[0] * c + qp.x[1] * s, qp.x[0].hypot(qp.x[1]))
        };
        for facets in [4usize, 8, 16, 64] {
            let apothem = (std::f64::consts::PI / facets as f64).cos();
            let step = std::f64::consts::TAU / facets as f64;
            for k in 0..40 {
                let phi = 0.3 + std::f64::consts::TAU * k as f64 / 40.0;
                let (reach, radius) = solve(Backend::ActiveSet, facets, phi);
                assert!(
                    reach >= apothem - 1e-6 && radius <= 1.0 + 1e-9,
                    "N {facets}, φ {phi}: reach {reach}, radius {radius}"
                );
                let (_, cone) = solve(Backend::Clarabel, facets, phi);
                assert!((cone - 1.0).abs() < 1e-6, "Clarabel radius {cone}");
            }
            // On a facet's normal (θ = 2π j / N) exactly the apothem; on a vertex 1.
            let (on_facet, _) = solve(Backend::ActiveSet, facets, 3.0 * step);
            assert!((on_facet - apothem).abs() < 1e-6, "N {facets}: {on_facet}");
            let (on_vertex, _) = solve(Backend::ActiveSet, facets, 3.5 * step);
            assert!((on_vertex - 1.0).abs() < 1e-6, "N {facets}: {on_vertex}");
        }
    }

    #[test]
    fn an_infeasible_qp_is_the_same_error_on_both_backends() {
        // x0 <= -1 and -x0 <= -1 (x0 >= 1), with an equality row beside them.
        let s = QpSnapshot {
            n: 3,
            p_diag: vec![1.0; 3],
            a_eq: vec![0.0, 1.0, 1.0],
            b_eq: vec![0.5],
            g: vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0],
            h: vec![-1.0, -1.0],
            soc_count: 0,
            x: Vec::new(),
        };
        assert_eq!(
            s.solve(Backend::ActiveSet),
            Err("PrimalInfeasible".to_string())
        );
        assert_eq!(
            s.solve(Backend::Clarabel),
            Err("PrimalInfeasible".to_string())
        );
    }
}
