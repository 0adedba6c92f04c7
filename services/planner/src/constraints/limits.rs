//! Joint position limits and joint velocity bounds between knots. They are hard constraints of
//! every subproblem (bounds on the step, built by `crate::qp`, so an iterate never leaves them),
//! not linearised terms; this module measures their residuals for the report.

use apprentice_contract::ResidualEntry;

use crate::REPORT_TOLERANCE;

/// How far `v` lies outside `[lo, hi]` (0 inside; infinite bounds never bind).
pub fn excess(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo - v
    } else if v > hi {
        v - hi
    } else {
        0.0
    }
}

/// The position bounds of the knots with `margin` inside the limits `lo`..`hi`: at most a
/// quarter of a coordinate's range, none for the `exempt` coordinates (fingers: a gripper
/// closes and opens to its limits; a floating base) nor for an unbounded side; a `start` already within the margin bounds that side of
/// its coordinate (the plan may leave it there).
pub fn with_margin(
    lo: &[f64],
    hi: &[f64],
    start: &[f64],
    margin: f64,
    exempt: &[usize],
) -> (Vec<f64>, Vec<f64>) {
    let mut l = lo.to_vec();
    let mut h = hi.to_vec();
    if margin <= 0.0 {
        return (l, h);
    }
    for i in 0..l.len() {
        if exempt.contains(&i) || !(lo[i].is_finite() && hi[i].is_finite()) {
            continue;
        }
        let m = margin.min(0.25 * (hi[i] - lo[i]));
        let s = start.get(i).copied().unwrap_or(0.5 * (lo[i] + hi[i]));
        l[i] = (lo[i] + m).min(s).max(lo[i]);
        h[i] = (hi[i] - m).max(s).min(hi[i]);
    }
    (l, h)
}

/// Largest position-limit excess of `q` and the coordinate it occurs at.
pub fn position_excess(q: &[f64], lo: &[f64], hi: &[f64]) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for (i, v) in q.iter().enumerate() {
        let e = excess(*v, lo[i], hi[i]);
        if e > worst.0 {
            worst = (e, i);
        }
    }
    worst
}

/// Largest velocity excess (units per second) between consecutive knots `a`, `b` `dt` apart.
pub fn velocity_excess(a: &[f64], b: &[f64], dt: f64, vmax: &[f64]) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for i in 0..a.len() {
        let v = (b[i] - a[i]).abs() / dt;
        let e = (v - vmax[i]).max(0.0);
        if e > worst.0 {
            worst = (e, i);
        }
    }
    worst
}

/// The report entry of a limit at `knot`: its worst excess (`rotation_rad`: radians, or rad/s for
/// velocities) and, when exceeded, the coordinate's name in `detail`.
pub fn entry(constraint: &str, knot: usize, excess: f64, dof: &str) -> ResidualEntry {
    ResidualEntry {
        constraint: constraint.to_string(),
        effector: String::new(),
        frame: String::new(),
        target_frame: String::new(),
        knot,
        position_m: 0.0,
        rotation_rad: excess,
        detail: if excess > 0.0 {
            dof.to_string()
        } else {
            String::new()
        },
        satisfied: excess <= REPORT_TOLERANCE,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn excesses() {
        assert_eq!(excess(0.5, 0.0, 1.0), 0.0);
        assert!((excess(1.25, 0.0, 1.0) - 0.25).abs() < 1e-15);
        assert_eq!(excess(-1e9, f64::NEG_INFINITY, 0.0), 0.0);
        let (e, i) = position_excess(&[0.0, 2.0, -3.0], &[-1.0; 3], &[1.0; 3]);
        assert_eq!((e, i), (2.0, 2));
        let (v, i) = velocity_excess(&[0.0, 0.0], &[0.1, 0.5], 0.1, &[2.0, 2.0]);
        assert!((v - 3.0).abs() < 1e-12 && i == 1);
    }

    #[test]
    fn the_margin_bounds_knots_inside_the_limits_but_never_past_the_start() {
        let lo = [-2.0, -2.0, 0.0, f64::NEG_INFINITY, -2.0];
        let hi = [2.0, 2.0, 0.04, f64::INFINITY, 2.0];
        // joint 1 starts 0.05 inside its upper limit, joint 2 is a finger, 3 unbounded, 4 exempt
        let start = [0.0, 1.95, 0.02, 5.0, 1.99];
        let (l, h) = with_margin(&lo, &hi, &start, 0.1, &[4]);
        assert_eq!(
            (l[0], l[1], l[3], l[4]),
            (-1.9, -1.9, f64::NEG_INFINITY, -2.0)
        );
        assert_eq!(h[0], 1.9);
        assert_eq!(h[1], 1.95);
        // a quarter of a 4 cm range
        assert!((h[2] - 0.03).abs() < 1e-15 && (l[2] - 0.01).abs() < 1e-15);
        assert_eq!((h[3], h[4]), (f64::INFINITY, 2.0));
        assert_eq!(
            with_margin(&lo, &hi, &start, 0.0, &[]),
            (lo.to_vec(), hi.to_vec())
        );
    }

    #[test]
    fn entries_name_the_coordinate_only_when_exceeded() {
        let e = entry("joint_velocity", 3, 0.25, "iiwa_joint_2");
        assert_eq!(
            (e.knot, e.rotation_rad, e.detail.as_str(), e.satisfied),
            (3, 0.25, "iiwa_joint_2", false)
        );
        let e = entry("joint_limits", 1, 0.0, "iiwa_joint_2");
        assert_eq!((e.detail.as_str(), e.satisfied), ("", true));
        assert_eq!(e.constraint, "joint_limits");
    }
}
