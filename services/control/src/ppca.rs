//! PPCA path models driven by the controller (Vergara Perico et al., RA-L 2019, section IV): the
//! tool point follows `f(s, χ) = W(s) χ + b(s)`, the latent variables `χ` are pulled to zero
//! (stay close to what was demonstrated) and the path's end is pulled to a target with a
//! first-order time constant (0.125 s in the paper).
//!
//! Here `χ` is integrated beside the QP, not inside it: per tick its two soft task functions
//!
//! ```text
//! W(1) χ̇ = -(f(1, χ) - target) / τ     weight target_weight
//!      χ̇ = -latent_gain · χ            weight latent_weight
//! ```
//!
//! are solved by the same weighted least squares the QP would apply to them
//! (`(w_t W₁ᵀW₁ + w_χ I) χ̇ = -w_t W₁ᵀ e / τ - w_χ k_χ χ`), and the path `f(·, χ)` is handed
//! to a `[[path]]` of the task (`Controller::set_path_waypoints`), whose rows (progress with the
//! trapezoid, force-driven hold and reverse), orientation and limits do the rest. What this
//! leaves out of the paper's formulation: the coupling of `χ̇` with `q̇` through the tool
//! attachment rows (there the robot's limits can bend `χ`; here the tool follows a path that
//! moved, within the path rows' gain).

use apprentice_contract::PpcaModel;

use crate::ControlError;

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
        if model.dim != 3 {
            return Err(ControlError::Input(format!(
                "ppca model {}: dim {} (tool positions need 3)",
                model.name, model.dim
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
