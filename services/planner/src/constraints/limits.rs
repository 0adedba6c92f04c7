//! Joint position limits, joint velocity bounds between knots, and fixed joints / groups. The
//! limits are hard constraints of every subproblem (bounds on the step, so an iterate never leaves
//! them); this module resolves them and measures their residuals for the report.

use apprentice_robot::Robot;

use crate::PlanError;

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

/// Coordinates held at their start value: named coordinates plus every coordinate of the named
/// joint groups, sorted and without duplicates.
pub fn resolve_fixed(
    robot: &Robot,
    joints: &[String],
    groups: &[String],
) -> Result<Vec<usize>, PlanError> {
    let mut out = Vec::new();
    for j in joints {
        out.push(
            robot
                .model
                .dof_index(j)
                .ok_or_else(|| PlanError::UnknownJoint { name: j.clone() })?,
        );
    }
    for g in groups {
        let grp = robot
            .joint_group(g)
            .ok_or_else(|| PlanError::UnknownGroup { name: g.clone() })?;
        out.extend(grp.dofs.iter().copied());
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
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
    fn fixed_joints_and_groups_resolve_to_sorted_coordinates() {
        let r = apprentice_robot::Robot::load("atlas").unwrap();
        let f = resolve_fixed(&r, &["back_bkz".into()], &["floating_base".into()]).unwrap();
        assert_eq!(f.len(), 7);
        assert_eq!(&f[..6], &[0, 1, 2, 3, 4, 5]);
        let e = resolve_fixed(&r, &["nope".into()], &[]).unwrap_err();
        assert!(matches!(e, PlanError::UnknownJoint { ref name } if name == "nope"));
        let e = resolve_fixed(&r, &[], &["arms".into()]).unwrap_err();
        assert!(matches!(e, PlanError::UnknownGroup { .. }));
    }
}
