//! The whole loop in one thread, in lock step with the simulation clock: the simulator, planner
//! and executor libraries exchange exactly the messages their services would publish (robot
//! state, plans, approvals, joint and gripper commands, executor status), so a trial is
//! deterministic and runs as fast as the CPU allows. Object poses are the simulator's ground
//! truth (the bus stack uses perception instead).

use crate::{Output, Sequencer};
use apprentice_contract::PlanRequest;
use apprentice_contract::Pose;
use apprentice_executor::Executor;
use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{plan_t, sim_check_t, task_step_t};
use apprentice_lcmtypes::channels;
use apprentice_planner::NoClock;
use apprentice_robot::Robot;
use apprentice_sim::Sim;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// The result of one trial.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// Every physical check of the simulator ok (and there is at least one).
    pub success: bool,
    pub checks: Vec<sim_check_t>,
    pub counts: crate::Counts,
    pub finished: bool,
    pub aborted: bool,
    /// Steps reached (index of the step the sequencer ended on).
    pub steps_done: usize,
    pub sim_s: f64,
    pub detail: String,
    /// Every TASK_STEP message, for replays and tests.
    pub steps: Vec<task_step_t>,
}

/// The simulator's ground-truth object poses.
pub fn ground_truth(sim: &Sim) -> BTreeMap<String, Pose> {
    sim.scene_state()
        .objects
        .iter()
        .filter(|o| o.position.len() == 3 && o.orientation.len() == 4)
        .map(|o| {
            let q = &o.orientation;
            (
                o.name.clone(),
                Pose::from_parts(
                    Vector3::new(o.position[0], o.position[1], o.position[2]),
                    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
                ),
            )
        })
        .collect()
}

/// A plan message as apprentice-planner would publish it (deterministic: no wall-clock budget).
pub fn plan_msg(robot: &Robot, request_id: &str, json: &str, utime: i64) -> Result<plan_t, String> {
    let req: PlanRequest = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let p = apprentice_planner::plan(robot, &req, &NoClock).map_err(|e| e.to_string())?;
    let report_json = serde_json::json!({"status": p.status, "report": p.report}).to_string();
    Ok(plan_t {
        utime,
        request_id: request_id.to_string(),
        status: p.status.code(),
        plan_id: format!("{}-{}", robot.name, request_id),
        robot: robot.name.clone(),
        num_joints: p.joint_names.len() as i32,
        joint_names: p.joint_names.clone(),
        num_knots: p.q.len() as i32,
        q: p.q.clone(),
        t: p.t.clone(),
        max_position_m: p.report.max_position_m,
        max_rotation_rad: p.report.max_rotation_rad,
        solve_time_us: 0,
        report_json,
    })
}

/// Run one task until the sequencer finishes or aborts (or `max_sim_s` of simulated time),
/// stepping the simulator by `dt_us`.
pub fn run_trial(
    sim: &mut Sim,
    executor: &mut Executor,
    seq: &mut Sequencer,
    dt_us: i64,
    max_sim_s: f64,
) -> TrialResult {
    run_trial_tapped(sim, executor, seq, dt_us, max_sim_s, &mut |_, _, _| {})
}

/// Robot states are handed to the tap at this fraction of the simulation steps (10 Hz at the
/// usual 100 Hz step): enough to follow the motion in a log without swamping it.
pub const TAP_STATE_EVERY: u64 = 10;

/// [`run_trial`], handing `tap(channel, encoded message, sim utime)` every message the services
/// would have published on the bus (plan requests, plans, approvals, gripper commands, task steps
/// and status, executor status changes, robot state at 10 Hz, and the final scene state), so that
/// a lockstep run can be logged and replayed like a bus session.
pub fn run_trial_tapped(
    sim: &mut Sim,
    executor: &mut Executor,
    seq: &mut Sequencer,
    dt_us: i64,
    max_sim_s: f64,
    tap: &mut dyn FnMut(&str, &[u8], i64),
) -> TrialResult {
    fn send<T: Message>(
        tap: &mut dyn FnMut(&str, &[u8], i64),
        ch: apprentice_lcm::Channel<T>,
        m: &T,
        t: i64,
    ) {
        if let Ok(b) = m.encode() {
            tap(ch.name(), &b, t);
        }
    }
    let mut step_no: u64 = 0;
    let mut last_exec: Option<(i8, String)> = None;
    let robot = executor.robot().clone();
    let t0 = sim.utime();
    let mut steps = Vec::new();
    let mut pending_plans: Vec<plan_t> = Vec::new();
    seq.on_object_poses(ground_truth(sim));
    loop {
        let now = sim.utime();
        if seq.done() || (now - t0) as f64 * 1e-6 > max_sim_s {
            break;
        }
        let rs = sim.robot_state();
        if step_no.is_multiple_of(TAP_STATE_EVERY) {
            send(tap, channels::ROBOT_STATE, &rs, now);
        }
        step_no += 1;
        if let Err(e) = executor.on_robot_state(&rs) {
            log::warn!("executor: {e}");
        }
        if let Err(e) = seq.on_robot_state(&rs) {
            log::warn!("sequencer: {e}");
        }
        for p in pending_plans.drain(..) {
            send(tap, channels::PLAN, &p, now);
            if let Err(e) = executor.on_plan(p.clone()) {
                log::warn!("executor: {e}");
            }
            seq.on_plan(&p);
        }
        for o in seq.tick(now) {
            match o {
                Output::PlanRequest(r) => {
                    send(tap, channels::PLAN_REQUEST, &r, now);
                    match plan_msg(&robot, &r.header.request_id, &r.request_json, now) {
                        Ok(p) => pending_plans.push(p),
                        Err(message) => {
                            seq.on_error_reply(&apprentice_lcmtypes::apprentice::error_reply_t {
                                utime: now,
                                request_id: r.header.request_id.clone(),
                                service: "apprentice-planner".into(),
                                code:
                                    apprentice_lcmtypes::apprentice::error_reply_t::CODE_MALFORMED,
                                message,
                            })
                        }
                    }
                }
                Output::Approval(a) => {
                    send(tap, channels::PLAN_APPROVAL, &a, now);
                    if let Err(e) = executor.on_approval(&a.plan_id, &a.plan_digest, a.approve, now)
                    {
                        log::warn!("executor refused {}: {e}", a.plan_id);
                        // as the executor service answers a refusal
                        let st = executor.last_status(now);
                        send(tap, channels::EXEC_STATUS, &st, now);
                        seq.on_exec_status(&st);
                    }
                }
                Output::Control(c) => {
                    send(tap, channels::EXEC_CONTROL, &c, now);
                    if let Err(e) = executor.on_control(c.command, now) {
                        log::warn!("executor control {}: {e}", c.command);
                    }
                }
                Output::Gripper(g) => {
                    send(tap, channels::GRIPPER_COMMAND, &g, now);
                    if let Err(e) = sim.command_gripper(&g) {
                        log::warn!("sim: gripper {}: {e}", g.effector);
                    }
                }
                Output::Step(s) => {
                    send(tap, channels::TASK_STEP, &s, now);
                    log::debug!(
                        "{} step {}/{} phase {} {} (keyframe error {:.4} m / {:.4} rad; nudge {} {:.4?})",
                        s.task,
                        s.step,
                        s.num_steps,
                        s.phase,
                        s.detail,
                        s.keyframe_error_m,
                        s.keyframe_error_rad,
                        s.nudge_effector,
                        s.nudge
                    );
                    steps.push(s);
                }
                Output::Status(st) => send(tap, channels::TASK_STATUS, &st, now),
            }
        }
        let (cmd, st) = executor.tick(now);
        if let Some(cmd) = cmd {
            if let Err(e) = sim.command_joints(&cmd) {
                log::warn!("sim: command: {e}");
            }
        }
        let key = (st.state, st.plan_id.clone());
        if last_exec.as_ref() != Some(&key) {
            send(tap, channels::EXEC_STATUS, &st, now);
            last_exec = Some(key);
        }
        seq.on_exec_status(&st);
        if let Err(e) = sim.step(dt_us) {
            log::warn!("sim: {e}");
            break;
        }
    }
    send(
        tap,
        channels::SIM_SCENE_STATE,
        &sim.scene_state(),
        sim.utime(),
    );
    let checks = sim.checks();
    TrialResult {
        success: !checks.is_empty() && checks.iter().all(|c| c.ok),
        checks,
        counts: seq.counts(),
        finished: seq.finished(),
        aborted: seq.aborted(),
        steps_done: seq.step(),
        sim_s: (sim.utime() - t0) as f64 * 1e-6,
        detail: seq.detail().to_string(),
        steps,
    }
}

/// The KB and the task models as `apprentice demo` builds them: 7 generated reaching demos per
/// entry (six entries), each entry learned, then each task learned from one generated demo.
pub fn learn_paper_tasks(
    tasks: &[apprentice_kb::generator::PaperTask],
    seed: u64,
    cfg: &apprentice_contract::LearnConfig,
) -> Result<Vec<apprentice_contract::TaskModel>, apprentice_kb::KbError> {
    use apprentice_kb::generator::{
        entry_specs, generate_entry_demos, generate_task_demo, NoiseModel,
    };
    let noise = NoiseModel::default();
    let mut rng = apprentice_kb::seeded_rng(seed);
    let mut kb = Vec::new();
    for spec in entry_specs() {
        let demos = generate_entry_demos(&spec, 7, &noise, &mut rng, 0);
        kb.push(apprentice_kb::learn_entry(&demos, cfg, &mut rng)?);
    }
    tasks
        .iter()
        .map(|&t| {
            // One stream per task: a task's model is the same whether it is learned alone
            // (`--task 2`) or with the others (`--task all`), so any trial can be rerun alone.
            let index = apprentice_kb::generator::PaperTask::ALL
                .iter()
                .position(|&x| x == t)
                .unwrap_or(0) as u64;
            let mut rng = apprentice_kb::seeded_rng(1000 + seed + 7919 * index);
            let demo = generate_task_demo(t, 0, &noise, &mut rng, 0)?;
            apprentice_kb::learn_task(&demo, &kb, cfg, &apprentice_kb::TaskConfig::default())
        })
        .collect()
}
