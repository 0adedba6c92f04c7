//! One task end to end in-process: learned model -> plans (planner library) -> approvals ->
//! execution (executor library) in the simulator library -> the simulator's success checks.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_executor::{ExecConfig, Executor};
use apprentice_kb::generator::PaperTask;
use apprentice_kb::LearnConfig;
use apprentice_robot::Robot;
use apprentice_sequencer::lockstep::{learn_paper_tasks, run_trial};
use apprentice_sequencer::{kin, OperatorMode, Sequencer, SequencerConfig};
use apprentice_sim::{Sim, SimConfig, SimScene, TrackingModel};

fn trial(
    task: PaperTask,
    scene: &str,
    tracking: TrackingModel,
    mode: OperatorMode,
    reset: u64,
) -> apprentice_sequencer::lockstep::TrialResult {
    let robot = Robot::load("dual_arm").unwrap();
    let model = learn_paper_tasks(&[task], 0, &LearnConfig::default())
        .unwrap()
        .remove(0);
    let mut sim = Sim::new(
        robot.clone(),
        SimScene::load(scene).unwrap(),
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
