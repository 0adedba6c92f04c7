//! Learning a KB entry for (object type, mode) from a few reaching/grasping demonstrations.
//!
//! Pipeline: features relative to the (canonicalised) object frame -> k-means with k = the rounded
//! mean keyframe count -> clusters ordered by their members' most common sequence index -> per
//! learned keyframe and effector, constraints chosen from the catalogue by [`select_constraints`] ->
//! move-in-line between consecutive keyframes that both carry a CAD posture lock.

use std::collections::BTreeMap;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use apprentice_contract::clearn::{
    EffectorStats, KbEntry, LearnConfig, LearnedEffector, LearnedKeyframe, ANY_HAND,
};
use apprentice_contract::constraints::{
    AxisLock, AxisRelation, Constraint, FrameRef, GoalFrame, Gripper, Interval, MoveInLine,
    PoseTarget, Role, Tsr,
};
use apprentice_contract::demo::Demonstration;

use crate::features::keyframe_features;
use crate::kmeans::kmeans_until;
use crate::KbError;
use apprentice_contract::pose::{angle_between, basis, mean_rotation, rpy, Pose};

/// Reads a learner configuration from TOML (unknown keys are errors, missing ones take defaults).
pub fn config_from_toml(text: &str) -> Result<LearnConfig, KbError> {
    toml::from_str(text).map_err(|e| KbError::Config {
        message: e.to_string(),
    })
}

fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

fn bounds(xs: &[f64], centre: f64, factor: f64, margin: f64) -> Interval {
    let s = std_dev(xs);
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Interval {
        lo: (-factor * s).min(lo - centre - margin),
        hi: (factor * s).max(hi - centre + margin),
    }
}

fn rms(xs: impl Iterator<Item = f64>) -> f64 {
    let mut n = 0usize;
    let mut acc = 0.0;
    for x in xs {
        acc += x * x;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (acc / n as f64).sqrt()
    }
}

/// Reduces a set of CAD locks to a canonical minimal one: at most two parallel locks (effector axes in
/// priority z, x, y), and no perpendicular lock implied by a kept parallel lock.
pub fn minimal_locks(mut locks: Vec<AxisLock>) -> Vec<AxisLock> {
    let axis_of = |v: &[f64; 3]| v.iter().position(|c| c.abs() > 0.5).unwrap_or(0);
    let priority = |a: usize| match a {
        2 => 0,
        0 => 1,
        _ => 2,
    };
    locks.sort_by_key(|l| {
        (
            l.relation,
            priority(axis_of(&l.effector_axis)),
            axis_of(&l.frame_axis),
        )
    });
    let mut kept: Vec<AxisLock> = Vec::new();
    let mut parallels: Vec<(usize, usize)> = Vec::new();
    for l in locks {
        let (a, b) = (axis_of(&l.effector_axis), axis_of(&l.frame_axis));
        match l.relation {
            AxisRelation::Parallel => {
                if parallels.len() < 2 && parallels.iter().all(|&(pa, pb)| pa != a && pb != b) {
                    parallels.push((a, b));
                    kept.push(l);
                }
            }
            AxisRelation::Perpendicular => {
                let implied = parallels
                    .iter()
                    .any(|&(pa, pb)| (pa == a && pb != b) || (pb == b && pa != a))
                    || parallels.len() == 2;
                if !implied {
                    kept.push(l);
                }
            }
        }
    }
    kept
}

/// Statistics of one effector over the relative poses of a cluster.
pub fn effector_stats(poses: &[Pose], cfg: &LearnConfig) -> EffectorStats {
    let n = poses.len().max(1) as f64;
    let mut mean_p = Vector3::zeros();
    for p in poses {
        mean_p += p.translation();
    }
    mean_p /= n;
    let rots: Vec<UnitQuaternion<f64>> = poses.iter().map(Pose::rotation).collect();
    let mean_r = mean_rotation(&rots);
    let mut position_std_m = [0.0; 3];
    let mut position_bounds_m = [Interval::symmetric(0.0); 3];
    for i in 0..3 {
        let xs: Vec<f64> = poses.iter().map(|p| p.position[i]).collect();
        position_std_m[i] = std_dev(&xs);
        position_bounds_m[i] = bounds(&xs, mean_p[i], cfg.tsr_sigma_factor, cfg.tsr_margin_m);
    }
    let rotation_rms_rad = rms(rots.iter().map(|r| r.angle_to(&mean_r)));
    let rel_rpy: Vec<[f64; 3]> = rots.iter().map(|r| rpy(&(r * mean_r.inverse()))).collect();
    let mut rpy_bounds_rad = [Interval::FREE_ANGLE; 3];
    for i in 0..3 {
        let xs: Vec<f64> = rel_rpy.iter().map(|v| v[i]).collect();
        if std_dev(&xs) <= cfg.cad_rms_rad {
            let b = bounds(&xs, 0.0, cfg.tsr_sigma_factor, cfg.tsr_rotation_margin_rad);
            rpy_bounds_rad[i] = Interval {
                lo: b.lo.max(-std::f64::consts::PI),
                hi: b.hi.min(std::f64::consts::PI),
            };
        }
    }
    let mut locks = Vec::new();
    for a in 0..3 {
        let w: Vec<Vector3<f64>> = rots
            .iter()
            .map(|r| r * Vector3::from(basis(a, 1.0)))
            .collect();
        for b in 0..3 {
            let eb = Vector3::from(basis(b, 1.0));
            let mean_dot = w.iter().map(|v| v.dot(&eb)).sum::<f64>() / n;
            let sign = if mean_dot < 0.0 { -1.0 } else { 1.0 };
            let par = rms(w.iter().map(|v| angle_between(v, &(eb * sign))));
            if par < cfg.cad_rms_rad {
                locks.push(AxisLock {
                    effector_axis: basis(a, 1.0),
                    frame_axis: basis(b, sign),
                    relation: AxisRelation::Parallel,
                    tolerance_rad: (cfg.cad_tolerance_factor * par).max(cfg.cad_min_tolerance_rad),
                });
                continue;
            }
            let perp = rms(w
                .iter()
                .map(|v| (angle_between(v, &eb) - std::f64::consts::FRAC_PI_2).abs()));
            if perp < cfg.cad_rms_rad {
                locks.push(AxisLock {
                    effector_axis: basis(a, 1.0),
                    frame_axis: basis(b, 1.0),
                    relation: AxisRelation::Perpendicular,
                    tolerance_rad: (cfg.cad_tolerance_factor * perp).max(cfg.cad_min_tolerance_rad),
                });
            }
        }
    }
    EffectorStats {
        mean: Pose::from_parts(mean_p, mean_r),
        position_std_m,
        position_bounds_m,
        rotation_rms_rad,
        rpy_bounds_rad,
        locks: minimal_locks(locks),
    }
}

/// Chooses keyframe constraints from the statistics (see the crate README for the rules).
pub fn select_constraints(stats: &EffectorStats, cfg: &LearnConfig) -> Vec<Constraint> {
    let ab = cfg.ablation;
    let spread = stats
        .position_std_m
        .iter()
        .any(|s| *s > cfg.tsr_position_std_m);
    let tsr = |rpy_bounds_rad: [Interval; 3]| {
        Constraint::Tsr(Tsr {
            origin: Pose::from_parts(stats.mean.translation(), UnitQuaternion::identity()),
            ee_offset: Pose::from_parts(Vector3::zeros(), stats.mean.rotation()),
            position_bounds_m: stats.position_bounds_m,
            rpy_bounds_rad,
        })
    };
    if ab.tsr_only {
        return vec![tsr(stats.rpy_bounds_rad)];
    }
    let has_locks = !stats.locks.is_empty();
    // Orientation carried by CAD locks is not duplicated in the position constraint.
    let orientation_from_spread = !has_locks;
    let mut out = Vec::new();
    if spread {
        let rpy_b = if orientation_from_spread {
            stats.rpy_bounds_rad
        } else {
            [Interval::FREE_ANGLE; 3]
        };
        out.push(tsr(rpy_b));
    } else {
        let max_std = stats.position_std_m.iter().copied().fold(0.0, f64::max);
        let orientation_tolerance_rad = (orientation_from_spread
            && stats.rotation_rms_rad <= cfg.cad_rms_rad)
            .then(|| (3.0 * stats.rotation_rms_rad).max(cfg.pose_orientation_tolerance_rad));
        out.push(Constraint::PoseTarget(PoseTarget {
            pose: stats.mean,
            position_tolerance_m: (3.0 * max_std).max(cfg.pose_position_tolerance_m),
            orientation_tolerance_rad,
        }));
    }
    if !ab.drop_cad_posture {
        out.extend(stats.locks.iter().cloned().map(Constraint::AxisLock));
    }
    out
}

struct Sample {
    demo: usize,
    seq: usize,
    poses: Vec<Pose>,
    grippers: Vec<Gripper>,
}

/// Learns the entry for the demos' common label. `rng` seeds the k-means restarts.
pub fn learn_entry<R: Rng>(
    demos: &[Demonstration],
    cfg: &LearnConfig,
    rng: &mut R,
) -> Result<KbEntry, KbError> {
    learn_entry_within(demos, cfg, rng, None)
}

/// [`learn_entry`] that stops with [`KbError::OverBudget`] once `budget` has passed since it
/// began (checked between k-means seedings and iterations and between learned keyframes, so it
/// overruns by at most one of those steps); `None` learns to the end.
pub fn learn_entry_within<R: Rng>(
    demos: &[Demonstration],
    cfg: &LearnConfig,
    rng: &mut R,
    budget: Option<std::time::Duration>,
) -> Result<KbEntry, KbError> {
    let start = std::time::Instant::now();
    let expired = || budget.is_some_and(|b| start.elapsed() > b);
    let first = demos.first().ok_or(KbError::NoDemos)?;
    let label = first.label.clone().ok_or_else(|| KbError::Unlabelled {
        demo: first.id.clone(),
    })?;
    let mut samples = Vec::new();
    let mut points = Vec::new();
    let mut free_axis = None;
    for (di, demo) in demos.iter().enumerate() {
        demo.validate()?;
        let l = demo.label.as_ref().ok_or_else(|| KbError::Unlabelled {
            demo: demo.id.clone(),
        })?;
        if l.object_type != label.object_type
            || l.mode != label.mode
            || l.roles.len() != label.roles.len()
        {
            return Err(KbError::LabelMismatch {
                demo: demo.id.clone(),
                expected: label.key(),
                found: l.key(),
            });
        }
        for (seq, kf) in demo.keyframes.iter().enumerate() {
            let f = keyframe_features(kf, &l.object, &l.roles, cfg.symmetry_radial_m)?;
            if let Some(obj) = kf.objects.get(&l.object) {
                free_axis = free_axis.or(obj.symmetry_axis);
            }
            points.push(f.vector());
            let grippers = l
                .roles
                .iter()
                .map(|r| kf.effectors.get(r).map_or(Gripper::Open, |e| e.gripper))
                .collect();
            samples.push(Sample {
                demo: di,
                seq,
                poses: f.relative,
                grippers,
            });
        }
    }
    let mean_len =
        demos.iter().map(|d| d.keyframes.len()).sum::<usize>() as f64 / demos.len() as f64;
    let k = (mean_len.round() as usize).clamp(1, points.len());
    let over_budget = || KbError::OverBudget {
        entry: label.key(),
        keyframes: points.len(),
        clusters: k,
        elapsed_s: start.elapsed().as_secs_f64(),
        budget_s: budget.map_or(f64::INFINITY, |b| b.as_secs_f64()),
    };
    let mut clustering = kmeans_until(
        &points,
        k,
        cfg.kmeans_restarts,
        cfg.kmeans_max_iter,
        rng,
        &expired,
    )?
    .ok_or_else(over_budget)?;
    // A demo contributes at most one keyframe per cluster: an extra keyframe (marked twice, or an
    // intermediate one) is the member farther from the centroid and is left out of the statistics.
    let mut best: BTreeMap<(usize, usize), (usize, f64)> = BTreeMap::new();
    for (i, (s, &c)) in samples.iter().zip(&clustering.assignment).enumerate() {
        let d: f64 = points[i]
            .iter()
            .zip(&clustering.centroids[c])
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        let slot = best.entry((s.demo, c)).or_insert((i, d));
        if d < slot.1 {
            *slot = (i, d);
        }
    }
    for (i, (s, a)) in samples
        .iter()
        .zip(clustering.assignment.iter_mut())
        .enumerate()
    {
        if best.get(&(s.demo, *a)).is_some_and(|b| b.0 != i) {
            *a = usize::MAX;
        }
    }

    // Order clusters by the most common sequence index of their members (ties: mean index).
    let mut order: Vec<(usize, f64, usize)> = Vec::new();
    for c in 0..k {
        let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
        let mut sum = 0.0;
        let mut n = 0usize;
        for (s, &a) in samples.iter().zip(&clustering.assignment) {
            if a == c {
                *counts.entry(s.seq).or_default() += 1;
                sum += s.seq as f64;
                n += 1;
            }
        }
        if n == 0 {
            continue;
        }
        let mode = counts
            .iter()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
            .map_or(0, |(s, _)| *s);
        order.push((mode, sum / n as f64, c));
    }
    order.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));

    let roles: Vec<Role> = if label.roles.len() == 1 {
        vec![ANY_HAND.to_string()]
    } else {
        label.roles.clone()
    };
    let mut keyframes: Vec<LearnedKeyframe> = Vec::new();
    for (mode, _, c) in order {
        if expired() {
            return Err(over_budget());
        }
        let members: Vec<&Sample> = samples
            .iter()
            .zip(&clustering.assignment)
            .filter(|(_, &a)| a == c)
            .map(|(s, _)| s)
            .collect();
        let mut effectors = Vec::new();
        for (slot, role) in roles.iter().enumerate() {
            let poses: Vec<Pose> = members
                .iter()
                .filter_map(|s| s.poses.get(slot).copied())
                .collect();
            let closed = members
                .iter()
                .filter(|s| s.grippers.get(slot) == Some(&Gripper::Closed))
                .count();
            let stats = effector_stats(&poses, cfg);
            let constraints = select_constraints(&stats, cfg);
            effectors.push(LearnedEffector {
                role: role.clone(),
                gripper: if 2 * closed > members.len() {
                    Gripper::Closed
                } else {
                    Gripper::Open
                },
                stats,
                constraints,
                move_in_line: None,
            });
        }
        keyframes.push(LearnedKeyframe {
            sequence_index: mode,
            members: members.len(),
            effectors,
        });
    }
    // Move-in-line between consecutive keyframes that both carry a CAD posture constraint.
    let trajectory = !(cfg.ablation.drop_cad_trajectory || cfg.ablation.tsr_only);
    for i in 1..keyframes.len() {
        for slot in 0..roles.len() {
            let prev_lock = keyframes[i - 1]
                .effectors
                .get(slot)
                .is_some_and(|e| !e.stats.locks.is_empty());
            let cur_lock = keyframes[i]
                .effectors
                .get(slot)
                .is_some_and(|e| !e.stats.locks.is_empty());
            if trajectory && prev_lock && cur_lock {
                if let Some(e) = keyframes[i].effectors.get_mut(slot) {
                    e.move_in_line = Some(MoveInLine {
                        lateral_tolerance_m: cfg.line_lateral_tolerance_m,
                        orientation_tolerance_rad: Some(cfg.line_orientation_tolerance_rad),
                    });
                }
            }
        }
    }
    Ok(KbEntry {
        object_type: label.object_type.clone(),
        mode: label.mode.clone(),
        roles,
        frame: GoalFrame {
            frame: FrameRef::EntryObject,
            free_axis,
        },
        demos: demos.len(),
        keyframes,
        config: cfg.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_contract::pose::axis_angle;

    fn lock(rel: AxisRelation, a: usize, b: usize, s: f64) -> AxisLock {
        AxisLock {
            effector_axis: basis(a, 1.0),
            frame_axis: basis(b, s),
            relation: rel,
            tolerance_rad: 0.05,
        }
    }

    #[test]
    fn minimal_locks_drops_implied() {
        use AxisRelation::*;
        let all = vec![
            lock(Parallel, 0, 2, 1.0),
            lock(Parallel, 1, 1, 1.0),
            lock(Parallel, 2, 0, -1.0),
            lock(Perpendicular, 2, 2, 1.0),
            lock(Perpendicular, 0, 0, 1.0),
        ];
        let keys: Vec<_> = minimal_locks(all).iter().map(AxisLock::key).collect();
        assert_eq!(
            keys,
            vec![
                (Parallel, [0, 0, 1], [-1, 0, 0]),
                (Parallel, [1, 0, 0], [0, 0, 1])
            ]
        );
        // a lone perpendicular lock survives
        let keys: Vec<_> = minimal_locks(vec![lock(Perpendicular, 2, 2, 1.0)])
            .iter()
            .map(AxisLock::key)
            .collect();
        assert_eq!(keys.len(), 1);
    }

    #[test]
    fn stats_find_single_axis_lock_under_free_roll() {
        // hand z antiparallel to frame z, free rotation about it, 1 mm position noise
        let down = axis_angle(&basis(0, 1.0), std::f64::consts::PI);
        let poses: Vec<Pose> = (0..8)
            .map(|i| {
                let spin = axis_angle(&basis(2, 1.0), i as f64 * 0.8);
                Pose::from_parts(Vector3::new(0.001 * (i % 3) as f64, 0.0, 0.1), spin * down)
            })
            .collect();
        let cfg = LearnConfig::default();
        let s = effector_stats(&poses, &cfg);
        let keys: Vec<_> = s.locks.iter().map(AxisLock::key).collect();
        assert_eq!(keys, vec![(AxisRelation::Parallel, [0, 0, 1], [0, 0, -1])]);
        let c = select_constraints(&s, &cfg);
        assert!(
            matches!(&c[0], Constraint::PoseTarget(p) if p.orientation_tolerance_rad.is_none())
        );
        assert_eq!(c.len(), 2);
    }

    #[test]
    fn config_rejects_unknown_keys_and_fills_defaults() {
        let cfg =
            config_from_toml("tsr_position_std_m = 0.02\n[ablation]\ntsr_only = true\n").unwrap();
        assert_eq!(cfg.tsr_position_std_m, 0.02);
        assert_eq!(cfg.cad_rms_rad, 0.105);
        assert!(cfg.ablation.tsr_only);
        assert!(matches!(
            config_from_toml("t_tsr = 1.0"),
            Err(KbError::Config { .. })
        ));
    }
}
