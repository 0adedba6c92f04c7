//! Exact dynamic time warping: Euclidean distance between feature vectors, steps (1,1), (1,0),
//! (0,1), full cost matrix (no window, no approximation). Written here because the Rust DTW crates
//! found either approximate (FastDTW-style) or work on scalars; this is 40 lines over `&[f64]` rows.

/// Cost and warping path of `a` against `b` (rows of equal dimension).
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Sum of the Euclidean distances along the path.
    pub cost: f64,
    /// `(i, j)` pairs from `(0, 0)` to `(a.len()-1, b.len()-1)`, each step (1,1), (1,0) or (0,1).
    pub path: Vec<(usize, usize)>,
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Exact DTW. Ties on the way back prefer the diagonal, then (1,0), then (0,1). Empty inputs give
/// an empty path of cost 0.
pub fn dtw<A: AsRef<[f64]>, B: AsRef<[f64]>>(a: &[A], b: &[B]) -> Alignment {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return Alignment {
            cost: 0.0,
            path: Vec::new(),
        };
    }
    // acc[i*m + j]: cost of the best path from (0,0) to (i,j). Filled row by row on slices of
    // the previous and the current row (no index arithmetic or bounds checks in the inner loop).
    let mut acc = vec![0.0f64; n * m];
    let b0 = b[0].as_ref();
    {
        let a0 = a[0].as_ref();
        let mut run = 0.0;
        for (cell, bj) in acc[..m].iter_mut().zip(b) {
            run += dist(a0, bj.as_ref());
            *cell = run;
        }
    }
    for i in 1..n {
        let ai = a[i].as_ref();
        let (done, rest) = acc.split_at_mut(i * m);
        let prev = &done[(i - 1) * m..];
        let cur = &mut rest[..m];
        let mut left = prev[0] + dist(ai, b0);
        cur[0] = left;
        for ((cell, bj), up) in cur[1..].iter_mut().zip(&b[1..]).zip(prev.windows(2)) {
            // up[0] = acc[i-1][j-1] (diagonal), up[1] = acc[i-1][j].
            left = up[0].min(up[1]).min(left) + dist(ai, bj.as_ref());
            *cell = left;
        }
    }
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
    fn empty_input_gives_an_empty_path() {
        let al = dtw::<Vec<f64>, Vec<f64>>(&[], &rows(&[1.0]));
        assert!(al.path.is_empty());
    }
}
