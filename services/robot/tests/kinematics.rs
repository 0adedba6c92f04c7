//! Kinematics of the shipped robots: FK against Pinocchio, Jacobians against finite differences,
//! centre of mass against the mass-weighted sum of the links.

use apprentice_robot::nalgebra::{Matrix3, Matrix3xX, Matrix6xX, Vector3};
use apprentice_robot::{Model, Robot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROBOTS: [&str; 4] = ["iiwa14", "sawyer", "dual_arm", "atlas"];

/// A random configuration: within limits, floating-base coordinates in a box.
fn random_q(model: &Model, rng: &mut ChaCha8Rng) -> Vec<f64> {
    model
        .lower_limits()
        .iter()
        .zip(model.upper_limits())
        .map(|(&lo, &hi)| {
            let (lo, hi) = (lo.max(-1.2), hi.min(1.2));
            rng.gen_range(lo..=hi)
        })
        .collect()
}

/// Rotation vector of a small rotation `r` (its skew-symmetric part; error O(angle^3)).
fn log(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) / 2.0
}

#[test]
fn fk_matches_pinocchio_on_every_frame() {
    let fixture: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/pinocchio_fk.json")).unwrap();
    for name in ROBOTS {
        let robot = Robot::load(name).unwrap();
        let model = &robot.model;
        let reference = &fixture[name];
        let mass = reference["mass"].as_f64().unwrap();
        assert!((model.total_mass() - mass).abs() < 1e-9, "{name} mass");
        let mut state = model.new_state();
        for case in reference["cases"].as_array().unwrap() {
            let mut q = vec![0.0; model.dof_count()];
            let named = case["q"].as_object().unwrap();
            assert_eq!(named.len(), model.dof_count(), "{name}");
            for (dof, value) in named {
                q[model.dof_index(dof).unwrap()] = value.as_f64().unwrap();
            }
            model.forward_kinematics(&q, &mut state).unwrap();
            let frames = case["frames"].as_object().unwrap();
            assert_eq!(frames.len(), model.frame_count(), "{name}");
            for (frame, v) in frames {
                let v: Vec<f64> = v
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                let pose = state.pose(model.frame_id(frame).unwrap()).unwrap();
                let p = Vector3::new(v[0], v[1], v[2]);
                let r = Matrix3::from_row_slice(&v[3..12]);
                assert!(
                    (pose.translation - p).norm() < 1e-9,
                    "{name} {frame} position"
                );
                assert!((pose.rotation - r).amax() < 1e-9, "{name} {frame} rotation");
            }
            let com: Vec<f64> = case["com"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let c = model.center_of_mass(&state).unwrap();
            let err = (c - Vector3::from_column_slice(&com)).norm();
            assert!(err < 1e-9, "{name} com {c:?} vs {com:?}");
        }
    }
}

#[test]
fn frame_jacobians_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let h = 1e-6;
    for name in ROBOTS {
        let robot = Robot::load(name).unwrap();
        let model = &robot.model;
        let n = model.dof_count();
        let mut state = model.new_state();
        let (mut plus, mut minus) = (model.new_state(), model.new_state());
        let mut jac = Matrix6xX::zeros(n);
        for _ in 0..3 {
            let q = random_q(model, &mut rng);
            model.forward_kinematics(&q, &mut state).unwrap();
            for (f, _) in model.frames().iter().enumerate().step_by(3) {
                let frame = model.frames()[f].name.as_str();
                let id = model.frame_id(frame).unwrap();
                model.frame_jacobian(&state, id, &mut jac).unwrap();
                for j in 0..n {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[j] += h;
                    qm[j] -= h;
                    model.forward_kinematics(&qp, &mut plus).unwrap();
                    model.forward_kinematics(&qm, &mut minus).unwrap();
                    let (pp, pm) = (plus.pose(id).unwrap(), minus.pose(id).unwrap());
                    let lin = (pp.translation - pm.translation) / (2.0 * h);
                    let ang = log(&(pp.rotation * pm.rotation.transpose())) / (2.0 * h);
                    let col = jac.column(j);
                    let err_lin = (col.fixed_rows::<3>(0) - lin).amax();
                    let err_ang = (col.fixed_rows::<3>(3) - ang).amax();
                    assert!(
                        err_lin < 1e-6,
                        "{name} {frame} dof {j}: linear error {err_lin}"
                    );
                    assert!(
                        err_ang < 1e-6,
                        "{name} {frame} dof {j}: angular error {err_ang}"
                    );
                }
            }
        }
    }
}

#[test]
fn point_jacobian_matches_finite_differences() {
    let robot = Robot::load("dual_arm").unwrap();
    let model = &robot.model;
    let n = model.dof_count();
    let id = model.frame_id("left_gripper_palm").unwrap();
    let point = Vector3::new(0.01, -0.02, 0.15);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let q = random_q(model, &mut rng);
    let (mut s, mut sp, mut sm) = (model.new_state(), model.new_state(), model.new_state());
    model.forward_kinematics(&q, &mut s).unwrap();
    let mut jac = Matrix6xX::zeros(n);
    model.point_jacobian(&s, id, &point, &mut jac).unwrap();
    let h = 1e-6;
    for j in 0..n {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[j] += h;
        qm[j] -= h;
        model.forward_kinematics(&qp, &mut sp).unwrap();
        model.forward_kinematics(&qm, &mut sm).unwrap();
        let d = (sp.pose(id).unwrap().transform_point(&point)
            - sm.pose(id).unwrap().transform_point(&point))
            / (2.0 * h);
        assert!((jac.fixed_view::<3, 1>(0, j) - d).amax() < 1e-6, "dof {j}");
    }
    // A point Jacobian differs from the frame-origin one by the lever arm.
    let mut origin = Matrix6xX::zeros(n);
    model.frame_jacobian(&s, id, &mut origin).unwrap();
    let lever = s.pose(id).unwrap().rotation * point;
    for j in 0..n {
        let w: Vector3<f64> = origin.fixed_view::<3, 1>(3, j).into();
        let v_origin: Vector3<f64> = origin.fixed_view::<3, 1>(0, j).into();
        let v_point: Vector3<f64> = jac.fixed_view::<3, 1>(0, j).into();
        assert!((v_point - (v_origin + w.cross(&lever))).amax() < 1e-12);
    }
}

#[test]
fn center_of_mass_is_the_mass_weighted_sum_of_links() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for name in ROBOTS {
        let robot = Robot::load(name).unwrap();
        let model = &robot.model;
        let mut state = model.new_state();
        let q = random_q(model, &mut rng);
        model.forward_kinematics(&q, &mut state).unwrap();
        let (mut sum, mut mass) = (Vector3::zeros(), 0.0);
        for (frame, pose) in model.frames().iter().zip(state.poses()) {
            sum += pose.transform_point(&frame.com) * frame.mass;
            mass += frame.mass;
        }
        assert!((mass - model.total_mass()).abs() < 1e-12, "{name}");
        let com = model.center_of_mass(&state).unwrap();
        assert!((com - sum / mass).norm() < 1e-12, "{name}");
        let mut jac = Matrix3xX::zeros(model.dof_count());
        let com2 = model.com_jacobian(&mut state, &mut jac).unwrap();
        assert!((com2 - com).norm() < 1e-12, "{name}");
    }
}

#[test]
fn com_jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let h = 1e-6;
    for name in ROBOTS {
        let robot = Robot::load(name).unwrap();
        let model = &robot.model;
        let n = model.dof_count();
        let mut state = model.new_state();
        let mut jac = Matrix3xX::zeros(n);
        for _ in 0..3 {
            let q = random_q(model, &mut rng);
            model.forward_kinematics(&q, &mut state).unwrap();
            model.com_jacobian(&mut state, &mut jac).unwrap();
            for j in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[j] += h;
                qm[j] -= h;
                model.forward_kinematics(&qp, &mut state).unwrap();
                let cp = model.center_of_mass(&state).unwrap();
                model.forward_kinematics(&qm, &mut state).unwrap();
                let cm = model.center_of_mass(&state).unwrap();
                let d = (cp - cm) / (2.0 * h);
                let err = (jac.column(j) - d).amax();
                assert!(err < 1e-7, "{name} dof {j}: error {err}");
            }
        }
    }
}

#[test]
fn wrong_sizes_are_errors_not_panics() {
    use apprentice_robot::KinematicsError as E;
    let iiwa = Robot::load("iiwa14").unwrap();
    let sawyer = Robot::load("sawyer").unwrap();
    let m = &iiwa.model;
    let mut state = m.new_state();
    assert_eq!(
        m.forward_kinematics(&[0.0; 6], &mut state),
        Err(E::ConfigurationLength {
            expected: 7,
            got: 6
        })
    );
    let mut other = sawyer.model.new_state();
    assert_eq!(
        m.forward_kinematics(&[0.0; 7], &mut other),
        Err(E::StateMismatch {
            expected: 12,
            got: 25
        })
    );
    let mut jac = Matrix6xX::zeros(6);
    let ee = m.frame_id("iiwa_link_ee").unwrap();
    m.forward_kinematics(&[0.0; 7], &mut state).unwrap();
    assert_eq!(
        m.frame_jacobian(&state, ee, &mut jac),
        Err(E::OutputColumns {
            expected: 7,
            got: 6
        })
    );
    let last = &sawyer.model.frames()[sawyer.model.frame_count() - 1].name;
    let far = sawyer.model.frame_id(last).unwrap();
    assert!(far.index() >= m.frame_count());
    assert_eq!(
        state.pose(far),
        Err(E::FrameOutOfRange {
            frame: far.index(),
            count: m.frame_count()
        })
    );
}

/// `Model::lever_arms` bounds the motion of every point near a frame along a straight joint-space
/// motion (conservative advancement): over 40 random segments per robot, every frame, points up to
/// 0.2 m from its origin, 64 steps per segment, `|p(s) − p(0)| <= s Σ |Δq_j| L_j`; and the bound
/// is not vacuous (finite, and within 20x of the largest motion seen).
#[test]
fn lever_arms_bound_the_motion_of_points_near_a_frame() {
    let reach = 0.2;
    for name in ROBOTS {
        let robot = Robot::load(name).unwrap();
        let m = &robot.model;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut sa, mut ss) = (m.new_state(), m.new_state());
        let mut worst_ratio: f64 = 0.0;
        for _ in 0..40 {
            let qa = random_q(m, &mut rng);
            let qb = random_q(m, &mut rng);
            m.forward_kinematics(&qa, &mut sa).unwrap();
            for frame in m.frames() {
                let id = m.frame_id(&frame.name).unwrap();
                let bound: f64 = m
                    .lever_arms(id, reach)
                    .iter()
                    .map(|&(d, l)| (qb[d] - qa[d]).abs() * l)
                    .sum();
                assert!(bound.is_finite(), "{name} {}", frame.name);
                let dir = Vector3::new(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                );
                let local = dir.normalize() * reach * rng.gen_range(0.0..=1.0);
                let pa = sa.pose(id).unwrap();
                let p0 = pa.translation + pa.rotation * local;
                for i in 1..=64 {
                    let s = i as f64 / 64.0;
                    let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + s * (b - a)).collect();
                    m.forward_kinematics(&q, &mut ss).unwrap();
                    let ps = ss.pose(id).unwrap();
                    let moved = (ps.translation + ps.rotation * local - p0).norm();
                    assert!(
                        moved <= s * bound + 1e-9,
                        "{name} {} s={s}: moved {moved} > {}",
                        frame.name,
                        s * bound
                    );
                    if bound > 1e-9 {
                        worst_ratio = worst_ratio.max(moved / (s * bound));
                    }
                }
            }
        }
        assert!(
            worst_ratio > 0.05,
            "{name}: the bound is 20x loose or more ({worst_ratio})"
        );
    }
}
