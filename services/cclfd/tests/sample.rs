#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Learning from the recordings and sampling waypoint sequences on the Sawyer model.

use std::path::{Path, PathBuf};

use apprentice_cclfd::model::{learn, sample, Arm, LearnParams};
use apprentice_cclfd::predicate::{all_hold, State};
use apprentice_cclfd::{Demonstration, KeyframeType};
use apprentice_robot::Robot;

fn data(task: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(task)
}

fn demos(task: &str, constrained: bool) -> Vec<Demonstration> {
    Demonstration::load_dir(&data(task).join("raw"))
        .unwrap()
        .into_iter()
        .filter(|d| constrained || !d.name.starts_with("constrained"))
        .collect()
}

#[test]
fn a_repaired_pour_model_samples_a_valid_waypoint_sequence() {
    let cfg = apprentice_cclfd::config::load(&data("cup_pour_repair").join("config.json")).unwrap();
    let model = learn(
        "pour",
        &cfg,
        &demos("cup_pour_repair", true),
        &LearnParams::default(),
    )
    .unwrap();
    assert_eq!(model.keyframes.len(), 61);
    let ct: Vec<u32> = model
        .keyframes
        .iter()
        .filter(|k| k.kind == KeyframeType::ConstraintTransition)
        .map(|k| k.id)
        .collect();
    assert_eq!(ct, vec![3, 14, 30, 38]);
    // 4 demonstrations x 11 frames per regular keyframe, x 5 per transition keyframe.
    assert_eq!(model.keyframes[0].points.len(), 44);
    assert_eq!(model.keyframes[2].points.len(), 20);
    assert_eq!(model.keyframes[13].constraints, vec![1, 2]);
    let robot = Robot::load("sawyer").unwrap();
    let s = sample(&model, &robot, 1).unwrap();
    eprintln!(
        "pour repaired seed 1: {} waypoints {:?}, skipped {:?}, culled {} , failed {:?}",
        s.waypoints.len(),
        s.waypoints.iter().map(|w| w.keyframe).collect::<Vec<_>>(),
        s.skipped,
        s.culled.len(),
        s.failed
    );
    assert_eq!(s.failed, None);
    // Every transition keyframe is kept, and each waypoint satisfies its constraints by FK.
    for id in &ct {
        assert!(s.waypoints.iter().any(|w| w.keyframe == *id), "{id}");
    }
    let mut arm = Arm::new(&robot, &model.frame, &model.joints).unwrap();
    for w in &s.waypoints {
        let pose = arm.pose(&w.q).unwrap().unwrap();
        let st = State {
            robot: pose,
            items: vec![],
        };
        assert!(
            all_hold(&cfg, &w.constraints, &st).unwrap(),
            "{}",
            w.keyframe
        );
        assert!(w.log_likelihood.is_finite());
    }
    // Same seed, same sequence.
    assert_eq!(sample(&model, &robot, 1).unwrap(), s);
}

#[test]
fn an_unsatisfiable_transition_fails_by_name_and_a_regular_keyframe_is_skipped() {
    use apprentice_cclfd::config::ConstraintKind;
    let cfg = apprentice_cclfd::config::load(&data("cup_pour_repair").join("config.json")).unwrap();
    let mut model = learn(
        "pour",
        &cfg,
        &demos("cup_pour_repair", true),
        &LearnParams::default(),
    )
    .unwrap();
    // No orientation is within 0 degrees of upright: constraint 2 cannot hold.
    for c in &mut model.config.constraints {
        if let ConstraintKind::Upright {
            threshold_angle_deg,
            ..
        } = &mut c.kind
        {
            *threshold_angle_deg = 0.0;
        }
    }
    model.keyframes[0].constraints = vec![2];
    model.sampling.max_attempts = 200;
    let robot = Robot::load("sawyer").unwrap();
    let s = sample(&model, &robot, 3).unwrap();
    assert_eq!(s.skipped, vec![1]);
    assert_eq!(
        s.waypoints.iter().map(|w| w.keyframe).collect::<Vec<_>>(),
        vec![2]
    );
    assert_eq!(
        s.failed.as_deref(),
        Some("keyframe 3 (constraint_transition, constraints [2]): none of 200 samples satisfies the constraints")
    );
}

#[test]
fn models_round_trip_as_a_skill_model_of_family_cclfd() {
    use apprentice_contract::SkillModel;
    let cfg =
        apprentice_cclfd::config::load(&data("place_atop_repair").join("config.json")).unwrap();
    let model = learn(
        "place",
        &cfg,
        &demos("place_atop_repair", false),
        &LearnParams::default(),
    )
    .unwrap();
    assert_eq!(model.keyframes.len(), 33);
    assert!(model.keyframes.iter().all(|k| k.constraints.is_empty()));
    let text = serde_json::to_string(&SkillModel::Cclfd(model.clone())).unwrap();
    assert!(text.starts_with("{\"family\":\"cclfd\""), "{}", &text[..40]);
    let back = SkillModel::from_json(&text).unwrap();
    assert_eq!(back.family(), "cclfd");
    assert_eq!(back.into_cclfd().unwrap(), model);
}

#[test]
fn the_sawyer_gripper_tip_is_135_mm_along_the_hand_z_axis() {
    use apprentice_robot::nalgebra::Vector3;
    let robot = Robot::load("sawyer").unwrap();
    let m = &robot.model;
    let hand = m.frame_id("right_hand").unwrap();
    let tip = m.frame_id("right_gripper_tip").unwrap();
    let mut state = m.new_state();
    let mut q = robot.nominal.clone();
    // A recorded configuration: the first frame of the constrained pour demonstration.
    let demo =
        Demonstration::load(&data("cup_pour_repair").join("raw/constrained_demonstration.json"))
            .unwrap();
    for (i, v) in demo.observations[0].robot.joints.iter().enumerate() {
        q[m.dof_index(&format!("right_j{i}")).unwrap()] = *v;
    }
    m.forward_kinematics(&q, &mut state).unwrap();
    let (h, t) = (state.pose(hand).unwrap(), state.pose(tip).unwrap());
    let want = h.translation + h.rotation * Vector3::new(0.0, 0.0, 0.135);
    assert!((t.translation - want).norm() < 1e-12);
    assert!(((t.translation - h.translation).norm() - 0.135).abs() < 1e-12);
    assert!((t.rotation - h.rotation).norm() < 1e-12);
}
