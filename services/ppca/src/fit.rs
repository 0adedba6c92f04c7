//! Probabilistic PCA by maximum likelihood (Tipping and Bishop, 1999, section 3.2).
//!
//! Each aligned demonstration is one sample `t_k ∈ R^D`, `D = n · dim` (its points one after the
//! other). With the sample covariance `S = 1/N Σ (t_k - μ)(t_k - μ)ᵀ`, eigenvalues
//! `λ_1 >= ... >= λ_D` and eigenvectors `U`:
//!
//! ```text
//! b = μ,   σ² = 1/(D - m) Σ_{j>m} λ_j,   W = U_m (Λ_m - σ² I)^{1/2}
//! ```
//!
//! (the rotation `R` of the paper taken as `I`). `S` is never formed: with `N` demonstrations
//! (`N << D`) the eigenpairs of `S` with non-zero eigenvalues come from the `N x N` Gram matrix
//! `G = X Xᵀ` of the centred `N x D` data matrix `X` (the "snapshot" method): with
//! `G u_j = e_j u_j`, `λ_j = e_j / N` and `U_j = Xᵀ u_j / √e_j` (faer's self-adjoint
//! eigendecomposition of `G`, `O(N² D)` for `G` and `O(m N D)` for the kept `U_j`); the other
//! `D - N` eigenvalues are exactly 0 and enter `σ²` only through `D - m`. Forming `G` squares the
//! singular values, so an eigenvalue below about `1e-15 λ_1` is rounding, not signal: it is
//! clamped at 0, and a kept direction whose `e_j` is that small gets a zero basis function (its
//! `√(λ_j - σ²)` is 0 to rounding anyway). It replaced faer's thin SVD of `X` (same results:
//! the LASA comparison with scikit-learn's PCA and the hand-computed cases of `tests/model.rs`),
//! which for these short, wide matrices cost more than NumPy's whole fit (services/ppca/README.md).

use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::{PpcaError, PpcaModel};

/// How many basis functions to keep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Components {
    /// Exactly this many (at most `N - 1` for `N` demonstrations).
    Fixed(usize),
    /// The fewest whose eigenvalues explain at least this fraction of the total variance.
    ExplainedVariance(f64),
}

/// Fits the model to aligned demonstrations (equal length `n`, equal dimension; checked by
/// [`crate::prepare`]).
pub fn fit_aligned(
    name: &str,
    demos: &[Vec<Vec<f64>>],
    components: Components,
) -> Result<PpcaModel, PpcaError> {
    let n_demos = demos.len();
    if n_demos < 2 {
        return Err(PpcaError::TooFewDemos { found: n_demos });
    }
    let n = demos[0].len();
    let dim = demos[0].first().map_or(0, Vec::len);
    if dim == 0 {
        return Err(PpcaError::EmptyPoint { demo: 0 });
    }
    let d = n * dim;
    let flat: Vec<Vec<f64>> = demos
        .iter()
        .map(|p| p.iter().flatten().copied().collect())
        .collect();
    let mut mean = vec![0.0; d];
    for t in &flat {
        for (m, x) in mean.iter_mut().zip(t) {
            *m += x;
        }
    }
    for m in &mut mean {
        *m /= n_demos as f64;
    }
    let x = Mat::from_fn(n_demos, d, |k, j| flat[k][j] - mean[j]);
    let gram = &x * x.transpose();
    let evd = gram
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|_| PpcaError::Eigen)?;
    let e = evd.S().column_vector();
    let e_max = (0..e.nrows()).map(|j| e[j]).fold(0.0_f64, f64::max);
    // (faer sorts them non-decreasing; the order is made explicit, largest first)
    let mut order: Vec<usize> = (0..e.nrows()).collect();
    order.sort_by(|&a, &b| e[b].total_cmp(&e[a]));
    let floor = 1e-15 * e_max * n_demos as f64;
    let e_sorted: Vec<f64> = order
        .iter()
        .map(|&j| if e[j] > floor { e[j] } else { 0.0 })
        .collect();
    let lambda: Vec<f64> = e_sorted.iter().map(|v| v / n_demos as f64).collect();
    let total: f64 = lambda.iter().sum();
    let scale = mean.iter().map(|m| m * m).sum::<f64>() / d as f64;
    if total <= 1e-24 * scale.max(1.0) {
        return Err(PpcaError::IdenticalDemos {
            demos: n_demos,
            variance: total,
        });
    }
    // The centred data has rank at most N - 1.
    let max = (n_demos - 1).min(d - 1);
    let m = match components {
        Components::Fixed(m) => {
            if m > max {
                return Err(PpcaError::TooManyComponents {
                    requested: m,
                    demos: n_demos,
                    max,
                });
            }
            m
        }
        Components::ExplainedVariance(f) => {
            if !(f > 0.0 && f <= 1.0) {
                return Err(PpcaError::BadFraction(f));
            }
            let mut acc = 0.0;
            let mut m = 0;
            while m < max && acc < f * total * (1.0 - 1e-12) {
                acc += lambda[m];
                m += 1;
            }
            m
        }
    };
    let sigma2 = lambda[m..].iter().sum::<f64>() / (d - m) as f64;
    // Xᵀ u for every eigenvector at once (D x N, column-major: column `col` is the D values of
    // one direction, point by point, as the model stores a basis function)
    let xt_u = x.transpose() * evd.U();
    let mut basis = Vec::with_capacity(m * d);
    for k in 0..m {
        let col = order[k];
        let a = (lambda[k] - sigma2).max(0.0).sqrt();
        // U_k = Xᵀ u_k / √e_k, scaled by a; zero where e_k is rounding
        let scale = if e_sorted[k] > 0.0 {
            a / e_sorted[k].sqrt()
        } else {
            0.0
        };
        basis.extend(xt_u.col(col).iter().map(|v| v * scale));
    }
    // (shapes right by construction: dim >= 1, mean n · dim, basis m · n · dim)
    let mut model = PpcaModel::from_flat(name, dim, mean, basis, sigma2)
        .map_err(|_| PpcaError::EmptyPoint { demo: 0 })?;
    model.eigenvalues = lambda.iter().copied().take(n_demos).collect();
    model.demos = n_demos;
    model.explained_variance = lambda[..m].iter().sum::<f64>() / total;
    Ok(model)
}

fn flat_len(model: &PpcaModel, y: &[Vec<f64>]) -> Result<Vec<f64>, PpcaError> {
    let flat: Vec<f64> = y.iter().flatten().copied().collect();
    let want = model.points() * model.dim();
    if flat.len() != want || y.len() != model.points() {
        return Err(PpcaError::WrongLength {
            expected: want,
            found: flat.len(),
        });
    }
    Ok(flat)
}

/// `Wᵀ W` (m x m) and `Wᵀ (y - b)` (m) for a path `y` of the model's shape.
fn normal_equations(model: &PpcaModel, y: &[Vec<f64>]) -> Result<(Mat<f64>, Vec<f64>), PpcaError> {
    let flat = flat_len(model, y)?;
    let m = model.components();
    let r: Vec<f64> = flat.iter().zip(model.mean()).map(|(a, b)| a - b).collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let wtw = Mat::from_fn(m, m, |a, b| dot(model.basis_fn(a), model.basis_fn(b)));
    let wtr = (0..m).map(|k| dot(model.basis_fn(k), &r)).collect();
    Ok((wtw, wtr))
}
fn solve(mut a: Mat<f64>, rhs: Vec<f64>, ridge: f64) -> Vec<f64> {
    let m = rhs.len();
    for k in 0..m {
        a[(k, k)] += ridge;
    }
    // W's columns are orthogonal (U_m scaled), so Wᵀ W is diagonal up to rounding; a diagonal
    // solve would do, the general one keeps this right for any W read from JSON.
    match a.llt(faer::Side::Lower) {
        Ok(llt) => {
            let mut b = Mat::from_fn(m, 1, |i, _| rhs[i]);
            faer::linalg::solvers::SolveCore::solve_in_place_with_conj(
                &llt,
                faer::Conj::No,
                b.as_mut(),
            );
            (0..m).map(|i| b[(i, 0)]).collect()
        }
        Err(_) => vec![0.0; m],
    }
}

/// The least-squares latent vector of a path `y` (`n` rows of `dim`): `χ = (WᵀW)⁻¹ Wᵀ (y - b)`,
/// the orthogonal projection onto the model's subspace (what PCA's transform gives).
pub fn project(model: &PpcaModel, y: &[Vec<f64>]) -> Result<Vec<f64>, PpcaError> {
    let (wtw, wtr) = normal_equations(model, y)?;
    Ok(solve(wtw, wtr, 0.0))
}

/// The posterior mean of `χ` given `y` (Tipping and Bishop eq. 7): `M⁻¹ Wᵀ (y - b)`,
/// `M = WᵀW + σ² I` (shrunk towards 0 where the model is uncertain).
pub fn posterior_mean(model: &PpcaModel, y: &[Vec<f64>]) -> Result<Vec<f64>, PpcaError> {
    let (wtw, wtr) = normal_equations(model, y)?;
    Ok(solve(wtw, wtr, model.sigma2))
}

/// `W χ + b` at the model's points, `χ` the projection of `y`.
pub fn reconstruct(model: &PpcaModel, y: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, PpcaError> {
    let chi = project(model, y)?;
    let mut flat = model.mean().to_vec();
    for (k, x) in chi.iter().enumerate() {
        for (o, w) in flat.iter_mut().zip(model.basis_fn(k)) {
            *o += w * x;
        }
    }
    Ok(flat.chunks(model.dim()).map(<[f64]>::to_vec).collect())
}
