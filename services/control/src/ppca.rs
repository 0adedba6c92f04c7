//! PPCA path models driven by the controller (Vergara Perico et al., RA-L 2019, section IV): the
//! tool point follows `f(s, χ) = W(s) χ + b(s)`, the latent variables `χ` are pulled to zero
//! (stay close to what was demonstrated) and the path's end is pulled to a target with a
//! first-order time constant (0.125 s in the paper).
//!
//! In the controller (`[[ppca]]` in the task file, [`crate::task::PpcaConfig`]) `χ̇` are
//! feature variables of the QP, beside `q̇` and the progress `ṡ`:
//!
//! ```text
//! J_v q̇ - t(s) ṡ - W(u) χ̇ + σ = -k (p - f(u, χ))     tool attached to the path (u: s as a model parameter)
//!                      ṡ + σ = v_ref(s)             progress: trapezoid, force hold / reverse
//!                   W(1) χ̇ + σ = -(f(1, χ) - target) / τ
//!                        χ̇ + σ = -k_χ χ
//! ```
//!
//! so the robot's limits (joint, workspace) bend `χ` through the attachment rows. The default
//! task file (the paper's Table I of constraints) is [`TABLE_I_TOML`], `services/control/tasks/
//! ppca_table1.toml`.
//!
//! [`PpcaReference`] is the model alone, without the robot: the same two latent task functions
//! integrated by weighted least squares (the kinematic prediction of where the path goes).

use apprentice_contract::PpcaModel;

use crate::{ControlError, TaskConfig, TaskError};

/// The default task file for a PPCA model on iiwa14's `flange` (Table I; see the file's header).
pub const TABLE_I_TOML: &str = include_str!("../tasks/ppca_table1.toml");

/// [`TABLE_I_TOML`] with `model` in its `[[ppca]]` entry.
pub fn default_task(model: PpcaModel) -> Result<TaskConfig, TaskError> {
    let mut t = TaskConfig::from_toml_str(TABLE_I_TOML)?;
    t.set_ppca_model(0, model)?;
    Ok(t)
}

/// A PPCA model and its latent state.
#[derive(Debug, Clone)]
pub struct PpcaReference {
    pub model: PpcaModel,
    pub chi: Vec<f64>,
    /// τ of the end-to-target task function (s).
    pub time_constant_s: f64,
    pub target_weight: f64,
    /// `k_χ` (1/s) and weight of `χ̇ = -k_χ χ`.
    pub latent_gain: f64,
    pub latent_weight: f64,
}

impl PpcaReference {
    /// A model of 3-D tool positions; `χ = 0` (the mean path). Defaults: τ = 0.125 s (the
    /// paper's), target weight 1, latent gain 1/s, latent weight 1e-6 (small: among the χ that reach the target it picks the
    /// smallest, without biasing the end).
    pub fn new(model: PpcaModel) -> Result<PpcaReference, ControlError> {
        model
            .validate()
            .map_err(|e| ControlError::Input(format!("ppca model {}: {e}", model.name)))?;
        if model.dim() != 3 {
            return Err(ControlError::Input(format!(
                "ppca model {}: dim {} (tool positions need 3)",
                model.name,
                model.dim()
            )));
        }
        let m = model.components();
        Ok(PpcaReference {
            model,
            chi: vec![0.0; m],
            time_constant_s: 0.125,
            target_weight: 1.0,
            latent_gain: 1.0,
            latent_weight: 1e-6,
        })
    }

    /// `f(1, χ)`.
    pub fn end(&self) -> [f64; 3] {
        let e = self.model.eval(1.0, &self.chi);
        [e[0], e[1], e[2]]
    }

    /// One tick: `χ += χ̇ dt` with `χ̇` the weighted least-squares solution above; without a
    /// target only the pull to zero acts.
    pub fn step(&mut self, target: Option<[f64; 3]>, dt: f64) {
        let m = self.chi.len();
        if m == 0 {
            return;
        }
        let w1 = self.model.basis_at(1.0); // 3 x m
        let end = self.end();
        let (wt, wc) = (self.target_weight, self.latent_weight);
        // Normal equations, m x m, solved by Gaussian elimination with partial pivoting.
        let mut a = vec![vec![0.0; m + 1]; m];
        for r in 0..m {
            for c in 0..m {
                let mut v: f64 = 0.0;
                if target.is_some() {
                    v = wt * (0..3).map(|k| w1[k][r] * w1[k][c]).sum::<f64>();
                }
                if r == c {
                    v += wc;
                }
                a[r][c] = v;
            }
            let mut rhs = -wc * self.latent_gain * self.chi[r];
            if let Some(t) = target {
                rhs -= wt
                    * (0..3)
                        .map(|k| w1[k][r] * (end[k] - t[k]) / self.time_constant_s)
                        .sum::<f64>();
            }
            a[r][m] = rhs;
        }
        let Some(chidot) = gauss(a) else { return };
        for (c, d) in self.chi.iter_mut().zip(chidot) {
            *c += d * dt;
        }
    }

    /// `f(s_i, χ)` at the model's points.
    pub fn waypoints(&self) -> Vec<[f64; 3]> {
        let n = self.model.points();
        (0..n)
            .map(|i| {
                let p = self.model.eval(i as f64 / (n - 1) as f64, &self.chi);
                [p[0], p[1], p[2]]
            })
            .collect()
    }
}

fn gauss(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let m = a.len();
    for col in 0..m {
        let piv = (col..m).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        for r in 0..m {
            if r != col {
                let f = a[r][col] / a[col][col];
                let pivot_row = a[col].clone();
                for (x, p) in a[r].iter_mut().zip(pivot_row).skip(col) {
                    *x -= f * p;
                }
            }
        }
    }
    Some((0..m).map(|r| a[r][m] / a[r][r]).collect())
}
