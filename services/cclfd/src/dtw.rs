//! Exact dynamic time warping: Euclidean distance between feature vectors, steps (1,1), (1,0),
//! (0,1), full cost matrix (no window, no approximation). Written here because the Rust DTW crates
//! found either approximate (FastDTW-style) or work on scalars. Per row of the cost matrix the
//! distances are computed first (a loop the compiler vectorises), then the recurrence runs over
//! them; rows of up to 8 dimensions are packed into fixed-size arrays first.

/// Cost and warping path of `a` against `b` (rows of equal dimension).
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Sum of the Euclidean distances along the path.
    pub cost: f64,
    /// `(i, j)` pairs from `(0, 0)` to `(a.len()-1, b.len()-1)`, each step (1,1), (1,0) or (0,1).
    pub path: Vec<(usize, usize)>,
}

/// Exact DTW. Ties on the way back prefer the diagonal, then (1,0), then (0,1). Empty inputs give
/// an empty path of cost 0. Rows of 1 to 8 dimensions take a path specialised to their
/// dimension; longer rows (or rows of unequal lengths, compared over their common prefix as
/// before) the general one, with the same result.
pub fn dtw<A: AsRef<[f64]>, B: AsRef<[f64]>>(a: &[A], b: &[B]) -> Alignment {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return Alignment {
            cost: 0.0,
            path: Vec::new(),
        };
    }
    let d = a[0].as_ref().len();
    let uniform =
        a.iter().all(|r| r.as_ref().len() == d) && b.iter().all(|r| r.as_ref().len() == d);
    let acc = match (uniform, d) {
        (true, 1) => fill::<1, _, _>(a, b),
        (true, 2) => fill::<2, _, _>(a, b),
        (true, 3) => fill::<3, _, _>(a, b),
        (true, 4) => fill::<4, _, _>(a, b),
        (true, 5) => fill::<5, _, _>(a, b),
        (true, 6) => fill::<6, _, _>(a, b),
        (true, 7) => fill::<7, _, _>(a, b),
        (true, 8) => fill::<8, _, _>(a, b),
        _ => fill_general(a, b),
    };
    backtrack(&acc, n, m)
}

/// Rows copied into fixed-size arrays (contiguous, the dimension known to the compiler).
fn packed<const D: usize, R: AsRef<[f64]>>(rows: &[R]) -> Vec<[f64; D]> {
    rows.iter()
        .map(|r| {
            let mut v = [0.0; D];
            v.copy_from_slice(r.as_ref());
            v
        })
        .collect()
}

/// The distances from `x` to every row of `b`, into `out`: a loop with no dependency between
/// iterations, which the compiler vectorises (square roots included).
#[inline]
fn row_distances<const D: usize>(x: &[f64; D], b: &[[f64; D]], out: &mut [f64]) {
    for (o, y) in out.iter_mut().zip(b) {
        let mut s = 0.0;
        for k in 0..D {
            let t = x[k] - y[k];
            s += t * t;
        }
        *o = s.sqrt();
    }
}

/// The recurrence over one row: `cur[j] = min(prev[j-1], prev[j], cur[j-1]) + dist[j]`, `cur[0]
/// = prev[0] + dist[0]`.
#[inline]
fn recur(prev: &[f64], dist: &[f64], cur: &mut [f64]) {
    let mut left = prev[0] + dist[0];
    cur[0] = left;
    for ((cell, dj), up) in cur[1..].iter_mut().zip(&dist[1..]).zip(prev.windows(2)) {
        // up[0] = acc[i-1][j-1] (diagonal), up[1] = acc[i-1][j].
        left = up[0].min(up[1]).min(left) + dj;
        *cell = left;
    }
}

/// `acc[i*m + j]`: cost of the best path from (0,0) to (i,j), rows of dimension `D`.
fn fill<const D: usize, A: AsRef<[f64]>, B: AsRef<[f64]>>(a: &[A], b: &[B]) -> Vec<f64> {
    let (a, b) = (packed::<D, _>(a), packed::<D, _>(b));
    let (n, m) = (a.len(), b.len());
    let mut acc = vec![0.0f64; n * m];
    let mut dist = vec![0.0f64; m];
    row_distances(&a[0], &b, &mut dist);
    let mut run = 0.0;
    for (cell, dj) in acc[..m].iter_mut().zip(&dist) {
        run += dj;
        *cell = run;
    }
    for (i, ai) in a.iter().enumerate().skip(1) {
        row_distances(ai, &b, &mut dist);
        let (done, rest) = acc.split_at_mut(i * m);
        recur(&done[(i - 1) * m..], &dist, &mut rest[..m]);
    }
    acc
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// [`fill`] for rows of any dimension.
fn fill_general<A: AsRef<[f64]>, B: AsRef<[f64]>>(a: &[A], b: &[B]) -> Vec<f64> {
    let (n, m) = (a.len(), b.len());
    let mut acc = vec![0.0f64; n * m];
    let mut d = vec![0.0f64; m];
    let row = |x: &[f64], out: &mut [f64]| {
        for (o, y) in out.iter_mut().zip(b) {
            *o = dist(x, y.as_ref());
        }
    };
    row(a[0].as_ref(), &mut d);
    let mut run = 0.0;
    for (cell, dj) in acc[..m].iter_mut().zip(&d) {
        run += dj;
        *cell = run;
    }
    for (i, ai) in a.iter().enumerate().skip(1) {
        row(ai.as_ref(), &mut d);
        let (done, rest) = acc.split_at_mut(i * m);
        recur(&done[(i - 1) * m..], &d, &mut rest[..m]);
    }
    acc
}

fn backtrack(acc: &[f64], n: usize, m: usize) -> Alignment {
    let mut path = Vec::with_capacity(n + m);
    let (mut i, mut j) = (n - 1, m - 1);
    path.push((i, j));
    while i > 0 || j > 0 {
        if i == 0 {
            j -= 1;
        } else if j == 0 {
            i -= 1;
        } else {
            let diag = acc[(i - 1) * m + j - 1];
            let up = acc[(i - 1) * m + j];
            let left = acc[i * m + j - 1];
            if diag <= up && diag <= left {
                i -= 1;
                j -= 1;
            } else if up <= left {
                i -= 1;
            } else {
                j -= 1;
            }
        }
        path.push((i, j));
    }
    path.reverse();
    Alignment {
        cost: acc[n * m - 1],
        path,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(v: &[f64]) -> Vec<Vec<f64>> {
        v.iter().map(|x| vec![*x]).collect()
    }

    #[test]
    fn hand_checked_example() {
        // a = 0 1 2, b = 0 0 1 2 2: the repeated points align at zero cost.
        let al = dtw(&rows(&[0.0, 1.0, 2.0]), &rows(&[0.0, 0.0, 1.0, 2.0, 2.0]));
        assert_eq!(al.cost, 0.0);
        assert_eq!(al.path, vec![(0, 0), (0, 1), (1, 2), (2, 3), (2, 4)]);
    }

    #[test]
    fn cost_is_the_minimum_over_monotone_paths() {
        // a = 0 3, b = 1 2: every path must visit (0,0) and (1,1): |0-1| + |3-2| = 2.
        let al = dtw(&rows(&[0.0, 3.0]), &rows(&[1.0, 2.0]));
        assert_eq!(al.cost, 2.0);
        assert_eq!(al.path, vec![(0, 0), (1, 1)]);
        // Euclidean over several dimensions.
        let al = dtw(&[vec![0.0, 0.0]], &[vec![3.0, 4.0], vec![0.0, 0.0]]);
        assert_eq!(al.cost, 5.0);
        assert_eq!(al.path, vec![(0, 0), (0, 1)]);
    }

    #[test]
    fn the_specialised_fills_equal_the_general_one_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for d in 1..=9 {
            let mut rows = |n: usize| -> Vec<Vec<f64>> {
                (0..n)
                    .map(|_| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
                    .collect()
            };
            let (a, b) = (rows(37), rows(29));
            let general = backtrack(&fill_general(&a, &b), a.len(), b.len());
            let al = dtw(&a, &b);
            assert_eq!(al.cost.to_bits(), general.cost.to_bits(), "d = {d}");
            assert_eq!(al.path, general.path, "d = {d}");
        }
    }

    #[test]
    fn empty_input_gives_an_empty_path() {
        let al = dtw::<Vec<f64>, Vec<f64>>(&[], &rows(&[1.0]));
        assert!(al.path.is_empty());
    }
}
