//! `apprentice-ppca`: probabilistic PCA motion models (Vergara Perico, De Schutter and Aertbeliën,
//! RA-L 2019) learned from a handful of demonstrations. See README.md.
//!
//! Pipeline ([`learn`]): each demonstration is resampled to `n` points equally spaced in arc
//! length ([`resample`]), the set is aligned by DTW against its average, iterated ([`align`]), and
//! probabilistic PCA is fitted by maximum likelihood ([`fit`]). The result is the contract's
//! [`PpcaModel`], `f(s, χ) = W(s) χ + b(s)`.

pub mod align;
mod error;
pub mod fit;
pub mod resample;
pub mod usecase;

pub use apprentice_contract::{PpcaModel, PpcaModelRows};
pub use error::PpcaError;
pub use fit::{fit_aligned, posterior_mean, project, reconstruct, Components};

use serde::{Deserialize, Serialize};

/// How a model is learned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnConfig {
    /// Points per demonstration after resampling (`n`).
    pub points: usize,
    /// Basis functions kept.
    pub components: Components,
    /// DTW-against-the-average passes (0: arc-length resampling only).
    pub align_iterations: usize,
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            points: 100,
            components: Components::ExplainedVariance(0.95),
            align_iterations: 5,
        }
    }
}

/// Checks the demonstrations (named errors), resamples, aligns and fits.
pub fn learn(
    name: &str,
    demos: &[Vec<Vec<f64>>],
    config: &LearnConfig,
) -> Result<PpcaModel, PpcaError> {
    let resampled = prepare(demos, config.points)?;
    let aligned = align::align(&resampled, config.align_iterations);
    fit_aligned(name, &aligned.demos, config.components)
}

/// Validation and arc-length resampling of every demonstration (shared by [`learn`] and the
/// tests that want the arrays the fit sees).
pub fn prepare(demos: &[Vec<Vec<f64>>], points: usize) -> Result<Vec<Vec<Vec<f64>>>, PpcaError> {
    if demos.len() < 2 {
        return Err(PpcaError::TooFewDemos { found: demos.len() });
    }
    if points < 2 {
        return Err(PpcaError::TooFewPoints { points });
    }
    let dim = demos[0].first().map_or(0, Vec::len);
    if dim == 0 {
        return Err(PpcaError::EmptyPoint { demo: 0 });
    }
    for (d, demo) in demos.iter().enumerate() {
        if demo.len() < 2 {
            return Err(PpcaError::TooShort {
                demo: d,
                points: demo.len(),
            });
        }
        for (p, point) in demo.iter().enumerate() {
            if point.len() != dim {
                return Err(PpcaError::DimensionMismatch {
                    demo: d,
                    point: p,
                    expected: dim,
                    found: point.len(),
                });
            }
            if let Some(c) = point.iter().position(|x| !x.is_finite()) {
                return Err(PpcaError::NonFinite {
                    demo: d,
                    point: p,
                    coordinate: c,
                });
            }
        }
    }
    demos
        .iter()
        .enumerate()
        .map(|(d, demo)| {
            resample::by_arc_length(demo, points).ok_or(PpcaError::ZeroLength { demo: d })
        })
        .collect()
}

/// Incremental learning: keeps every demonstration and refits from all of them when one is
/// added. A demonstration that makes the fit fail is not kept (the error says why).
#[derive(Debug, Clone)]
pub struct Learner {
    pub name: String,
    pub config: LearnConfig,
    demos: Vec<Vec<Vec<f64>>>,
    model: Option<PpcaModel>,
}

impl Learner {
    pub fn new(name: &str, config: LearnConfig) -> Learner {
        Learner {
            name: name.into(),
            config,
            demos: Vec::new(),
            model: None,
        }
    }

    /// Adds a demonstration and refits from all. With one demonstration kept there is no model
    /// yet (`Ok(None)`); a demonstration that does not fit the others (dimension, NaN, ...) is
    /// refused and the learner stays as it was.
    pub fn add(&mut self, demo: Vec<Vec<f64>>) -> Result<Option<&PpcaModel>, PpcaError> {
        self.demos.push(demo);
        if self.demos.len() < 2 {
            if let Err(e) = prepare(&[self.demos[0].clone(), self.demos[0].clone()], 2) {
                self.demos.pop();
                return Err(e);
            }
            return Ok(None);
        }
        match learn(&self.name, &self.demos, &self.config) {
            Ok(m) => {
                self.model = Some(m);
                Ok(self.model.as_ref())
            }
            Err(e) => {
                self.demos.pop();
                Err(e)
            }
        }
    }

    pub fn demos(&self) -> &[Vec<Vec<f64>>] {
        &self.demos
    }

    pub fn model(&self) -> Option<&PpcaModel> {
        self.model.as_ref()
    }
}
