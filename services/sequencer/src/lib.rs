//! The task sequencer: steps a learned C-LEARN task model on a robot.
//!
//! [`Sequencer`] is deterministic logic driven by messages and a clock (`now`, microseconds):
//! object poses, robot states, plans, error replies, executor statuses and operator commands are
//! recorded with the `on_*` methods; [`Sequencer::tick`] advances the state machine and returns
//! what to publish ([`Output`]). [`service::run`] is the bus loop of the binary;
//! [`lockstep`] wires it in-process to the simulator, planner and executor libraries for the
//! experiments and tests.
//!
//! Per step: build the step's planner request from the task model (object poses taken once, when
//! the task starts; the start is the measured configuration; a move-in-line starts at the
//! measured tool pose) -> PLAN_REQUEST -> wait for the PLAN echoing the request id -> TASK_STEP
//! PREVIEW naming the plan (and, with auto-approval, PLAN_APPROVAL) -> wait for the executor to
//! finish that plan (DONE, or FAILED when the arm settles off the last knot) -> keyframe check:
//! FK of the measured configuration against FK of the plan's last knot, per effector of the step
//! -> on success the step's gripper commands on GRIPPER_COMMAND, settle, next step. The check
//! comes before the gripper so that a hand closes only where it should.
//!
//! A missed keyframe, an unsolved plan or a refused execution is a failed step. What happens then
//! is [`OperatorMode`]: wait for an operator's SEQUENCER_COMMAND (retry, skip, abort, nudge),
//! the scripted operator of shared autonomy (nudge the missed effector by the observed error, up
//! to `max_nudges`; replan up to `max_retries`), or autonomous (continue as if reached; replan
//! an unsolved step up to `max_retries`, then abort).
//!
//! A nudge moves the commanded tool pose of one effector by a displacement (base frame): a short
//! plan from the measured state to the last plan's commanded end pose + displacement (other
//! arms held), previewed, approved and executed like any other; then the step is checked again.

pub mod kin;
pub mod lockstep;
pub mod service;

use apprentice_contract::{Balance, KnotConstraint, PlanRequest, SolverOptions};
use apprentice_contract::{
    Constraint, EffectorMap, EffectorRequest, FrameRef, GoalFrame, Gripper, MoveInLine, Pose,
    PoseTarget, SegmentRequest, TaskModel,
};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, gripper_command_t, plan_approval_t,
    plan_request_t, plan_t, request_header_t, sequencer_command_t, task_status_t, task_step_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use std::collections::BTreeMap;

pub const SERVICE: &str = "apprentice-sequencer";

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SequencerError {
    #[error("robot state: {reason}")]
    BadRobotState { reason: String },
    #[error("unknown frame '{frame}'")]
    UnknownFrame { frame: String },
    #[error("kinematics: {message}")]
    Kinematics { message: String },
    #[error("task model: {message}")]
    Task { message: String },
    #[error("task model is for robot roles {roles:?}, robot '{robot}' maps {mapped:?}")]
    UnmappedRoles {
        robot: String,
        roles: Vec<String>,
        mapped: Vec<String>,
    },
    #[error("request JSON: {message}")]
    Json { message: String },
}

/// What to do when a step fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorMode {
    /// Wait for SEQUENCER_COMMAND (retry, skip, abort, nudge).
    Manual,
    /// Shared autonomy's scripted operator: nudge by the observed error, retry unsolved plans.
    Scripted,
    /// No operator: a missed keyframe is ignored, an unsolved step is replanned then aborted.
    Autonomous,
}

/// Tolerances and timing. Defaults in brackets.
#[derive(Debug, Clone)]
pub struct SequencerConfig {
    /// Keyframe reached when every effector is within this distance [0.01 m] and angle
    /// [0.1 rad] of the plan's end pose.
    pub keyframe_tolerance_m: f64,
    pub keyframe_tolerance_rad: f64,
    /// Publish PLAN_APPROVAL for each plan (scripted approval) [false].
    pub auto_approve: bool,
    pub operator: OperatorMode,
    /// Nudges per step before the scripted operator accepts the miss [3].
    pub max_nudges: u32,
    /// The scripted operator watches every move-in-line while it runs: when a hand is further
    /// from its line than this fraction of the line's lateral tolerance [0.5], it pauses the
    /// executor, nudges the hand back onto the line and replans the rest of the step, up to
    /// `max_corrections` [4] times per step. 0 turns the watch off.
    pub line_watch_fraction: f64,
    pub max_corrections: u32,
    /// Replans of a step whose plan failed [2].
    pub max_retries: u32,
    /// Give up waiting for a plan (then the step failed) [30 s].
    pub plan_timeout_s: f64,
    /// Give up waiting for the pose of an object a step needs [30 s].
    pub object_timeout_s: f64,
    /// Give up waiting for the executor to start or finish a plan [60 s].
    pub exec_timeout_s: f64,
    /// Wait after gripper commands [0.8 s].
    pub gripper_settle_s: f64,
    /// Knots per segment [8], tool speed for the segment duration [0.15 m/s], shortest segment [1.5 s].
    pub num_knots: usize,
    /// Knots per segment for robots that balance (support contacts) [16]: the executor
    /// interpolates joints between knots, and only at knots are the feet exactly fixed.
    pub balance_knots: usize,
    pub tool_speed_mps: f64,
    pub min_duration_s: f64,
    /// Planner time budget per request [5 s].
    pub plan_budget_s: f64,
    /// Seed of the planner's multi-start (plus the attempt number).
    pub plan_seed: u64,
    /// Start without waiting for a START command [true].
    pub autostart: bool,
    /// Sender name in request headers.
    pub sender: String,
    /// Planner cost weights of every request [the planner's defaults].
    pub weights: apprentice_contract::Weights,
}

impl Default for SequencerConfig {
    fn default() -> Self {
        SequencerConfig {
            keyframe_tolerance_m: 0.01,
            keyframe_tolerance_rad: 0.1,
            auto_approve: false,
            operator: OperatorMode::Manual,
            max_nudges: 3,
            line_watch_fraction: 0.5,
            max_corrections: 4,
            max_retries: 2,
            plan_timeout_s: 30.0,
            object_timeout_s: 30.0,
            exec_timeout_s: 60.0,
            gripper_settle_s: 0.8,
            num_knots: 8,
            balance_knots: 16,
            tool_speed_mps: 0.15,
            min_duration_s: 1.5,
            plan_budget_s: 5.0,
            plan_seed: 0,
            autostart: true,
            sender: SERVICE.to_string(),
            weights: apprentice_contract::Weights::default(),
        }
    }
}

/// A message to publish.
#[derive(Debug, Clone)]
pub enum Output {
    PlanRequest(plan_request_t),
    Approval(plan_approval_t),
    /// EXEC_CONTROL (the scripted operator pausing a motion to correct it).
    Control(exec_control_t),
    Gripper(gripper_command_t),
    Step(task_step_t),
    Status(task_status_t),
}

/// What a plan is for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Purpose {
    Step,
    /// A nudge after a missed keyframe (then the keyframe is checked again).
    Nudge,
    /// A nudge while the step's motion is paused (then the rest of the step is replanned).
    Correction,
}

#[derive(Debug, Clone)]
enum Phase {
    WaitStart,
    WaitInputs,
    /// The step's goals name an object not perceived yet (hidden until an earlier step, e.g. a
    /// button behind a door): waiting for its pose since `since`.
    WaitObjects {
        since: i64,
    },
    Planning {
        request_id: String,
        since: i64,
        purpose: Purpose,
    },
    Executing {
        plan_id: String,
        since: i64,
        purpose: Purpose,
        started: bool,
    },
    Gripper {
        until: i64,
    },
    WaitOperator,
    Finished,
    Aborted,
}

/// Counters of one task run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counts {
    pub nudges: u32,
    /// Of the nudges: corrections in the middle of a motion (pause, nudge, replan the rest).
    pub corrections: u32,
    pub retries: u32,
    pub skips: u32,
    /// Plans requested / solved (steps and nudges).
    pub plans: u32,
    pub solved: u32,
    /// Steps that were unsolved after every retry.
    pub unplanned_steps: u32,
    /// Keyframes missed (before any nudge).
    pub missed_keyframes: u32,
}

impl Counts {
    pub fn interventions(&self) -> u32 {
        self.nudges + self.retries + self.skips
    }
}

/// The sequencer's state machine for one task run.
pub struct Sequencer {
    robot: Robot,
    model: TaskModel,
    map: EffectorMap,
    cfg: SequencerConfig,
    phase: Phase,
    poses: Option<BTreeMap<String, Pose>>,
    q: Option<Vec<f64>>,
    segments: Vec<SegmentRequest>,
    step: usize,
    attempts: u32,
    nudges_here: u32,
    corrections_here: u32,
    retries_here: u32,
    /// The executor reported the current plan PAUSED (and not resumed since).
    exec_paused: bool,
    /// The step plan paused for a correction (resumed when the correction cannot be planned).
    paused_plan: Option<String>,
    counts: Counts,
    next_id: u64,
    plan: Option<plan_t>,
    /// Planned end pose (FK of the last knot) of the current step per effector frame.
    targets: BTreeMap<String, Pose>,
    /// Per role holding an object: measured − planned tool position when its gripper closed, so
    /// later steps move the object, not the hand, as shown (`plan_requests_holding`).
    grasps: BTreeMap<String, [f64; 3]>,
    plan_error: Option<String>,
    exec: Option<exec_status_t>,
    commands: Vec<sequencer_command_t>,
    last_error: (f64, f64, String),
    detail: String,
    last_status_us: i64,
    answer_id: String,
}

fn header(now: i64, id: &str, sender: &str, timeout_s: f64) -> request_header_t {
    request_header_t {
        utime: now,
        request_id: id.to_string(),
        sender: sender.to_string(),
        timeout_us: (timeout_s * 1e6) as i64,
    }
}

impl Sequencer {
    pub fn new(
        robot: Robot,
        model: TaskModel,
        map: EffectorMap,
        cfg: SequencerConfig,
    ) -> Result<Sequencer, SequencerError> {
        let roles: Vec<String> = model
            .steps
            .iter()
            .flat_map(|s| s.effectors.iter().map(|e| e.role.clone()))
            .collect();
        let missing: Vec<String> = roles
            .iter()
            .filter(|r| !map.effectors.contains_key(*r))
            .cloned()
            .collect();
        if !missing.is_empty() {
            return Err(SequencerError::UnmappedRoles {
                robot: robot.name.clone(),
                roles: missing,
                mapped: map.effectors.keys().cloned().collect(),
            });
        }
        let phase = if cfg.autostart {
            Phase::WaitInputs
        } else {
            Phase::WaitStart
        };
        Ok(Sequencer {
            robot,
            model,
            map,
            cfg,
            phase,
            poses: None,
            q: None,
            segments: Vec::new(),
            step: 0,
            attempts: 0,
            nudges_here: 0,
            corrections_here: 0,
            retries_here: 0,
            exec_paused: false,
            paused_plan: None,
            counts: Counts::default(),
            next_id: 0,
            plan: None,
            targets: BTreeMap::new(),
            grasps: BTreeMap::new(),
            plan_error: None,
            exec: None,
            commands: Vec::new(),
            last_error: (0.0, 0.0, String::new()),
            detail: String::new(),
            last_status_us: i64::MIN,
            answer_id: String::new(),
        })
    }

    pub fn counts(&self) -> Counts {
        self.counts
    }
    pub fn step(&self) -> usize {
        self.step
    }
    pub fn num_steps(&self) -> usize {
        self.model.steps.len()
    }
    pub fn finished(&self) -> bool {
        matches!(self.phase, Phase::Finished)
    }
    pub fn aborted(&self) -> bool {
        matches!(self.phase, Phase::Aborted)
    }
    pub fn done(&self) -> bool {
        self.finished() || self.aborted()
    }
    /// Still waiting for the start (START command, or the first robot state and object poses).
    pub fn waiting_start_inputs(&self) -> bool {
        matches!(self.phase, Phase::WaitStart | Phase::WaitInputs)
    }
    pub fn waiting_operator(&self) -> bool {
        matches!(self.phase, Phase::WaitOperator)
    }
    pub fn detail(&self) -> &str {
        &self.detail
    }
    /// Objects the first step's goals refer to (perceived before the task starts).
    pub fn required_objects(&self) -> Vec<String> {
        self.step_objects(0)
    }

    /// Objects the goals of step `step` refer to.
    pub fn step_objects(&self, step: usize) -> Vec<String> {
        let mut v: Vec<String> = self
            .model
            .steps
            .get(step)
            .into_iter()
            .flat_map(|s| s.effectors.iter())
            .filter_map(|e| match &e.goal.frame {
                FrameRef::Object { name } => Some(name.clone()),
                _ => None,
            })
            .collect();
        v.sort();
        v.dedup();
        v
    }

    fn objects_known(&self, step: usize) -> bool {
        let known = self.poses.as_ref();
        self.step_objects(step)
            .iter()
            .all(|o| known.is_some_and(|k| k.contains_key(o)))
    }

    /// The task status now.
    pub fn final_status(&self, now: i64) -> task_status_t {
        self.status_msg(now)
    }

    /// The last keyframe check: worst position error (m), angle (rad), effector.
    pub fn last_keyframe_error(&self) -> &(f64, f64, String) {
        &self.last_error
    }

    /// Object poses (base frame). Before the task starts each set replaces the last; once it
    /// runs, an object's pose is the first one seen (the task-start pose, or the first sighting
    /// of an object that was hidden when the task started): objects the robot moves are not
    /// re-read.
    pub fn on_object_poses(&mut self, poses: BTreeMap<String, Pose>) {
        if self.poses.is_none() || matches!(self.phase, Phase::WaitInputs | Phase::WaitStart) {
            self.poses = Some(poses);
        } else if let Some(known) = self.poses.as_mut() {
            for (name, p) in poses {
                known.entry(name).or_insert(p);
            }
        }
    }

    pub fn on_robot_state(&mut self, rs: &robot_state_t) -> Result<(), SequencerError> {
        let base = self.q.clone().unwrap_or_else(|| self.robot.nominal.clone());
        self.q = Some(kin::full_q(&self.robot, rs, &base)?);
        Ok(())
    }

    pub fn on_plan(&mut self, plan: &plan_t) {
        if let Phase::Planning { request_id, .. } = &self.phase {
            if &plan.request_id == request_id {
                self.plan = Some(plan.clone());
            }
        }
    }

    pub fn on_error_reply(&mut self, e: &error_reply_t) {
        let id = match &self.phase {
            Phase::Planning { request_id, .. } => request_id.clone(),
            _ => return,
        };
        if e.request_id == id {
            self.plan_error = Some(format!("{}: {}", e.service, e.message));
        }
    }

    pub fn on_exec_status(&mut self, st: &exec_status_t) {
        if let Phase::Executing { plan_id, .. } = &self.phase {
            if &st.plan_id == plan_id {
                self.exec = Some(st.clone());
            }
        }
    }

    pub fn on_command(&mut self, cmd: &sequencer_command_t) {
        self.commands.push(cmd.clone());
    }

    fn new_id(&mut self) -> String {
        self.next_id += 1;
        format!("{}-{}-{}", self.cfg.sender, self.model.name, self.next_id)
    }

    fn step_msg(&self, now: i64, phase: i8, request_id: &str, plan_id: &str) -> task_step_t {
        task_step_t {
            utime: now,
            task: self.model.name.clone(),
            robot: self.robot.name.clone(),
            step: self.step as i32,
            num_steps: self.model.steps.len() as i32,
            phase,
            request_id: request_id.to_string(),
            plan_id: plan_id.to_string(),
            nudge_effector: String::new(),
            nudge: vec![0.0; 3],
            keyframe_error_m: self.last_error.0,
            keyframe_error_rad: self.last_error.1,
            attempts: self.attempts as i32,
            detail: self.detail.clone(),
        }
    }

    fn status_msg(&self, now: i64) -> task_status_t {
        let state = match self.phase {
            Phase::WaitStart => task_status_t::STATE_IDLE,
            Phase::WaitOperator => task_status_t::STATE_WAITING_OPERATOR,
            Phase::Finished => task_status_t::STATE_FINISHED,
            Phase::Aborted => task_status_t::STATE_ABORTED,
            _ => task_status_t::STATE_RUNNING,
        };
        task_status_t {
            utime: now,
            task: self.model.name.clone(),
            robot: self.robot.name.clone(),
            state,
            step: self.step as i32,
            num_steps: self.model.steps.len() as i32,
            interventions: self.counts.interventions() as i32,
            nudges: self.counts.nudges as i32,
            retries: self.counts.retries as i32,
            skips: self.counts.skips as i32,
            request_id: self.answer_id.clone(),
            detail: self.detail.clone(),
        }
    }

    /// Advance to `now`; the messages to publish, in order.
    pub fn tick(&mut self, now: i64) -> Vec<Output> {
        let mut out = Vec::new();
        let before = std::mem::discriminant(&self.phase);
        self.advance(now, &mut out);
        let changed = before != std::mem::discriminant(&self.phase);
        if changed || now.saturating_sub(self.last_status_us) >= 500_000 {
            self.last_status_us = now;
            out.push(Output::Status(self.status_msg(now)));
            self.answer_id.clear();
        }
        out
    }

    fn fail_step(&mut self, now: i64, why: String, out: &mut Vec<Output>) {
        self.detail = why;
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_FAILED,
            "",
            "",
        )));
        self.phase = Phase::WaitOperator;
    }

    fn advance(&mut self, now: i64, out: &mut Vec<Output>) {
        // Operator commands first (they may arrive in any phase).
        for cmd in std::mem::take(&mut self.commands) {
            self.command(now, &cmd, out);
        }
        match self.phase.clone() {
            Phase::WaitStart | Phase::Finished | Phase::Aborted => {}
            Phase::WaitInputs => {
                if self.q.is_none() || !self.objects_known(0) {
                    return;
                }
                self.grasps.clear();
                self.segments.clear();
                self.step = 0;
                self.request_step(now, out);
            }
            Phase::WaitObjects { since } => {
                if self.objects_known(self.step) {
                    self.request_step(now, out);
                } else if (now - since) as f64 * 1e-6 > self.cfg.object_timeout_s {
                    let missing: Vec<String> = self
                        .step_objects(self.step)
                        .into_iter()
                        .filter(|o| !self.poses.as_ref().is_some_and(|k| k.contains_key(o)))
                        .collect();
                    let why = format!(
                        "step {}: no pose of {missing:?} within {} s",
                        self.step, self.cfg.object_timeout_s
                    );
                    match self.cfg.operator {
                        OperatorMode::Manual => self.fail_step(now, why, out),
                        _ => {
                            log::warn!("{}: {why}", self.model.name);
                            self.counts.unplanned_steps += 1;
                            self.detail = why;
                            self.phase = Phase::Aborted;
                        }
                    }
                }
            }
            Phase::Planning {
                request_id,
                since,
                purpose,
            } => {
                if let Some(e) = self.plan_error.take() {
                    self.plan_failed(now, purpose, format!("planner error: {e}"), out);
                } else if let Some(plan) = self.plan.take() {
                    if plan.status != plan_t::STATUS_SOLVED {
                        let why = format!(
                            "plan {} not solved (status {}, worst {:.4} m / {:.4} rad{})",
                            plan.plan_id,
                            plan.status,
                            plan.max_position_m,
                            plan.max_rotation_rad,
                            worst_violation(&plan.report_json)
                                .map(|w| format!(": {w}"))
                                .unwrap_or_default()
                        );
                        self.plan_failed(now, purpose, why, out);
                        return;
                    }
                    self.counts.solved += 1;
                    self.detail = format!("preview plan {}", plan.plan_id);
                    out.push(Output::Step(self.step_msg(
                        now,
                        task_step_t::PHASE_PREVIEW,
                        &request_id,
                        &plan.plan_id,
                    )));
                    if self.cfg.auto_approve {
                        let id = self.new_id();
                        out.push(Output::Approval(plan_approval_t {
                            header: header(now, &id, &self.cfg.sender, 0.0),
                            plan_id: plan.plan_id.clone(),
                            // what was previewed: the plan as received (a plan that does not
                            // encode has no digest, and the executor refuses the approval)
                            plan_digest: apprentice_service::plan_digest(&plan).unwrap_or_default(),
                            approve: true,
                            operator_name: "scripted-operator".into(),
                        }));
                    }
                    self.exec = None;
                    self.phase = Phase::Executing {
                        plan_id: plan.plan_id.clone(),
                        since: now,
                        purpose,
                        started: false,
                    };
                    self.plan = Some(plan);
                } else if (now - since) as f64 * 1e-6 > self.cfg.plan_timeout_s {
                    self.plan_failed(now, purpose, "no plan before the timeout".into(), out);
                }
            }
            Phase::Executing {
                plan_id,
                since,
                purpose,
                started,
            } => {
                let st = self.exec.take();
                let state = st.as_ref().map(|s| s.state);
                if let Some(s) = state {
                    self.exec_paused = s == exec_status_t::STATE_PAUSED;
                }
                match state {
                    Some(exec_status_t::STATE_EXECUTING) | Some(exec_status_t::STATE_PAUSED) => {
                        if !started {
                            out.push(Output::Step(self.step_msg(
                                now,
                                task_step_t::PHASE_EXECUTING,
                                "",
                                &plan_id,
                            )));
                        }
                        self.phase = Phase::Executing {
                            plan_id,
                            since,
                            purpose,
                            started: true,
                        };
                    }
                    Some(exec_status_t::STATE_DONE) | Some(exec_status_t::STATE_FAILED) => {
                        self.executed(now, purpose, out);
                    }
                    Some(s) if started || s == exec_status_t::STATE_REFUSED => {
                        // REFUSED, STOPPED (or IDLE after a start).
                        let detail = st.map(|s| s.detail).unwrap_or_default();
                        self.plan_failed(
                            now,
                            purpose,
                            format!("execution of {plan_id} ended: state {s} {detail}"),
                            out,
                        );
                    }
                    _ => {
                        if (now - since) as f64 * 1e-6 > self.cfg.exec_timeout_s {
                            self.plan_failed(
                                now,
                                purpose,
                                format!("plan {plan_id} not executed before the timeout"),
                                out,
                            );
                        }
                    }
                }
                if let Phase::Executing {
                    plan_id,
                    purpose: Purpose::Step,
                    started: true,
                    ..
                } = self.phase.clone()
                {
                    self.watch_lines(now, &plan_id, out);
                }
            }
            Phase::Gripper { until } => {
                if now >= until {
                    self.next_step(now, out);
                }
            }
            Phase::WaitOperator => {
                let mode = self.cfg.operator;
                if mode != OperatorMode::Manual {
                    // Scripted / autonomous decisions are made where the failure happens.
                }
            }
        }
    }

    /// The request of step `step` against the known object poses and the hands at `q` (so a
    /// step relative to the previous keyframe starts from where the hand really is); None past
    /// the last step.
    fn segment_for(
        &self,
        q: &[f64],
        step: usize,
    ) -> Result<Option<SegmentRequest>, SequencerError> {
        let Some(one) = self.model.steps.get(step) else {
            return Ok(None);
        };
        let m = &self.model;
        let model = TaskModel {
            name: m.name.clone(),
            roles: m.roles.clone(),
            objects: m.objects.clone(),
            matches: m.matches.clone(),
            steps: vec![one.clone()],
        };
        let mut hands = BTreeMap::new();
        for (role, b) in &self.map.effectors {
            let ee = kin::frame_pose(&self.robot, &b.frame, q)?;
            hands.insert(role.clone(), ee.compose(&b.hand_to_ee.inverse()));
        }
        let empty = BTreeMap::new();
        let poses = self.poses.as_ref().unwrap_or(&empty);
        let seg = model
            .plan_requests_holding(poses, &hands, &self.map, &self.grasps)
            .map_err(|e| SequencerError::Task {
                message: e.to_string(),
            })?
            .into_iter()
            .next();
        Ok(seg.map(|mut s| {
            s.step = step;
            s
        }))
    }

    fn request(&mut self, now: i64, req: &PlanRequest, purpose: Purpose, out: &mut Vec<Output>) {
        let id = self.new_id();
        let json = match serde_json::to_string(req) {
            Ok(j) => j,
            Err(e) => {
                self.fail_step(now, format!("request JSON: {e}"), out);
                return;
            }
        };
        self.counts.plans += 1;
        self.attempts += 1;
        self.plan = None;
        self.plan_error = None;
        self.detail = format!("planning step {}", self.step);
        out.push(Output::PlanRequest(plan_request_t {
            header: header(now, &id, &self.cfg.sender, self.cfg.plan_budget_s),
            robot: self.robot.name.clone(),
            request_json: json,
        }));
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_PLANNING,
            &id,
            "",
        )));
        self.phase = Phase::Planning {
            request_id: id,
            since: now,
            purpose,
        };
    }

    /// `ee_frame` kept at its pose at `q` (1 mm, 0.01 rad) at every knot of a plan.
    fn kept_in_place(&self, name: &str, ee_frame: &str, q: &[f64]) -> Option<KnotConstraint> {
        let here = kin::frame_pose(&self.robot, ee_frame, q).ok()?;
        Some(KnotConstraint {
            target_frame: format!("held:{name}"),
            ee_frame: ee_frame.to_string(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![Constraint::PoseTarget(PoseTarget {
                pose: here,
                position_tolerance_m: 1e-3,
                orientation_tolerance_rad: Some(0.01),
            })],
            knots: Vec::new(),
        })
    }

    fn base_request(&self, q: &[f64], effectors: Vec<EffectorRequest>) -> PlanRequest {
        // A balancing robot moves its pelvis with every motion: a hand that only holds an
        // object where it is (the box while the other hand pulls the cylinder out of it) must
        // be kept there at every knot, or the object moves with the pelvis (atlas's held box
        // drifted 5-10 mm during extractions).
        let balancing = !self.robot.support_contacts.is_empty();
        let knot_constraints = effectors
            .iter()
            .filter(|e| {
                balancing && e.hold && e.gripper == Gripper::Closed && e.constraints.is_empty()
            })
            .filter_map(|e| self.kept_in_place(&e.role, &e.ee_frame, q))
            .collect();
        let mut dist: f64 = 0.0;
        for e in &effectors {
            if let Ok(p) = kin::frame_pose(&self.robot, &e.ee_frame, q) {
                dist = dist.max((p.translation() - e.nominal_world.translation()).norm());
            }
        }
        let duration = (dist / self.cfg.tool_speed_mps).max(self.cfg.min_duration_s);
        let used: Vec<&str> = effectors.iter().map(|e| e.ee_frame.as_str()).collect();
        let fixed_groups = self
            .robot
            .end_effectors
            .iter()
            .filter(|e| {
                !used.iter().any(|u| {
                    self.robot
                        .end_effector_at(u)
                        .is_some_and(|x| x.name == e.name)
                })
            })
            .filter_map(|e| e.group.clone())
            .collect();
        PlanRequest {
            robot: self.robot.name.clone(),
            task: self.model.name.clone(),
            step: self.step,
            // The measured state is f32 on the wire: a joint at its limit may read just past it.
            start: q
                .iter()
                .zip(
                    self.robot
                        .model
                        .lower_limits()
                        .iter()
                        .zip(self.robot.model.upper_limits()),
                )
                .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
                .collect(),
            effectors,
            knot_constraints,
            num_knots: if self.robot.support_contacts.is_empty() {
                self.cfg.num_knots
            } else {
                self.cfg.balance_knots
            },
            duration_s: Some(duration),
            fixed_joints: Vec::new(),
            fixed_groups,
            balance: if self.robot.support_contacts.is_empty() {
                None
            } else {
                Some(Balance {
                    margin_m: 0.02,
                    contacts: Vec::new(),
                })
            },
            nominal: None,
            weights: self.cfg.weights.clone(),
            options: SolverOptions {
                seed: self.cfg.plan_seed + u64::from(self.attempts),
                time_budget_s: self.cfg.plan_budget_s,
                ..Default::default()
            },
        }
    }

    fn request_step(&mut self, now: i64, out: &mut Vec<Output>) {
        let Some(q) = self.q.clone() else {
            self.phase = Phase::WaitInputs;
            return;
        };
        if self.step >= self.model.steps.len() {
            self.phase = Phase::Finished;
            self.detail = "all steps done".into();
            return;
        }
        if !self.objects_known(self.step) {
            if !matches!(self.phase, Phase::WaitObjects { .. }) {
                self.detail = format!(
                    "step {}: waiting for the pose of {:?}",
                    self.step,
                    self.step_objects(self.step)
                );
                out.push(Output::Step(self.step_msg(
                    now,
                    task_step_t::PHASE_WAIT_POSES,
                    "",
                    "",
                )));
                self.phase = Phase::WaitObjects { since: now };
            }
            return;
        }
        // Resolve this step from the measured hands (its predecessor may have ended at another
        // angle about a free axis, or off by the tracking error).
        match self.segment_for(&q, self.step) {
            Ok(s) => {
                if let Some(seg) = s {
                    self.segments.truncate(self.step);
                    self.segments.push(seg);
                }
            }
            Err(e) => {
                self.fail_step(now, e.to_string(), out);
                return;
            }
        }
        let Some(seg) = self.segments.get(self.step).cloned() else {
            self.phase = Phase::Finished;
            return;
        };
        let effs = seg.effectors;
        let req = self.base_request(&q, effs);
        self.request(now, &req, Purpose::Step, out);
    }

    /// The rest of the current step after a correction: the step as resolved when it started
    /// (goals relative to the previous keyframe stay where they were), its lines now starting
    /// at the measured tool poses.
    fn request_rest(&mut self, now: i64, out: &mut Vec<Output>) {
        let (Some(q), Some(mut seg)) = (self.q.clone(), self.segments.get(self.step).cloned())
        else {
            self.request_step(now, out);
            return;
        };
        for e in &mut seg.effectors {
            if let (Some(line), Ok(p)) = (
                e.line.as_mut(),
                kin::frame_pose(&self.robot, &e.ee_frame, &q),
            ) {
                line.start = p;
            }
        }
        let req = self.base_request(&q, seg.effectors);
        self.request(now, &req, Purpose::Step, out);
    }

    fn plan_failed(&mut self, now: i64, purpose: Purpose, why: String, out: &mut Vec<Output>) {
        log::warn!("{}: step {}: {why}", self.model.name, self.step);
        if purpose == Purpose::Correction {
            // The correction did not happen: go on with the paused motion.
            if let Some(plan_id) = self.paused_plan.take() {
                out.push(self.control(now, exec_control_t::RESUME));
                self.exec = None;
                self.phase = Phase::Executing {
                    plan_id,
                    since: now,
                    purpose: Purpose::Step,
                    started: true,
                };
                return;
            }
        }
        match self.cfg.operator {
            OperatorMode::Manual => self.fail_step(now, why, out),
            OperatorMode::Scripted | OperatorMode::Autonomous => {
                if purpose == Purpose::Nudge {
                    // Give up nudging; accept the step as it is.
                    self.grip(now, out);
                } else if self.retries_here < self.cfg.max_retries {
                    self.retries_here += 1;
                    if self.cfg.operator == OperatorMode::Scripted {
                        self.counts.retries += 1;
                    }
                    self.request_step(now, out);
                } else {
                    self.counts.unplanned_steps += 1;
                    self.detail = why;
                    self.phase = Phase::Aborted;
                }
            }
        }
    }

    /// The executor finished the current plan: check the keyframe (after a correction: replan
    /// the rest of the step from where the hand is now).
    fn executed(&mut self, now: i64, purpose: Purpose, out: &mut Vec<Output>) {
        if purpose == Purpose::Correction {
            self.paused_plan = None;
            self.request_rest(now, out);
            return;
        }
        if purpose == Purpose::Step {
            self.targets.clear();
            if let Some(plan) = &self.plan {
                if let Some(last) = plan.q.last() {
                    let mut q = self.q.clone().unwrap_or_else(|| self.robot.nominal.clone());
                    for (n, v) in plan.joint_names.iter().zip(last) {
                        if let Some(i) = self.robot.model.dof_index(n) {
                            q[i] = *v;
                        }
                    }
                    if let Some(seg) = self.segments.get(self.step) {
                        for e in &seg.effectors {
                            if let Ok(p) = kin::frame_pose(&self.robot, &e.ee_frame, &q) {
                                self.targets.insert(e.ee_frame.clone(), p);
                            }
                        }
                    }
                }
            }
        }
        let errors = self.keyframe_errors();
        for e in &errors {
            log::debug!(
                "step {} {:?}: {} target - measured {:.4?} (learned violation {:?})",
                self.step,
                purpose,
                e.0,
                e.3,
                self.learned_violation(&e.0)
            );
        }
        let worst = errors
            .iter()
            .fold((0.0, 0.0, String::new(), [0.0; 3]), |acc, e| {
                if e.1 > acc.0 || e.2 > acc.1 && e.1 >= acc.0 {
                    (e.1.max(acc.0), e.2.max(acc.1), e.0.clone(), e.3)
                } else {
                    (acc.0, acc.1.max(e.2), acc.2, acc.3)
                }
            });
        self.last_error = (worst.0, worst.1, worst.2.clone());
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_CHECK,
            "",
            "",
        )));
        // Missed = the measured pose is outside the keyframe's learned constraints (what the
        // demonstrations allowed); an effector without constraints is held to the plan's knot.
        let missed: Vec<&(String, f64, f64, [f64; 3])> = errors
            .iter()
            .filter(|e| match self.learned_violation(&e.0) {
                Some((m, r)) => {
                    m > self.cfg.keyframe_tolerance_m || r > self.cfg.keyframe_tolerance_rad
                }
                None if self.idle(&e.0) => false,
                None => {
                    e.1 > self.cfg.keyframe_tolerance_m || e.2 > self.cfg.keyframe_tolerance_rad
                }
            })
            .collect();
        if missed.is_empty() {
            self.grip(now, out);
            return;
        }
        if purpose == Purpose::Step && self.nudges_here == 0 {
            self.counts.missed_keyframes += 1;
        }
        let why = format!(
            "keyframe missed: {} off by {:.4} m / {:.4} rad",
            worst.2, worst.0, worst.1
        );
        match self.cfg.operator {
            OperatorMode::Manual => self.fail_step(now, why, out),
            OperatorMode::Autonomous => self.grip(now, out),
            OperatorMode::Scripted => {
                if self.nudges_here < self.cfg.max_nudges {
                    let m = missed[0].clone();
                    self.nudge(now, &m.0, m.3, None, Purpose::Nudge, out);
                } else {
                    self.grip(now, out);
                }
            }
        }
    }

    /// True when the current step only holds `ee_frame` where it is, with no learned constraint:
    /// the step asks nothing of that hand, so where the tracking error left it is no miss (a
    /// torso turning for the other hand moved it 1-2 cm and cost three nudges per trial).
    fn idle(&self, ee_frame: &str) -> bool {
        self.segments.get(self.step).is_some_and(|s| {
            s.effectors
                .iter()
                .any(|e| e.ee_frame == ee_frame && e.hold && e.constraints.is_empty())
        })
    }

    /// How far (m, rad) the measured pose of `ee_frame` lies outside the current step's learned
    /// constraints for it, at the best angle about the goal's free axis (1° samples); None when
    /// the step gives it no constraints.
    fn learned_violation(&self, ee_frame: &str) -> Option<(f64, f64)> {
        let q = self.q.as_ref()?;
        let e = self
            .segments
            .get(self.step)?
            .effectors
            .iter()
            .find(|e| e.ee_frame == ee_frame && !e.constraints.is_empty())?;
        let FrameRef::Fixed { pose: frame } = &e.goal.frame else {
            return None;
        };
        let measured = kin::frame_pose(&self.robot, ee_frame, q).ok()?;
        let at = |theta: f64| {
            let f = match e.goal.free_axis {
                Some(a) => {
                    let axis = nalgebra::Unit::new_normalize(nalgebra::Vector3::from(a));
                    frame.compose(&Pose::from_parts(
                        nalgebra::Vector3::zeros(),
                        nalgebra::UnitQuaternion::from_axis_angle(&axis, theta),
                    ))
                }
                None => *frame,
            };
            let rel = f.relative(&measured);
            e.constraints.iter().fold((0.0f64, 0.0f64), |(m, r), c| {
                let res = c.residual(&rel);
                (m.max(res.position_m), r.max(res.rotation_rad))
            })
        };
        if e.goal.free_axis.is_none() {
            return Some(at(0.0));
        }
        (0..360)
            .map(|k| at((k as f64).to_radians()))
            .min_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)))
    }

    /// Per effector frame of the step: (frame, position error, angle error, target - measured).
    fn keyframe_errors(&self) -> Vec<(String, f64, f64, [f64; 3])> {
        let Some(q) = &self.q else {
            return Vec::new();
        };
        self.targets
            .iter()
            .filter_map(|(frame, target)| {
                let p = kin::frame_pose(&self.robot, frame, q).ok()?;
                let d = target.translation() - p.translation();
                let ang = p.rotation().angle_to(&target.rotation());
                Some((frame.clone(), d.norm(), ang, [d.x, d.y, d.z]))
            })
            .collect()
    }

    fn control(&mut self, now: i64, command: i8) -> Output {
        let id = self.new_id();
        Output::Control(exec_control_t {
            header: header(now, &id, &self.cfg.sender, 0.0),
            command,
        })
    }

    /// The scripted operator's watch over the running step's move-in-line paths: a hand further
    /// from its line than `line_watch_fraction` of the line's lateral tolerance is paused and
    /// nudged back onto the line (the closest point of the segment); the rest of the step is
    /// replanned once the nudge is done.
    fn watch_lines(&mut self, now: i64, plan_id: &str, out: &mut Vec<Output>) {
        if self.cfg.operator != OperatorMode::Scripted
            || self.cfg.line_watch_fraction <= 0.0
            || self.exec_paused
            || self.corrections_here >= self.cfg.max_corrections
        {
            return;
        }
        let Some(q) = self.q.as_ref() else {
            return;
        };
        let Some(seg) = self.segments.get(self.step) else {
            return;
        };
        // (frame, way back to the line, the line's orientation, angle to it, how far past the
        // limit)
        type Off = (
            String,
            nalgebra::Vector3<f64>,
            nalgebra::UnitQuaternion<f64>,
            f64,
            f64,
        );
        let mut worst: Option<Off> = None;
        for e in &seg.effectors {
            let Some(line) = &e.line else {
                continue;
            };
            let Ok(pose) = kin::frame_pose(&self.robot, &e.ee_frame, q) else {
                continue;
            };
            let p = pose.translation();
            let back = MoveInLine::closest_point(&line.start, &line.end, &p) - p;
            let turn = pose.rotation().angle_to(&line.start.rotation());
            let f = self.cfg.line_watch_fraction;
            // Position off the line, and orientation off the line's (a held cylinder tilted
            // by 0.02 rad swings its far end 2-3 mm further towards the wall than the hand).
            let over = (back.norm() / (f * line.constraint.lateral_tolerance_m)).max(
                line.constraint
                    .orientation_tolerance_rad
                    .map_or(0.0, |tol| turn / (f * tol)),
            );
            if over > 1.0 && worst.as_ref().is_none_or(|w| over > w.4) {
                worst = Some((e.ee_frame.clone(), back, line.start.rotation(), turn, over));
            }
        }
        let Some((frame, back, rotation, turn, _)) = worst else {
            return;
        };
        self.detail = format!(
            "{frame} {:.4} m / {turn:.4} rad off its line (watch at {} of its tolerances): pause and correct",
            back.norm(),
            self.cfg.line_watch_fraction
        );
        log::debug!("step {}: {}", self.step, self.detail);
        out.push(self.control(now, exec_control_t::PAUSE));
        self.paused_plan = Some(plan_id.to_string());
        self.nudge(
            now,
            &frame,
            [back.x, back.y, back.z],
            Some(rotation),
            Purpose::Correction,
            out,
        );
    }

    /// A nudge of the effector with tool frame `frame` (or effector name) by `d` (base frame).
    /// `rotation`: the hand's orientation after the nudge (None: the step target's after a
    /// keyframe, its own in the middle of a motion).
    fn nudge(
        &mut self,
        now: i64,
        frame: &str,
        d: [f64; 3],
        rotation: Option<nalgebra::UnitQuaternion<f64>>,
        purpose: Purpose,
        out: &mut Vec<Output>,
    ) {
        let Some(q) = self.q.clone() else {
            return;
        };
        let frame = self
            .robot
            .end_effector(frame)
            .and_then(|e| self.robot.model.frames().get(e.frame.index()))
            .map(|f| f.name.clone())
            .unwrap_or_else(|| frame.to_string());
        let measured = match kin::frame_pose(&self.robot, &frame, &q) {
            Ok(p) => p,
            Err(e) => {
                self.fail_step(now, format!("nudge: {e}"), out);
                return;
            }
        };
        // The hand moves by `d` from where it is (the executor holds the controller's offset, so
        // a short motion lands where it was planned); after a keyframe it turns to the step
        // target's orientation, in the middle of a motion it keeps its own.
        let rotation = match (rotation, purpose, self.targets.get(&frame)) {
            (Some(r), _, _) => r,
            (None, Purpose::Nudge, Some(t)) => t.rotation(),
            _ => measured.rotation(),
        };
        let goal = Pose::from_parts(
            measured.translation() + nalgebra::Vector3::from(d),
            rotation,
        );
        let gripper = self
            .segments
            .get(self.step)
            .and_then(|s| s.effectors.iter().find(|e| e.ee_frame == frame))
            .map_or(Gripper::Open, |e| {
                if e.hold {
                    e.gripper
                } else {
                    self.prev_gripper(&e.role)
                }
            });
        let eff = EffectorRequest {
            role: frame.clone(),
            ee_frame: frame.clone(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![Constraint::PoseTarget(PoseTarget {
                pose: goal,
                position_tolerance_m: 5e-4,
                orientation_tolerance_rad: Some(0.01),
            })],
            nominal_world: goal,
            gripper,
            hold: false,
            line: None,
        };
        if purpose == Purpose::Correction {
            self.corrections_here += 1;
            self.counts.corrections += 1;
        } else {
            self.nudges_here += 1;
        }
        self.counts.nudges += 1;
        let mut msg = self.step_msg(now, task_step_t::PHASE_NUDGE, "", "");
        msg.nudge_effector = frame.clone();
        msg.nudge = d.to_vec();
        out.push(Output::Step(msg));
        let mut req = self.base_request(&q, vec![eff]);
        req.duration_s = Some(self.cfg.min_duration_s);
        // A nudge moves that arm alone: a shared joint (a torso) would move the other hand,
        // whose own error then changes (nudges of two hands in turn diverged).
        let own = self
            .robot
            .end_effector_at(&frame)
            .and_then(|e| e.group.clone());
        if !self.robot.support_contacts.is_empty() {
            // A balancing robot: its pelvis (and back, legs) must be free to keep the centre of
            // mass over the feet (with them held, corrections were infeasible by 1-2 mm of
            // support margin), so the other hands are kept where they are at every knot instead
            // of holding their arm joints still.
            req.fixed_groups.clear();
            for other in self.robot.end_effectors.iter() {
                let Some(f) = self.robot.model.frames().get(other.frame.index()) else {
                    continue;
                };
                if f.name == frame {
                    continue;
                }
                req.knot_constraints
                    .extend(self.kept_in_place(&other.name, &f.name, &q));
            }
        } else if let Some(own) = own {
            let floating = self.robot.model.floating_base();
            req.fixed_groups = self
                .robot
                .joint_groups
                .iter()
                .filter(|g| g.name != own)
                // the floating base is not held as a group (a balancing robot's balance
                // constraint governs it)
                .filter(|g| {
                    !g.dofs
                        .iter()
                        .any(|d| floating.is_some_and(|f| f.contains(d)))
                })
                .map(|g| g.name.clone())
                .collect();
        }
        self.request(now, &req, purpose, out);
    }

    /// A gripper closing records how the hand really stands against the pose it was planned to
    /// grasp at; opening forgets it.
    fn record_grasp(&mut self, role: &str, ee_frame: &str, gripper: Gripper) {
        self.grasps.remove(role);
        if gripper != Gripper::Closed {
            return;
        }
        let (Some(q), Some(planned)) = (self.q.as_ref(), self.targets.get(ee_frame)) else {
            return;
        };
        if let Ok(measured) = kin::frame_pose(&self.robot, ee_frame, q) {
            let d = measured.translation() - planned.translation();
            self.grasps.insert(role.to_string(), [d.x, d.y, d.z]);
        }
    }

    fn prev_gripper(&self, role: &str) -> Gripper {
        self.step
            .checked_sub(1)
            .and_then(|p| self.segments.get(p))
            .and_then(|s| s.effectors.iter().find(|e| e.role == role))
            .map_or(Gripper::Open, |e| e.gripper)
    }

    /// The step's gripper commands (where the state changes), then settle.
    fn grip(&mut self, now: i64, out: &mut Vec<Output>) {
        let Some(seg) = self.segments.get(self.step).cloned() else {
            self.next_step(now, out);
            return;
        };
        let mut any = false;
        for e in &seg.effectors {
            if e.gripper == self.prev_gripper(&e.role) && self.step > 0 {
                continue;
            }
            let effector = self
                .robot
                .end_effector_at(&e.ee_frame)
                .map(|x| x.name.clone())
                .unwrap_or_else(|| e.role.clone());
            self.record_grasp(&e.role, &e.ee_frame, e.gripper);
            out.push(Output::Gripper(gripper_command_t {
                utime: now,
                plan_id: self
                    .plan
                    .as_ref()
                    .map(|p| p.plan_id.clone())
                    .unwrap_or_default(),
                effector,
                close: e.gripper == Gripper::Closed,
            }));
            any = true;
        }
        self.detail = format!("step {} reached", self.step);
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_GRIPPER,
            "",
            "",
        )));
        self.phase = Phase::Gripper {
            until: now
                + if any {
                    (self.cfg.gripper_settle_s * 1e6) as i64
                } else {
                    0
                },
        };
    }

    fn next_step(&mut self, now: i64, out: &mut Vec<Output>) {
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_REACHED,
            "",
            "",
        )));
        self.step += 1;
        self.attempts = 0;
        self.nudges_here = 0;
        self.corrections_here = 0;
        self.retries_here = 0;
        if self.step >= self.model.steps.len() {
            self.phase = Phase::Finished;
            self.detail = format!("all {} steps done", self.model.steps.len());
        } else {
            self.request_step(now, out);
        }
    }

    fn command(&mut self, now: i64, cmd: &sequencer_command_t, out: &mut Vec<Output>) {
        self.answer_id = cmd.header.request_id.clone();
        match cmd.command {
            sequencer_command_t::START => {
                if matches!(self.phase, Phase::WaitStart) {
                    self.phase = Phase::WaitInputs;
                }
            }
            sequencer_command_t::ABORT => {
                self.detail = "aborted by operator".into();
                self.phase = Phase::Aborted;
            }
            // A nudge while the step's motion is paused (`apprentice pause`): a correction, after
            // which the rest of the step is replanned from where the hand is.
            sequencer_command_t::NUDGE if self.exec_paused => {
                let Phase::Executing {
                    plan_id,
                    purpose: Purpose::Step,
                    ..
                } = self.phase.clone()
                else {
                    self.detail = "nudge refused: the paused motion is not a task step".into();
                    return;
                };
                match nudge_displacement(cmd) {
                    Ok(d) => {
                        self.paused_plan = Some(plan_id);
                        self.nudge(now, &cmd.effector, d, None, Purpose::Correction, out);
                    }
                    Err(why) => self.detail = why,
                }
            }
            _ if !matches!(self.phase, Phase::WaitOperator) => {
                self.detail = "command ignored: no step is waiting for the operator".into();
            }
            sequencer_command_t::RETRY => {
                self.counts.retries += 1;
                self.request_step(now, out);
            }
            sequencer_command_t::SKIP => {
                self.counts.skips += 1;
                out.push(Output::Step(self.step_msg(
                    now,
                    task_step_t::PHASE_SKIPPED,
                    "",
                    "",
                )));
                self.grip(now, out);
            }
            sequencer_command_t::NUDGE => match nudge_displacement(cmd) {
                Ok(d) => self.nudge(now, &cmd.effector, d, None, Purpose::Nudge, out),
                Err(why) => self.detail = why,
            },
            _ => self.detail = format!("unknown command {}", cmd.command),
        }
    }
}

/// A NUDGE command's displacement: three finite values (missing ones 0), at most 0.1 m long.
fn nudge_displacement(cmd: &sequencer_command_t) -> Result<[f64; 3], String> {
    let d = [
        cmd.displacement.first().copied().unwrap_or(0.0),
        cmd.displacement.get(1).copied().unwrap_or(0.0),
        cmd.displacement.get(2).copied().unwrap_or(0.0),
    ];
    if d.iter().any(|v| !v.is_finite()) || d.iter().map(|v| v * v).sum::<f64>() > 0.01 {
        return Err("nudge refused: displacement not finite or over 0.1 m".into());
    }
    Ok(d)
}

/// The planner's most violated constraint from a plan's `report_json` (`{"status": {"kind":
/// "infeasible", "violated": [...]}}`, worst first), as "move_in_line right knot 7 0.0000 m /
/// 0.0101 rad"; None when the report names none.
pub fn worst_violation(report_json: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_str(report_json).ok()?;
    let w = v.get("status")?.get("violated")?.get(0)?;
    let s = |k: &str| w.get(k).and_then(|x| x.as_str()).unwrap_or("");
    let f = |k: &str| w.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
    Some(format!(
        "{} {} {} knot {} {:.4} m / {:.4} rad",
        s("constraint"),
        s("effector"),
        s("target_frame"),
        w.get("knot").and_then(|x| x.as_u64()).unwrap_or(0),
        f("position_m"),
        f("rotation_rad")
    ))
}
