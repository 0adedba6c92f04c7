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

/// A learned PPCA path model, flat in memory (one allocation for `b`, one for `W`):
///
/// - `b(s_i)`, the mean at `s_i = i / (n - 1)`: [`Self::mean`] is `n · dim` values, row-major,
///   point `i`'s coordinate `c` at `i · dim + c` ([`Self::mean_point`]).
/// - `W(s_i)` by column: [`Self::basis`] is `m · n · dim` values, basis function `k` (a
///   contiguous block of `n · dim`, [`Self::basis_fn`]) then point then coordinate: `W(s_i)[c][k]`
///   at `(k · n + i) · dim + c` ([`Self::basis_point`]).
///
/// The JSON form is [`PpcaModelRows`] (nested rows, `mean[i]` and `basis[k][i]`), unchanged from
/// the nested model it replaced: reading checks the shapes (the error names the field),
/// writing produces the same bytes as before.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "PpcaModelRows")]
pub struct PpcaModel {
    pub name: String,
    dim: usize,
    points: usize,
    mean: Vec<f64>,
    basis: Vec<f64>,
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

// The JSON form of `PpcaModel` (the schema's name is `PpcaModel`; its description, the doc comment
// below, is the one the nested model had).
/// A learned PPCA path model. `mean[i]` and `basis[k][i]` are the values at `s_i = i / (n - 1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(rename = "PpcaModel")]
pub struct PpcaModelRows {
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

impl TryFrom<PpcaModelRows> for PpcaModel {
    type Error = String;

    /// Flattens the rows; every row must have `dim` values and every basis function as many
    /// points as the mean (the error names the field, e.g. `basis[0]: has 99 points, mean has
    /// 100`).
    fn try_from(r: PpcaModelRows) -> Result<PpcaModel, String> {
        if r.dim == 0 {
            return Err("dim: must be >= 1".into());
        }
        let n = r.mean.len();
        let rows = |what: &dyn Fn() -> String, rows: &[Vec<f64>], out: &mut Vec<f64>| {
            if rows.len() != n {
                return Err(format!(
                    "{}: has {} points, mean has {n}",
                    what(),
                    rows.len()
                ));
            }
            for (i, row) in rows.iter().enumerate() {
                if row.len() != r.dim {
                    return Err(format!(
                        "{}[{i}]: has {} values, dim is {}",
                        what(),
                        row.len(),
                        r.dim
                    ));
                }
                out.extend_from_slice(row);
            }
            Ok(())
        };
        let mut mean = Vec::with_capacity(n * r.dim);
        rows(&|| "mean".into(), &r.mean, &mut mean)?;
        let mut basis = Vec::with_capacity(r.basis.len() * n * r.dim);
        for (k, w) in r.basis.iter().enumerate() {
            rows(&|| format!("basis[{k}]"), w, &mut basis)?;
        }
        Ok(PpcaModel {
            name: r.name,
            dim: r.dim,
            points: n,
            mean,
            basis,
            sigma2: r.sigma2,
            eigenvalues: r.eigenvalues,
            demos: r.demos,
            explained_variance: r.explained_variance,
        })
    }
}

impl From<&PpcaModel> for PpcaModelRows {
    fn from(m: &PpcaModel) -> PpcaModelRows {
        let rows = |v: &[f64]| v.chunks(m.dim).map(<[f64]>::to_vec).collect::<Vec<_>>();
        PpcaModelRows {
            name: m.name.clone(),
            dim: m.dim,
            mean: rows(&m.mean),
            basis: (0..m.components()).map(|k| rows(m.basis_fn(k))).collect(),
            sigma2: m.sigma2,
            eigenvalues: m.eigenvalues.clone(),
            demos: m.demos,
            explained_variance: m.explained_variance,
        }
    }
}

/// `n` rows of `dim` values out of a flat slice, serialised as nested arrays without building them.
struct Rows<'a> {
    values: &'a [f64],
    dim: usize,
}

impl Serialize for Rows<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.values.chunks(self.dim))
    }
}

struct Basis<'a>(&'a PpcaModel);

impl Serialize for Basis<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let m = self.0;
        s.collect_seq((0..m.components()).map(|k| Rows {
            values: m.basis_fn(k),
            dim: m.dim,
        }))
    }
}

impl Serialize for PpcaModel {
    /// The fields of [`PpcaModelRows`] in its order, the rows written straight from the flat
    /// arrays (no nested copy).
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("PpcaModel", 8)?;
        st.serialize_field("name", &self.name)?;
        st.serialize_field("dim", &self.dim)?;
        st.serialize_field(
            "mean",
            &Rows {
                values: &self.mean,
                dim: self.dim,
            },
        )?;
        st.serialize_field("basis", &Basis(self))?;
        st.serialize_field("sigma2", &self.sigma2)?;
        st.serialize_field("eigenvalues", &self.eigenvalues)?;
        st.serialize_field("demos", &self.demos)?;
        st.serialize_field("explained_variance", &self.explained_variance)?;
        st.end()
    }
}

impl JsonSchema for PpcaModel {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        PpcaModelRows::schema_name()
    }

    fn schema_id() -> std::borrow::Cow<'static, str> {
        PpcaModelRows::schema_id()
    }

    fn inline_schema() -> bool {
        PpcaModelRows::inline_schema()
    }

    fn json_schema(g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        PpcaModelRows::json_schema(g)
    }
}

impl PpcaModel {
    /// A model from flat arrays (layout in the type's doc): `mean` of `n · dim` values, `basis`
    /// of `m · n · dim`; `eigenvalues`, `demos` and `explained_variance` start empty / 0 (public
    /// fields). Shapes are checked here, values by [`Self::validate`].
    pub fn from_flat(
        name: &str,
        dim: usize,
        mean: Vec<f64>,
        basis: Vec<f64>,
        sigma2: f64,
    ) -> Result<PpcaModel, String> {
        if dim == 0 {
            return Err("dim: must be >= 1".into());
        }
        if !mean.len().is_multiple_of(dim) {
            return Err(format!(
                "mean: {} values is not a whole number of points of dim {dim}",
                mean.len()
            ));
        }
        let n = mean.len() / dim;
        // (a multiple of 0 is 0 only: no basis values without a mean)
        if !basis.len().is_multiple_of(mean.len()) {
            return Err(format!(
                "basis: {} values is not a whole number of functions of {} values",
                basis.len(),
                mean.len()
            ));
        }
        Ok(PpcaModel {
            name: name.into(),
            dim,
            points: n,
            mean,
            basis,
            sigma2,
            eigenvalues: Vec::new(),
            demos: 0,
            explained_variance: 0.0,
        })
    }

    /// Dimension of one path point (3 for a tool position).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of learned points `n`.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Number of basis functions (latent dimension) `m`.
    pub fn components(&self) -> usize {
        if self.mean.is_empty() {
            0
        } else {
            self.basis.len() / self.mean.len()
        }
    }

    /// `b(s_i)` for every `i`: `n · dim` values, row-major (stride `dim`).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The mean, mutable (e.g. to shift the path; the shape is fixed).
    pub fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    /// `b(s_i)`: `dim` values.
    pub fn mean_point(&self, i: usize) -> &[f64] {
        &self.mean[i * self.dim..(i + 1) * self.dim]
    }

    /// The mean's points, each `dim` values.
    pub fn mean_points(&self) -> std::slice::ChunksExact<'_, f64> {
        self.mean.chunks_exact(self.dim)
    }

    /// Every basis function: `m · n · dim` values (strides `n · dim`, `dim`, 1).
    pub fn basis(&self) -> &[f64] {
        &self.basis
    }

    /// The basis functions, mutable (the shape is fixed).
    pub fn basis_mut(&mut self) -> &mut [f64] {
        &mut self.basis
    }

    /// Basis function `k` at every point: `n · dim` values, row-major (stride `dim`).
    pub fn basis_fn(&self, k: usize) -> &[f64] {
        let len = self.mean.len();
        &self.basis[k * len..(k + 1) * len]
    }

    /// Column `k` of `W(s_i)`: `dim` values.
    pub fn basis_point(&self, k: usize, i: usize) -> &[f64] {
        let at = (k * self.points + i) * self.dim;
        &self.basis[at..at + self.dim]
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

    /// Adds `scale · (row i + t (row i+1 - row i))` of a flat `n x dim` array to `out`.
    fn lerp_add(&self, rows: &[f64], i: usize, t: f64, scale: f64, out: &mut [f64]) {
        let d = self.dim;
        let a = &rows[i * d..(i + 1) * d];
        let b = rows.get((i + 1) * d..(i + 2) * d).unwrap_or(a);
        for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
            *o += scale * (x + t * (y - x));
        }
    }

    /// `b(s)`.
    pub fn mean_at(&self, s: f64) -> Vec<f64> {
        let (i, t) = self.locate(s);
        let mut out = vec![0.0; self.dim];
        self.lerp_add(&self.mean, i, t, 1.0, &mut out);
        out
    }

    /// `W(s)` as `dim` rows of `m`.
    pub fn basis_at(&self, s: f64) -> Vec<Vec<f64>> {
        let (i, t) = self.locate(s);
        let mut out = vec![vec![0.0; self.components()]; self.dim];
        let mut col = vec![0.0; self.dim];
        for k in 0..self.components() {
            col.fill(0.0);
            self.lerp_add(self.basis_fn(k), i, t, 1.0, &mut col);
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
        self.lerp_add(&self.mean, i, t, 1.0, &mut out);
        for (k, c) in chi.iter().enumerate().take(self.components()) {
            self.lerp_add(self.basis_fn(k), i, t, *c, &mut out);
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
        let d = self.dim;
        (0..d)
            .map(|c| {
                let mut v = self.mean[(i + 1) * d + c] - self.mean[i * d + c];
                for (k, x) in chi.iter().enumerate().take(self.components()) {
                    let w = self.basis_fn(k);
                    v += x * (w[(i + 1) * d + c] - w[i * d + c]);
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

    /// The checks a model read from JSON must pass beyond its shapes (those are checked when it
    /// is read or made): at least 2 points, values finite, `σ² >= 0`. The error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.points();
        if n < 2 {
            return Err(format!("mean: needs >= 2 points, has {n}"));
        }
        let d = self.dim;
        if let Some(j) = self.mean.iter().position(|x| !x.is_finite()) {
            return Err(format!("mean[{}][{}]: not finite", j / d, j % d));
        }
        if let Some(j) = self.basis.iter().position(|x| !x.is_finite()) {
            let len = n * d;
            return Err(format!(
                "basis[{}][{}][{}]: not finite",
                j / len,
                (j % len) / d,
                j % d
            ));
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

    fn rows() -> PpcaModelRows {
        // Three points on the x axis; one basis function lifting the middle in z.
        PpcaModelRows {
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

    fn model() -> PpcaModel {
        rows().try_into().unwrap()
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
    fn the_flat_layout_has_the_documented_strides() {
        let m = model();
        assert_eq!((m.dim(), m.points(), m.components()), (3, 3, 1));
        assert_eq!(m.mean(), &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0]);
        assert_eq!(m.mean_point(1), &[1.0, 0.0, 0.0]);
        // W(s_1)[2][0] at (0 · 3 + 1) · 3 + 2 = 5
        assert_eq!(m.basis()[5], 2.0);
        assert_eq!(m.basis_point(0, 1), &[0.0, 0.0, 2.0]);
        assert_eq!(m.basis_fn(0).len(), 9);
        let flat =
            PpcaModel::from_flat("t", 3, m.mean().to_vec(), m.basis().to_vec(), 0.01).unwrap();
        assert_eq!((flat.points(), flat.components()), (3, 1));
        assert_eq!(flat.eval(0.5, &[0.5]), m.eval(0.5, &[0.5]));
        assert_eq!(
            PpcaModel::from_flat("t", 3, vec![0.0; 8], vec![], 0.0).unwrap_err(),
            "mean: 8 values is not a whole number of points of dim 3"
        );
        assert_eq!(
            PpcaModel::from_flat("t", 3, vec![0.0; 9], vec![0.0; 10], 0.0).unwrap_err(),
            "basis: 10 values is not a whole number of functions of 9 values"
        );
        assert_eq!(
            PpcaModel::from_flat("t", 0, vec![], vec![], 0.0).unwrap_err(),
            "dim: must be >= 1"
        );
    }

    #[test]
    fn the_json_is_the_nested_rows_byte_for_byte() {
        let m = model();
        let r = rows();
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            serde_json::to_string(&r).unwrap()
        );
        assert_eq!(
            serde_json::to_string_pretty(&m).unwrap(),
            serde_json::to_string_pretty(&r).unwrap()
        );
        assert_eq!(PpcaModelRows::from(&m), r);
        let back: PpcaModel = serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn validation_names_the_field() {
        let mut m = model();
        assert_eq!(m.validate(), Ok(()));
        // basis[0][1][2]: (0 · 3 + 1) · 3 + 2
        m.basis_mut()[5] = f64::NAN;
        assert_eq!(m.validate(), Err("basis[0][1][2]: not finite".into()));
        let mut m = model();
        m.mean_mut()[7] = f64::INFINITY;
        assert_eq!(m.validate(), Err("mean[2][1]: not finite".into()));
        let mut m = model();
        m.sigma2 = -1.0;
        assert!(m.validate().unwrap_err().starts_with("sigma2"));
        // Shapes: refused when read.
        let mut r = rows();
        r.mean[2].pop();
        assert_eq!(
            PpcaModel::try_from(r).unwrap_err(),
            "mean[2]: has 2 values, dim is 3"
        );
        let mut r = rows();
        r.basis[0].pop();
        assert_eq!(
            PpcaModel::try_from(r).unwrap_err(),
            "basis[0]: has 2 points, mean has 3"
        );
        let mut r = rows();
        r.basis[0][1].push(0.0);
        let text = serde_json::to_string(&r).unwrap();
        let err = serde_json::from_str::<PpcaModel>(&text)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("basis[0][1]: has 4 values, dim is 3"),
            "{err}"
        );
    }
}
