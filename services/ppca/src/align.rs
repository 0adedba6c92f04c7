//! Temporal alignment: every demonstration warped onto the average by DTW (the exact DTW of
//! `apprentice-cclfd`), the average recomputed from the warped demonstrations, repeated. The
//! warped demonstration at index `j` of the average is the mean of its points that DTW pairs with
//! `j` (DTW barycentre averaging, one demonstration at a time).

use apprentice_cclfd::dtw::dtw;

/// The aligned set: every demonstration with the average's `n` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Aligned {
    pub demos: Vec<Vec<Vec<f64>>>,
    pub mean: Vec<Vec<f64>>,
    /// Passes run (stops early when the average no longer moves).
    pub iterations: usize,
    /// Largest coordinate change of the average in the last pass.
    pub last_change: f64,
}

/// Pointwise average of demonstrations of equal length and dimension.
pub fn average(demos: &[Vec<Vec<f64>>]) -> Vec<Vec<f64>> {
    let n = demos[0].len();
    let dim = demos[0][0].len();
    let mut mean = vec![vec![0.0; dim]; n];
    for d in demos {
        for (m, p) in mean.iter_mut().zip(d) {
            for (a, b) in m.iter_mut().zip(p) {
                *a += b;
            }
        }
    }
    let k = demos.len() as f64;
    for m in &mut mean {
        for a in m {
            *a /= k;
        }
    }
    mean
}

/// `demo` warped onto `reference`'s indices along the DTW path.
pub fn warp_onto(demo: &[Vec<f64>], reference: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let dim = reference[0].len();
    let mut sum = vec![vec![0.0; dim]; reference.len()];
    let mut count = vec![0usize; reference.len()];
    for (i, j) in dtw(demo, reference).path {
        for (a, b) in sum[j].iter_mut().zip(&demo[i]) {
            *a += b;
        }
        count[j] += 1;
    }
    for (s, c) in sum.iter_mut().zip(count) {
        // Every reference index lies on a DTW path, so c >= 1.
        for a in s {
            *a /= c.max(1) as f64;
        }
    }
    sum
}

/// Up to `iterations` passes of warping onto the average (0: the input unchanged). Demonstrations
/// must have equal length and dimension (as after arc-length resampling to the same `n`).
pub fn align(demos: &[Vec<Vec<f64>>], iterations: usize) -> Aligned {
    let mut mean = average(demos);
    let mut out = demos.to_vec();
    let mut last_change = 0.0;
    let mut done = 0;
    for _ in 0..iterations {
        out = demos.iter().map(|d| warp_onto(d, &mean)).collect();
        let next = average(&out);
        last_change = mean
            .iter()
            .flatten()
            .zip(next.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        mean = next;
        done += 1;
        if last_change < 1e-12 {
            break;
        }
    }
    Aligned {
        demos: out,
        mean,
        iterations: done,
        last_change,
    }
}
