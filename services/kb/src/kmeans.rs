//! k-means (Lloyd) with k-means++ seeding and seeded restarts; the lowest-inertia run wins.

use rand::Rng;

use crate::KbError;

#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    pub centroids: Vec<Vec<f64>>,
    /// Cluster index of every point.
    pub assignment: Vec<usize>,
    /// Sum of squared distances to the assigned centroids.
    pub inertia: f64,
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn nearest(p: &[f64], centroids: &[Vec<f64>]) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (i, c) in centroids.iter().enumerate() {
        let d = dist2(p, c);
        if d < best.1 {
            best = (i, d);
        }
    }
    best
}

/// Asked between seedings and iterations: `true` stops the clustering (a learn over its time
/// budget).
pub type Expired<'a> = &'a dyn Fn() -> bool;

fn seed_plus_plus<R: Rng>(
    points: &[Vec<f64>],
    k: usize,
    rng: &mut R,
    expired: Expired,
) -> Option<Vec<Vec<f64>>> {
    let mut centroids = Vec::with_capacity(k);
    let first = rng.gen_range(0..points.len());
    centroids.push(points[first].clone());
    while centroids.len() < k {
        if expired() {
            return None;
        }
        let d: Vec<f64> = points.iter().map(|p| nearest(p, &centroids).1).collect();
        let total: f64 = d.iter().sum();
        let pick = if total <= 0.0 {
            rng.gen_range(0..points.len())
        } else {
            let mut r = rng.gen::<f64>() * total;
            let mut chosen = points.len() - 1;
            for (i, di) in d.iter().enumerate() {
                if r < *di {
                    chosen = i;
                    break;
                }
                r -= di;
            }
            chosen
        };
        centroids.push(points[pick].clone());
    }
    Some(centroids)
}

fn lloyd(
    points: &[Vec<f64>],
    mut centroids: Vec<Vec<f64>>,
    max_iter: usize,
    expired: Expired,
) -> Option<Clustering> {
    let dim = points.first().map_or(0, Vec::len);
    let mut assignment = vec![usize::MAX; points.len()];
    for _ in 0..max_iter.max(1) {
        if expired() {
            return None;
        }
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let (c, _) = nearest(p, &centroids);
            if assignment[i] != c {
                assignment[i] = c;
                changed = true;
            }
        }
        let mut sums = vec![vec![0.0; dim]; centroids.len()];
        let mut counts = vec![0usize; centroids.len()];
        for (p, &c) in points.iter().zip(&assignment) {
            counts[c] += 1;
            for (s, x) in sums[c].iter_mut().zip(p) {
                *s += x;
            }
        }
        for (c, (sum, n)) in sums.into_iter().zip(counts).enumerate() {
            if n > 0 {
                centroids[c] = sum.into_iter().map(|s| s / n as f64).collect();
            }
        }
        if !changed {
            break;
        }
    }
    let inertia = points
        .iter()
        .zip(&assignment)
        .map(|(p, &c)| dist2(p, &centroids[c]))
        .sum();
    Some(Clustering {
        centroids,
        assignment,
        inertia,
    })
}

/// Clusters `points` into `k` groups; `restarts` independent k-means++ seedings drawn from `rng`.
pub fn kmeans<R: Rng>(
    points: &[Vec<f64>],
    k: usize,
    restarts: usize,
    max_iter: usize,
    rng: &mut R,
) -> Result<Clustering, KbError> {
    // (never expires, so `None` cannot come back: the error is the one for no clustering)
    kmeans_until(points, k, restarts, max_iter, rng, &|| false)?.ok_or(KbError::TooFewPoints {
        points: points.len(),
        k,
    })
}

/// [`kmeans`] that gives up (`Ok(None)`) as soon as `expired` says so; it is asked before every
/// seeding step and every Lloyd iteration, so a stop costs at most one of them.
pub fn kmeans_until<R: Rng>(
    points: &[Vec<f64>],
    k: usize,
    restarts: usize,
    max_iter: usize,
    rng: &mut R,
    expired: Expired,
) -> Result<Option<Clustering>, KbError> {
    if k == 0 || points.len() < k {
        return Err(KbError::TooFewPoints {
            points: points.len(),
            k,
        });
    }
    let dim = points[0].len();
    if let Some(bad) = points.iter().position(|p| p.len() != dim) {
        return Err(KbError::DimensionMismatch {
            index: bad,
            expected: dim,
            found: points[bad].len(),
        });
    }
    let mut best: Option<Clustering> = None;
    for _ in 0..restarts.max(1) {
        let Some(seeds) = seed_plus_plus(points, k, rng, expired) else {
            return Ok(None);
        };
        let Some(c) = lloyd(points, seeds, max_iter, expired) else {
            return Ok(None);
        };
        if best.as_ref().is_none_or(|b| c.inertia < b.inertia) {
            best = Some(c);
        }
    }
    best.map(Some).ok_or(KbError::TooFewPoints {
        points: points.len(),
        k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn separates_three_blobs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let centres = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let mut pts = Vec::new();
        for i in 0..30 {
            let c = centres[i % 3];
            pts.push(vec![
                c[0] + rng.gen_range(-0.05..0.05),
                c[1] + rng.gen_range(-0.05..0.05),
            ]);
        }
        let cl = kmeans(&pts, 3, 5, 100, &mut rng).unwrap();
        for i in 0..30 {
            assert_eq!(cl.assignment[i], cl.assignment[i % 3], "point {i}");
        }
        assert!(cl.inertia < 30.0 * 2.0 * 0.05 * 0.05);
    }

    #[test]
    fn rejects_too_few_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let err = kmeans(&[vec![0.0]], 2, 1, 10, &mut rng).unwrap_err();
        assert!(matches!(err, KbError::TooFewPoints { points: 1, k: 2 }));
    }

    #[test]
    fn same_seed_same_result() {
        let pts: Vec<Vec<f64>> = (0..20)
            .map(|i| vec![(i as f64 * 0.37).sin(), (i as f64).cos()])
            .collect();
        let a = kmeans(&pts, 4, 3, 50, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let b = kmeans(&pts, 4, 3, 50, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(a, b);
    }
}
