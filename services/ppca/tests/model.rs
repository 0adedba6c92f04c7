//! The PPCA fit against hand-computed and synthetic sets with known latent structure.

use apprentice_ppca::{
    align, fit_aligned, learn, posterior_mean, prepare, project, reconstruct, Components,
    LearnConfig, Learner, PpcaError,
};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

fn rows(v: &[&[f64]]) -> Vec<Vec<f64>> {
    v.iter().map(|r| r.to_vec()).collect()
}

#[test]
fn hand_computed_three_demos_of_two_points() {
    // Samples (as D = 2 vectors) [0,0], [2,2], [1,-1]: S = [[2/3, 2/3], [2/3, 14/9]],
    // eigenvalues (20 ± √208) / 18; with m = 1, σ² is the discarded one (D - m = 1).
    let demos = vec![
        rows(&[&[0.0], &[0.0]]),
        rows(&[&[2.0], &[2.0]]),
        rows(&[&[1.0], &[-1.0]]),
    ];
    let m = fit_aligned("h", &demos, Components::Fixed(1)).unwrap();
    let l1 = (20.0 + 208f64.sqrt()) / 18.0;
    let l2 = (20.0 - 208f64.sqrt()) / 18.0;
    assert!((m.eigenvalues[0] - l1).abs() < 1e-12, "{:?}", m.eigenvalues);
    assert!((m.eigenvalues[1] - l2).abs() < 1e-12, "{:?}", m.eigenvalues);
    assert!((m.sigma2 - l2).abs() < 1e-12);
    assert_eq!(m.mean(), &[1.0, 1.0 / 3.0]);
    // |W|² = λ1 - σ², along the top eigenvector of S.
    let w = [m.basis_point(0, 0)[0], m.basis_point(0, 1)[0]];
    let norm2 = w[0] * w[0] + w[1] * w[1];
    assert!((norm2 - (l1 - l2)).abs() < 1e-12);
    // S w = λ1 w.
    let sw = [
        2.0 / 3.0 * w[0] + 2.0 / 3.0 * w[1],
        2.0 / 3.0 * w[0] + 14.0 / 9.0 * w[1],
    ];
    assert!((sw[0] - l1 * w[0]).abs() < 1e-12 && (sw[1] - l1 * w[1]).abs() < 1e-12);
    assert!((m.explained_variance - l1 / (l1 + l2)).abs() < 1e-12);
    assert_eq!(m.validate(), Ok(()));
}

/// Two smooth basis shapes over `n` points in 3-D.
fn shapes(n: usize) -> [Vec<Vec<f64>>; 2] {
    let s = |i: usize| i as f64 / (n - 1) as f64;
    let phi1 = (0..n)
        .map(|i| {
            let x = (std::f64::consts::PI * s(i)).sin();
            vec![0.0, 0.2 * x, 0.3 * x]
        })
        .collect();
    let phi2 = (0..n)
        .map(|i| {
            vec![
                0.1 * s(i),
                0.0,
                0.1 * (2.0 * std::f64::consts::PI * s(i)).sin(),
            ]
        })
        .collect();
    [phi1, phi2]
}

fn base(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            vec![0.5 * s, 0.1, 0.2 + 0.1 * s]
        })
        .collect()
}

fn synthetic(k: usize, n: usize, noise: f64, seed: u64) -> Vec<Vec<Vec<f64>>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let [p1, p2] = shapes(n);
    let b = base(n);
    (0..k)
        .map(|_| {
            let z1: f64 = StandardNormal.sample(&mut rng);
            let z2: f64 = StandardNormal.sample(&mut rng);
            (0..n)
                .map(|i| {
                    (0..3)
                        .map(|c| {
                            let e: f64 = StandardNormal.sample(&mut rng);
                            b[i][c] + z1 * p1[i][c] + 0.5 * z2 * p2[i][c] + noise * e
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

fn flat(v: &[Vec<f64>]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// Largest principal angle (radians) between span(a) and span(b), columns as flat vectors.
fn subspace_angle(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    // Gram-Schmidt each, then the smallest singular value of QaᵀQb via its 2x2 Gram matrix.
    let orth = |cols: &[Vec<f64>]| -> Vec<Vec<f64>> {
        let mut q: Vec<Vec<f64>> = Vec::new();
        for c in cols {
            let mut v = c.clone();
            for u in &q {
                let d: f64 = v.iter().zip(u).map(|(x, y)| x * y).sum();
                for (x, y) in v.iter_mut().zip(u) {
                    *x -= d * y;
                }
            }
            let nrm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            q.push(v.iter().map(|x| x / nrm).collect());
        }
        q
    };
    let (qa, qb) = (orth(a), orth(b));
    let c: Vec<Vec<f64>> = qa
        .iter()
        .map(|u| {
            qb.iter()
                .map(|v| u.iter().zip(v).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    // Singular values of the 2x2 matrix c.
    let (p, q, r, s) = (c[0][0], c[0][1], c[1][0], c[1][1]);
    let t = p * p + q * q + r * r + s * s;
    let det = p * s - q * r;
    let smin2 = (t - (t * t - 4.0 * det * det).max(0.0).sqrt()) / 2.0;
    smin2.sqrt().clamp(0.0, 1.0).acos()
}

#[test]
fn recovers_a_known_two_dimensional_latent_subspace_and_the_noise_variance() {
    // 400 samples, n = 20 points x 3 = 60 dimensions, two latent directions, noise σ = 0.01.
    let (k, n, noise) = (400, 20, 0.01);
    let demos = synthetic(k, n, noise, 7);
    let m = fit_aligned("syn", &demos, Components::Fixed(2)).unwrap();
    let truth: Vec<Vec<f64>> = shapes(n).iter().map(|p| flat(p)).collect();
    let got: Vec<Vec<f64>> = (0..2).map(|k| m.basis_fn(k).to_vec()).collect();
    let angle = subspace_angle(&truth, &got);
    // Sampling error alone gives about σ √D / (|0.5 φ2| √N) = 0.01 · 7.7 / (0.2 · 20) ≈ 0.02 rad.
    assert!(angle < 0.05, "largest principal angle {angle} rad");
    // Only one direction cannot span both: the second is missed entirely.
    let one = fit_aligned("syn", &demos, Components::Fixed(1)).unwrap();
    let got1: Vec<Vec<f64>> = vec![one.basis_fn(0).to_vec(), flat(&shapes(n)[1])];
    assert!(subspace_angle(&truth, &got1) < 0.05);
    assert!(
        one.sigma2 > 5.0 * m.sigma2,
        "{} vs {}",
        one.sigma2,
        m.sigma2
    );
    // σ²: the noise variance (the ML estimate from 400 samples is within a few per cent).
    let rel = (m.sigma2 - noise * noise).abs() / (noise * noise);
    assert!(rel < 0.05, "sigma2 {} vs {}", m.sigma2, noise * noise);
    // W Wᵀ + σ² I reproduces the generating covariance's diagonal: s = 0.5 lies between points
    // 9 and 10, where φ2's z is ±0.1 sin(18π/19) (0 interpolated) and φ1's is 0.3 sin(9π/19);
    // the latent variances are sample estimates from 400 draws (7 % standard error): within 20 %.
    let v = m.variance_at(0.5);
    let want = (0.3 * (9.0 * std::f64::consts::PI / 19.0).sin()).powi(2) + noise * noise;
    assert!((v[2] - want).abs() < 0.2 * want, "{v:?} vs {want}");
    // The explained-variance rule: φ1 alone explains about 96 % of the total (|φ1|² ≈ 1.3,
    // |0.5 φ2|² ≈ 0.04, noise D σ² = 0.006); 99 % takes both real directions and no noise.
    let auto = fit_aligned("syn", &demos, Components::ExplainedVariance(0.95)).unwrap();
    assert_eq!(auto.components(), 1, "{}", auto.explained_variance);
    let auto = fit_aligned("syn", &demos, Components::ExplainedVariance(0.99)).unwrap();
    assert_eq!(auto.components(), 2, "{}", auto.explained_variance);
    assert!(
        auto.explained_variance > 0.99 && auto.explained_variance < 0.996,
        "{}",
        auto.explained_variance
    );
}

#[test]
fn noiseless_family_reconstructs_new_members_exactly() {
    let n = 30;
    let mut demos = synthetic(5, n, 0.0, 11);
    let held = demos.pop().unwrap();
    let m = fit_aligned("exact", &demos, Components::Fixed(2)).unwrap();
    assert!(m.sigma2 < 1e-20, "{}", m.sigma2);
    let r = reconstruct(&m, &held).unwrap();
    let err = flat(&r)
        .iter()
        .zip(flat(&held))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "{err}");
    // f(s, χ) between the points is the interpolation of the member.
    let chi = project(&m, &held).unwrap();
    let mid = m.eval(0.5 / (n - 1) as f64, &chi);
    for c in 0..3 {
        assert!((mid[c] - 0.5 * (held[0][c] + held[1][c])).abs() < 1e-12);
    }
    // The posterior mean differs from the projection by the shrinkage σ²/(λ - σ² + σ²): ~0 here.
    let pm = posterior_mean(&m, &held).unwrap();
    for (a, b) in pm.iter().zip(&chi) {
        assert!((a - b).abs() < 1e-9);
    }
    assert_eq!(
        project(&m, &held[1..]),
        Err(PpcaError::WrongLength {
            expected: 90,
            found: 87
        })
    );
}

/// A path over x in [0, 1], `k` samples, with a bump in z at x = 0.6 and, for x < 0.2, a
/// wiggle in y of amplitude `amp` (5 periods): the wiggle adds arc length before the bump, so
/// after arc-length resampling the bump sits at a later index.
fn wiggle(amp: f64, k: usize) -> Vec<Vec<f64>> {
    (0..k)
        .map(|i| {
            let x = i as f64 / (k - 1) as f64;
            let y = if x < 0.2 {
                amp * (10.0 * std::f64::consts::PI * x / 0.2).sin()
            } else {
                0.0
            };
            vec![x, y, 0.2 * (-((x - 0.6) / 0.1).powi(2)).exp()]
        })
        .collect()
}

/// A path over x in [0, 1] with a bump in z centred at `c` (width 0.1), `k` samples.
fn bump(c: f64, k: usize) -> Vec<Vec<f64>> {
    (0..k)
        .map(|i| {
            let x = i as f64 / (k - 1) as f64;
            vec![x, 0.0, 0.2 * (-((x - c) / 0.1).powi(2)).exp()]
        })
        .collect()
}

fn peak(d: &[Vec<f64>]) -> usize {
    (0..d.len())
        .max_by(|&a, &b| d[a][2].total_cmp(&d[b][2]))
        .unwrap_or(0)
}

#[test]
fn dtw_alignment_lines_up_shifted_features() {
    let raw = vec![wiggle(0.0, 3000), wiggle(0.04, 2500), wiggle(0.08, 4000)];
    let resampled = prepare(&raw, 100).unwrap();
    let before: Vec<usize> = resampled.iter().map(|d| peak(d)).collect();
    let spread = |p: &[usize]| p.iter().max().unwrap() - p.iter().min().unwrap();
    assert!(spread(&before) >= 20, "{before:?}");
    let al = align::align(&resampled, 5);
    let after: Vec<usize> = al.demos.iter().map(|d| peak(d)).collect();
    assert!(spread(&after) <= 1, "{after:?}");
    assert!(al.iterations >= 1);
    // Aligned, the set varies much less: the total variance drops by over 5x.
    let total = |d: &[Vec<Vec<f64>>]| {
        fit_aligned("t", d, Components::Fixed(1))
            .unwrap()
            .eigenvalues
            .iter()
            .sum::<f64>()
    };
    let (t0, t1) = (total(&resampled), total(&al.demos));
    assert!(t1 * 5.0 < t0, "{t0} -> {t1}");
    // 0 passes: the input unchanged.
    assert_eq!(align::align(&resampled, 0).demos, resampled);
}

#[test]
fn degenerate_input_gets_named_errors() {
    let cfg = LearnConfig::default();
    let a = bump(0.5, 50);
    assert_eq!(
        learn("x", std::slice::from_ref(&a), &cfg),
        Err(PpcaError::TooFewDemos { found: 1 })
    );
    match learn("x", &[a.clone(), a.clone(), a.clone()], &cfg) {
        Err(PpcaError::IdenticalDemos { demos: 3, .. }) => {}
        other => panic!("{other:?}"),
    }
    let mut b = bump(0.4, 50);
    b[7] = vec![0.0, 0.0];
    assert_eq!(
        learn("x", &[a.clone(), b], &cfg),
        Err(PpcaError::DimensionMismatch {
            demo: 1,
            point: 7,
            expected: 3,
            found: 2
        })
    );
    let mut c = bump(0.4, 50);
    c[3][2] = f64::NAN;
    assert_eq!(
        learn("x", &[a.clone(), c], &cfg),
        Err(PpcaError::NonFinite {
            demo: 1,
            point: 3,
            coordinate: 2
        })
    );
    assert_eq!(
        learn("x", &[a.clone(), vec![vec![1.0, 1.0, 1.0]; 4]], &cfg),
        Err(PpcaError::ZeroLength { demo: 1 })
    );
    assert_eq!(
        learn("x", &[a.clone(), vec![vec![1.0, 1.0, 1.0]]], &cfg),
        Err(PpcaError::TooShort { demo: 1, points: 1 })
    );
    let fixed = LearnConfig {
        components: Components::Fixed(2),
        ..cfg.clone()
    };
    assert_eq!(
        learn("x", &[a.clone(), bump(0.4, 50)], &fixed),
        Err(PpcaError::TooManyComponents {
            requested: 2,
            demos: 2,
            max: 1
        })
    );
    let bad = LearnConfig {
        components: Components::ExplainedVariance(1.5),
        ..cfg
    };
    assert_eq!(
        learn("x", &[a, bump(0.4, 50)], &bad),
        Err(PpcaError::BadFraction(1.5))
    );
}

#[test]
fn incremental_learning_refits_from_every_kept_demo() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let demos: Vec<Vec<Vec<f64>>> = (0..4)
        .map(|_| bump(rng.gen_range(0.4..0.6), rng.gen_range(60..120)))
        .collect();
    let cfg = LearnConfig::default();
    let mut l = Learner::new("inc", cfg.clone());
    assert_eq!(l.add(demos[0].clone()), Ok(None));
    assert_eq!(l.add(demos[1].clone()).unwrap().map(|m| m.demos), Some(2));
    // A bad demo is refused and not kept.
    let err = l.add(vec![vec![0.0, 1.0]; 5]).unwrap_err();
    assert!(
        matches!(err, PpcaError::DimensionMismatch { demo: 2, .. }),
        "{err}"
    );
    assert_eq!(l.demos().len(), 2);
    l.add(demos[2].clone()).unwrap();
    let m = l.add(demos[3].clone()).unwrap().cloned().unwrap();
    assert_eq!(m.demos, 4);
    assert_eq!(m, learn("inc", &demos, &cfg).unwrap());
    // A NaN as the very first demo is refused too.
    let mut l = Learner::new("inc", cfg);
    assert!(matches!(
        l.add(vec![vec![f64::NAN, 0.0], vec![1.0, 0.0]]),
        Err(PpcaError::NonFinite {
            demo: 0,
            point: 0,
            coordinate: 0
        })
    ));
    assert!(l.demos().is_empty());
}
