//! Position tracking error that varies over the workspace: the simulated controller puts the
//! tool point `e(p)` away from where the commanded joints would put it, `p` being that commanded
//! tool position. `e` is a smooth random vector field (a sum of `K` random Fourier features,
//! seeded), so the error is repeatable at a place and different elsewhere, like a real arm whose
//! accuracy varies over its workspace.
//!
//! `e(p) = rms * sqrt(2/K) * sum_k d_k sin(w_k . p + phi_k)` with unit directions `d_k`,
//! wave vectors `w_k` of length `2 pi / length` in random directions and phases `phi_k`; over the
//! workspace the RMS of `|e|` is `rms`, and `|e| <= rms * sqrt(2K)`.

use crate::error::SimError;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Number of Fourier features.
pub const FEATURES: usize = 6;

/// The `--tracking-error` model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackingModel {
    /// Perfect tracking.
    None,
    /// A random field with this RMS magnitude (m) and spatial wavelength (m, default 0.4).
    Field { rms_m: f64, length_m: f64 },
}

impl TrackingModel {
    /// `none` | `field:RMS_M` | `field:RMS_M:LENGTH_M`.
    pub fn parse(spec: &str) -> Result<TrackingModel, SimError> {
        let err = |reason| SimError::TrackingModel {
            spec: spec.to_string(),
            reason,
        };
        if spec == "none" || spec.is_empty() {
            return Ok(TrackingModel::None);
        }
        let mut parts = spec.split(':');
        if parts.next() != Some("field") {
            return Err(err("unknown model"));
        }
        let num = |s: Option<&str>| -> Result<Option<f64>, SimError> {
            match s {
                None => Ok(None),
                Some(t) => t
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v >= 0.0)
                    .map(Some)
                    .ok_or_else(|| err("not a non-negative number")),
            }
        };
        let rms_m = num(parts.next())?.ok_or_else(|| err("missing RMS_M"))?;
        let length_m = num(parts.next())?.unwrap_or(0.4);
        if parts.next().is_some() {
            return Err(err("too many fields"));
        }
        if length_m <= 0.0 {
            return Err(err("LENGTH_M must be positive"));
        }
        Ok(TrackingModel::Field { rms_m, length_m })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Feature {
    direction: Vector3<f64>,
    wave: Vector3<f64>,
    phase: f64,
}

/// One sampled field (per end effector: each arm errs differently).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingField {
    scale: f64,
    features: Vec<Feature>,
}

fn unit<R: Rng>(rng: &mut R) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

impl TrackingField {
    /// The field for `model`, drawn from `seed` and `stream` (e.g. the end effector's index).
    pub fn new(model: TrackingModel, seed: u64, stream: u64) -> TrackingField {
        match model {
            TrackingModel::None => TrackingField {
                scale: 0.0,
                features: Vec::new(),
            },
            TrackingModel::Field { rms_m, length_m } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(stream);
                let k = 2.0 * std::f64::consts::PI / length_m;
                let features = (0..FEATURES)
                    .map(|_| Feature {
                        direction: unit(&mut rng),
                        wave: unit(&mut rng) * k,
                        phase: rng.gen_range(0.0..2.0 * std::f64::consts::PI),
                    })
                    .collect();
                TrackingField {
                    scale: rms_m * (2.0 / FEATURES as f64).sqrt(),
                    features,
                }
            }
        }
    }

    pub fn is_zero(&self) -> bool {
        self.features.is_empty() || self.scale == 0.0
    }

    /// The tool-point error at commanded position `p` (base frame), metres.
    pub fn error_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.features
            .iter()
            .map(|f| f.direction * (f.wave.dot(p) + f.phase).sin())
            .sum::<Vector3<f64>>()
            * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_models() {
        assert_eq!(TrackingModel::parse("none").unwrap(), TrackingModel::None);
        assert_eq!(
            TrackingModel::parse("field:0.02").unwrap(),
            TrackingModel::Field {
                rms_m: 0.02,
                length_m: 0.4
            }
        );
        assert_eq!(
            TrackingModel::parse("field:0.01:0.2").unwrap(),
            TrackingModel::Field {
                rms_m: 0.01,
                length_m: 0.2
            }
        );
        for bad in [
            "gauss:1",
            "field",
            "field:-1",
            "field:0.1:0",
            "field:a",
            "field:1:2:3",
        ] {
            assert!(
                matches!(
                    TrackingModel::parse(bad),
                    Err(SimError::TrackingModel { .. })
                ),
                "{bad}"
            );
        }
    }

    #[test]
    fn field_is_deterministic_per_seed_and_varies_over_the_workspace() {
        let m = TrackingModel::Field {
            rms_m: 0.02,
            length_m: 0.4,
        };
        let a = TrackingField::new(m, 7, 0);
        let b = TrackingField::new(m, 7, 0);
        let c = TrackingField::new(m, 8, 0);
        let d = TrackingField::new(m, 7, 1);
        let p = Vector3::new(0.6, -0.1, 0.9);
        assert_eq!(a.error_at(&p), b.error_at(&p));
        assert!((a.error_at(&p) - c.error_at(&p)).norm() > 1e-4);
        assert!((a.error_at(&p) - d.error_at(&p)).norm() > 1e-4);
        // RMS over a 1 m cube close to 2 cm; magnitudes vary from place to place.
        let mut sum = 0.0;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let n = 20;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let q = Vector3::new(i as f64, j as f64, k as f64) / n as f64;
                    let e = a.error_at(&q).norm();
                    sum += e * e;
                    lo = lo.min(e);
                    hi = hi.max(e);
                }
            }
        }
        let rms = (sum / (n * n * n) as f64).sqrt();
        assert!((0.012..0.028).contains(&rms), "rms {rms}");
        assert!(lo < 0.008 && hi > 0.03, "lo {lo} hi {hi}");
        assert!(
            TrackingField::new(TrackingModel::None, 1, 0)
                .error_at(&p)
                .norm()
                == 0.0
        );
    }
}
