//! PPCA motion models (Vergara Perico, De Schutter and Aertbeliën, RA-L 2019): a path
//! `f(s, χ) = W(s) χ + b(s)` over the progress `s ∈ [0, 1]`, learned by probabilistic PCA
//! (Tipping and Bishop 1999) from demonstrations resampled to `n` points and aligned. `χ` has the
//! prior `N(0, I)`; the model's covariance at `s` is `W(s) W(s)ᵀ + σ² I`.
//!
//! Learning lives in `apprentice-ppca`; this module holds what is learned (the JSON stored as a
//! [`crate::SkillModel`] of family `ppca`) and its evaluation between the learned points (linear
//! interpolation), which the controller needs without the learning code.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A PPCA plan (issue 16), carried in `plan_t.report_json` ([`crate::PlanReport::ppca`]): the
/// executor's reactive mode runs `model` inside the controller's QP (`[[ppca]]`, the Table I task
/// of `apprentice-control`) with its end pulled to `target`, instead of a path through the knots.
/// The knots are the controller's predicted motion (what the operator previews); the approval
/// digest covers the plan's bytes, this included, so what runs is what was approved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PpcaPlan {
    /// The end effector (robot end-effector name) whose frame origin follows the model.
    pub effector: String,
    /// The model of that point, robot base frame, metres (`dim` 3).
    pub model: PpcaModel,
    /// Where the path's end goes (`f(1, χ) → target`), robot base frame, metres.
    pub target: [f64; 3],
    /// The tool's orientation: a hard axis lock (goal frame = the robot base), which leaves the
    /// rotation about the axis free; None: Table I's soft orientation task (the start's held).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_lock: Option<crate::AxisLock>,
}

/// A learned PPCA path model. `mean[i]` and `basis[k][i]` are the values at `s_i = i / (n - 1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PpcaModel {
    pub name: String,
    /// Dimension of one path point (3 for a tool position).
    pub dim: usize,
    /// `b(s_i)`: `n` rows of `dim`.
    pub mean: Vec<Vec<f64>>,
    /// `W(s_i)` by column: `m` basis functions, each `n` rows of `dim`.
    pub basis: Vec<Vec<Vec<f64>>>,
    /// Isotropic noise variance: the mean of the discarded eigenvalues of the sample covariance.
    pub sigma2: f64,
    /// Every eigenvalue of the sample covariance (divided by the number of demos, the maximum
    /// likelihood estimate) that is not structurally zero, largest first: one per demo.
    pub eigenvalues: Vec<f64>,
    /// How many demonstrations the model was fitted from.
    pub demos: usize,
    /// Fraction of the total variance the `m` kept components explain.
    pub explained_variance: f64,
}

impl PpcaModel {
    /// Number of learned points `n`.
    pub fn points(&self) -> usize {
        self.mean.len()
    }

    /// Number of basis functions (latent dimension) `m`.
    pub fn components(&self) -> usize {
        self.basis.len()
    }

    /// The segment `[i, i + 1]` holding `s` (clamped to `[0, 1]`) and the fraction along it.
    fn locate(&self, s: f64) -> (usize, f64) {
        let n = self.points();
        if n < 2 {
            return (0, 0.0);
        }
        let x = s.clamp(0.0, 1.0) * (n - 1) as f64;
        let i = (x.floor() as usize).min(n - 2);
        (i, x - i as f64)
    }

    fn lerp(rows: &[Vec<f64>], i: usize, t: f64, out: &mut [f64]) {
        let (a, b) = (&rows[i], rows.get(i + 1).unwrap_or(&rows[i]));
        for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
            *o = x + t * (y - x);
        }
    }

    /// `b(s)`.
    pub fn mean_at(&self, s: f64) -> Vec<f64> {
        let (i, t) = self.locate(s);
        let mut out = vec![0.0; self.dim];
        Self::lerp(&self.mean, i, t, &mut out);
        out
    }

    /// `W(s)` as `dim` rows of `m`.
    pub fn basis_at(&self, s: f64) -> Vec<Vec<f64>> {
        let (i, t) = self.locate(s);
        let mut out = vec![vec![0.0; self.components()]; self.dim];
        let mut col = vec![0.0; self.dim];
        for (k, w) in self.basis.iter().enumerate() {
            Self::lerp(w, i, t, &mut col);
            for (row, c) in out.iter_mut().zip(&col) {
                row[k] = *c;
            }
        }
        out
    }

    /// `f(s, χ) = W(s) χ + b(s)`; `chi` has `m` entries (missing ones read as 0).
    pub fn eval(&self, s: f64, chi: &[f64]) -> Vec<f64> {
        let (i, t) = self.locate(s);
        let mut out = vec![0.0; self.dim];
        Self::lerp(&self.mean, i, t, &mut out);
        let mut col = vec![0.0; self.dim];
        for (w, c) in self.basis.iter().zip(chi) {
            Self::lerp(w, i, t, &mut col);
            for (o, x) in out.iter_mut().zip(&col) {
                *o += c * x;
            }
        }
        out
    }

    /// `∂f/∂s` at `s` (the slope of the segment holding `s`; one-sided at the ends).
    pub fn ds(&self, s: f64, chi: &[f64]) -> Vec<f64> {
        let n = self.points();
        if n < 2 {
            return vec![0.0; self.dim];
        }
        let (i, _) = self.locate(s);
        let scale = (n - 1) as f64;
        (0..self.dim)
            .map(|d| {
                let mut v = self.mean[i + 1][d] - self.mean[i][d];
                for (w, c) in self.basis.iter().zip(chi) {
                    v += c * (w[i + 1][d] - w[i][d]);
                }
                v * scale
            })
            .collect()
    }

    /// The model's variance per coordinate at `s`: the diagonal of `W(s) W(s)ᵀ + σ² I`.
    pub fn variance_at(&self, s: f64) -> Vec<f64> {
        let w = self.basis_at(s);
        w.iter()
            .map(|row| row.iter().map(|x| x * x).sum::<f64>() + self.sigma2)
            .collect()
    }

    /// Structural checks a model read from JSON must pass: shapes consistent, values finite,
    /// `σ² >= 0`. The error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.points();
        if self.dim == 0 {
            return Err("dim: must be >= 1".into());
        }
        if n < 2 {
            return Err(format!("mean: needs >= 2 points, has {n}"));
        }
        let check = |what: String, rows: &[Vec<f64>]| -> Result<(), String> {
            if rows.len() != n {
                return Err(format!("{what}: has {} points, mean has {n}", rows.len()));
            }
            for (i, r) in rows.iter().enumerate() {
                if r.len() != self.dim {
                    return Err(format!(
                        "{what}[{i}]: has {} values, dim is {}",
                        r.len(),
                        self.dim
                    ));
                }
                if let Some(j) = r.iter().position(|x| !x.is_finite()) {
                    return Err(format!("{what}[{i}][{j}]: not finite"));
                }
            }
            Ok(())
        };
        check("mean".into(), &self.mean)?;
        for (k, w) in self.basis.iter().enumerate() {
            check(format!("basis[{k}]"), w)?;
        }
        if !(self.sigma2.is_finite() && self.sigma2 >= 0.0) {
            return Err(format!(
                "sigma2: must be >= 0 and finite, got {}",
                self.sigma2
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> PpcaModel {
        // Three points on the x axis; one basis function lifting the middle in z.
        PpcaModel {
            name: "t".into(),
            dim: 3,
            mean: vec![
                vec![0.0, 0.0, 0.0],
                vec![1.0, 0.0, 0.0],
                vec![2.0, 0.0, 0.0],
            ],
            basis: vec![vec![
                vec![0.0, 0.0, 0.0],
                vec![0.0, 0.0, 2.0],
                vec![0.0, 0.0, 0.0],
            ]],
            sigma2: 0.01,
            eigenvalues: vec![4.0, 0.0],
            demos: 2,
            explained_variance: 1.0,
        }
    }

    #[test]
    fn evaluation_interpolates_between_points() {
        let m = model();
        assert_eq!(m.mean_at(0.25), vec![0.5, 0.0, 0.0]);
        assert_eq!(m.eval(0.5, &[0.5]), vec![1.0, 0.0, 1.0]);
        assert_eq!(m.eval(0.75, &[1.0]), vec![1.5, 0.0, 1.0]);
        // Clamped outside [0, 1].
        assert_eq!(m.eval(-1.0, &[1.0]), vec![0.0, 0.0, 0.0]);
        assert_eq!(m.eval(2.0, &[1.0]), vec![2.0, 0.0, 0.0]);
        assert_eq!(m.basis_at(0.25), vec![vec![0.0], vec![0.0], vec![1.0]]);
        // ∂f/∂s: 2 m per unit of s along x, ±4 in z for χ = 1.
        assert_eq!(m.ds(0.2, &[1.0]), vec![2.0, 0.0, 4.0]);
        assert_eq!(m.ds(0.8, &[1.0]), vec![2.0, 0.0, -4.0]);
        assert_eq!(m.ds(1.0, &[1.0]), vec![2.0, 0.0, -4.0]);
        let v = m.variance_at(0.5);
        assert!((v[2] - 4.01).abs() < 1e-12 && (v[0] - 0.01).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_field() {
        let mut m = model();
        assert_eq!(m.validate(), Ok(()));
        m.basis[0][1][2] = f64::NAN;
        assert_eq!(m.validate(), Err("basis[0][1][2]: not finite".into()));
        let mut m = model();
        m.mean[2].pop();
        assert_eq!(m.validate(), Err("mean[2]: has 2 values, dim is 3".into()));
        let mut m = model();
        m.sigma2 = -1.0;
        assert!(m.validate().unwrap_err().starts_with("sigma2"));
    }
}
