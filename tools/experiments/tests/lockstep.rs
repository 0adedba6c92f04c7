//! One task end to end in-process: learned model -> plans (planner library) -> approvals ->
//! execution (executor library) in the simulator library -> the simulator's success checks.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::LearnConfig;
use apprentice_executor::{ExecConfig, Executor};
use apprentice_experiments::generator::PaperTask;
use apprentice_experiments::lockstep::{run_trial, TrialResult};
use apprentice_experiments::paper::learn_paper_tasks;
use apprentice_robot::Robot;
use apprentice_sequencer::{kin, OperatorMode, Sequencer, SequencerConfig};
use apprentice_sim::{Sim, SimConfig, TrackingModel};

fn trial(
    task: PaperTask,
    scene: &str,
    tracking: TrackingModel,
    mode: OperatorMode,
    reset: u64,
) -> TrialResult {
    let robot = Robot::load("dual_arm").unwrap();
    let model = learn_paper_tasks(&[task], 0, &LearnConfig::default())
        .unwrap()
        .remove(0);
    let mut sim = Sim::new(
        robot.clone(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig {
            tracking,
            seed: 3,
            start_utime: 0,
        },
    )
    .unwrap();
    sim.reset(Some(reset), true, "t").unwrap();
    let mut ex = Executor::new(robot.clone(), ExecConfig::default());
    let cfg = SequencerConfig {
        auto_approve: true,
        operator: mode,
        ..Default::default()
    };
    let map = kin::effector_map(&robot);
    let mut seq = Sequencer::new(robot, model, map, cfg).unwrap();
    let r = run_trial(&mut sim, &mut ex, &mut seq, 10_000, 300.0);
    for s in &r.steps {
        eprintln!(
            "step {} phase {} err {:.4} {}",
            s.step, s.phase, s.keyframe_error_m, s.detail
        );
    }
    for c in &r.checks {
        eprintln!(
            "check {} {} {} {} {}",
            c.name, c.ok, c.value, c.relation, c.threshold
        );
    }
    eprintln!(
        "{:?} finished {} aborted {} {}",
        r.counts, r.finished, r.aborted, r.detail
    );
    r
}

#[test]
fn pick_drop_end_to_end_succeeds_by_the_simulators_checks() {
    let r = trial(
        PaperTask::PickDrop,
        "pick_drop",
        TrackingModel::None,
        OperatorMode::Autonomous,
        1,
    );
    assert!(r.finished, "{}", r.detail);
    assert_eq!(r.counts.unplanned_steps, 0);
    assert_eq!(r.checks.len(), 3);
    assert!(r.success, "{:?}", r.checks);
}

/// A 1.3 cm RMS tracking field drifts the held cylinder into the bore wall along the extraction
/// line; the scripted operator watches the line, pauses, nudges back and replans the rest.
#[test]
fn shared_autonomy_corrects_an_extraction_that_drifts_into_the_wall() {
    let field = TrackingModel::Field {
        rms_m: 0.013,
        length_m: 0.4,
    };
    let auto = trial(
        PaperTask::Extract,
        "extract",
        field,
        OperatorMode::Autonomous,
        0,
    );
    let wall = |r: &TrialResult| {
        let c = r
            .checks
            .iter()
            .find(|c| c.name == "max_wall_offset_m")
            .unwrap();
        (c.ok, c.value, c.threshold)
    };
    let (ok, offset, clearance) = wall(&auto);
    assert!(
        auto.finished && !ok && offset > clearance,
        "{:?}",
        auto.checks
    );
    assert_eq!(auto.counts.corrections, 0);
    let shared = trial(
        PaperTask::Extract,
        "extract",
        field,
        OperatorMode::Scripted,
        0,
    );
    assert!(shared.success, "{:?}", shared.checks);
    // Corrected at 0.5 x the line's 1 cm lateral tolerance: the cylinder stays within 8 mm.
    let (_, offset, _) = wall(&shared);
    assert!(offset < 0.008, "{offset}");
    assert!(shared.counts.corrections >= 2, "{:?}", shared.counts);
    assert_eq!(shared.counts.unplanned_steps, 0);
    // Every correction is a PAUSE on the executor, a NUDGE step, then the rest replanned.
    let nudges = shared
        .steps
        .iter()
        .filter(|s| s.phase == apprentice_lcmtypes::apprentice::task_step_t::PHASE_NUDGE)
        .count();
    assert_eq!(nudges as u32, shared.counts.nudges);
}

/// Door-button trial 5 of `apprentice demo --shared --tracking-error field:0.02 --executor
/// reactive` (seed 0: the demo's simulator seed 3, scene reset 3004, planner seed 4), lock step
/// at 5 ms, with the scene as the demo gives it (a held door's hand keeps to its hinge circle).
/// With the door hinged on its right (before issue 18's layout change) this trial's step-2
/// grasp plan without a joint-limit margin put the left elbow 0.05 rad from its 2.0944 rad
/// limit; the arm tracked 0.06 rad short, the command stopped at the limit, and the hand ended
/// 28 mm from the plan with three nudges to the same pose not moving it; the 0.1 rad margin fixed
/// it. Hinged on its left the handle is 15 cm nearer the left shoulder (world y 0.25 against
/// 0.40) and the grasp no longer comes near the elbow's limit: without the margin step 2 ends
/// 1.2 mm from its plan at the first check. No trial reproduces the miss today (door-button
/// trials 1-22 and pick-drop trials 2 and 6 of the same command with `--joint-limit-margin 0`:
/// no missed keyframe; the door moved 15-28 cm to the left in this trial: no miss either), so
/// this asserts that the trial misses no keyframe with or without the margin (step 2 within 6 mm
/// at its one check: 1.2 mm without the margin, 4.7 mm with it; without the margin the demo's and this trial have one line correction,
/// not a miss), and the margin's own behaviour is `services/planner/tests/joint_limit_margin.rs`'s.
fn door_button_trial5(margin: f64) -> TrialResult {
    let robot = Robot::load("dual_arm").unwrap();
    let model = learn_paper_tasks(&[PaperTask::DoorButton], 0, &LearnConfig::default())
        .unwrap()
        .remove(0);
    let mut sim = Sim::new(
        robot.clone(),
        apprentice_sim::scene::load("door_button").unwrap(),
        SimConfig {
            tracking: TrackingModel::parse("field:0.02").unwrap(),
            seed: 3,
            start_utime: 0,
        },
    )
    .unwrap();
    sim.reset(Some(3004), true, "demo").unwrap();
    let mut ex = Executor::new(
        robot.clone(),
        ExecConfig {
            reactive: Some(apprentice_executor::reactive::ReactiveConfig::default()),
            ..ExecConfig::default()
        },
    );
    let cfg = SequencerConfig {
        auto_approve: true,
        operator: OperatorMode::Scripted,
        plan_seed: 4,
        line_watch_fraction: 1.0,
        joint_limit_margin_rad: margin,
        sender: "demo-trial5".into(),
        scene: Some(apprentice_sim::scene::load("door_button").unwrap()),
        ..Default::default()
    };
    let map = kin::effector_map(&robot);
    let mut seq = Sequencer::new(robot, model, map, cfg).unwrap();
    run_trial(&mut sim, &mut ex, &mut seq, 5_000, 600.0)
}

#[test]
fn a_grasp_once_planned_at_the_elbow_limit_misses_no_keyframe_with_or_without_the_margin() {
    for margin in [0.0, 0.1] {
        let r = door_button_trial5(margin);
        assert!(r.success, "margin {margin}: {:?}", r.checks);
        assert_eq!(r.counts.missed_keyframes, 0, "margin {margin}");
        // step 2's one check: the hand at the plan's last knot
        let checks: Vec<f64> = r
            .steps
            .iter()
            .filter(|s| {
                s.step == 2 && s.phase == apprentice_lcmtypes::apprentice::task_step_t::PHASE_CHECK
            })
            .map(|s| s.keyframe_error_m)
            .collect();
        assert_eq!(checks.len(), 1, "margin {margin}: {checks:?}");
        assert!(checks[0] < 0.006, "margin {margin}: {checks:?}");
    }
}
