//! Bus <-> page. Each forwarded channel has a thread that turns its typed messages into one JSON
//! text per message (`{"channel", "type", "msg"}`; a plan also carries `digest`, the content
//! digest an approval must name, and `report`, its parsed `report_json`) and broadcasts it to every
//! WebSocket; the latest message per channel (per service for heartbeats, the last plans) is kept
//! so that a page that connects later starts from the current picture.
//!
//! The page's actions come back as [`Action`]s and leave as the bus messages the command line
//! sends (`apprentice_service::operator`), from sender `console`, so they land in the session log
//! like any operator's. An approval is checked here first: the plan must be one this console has
//! seen, the digest must be that plan's, and a plan that is not solved needs `override_unsolved`.
use apprentice_lcm::{Channel, Lcm, Message, RecvError};
use apprentice_lcmtypes::apprentice::{
    exec_control_t, gripper_command_t, kb_demo_t, kb_fetch_task_t, kb_learn_entry_t,
    kb_learn_task_t, kb_query_t, plan_request_t, plan_t, request_header_t, sequencer_command_t,
    sim_reset_t,
};
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_lcmtypes::channels;
use apprentice_service::{operator, Clock, RequestIds, ServiceStats, Shutdown};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// Plans kept for approval checks and for pages that connect later.
pub const KEPT_PLANS: usize = 32;
/// Largest nudge, m per axis (a typo must not send the hand across the table).
pub const MAX_NUDGE_M: f64 = 0.25;
/// Largest nudge rotation, rad per axis (the sequencer refuses more than 0.5 rad in all).
pub const MAX_NUDGE_RAD: f64 = 0.5;

/// What the page may ask for.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(tag = "action", rename_all = "snake_case", deny_unknown_fields)]
pub enum Action {
    Approve {
        plan_id: String,
        digest: String,
        #[serde(default)]
        override_unsolved: bool,
    },
    Reject {
        plan_id: String,
    },
    Stop,
    Pause,
    Resume,
    ClearStop,
    /// start | retry | skip | abort
    Sequencer {
        command: String,
    },
    /// Move `effector` by `displacement` (m) and turn it by `rotation` (a rotation vector,
    /// rad: roll, pitch, yaw about the axes of `frame`, the robot's base or the hand's tool
    /// frame): the sequencer plans the nudge.
    Nudge {
        effector: String,
        displacement: [f64; 3],
        #[serde(default)]
        rotation: [f64; 3],
        #[serde(default)]
        frame: NudgeFrame,
    },
    /// Ask the KB for the learned task model `name` (KB_TASK_FETCH; the answer comes on
    /// KB_TASK_MODEL, or ERROR_REPLY with the request id).
    FetchTask {
        name: String,
    },
    /// Teach mode: move `effector` by `displacement` (m) and turn it by `rotation` (rad) in
    /// `frame`: a plan request from the measured state (PLAN_REQUEST), previewed and approved
    /// like any plan.
    TeachMove {
        effector: String,
        displacement: [f64; 3],
        #[serde(default)]
        rotation: [f64; 3],
        #[serde(default)]
        frame: NudgeFrame,
        /// Free the joints the hand shares with the other hands (a torso) as well.
        #[serde(default)]
        shared: bool,
    },
    /// Teach mode: open or close the gripper of `effector` (a role or an end-effector name):
    /// GRIPPER_REQUEST to the executor, which forwards it to the robot unless stopped or paused
    /// (its refusal comes back on ERROR_REPLY with the request id).
    TeachGripper {
        effector: String,
        close: bool,
    },
    /// Teach mode: mark a keyframe (every hand's pose, `grippers[role]` = "open" | "closed",
    /// default open; every perceived object's pose); a hand not in the state given is then
    /// opened or closed (GRIPPER_REQUEST, as [`Action::TeachGripper`]).
    TeachMark {
        #[serde(default)]
        grippers: BTreeMap<String, String>,
    },
    /// Teach mode: forget the last keyframe.
    TeachUndo,
    /// Teach mode: forget every keyframe.
    TeachClear,
    /// Teach mode: send the marked keyframes to the KB as one demonstration (KB_DEMO); they are
    /// kept until the KB has stored it (the page clears them then).
    TeachSend {
        demo: crate::teach::DemoSpec,
    },
    /// Learn (or relearn) the KB entry (object type, mode) from its stored demos
    /// (KB_LEARN_ENTRY); the entry comes back on KB_REPLY.
    KbLearnEntry {
        object_type: String,
        mode: String,
        #[serde(default)]
        seed: i64,
    },
    /// Learn a task model from one stored demo (KB_TASK_LEARN); it comes back on KB_TASK_MODEL.
    KbLearnTask {
        demo_id: String,
        #[serde(default)]
        task_name: String,
    },
    /// List (or fetch, for entries) stored items: kind demo | entry | task (KB_QUERY).
    KbQuery {
        kind: String,
        #[serde(default)]
        filter: String,
    },
    /// Start the learned task `name` (TASK_START: `apprentice up` starts the sequencer for it).
    StartTask {
        name: String,
    },
    /// Put the simulated scene back as it started (SIM_RESET, objects not randomised), and the
    /// robot too (nominal posture, grippers open) unless `keep_robot`: after a demonstration
    /// moved the objects. A simulator only; a real robot's world is put back by hand.
    SimReset {
        #[serde(default)]
        keep_robot: bool,
    },
}

/// The frame a nudge's axes are in.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum NudgeFrame {
    /// The robot's base frame.
    #[default]
    Base,
    /// The end effector's tool frame, as it stands when the sequencer plans the nudge.
    Tool,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ActionError {
    #[error("unknown plan {0}: this console has not seen it on PLAN")]
    UnknownPlan(String),
    #[error("plan {plan_id}: the digest {given} is not the previewed plan's ({expected})")]
    DigestMismatch {
        plan_id: String,
        given: String,
        expected: String,
    },
    #[error(
        "plan {plan_id} is not solved (status {status}: {name}): approving it needs the explicit override"
    )]
    NotSolved {
        plan_id: String,
        status: i8,
        name: &'static str,
    },
    #[error("sequencer command {0:?}: one of start, retry, skip, abort")]
    BadSequencerCommand(String),
    #[error("nudge: {0}")]
    BadNudge(String),
    #[error("fetch_task: no task name given")]
    NoTaskName,
    #[error("teach: {0}")]
    Teach(#[from] crate::teach::TeachError),
    #[error("teach mode needs the robot model (this console was started without one)")]
    NoTeacher,
    #[error("kb: {0}")]
    BadKbRequest(String),
    #[error("not sent: {0}")]
    Bus(String),
}

pub fn plan_status_name(s: i8) -> &'static str {
    match s {
        plan_t::STATUS_SOLVED => "solved",
        plan_t::STATUS_INFEASIBLE => "infeasible",
        plan_t::STATUS_ITERATION_LIMIT => "iteration limit",
        plan_t::STATUS_TIMEOUT => "timeout",
        _ => "unknown",
    }
}

#[derive(Debug, Clone)]
struct KnownPlan {
    plan_id: String,
    digest: String,
    status: i8,
}

#[derive(Default)]
struct Snapshot {
    latest: BTreeMap<String, Arc<str>>,
    plans: VecDeque<(KnownPlan, Arc<str>)>,
}

/// The bus side of the console.
pub struct Bridge {
    lcm: Lcm,
    tx: broadcast::Sender<Arc<str>>,
    snapshot: Mutex<Snapshot>,
    ids: RequestIds,
    clock: Arc<dyn Clock>,
    stats: Arc<ServiceStats>,
    operator: String,
    robot: Value,
    teacher: Option<Mutex<crate::teach::Teacher>>,
}

impl Bridge {
    /// `robot`: what `/api/robot` serves (name, URDF, end effectors).
    pub fn new(
        lcm: Lcm,
        clock: Arc<dyn Clock>,
        stats: Arc<ServiceStats>,
        operator: &str,
        robot: Value,
    ) -> Arc<Bridge> {
        Self::with_teacher(lcm, clock, stats, operator, robot, None)
    }

    /// [`Self::new`] with teach mode: `model` records keyframes and plans teach moves.
    pub fn with_teacher(
        lcm: Lcm,
        clock: Arc<dyn Clock>,
        stats: Arc<ServiceStats>,
        operator: &str,
        robot: Value,
        model: Option<apprentice_robot::Robot>,
    ) -> Arc<Bridge> {
        let (tx, _) = broadcast::channel(4096);
        Arc::new(Bridge {
            lcm,
            tx,
            snapshot: Mutex::new(Snapshot::default()),
            ids: RequestIds::new(crate::SERVICE),
            clock,
            stats,
            operator: operator.into(),
            robot,
            teacher: model.map(|m| Mutex::new(crate::teach::Teacher::new(m))),
        })
    }

    pub fn robot(&self) -> &Value {
        &self.robot
    }

    /// Every message from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<str>> {
        self.tx.subscribe()
    }

    /// The latest message per channel (and per service for heartbeats), then the kept plans
    /// oldest first.
    pub fn snapshot(&self) -> Vec<Arc<str>> {
        let s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
        s.latest
            .values()
            .cloned()
            .chain(s.plans.iter().map(|(_, t)| t.clone()))
            .collect()
    }

    fn emit(&self, key: Option<String>, text: String) {
        let text: Arc<str> = text.into();
        if let Some(k) = key {
            self.snapshot
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .latest
                .insert(k, text.clone());
        }
        self.stats.count_out();
        // No page connected is not an error.
        let _ = self.tx.send(text);
    }

    /// A plan as the page sees it; remembered for approval checks.
    pub fn on_plan(&self, p: &plan_t) {
        let digest = match apprentice_service::plan_digest(p) {
            Ok(d) => d,
            Err(e) => {
                log::warn!("console: plan {} does not encode: {e}", p.plan_id);
                self.stats.count_error();
                return;
            }
        };
        let report = serde_json::from_str::<Value>(&p.report_json).unwrap_or(Value::Null);
        let text: Arc<str> = envelope(
            channels::PLAN,
            p,
            &[
                ("digest", Value::String(digest.clone())),
                (
                    "status_name",
                    Value::String(plan_status_name(p.status).into()),
                ),
                ("report", report),
            ],
        )
        .into();
        {
            let mut s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
            s.plans.retain(|(k, _)| k.plan_id != p.plan_id);
            s.plans.push_back((
                KnownPlan {
                    plan_id: p.plan_id.clone(),
                    digest,
                    status: p.status,
                },
                text.clone(),
            ));
            while s.plans.len() > KEPT_PLANS {
                s.plans.pop_front();
            }
        }
        self.stats.count_out();
        let _ = self.tx.send(text);
    }

    fn known_plan(&self, id: &str) -> Option<KnownPlan> {
        let s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
        s.plans
            .iter()
            .rev()
            .find(|(k, _)| k.plan_id == id)
            .map(|(k, _)| k.clone())
    }

    /// A new request header of this console (5 s timeout).
    fn header(&self) -> request_header_t {
        operator::header(
            &*self.clock,
            &self.ids,
            crate::SERVICE,
            Duration::from_secs(5),
        )
    }

    /// Check and publish an action; returns the request id it was sent with.
    pub fn act(&self, a: &Action) -> Result<String, ActionError> {
        self.stats.count_in();
        let h = self.header();
        let id = h.request_id.clone();
        let bus = |e: apprentice_lcm::LcmError| ActionError::Bus(e.to_string());
        match a {
            Action::Stop => self
                .lcm
                .publish_on(
                    channels::EXEC_CONTROL,
                    &operator::control(h, exec_control_t::STOP),
                )
                .map_err(bus)?,
            Action::Pause | Action::Resume | Action::ClearStop => {
                let c = match a {
                    Action::Pause => exec_control_t::PAUSE,
                    Action::Resume => exec_control_t::RESUME,
                    _ => exec_control_t::CLEAR_STOP,
                };
                self.lcm
                    .publish_on(channels::EXEC_CONTROL, &operator::control(h, c))
                    .map_err(bus)?
            }
            Action::Approve {
                plan_id,
                digest,
                override_unsolved,
            } => {
                let k = self
                    .known_plan(plan_id)
                    .ok_or_else(|| ActionError::UnknownPlan(plan_id.clone()))?;
                if &k.digest != digest {
                    return Err(ActionError::DigestMismatch {
                        plan_id: plan_id.clone(),
                        given: digest.clone(),
                        expected: k.digest,
                    });
                }
                if k.status != plan_t::STATUS_SOLVED && !override_unsolved {
                    return Err(ActionError::NotSolved {
                        plan_id: plan_id.clone(),
                        status: k.status,
                        name: plan_status_name(k.status),
                    });
                }
                let m = operator::approval(h, plan_id, digest, true, &self.operator);
                self.lcm
                    .publish_on(channels::PLAN_APPROVAL, &m)
                    .map_err(bus)?
            }
            Action::Reject { plan_id } => {
                let m = operator::approval(h, plan_id, "", false, &self.operator);
                self.lcm
                    .publish_on(channels::PLAN_APPROVAL, &m)
                    .map_err(bus)?
            }
            Action::Sequencer { command } => {
                let c = match command.as_str() {
                    "start" => sequencer_command_t::START,
                    "retry" => sequencer_command_t::RETRY,
                    "skip" => sequencer_command_t::SKIP,
                    "abort" => sequencer_command_t::ABORT,
                    _ => return Err(ActionError::BadSequencerCommand(command.clone())),
                };
                self.lcm
                    .publish_on(
                        channels::SEQUENCER_COMMAND,
                        &operator::sequencer(h, c, "", [0.0; 3]),
                    )
                    .map_err(bus)?
            }
            Action::Nudge {
                effector,
                displacement,
                rotation,
                frame,
            } => {
                if effector.is_empty() {
                    return Err(ActionError::BadNudge("no end effector named".into()));
                }
                if let Some(d) = displacement
                    .iter()
                    .find(|d| !d.is_finite() || d.abs() > MAX_NUDGE_M)
                {
                    return Err(ActionError::BadNudge(format!(
                        "displacement {d} m: each axis finite and at most {MAX_NUDGE_M} m"
                    )));
                }
                if let Some(r) = rotation
                    .iter()
                    .find(|r| !r.is_finite() || r.abs() > MAX_NUDGE_RAD)
                {
                    return Err(ActionError::BadNudge(format!(
                        "rotation {r} rad: each axis finite and at most {MAX_NUDGE_RAD} rad"
                    )));
                }
                let frame = match frame {
                    NudgeFrame::Base => sequencer_command_t::FRAME_BASE,
                    NudgeFrame::Tool => sequencer_command_t::FRAME_TOOL,
                };
                self.lcm
                    .publish_on(
                        channels::SEQUENCER_COMMAND,
                        &operator::nudge(h, effector, *displacement, *rotation, frame),
                    )
                    .map_err(bus)?
            }
            Action::TeachMove {
                effector,
                displacement,
                rotation,
                frame,
                shared,
            } => {
                let req = self.teacher()?.move_request(
                    effector,
                    *displacement,
                    *rotation,
                    *frame == NudgeFrame::Tool,
                    *shared,
                )?;
                let json = serde_json::to_string(&req)
                    .map_err(|e| ActionError::Bus(format!("request JSON: {e}")))?;
                self.lcm
                    .publish_on(
                        channels::PLAN_REQUEST,
                        &plan_request_t {
                            header: h,
                            robot: req.robot.clone(),
                            request_json: json,
                        },
                    )
                    .map_err(bus)?
            }
            Action::TeachGripper { effector, close } => {
                let (name, role) = self.teacher()?.gripper_target(effector)?;
                self.grip(h, &role, &name, *close)?;
                self.emit_teach();
            }
            Action::TeachMark { grippers } => {
                let now = self.clock.now_utime();
                let changes = {
                    let mut t = self.teacher()?;
                    t.mark(now, grippers)?;
                    t.grip_changes(grippers)
                };
                // the keyframe is recorded: now the grips it asks for
                let mut first = Some(h);
                for (role, name, close) in changes {
                    let h = first.take().unwrap_or_else(|| self.header());
                    if let Err(e) = self.grip(h, &role, &name, close) {
                        self.emit_teach();
                        return Err(e);
                    }
                }
                self.emit_teach();
            }
            Action::TeachUndo => {
                self.teacher()?.undo();
                self.emit_teach();
            }
            Action::TeachClear => {
                self.teacher()?.clear();
                self.emit_teach();
            }
            Action::TeachSend { demo } => {
                let d = self.teacher()?.demonstration(demo)?;
                let json = d.to_json().map_err(|e| {
                    ActionError::Teach(crate::teach::TeachError::BadDemo(e.to_string()))
                })?;
                self.lcm
                    .publish_on(
                        channels::KB_DEMO,
                        &kb_demo_t {
                            header: h,
                            demo_json: json,
                        },
                    )
                    .map_err(bus)?
            }
            Action::KbLearnEntry {
                object_type,
                mode,
                seed,
            } => {
                if object_type.trim().is_empty() || mode.trim().is_empty() {
                    return Err(ActionError::BadKbRequest(
                        "learn an entry: name its object type and mode".into(),
                    ));
                }
                self.lcm
                    .publish_on(
                        channels::KB_LEARN_ENTRY,
                        &kb_learn_entry_t {
                            header: h,
                            object_type: object_type.clone(),
                            mode: mode.clone(),
                            seed: *seed,
                        },
                    )
                    .map_err(bus)?
            }
            Action::KbLearnTask { demo_id, task_name } => {
                if demo_id.trim().is_empty() {
                    return Err(ActionError::BadKbRequest(
                        "learn a task: name the stored demo to learn it from".into(),
                    ));
                }
                self.lcm
                    .publish_on(
                        channels::KB_TASK_LEARN,
                        &kb_learn_task_t {
                            header: h,
                            demo_id: demo_id.clone(),
                            task_name: task_name.clone(),
                        },
                    )
                    .map_err(bus)?
            }
            Action::KbQuery { kind, filter } => {
                let kind = match kind.as_str() {
                    "demo" => kb_query_t::KIND_DEMO,
                    "entry" => kb_query_t::KIND_ENTRY,
                    "task" => kb_query_t::KIND_TASK,
                    k => {
                        return Err(ActionError::BadKbRequest(format!(
                            "kind {k:?}: one of demo, entry, task"
                        )))
                    }
                };
                self.lcm
                    .publish_on(
                        channels::KB_QUERY,
                        &kb_query_t {
                            header: h,
                            kind,
                            filter: filter.clone(),
                        },
                    )
                    .map_err(bus)?
            }
            Action::StartTask { name } => {
                if name.trim().is_empty() {
                    return Err(ActionError::NoTaskName);
                }
                self.lcm
                    .publish_on(
                        channels::TASK_START,
                        &kb_fetch_task_t {
                            header: h,
                            task_name: name.clone(),
                        },
                    )
                    .map_err(bus)?
            }
            Action::SimReset { keep_robot } => self
                .lcm
                .publish_on(
                    channels::SIM_RESET,
                    &sim_reset_t {
                        header: h,
                        randomize: false,
                        seed: 0,
                        reset_robot: !keep_robot,
                    },
                )
                .map_err(bus)?,
            Action::FetchTask { name } => {
                if name.trim().is_empty() {
                    return Err(ActionError::NoTaskName);
                }
                self.lcm
                    .publish_on(
                        channels::KB_TASK_FETCH,
                        &kb_fetch_task_t {
                            header: h,
                            task_name: name.clone(),
                        },
                    )
                    .map_err(bus)?
            }
        }
        self.stats.count_out();
        Ok(id)
    }

    fn teacher(&self) -> Result<std::sync::MutexGuard<'_, crate::teach::Teacher>, ActionError> {
        self.teacher
            .as_ref()
            .map(|t| t.lock().unwrap_or_else(|p| p.into_inner()))
            .ok_or(ActionError::NoTeacher)
    }

    /// A GRIPPER_REQUEST from the console with `h`, remembered for the page.
    fn grip(
        &self,
        h: request_header_t,
        role: &str,
        effector: &str,
        close: bool,
    ) -> Result<(), ActionError> {
        let id = h.request_id.clone();
        self.lcm
            .publish_on(
                channels::GRIPPER_REQUEST,
                &operator::gripper(h, effector, close),
            )
            .map_err(|e| ActionError::Bus(e.to_string()))?;
        self.teacher()?.sent_grip(&id, role, effector, close);
        Ok(())
    }

    /// The teach session as the page sees it (`TEACH`): the roles, the marked keyframes, each
    /// hand's gripper as the executor last commanded it and the gripper requests sent.
    fn emit_teach(&self) {
        let Ok(t) = self.teacher() else { return };
        let msg = json!({
            "roles": t.roles(),
            "keyframes": t.keyframes(),
            "grippers": t.grippers(),
            "grip_requests": t.grip_requests().collect::<Vec<_>>(),
        });
        drop(t);
        let text = json!({"channel": "TEACH", "type": "console.teach", "msg": msg});
        self.emit(Some("TEACH".into()), text.to_string());
    }

    /// Start the forwarding threads; they end when `shutdown` is requested.
    pub fn start(self: &Arc<Self>, shutdown: &Shutdown) -> Result<(), apprentice_lcm::LcmError> {
        let ms = Duration::from_millis;
        if self.teacher.is_some() {
            self.emit_teach();
            // every robot state and object list, for the keyframes and teach moves
            let states = self.lcm.subscribe_on(channels::ROBOT_STATE, 100)?;
            let objects = self.lcm.subscribe_on(channels::OBJECT_POSES, 100)?;
            // what the executor forwarded to the grippers (the console's and the sequencer's)
            let grips = self.lcm.subscribe_on(channels::GRIPPER_COMMAND, 100)?;
            let me = self.clone();
            let sd = shutdown.clone();
            spawn("console-teach", move || {
                while !sd.requested() {
                    let mut got = false;
                    while let Ok(m) = states.recv_timeout(Duration::ZERO) {
                        got = true;
                        if let Ok(mut t) = me.teacher() {
                            t.on_state(m.msg);
                        }
                    }
                    while let Ok(m) = objects.recv_timeout(Duration::ZERO) {
                        got = true;
                        if let Ok(mut t) = me.teacher() {
                            t.on_objects(m.msg);
                        }
                    }
                    let mut gripped = false;
                    while let Ok(m) = grips.recv_timeout(Duration::ZERO) {
                        got = true;
                        gripped = true;
                        if let Ok(mut t) = me.teacher() {
                            t.on_gripper_command(&m.msg);
                        }
                    }
                    if gripped {
                        me.emit_teach();
                    }
                    if !got {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            });
        }
        // the KB's answers to the page's queries, learns and demos (by request id)
        self.forward(channels::KB_REPLY, ms(0), shutdown, |_| None)?;
        self.forward(channels::ROBOT_STATE, ms(50), shutdown, |_| {
            Some("EST_ROBOT_STATE".into())
        })?;
        self.forward(channels::OBJECT_POSES, ms(100), shutdown, |_| {
            Some("OBJECT_POSES".into())
        })?;
        self.forward(channels::SIM_SCENE_STATE, ms(100), shutdown, |_| {
            Some("SIM_SCENE_STATE".into())
        })?;
        self.forward(channels::SIM_CLOCK, ms(100), shutdown, |_| {
            Some("SIM_CLOCK".into())
        })?;
        self.forward(channels::EXEC_STATUS, ms(0), shutdown, |_| {
            Some("EXEC_STATUS".into())
        })?;
        self.forward(channels::HEARTBEAT, ms(0), shutdown, |h| {
            Some(format!("HEARTBEAT/{}", h.service))
        })?;
        self.forward(channels::TASK_STEP, ms(0), shutdown, |_| {
            Some("TASK_STEP".into())
        })?;
        self.forward(channels::TASK_STATUS, ms(0), shutdown, |_| {
            Some("TASK_STATUS".into())
        })?;
        // The learned task models the KB serves (the sequencer fetches its model at start):
        // the task panel names each step from them.
        self.forward(channels::KB_TASK_MODEL, ms(0), shutdown, |m| {
            Some(format!("KB_TASK_MODEL/{}", m.name))
        })?;
        self.forward(channels::TAG_DETECTIONS, ms(100), shutdown, |_| {
            Some("TAG_DETECTIONS".into())
        })?;
        // Camera images at most 1 a second, pixels as base64 (a JSON array of numbers would be
        // ~4x larger).
        self.forward_as(
            channels::CAMERA_IMAGE,
            ms(1000),
            shutdown,
            |_| Some("CAMERA_IMAGE".into()),
            camera_json,
        )?;
        self.forward(channels::ERROR_REPLY, ms(0), shutdown, |_| None)?;
        self.forward(channels::PLAN_REQUEST, ms(0), shutdown, |_| None)?;
        self.forward(channels::PLAN_APPROVAL, ms(0), shutdown, |_| None)?;
        self.forward(channels::SEQUENCER_COMMAND, ms(0), shutdown, |_| None)?;
        self.forward(channels::GRIPPER_REQUEST, ms(0), shutdown, |_| None)?;
        // (without the command signature: the page has no use for it)
        self.forward_as(
            channels::GRIPPER_COMMAND,
            ms(0),
            shutdown,
            |c| Some(format!("GRIPPER_COMMAND/{}", c.effector)),
            |ch, c| {
                let unsigned = gripper_command_t {
                    auth_counter: 0,
                    auth_tag: String::new(),
                    ..c.clone()
                };
                envelope(ch, &unsigned, &[])
            },
        )?;
        // Every channel's rate, once a second.
        let all = self.lcm.subscribe_raw(".*", 20_000)?;
        let me = self.clone();
        let sd = shutdown.clone();
        spawn("console-rates", move || {
            let mut meter = crate::rates::RateMeter::new(Duration::from_secs(2));
            let t0 = Instant::now();
            let mut last = Instant::now();
            while !sd.requested() {
                match all.recv_timeout(Duration::from_millis(100)) {
                    Ok(m) => meter.add(&m.channel, m.data.len(), t0.elapsed().as_micros() as i64),
                    Err(RecvError::Timeout) => {}
                    Err(_) => break,
                }
                if last.elapsed() >= Duration::from_secs(1) {
                    last = Instant::now();
                    let mut r = meter.report(t0.elapsed().as_micros() as i64);
                    r["dropped"] = all.dropped().into();
                    let text =
                        json!({"channel": "CONSOLE_RATES", "type": "console.rates", "msg": r});
                    me.emit(Some("CONSOLE_RATES".into()), text.to_string());
                }
            }
        });
        let plans = self.lcm.subscribe_on(channels::PLAN, 100)?;
        let me = self.clone();
        let sd = shutdown.clone();
        spawn("console-PLAN", move || {
            while !sd.requested() {
                match plans.recv_timeout(Duration::from_millis(100)) {
                    Ok(m) => {
                        me.stats.count_in();
                        me.on_plan(&m.msg);
                    }
                    Err(RecvError::Timeout) => {}
                    Err(_) => break,
                }
            }
        });
        Ok(())
    }

    /// Forward `ch`: at most one message per `min_period` (the newest wins; a quiet channel's
    /// last message always goes out), kept in the snapshot under `key`.
    fn forward<T>(
        self: &Arc<Self>,
        ch: Channel<T>,
        min_period: Duration,
        shutdown: &Shutdown,
        key: fn(&T) -> Option<String>,
    ) -> Result<(), apprentice_lcm::LcmError>
    where
        T: Message + Serialize + Send + 'static,
    {
        self.forward_as(ch, min_period, shutdown, key, |ch, m| envelope(ch, m, &[]))
    }

    /// [`Self::forward`] with its own JSON rendering.
    fn forward_as<T>(
        self: &Arc<Self>,
        ch: Channel<T>,
        min_period: Duration,
        shutdown: &Shutdown,
        key: fn(&T) -> Option<String>,
        render: fn(Channel<T>, &T) -> String,
    ) -> Result<(), apprentice_lcm::LcmError>
    where
        T: Message + Send + 'static,
    {
        let sub = self.lcm.subscribe_on(ch, 1000)?;
        let me = self.clone();
        let sd = shutdown.clone();
        spawn(&format!("console-{}", ch.name()), move || {
            let mut last_sent = Instant::now() - Duration::from_secs(3600);
            let mut pending: Option<T> = None;
            while !sd.requested() {
                let wait = if pending.is_some() {
                    min_period.saturating_sub(last_sent.elapsed())
                } else {
                    Duration::from_millis(100)
                };
                match sub.recv_timeout(wait) {
                    Ok(m) => {
                        me.stats.count_in();
                        pending = Some(m.msg);
                    }
                    Err(RecvError::Timeout) => {}
                    Err(_) => break,
                }
                if last_sent.elapsed() >= min_period {
                    if let Some(msg) = pending.take() {
                        me.emit(key(&msg), render(ch, &msg));
                        last_sent = Instant::now();
                    }
                }
            }
        });
        Ok(())
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) {
    if let Err(e) = std::thread::Builder::new().name(name.into()).spawn(f) {
        log::error!("console: thread {name} not started: {e}");
    }
}

/// `{"channel", "type", "msg", ...extra}` as one line of JSON.
pub fn envelope<T: Message + Serialize>(
    ch: Channel<T>,
    msg: &T,
    extra: &[(&str, Value)],
) -> String {
    let mut v = json!({
        "channel": ch.name(),
        "type": ch.type_name(),
        "msg": serde_json::to_value(msg).unwrap_or(Value::Null),
    });
    if let Value::Object(o) = &mut v {
        for (k, x) in extra {
            o.insert((*k).into(), x.clone());
        }
    }
    v.to_string()
}

/// A camera image for the page: its header fields, the pixel format's name and the bytes as
/// base64 (`data_b64`).
pub fn camera_json(ch: Channel<image_t>, m: &image_t) -> String {
    use base64::Engine;
    let format = match m.pixelformat {
        image_t::PIXEL_FORMAT_GRAY => "gray",
        image_t::PIXEL_FORMAT_RGB => "rgb",
        image_t::PIXEL_FORMAT_BGR => "bgr",
        image_t::PIXEL_FORMAT_RGBA => "rgba",
        image_t::PIXEL_FORMAT_BGRA => "bgra",
        image_t::PIXEL_FORMAT_MJPEG => "mjpeg",
        _ => "unsupported",
    };
    json!({
        "channel": ch.name(),
        "type": ch.type_name(),
        "msg": {
            "utime": m.utime, "width": m.width, "height": m.height,
            "row_stride": m.row_stride, "size": m.size,
        },
        "format": format,
        "data_b64": base64::engine::general_purpose::STANDARD.encode(&m.data),
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_image_travels_as_base64_with_its_format() {
        let m = image_t {
            utime: 7,
            width: 2,
            height: 1,
            row_stride: 2,
            pixelformat: image_t::PIXEL_FORMAT_GRAY,
            size: 2,
            data: vec![0, 255],
            ..Default::default()
        };
        let v: Value = serde_json::from_str(&camera_json(channels::CAMERA_IMAGE, &m)).unwrap();
        assert_eq!(v["format"], "gray");
        assert_eq!(v["data_b64"], "AP8=");
        assert_eq!(v["msg"]["width"], 2);
        assert_eq!(v["channel"], "CAMERA_IMAGE");
        let yuv = image_t {
            pixelformat: image_t::PIXEL_FORMAT_UYVY,
            ..m
        };
        let v: Value = serde_json::from_str(&camera_json(channels::CAMERA_IMAGE, &yuv)).unwrap();
        assert_eq!(v["format"], "unsupported");
    }
}
