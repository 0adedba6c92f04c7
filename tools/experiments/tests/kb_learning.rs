//! Scores the learner against the generator's ground truth (30 seeds, 7 demos per entry).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use apprentice_contract::{
    Constraint, ContractError, EffectorBinding, EffectorMap, FrameRef, Gripper, KbEntry,
    LearnConfig, Pose, TaskModel,
};
use apprentice_experiments::generator::{
    entry_specs, generate_entry_demos, generate_task_demo, score_entry, score_task, NoiseModel,
    PaperTask,
};
use apprentice_kb::{learn_entry, learn_task, TaskConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SEEDS: u64 = 30;

fn learn_all(seed: u64, n: usize, cfg: &LearnConfig) -> Vec<KbEntry> {
    let noise = NoiseModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    entry_specs()
        .iter()
        .map(|spec| {
            let demos = generate_entry_demos(spec, n, &noise, &mut rng, 0);
            learn_entry(&demos, cfg, &mut rng).unwrap()
        })
        .collect()
}

fn task_model(seed: u64, task: PaperTask, kb: &[KbEntry], cfg: &LearnConfig) -> TaskModel {
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
    let demo = generate_task_demo(task, 0, &NoiseModel::default(), &mut rng, 0).unwrap();
    learn_task(&demo, kb, cfg, &TaskConfig::default()).unwrap()
}

/// Per entry and keyframe: CAD lock set, TSR-vs-pose decision and move-in-line equal the truth;
/// learned position bounds contain the true region.
#[test]
fn learner_recovers_ground_truth_constraints() {
    let cfg = LearnConfig::default();
    let specs = entry_specs();
    let (mut ok, mut total) = (0, 0);
    let (mut locks, mut tsr, mut lines, mut eff_kf) = (0, 0, 0, 0);
    let (mut dims_in, mut dims, mut ratio, mut free) = (0, 0, 0.0, 0);
    for seed in 0..SEEDS {
        for (entry, spec) in learn_all(seed, 7, &cfg).iter().zip(&specs) {
            let s = score_entry(entry, spec);
            total += 1;
            ok += usize::from(s.structure_ok());
            locks += s.locks_ok;
            tsr += s.tsr_decision_ok;
            lines += s.line_ok;
            eff_kf += s.total;
            dims_in += s.region_dims_contained;
            dims += s.region_dims_total;
            ratio += s.free_width_ratio_sum;
            free += s.free_dims;
        }
    }
    let ratio = ratio / free as f64;
    println!(
        "entries with exact structure {ok}/{total}; effector-keyframes: locks {locks}/{eff_kf}, \
         tsr decision {tsr}/{eff_kf}, move-in-line {lines}/{eff_kf}; position dims contained \
         {dims_in}/{dims}; mean learned/true width of free dims {ratio:.2}"
    );
    // measured: 179/180, locks 420/420, tsr 419/420, lines 420/420, dims 1215/1260, ratio 1.98
    assert!(ok >= 177, "exact structure {ok}/{total}");
    assert_eq!(locks, eff_kf, "every CAD lock set must match");
    assert_eq!(lines, eff_kf, "every move-in-line decision must match");
    assert!(tsr + 2 >= eff_kf, "tsr decisions {tsr}/{eff_kf}");
    assert!(
        dims_in as f64 >= 0.95 * dims as f64,
        "contained {dims_in}/{dims}"
    );
    assert!(ratio < 2.2, "bounds too loose: {ratio}");
}

/// Each task demo's reaching windows match the right (object, mode) among the six entries, with the
/// right effectors and keyframes, and move-in-line lands on the truth's segments (extraction, tray lift).
#[test]
fn task_matching_picks_the_right_entry_among_six() {
    let cfg = LearnConfig::default();
    let mut ok = 0;
    let mut worst_margin = f64::INFINITY;
    for seed in 0..SEEDS {
        let kb = learn_all(seed, 7, &cfg);
        assert_eq!(kb.len(), 6);
        for task in PaperTask::ALL {
            let model = task_model(seed, task, &kb, &cfg);
            let s = score_task(&model, &task.truth());
            if s.matches_ok && s.lines_ok {
                ok += 1;
            } else {
                println!("seed {seed}: {:?}", s.problems);
            }
            for m in &model.matches {
                if let Some(apprentice_contract::clearn::RunnerUp { distance_m: d, .. }) =
                    &m.runner_up
                {
                    worst_margin = worst_margin.min(d - m.distance_m);
                }
            }
        }
    }
    println!("task demos fully right {ok}/{}; smallest distance margin to a runner-up {worst_margin:.3} m", SEEDS * 4);
    assert_eq!(ok, SEEDS as usize * 4);
    assert!(worst_margin > 0.0);
}

fn robot_a() -> EffectorMap {
    let mut effectors = BTreeMap::new();
    for (role, frame) in [("left", "left_palm"), ("right", "right_palm")] {
        effectors.insert(
            role.to_string(),
            EffectorBinding {
                frame: frame.into(),
                hand_to_ee: Pose::IDENTITY,
            },
        );
    }
    EffectorMap {
        robot: "atlas".into(),
        effectors,
    }
}

fn robot_b() -> EffectorMap {
    // a robot whose tool frames are rotated 90° about the approach axis and offset 3 cm along it
    let c = Pose::from_parts(
        nalgebra::Vector3::new(0.0, 0.0, -0.03),
        apprentice_contract::pose::axis_angle(&[0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2),
    );
    let mut effectors = BTreeMap::new();
    for (role, frame) in [("left", "l_tool0"), ("right", "r_tool0")] {
        effectors.insert(
            role.to_string(),
            EffectorBinding {
                frame: frame.into(),
                hand_to_ee: c,
            },
        );
    }
    EffectorMap {
        robot: "dual_iiwa".into(),
        effectors,
    }
}

/// Object poses and hand poses at a demo's first keyframe.
/// The pick-drop task learned from one generated demo (seed 77) with a knowledge base of 4
/// demos per task, and the demo's first object and effector poses.
fn learned_pick_drop() -> (
    apprentice_contract::TaskModel,
    BTreeMap<String, Pose>,
    BTreeMap<String, Pose>,
) {
    let cfg = LearnConfig::default();
    let kb = learn_all(4, 7, &cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let demo =
        generate_task_demo(PaperTask::PickDrop, 0, &NoiseModel::default(), &mut rng, 0).unwrap();
    let model = learn_task(&demo, &kb, &cfg, &TaskConfig::default()).unwrap();
    let (scene, start) = first_scene(&demo);
    (model, scene, start)
}

fn first_scene(
    demo: &apprentice_contract::Demonstration,
) -> (BTreeMap<String, Pose>, BTreeMap<String, Pose>) {
    let k = &demo.keyframes[0];
    (
        k.objects.iter().map(|(n, o)| (n.clone(), o.pose)).collect(),
        k.effectors
            .iter()
            .map(|(n, e)| (n.clone(), e.pose))
            .collect(),
    )
}

/// The same task model converts for two robots; the world hand targets agree to 1e-9 and every
/// converted goal constraint is satisfied (residual < 1e-6) by the converted nominal pose.
#[test]
fn task_model_converts_for_another_robot_unchanged() {
    let cfg = LearnConfig::default();
    let kb = learn_all(4, 7, &cfg);
    for task in PaperTask::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let demo = generate_task_demo(task, 0, &NoiseModel::default(), &mut rng, 0).unwrap();
        let model = learn_task(&demo, &kb, &cfg, &TaskConfig::default()).unwrap();
        let before = serde_json::to_string(&model).unwrap();
        let (scene, start) = first_scene(&demo);
        let (a, b) = (robot_a(), robot_b());
        let ra = model.plan_requests(&scene, &start, &a).unwrap();
        let rb = model.plan_requests(&scene, &start, &b).unwrap();
        assert_eq!(
            serde_json::to_string(&model).unwrap(),
            before,
            "model must not change"
        );
        assert_eq!(ra.len(), model.steps.len());
        assert_eq!(ra.len(), rb.len());
        for (sa, sb) in ra.iter().zip(&rb) {
            for (ea, eb) in sa.effectors.iter().zip(&sb.effectors) {
                assert_ne!(ea.ee_frame, eb.ee_frame);
                let ca = a.effectors[&ea.role].hand_to_ee.inverse();
                let cb = b.effectors[&eb.role].hand_to_ee.inverse();
                let ha = ea.nominal_world.compose(&ca);
                let hb = eb.nominal_world.compose(&cb);
                assert!((ha.translation() - hb.translation()).norm() < 1e-9);
                assert!(ha.rotation().angle_to(&hb.rotation()) < 1e-9);
                for req in [ea, eb] {
                    let FrameRef::Fixed { pose: frame } = &req.goal.frame else {
                        panic!("unresolved frame {:?}", req.goal.frame);
                    };
                    let ee_in_frame = frame.relative(&req.nominal_world);
                    for c in &req.constraints {
                        let r = c.residual(&ee_in_frame);
                        assert!(
                            r.is_satisfied(1e-6),
                            "{task:?} step {} {}: {r:?}",
                            sa.step,
                            c.name()
                        );
                    }
                }
            }
        }
        // the model's last step for a missing role cannot be mapped on a one-armed robot
        let mut one_arm = robot_a();
        one_arm.effectors.remove("left");
        if model.roles.iter().any(|r| r == "left") {
            assert!(matches!(
                model.plan_requests(&scene, &start, &one_arm),
                Err(ContractError::UnmappedRole { ref role, .. }) if role == "left"
            ));
        }
    }
}

fn count(model: &TaskModel) -> (usize, usize, usize, usize) {
    let (mut tsr, mut locks, mut poses, mut lines) = (0, 0, 0, 0);
    for s in &model.steps {
        for e in &s.effectors {
            lines += usize::from(e.move_in_line.is_some());
            for c in &e.constraints {
                match c {
                    Constraint::Tsr(_) => tsr += 1,
                    Constraint::AxisLock(_) => locks += 1,
                    Constraint::PoseTarget(_) => poses += 1,
                }
            }
        }
    }
    (tsr, locks, poses, lines)
}

/// Fig. 6 ablations: each switch removes exactly its constraint family from the tray task model.
#[test]
fn ablations_drop_the_selected_constraint_families() {
    let full_cfg = LearnConfig::default();
    let full = task_model(2, PaperTask::Tray, &learn_all(2, 7, &full_cfg), &full_cfg);
    let (tsr, locks, poses, lines) = count(&full);
    // tray: 2 KB keyframes x 2 hands, each 2 locks; TSRs on all 4; lift = 2 pose targets; 4 lines
    assert_eq!((tsr, locks, poses, lines), (4, 8, 2, 4));

    let mut cfg = LearnConfig::default();
    cfg.ablation.drop_cad_posture = true;
    let m = task_model(2, PaperTask::Tray, &learn_all(2, 7, &cfg), &cfg);
    assert_eq!(count(&m), (4, 0, 2, 4));

    let mut cfg = LearnConfig::default();
    cfg.ablation.drop_cad_trajectory = true;
    let m = task_model(2, PaperTask::Tray, &learn_all(2, 7, &cfg), &cfg);
    assert_eq!(count(&m), (4, 8, 2, 0));

    let mut cfg = LearnConfig::default();
    cfg.ablation.tsr_only = true;
    let m = task_model(2, PaperTask::Tray, &learn_all(2, 7, &cfg), &cfg);
    assert_eq!(count(&m), (6, 0, 0, 0));
}

/// Same seed, same KB (byte-identical JSON); a different seed gives different demos.
#[test]
fn learning_is_deterministic_for_a_seed() {
    let cfg = LearnConfig::default();
    let a = serde_json::to_string(&learn_all(9, 7, &cfg)).unwrap();
    let b = serde_json::to_string(&learn_all(9, 7, &cfg)).unwrap();
    let c = serde_json::to_string(&learn_all(10, 7, &cfg)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

/// A hand holding its object off the planned grasp (`plan_requests_holding`): the goal frames of
/// the held role move by the offset until the keyframe that opens its gripper, so the object
/// (not the hand) goes where it was shown; the other role and later steps are unchanged.
#[test]
fn a_held_objects_grasp_offset_moves_the_holding_roles_goals_until_release() {
    let (model, scene, start) = learned_pick_drop();
    // From the step after the grasp closed (the first with a closed gripper before it).
    let closed_at = model
        .steps
        .iter()
        .position(|s| s.effectors.iter().any(|e| e.gripper == Gripper::Closed))
        .unwrap();
    let role = model.steps[closed_at].effectors[0].role.clone();
    let mut held = model.clone();
    held.steps = held.steps.split_off(closed_at + 1);
    let a = robot_a();
    let plain = held.plan_requests(&scene, &start, &a).unwrap();
    let d = [0.008, -0.004, 0.002];
    let grasps = BTreeMap::from([(role.clone(), d)]);
    let shifted = held
        .plan_requests_holding(&scene, &start, &a, &grasps)
        .unwrap();
    let mut holding = true;
    let mut moved = 0;
    for (s, (p, q)) in held.steps.iter().zip(plain.iter().zip(&shifted)) {
        for (ep, eq) in p.effectors.iter().zip(&q.effectors) {
            let diff = eq.nominal_world.translation() - ep.nominal_world.translation();
            let relative = matches!(
                s.effectors
                    .iter()
                    .find(|e| e.role == ep.role)
                    .map(|e| &e.goal.frame),
                Some(FrameRef::PreviousKeyframe { .. })
            );
            if ep.role == role && holding && !relative {
                assert!(
                    (diff - nalgebra::Vector3::from(d)).norm() < 1e-12,
                    "{diff:?}"
                );
                moved += 1;
            } else if !relative {
                assert!(
                    diff.norm() < 1e-12,
                    "step {} {}: {diff:?}",
                    s.demo_keyframe,
                    ep.role
                );
            }
            if ep.role == role && ep.gripper == Gripper::Open {
                holding = false;
            }
        }
    }
    assert!(moved >= 1, "no held step moved");
    assert!(!holding, "pick-drop releases the cylinder");
}

/// The pick-drop carry (the keyframe before the release, closed, over the container) is anchored
/// to the container it ends over, with the container's free axis: resolved from a hand turned
/// about the vertical by +-0.9 rad at the grasp (the side grasp leaves that spin free, and the
/// collision-aware plans grasp up to 50 degrees off the demo), it still goes over the container,
/// to the same point. Relative to the previous keyframe, as before, the 40 cm carry turned with
/// the hand (0.9 rad: 0.35 m off, towards the torso).
#[test]
fn the_pick_drop_carry_goes_over_the_container_however_the_grasp_turned() {
    let (model, scene, start) = learned_pick_drop();
    let right = |s: &apprentice_contract::TaskStep| {
        s.effectors
            .iter()
            .find(|e| e.role == "right")
            .unwrap()
            .clone()
    };
    let closed_at = model
        .steps
        .iter()
        .position(|s| right(s).gripper == Gripper::Closed)
        .unwrap();
    let release = closed_at
        + model.steps[closed_at..]
            .iter()
            .position(|s| right(s).gripper == Gripper::Open)
            .unwrap();
    let carry = release - 1;
    assert!(
        carry > closed_at + 1,
        "a lift between the grasp and the carry"
    );
    let c = right(&model.steps[carry]);
    assert_eq!(c.gripper, Gripper::Closed);
    assert_eq!(
        c.goal.frame,
        FrameRef::Object {
            name: "container".into()
        }
    );
    assert!(c.goal.free_axis.is_some());
    // The lift stays relative to the hand.
    assert!(matches!(
        right(&model.steps[carry - 1]).goal.frame,
        FrameRef::PreviousKeyframe { .. }
    ));
    let a = robot_a();
    let full = model.plan_requests(&scene, &start, &a).unwrap();
    let grasp = full[closed_at].effectors[0].nominal_world;
    let mut held = model.clone();
    held.steps = held.steps.split_off(closed_at + 1);
    let container = scene["container"].translation();
    let mut ends = Vec::new();
    for angle in [0.0, 0.9, -0.9] {
        let turn = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), angle);
        let hand = Pose::from_parts(grasp.translation(), turn * grasp.rotation());
        let hands = BTreeMap::from([("right".to_string(), hand)]);
        let reqs = held.plan_requests(&scene, &hands, &a).unwrap();
        let end = reqs[carry - closed_at - 1].effectors[0]
            .nominal_world
            .translation();
        let off = end - container;
        assert!(
            off.xy().norm() < 0.03,
            "{angle}: {off:?} from the container"
        );
        ends.push(end);
    }
    for e in &ends[1..] {
        assert!((e - ends[0]).norm() < 1e-9, "{e:?} != {:?}", ends[0]);
    }
}
