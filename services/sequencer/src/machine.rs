//! The state machine of one task run: [`Phase`]s and their transitions. Inputs are recorded as
//! they arrive ([`Sequencer`]'s `on_*` methods); [`Sequencer::tick`] advances the phase and
//! returns what to publish.

use crate::checks::{self, EffectorError};
use crate::collision::ContactWhen;
use crate::config::SequencerConfig;
use crate::kin::{self, Measured};
use crate::messages::{header, KeyframeError, Output, Report};
use crate::operator::{self, Decision};
use crate::requests::{rest_of_step, Task};
use crate::{Counts, SequencerError};
use apprentice_contract::{
    CircleConstraint, EffectorMap, FrameRef, Gripper, PlanReport, PlanRequest, Pose,
    SegmentRequest, TaskModel,
};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, gripper_request_t, plan_approval_t,
    plan_request_t, plan_t, sequencer_command_t, task_status_t, task_step_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use std::collections::BTreeMap;

/// What a plan is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    Step,
    /// A nudge after a missed keyframe (then the keyframe is checked again).
    Nudge,
    /// A nudge while the step's motion is paused (then the rest of the step is replanned).
    Correction,
}

/// Where a task run is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Waiting for a START command.
    WaitStart,
    /// Waiting for the first robot state and the poses of the first step's objects.
    WaitInputs,
    /// The step's goals name an object not perceived yet (hidden until an earlier step, e.g. a
    /// button behind a door): waiting for its pose since `since`.
    WaitObjects {
        since: i64,
    },
    /// Waiting since `since` for the plan answering `request_id`.
    Planning {
        request_id: String,
        since: i64,
        purpose: Purpose,
    },
    /// Plan `plan_id` previewed (and approved, with auto-approval): waiting since `since` for
    /// the executor to run it (`started` once it reported EXECUTING or PAUSED) and finish it.
    Executing {
        plan_id: String,
        since: i64,
        purpose: Purpose,
        started: bool,
    },
    /// The step's gripper requests are out (to the executor, which forwards them to the robot
    /// unless it is stopped or paused): settling until `until`; a refusal of one of `requests`
    /// fails the step.
    Gripper {
        until: i64,
        requests: Vec<String>,
    },
    /// A step failed: waiting for SEQUENCER_COMMAND.
    WaitOperator,
    Finished,
    Aborted,
}

/// Inputs as they arrived, until the state machine takes them.
#[derive(Debug, Default)]
pub(crate) struct Inbox {
    /// Object poses (base frame), see [`Sequencer::on_object_poses`].
    pub poses: Option<BTreeMap<String, Pose>>,
    /// The latest pose of every object seen (the collision request's solids: a door the robot
    /// opened stands where it is now, not where it stood when the task started).
    pub latest: BTreeMap<String, Pose>,
    /// The last robot state's configuration and its FK.
    pub measured: Option<Measured>,
    /// The plan answering the request being waited for, or the planner's error reply to it.
    pub plan: Option<plan_t>,
    pub plan_error: Option<String>,
    /// The executor's refusal of a gripper request of the current step.
    pub gripper_error: Option<String>,
    /// The executor's last status of the plan being executed.
    pub exec: Option<exec_status_t>,
    pub commands: Vec<sequencer_command_t>,
}

/// Where the run stands in the task: the current step, each step's request as it was resolved
/// when it started, the current step's planned end poses, and the grasps held.
#[derive(Debug, Default)]
pub(crate) struct Progress {
    pub step: usize,
    pub segments: Vec<SegmentRequest>,
    /// Planned end pose (FK of the last knot) of the current step per effector frame.
    pub targets: BTreeMap<String, Pose>,
    /// Per role holding an object: measured − planned tool position when its gripper closed, so
    /// later steps move the object, not the hand, as shown (`plan_requests_holding`).
    pub grasps: BTreeMap<String, [f64; 3]>,
    /// Per role holding an object: which, and where in its hand link (collision requests).
    pub held: BTreeMap<String, crate::collision::Held>,
    /// Per role holding a hinged object: the circle about its hinge through the tool point
    /// where the gripper closed ([`crate::hinge`]), asked of the step plans that move that hand.
    pub circles: BTreeMap<String, CircleConstraint>,
}

/// Effort spent on the current step (reset when the next one starts).
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct StepEffort {
    /// Plans requested for it (the planner's seed is the config's plus this).
    pub attempts: u32,
    pub nudges: u32,
    pub corrections: u32,
    pub retries: u32,
}

/// The motion the executor has: the last accepted plan, whether the executor reports it paused,
/// and the step plan paused for a correction (resumed when the correction cannot be planned).
#[derive(Debug, Default)]
pub(crate) struct Motion {
    pub plan: Option<plan_t>,
    pub exec_paused: bool,
    pub paused_plan: Option<String>,
}

/// The sequencer's state machine for one task run.
pub struct Sequencer {
    pub(crate) task: Task,
    pub(crate) cfg: SequencerConfig,
    pub(crate) phase: Phase,
    pub(crate) inbox: Inbox,
    pub(crate) progress: Progress,
    pub(crate) effort: StepEffort,
    pub(crate) motion: Motion,
    pub(crate) report: Report,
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
            task: Task { robot, model, map },
            cfg,
            phase,
            inbox: Inbox::default(),
            progress: Progress::default(),
            effort: StepEffort::default(),
            motion: Motion::default(),
            report: Report::new(),
        })
    }

    pub fn phase(&self) -> &Phase {
        &self.phase
    }
    pub fn counts(&self) -> Counts {
        self.report.counts
    }
    pub fn step(&self) -> usize {
        self.progress.step
    }
    pub fn num_steps(&self) -> usize {
        self.task.num_steps()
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
        &self.report.detail
    }
    /// Objects the first step's goals refer to (perceived before the task starts).
    pub fn required_objects(&self) -> Vec<String> {
        self.step_objects(0)
    }
    /// Objects the goals of step `step` refer to.
    pub fn step_objects(&self, step: usize) -> Vec<String> {
        self.task.step_objects(step)
    }
    /// The measured configuration (model order), once a robot state arrived.
    pub fn measured_q(&self) -> Option<&[f64]> {
        self.inbox.measured.as_ref().map(Measured::q)
    }

    fn objects_known(&self, step: usize) -> bool {
        let known = self.inbox.poses.as_ref();
        self.step_objects(step)
            .iter()
            .all(|o| known.is_some_and(|k| k.contains_key(o)))
    }

    /// The task status now.
    pub fn final_status(&self, now: i64) -> task_status_t {
        self.status_msg(now)
    }

    /// The last keyframe check: the worst position error, angle and effector.
    pub fn last_keyframe_error(&self) -> &KeyframeError {
        &self.report.last_error
    }

    /// Object poses (base frame). Before the task starts each set replaces the last; once it
    /// runs, an object's pose is the first one seen (the task-start pose, or the first sighting
    /// of an object that was hidden when the task started): objects the robot moves are not
    /// re-read.
    ///
    /// The collision request's solids stand at the latest pose seen of each object instead.
    pub fn on_object_poses(&mut self, poses: BTreeMap<String, Pose>) {
        for (name, p) in &poses {
            self.inbox.latest.insert(name.clone(), *p);
        }
        if self.inbox.poses.is_none() || matches!(self.phase, Phase::WaitInputs | Phase::WaitStart)
        {
            self.inbox.poses = Some(poses);
        } else if let Some(known) = self.inbox.poses.as_mut() {
            for (name, p) in poses {
                known.entry(name).or_insert(p);
            }
        }
    }

    /// A robot state: the measured configuration (coordinates it does not name keep their last
    /// value) and its forward kinematics, computed once here for every check until the next.
    pub fn on_robot_state(&mut self, rs: &robot_state_t) -> Result<(), SequencerError> {
        let robot = &self.task.robot;
        let base = self.measured_q().unwrap_or(&robot.nominal);
        let q = kin::full_q(robot, rs, base)?;
        self.inbox.measured = Some(Measured::new(robot, q)?);
        Ok(())
    }

    pub fn on_plan(&mut self, plan: &plan_t) {
        if let Phase::Planning { request_id, .. } = &self.phase {
            if &plan.request_id == request_id {
                self.inbox.plan = Some(plan.clone());
            }
        }
    }

    pub fn on_error_reply(&mut self, e: &error_reply_t) {
        match &self.phase {
            Phase::Planning { request_id, .. } if &e.request_id == request_id => {
                self.inbox.plan_error = Some(format!("{}: {}", e.service, e.message));
            }
            Phase::Gripper { requests, .. } if requests.contains(&e.request_id) => {
                self.inbox.gripper_error = Some(format!("{}: {}", e.service, e.message));
            }
            _ => {}
        }
    }

    pub fn on_exec_status(&mut self, st: &exec_status_t) {
        if let Phase::Executing { plan_id, .. } = &self.phase {
            if &st.plan_id == plan_id {
                self.inbox.exec = Some(st.clone());
            }
        }
    }

    pub fn on_command(&mut self, cmd: &sequencer_command_t) {
        self.inbox.commands.push(cmd.clone());
    }

    fn new_id(&mut self) -> String {
        self.report.new_id(&self.cfg.sender, &self.task.model.name)
    }

    pub(crate) fn step_msg(
        &self,
        now: i64,
        phase: i8,
        request_id: &str,
        plan_id: &str,
    ) -> task_step_t {
        let e = &self.report.last_error;
        task_step_t {
            utime: now,
            task: self.task.model.name.clone(),
            robot: self.task.robot.name.clone(),
            step: self.progress.step as i32,
            num_steps: self.task.num_steps() as i32,
            phase,
            request_id: request_id.to_string(),
            plan_id: plan_id.to_string(),
            plan_digest: self
                .motion
                .plan
                .as_ref()
                .filter(|p| p.plan_id == plan_id && !plan_id.is_empty())
                .and_then(|p| apprentice_service::plan_digest(p).ok())
                .unwrap_or_default(),
            nudge_effector: String::new(),
            nudge: vec![0.0; 3],
            keyframe_error_m: e.position_m,
            keyframe_error_rad: e.angle_rad,
            attempts: self.effort.attempts as i32,
            detail: self.report.detail.clone(),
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
        let c = &self.report.counts;
        task_status_t {
            utime: now,
            task: self.task.model.name.clone(),
            robot: self.task.robot.name.clone(),
            state,
            step: self.progress.step as i32,
            num_steps: self.task.num_steps() as i32,
            interventions: c.interventions() as i32,
            nudges: c.nudges as i32,
            retries: c.retries as i32,
            skips: c.skips as i32,
            request_id: self.report.answer_id.clone(),
            detail: self.report.detail.clone(),
        }
    }

    /// Advance to `now`; the messages to publish, in order.
    pub fn tick(&mut self, now: i64) -> Vec<Output> {
        let mut out = Vec::new();
        let before = std::mem::discriminant(&self.phase);
        self.advance(now, &mut out);
        let changed = before != std::mem::discriminant(&self.phase);
        if self.report.status_due(now, changed) {
            self.report.last_status_us = now;
            out.push(Output::Status(self.status_msg(now)));
            self.report.answer_id.clear();
        }
        out
    }

    fn advance(&mut self, now: i64, out: &mut Vec<Output>) {
        // Operator commands first (they may arrive in any phase).
        for cmd in std::mem::take(&mut self.inbox.commands) {
            self.command(now, &cmd, out);
        }
        match self.phase.clone() {
            // Scripted and autonomous decisions are made where a failure happens; a manual
            // operator's arrive as commands.
            Phase::WaitStart | Phase::WaitOperator | Phase::Finished | Phase::Aborted => {}
            Phase::WaitInputs => self.wait_inputs(now, out),
            Phase::WaitObjects { since } => self.wait_objects(now, since, out),
            Phase::Planning {
                request_id,
                since,
                purpose,
            } => self.planning(now, &request_id, since, purpose, out),
            Phase::Executing {
                plan_id,
                since,
                purpose,
                started,
            } => self.executing(now, plan_id, since, purpose, started, out),
            Phase::Gripper { until, .. } => {
                if let Some(why) = self.inbox.gripper_error.take() {
                    // (a stop or pause blocks the gripper as it blocks the arm: the step waits
                    // for the operator, RETRY or SKIP after CLEAR_STOP / RESUME grips again)
                    self.fail_step(now, format!("gripper refused by {why}"), out);
                } else if now >= until {
                    self.next_step(now, out);
                }
            }
        }
    }

    /// The task starts once the robot state and the first step's objects are known.
    fn wait_inputs(&mut self, now: i64, out: &mut Vec<Output>) {
        if self.inbox.measured.is_none() || !self.objects_known(0) {
            return;
        }
        self.progress.grasps.clear();
        self.progress.segments.clear();
        self.progress.step = 0;
        self.request_step(now, out);
    }

    fn wait_objects(&mut self, now: i64, since: i64, out: &mut Vec<Output>) {
        let step = self.progress.step;
        if self.objects_known(step) {
            self.request_step(now, out);
            return;
        }
        if (now - since) as f64 * 1e-6 <= self.cfg.object_timeout_s {
            return;
        }
        let missing: Vec<String> = self
            .step_objects(step)
            .into_iter()
            .filter(|o| !self.inbox.poses.as_ref().is_some_and(|k| k.contains_key(o)))
            .collect();
        let why = format!(
            "step {step}: no pose of {missing:?} within {} s",
            self.cfg.object_timeout_s
        );
        match operator::on_objects_missing(&self.cfg) {
            Decision::WaitOperator => self.fail_step(now, why, out),
            _ => {
                log::warn!("{}: {why}", self.task.model.name);
                self.report.counts.unplanned_steps += 1;
                self.report.detail = why;
                self.phase = Phase::Aborted;
            }
        }
    }

    fn planning(
        &mut self,
        now: i64,
        request_id: &str,
        since: i64,
        purpose: Purpose,
        out: &mut Vec<Output>,
    ) {
        if let Some(e) = self.inbox.plan_error.take() {
            self.plan_failed(now, purpose, format!("planner error: {e}"), out);
            return;
        }
        let Some(plan) = self.inbox.plan.take() else {
            if (now - since) as f64 * 1e-6 > self.cfg.plan_timeout_s {
                self.plan_failed(now, purpose, "no plan before the timeout".into(), out);
            }
            return;
        };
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
        self.report.counts.solved += 1;
        // The preview names the content (what an approval must name), so that approving
        // from this prompt approves exactly the plan shown; a plan that does not encode has no
        // digest, and the executor refuses any approval of it.
        let digest = apprentice_service::plan_digest(&plan).unwrap_or_default();
        self.report.detail = format!(
            "preview plan {} (digest {digest}): approve with `apprentice approve {} --digest {digest}`",
            plan.plan_id, plan.plan_id
        );
        let mut step = self.step_msg(now, task_step_t::PHASE_PREVIEW, request_id, &plan.plan_id);
        step.plan_digest = digest.clone();
        out.push(Output::Step(step));
        if self.cfg.auto_approve {
            let id = self.new_id();
            out.push(Output::Approval(plan_approval_t {
                header: header(now, &id, &self.cfg.sender, 0.0),
                plan_id: plan.plan_id.clone(),
                // what was previewed: the plan as received
                plan_digest: digest,
                approve: true,
                operator_name: "scripted-operator".into(),
            }));
        }
        self.inbox.exec = None;
        self.phase = Phase::Executing {
            plan_id: plan.plan_id.clone(),
            since: now,
            purpose,
            started: false,
        };
        self.motion.plan = Some(plan);
    }

    fn executing(
        &mut self,
        now: i64,
        plan_id: String,
        since: i64,
        purpose: Purpose,
        started: bool,
        out: &mut Vec<Output>,
    ) {
        let st = self.inbox.exec.take();
        let state = st.as_ref().map(|s| s.state);
        if let Some(s) = state {
            self.motion.exec_paused = s == exec_status_t::STATE_PAUSED;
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

    pub(crate) fn fail_step(&mut self, now: i64, why: String, out: &mut Vec<Output>) {
        self.report.detail = why;
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_FAILED,
            "",
            "",
        )));
        self.phase = Phase::WaitOperator;
    }

    /// Publish `req` and wait for its plan.
    fn request(&mut self, now: i64, req: &PlanRequest, purpose: Purpose, out: &mut Vec<Output>) {
        let id = self.new_id();
        // The joint-limit margin only while every hand is open: a plan that moves a held object
        // (the door on its hinge, the carried cylinder) keeps what the planner finds without it
        // (with it, the door's pull changed and the torso's turn for the button then swung the
        // held door back to 11 degrees: 3 of 10 door-button trials failed).
        let holding = self
            .progress
            .segments
            .get(self.progress.step)
            .is_some_and(|s| {
                s.effectors
                    .iter()
                    .any(|e| self.prev_gripper(&e.role) == Gripper::Closed)
            });
        let mut req = req.clone();
        if holding {
            req.options.joint_limit_margin = 0.0;
        }
        let req = &req;
        let json = match serde_json::to_string(req) {
            Ok(j) => j,
            Err(e) => {
                self.fail_step(now, format!("request JSON: {e}"), out);
                return;
            }
        };
        self.report.counts.plans += 1;
        self.effort.attempts += 1;
        self.inbox.plan = None;
        self.inbox.plan_error = None;
        self.motion.plan = None;
        self.report.detail = format!("planning step {}", self.progress.step);
        out.push(Output::PlanRequest(plan_request_t {
            header: header(now, &id, &self.cfg.sender, self.cfg.plan_budget_s),
            robot: self.task.robot.name.clone(),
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

    /// Resolve the current step from the measured hands (its predecessor may have ended at
    /// another angle about a free axis, or off by the tracking error) and request it; wait for
    /// its objects first if they are not known yet.
    pub(crate) fn request_step(&mut self, now: i64, out: &mut Vec<Output>) {
        let step = self.progress.step;
        let Some(measured) = self.inbox.measured.as_ref() else {
            self.phase = Phase::WaitInputs;
            return;
        };
        if step >= self.task.num_steps() {
            self.phase = Phase::Finished;
            self.report.detail = "all steps done".into();
            return;
        }
        if !self.objects_known(step) {
            if !matches!(self.phase, Phase::WaitObjects { .. }) {
                self.report.detail = format!(
                    "step {step}: waiting for the pose of {:?}",
                    self.step_objects(step)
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
        let resolved = self.task.segment(
            step,
            self.inbox.poses.as_ref(),
            measured,
            &self.progress.grasps,
        );
        match resolved {
            Ok(Some(seg)) => {
                self.progress.segments.truncate(step);
                self.progress.segments.push(seg);
            }
            Ok(None) => {}
            Err(e) => {
                self.fail_step(now, e.to_string(), out);
                return;
            }
        }
        let Some(seg) = self.progress.segments.get(step) else {
            self.phase = Phase::Finished;
            return;
        };
        for e in &seg.effectors {
            if let Some(l) = &e.line {
                log::debug!(
                    "step {step}: {} learned line from {:.4?} to {:.4?}",
                    e.ee_frame,
                    l.start.translation().as_slice(),
                    l.end.translation().as_slice()
                );
            }
        }
        let req = self.task.base_request(
            &self.cfg,
            measured,
            step,
            self.effort.attempts,
            seg.effectors.clone(),
        );
        let req = self.with_collision(self.with_circles(req));
        self.request(now, &req, Purpose::Step, out);
    }

    /// The rest of the current step after a correction, from where the hands are now.
    fn request_rest(&mut self, now: i64, out: &mut Vec<Output>) {
        let step = self.progress.step;
        let (Some(measured), Some(seg)) = (
            self.inbox.measured.as_ref(),
            self.progress.segments.get(step),
        ) else {
            self.request_step(now, out);
            return;
        };
        let rest = rest_of_step(&self.task.robot, seg, measured);
        let req = self.task.base_request(
            &self.cfg,
            measured,
            step,
            self.effort.attempts,
            rest.effectors,
        );
        let req = self.with_collision(self.with_circles(req));
        self.request(now, &req, Purpose::Step, out);
    }

    /// `req` with the circles about its hinge of every held hinged object (a door) whose hand
    /// the request moves (an effector of the request): the tool point's, through where it is at
    /// the step's start ([`crate::hinge::through`]: its distance from the axis and height along
    /// it as measured now); and in a step that asks nothing of that hand (`hold`, closed, no
    /// learned constraint: it holds the door open while the other hand works) the hand link's
    /// origin's too ([`crate::collision::hand_links`], the palm). Two points of the hand on
    /// their circles keep their angle about the axis apart (their distance is fixed), so the
    /// hand turns with the door, and its palm keeps its place against the panel. A pull has a
    /// learned orientation target that turns the hand with the door already; the palm's circle
    /// there made the second pull a harder problem (3 of 10 under the 2 cm field infeasible by
    /// 3-6 cm at every retry).
    ///
    /// Only the tool point's circle, through the grasp point, failed twice: a pull that starts
    /// off the circle (the hand's tracking error in the last pull, 1-2 cm under the 2 cm field)
    /// and whose learned target is relative to that start could not meet it (8 of 10 second
    /// pulls infeasible by 7-13 mm); and in the push (a step that asks nothing of the left hand)
    /// the torso, turned by the right arm's reach, swung the free left hand along its circle
    /// without turning it with the door: the panel, dragged from 52 to 79 degrees, went into
    /// the left palm (10-25 mm deep in every trial with the simulator's collision check).
    fn with_circles(&self, mut req: PlanRequest) -> PlanRequest {
        let Some(measured) = self.inbox.measured.as_ref() else {
            return req;
        };
        let robot = &self.task.robot;
        for c in self.progress.circles.values() {
            let Some(e) = req.effectors.iter().find(|e| e.ee_frame == c.ee_frame) else {
                continue;
            };
            let still = e.hold && e.gripper == Gripper::Closed && e.constraints.is_empty();
            let palm = crate::collision::hand_links(robot, &c.ee_frame)
                .into_iter()
                .next()
                .filter(|l| still && *l != c.ee_frame);
            for frame in std::iter::once(c.ee_frame.clone()).chain(palm) {
                let on = CircleConstraint {
                    ee_frame: frame.clone(),
                    ..c.clone()
                };
                let here = measured
                    .pose(robot, &frame)
                    .ok()
                    .and_then(|p| crate::hinge::through(&on, &p.translation()));
                if let Some(here) = here {
                    req.circles.push(here);
                } else if frame == c.ee_frame {
                    req.circles.push(on);
                }
            }
        }
        req
    }

    /// `req` with the step's collision request when collision avoidance is on (the scene's
    /// solids at the known poses, held objects with their hands, the step's allowed contacts).
    fn with_collision(&self, mut req: PlanRequest) -> PlanRequest {
        let Some(cfg) = &self.cfg.collision else {
            return req;
        };
        let step = self.progress.step;
        let mut contacts = Vec::new();
        let steps = [
            step.checked_sub(1).map(|s| (s, ContactWhen::Leaving)),
            Some((step, ContactWhen::Arriving)),
        ];
        for (s, when) in steps.into_iter().flatten() {
            for e in self
                .task
                .model
                .steps
                .get(s)
                .into_iter()
                .flat_map(|s| &s.effectors)
            {
                if let (FrameRef::Object { name }, Some(b)) =
                    (&e.goal.frame, self.task.map.effectors.get(&e.role))
                {
                    contacts.push((b.frame.clone(), name.clone(), when));
                }
            }
        }
        let mut poses = self.inbox.poses.clone().unwrap_or_default();
        poses.extend(self.inbox.latest.iter().map(|(k, v)| (k.clone(), *v)));
        req.collision = Some(crate::collision::step_collision(
            cfg,
            &self.task.robot,
            &poses,
            &self.progress.held,
            &contacts,
            req.num_knots,
        ));
        req
    }

    fn plan_failed(&mut self, now: i64, purpose: Purpose, why: String, out: &mut Vec<Output>) {
        log::warn!(
            "{}: step {}: {why}",
            self.task.model.name,
            self.progress.step
        );
        if purpose == Purpose::Correction {
            // The correction did not happen: go on with the paused motion.
            if let Some(plan_id) = self.motion.paused_plan.take() {
                out.push(self.control(now, exec_control_t::RESUME));
                self.inbox.exec = None;
                self.phase = Phase::Executing {
                    plan_id,
                    since: now,
                    purpose: Purpose::Step,
                    started: true,
                };
                return;
            }
        }
        match operator::on_plan_failed(&self.cfg, purpose, self.effort.retries) {
            Decision::WaitOperator => self.fail_step(now, why, out),
            Decision::Retry { counted } => {
                self.effort.retries += 1;
                if counted {
                    self.report.counts.retries += 1;
                }
                self.request_step(now, out);
            }
            Decision::Abort => {
                self.report.counts.unplanned_steps += 1;
                self.report.detail = why;
                self.phase = Phase::Aborted;
            }
            Decision::Accept | Decision::Nudge => self.grip(now, out),
        }
    }

    /// The executor finished the current plan: check the keyframe (after a correction: replan
    /// the rest of the step from where the hand is now).
    fn executed(&mut self, now: i64, purpose: Purpose, out: &mut Vec<Output>) {
        if purpose == Purpose::Correction {
            self.motion.paused_plan = None;
            self.request_rest(now, out);
            return;
        }
        let robot = &self.task.robot;
        let seg = self.progress.segments.get(self.progress.step);
        let measured = self.inbox.measured.as_ref();
        if purpose == Purpose::Step {
            self.progress.targets = match &self.motion.plan {
                Some(plan) => {
                    let base = measured.map_or(&robot.nominal[..], Measured::q);
                    checks::planned_targets(robot, base, plan, seg)
                }
                None => BTreeMap::new(),
            };
        }
        let errors = checks::keyframe_errors(robot, measured, &self.progress.targets);
        for e in &errors {
            log::debug!(
                "step {} {:?}: {} target {:.4?} - measured {:.4?} (learned violation {:?})",
                self.progress.step,
                purpose,
                e.frame,
                self.progress
                    .targets
                    .get(&e.frame)
                    .map(|t| t.translation())
                    .unwrap_or_default()
                    .as_slice(),
                e.offset,
                checks::learned_violation(robot, measured, seg, &e.frame)
            );
        }
        let worst = checks::worst(&errors);
        let missed: Vec<EffectorError> = checks::missed(&self.cfg, robot, measured, seg, &errors)
            .into_iter()
            .cloned()
            .collect();
        self.report.last_error = KeyframeError {
            position_m: worst.position_m,
            angle_rad: worst.angle_rad,
            frame: worst.frame.clone(),
        };
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_CHECK,
            "",
            "",
        )));
        let Some(first) = missed.first() else {
            self.grip(now, out);
            return;
        };
        if purpose == Purpose::Step && self.effort.nudges == 0 {
            self.report.counts.missed_keyframes += 1;
        }
        let why = format!(
            "keyframe missed: {} off by {:.4} m / {:.4} rad",
            worst.frame, worst.position_m, worst.angle_rad
        );
        match operator::on_missed_keyframe(&self.cfg, self.effort.nudges) {
            Decision::WaitOperator => self.fail_step(now, why, out),
            Decision::Nudge => {
                let (frame, d) = (first.frame.clone(), first.offset);
                self.nudge(now, &frame, d, None, Purpose::Nudge, out);
            }
            _ => self.grip(now, out),
        }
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
        if !operator::watches_lines(&self.cfg, self.motion.exec_paused, self.effort.corrections) {
            return;
        }
        let (Some(measured), Some(seg)) = (
            self.inbox.measured.as_ref(),
            self.progress.segments.get(self.progress.step),
        ) else {
            return;
        };
        let Some(off) = checks::line_off(
            &self.task.robot,
            measured,
            seg,
            self.cfg.line_watch_fraction,
        ) else {
            return;
        };
        self.report.detail = format!(
            "{} {:.4} m / {:.4} rad off its line (watch at {} of its tolerances): pause and correct",
            off.frame,
            off.back.norm(),
            off.turn,
            self.cfg.line_watch_fraction
        );
        log::debug!("step {}: {}", self.progress.step, self.report.detail);
        out.push(self.control(now, exec_control_t::PAUSE));
        self.motion.paused_plan = Some(plan_id.to_string());
        self.nudge(
            now,
            &off.frame,
            [off.back.x, off.back.y, off.back.z],
            Some(off.rotation),
            Purpose::Correction,
            out,
        );
    }

    /// An operator's nudge: `m`'s displacement and rotation in the base frame or in the tool
    /// frame as the hand stands (measured), turned into a base-frame displacement and, when it
    /// rotates, the hand's orientation after it (turned about its tool point).
    pub(crate) fn nudge_by(
        &mut self,
        now: i64,
        effector: &str,
        m: crate::operator::NudgeMotion,
        purpose: Purpose,
        out: &mut Vec<Output>,
    ) {
        let frame = self.task.tool_frame(effector);
        let measured = match self
            .inbox
            .measured
            .as_ref()
            .map(|s| s.pose(&self.task.robot, &frame))
        {
            Some(Ok(p)) => p,
            Some(Err(e)) => {
                self.fail_step(now, format!("nudge: {e}"), out);
                return;
            }
            None => return,
        };
        let r_hand = measured.rotation();
        let d = nalgebra::Vector3::from(m.displacement);
        let w = nalgebra::Vector3::from(m.rotation);
        let (d, turn) = if m.tool_frame {
            (r_hand * d, r_hand * w)
        } else {
            (d, w)
        };
        let rotation =
            (w.norm() > 0.0).then(|| nalgebra::UnitQuaternion::from_scaled_axis(turn) * r_hand);
        self.nudge(now, effector, [d.x, d.y, d.z], rotation, purpose, out);
    }

    /// A nudge of the effector with tool frame `frame` (or effector name) by `d` (base frame).
    /// `rotation`: the hand's orientation after the nudge (None: the step target's after a
    /// keyframe, its own in the middle of a motion).
    pub(crate) fn nudge(
        &mut self,
        now: i64,
        frame: &str,
        d: [f64; 3],
        rotation: Option<nalgebra::UnitQuaternion<f64>>,
        purpose: Purpose,
        out: &mut Vec<Output>,
    ) {
        if self.inbox.measured.is_none() {
            return;
        }
        let frame = self.task.tool_frame(frame);
        let measured = match self
            .inbox
            .measured
            .as_ref()
            .map(|m| m.pose(&self.task.robot, &frame))
        {
            Some(Ok(p)) => p,
            Some(Err(e)) => {
                self.fail_step(now, format!("nudge: {e}"), out);
                return;
            }
            None => return,
        };
        // The hand moves by `d` from where it is (the executor holds the controller's offset, so
        // a short motion lands where it was planned); after a keyframe it turns to the step
        // target's orientation, in the middle of a motion it keeps its own.
        let rotation = match (rotation, purpose, self.progress.targets.get(&frame)) {
            (Some(r), _, _) => r,
            (None, Purpose::Nudge, Some(t)) => t.rotation(),
            _ => measured.rotation(),
        };
        let goal = Pose::from_parts(
            measured.translation() + nalgebra::Vector3::from(d),
            rotation,
        );
        let gripper = self
            .progress
            .segments
            .get(self.progress.step)
            .and_then(|s| s.effectors.iter().find(|e| e.ee_frame == frame))
            .map_or(Gripper::Open, |e| {
                if e.hold {
                    e.gripper
                } else {
                    self.prev_gripper(&e.role)
                }
            });
        if purpose == Purpose::Correction {
            self.effort.corrections += 1;
            self.report.counts.corrections += 1;
        } else {
            self.effort.nudges += 1;
        }
        self.report.counts.nudges += 1;
        let mut msg = self.step_msg(now, task_step_t::PHASE_NUDGE, "", "");
        msg.nudge_effector = frame.clone();
        msg.nudge = d.to_vec();
        out.push(Output::Step(msg));
        let Some(measured) = self.inbox.measured.as_ref() else {
            return;
        };
        let req = self.task.nudge_request(
            &self.cfg,
            measured,
            self.progress.step,
            self.effort.attempts,
            &frame,
            goal,
            gripper,
        );
        self.request(now, &req, purpose, out);
    }

    /// A gripper closing records how the hand really stands against the pose it was planned to
    /// grasp at; opening forgets it.
    fn record_grasp(&mut self, role: &str, ee_frame: &str, gripper: Gripper, object: Option<&str>) {
        self.progress.grasps.remove(role);
        self.progress.held.remove(role);
        self.progress.circles.remove(role);
        if gripper != Gripper::Closed {
            return;
        }
        if let Some(held) = object.and_then(|o| self.held_object(ee_frame, o)) {
            self.progress.held.insert(role.to_string(), held);
        }
        if let Some(c) = object.and_then(|o| self.hinge_circle(ee_frame, o)) {
            log::debug!(
                "{ee_frame} closed on {}: kept {:.4} m from its hinge axis, {:.4} m along it",
                c.target_frame,
                c.radius_m,
                c.height_m
            );
            self.progress.circles.insert(role.to_string(), c);
        }
        let (Some(measured), Some(planned)) = (
            self.inbox.measured.as_ref(),
            self.progress.targets.get(ee_frame),
        ) else {
            return;
        };
        if let Ok(p) = measured.pose(&self.task.robot, ee_frame) {
            let d = p.translation() - planned.translation();
            self.progress
                .grasps
                .insert(role.to_string(), [d.x, d.y, d.z]);
        }
    }

    /// `object`'s pose as perceived when the task started, else the scene file's.
    fn object_pose(
        &self,
        scene: &apprentice_scene::Scene,
        object: &str,
    ) -> Option<nalgebra::Isometry3<f64>> {
        self.inbox
            .poses
            .as_ref()
            .and_then(|p| p.get(object))
            .map(Pose::iso)
            .or_else(|| scene.object(object)?.pose.map(|p| p.isometry()))
    }

    /// Object `object` grasped by the hand of tool frame `ee_frame`: its pose (perceived, else
    /// the scene file's) in the hand link's frame as measured now.
    fn held_object(&self, ee_frame: &str, object: &str) -> Option<crate::collision::Held> {
        let scene = self.cfg.task_scene()?;
        let link = crate::collision::hand_links(&self.task.robot, ee_frame)
            .into_iter()
            .next()?;
        let at = self.object_pose(scene, object)?;
        let hand = self
            .inbox
            .measured
            .as_ref()?
            .pose(&self.task.robot, &link)
            .ok()?
            .iso();
        Some(crate::collision::Held {
            object: object.to_string(),
            link,
            link_from_object: hand.inverse() * at,
        })
    }

    /// The circle about `object`'s hinge (at its pose perceived when the task started, else the
    /// scene file's) through the tool point of `ee_frame` as measured now; None for an object
    /// without a hinge, or without a scene.
    fn hinge_circle(&self, ee_frame: &str, object: &str) -> Option<CircleConstraint> {
        let scene = self.cfg.task_scene()?;
        let at = self.object_pose(scene, object)?;
        let tool = self
            .inbox
            .measured
            .as_ref()?
            .pose(&self.task.robot, ee_frame)
            .ok()?
            .translation();
        crate::hinge::circle_at_grasp(scene, object, &at, ee_frame, &tool)
    }

    fn prev_gripper(&self, role: &str) -> Gripper {
        self.progress
            .step
            .checked_sub(1)
            .and_then(|p| self.progress.segments.get(p))
            .and_then(|s| s.effectors.iter().find(|e| e.role == role))
            .map_or(Gripper::Open, |e| e.gripper)
    }

    /// The step's gripper commands (where the state changes), then settle.
    pub(crate) fn grip(&mut self, now: i64, out: &mut Vec<Output>) {
        let step = self.progress.step;
        let Some(seg) = self.progress.segments.get(step).cloned() else {
            self.next_step(now, out);
            return;
        };
        let mut any = false;
        let mut requests = Vec::new();
        self.inbox.gripper_error = None;
        for e in &seg.effectors {
            if e.gripper == self.prev_gripper(&e.role) && step > 0 {
                continue;
            }
            let effector = self
                .task
                .robot
                .end_effector_at(&e.ee_frame)
                .map(|x| x.name.clone())
                .unwrap_or_else(|| e.role.clone());
            let object = self
                .task
                .model
                .steps
                .get(step)
                .and_then(|s| s.effectors.iter().find(|m| m.role == e.role))
                .and_then(|m| match &m.goal.frame {
                    FrameRef::Object { name } => Some(name.clone()),
                    _ => None,
                });
            self.record_grasp(&e.role, &e.ee_frame, e.gripper, object.as_deref());
            let id = self.new_id();
            out.push(Output::Gripper(gripper_request_t {
                header: header(now, &id, &self.cfg.sender, self.cfg.gripper_settle_s),
                plan_id: self
                    .motion
                    .plan
                    .as_ref()
                    .map(|p| p.plan_id.clone())
                    .unwrap_or_default(),
                effector,
                close: e.gripper == Gripper::Closed,
            }));
            requests.push(id);
            any = true;
        }
        self.report.detail = format!("step {step} reached");
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_GRIPPER,
            "",
            "",
        )));
        let settle = if any {
            (self.cfg.gripper_settle_s * 1e6) as i64
        } else {
            0
        };
        self.phase = Phase::Gripper {
            until: now + settle,
            requests,
        };
    }

    fn next_step(&mut self, now: i64, out: &mut Vec<Output>) {
        out.push(Output::Step(self.step_msg(
            now,
            task_step_t::PHASE_REACHED,
            "",
            "",
        )));
        self.progress.step += 1;
        self.effort = StepEffort::default();
        if self.progress.step >= self.task.num_steps() {
            self.phase = Phase::Finished;
            self.report.detail = format!("all {} steps done", self.task.num_steps());
        } else {
            self.request_step(now, out);
        }
    }
}

/// The planner's most violated constraint from a plan's `report_json` (the contract's
/// `PlanReport`), as "move_in_line right line:right knot 7 0.0000 m / 0.0101 rad"; None when the
/// report does not read or names none.
pub fn worst_violation(report_json: &str) -> Option<String> {
    serde_json::from_str::<PlanReport>(report_json)
        .ok()?
        .worst_violation()
}
