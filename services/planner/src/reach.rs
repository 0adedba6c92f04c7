//! The reach bound: a certificate, before any solve, that a position target is out of reach.
//!
//! A revolute coordinate's origin that lies on the axes of every coordinate before it on the
//! frame's chain is moved by no configuration (each rotation of the chain fixes it: the first
//! joint's origin, and for the iiwa also the shoulder, on the first joint's vertical axis). The
//! frame's origin stays within that coordinate's lever arm ([`Model::lever_arms`]: the sum of the
//! chain's offsets below it) of such a point in every configuration, so a `pose_target` whose
//! tolerance ball lies wholly outside that sphere cannot be met. Why: without it an unreachable
//! target ran every start to the maximum penalty (~42 ms on the iiwa, where SNOPT says
//! "infeasible" in ~5 ms). Chains with a prismatic coordinate before the centre (a floating base)
//! give no bound; joint limits are not used (the bound is only ever looser than the truth).

use apprentice_contract::constraints::Constraint;
use apprentice_contract::{PlanRequest, ResidualEntry};
use apprentice_robot::nalgebra::{Matrix6xX, Vector3};
use apprentice_robot::{DofKind, FrameId, KinematicState, Robot};

use crate::eval::Goal;
use crate::validate::Checked;
use crate::PlanError;

/// A point no configuration moves, and how far from it the frame's origin can get.
struct Centre {
    joint: String,
    point: Vector3<f64>,
    reach: f64,
}

/// The fixed centres of `frame`'s chain (root first) at the start state `st`.
fn centres(robot: &Robot, st: &KinematicState, frame: FrameId) -> Result<Vec<Centre>, PlanError> {
    let m = &robot.model;
    let mut jac = Matrix6xX::zeros(m.dof_count());
    m.frame_jacobian(st, frame, &mut jac)?;
    let arms = m.lever_arms(frame, 0.0);
    let mut axes: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
    let mut out = Vec::new();
    for &(d, arm) in &arms {
        let dof = &m.dofs()[d];
        if dof.kind != DofKind::Revolute {
            break;
        }
        let o = st.pose(dof.frame)?.translation;
        let a = Vector3::new(jac[(3, d)], jac[(4, d)], jac[(5, d)]);
        let fixed = axes.iter().all(|(p, u)| (o - p).cross(u).norm() <= 1e-9);
        if fixed && arm.is_finite() {
            out.push(Centre {
                joint: dof.name.clone(),
                point: o,
                reach: arm,
            });
        }
        axes.push((o, a));
    }
    Ok(out)
}

/// The least distance from `c` to where a point `p` of goal frame `goal` can be: `p` itself, or,
/// with a free axis, the circle `p` sweeps about it.
fn distance(goal: &Goal, p: &Vector3<f64>, c: &Vector3<f64>) -> f64 {
    match &goal.free_axis {
        None => (goal.pose.transform_point(&(*p).into()).coords - c).norm(),
        Some(a) => {
            let c = goal.pose.inverse_transform_point(&(*c).into()).coords;
            let (ap, ac) = (a.dot(p), a.dot(&c));
            let r = (p - a.as_ref() * ap).norm();
            let cr = (c - a.as_ref() * ac).norm();
            ((ac - ap).powi(2) + (cr - r).powi(2)).sqrt()
        }
    }
}

/// One `pose_target` entry per position target out of reach, by the bound (`position_m`: how much
/// at least it is missed by), the reason in `detail`. Empty when the bound certifies nothing.
pub(crate) fn unreachable(
    robot: &Robot,
    req: &PlanRequest,
    checked: &Checked,
) -> Result<Vec<ResidualEntry>, PlanError> {
    let m = &robot.model;
    let mut st = m.new_state();
    m.forward_kinematics(&req.start, &mut st)?;
    let tol = req.options.feasibility_tol;
    let effectors = req.effectors.iter().zip(&checked.effectors).map(|(e, t)| {
        (
            e.role.as_str(),
            e.ee_frame.as_str(),
            format!("goal:{}", e.role),
            t.frame,
            &t.goal,
            req.num_knots - 1,
            &e.constraints,
        )
    });
    let knot = req
        .knot_constraints
        .iter()
        .zip(&checked.knot_constraints)
        .map(|(kc, t)| {
            (
                kc.ee_frame.as_str(),
                kc.ee_frame.as_str(),
                kc.target_frame.clone(),
                t.frame,
                &t.goal,
                t.knots.first().copied().unwrap_or(1),
                &kc.constraints,
            )
        });
    let mut out = Vec::new();
    for (effector, frame_name, target, frame, goal, at, constraints) in effectors.chain(knot) {
        let targets: Vec<_> = constraints
            .iter()
            .filter_map(|c| match c {
                Constraint::PoseTarget(t) => Some(t),
                _ => None,
            })
            .collect();
        if targets.is_empty() {
            continue;
        }
        let cs = centres(robot, &st, frame)?;
        for t in targets {
            let p = t.pose.translation();
            let best = cs
                .iter()
                .map(|c| {
                    (
                        distance(goal, &p, &c.point) - c.reach - t.position_tolerance_m,
                        c,
                    )
                })
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let Some((excess, c)) = best else { continue };
            if excess > tol {
                out.push(ResidualEntry {
                    constraint: "pose_target".into(),
                    effector: effector.into(),
                    frame: frame_name.into(),
                    target_frame: target.clone(),
                    knot: at,
                    position_m: excess,
                    rotation_rad: 0.0,
                    detail: format!(
                        "unreachable: target {:.3} m from {} (tolerance {} m), the chain reaches {:.3} m from it",
                        excess + c.reach + t.position_tolerance_m,
                        c.joint,
                        t.position_tolerance_m,
                        c.reach
                    ),
                    satisfied: false,
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::fd;

    /// The iiwa's first joint and its shoulder (joint 2, on joint 1's axis) are fixed centres
    /// (joint 3's origin is off joint 2's axis: not one). Each centre's reach is the sum of the
    /// offsets below it, checked against FK: no sampled configuration gets further.
    #[test]
    fn iiwa_centres_bound_every_sampled_configuration() {
        let r = fd::iiwa();
        let m = &r.model;
        let ee = m.frame_id("iiwa_link_ee").unwrap();
        let mut st = m.new_state();
        m.forward_kinematics(&r.nominal, &mut st).unwrap();
        let cs = centres(&r, &st, ee).unwrap();
        let names: Vec<&str> = cs.iter().map(|c| c.joint.as_str()).collect();
        assert_eq!(names, ["iiwa_joint_1", "iiwa_joint_2"]);
        assert!((cs[1].point - Vector3::new(0.0, 0.0, 0.36)).norm() < 1e-9);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let mut furthest = vec![0.0f64; cs.len()];
        for _ in 0..2000 {
            let q: Vec<f64> = (0..m.dof_count())
                .map(|j| rand::Rng::gen_range(&mut rng, m.lower_limits()[j]..=m.upper_limits()[j]))
                .collect();
            m.forward_kinematics(&q, &mut st).unwrap();
            let p = st.pose(ee).unwrap().translation;
            for (f, c) in furthest.iter_mut().zip(&cs) {
                *f = f.max((p - c.point).norm());
            }
        }
        for (f, c) in furthest.iter().zip(&cs) {
            assert!(*f <= c.reach + 1e-12, "{} {f} > {}", c.joint, c.reach);
            // Not loose either: the arm stretches out nearly straight.
            assert!(*f > 0.9 * c.reach, "{} {f} vs {}", c.joint, c.reach);
        }
    }

    /// With a free axis the target sweeps a circle: the bound is the distance to the circle.
    #[test]
    fn distance_to_a_free_axis_circle() {
        use apprentice_robot::nalgebra::{Isometry3, Unit};
        let goal = Goal {
            pose: Isometry3::translation(1.0, 0.0, 0.0),
            free_axis: Some(Unit::new_normalize(Vector3::z())),
        };
        // A point 0.5 m off the axis at height 0.2 sweeps a circle of radius 0.5 about x = 1.
        let p = Vector3::new(0.5, 0.0, 0.2);
        let d = distance(&goal, &p, &Vector3::new(0.0, 0.0, 0.0));
        assert!(
            (d - (0.5f64.powi(2) + 0.2f64.powi(2)).sqrt()).abs() < 1e-12,
            "{d}"
        );
        let fixed = Goal::fixed(goal.pose);
        let d = distance(&fixed, &p, &Vector3::zeros());
        assert!(
            (d - (1.5f64.powi(2) + 0.2f64.powi(2)).sqrt()).abs() < 1e-12,
            "{d}"
        );
    }
}
