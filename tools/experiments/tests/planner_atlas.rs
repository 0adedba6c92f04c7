#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Atlas: a right-hand position target with both feet fixed and the centre of mass inside the
//! support polygon shrunk by 2 cm.

use apprentice_experiments::problem_sets;
use apprentice_experiments::problem_sets::seeded_rng;
use apprentice_planner::{plan, NoClock};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;

#[test]
fn atlas_hand_target_with_feet_fixed_and_com_in_support_polygon() {
    let r = Robot::load("atlas").unwrap();
    let reqs = problem_sets::atlas_hand_targets(&r, 2, &mut seeded_rng(4)).unwrap();
    for req in &reqs {
        let p = plan(&r, req, &NoClock).unwrap();
        assert!(p.status.is_solved(), "{:?}", p.status);
        let names: Vec<&str> = p
            .report
            .residuals
            .iter()
            .map(|e| e.constraint.as_str())
            .collect();
        for want in ["pose_target", "foot_fixed", "com_support", "joint_limits"] {
            assert!(names.contains(&want), "{want} missing from {names:?}");
        }
        assert!(
            p.report.residuals.iter().all(|e| e.satisfied),
            "{:?}",
            p.report.residuals
        );
        // Independent check of the final knot: feet where they started, CoM inside the hull of
        // the soles shrunk by 2 cm (the soles are axis-aligned rectangles at the nominal pose).
        let m = &r.model;
        let mut s0 = m.new_state();
        let mut s1 = m.new_state();
        m.forward_kinematics(&req.start, &mut s0).unwrap();
        m.forward_kinematics(p.q.last().unwrap(), &mut s1).unwrap();
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for c in &r.support_contacts {
            let a = s0.pose(c.frame).unwrap();
            let b = s1.pose(c.frame).unwrap();
            assert!((a.translation - b.translation).norm() < 1e-6);
            for v in &c.polygon {
                let w = a.transform_point(&Vector3::new(v[0], v[1], 0.0));
                xmin = xmin.min(w.x);
                xmax = xmax.max(w.x);
                ymin = ymin.min(w.y);
                ymax = ymax.max(w.y);
            }
        }
        let com = m.center_of_mass(&s1).unwrap();
        let inside = com.x >= xmin + 0.02 - 1e-6
            && com.x <= xmax - 0.02 + 1e-6
            && com.y >= ymin + 0.02 - 1e-6
            && com.y <= ymax - 0.02 + 1e-6;
        assert!(inside, "com {com:?} box x {xmin}..{xmax} y {ymin}..{ymax}");
        let hand = m.frame_id(problem_sets::ATLAS_HAND).unwrap();
        let target = match &req.effectors[0].constraints[0] {
            apprentice_contract::Constraint::PoseTarget(t) => t.pose.translation(),
            _ => unreachable!(),
        };
        let d = (s1.translation(hand).unwrap() - target).norm();
        assert!(d <= problem_sets::POSITION_TOL_M + 1e-6, "hand {d}");
    }
}
