//! Arc-length normalisation: a polyline resampled to `n` points equally spaced along its length,
//! so that point `i` sits at `s_i = i / (n - 1)` of the way (the speed of the demonstration drops
//! out).

/// `n >= 2` points equally spaced in arc length along the polyline through `points` (linear
/// interpolation), the first and last kept exactly. `None` when the polyline has zero length.
pub fn by_arc_length(points: &[Vec<f64>], n: usize) -> Option<Vec<Vec<f64>>> {
    if points.len() < 2 || n < 2 {
        return None;
    }
    let mut cum = Vec::with_capacity(points.len());
    cum.push(0.0);
    for w in points.windows(2) {
        let d = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (b - a) * (b - a))
            .sum::<f64>()
            .sqrt();
        cum.push(cum[cum.len() - 1] + d);
    }
    let total = cum[cum.len() - 1];
    if total <= 0.0 {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for j in 0..n {
        if j == n - 1 {
            out.push(points[points.len() - 1].clone());
            break;
        }
        let target = total * j as f64 / (n - 1) as f64;
        while seg + 2 < cum.len() && cum[seg + 1] < target {
            seg += 1;
        }
        let len = cum[seg + 1] - cum[seg];
        let t = if len > 0.0 {
            ((target - cum[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(
            points[seg]
                .iter()
                .zip(&points[seg + 1])
                .map(|(a, b)| a + t * (b - a))
                .collect(),
        );
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_spacing_along_an_l_shaped_path() {
        // 1 m along x, then 1 m along y, sampled unevenly (3 points on the first leg, 2 on the
        // second, one repeated); 5 points at 0.5 m spacing.
        let p = vec![
            vec![0.0, 0.0],
            vec![0.1, 0.0],
            vec![1.0, 0.0],
            vec![1.0, 0.0],
            vec![1.0, 1.0],
        ];
        let r = by_arc_length(&p, 5).unwrap();
        let want = [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 1.0]];
        for (a, b) in r.iter().zip(want) {
            assert!(
                (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                "{a:?} vs {b:?}"
            );
        }
    }

    #[test]
    fn zero_length_is_none() {
        assert_eq!(by_arc_length(&[vec![1.0], vec![1.0]], 4), None);
        assert_eq!(by_arc_length(&[vec![1.0]], 4), None);
    }
}
