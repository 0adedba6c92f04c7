//! Every phase transition of the sequencer, driven in-process with hand-made messages (no
//! planner, executor or simulator): a task model built here for the dual-arm robot whose goals
//! are the right hand's poses at known configurations, plans whose last knot is such a
//! configuration, executor statuses and robot states as the services would send them. Each test
//! asserts the resulting phase, what was published and the counters.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::clearn::{StepEffector, StepSource, TaskStep};
use apprentice_contract::{
    Constraint, EffectorMap, FrameRef, GoalFrame, Gripper, MoveInLine, PlanRequest, Pose,
    PoseTarget, TaskModel,
};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, plan_t, request_header_t, sequencer_command_t,
    task_status_t, task_step_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use apprentice_sequencer::kin::{self, Measured};
use apprentice_sequencer::{OperatorMode, Output, Phase, Purpose, Sequencer, SequencerConfig};
use std::collections::BTreeMap;

const TCP: &str = "right_gripper_tcp";
const S: i64 = 1_000_000;

fn robot() -> Robot {
    Robot::load("dual_arm").unwrap()
}

/// The nominal configuration with some coordinates moved by `deltas`.
fn q_with(robot: &Robot, deltas: &[(&str, f64)]) -> Vec<f64> {
    let mut q = robot.nominal.clone();
    for (name, d) in deltas {
        q[robot.model.dof_index(name).unwrap()] += d;
    }
    q
}

/// Three configurations of the right arm: the start and two goals.
fn configs(robot: &Robot) -> [Vec<f64>; 3] {
    [
        robot.nominal.clone(),
        q_with(
            robot,
            &[("right_iiwa_joint_1", 0.15), ("right_iiwa_joint_2", -0.1)],
        ),
        q_with(
            robot,
            &[("right_iiwa_joint_1", 0.25), ("right_iiwa_joint_4", 0.15)],
        ),
    ]
}

fn state(robot: &Robot, q: &[f64]) -> robot_state_t {
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    let mut rs = robot_state_t {
        num_joints: names.len() as i16,
        joint_position: q.iter().map(|&v| v as f32).collect(),
        joint_velocity: vec![0.0; names.len()],
        joint_effort: vec![0.0; names.len()],
        joint_name: names,
        ..Default::default()
    };
    rs.pose.rotation.w = 1.0;
    rs
}

fn tcp(robot: &Robot, q: &[f64]) -> Pose {
    kin::frame_pose(robot, TCP, q).unwrap()
}

/// A step taking the right hand (canonical hand frame) to where the tool point is at `q`, within
/// 2 mm and 0.02 rad, in `frame` (World, or an object at the identity pose).
fn step_to(
    robot: &Robot,
    map: &EffectorMap,
    q: &[f64],
    gripper: Gripper,
    frame: FrameRef,
    line: Option<MoveInLine>,
) -> TaskStep {
    let hand = tcp(robot, q).compose(&map.effectors["right"].hand_to_ee.inverse());
    TaskStep {
        demo_keyframe: 0,
        effectors: vec![StepEffector {
            role: "right".into(),
            source: StepSource::Demo,
            goal: GoalFrame {
                frame,
                free_axis: None,
            },
            constraints: vec![Constraint::PoseTarget(PoseTarget {
                pose: hand,
                position_tolerance_m: 0.002,
                orientation_tolerance_rad: Some(0.02),
            })],
            nominal: hand,
            gripper,
            hold: false,
            move_in_line: line,
        }],
    }
}

fn model(steps: Vec<TaskStep>) -> TaskModel {
    TaskModel {
        name: "t".into(),
        roles: vec!["right".into()],
        objects: BTreeMap::from([("button".to_string(), "button".to_string())]),
        matches: Vec::new(),
        steps,
    }
}

/// Two steps: close the gripper at configs[1], then go to configs[2].
fn two_steps(robot: &Robot) -> TaskModel {
    let map = kin::effector_map(robot);
    let [_, q1, q2] = configs(robot);
    model(vec![
        step_to(robot, &map, &q1, Gripper::Closed, FrameRef::World, None),
        step_to(robot, &map, &q2, Gripper::Closed, FrameRef::World, None),
    ])
}

fn config(operator: OperatorMode) -> SequencerConfig {
    SequencerConfig {
        auto_approve: true,
        operator,
        ..Default::default()
    }
}

/// A sequencer of the task `model` makes on the dual-arm robot at configs[0], told the object
/// poses `objects`, not ticked yet.
fn sequencer_with(
    model: fn(&Robot) -> TaskModel,
    cfg: SequencerConfig,
    objects: BTreeMap<String, Pose>,
) -> (Robot, Sequencer) {
    let robot = robot();
    let map = kin::effector_map(&robot);
    let mut seq = Sequencer::new(robot.clone(), model(&robot), map, cfg).unwrap();
    seq.on_robot_state(&state(&robot, &robot.nominal)).unwrap();
    seq.on_object_poses(objects);
    (robot, seq)
}

/// [`sequencer_with`] a button at the origin.
fn sequencer(model: fn(&Robot) -> TaskModel, cfg: SequencerConfig) -> (Robot, Sequencer) {
    let button = BTreeMap::from([("button".to_string(), Pose::IDENTITY)]);
    sequencer_with(model, cfg, button)
}

fn phases(out: &[Output]) -> Vec<i8> {
    out.iter()
        .filter_map(|o| match o {
            Output::Step(s) => Some(s.phase),
            _ => None,
        })
        .collect()
}

/// The one plan request among `out`, with its parsed JSON.
fn request(out: &[Output]) -> (String, PlanRequest) {
    let rs: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::PlanRequest(r) => Some(r),
            _ => None,
        })
        .collect();
    assert_eq!(rs.len(), 1, "plan requests in {out:?}");
    (
        rs[0].header.request_id.clone(),
        serde_json::from_str(&rs[0].request_json).unwrap(),
    )
}

/// A solved two-knot plan answering `request_id`, from `from` to `to`.
fn plan(robot: &Robot, request_id: &str, from: &[f64], to: &[f64]) -> plan_t {
    let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
    plan_t {
        utime: 0,
        request_id: request_id.into(),
        status: plan_t::STATUS_SOLVED,
        plan_id: format!("plan-{request_id}"),
        robot: robot.name.clone(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: 2,
        q: vec![from.to_vec(), to.to_vec()],
        t: vec![0.0, 1.5],
        report_json: "{}".into(),
        ..Default::default()
    }
}

fn exec(state: i8, plan_id: &str) -> exec_status_t {
    exec_status_t {
        state,
        plan_id: plan_id.into(),
        ..Default::default()
    }
}

fn command(command: i8, displacement: Vec<f64>) -> sequencer_command_t {
    sequencer_command_t {
        header: request_header_t {
            request_id: "op-1".into(),
            ..Default::default()
        },
        command,
        effector: "right".into(),
        displacement,
        ..Default::default()
    }
}

fn status(out: &[Output]) -> Option<&task_status_t> {
    out.iter().find_map(|o| match o {
        Output::Status(s) => Some(s),
        _ => None,
    })
}

/// The first tick: the first step's request. Returns its id.
fn start(seq: &mut Sequencer, now: i64) -> String {
    let out = seq.tick(now);
    assert_eq!(phases(&out), [task_step_t::PHASE_PLANNING]);
    request(&out).0
}

/// From a Planning phase: the plan to `to`, previewed and approved, and the executor running
/// it. Returns the plan id.
fn execute(robot: &Robot, seq: &mut Sequencer, id: &str, to: &[f64], now: i64) -> String {
    let from = seq.measured_q().unwrap().to_vec();
    let p = plan(robot, id, &from, to);
    seq.on_plan(&p);
    let out = seq.tick(now);
    assert_eq!(phases(&out), [task_step_t::PHASE_PREVIEW]);
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Approval(a) if a.plan_id == p.plan_id && a.approve)));
    seq.on_exec_status(&exec(exec_status_t::STATE_EXECUTING, &p.plan_id));
    let out = seq.tick(now + 10_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_EXECUTING]);
    assert!(matches!(
        seq.phase(),
        Phase::Executing { started: true, .. }
    ));
    p.plan_id
}

#[test]
fn a_task_waits_for_start_then_for_its_inputs() {
    let robot = robot();
    let map = kin::effector_map(&robot);
    let cfg = SequencerConfig {
        autostart: false,
        ..config(OperatorMode::Manual)
    };
    let mut seq = Sequencer::new(robot.clone(), two_steps(&robot), map, cfg).unwrap();
    let out = seq.tick(0);
    assert_eq!(seq.phase(), &Phase::WaitStart);
    assert_eq!(status(&out).unwrap().state, task_status_t::STATE_IDLE);
    // A command for a failed step is ignored while nothing waits for the operator.
    seq.on_command(&command(sequencer_command_t::RETRY, vec![]));
    let out = seq.tick(10_000);
    assert!(out.is_empty(), "{out:?}");
    assert_eq!(
        seq.detail(),
        "command ignored: no step is waiting for the operator"
    );
    assert_eq!(seq.counts().retries, 0);
    seq.on_command(&command(sequencer_command_t::START, vec![]));
    let out = seq.tick(20_000);
    assert_eq!(seq.phase(), &Phase::WaitInputs);
    // The status answers the command's request id.
    assert_eq!(status(&out).unwrap().request_id, "op-1");
    // Objects alone do not start it; a robot state too does.
    seq.on_object_poses(BTreeMap::new());
    assert!(phases(&seq.tick(30_000)).is_empty());
    seq.on_robot_state(&state(&robot, &robot.nominal)).unwrap();
    let out = seq.tick(40_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_PLANNING]);
    let (_, req) = request(&out);
    assert_eq!((req.step, req.effectors.len()), (0, 1));
    assert_eq!(req.effectors[0].ee_frame, TCP);
    // The start is the measured state (f32 on the wire); the other arm is held.
    for (a, b) in req.start.iter().zip(&robot.nominal) {
        assert!((a - b).abs() < 1e-6);
    }
    assert!(req.fixed_groups.contains(&"left_arm".to_string()));
    assert!(matches!(
        seq.phase(),
        Phase::Planning {
            purpose: Purpose::Step,
            ..
        }
    ));
    assert_eq!(seq.counts().plans, 1);
}

#[test]
fn reached_keyframes_grip_settle_and_finish_the_task() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [_, q1, q2] = configs(&robot);
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    // The arm arrives; DONE: the keyframe check passes, the gripper closes, 0.8 s settle.
    seq.on_robot_state(&state(&robot, &q1)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_CHECK, task_step_t::PHASE_GRIPPER]
    );
    let grips: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::Gripper(g) => Some(g),
            _ => None,
        })
        .collect();
    assert_eq!(grips.len(), 1);
    assert!(grips[0].close && grips[0].effector == "right" && grips[0].plan_id == plan_id);
    assert_eq!(
        seq.phase(),
        &Phase::Gripper {
            until: S + 800_000,
            requests: vec![grips[0].header.request_id.clone()]
        }
    );
    // (an error reply to some other request is not the gripper's)
    seq.on_error_reply(&error_reply_t {
        request_id: "someone-else".into(),
        service: "executor".into(),
        message: "refused".into(),
        ..Default::default()
    });
    assert!(seq.last_keyframe_error().position_m < 1e-6);
    // Settling: nothing until 0.8 s later, then the next step is planned.
    assert!(phases(&seq.tick(S + 700_000)).is_empty());
    let out = seq.tick(S + 800_000);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_REACHED, task_step_t::PHASE_PLANNING]
    );
    assert_eq!(seq.step(), 1);
    let (id, req) = request(&out);
    assert_eq!(req.step, 1);
    let plan_id = execute(&robot, &mut seq, &id, &q2, 2 * S);
    seq.on_robot_state(&state(&robot, &q2)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    // Step 1 keeps the gripper closed: no command, no settle.
    let out = seq.tick(3 * S);
    assert!(!out.iter().any(|o| matches!(o, Output::Gripper(_))));
    assert_eq!(
        seq.phase(),
        &Phase::Gripper {
            until: 3 * S,
            requests: vec![]
        }
    );
    let out = seq.tick(3 * S + 10_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_REACHED]);
    assert!(seq.finished());
    assert_eq!(status(&out).unwrap().state, task_status_t::STATE_FINISHED);
    let c = seq.counts();
    assert_eq!(
        (c.plans, c.solved, c.interventions(), c.missed_keyframes),
        (2, 2, 0, 0)
    );
}

#[test]
fn a_gripper_request_the_executor_refuses_fails_the_step_and_retry_grips_again() {
    // (issue 19: a stop blocks the gripper; the sequencer reports the executor's refusal)
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [_, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_robot_state(&state(&robot, &q1)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(S);
    let grip = out
        .iter()
        .find_map(|o| match o {
            Output::Gripper(g) => Some(g.clone()),
            _ => None,
        })
        .unwrap();
    assert!(grip.close && !grip.header.request_id.is_empty(), "{grip:?}");
    let why = format!(
        "gripper request '{}' (right close) refused: executor is stopped (stopped by operator): send CLEAR_STOP first",
        grip.header.request_id
    );
    seq.on_error_reply(&error_reply_t {
        request_id: grip.header.request_id.clone(),
        service: "executor".into(),
        code: error_reply_t::CODE_REFUSED,
        message: why.clone(),
        ..Default::default()
    });
    let out = seq.tick(S + 10_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(seq.phase(), &Phase::WaitOperator);
    assert_eq!(seq.detail(), format!("gripper refused by executor: {why}"));
    // RETRY replans the step; once executed, the gripper is requested again (a new id).
    seq.on_command(&command(sequencer_command_t::RETRY, vec![]));
    let out = seq.tick(S + 20_000);
    let (id, _) = request(&out);
    let plan_id = execute(&robot, &mut seq, &id, &q1, S + 30_000);
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(2 * S);
    let again = out
        .iter()
        .find_map(|o| match o {
            Output::Gripper(g) => Some(g.clone()),
            _ => None,
        })
        .unwrap();
    assert!(again.close && again.header.request_id != grip.header.request_id);
    assert!(matches!(seq.phase(), Phase::Gripper { .. }));
}

#[test]
fn no_plan_before_the_timeout_fails_the_step_for_the_manual_operator() {
    let (_, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    start(&mut seq, 0);
    assert!(
        phases(&seq.tick(30 * S)).is_empty(),
        "30 s is not over 30 s"
    );
    let out = seq.tick(30 * S + 1);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(seq.phase(), &Phase::WaitOperator);
    assert_eq!(seq.detail(), "no plan before the timeout");
    assert_eq!(
        status(&out).unwrap().state,
        task_status_t::STATE_WAITING_OPERATOR
    );
    // RETRY: the step is planned again, one intervention.
    seq.on_command(&command(sequencer_command_t::RETRY, vec![]));
    let out = seq.tick(31 * S);
    assert_eq!(phases(&out), [task_step_t::PHASE_PLANNING]);
    assert_eq!(request(&out).1.step, 0);
    assert_eq!((seq.counts().retries, seq.counts().interventions()), (1, 1));
    // ABORT ends the task.
    seq.on_command(&command(sequencer_command_t::ABORT, vec![]));
    let out = seq.tick(32 * S);
    assert!(seq.aborted());
    assert_eq!(seq.detail(), "aborted by operator");
    assert_eq!(status(&out).unwrap().state, task_status_t::STATE_ABORTED);
}

#[test]
fn unplanned_steps_are_replanned_up_to_the_retry_limit_then_the_task_aborts() {
    for (mode, counted) in [(OperatorMode::Autonomous, 0), (OperatorMode::Scripted, 2)] {
        let (robot, mut seq) = sequencer(two_steps, config(mode));
        let [q0, _, _] = configs(&robot);
        let mut id = start(&mut seq, 0);
        let mut now = 0;
        // First an error reply, then an unsolved plan: each is replanned (seed + attempt).
        seq.on_error_reply(&error_reply_t {
            request_id: id.clone(),
            service: "planner".into(),
            message: "bad request".into(),
            ..Default::default()
        });
        now += 10_000;
        let out = seq.tick(now);
        let (next, req) = request(&out);
        assert_ne!(next, id);
        assert_eq!(req.options.seed, 1, "attempt 1's seed");
        id = next;
        let mut unsolved = plan(&robot, &id, &q0, &q0);
        unsolved.status = plan_t::STATUS_INFEASIBLE;
        seq.on_plan(&unsolved);
        now += 10_000;
        let out = seq.tick(now);
        assert_eq!(request(&out).1.options.seed, 2);
        // Third failure (a timeout) is one too many: the task aborts.
        now += 31 * S;
        let out = seq.tick(now);
        assert!(seq.aborted(), "{mode:?}: {:?}", seq.phase());
        assert_eq!(seq.detail(), "no plan before the timeout");
        assert_eq!(status(&out).unwrap().state, task_status_t::STATE_ABORTED);
        let c = seq.counts();
        assert_eq!(
            (c.plans, c.solved, c.unplanned_steps, c.retries),
            (3, 0, 1, counted),
            "{mode:?}"
        );
    }
}

#[test]
fn a_planner_error_and_an_unsolved_plan_fail_the_step_with_the_reason() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [q0, _, _] = configs(&robot);
    let id = start(&mut seq, 0);
    // An error reply to another request is not this one's.
    seq.on_error_reply(&error_reply_t {
        request_id: "other".into(),
        service: "planner".into(),
        message: "x".into(),
        ..Default::default()
    });
    assert!(phases(&seq.tick(10_000)).is_empty());
    seq.on_error_reply(&error_reply_t {
        request_id: id,
        service: "planner".into(),
        message: "start outside its limits".into(),
        ..Default::default()
    });
    let out = seq.tick(20_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(
        seq.detail(),
        "planner error: planner: start outside its limits"
    );
    seq.on_command(&command(sequencer_command_t::RETRY, vec![]));
    let (id, _) = request(&seq.tick(30_000));
    let mut unsolved = plan(&robot, &id, &q0, &q0);
    unsolved.status = plan_t::STATUS_INFEASIBLE;
    unsolved.max_position_m = 0.25;
    unsolved.report_json = serde_json::json!({
        "status": {"kind": "infeasible", "violated": [{
            "constraint": "pose_target", "effector": "right", "frame": TCP,
            "target_frame": "goal:right", "knot": 1, "position_m": 0.25, "rotation_rad": 0.0,
            "satisfied": false}]},
        "report": {"residuals": [], "max_position_m": 0.25, "max_rotation_rad": 0.0,
            "cost": 0.0, "starts": 1, "qp_solves": 3, "penalty_raises": 1, "seed": 0,
            "history": []}
    })
    .to_string();
    seq.on_plan(&unsolved);
    let out = seq.tick(40_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(
        seq.detail(),
        format!(
            "plan plan-{id} not solved (status 1, worst 0.2500 m / 0.0000 rad: pose_target right \
             goal:right knot 1 0.2500 m / 0.0000 rad)"
        )
    );
    assert_eq!(seq.counts().solved, 0);
}

#[test]
fn a_plan_not_executed_before_the_timeout_fails_the_step() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [q0, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let p = plan(&robot, &id, &q0, &q1);
    seq.on_plan(&p);
    seq.tick(S);
    assert!(matches!(
        seq.phase(),
        Phase::Executing { started: false, .. }
    ));
    // The executor's IDLE before the start is no answer; a status of another plan neither.
    seq.on_exec_status(&exec(exec_status_t::STATE_IDLE, &p.plan_id));
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, "another-plan"));
    assert!(phases(&seq.tick(2 * S)).is_empty());
    assert!(
        phases(&seq.tick(61 * S)).is_empty(),
        "60 s is not over 60 s"
    );
    let out = seq.tick(61 * S + 1);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(
        seq.detail(),
        format!("plan {} not executed before the timeout", p.plan_id)
    );
    assert_eq!(seq.phase(), &Phase::WaitOperator);
}

#[test]
fn a_refused_approval_fails_the_step_and_skip_goes_on_to_the_gripper() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [q0, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let p = plan(&robot, &id, &q0, &q1);
    seq.on_plan(&p);
    seq.tick(10_000);
    // The executor answers the approval with REFUSED (e.g. a stale plan).
    let mut refused = exec(exec_status_t::STATE_REFUSED, &p.plan_id);
    refused.detail = "stale".into();
    seq.on_exec_status(&refused);
    let out = seq.tick(20_000);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(
        seq.detail(),
        format!(
            "execution of {} ended: state {} stale",
            p.plan_id,
            exec_status_t::STATE_REFUSED
        )
    );
    assert_eq!(seq.phase(), &Phase::WaitOperator);
    // SKIP: the step counts as done; its gripper closes.
    seq.on_command(&command(sequencer_command_t::SKIP, vec![]));
    let out = seq.tick(30_000);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_SKIPPED, task_step_t::PHASE_GRIPPER]
    );
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Gripper(g) if g.close)));
    assert!(matches!(
        seq.phase(),
        Phase::Gripper { until: 830_000, requests } if requests.len() == 1
    ));
    assert_eq!((seq.counts().skips, seq.counts().interventions()), (1, 1));
    // A STOPPED motion after its start fails the step too.
    let out = seq.tick(S);
    let (id, _) = request(&out);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 2 * S);
    seq.on_exec_status(&exec(exec_status_t::STATE_STOPPED, &plan_id));
    let out = seq.tick(3 * S);
    assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
    assert_eq!(seq.step(), 1);
}

#[test]
fn a_missed_keyframe_waits_for_the_manual_operator_whose_nudge_moves_the_hand() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [q0, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    // The arm did not move (the executor's FAILED: it settled off the last knot).
    seq.on_exec_status(&exec(exec_status_t::STATE_FAILED, &plan_id));
    let out = seq.tick(S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_CHECK, task_step_t::PHASE_FAILED]
    );
    let miss = (tcp(&robot, &q1).translation() - tcp(&robot, &q0).translation()).norm();
    let e = seq.last_keyframe_error();
    assert_eq!(e.frame, TCP);
    assert!((e.position_m - miss).abs() < 1e-5, "{e:?} vs {miss}");
    assert!(seq
        .detail()
        .starts_with("keyframe missed: right_gripper_tcp off by"));
    assert_eq!(seq.counts().missed_keyframes, 1);
    assert!(!out.iter().any(|o| matches!(o, Output::Gripper(_))));
    // An over-long nudge is refused; a 1 cm one is a short plan from the measured pose.
    seq.on_command(&command(sequencer_command_t::NUDGE, vec![0.2, 0.0, 0.0]));
    assert!(seq
        .tick(2 * S)
        .iter()
        .all(|o| matches!(o, Output::Status(_))));
    assert_eq!(
        seq.detail(),
        "nudge refused: displacement not finite or over 0.1 m"
    );
    seq.on_command(&command(sequencer_command_t::NUDGE, vec![0.0, 0.0, 0.01]));
    let out = seq.tick(3 * S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_NUDGE, task_step_t::PHASE_PLANNING]
    );
    let (_, req) = request(&out);
    let Constraint::PoseTarget(t) = &req.effectors[0].constraints[0] else {
        panic!("{:?}", req.effectors[0].constraints)
    };
    let d = t.pose.translation() - tcp(&robot, seq.measured_q().unwrap()).translation();
    assert!(
        (d - nalgebra::Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-9,
        "{d:?}"
    );
    // After a missed keyframe the hand turns to the step target's orientation.
    assert!(t.pose.rotation().angle_to(&tcp(&robot, &q1).rotation()) < 1e-9);
    assert_eq!(req.duration_s, Some(1.5));
    assert!(matches!(
        seq.phase(),
        Phase::Planning {
            purpose: Purpose::Nudge,
            ..
        }
    ));
    let c = seq.counts();
    assert_eq!((c.nudges, c.corrections, c.interventions()), (1, 0, 1));
}

#[test]
fn a_nudge_in_the_tool_frame_moves_and_turns_the_hand_about_its_own_axes() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let [_, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_exec_status(&exec(exec_status_t::STATE_FAILED, &plan_id));
    seq.tick(S);
    let nudge = |d: Vec<f64>, r: Vec<f64>, frame: i8| sequencer_command_t {
        displacement: d,
        rotation: r,
        nudge_frame: frame,
        ..command(sequencer_command_t::NUDGE, vec![])
    };
    // refused: a rotation over 0.5 rad, an unknown frame
    seq.on_command(&nudge(vec![0.0; 3], vec![0.0, 0.6, 0.0], 0));
    seq.tick(2 * S);
    assert_eq!(
        seq.detail(),
        "nudge refused: rotation not finite or over 0.5 rad"
    );
    seq.on_command(&nudge(vec![0.0; 3], vec![0.0; 3], 7));
    seq.tick(2 * S + 1);
    assert_eq!(
        seq.detail(),
        "nudge refused: unknown frame 7 (0 base, 1 tool)"
    );
    // 1 cm along the tool's own z (its approach axis) and 0.1 rad about its own x
    seq.on_command(&nudge(
        vec![0.0, 0.0, 0.01],
        vec![0.1, 0.0, 0.0],
        sequencer_command_t::FRAME_TOOL,
    ));
    let out = seq.tick(3 * S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_NUDGE, task_step_t::PHASE_PLANNING]
    );
    let (_, req) = request(&out);
    let Constraint::PoseTarget(t) = &req.effectors[0].constraints[0] else {
        panic!("{:?}", req.effectors[0].constraints)
    };
    let here = tcp(&robot, seq.measured_q().unwrap());
    let r = here.rotation();
    let d = t.pose.translation() - here.translation();
    let along = r * nalgebra::Vector3::new(0.0, 0.0, 0.01);
    assert!((d - along).norm() < 1e-9, "{d:?} vs {along:?}");
    let want =
        r * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.1, 0.0, 0.0));
    assert!(
        t.pose.rotation().angle_to(&want) < 1e-9,
        "turned {} rad away from the tool-frame roll",
        t.pose.rotation().angle_to(&want)
    );
    assert!((t.pose.rotation().angle_to(&r) - 0.1).abs() < 1e-9);
    // the same rotation in the base frame turns it about the base's x instead
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_exec_status(&exec(exec_status_t::STATE_FAILED, &plan_id));
    seq.tick(S);
    seq.on_command(&nudge(
        vec![0.0; 3],
        vec![0.1, 0.0, 0.0],
        sequencer_command_t::FRAME_BASE,
    ));
    let (_, req) = request(&seq.tick(2 * S));
    let Constraint::PoseTarget(t) = &req.effectors[0].constraints[0] else {
        panic!("{:?}", req.effectors[0].constraints)
    };
    let here = tcp(&robot, seq.measured_q().unwrap());
    let want = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.1, 0.0, 0.0))
        * here.rotation();
    assert!(t.pose.rotation().angle_to(&want) < 1e-9);
    assert!((t.pose.translation() - here.translation()).norm() < 1e-9);
}

#[test]
fn the_scripted_operator_nudges_a_missed_keyframe_up_to_its_limit_then_accepts_it() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Scripted));
    let [_, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let mut plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    let mut now = S;
    // The arm never moves: each check misses, and the scripted operator nudges, 3 times.
    for nudge in 1..=3 {
        seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
        let out = seq.tick(now);
        assert_eq!(
            phases(&out),
            [
                task_step_t::PHASE_CHECK,
                task_step_t::PHASE_NUDGE,
                task_step_t::PHASE_PLANNING
            ],
            "nudge {nudge}"
        );
        // by the observed error, target - measured
        let nudge_msg = out
            .iter()
            .find_map(|o| match o {
                Output::Step(s) if s.phase == task_step_t::PHASE_NUDGE => Some(s),
                _ => None,
            })
            .unwrap();
        let d =
            tcp(&robot, &q1).translation() - tcp(&robot, seq.measured_q().unwrap()).translation();
        assert!((nalgebra::Vector3::from_column_slice(&nudge_msg.nudge) - d).norm() < 1e-9);
        let (id, _) = request(&out);
        now += S;
        let here = seq.measured_q().unwrap().to_vec();
        plan_id = execute(&robot, &mut seq, &id, &here, now);
        now += S;
    }
    // The fourth miss is accepted: on to the gripper.
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(now);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_CHECK, task_step_t::PHASE_GRIPPER]
    );
    assert!(matches!(seq.phase(), Phase::Gripper { .. }));
    let c = seq.counts();
    assert_eq!(
        (c.nudges, c.missed_keyframes, c.interventions(), c.plans),
        (3, 1, 3, 4)
    );
}

#[test]
fn autonomy_carries_on_after_a_missed_keyframe() {
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Autonomous));
    let [_, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_CHECK, task_step_t::PHASE_GRIPPER]
    );
    let c = seq.counts();
    assert_eq!((c.missed_keyframes, c.interventions()), (1, 0));
}

/// A two-step task whose second step's goal is the button's frame.
fn button_task(robot: &Robot) -> TaskModel {
    let map = kin::effector_map(robot);
    let [_, q1, q2] = configs(robot);
    model(vec![
        step_to(robot, &map, &q1, Gripper::Open, FrameRef::World, None),
        step_to(
            robot,
            &map,
            &q2,
            Gripper::Open,
            FrameRef::Object {
                name: "button".into(),
            },
            None,
        ),
    ])
}

/// Runs `seq` through step 0 of [`button_task`] (started without the button's pose); returns the
/// time its step 1 started waiting.
fn to_the_button_step(robot: &Robot, seq: &mut Sequencer) -> i64 {
    let [_, q1, _] = configs(robot);
    assert_eq!(seq.required_objects(), Vec::<String>::new());
    assert_eq!(seq.step_objects(1), ["button"]);
    let id = start(seq, 0);
    let plan_id = execute(robot, seq, &id, &q1, 10_000);
    seq.on_robot_state(&state(robot, &q1)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    seq.tick(S);
    // Step 0 opened the gripper (it is the first step): settle, then step 1 waits.
    let out = seq.tick(2 * S);
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_REACHED, task_step_t::PHASE_WAIT_POSES]
    );
    assert_eq!(seq.phase(), &Phase::WaitObjects { since: 2 * S });
    assert_eq!(seq.detail(), "step 1: waiting for the pose of [\"button\"]");
    2 * S
}

#[test]
fn a_step_waits_for_an_unseen_object_and_goes_on_when_it_is_seen() {
    let (robot, mut seq) =
        sequencer_with(button_task, config(OperatorMode::Manual), BTreeMap::new());
    let since = to_the_button_step(&robot, &mut seq);
    // Still not seen: nothing published but the status.
    seq.on_object_poses(BTreeMap::new());
    assert!(seq
        .tick(since + S)
        .iter()
        .all(|o| matches!(o, Output::Status(_))));
    // Seen (at 10 cm along x): the step is planned against that pose.
    let button = Pose::from_parts(
        nalgebra::Vector3::new(0.1, 0.0, 0.0),
        nalgebra::UnitQuaternion::identity(),
    );
    seq.on_object_poses(BTreeMap::from([("button".to_string(), button)]));
    let out = seq.tick(since + 2 * S);
    assert_eq!(phases(&out), [task_step_t::PHASE_PLANNING]);
    let (_, req) = request(&out);
    assert_eq!(req.step, 1);
    let FrameRef::Fixed { pose } = &req.effectors[0].goal.frame else {
        panic!("{:?}", req.effectors[0].goal)
    };
    assert!((pose.translation() - button.translation()).norm() < 1e-12);
    // Once the task runs, an object's pose is the first one seen: a later sighting is ignored.
    seq.on_object_poses(BTreeMap::from([("button".to_string(), Pose::IDENTITY)]));
    seq.on_command(&command(sequencer_command_t::ABORT, vec![]));
    seq.tick(since + 3 * S);
    assert!(seq.aborted());
}

#[test]
fn an_object_not_seen_before_the_timeout_fails_or_aborts_the_step() {
    for mode in [OperatorMode::Manual, OperatorMode::Autonomous] {
        let (robot, mut seq) = sequencer_with(button_task, config(mode), BTreeMap::new());
        let since = to_the_button_step(&robot, &mut seq);
        assert!(phases(&seq.tick(since + 30 * S)).is_empty());
        let out = seq.tick(since + 30 * S + 1);
        assert_eq!(seq.detail(), "step 1: no pose of [\"button\"] within 30 s");
        match mode {
            OperatorMode::Manual => {
                assert_eq!(phases(&out), [task_step_t::PHASE_FAILED]);
                assert_eq!(seq.phase(), &Phase::WaitOperator);
                assert_eq!(seq.counts().unplanned_steps, 0);
            }
            _ => {
                assert!(phases(&out).is_empty());
                assert!(seq.aborted());
                assert_eq!(seq.counts().unplanned_steps, 1);
            }
        }
    }
}

/// One step: the right hand along a straight line from configs[0]'s tool pose to configs[1]'s
/// (1 cm lateral, no orientation tolerance), under the scripted operator.
fn line_task(robot: &Robot) -> TaskModel {
    let map = kin::effector_map(robot);
    let [_, q1, _] = configs(robot);
    model(vec![step_to(
        robot,
        &map,
        &q1,
        Gripper::Open,
        FrameRef::World,
        Some(MoveInLine {
            lateral_tolerance_m: 0.01,
            orientation_tolerance_rad: None,
        }),
    )])
}

/// A configuration whose tool point is `off` metres (about) off the line of [`line_task`],
/// halfway along it: returns it with its exact distance to the line.
fn off_the_line(robot: &Robot) -> (Vec<f64>, f64) {
    let [q0, q1, _] = configs(robot);
    let mid: Vec<f64> = q0.iter().zip(&q1).map(|(a, b)| 0.5 * (a + b)).collect();
    let mut q = mid;
    q[robot.model.dof_index("right_iiwa_joint_3").unwrap()] += 0.05;
    let (a, b) = (tcp(robot, &q0), tcp(robot, &q1));
    let p = tcp(robot, &q).translation();
    let d = (MoveInLine::closest_point(&a, &b, &p) - p).norm();
    (q, d)
}

/// A sequencer of [`line_task`] with `cfg` running its step's plan (EXECUTING), then a robot
/// state [`off_the_line`] and the executor's `status` of the plan: returns the robot, the
/// sequencer, the step plan's id and the configuration off the line.
fn off_the_line_while_running(
    cfg: SequencerConfig,
    status: i8,
) -> (Robot, Sequencer, String, Vec<f64>) {
    let (robot, mut seq) = sequencer(line_task, cfg);
    let (q_off, _) = off_the_line(&robot);
    let [_, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let step_plan = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_robot_state(&state(&robot, &q_off)).unwrap();
    seq.on_exec_status(&exec(status, &step_plan));
    (robot, seq, step_plan, q_off)
}

#[test]
fn the_line_watch_pauses_corrects_and_replans_the_rest_of_the_step() {
    let (robot, mut seq) = sequencer(line_task, config(OperatorMode::Scripted));
    let (q_off, d) = off_the_line(&robot);
    assert!(d > 0.005 && d < 0.05, "{d}");
    let id = start(&mut seq, 0);
    let [q0, q1, _] = configs(&robot);
    let step_plan = execute(&robot, &mut seq, &id, &q1, 10_000);
    // Within 0.5 of the 1 cm tolerance: no correction.
    seq.on_robot_state(&state(&robot, &q0)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_EXECUTING, &step_plan));
    assert!(phases(&seq.tick(30_000)).is_empty());
    // Off the line by more than 5 mm: PAUSE, and a correction back onto the line.
    seq.on_robot_state(&state(&robot, &q_off)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_EXECUTING, &step_plan));
    let out = seq.tick(40_000);
    assert!(matches!(
        &out[0],
        Output::Control(c) if c.command == exec_control_t::PAUSE
    ));
    assert_eq!(
        phases(&out),
        [task_step_t::PHASE_NUDGE, task_step_t::PHASE_PLANNING]
    );
    let (id, req) = request(&out);
    let Constraint::PoseTarget(t) = &req.effectors[0].constraints[0] else {
        panic!()
    };
    let on_line = MoveInLine::closest_point(
        &tcp(&robot, &q0),
        &tcp(&robot, &q1),
        &tcp(&robot, &q_off).translation(),
    );
    assert!((t.pose.translation() - on_line).norm() < 1e-5);
    assert!(matches!(
        seq.phase(),
        Phase::Planning {
            purpose: Purpose::Correction,
            ..
        }
    ));
    let c = seq.counts();
    assert_eq!((c.nudges, c.corrections, c.interventions()), (1, 1, 1));
    // The correction runs and is done: the rest of the step is planned from where the hand
    // is, its line starting there; no keyframe check, no gripper.
    let plan_id = execute(&robot, &mut seq, &id, &q_off, S);
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    let out = seq.tick(2 * S);
    assert_eq!(phases(&out), [task_step_t::PHASE_PLANNING]);
    let (_, rest) = request(&out);
    assert_eq!(rest.step, 0);
    let line = rest.effectors[0].line.as_ref().unwrap();
    assert!(
        (line.start.translation() - tcp(&robot, seq.measured_q().unwrap()).translation()).norm()
            < 1e-12
    );
    assert!(matches!(
        seq.phase(),
        Phase::Planning {
            purpose: Purpose::Step,
            ..
        }
    ));
    assert_eq!(seq.counts().missed_keyframes, 0);
}

#[test]
fn an_unplanned_correction_resumes_the_paused_motion() {
    let (robot, mut seq, step_plan, _) = off_the_line_while_running(
        config(OperatorMode::Scripted),
        exec_status_t::STATE_EXECUTING,
    );
    let [q0, _, _] = configs(&robot);
    let (id, _) = request(&seq.tick(S));
    let mut unsolved = plan(&robot, &id, &q0, &q0);
    unsolved.status = plan_t::STATUS_TIMEOUT;
    seq.on_plan(&unsolved);
    let out = seq.tick(2 * S);
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Control(c) if c.command == exec_control_t::RESUME)));
    assert_eq!(
        seq.phase(),
        &Phase::Executing {
            plan_id: step_plan,
            since: 2 * S,
            purpose: Purpose::Step,
            started: true
        }
    );
    assert_eq!(seq.counts().corrections, 1);
}

#[test]
fn the_watch_rests_while_paused_and_after_its_correction_limit() {
    let cfg = SequencerConfig {
        max_corrections: 0,
        ..config(OperatorMode::Scripted)
    };
    let (_, mut seq, _, _) = off_the_line_while_running(cfg, exec_status_t::STATE_EXECUTING);
    assert!(phases(&seq.tick(S)).is_empty());
    assert_eq!(seq.counts().corrections, 0);
    // With corrections left but the motion paused (by the operator): no watch either.
    let (_, mut seq, _, _) =
        off_the_line_while_running(config(OperatorMode::Scripted), exec_status_t::STATE_PAUSED);
    assert!(phases(&seq.tick(S)).is_empty());
    assert_eq!(seq.counts().corrections, 0);
    // (the same state while EXECUTING is corrected: see the tests above)
}

#[test]
fn the_forward_kinematics_of_a_state_is_the_robots() {
    let robot = robot();
    let [_, q1, q2] = configs(&robot);
    let m = Measured::new(&robot, q1.clone()).unwrap();
    for frame in [TCP, "left_gripper_tcp", "head_camera"] {
        let a = m.pose(&robot, frame).unwrap();
        let b = kin::frame_pose(&robot, frame, &q1).unwrap();
        assert_eq!(
            (a.translation(), a.rotation()),
            (b.translation(), b.rotation())
        );
    }
    assert!(matches!(
        m.pose(&robot, "no_such_link"),
        Err(apprentice_sequencer::SequencerError::UnknownFrame { .. })
    ));
    // A state replaces the measured configuration; a bad one leaves it as it was.
    let (_, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    seq.on_robot_state(&state(&robot, &q2)).unwrap();
    let mut bad = state(&robot, &q1);
    bad.joint_position[3] = f32::NAN;
    assert!(seq.on_robot_state(&bad).is_err());
    let here = seq.measured_q().unwrap();
    assert!(here.iter().zip(&q2).all(|(a, b)| (a - b).abs() < 1e-6));
}

/// Issue 19: the preview names the plan's content, so that an operator approving from the
/// sequencer's prompt (TASK_STEP PREVIEW, its log line) names the digest the executor checks.
#[test]
fn the_preview_carries_the_plan_digest_and_the_approval_names_it() {
    let cfg = SequencerConfig {
        auto_approve: false,
        ..config(OperatorMode::Manual)
    };
    let (robot, mut seq) = sequencer(two_steps, cfg);
    let [q0, q1, _] = configs(&robot);
    let id = start(&mut seq, 0);
    let p = plan(&robot, &id, &q0, &q1);
    let digest = apprentice_service::plan_digest(&p).unwrap();
    assert_eq!(digest.len(), 64);
    seq.on_plan(&p);
    let out = seq.tick(S);
    let preview = out
        .iter()
        .find_map(|o| match o {
            Output::Step(s) if s.phase == task_step_t::PHASE_PREVIEW => Some(s),
            _ => None,
        })
        .unwrap();
    assert_eq!(preview.plan_id, p.plan_id);
    assert_eq!(preview.plan_digest, digest);
    assert_eq!(
        preview.detail,
        format!(
            "preview plan {0} (digest {digest}): approve with `apprentice approve {0} --digest {digest}`",
            p.plan_id
        )
    );
    // no approval without the scripted operator
    assert!(!out.iter().any(|o| matches!(o, Output::Approval(_))));
    // the executing step names the same content
    seq.on_exec_status(&exec(exec_status_t::STATE_EXECUTING, &p.plan_id));
    let out = seq.tick(S + 10_000);
    let step = out
        .iter()
        .find_map(|o| match o {
            Output::Step(s) => Some(s),
            _ => None,
        })
        .unwrap();
    assert_eq!(
        (step.phase, step.plan_digest.as_str()),
        (task_step_t::PHASE_EXECUTING, digest.as_str())
    );
    // the scripted operator's approval names it too
    let (robot, mut seq) = sequencer(two_steps, config(OperatorMode::Manual));
    let id = start(&mut seq, 0);
    let p = plan(&robot, &id, &q0, &q1);
    seq.on_plan(&p);
    let out = seq.tick(S);
    let a = out
        .iter()
        .find_map(|o| match o {
            Output::Approval(a) => Some(a),
            _ => None,
        })
        .unwrap();
    assert_eq!(a.plan_digest, apprentice_service::plan_digest(&p).unwrap());
}

/// A scene of the camera, a table at 0.8 m and `objects` (TOML `[[objects]]` tables).
fn scene_with(objects: &str) -> apprentice_scene::Scene {
    let head = "tag_size = 0.05\ntable_z = 0.8\n[camera]\nwidth = 640\nheight = 480\n\
                fx = 500.0\nfy = 500.0\ncx = 320.0\ncy = 240.0\n";
    apprentice_scene::Scene::from_toml_str(
        &format!("{head}{objects}"),
        std::path::Path::new("t.toml"),
    )
    .unwrap()
}

/// Objects for [`pick_task`]: the cylinder (its file pose away from where it is perceived) and
/// a container (not perceived: at its file pose).
const PICK_OBJECTS: &str = r#"
[[objects]]
name = "cylinder"
type = "cylinder"
size = [0.06, 0.06, 0.12]
pose = { translation = [0.6, -0.15, 0.86] }
[[objects]]
name = "container"
size = [0.16, 0.16, 0.12]
visual_offset = [0.0, 0.0, 0.06]
pose = { translation = [0.6, 0.25, 0.8] }
container = { inner_radius = 0.07, floor_z = 0.01, rim_z = 0.12 }
"#;

/// Grasp `object` (the right hand to configs[1] in the object's frame, closing), then move it
/// (to configs[2], world, closed).
fn grasp_then_move(robot: &Robot, object: &str) -> TaskModel {
    let map = kin::effector_map(robot);
    let [_, q1, q2] = configs(robot);
    let frame = FrameRef::Object {
        name: object.into(),
    };
    let mut m = model(vec![
        step_to(robot, &map, &q1, Gripper::Closed, frame, None),
        step_to(robot, &map, &q2, Gripper::Closed, FrameRef::World, None),
    ]);
    m.objects = BTreeMap::from([(object.to_string(), object.to_string())]);
    m
}

/// Grasp the cylinder, then lift it.
fn pick_task(robot: &Robot) -> TaskModel {
    grasp_then_move(robot, "cylinder")
}

#[test]
fn a_pick_steps_request_carries_the_scene_and_allows_the_grasp_then_the_held_object_moves_with_the_hand(
) {
    use apprentice_sequencer::collision::hand_links;
    use apprentice_sequencer::CollisionConfig;
    let scene = scene_with(PICK_OBJECTS);
    let perceived = BTreeMap::from([("cylinder".to_string(), Pose::IDENTITY)]);
    // Without collision avoidance (the ablation) the request has none.
    let (_, mut off) = sequencer_with(pick_task, config(OperatorMode::Manual), perceived.clone());
    let plain = request(&off.tick(0)).1;
    assert!(plain.collision.is_none());
    // ... and holds the idle left arm's group, as before the term.
    assert_eq!(plain.fixed_groups, ["left_arm"]);
    assert!(plain.fixed_joints.is_empty());

    let cfg = SequencerConfig {
        collision: Some(CollisionConfig::new(scene)),
        ..config(OperatorMode::Manual)
    };
    let (robot, mut seq) = sequencer_with(pick_task, cfg, perceived);
    let [_, q1, q2] = configs(&robot);
    let out = seq.tick(0);
    let (id, req) = request(&out);
    // With the term the idle left arm is free to move out of the way (the torso turns it),
    // its fingers held.
    assert!(req.fixed_groups.is_empty(), "{:?}", req.fixed_groups);
    assert_eq!(
        req.fixed_joints,
        [
            "left_gripper_left_finger_joint",
            "left_gripper_right_finger_joint"
        ]
    );
    let c = req.collision.expect("collision request");
    assert_eq!(c.margin_m, 0.005);
    let names: Vec<&str> = c.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "table",
            "cylinder",
            "container/floor",
            "container/wall+x",
            "container/wall-x",
            "container/wall+y",
            "container/wall-y",
        ]
    );
    assert!(c.objects.iter().all(|o| o.attached_to.is_none()));
    // The cylinder where it is perceived (its centre half its height above the frame), the
    // container at its file pose.
    let at = |name: &str| {
        c.objects
            .iter()
            .find(|o| o.name == name)
            .unwrap()
            .pose
            .translation()
    };
    assert!((at("cylinder") - nalgebra::Vector3::new(0.0, 0.0, 0.0)).norm() < 1e-9);
    assert!((at("container/floor") - nalgebra::Vector3::new(0.6, 0.25, 0.805)).norm() < 1e-9);
    // The grasp: every link of the right hand may touch the cylinder (this step only, at its
    // last two knots of 8 and the motion into them), nothing may touch the container or the
    // table.
    assert_eq!(req.num_knots, 8);
    let hand = hand_links(&robot, TCP);
    assert!(hand.len() >= 3, "{hand:?}");
    assert!(hand.iter().all(|l| l.starts_with("right_")), "{hand:?}");
    for l in &hand {
        assert!(
            c.allowed
                .iter()
                .any(|a| a.a == *l && a.b == "cylinder" && a.knots == [6, 7]),
            "{l}: {:?}",
            c.allowed
        );
    }
    assert!(!c
        .allowed
        .iter()
        .any(|a| a.matches("right_gripper_palm", "container/wall+x")
            || a.matches("right_gripper_palm", "table")
            || a.matches("left_gripper_palm", "cylinder")));

    // The hand closes at q1: the next step's cylinder is attached to the hand's link where it
    // was relative to it, and may rest on the table.
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_robot_state(&state(&robot, &q1)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    seq.tick(S);
    // The container is seen 10 cm further on (as a door is seen open after a step swung it):
    // the next request's solids stand where it is now.
    let moved = Pose::from_parts(
        nalgebra::Vector3::new(0.7, 0.25, 0.8),
        nalgebra::UnitQuaternion::identity(),
    );
    seq.on_object_poses(BTreeMap::from([("container".to_string(), moved)]));
    let (_, req) = request(&seq.tick(S + 800_000));
    assert_eq!(req.step, 1);
    let c = req.collision.expect("collision request");
    let floor = c
        .objects
        .iter()
        .find(|o| o.name == "container/floor")
        .unwrap();
    assert!(
        (floor.pose.translation() - nalgebra::Vector3::new(0.7, 0.25, 0.805)).norm() < 1e-9,
        "{:?}",
        floor.pose
    );
    let cyl: Vec<_> = c.objects.iter().filter(|o| o.name == "cylinder").collect();
    assert_eq!(cyl.len(), 1);
    assert_eq!(cyl[0].attached_to.as_deref(), Some(hand[0].as_str()));
    let link = kin::frame_pose(&robot, &hand[0], &q1).unwrap();
    let expect = link.iso().inverse();
    assert!(
        (cyl[0].pose.iso().translation.vector - expect.translation.vector).norm() < 1e-6,
        "{:?} vs {expect:?}",
        cyl[0].pose
    );
    assert!(c.allowed.iter().any(|a| a.matches("cylinder", "table")));
    // The fingers holding it may touch it; the other hand keeps the margin.
    assert!(c
        .allowed
        .iter()
        .any(|a| a.matches("right_gripper_left_finger", "cylinder")));
    for l in hand_links(&robot, "left_gripper_tcp") {
        assert!(
            !c.allowed.iter().any(|a| a.matches(&l, "cylinder")),
            "{l}: {:?}",
            c.allowed
        );
    }
    assert!(!c
        .allowed
        .iter()
        .any(|a| a.matches("cylinder", "container/floor")));
    let _ = q2;
}

const DOOR_OBJECTS: &str = r#"
[[objects]]
name = "door"
type = "door"
size = [0.02, 0.45, 0.60]
visual_offset = [-0.01, -0.225, 0.0]
pose = { translation = [0.85, 0.05, 1.0], rpy_deg = [0.0, 0.0, 180.0] }
hinge = { point = [0.0, 0.0, 0.0], axis = [0.0, 0.0, 1.0], max_angle_deg = 110.0 }
grasps = [{ name = "handle", point = [0.04, -0.35, 0.0], half_lengths = [0.0, 0.0, 0.03], radius = 0.03 }]
"#;

/// Grasp the door's handle with the right hand, then pull.
fn door_task(robot: &Robot) -> TaskModel {
    grasp_then_move(robot, "door")
}

#[test]
fn a_door_step_allows_the_handle_not_the_panel_and_the_held_door_stays_where_it_was_seen() {
    use apprentice_sequencer::collision::hand_links;
    use apprentice_sequencer::CollisionConfig;
    let scene = scene_with(DOOR_OBJECTS);
    // Perceived at the identity, as the pick test's cylinder: the steps' goals are in its frame.
    let perceived = BTreeMap::from([("door".to_string(), Pose::IDENTITY)]);
    let cfg = SequencerConfig {
        collision: Some(CollisionConfig::new(scene)),
        ..config(OperatorMode::Manual)
    };
    let (robot, mut seq) = sequencer_with(door_task, cfg, perceived);
    let [_, q1, _] = configs(&robot);
    let hand = hand_links(&robot, TCP);
    let (id, req) = request(&seq.tick(0));
    let c = req.collision.expect("collision request");
    let names: Vec<&str> = c.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["table", "door/panel", "door/handle"]);
    let allowed = |c: &apprentice_contract::CollisionRequest, a: &str, b: &str| {
        c.allowed.iter().any(|e| e.matches(a, b))
    };
    for l in &hand {
        assert!(allowed(&c, l, "door/handle"), "{l}: {:?}", c.allowed);
        assert!(!allowed(&c, l, "door/panel"), "{l}: {:?}", c.allowed);
    }
    assert!(!allowed(&c, "left_gripper_palm", "door/handle"));

    // The hand closes on the handle; the door is then seen swung open by 45 degrees. The next
    // step's door is not attached to the hand (it turns about its hinge, not with the palm): it
    // stands where it was seen last, its handle allowed to the right hand only.
    let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
    seq.on_robot_state(&state(&robot, &q1)).unwrap();
    seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
    seq.tick(S);
    let open = Pose::from_parts(
        nalgebra::Vector3::zeros(),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_4),
    );
    seq.on_object_poses(BTreeMap::from([("door".to_string(), open)]));
    let (_, req) = request(&seq.tick(S + 800_000));
    assert_eq!(req.step, 1);
    let c = req.collision.expect("collision request");
    let panel = c.objects.iter().find(|o| o.name == "door/panel").unwrap();
    assert_eq!(panel.attached_to, None);
    // The panel's centre, 0.225 m from the hinge along door -y, turned with the door.
    let expect = open.iso() * nalgebra::Point3::new(-0.01, -0.225, 0.0);
    assert!(
        (panel.pose.translation() - expect.coords).norm() < 1e-9,
        "{:?} vs {expect:?}",
        panel.pose
    );
    for l in &hand {
        assert!(allowed(&c, l, "door/handle"), "{l}: {:?}", c.allowed);
        assert!(!allowed(&c, l, "door/panel"), "{l}: {:?}", c.allowed);
    }
    for l in hand_links(&robot, "left_gripper_tcp") {
        assert!(!allowed(&c, &l, "door/handle"), "{l}: {:?}", c.allowed);
        assert!(!allowed(&c, &l, "door/panel"), "{l}: {:?}", c.allowed);
    }
}

/// Grasp the door's handle with the right hand, then hold it where it is (a step that asks
/// nothing of that hand: door-button's left hand while the right one pushes).
fn door_hold_task(robot: &Robot) -> TaskModel {
    let mut m = door_task(robot);
    let e = &mut m.steps[1].effectors[0];
    e.hold = true;
    e.constraints.clear();
    m
}

/// With the scene (and no collision term) a hand that closes on a door's handle keeps its tool
/// point on its circle about the door's hinge in every step plan that moves it while it holds
/// the door, and in a step that asks nothing of it its palm (the hand link's origin) too; each
/// circle through where that point is at the step's start (here where the hand closed:
/// `hinge::through`'s unit test has a moved point). The steps before the grasp ask nothing of
/// it, and neither does a run without the scene.
#[test]
fn a_hand_holding_a_door_keeps_to_its_circle_about_the_hinge() {
    use apprentice_sequencer::collision::hand_links;
    // The door perceived at the identity (the steps' goals are in its frame, as in the test
    // above), not at the file's pose (0.85, 0.05, 1.0) turned by 180 degrees: the hinge axis is
    // the perceived frame's z axis through its origin.
    let seen = Pose::IDENTITY;
    let run = |task: fn(&Robot) -> TaskModel, scene: Option<apprentice_scene::Scene>| {
        let cfg = SequencerConfig {
            scene,
            ..config(OperatorMode::Manual)
        };
        let perceived = BTreeMap::from([("door".to_string(), seen)]);
        let (robot, mut seq) = sequencer_with(task, cfg, perceived);
        let [_, q1, _] = configs(&robot);
        let (id, first) = request(&seq.tick(0));
        let plan_id = execute(&robot, &mut seq, &id, &q1, 10_000);
        seq.on_robot_state(&state(&robot, &q1)).unwrap();
        seq.on_exec_status(&exec(exec_status_t::STATE_DONE, &plan_id));
        seq.tick(S);
        let (_, second) = request(&seq.tick(S + 800_000));
        (first, second)
    };
    let robot = Robot::load("dual_arm").unwrap();
    let [_, q1, _] = configs(&robot);
    // The f32 robot state's q1: where the hand closed and where step 1 starts.
    let q1: Vec<f64> = q1.iter().map(|v| f64::from(*v as f32)).collect();
    let palm = hand_links(&robot, TCP).remove(0);
    assert_ne!(palm, TCP);
    type Task = fn(&Robot) -> TaskModel;
    let cases: [(Task, Vec<&str>); 2] = [
        (door_task, vec![TCP]),
        (door_hold_task, vec![TCP, palm.as_str()]),
    ];
    for (task, want) in cases {
        let (first, second) = run(task, Some(scene_with(DOOR_OBJECTS)));
        assert_eq!(first.step, 0);
        assert!(first.circles.is_empty(), "{:?}", first.circles);
        assert_eq!(second.step, 1);
        assert!(second.collision.is_none());
        let frames: Vec<&str> = second.circles.iter().map(|c| c.ee_frame.as_str()).collect();
        assert_eq!(frames, want);
        for c in &second.circles {
            assert_eq!(c.target_frame, "hinge:door");
            assert!((nalgebra::Vector3::from(c.axis_point) - seen.translation()).norm() < 1e-12);
            assert!((nalgebra::Vector3::from(c.axis) - nalgebra::Vector3::z()).norm() < 1e-12);
            assert_eq!(
                c.tolerance_m,
                apprentice_sequencer::HINGE_CIRCLE_TOLERANCE_M
            );
            assert!(c.knots.is_empty());
            // Through the point as measured at the step's start: its distance from the axis
            // and its height above the hinge point.
            let d = kin::frame_pose(&robot, &c.ee_frame, &q1)
                .unwrap()
                .translation()
                - seen.translation();
            assert!(
                (c.radius_m - d.x.hypot(d.y)).abs() < 1e-9,
                "{} {d:?}",
                c.radius_m
            );
            assert!((c.height_m - d.z).abs() < 1e-9, "{} {d:?}", c.height_m);
            assert!(c.radius_m > 0.1);
        }
    }
    // Without the scene: no circle.
    let (_, second) = run(door_task, None);
    assert!(second.circles.is_empty());
}
