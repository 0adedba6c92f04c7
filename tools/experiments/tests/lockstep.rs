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
/// at 5 ms. Without a joint-limit margin the grasp plan of step 2 puts the left elbow 0.05 rad
/// from its 2.0944 rad limit; the arm tracks 0.06 rad short of the command, the command stops
/// at the limit, so the hand ends 28 mm from the plan (16 mm outside its learned constraint)
/// and three nudges to the same pose do not move it. With the 0.1 rad margin the plan leaves
/// the elbow room and no nudge is needed.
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
        ..Default::default()
    };
    let map = kin::effector_map(&robot);
    let mut seq = Sequencer::new(robot, model, map, cfg).unwrap();
    run_trial(&mut sim, &mut ex, &mut seq, 5_000, 600.0)
}

#[test]
fn a_grasp_planned_at_the_elbow_limit_is_missed_and_the_margin_reaches_it() {
    let before = door_button_trial5(0.0);
    // step 2's check: 28 mm from the plan's last knot, three nudges, each ending as far
    let checks: Vec<f64> = before
        .steps
        .iter()
        .filter(|s| {
            s.step == 2 && s.phase == apprentice_lcmtypes::apprentice::task_step_t::PHASE_CHECK
        })
        .map(|s| s.keyframe_error_m)
        .collect();
    assert_eq!(checks.len(), 4, "{checks:?}");
    for e in &checks {
        assert!((0.027..0.030).contains(e), "{checks:?}");
    }
    assert_eq!(before.counts.nudges, 3);
    assert_eq!(before.counts.interventions(), 3);
    let after = door_button_trial5(0.1);
    assert!(after.success, "{:?}", after.checks);
    assert_eq!(after.counts.interventions(), 0);
    assert_eq!(after.counts.missed_keyframes, 0);
    let step2 = after
        .steps
        .iter()
        .rfind(|s| {
            s.step == 2 && s.phase == apprentice_lcmtypes::apprentice::task_step_t::PHASE_CHECK
        })
        .unwrap();
    assert!(step2.keyframe_error_m < 0.003, "{}", step2.keyframe_error_m);
}
