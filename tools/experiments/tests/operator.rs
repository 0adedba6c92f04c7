//! The manual operator's pause-and-correct, message by message (no simulator loop): while the
//! executor reports a step's plan PAUSED, a NUDGE command is a correction: a short plan from the
//! measured state, and once it is DONE the rest of the step is planned again (no keyframe check).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::LearnConfig;
use apprentice_contract::PlanRequest;
use apprentice_experiments::generator::PaperTask;
use apprentice_experiments::lockstep::{ground_truth, LockstepPlanner};
use apprentice_experiments::paper::learn_paper_tasks;
use apprentice_lcmtypes::apprentice::{
    exec_status_t, plan_t, request_header_t, sequencer_command_t, task_step_t,
};
use apprentice_planner::service::Reply;
use apprentice_robot::Robot;
use apprentice_sequencer::{kin, OperatorMode, Output, Sequencer, SequencerConfig};
use apprentice_sim::{Sim, SimConfig, TrackingModel};

fn status(state: i8, plan_id: &str) -> exec_status_t {
    exec_status_t {
        state,
        plan_id: plan_id.into(),
        ..Default::default()
    }
}

/// The plan request among `out`, answered by apprentice-planner (in lock step).
fn solve(robot: &Robot, out: &[Output], now: i64) -> (PlanRequest, plan_t) {
    let r = out
        .iter()
        .find_map(|o| match o {
            Output::PlanRequest(r) => Some(r.clone()),
            _ => None,
        })
        .expect("a plan request");
    let req: PlanRequest = serde_json::from_str(&r.request_json).unwrap();
    let plan = match LockstepPlanner::new(robot.clone()).answer(&r, now) {
        Reply::Plan(p) => *p,
        Reply::Error(e) => panic!("planner error: {e:?}"),
    };
    assert_eq!(plan.status, plan_t::STATUS_SOLVED, "{}", plan.report_json);
    (req, plan)
}

/// The dual_arm robot, a simulator of `scene` (perfect tracking) and a sequencer for `task`
/// learned from one demo, with `cfg` (auto-approving).
fn setup(task: PaperTask, scene: &str, cfg: SequencerConfig) -> (Robot, Sim, Sequencer) {
    let robot = Robot::load("dual_arm").unwrap();
    let model = learn_paper_tasks(&[task], 0, &LearnConfig::default())
        .unwrap()
        .remove(0);
    let sim = Sim::new(
        robot.clone(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig {
            tracking: TrackingModel::None,
            seed: 0,
            start_utime: 0,
        },
    )
    .unwrap();
    let cfg = SequencerConfig {
        auto_approve: true,
        ..cfg
    };
    let map = kin::effector_map(&robot);
    let seq = Sequencer::new(robot.clone(), model, map, cfg).unwrap();
    (robot, sim, seq)
}

#[test]
fn a_nudge_while_paused_corrects_and_replans_the_rest_of_the_step() {
    let (robot, sim, mut seq) = setup(
        PaperTask::Extract,
        "extract",
        SequencerConfig {
            operator: OperatorMode::Manual,
            ..Default::default()
        },
    );
    seq.on_robot_state(&sim.robot_state()).unwrap();
    seq.on_object_poses(ground_truth(&sim));
    let mut now = 0;
    let out = seq.tick(now);
    let (_, step_plan) = solve(&robot, &out, now);
    seq.on_plan(&step_plan);
    now += 10_000;
    let out = seq.tick(now);
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Approval(a) if a.plan_id == step_plan.plan_id)));
    // Running, then paused by the operator (`apprentice pause`).
    seq.on_exec_status(&status(exec_status_t::STATE_EXECUTING, &step_plan.plan_id));
    now += 10_000;
    seq.tick(now);
    seq.on_exec_status(&status(exec_status_t::STATE_PAUSED, &step_plan.plan_id));
    now += 10_000;
    seq.tick(now);
    // NUDGE 1 cm up: a correction plan, one intervention.
    seq.on_command(&sequencer_command_t {
        header: request_header_t {
            request_id: "op-1".into(),
            ..Default::default()
        },
        command: sequencer_command_t::NUDGE,
        effector: "right".into(),
        displacement: vec![0.0, 0.0, 0.01],
        ..Default::default()
    });
    now += 10_000;
    let out = seq.tick(now);
    let nudge_steps: Vec<&task_step_t> = out
        .iter()
        .filter_map(|o| match o {
            Output::Step(s) if s.phase == task_step_t::PHASE_NUDGE => Some(s),
            _ => None,
        })
        .collect();
    assert_eq!(nudge_steps.len(), 1, "{:?}", seq.detail());
    assert_eq!(nudge_steps[0].nudge, vec![0.0, 0.0, 0.01]);
    let (nudge_req, nudge_plan) = solve(&robot, &out, now);
    // The correction starts where the robot is and ends 1 cm above the measured tool point.
    assert_eq!(nudge_req.effectors.len(), 1);
    let e = &nudge_req.effectors[0];
    let q = kin::full_q(&robot, &sim.robot_state(), &robot.nominal).unwrap();
    let here = kin::frame_pose(&robot, &e.ee_frame, &q).unwrap();
    let goal = match &e.constraints[0] {
        apprentice_contract::Constraint::PoseTarget(t) => t.pose,
        other => panic!("{other:?}"),
    };
    let d = goal.translation() - here.translation();
    assert!(
        (d - nalgebra::Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-9,
        "{d:?}"
    );
    let counts = seq.counts();
    assert_eq!((counts.nudges, counts.corrections), (1, 1));
    seq.on_plan(&nudge_plan);
    now += 10_000;
    let out = seq.tick(now);
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Approval(a) if a.plan_id == nudge_plan.plan_id)));
    seq.on_exec_status(&status(exec_status_t::STATE_EXECUTING, &nudge_plan.plan_id));
    now += 10_000;
    seq.tick(now);
    seq.on_exec_status(&status(exec_status_t::STATE_DONE, &nudge_plan.plan_id));
    now += 10_000;
    let out = seq.tick(now);
    // Done: the rest of the same step is planned (no keyframe check, no gripper).
    assert!(!out
        .iter()
        .any(|o| matches!(o, Output::Step(s) if s.phase == task_step_t::PHASE_CHECK)));
    assert!(!out.iter().any(|o| matches!(o, Output::Gripper(_))));
    let (rest, _) = solve(&robot, &out, now);
    assert_eq!(rest.step, 0);
    assert_eq!(seq.step(), 0);
    assert_eq!(seq.counts().interventions(), 1);
}

/// A step whose goal names an object not seen yet (the button, when the camera cannot see it
/// at the start) waits for its pose, then goes on when perception reports it.
#[test]
fn a_step_waits_for_an_object_first_seen_after_the_start() {
    let (robot, sim, mut seq) = setup(
        PaperTask::DoorButton,
        "door_button",
        SequencerConfig {
            operator: OperatorMode::Autonomous,
            gripper_settle_s: 0.0,
            ..Default::default()
        },
    );
    let all = ground_truth(&sim);
    let mut door_only = all.clone();
    door_only.remove("button");
    let first_button_step = (0..seq.num_steps())
        .find(|&k| seq.step_objects(k).contains(&"button".to_string()))
        .unwrap();
    assert!(first_button_step > 0);
    assert!(!seq.required_objects().contains(&"button".to_string()));
    seq.on_robot_state(&sim.robot_state()).unwrap();
    seq.on_object_poses(door_only.clone());
    let mut now = 0;
    let mut waited = false;
    for _ in 0..200 {
        now += 10_000;
        let out = seq.tick(now);
        if out
            .iter()
            .any(|o| matches!(o, Output::Step(s) if s.phase == task_step_t::PHASE_WAIT_POSES))
        {
            assert_eq!(seq.step(), first_button_step);
            // Still not seen: still waiting, nothing planned.
            seq.on_object_poses(door_only.clone());
            let out = seq.tick(now + 10_000);
            assert!(!out.iter().any(|o| matches!(o, Output::PlanRequest(_))));
            // Seen: the step is planned.
            seq.on_object_poses(all.clone());
            let out = seq.tick(now + 20_000);
            assert!(out.iter().any(|o| matches!(o, Output::PlanRequest(_))));
            waited = true;
            break;
        }
        // Plans are "executed" at once (the robot does not move: autonomous carries on).
        if out.iter().any(|o| matches!(o, Output::PlanRequest(_))) {
            let (_, plan) = solve(&robot, &out, now);
            seq.on_plan(&plan);
            seq.tick(now + 1);
            seq.on_exec_status(&status(exec_status_t::STATE_DONE, &plan.plan_id));
        }
    }
    assert!(waited, "never waited for the button: {}", seq.detail());
}
