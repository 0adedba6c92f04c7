//! The per-tick QP, with a structure fixed at construction:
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
    /// Clarabel's solution of it.
    pub x: Vec<f64>,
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
    /// The pattern grew during this tick's fill (the solver is set up again).
    widened: bool,
    /// Clarabel solvers set up so far (1 after the first tick while the pattern holds).
    pub setups: u32,
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub iterations: u32,
}

/// Clarabel did not return a usable solution.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFailure {
    pub status: String,
}

impl Qp {
    pub fn new(
        n: usize,
        neq: usize,
        nin: usize,
        nsoc: usize,
        p_diag: Vec<f64>,
        max_iter: u32,
    ) -> Qp {
        let m = neq + nin + 3 * nsoc;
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
        Qp {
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
            widened: false,
            setups: 0,
            x: vec![0.0; n],
            z: vec![0.0; m],
            iterations: 0,
        }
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

    pub fn solve(&mut self) -> Result<(), SolveFailure> {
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
