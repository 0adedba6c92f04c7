//! The executor: the only process that commands the robot.
//!
//! [`Executor`] is pure logic driven by messages and a clock (`now` in microseconds), so tests
//! and log replays run it without a bus: plans arrive with [`Executor::on_plan`], robot states
//! with [`Executor::on_robot_state`], approvals and controls with [`Executor::on_approval`] /
//! [`Executor::on_control`]; [`Executor::tick`] (called at the command rate) returns the joint
//! command to publish and the status. [`service::run`] is the loop of the binary.
//!
//! A plan runs only after an approval that names its plan id and its content digest
//! ([`apprentice_service::plan_digest`]: SHA-256 of the plan as encoded on the wire, the bytes the
//! preview showed). A plan republished under an id the executor holds or has run, with other
//! content, is refused ([`Executor::on_plan`]) and the first one kept, so an approval cannot run
//! something other than what was previewed. A plan is refused when unknown, not
//! solved, for another robot, stale (the robot moved from the plan's start beyond
//! [`ExecConfig::stale_tolerance`]), outside joint limits, faster than the joint velocity
//! limits, while another plan runs (a paused plan gives way to a newly approved one), or during
//! a stop (which [`Executor::with_stop_latch`] makes durable across restarts). Execution follows the plan's knot times
//! with linear interpolation, tracks the measured joints, and finishes DONE when the robot is
//! within [`ExecConfig::goal_tolerance`] of the last knot, FAILED when it does not get there
//! within [`ExecConfig::settle_timeout_s`].
//!
//! Plans start at the measured state (that is what staleness is checked against), but the
//! controller's setpoint is not the measured state when the arm tracks with an error: commanding
//! the measured joints would step the setpoint by that error at every plan's first knot (an arm
//! that sags 1 cm sags another centimetre; a cylinder held in a bore is pushed into the wall at
//! the start of its extraction). So each plan is streamed relative to the executor's own last
//! command: knot `q_k` is commanded as `q_k + (c - q_0)`, `c` the last command of that joint,
//! `q_0` the measured start; the offset is held for the whole plan (see
//! [`ExecConfig::max_hold_offset`]). Where the error changes along a long motion the arm still
//! drifts by the change, which is what the keyframe checks and the operator are for.
//!
//! Grippers go through the executor too: a GRIPPER_REQUEST becomes the GRIPPER_COMMAND the
//! driver obeys only through [`Executor::on_gripper_request`], which refuses it while stopped or
//! paused ([`GripperRefusal`], counted), so a latched STOP holds the fingers as well as the arm.

pub mod latch;
pub mod reactive;
pub mod service;

use apprentice_contract::PlanReport;
use apprentice_lcmtypes::apprentice::{
    exec_control_t, exec_status_t, gripper_command_t, gripper_request_t, joint_command_t, plan_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use std::collections::{HashMap, VecDeque};

/// Tolerances and rates. Defaults in parentheses.
#[derive(Debug, Clone)]
pub struct ExecConfig {
    /// Largest |plan start - measured| per joint for a plan to be fresh (0.02 rad or m).
    pub stale_tolerance: f64,
    /// Per-joint distance to the last knot that counts as arrived (0.01 rad or m).
    pub goal_tolerance: f64,
    /// Time after the plan's end to arrive before FAILED (2 s).
    pub settle_timeout_s: f64,
    /// Margin on joint position limits (1e-6) and velocity limits (factor 1.0 = the limit).
    pub limit_margin: f64,
    pub velocity_factor: f64,
    /// Plans remembered for approval (32).
    pub max_plans: usize,
    /// Bytes (their wire encoding) of the plans remembered for approval, together (64 MiB): the
    /// oldest are dropped to stay within it, and a plan larger than it alone is refused.
    pub max_plan_bytes: usize,
    /// Largest per-joint |last command - measured| (rad or m) held as the controller's offset
    /// for a new plan (0.1). Beyond it (the robot was moved or reset behind the executor's back)
    /// the plan is commanded as planned. 0 disables offsets.
    pub max_hold_offset: f64,
    /// Per-joint bound on |setpoint - measured| while a plan runs (rad or m): beyond it the plan
    /// is aborted ([`Fault::Tracking`]) and the robot held where it is measured. 0 (the default)
    /// takes each joint's velocity limit x [`ExecConfig::tracking_horizon_s`].
    pub tracking_bound: f64,
    /// Seconds of motion at the velocity limit that make the default tracking bound (0.25: 0.37
    /// rad for the iiwa14's first joint, 0.25 rad for the dual arm's torso).
    pub tracking_horizon_s: f64,
    /// Two consecutive robot states are inconsistent (a jump: a spoofed state, a restarted
    /// driver) when a joint moved more than its velocity limit x `jump_factor` x their time
    /// difference (the states' utimes) + `jump_slack`, or when time went backwards (1.5, 0.05).
    pub jump_factor: f64,
    pub jump_slack: f64,
    /// Robot states must keep arriving: none for this long (executor clock) while a plan runs, or
    /// none newer than the approval within it, aborts the plan (0.5 s).
    pub state_timeout_s: f64,
    /// A plan is neither approved nor started while a jump arrived within this many seconds
    /// (executor clock) before: the state stream must be consistent, not only its newest state
    /// (a peer publishing robot states beside the driver makes them alternate) (0.03 s: three
    /// states at 100 Hz; a reset while idle is one jump, over once the window has passed).
    pub consistency_s: f64,
    /// The service name of the robot's driver in heartbeats ("sim"): a new heartbeat instance
    /// of it while a plan runs aborts the plan ([`Fault::DriverRestart`]).
    pub driver_service: String,
    /// Run approved plans through the reactive controller ([`reactive`]) instead of streaming
    /// their knots (None, the default: stream).
    pub reactive: Option<reactive::ReactiveConfig>,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig {
            stale_tolerance: 0.02,
            goal_tolerance: 0.01,
            settle_timeout_s: 2.0,
            limit_margin: 1e-6,
            velocity_factor: 1.0,
            max_plans: 32,
            max_plan_bytes: DEFAULT_MAX_PLAN_BYTES,
            max_hold_offset: 0.1,
            tracking_bound: 0.0,
            tracking_horizon_s: 0.25,
            jump_factor: 1.5,
            jump_slack: 0.05,
            state_timeout_s: 0.5,
            consistency_s: 0.03,
            driver_service: "sim".into(),
            reactive: None,
        }
    }
}

/// Why an approval was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("unknown plan '{0}' (not received, or too old)")]
    UnknownPlan(String),
    #[error("plan '{plan}' has status {status}, not SOLVED{}", worst.as_ref().map(|w| format!(" (worst: {w})")).unwrap_or_default())]
    NotSolved {
        plan: String,
        status: i8,
        /// The planner's most violated constraint, from the plan's report.
        worst: Option<String>,
    },
    #[error("plan '{plan}' is for robot '{robot}', this executor drives '{ours}'")]
    WrongRobot {
        plan: String,
        robot: String,
        ours: String,
    },
    #[error("plan '{plan}': joint '{joint}' unknown to robot '{robot}'")]
    UnknownJoint {
        plan: String,
        joint: String,
        robot: String,
    },
    #[error("plan '{plan}' is malformed: {reason}")]
    Malformed { plan: String, reason: String },
    #[error("executor is stopped ({why}): send CLEAR_STOP first")]
    Stopped { why: String },
    #[error("plan '{running}' is executing")]
    Busy { running: String },
    #[error("no robot state received yet")]
    NoRobotState,
    #[error("plan '{plan}' is stale: joint '{joint}' starts at {start:.4} but is at {current:.4} (tolerance {tolerance})")]
    Stale {
        plan: String,
        joint: String,
        start: f64,
        current: f64,
        tolerance: f64,
    },
    #[error("plan '{plan}' leaves joint limits: '{joint}' = {value:.4} at knot {knot}, limits [{lower:.4}, {upper:.4}]")]
    OutsideLimits {
        plan: String,
        joint: String,
        knot: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("plan '{plan}' is too fast: '{joint}' needs {velocity:.4}/s between knots {knot} and {next}, limit {limit:.4}/s")]
    TooFast {
        plan: String,
        joint: String,
        knot: usize,
        next: usize,
        velocity: f64,
        limit: f64,
    },
    #[error(
        "plan '{plan}' not started: the robot state jumped ({jump}): a spoofed or restarted robot"
    )]
    Inconsistent { plan: String, jump: String },
    #[error(
        "plan '{plan}' not started: no robot state newer than the approval within {limit_s} s"
    )]
    NoFreshState { plan: String, limit_s: f64 },
    #[error("plan '{plan}' was rejected by the operator")]
    Rejected { plan: String },
    #[error("approval of plan '{plan}' names no plan digest: an approval must name the digest of the plan it previewed")]
    NoDigest { plan: String },
    #[error("approval of plan '{plan}' names digest {approved}, but the plan held under that id has digest {held}: not the plan that was previewed")]
    DigestMismatch {
        plan: String,
        approved: String,
        held: String,
    },
    #[error("plan '{plan}' cannot run on the reactive controller: {reason}")]
    Reactive { plan: String, reason: String },
}

/// Why a received plan was not kept.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanRefusal {
    #[error("plan '{plan}' republished with other content (digest {new}) under an id already {} with digest {first}: refused, the first plan is kept", if *ran { "approved" } else { "held" })]
    Republished {
        plan: String,
        first: String,
        new: String,
        /// The id was already approved (or rejected): nothing can run under it again.
        ran: bool,
    },
    #[error("plan '{plan}' does not encode: {reason}")]
    Malformed { plan: String, reason: String },
    #[error("plan '{plan}' is {bytes} bytes, more than the {budget}-byte budget for plans awaiting approval (--max-plan-bytes): refused")]
    TooLarge {
        plan: String,
        bytes: usize,
        budget: usize,
    },
}

/// Why a running plan was aborted while the executor watched the robot. The plan ends FAILED
/// with this as its detail. After a tracking fault the moving joints are commanded once to where
/// they are measured (held there); after the others nothing more is commanded (the measured
/// state is not to be trusted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    #[error("tracking fault in plan '{plan}': joint '{joint}' is {error:.4} from its setpoint (bound {bound:.4}); aborted, holding the measured state")]
    Tracking {
        plan: String,
        joint: String,
        error: f64,
        bound: f64,
    },
    #[error("robot state jumped during plan '{plan}' ({jump}): a spoofed or restarted robot; aborted, nothing more commanded")]
    Jump { plan: String, jump: String },
    #[error("robot state stale during plan '{plan}': none for {age_s:.3} s (limit {limit_s} s); aborted, nothing more commanded")]
    StateStale {
        plan: String,
        age_s: f64,
        limit_s: f64,
    },
    #[error("robot driver '{service}' restarted during plan '{plan}' (heartbeat instance '{old}' -> '{new}'); aborted, nothing more commanded")]
    DriverRestart {
        plan: String,
        service: String,
        old: String,
        new: String,
    },
    /// Reactive mode: the measured contact force exceeded the force limit.
    #[error("force limit in plan '{plan}': effector '{effector}' measured {force_n:.1} N, limit {limit_n:.1} N; motion stopped, holding the setpoint")]
    ForceLimit {
        plan: String,
        effector: String,
        force_n: f64,
        limit_n: f64,
    },
    /// Reactive mode: the controller could not compute a tick.
    #[error("controller failed in plan '{plan}': {error}; aborted, holding the setpoint")]
    Controller { plan: String, error: String },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Approved and checked; waiting for a robot state received after the approval (index
    /// greater than `after`) to confirm the start before anything is commanded.
    Starting {
        approved: i64,
        after: u64,
    },
    Running,
    Paused {
        since: i64,
    },
    Settling,
}

struct Execution {
    plan: plan_t,
    /// Robot dof index per plan joint.
    dof: Vec<usize>,
    /// Plan joints that change over the plan: the only ones commanded. A joint the plan holds
    /// keeps the setpoint it has; commanding its measured value instead would add the
    /// controller's error to it again (the other arm walked off with every nudge).
    moving: Vec<usize>,
    /// Per plan joint: added to every knot when commanded (last command - measured start).
    offset: Vec<f64>,
    started: i64,
    /// Time spent paused (us), excluded from plan time.
    paused_us: i64,
    phase: Phase,
    max_tracking: f64,
    /// Reactive mode: the controller running this plan.
    reactive: Option<Box<reactive::ReactiveRun>>,
}

/// Indices of the plan's joints whose value changes between knots.
fn moving_joints(plan: &plan_t) -> Vec<usize> {
    (0..plan.joint_names.len())
        .filter(|&j| {
            let mut vals = plan.q.iter().filter_map(|k| k.get(j));
            let first = vals.next().copied().unwrap_or(0.0);
            vals.any(|v| (v - first).abs() > 1e-12)
        })
        .collect()
}

/// Why a gripper request was not forwarded to the driver (GRIPPER_REQUEST -> GRIPPER_COMMAND).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GripperRefusal {
    #[error("gripper request '{request}' ({effector} {action}) refused: executor is stopped ({why}): send CLEAR_STOP first")]
    Stopped {
        request: String,
        effector: String,
        action: &'static str,
        why: String,
    },
    #[error("gripper request '{request}' ({effector} {action}) refused: plan '{plan}' is paused: RESUME or STOP it first")]
    Paused {
        request: String,
        effector: String,
        action: &'static str,
        plan: String,
    },
    #[error("gripper request '{request}': end effector '{effector}' unknown to robot '{robot}' (known: {known})")]
    UnknownEffector {
        request: String,
        effector: String,
        robot: String,
        known: String,
    },
}

impl GripperRefusal {
    /// A short name of the kind, for counters ("stopped", "paused", "unknown_effector").
    pub fn kind(&self) -> &'static str {
        match self {
            GripperRefusal::Stopped { .. } => "stopped",
            GripperRefusal::Paused { .. } => "paused",
            GripperRefusal::UnknownEffector { .. } => "unknown_effector",
        }
    }
}

/// The default of [`ExecConfig::max_plan_bytes`]: 64 MiB. A plan of 1000 knots for 14 joints
/// encodes to about 120 kB, so this holds the 32 plans of `max_plans` many times over and stops
/// only floods of huge ones.
pub const DEFAULT_MAX_PLAN_BYTES: usize = 64 << 20;

/// How many approved or rejected plan ids the executor remembers, to refuse their republication.
pub const USED_IDS: usize = 4096;

/// The executor's state machine.
pub struct Executor {
    robot: Robot,
    cfg: ExecConfig,
    /// Plans held for approval, with their digests and encoded sizes.
    plans: HashMap<String, (plan_t, String, usize)>,
    order: VecDeque<String>,
    /// Encoded bytes of the plans held, together.
    held_bytes: usize,
    /// Held plans dropped unapproved to make room (count or byte budget).
    plans_dropped: u64,
    /// Plans refused for being larger than the byte budget alone.
    plans_too_large: u64,
    /// Digests of plan ids already approved or rejected (the newest [`USED_IDS`]): an id is used once.
    used: HashMap<String, String>,
    used_order: VecDeque<String>,
    /// Last measured position of every robot coordinate, and when.
    measured: Option<(i64, Vec<f64>)>,
    /// Last commanded position per robot coordinate (None: never commanded).
    commanded: Vec<Option<f64>>,
    current: Option<Execution>,
    /// Why the executor is stopped (None: not stopped).
    stopped: Option<String>,
    /// Where a stop is made durable (None: in memory only).
    latch: Option<latch::StopLatch>,
    /// The last terminal status (DONE, FAILED, REFUSED, ...) to report while idle.
    last: exec_status_t,
    /// Robot states received, and when the last one arrived (executor clock).
    states_seen: u64,
    last_arrival: Option<i64>,
    /// The last state that was inconsistent with its predecessor: its arrival and what jumped.
    last_jump: Option<(i64, String)>,
    /// A hold command to send once after a fault.
    pending_hold: Option<joint_command_t>,
    /// Plans aborted by a fault, and the last fault.
    faults: u64,
    start_refusals: u64,
    last_fault: Option<Fault>,
    /// The driver's heartbeat instance last seen.
    driver_instance: Option<String>,
    /// Reactive mode: the last measured wrist wrench, and counters over all plans.
    wrench: apprentice_lcmtypes::bot_core::force_torque_t,
    reactive_stats: reactive::ReactiveStats,
    /// Logged ticks of reactive plans that ended since the last [`Executor::take_tick_log`].
    finished_tick_log: Vec<reactive::TickRecord>,
    /// Gripper requests forwarded, refused, and the last refusal.
    grippers_forwarded: u64,
    grippers_refused: u64,
    last_gripper_refusal: Option<GripperRefusal>,
}

fn status(state: i8, plan_id: &str, detail: impl Into<String>) -> exec_status_t {
    exec_status_t {
        state,
        plan_id: plan_id.to_string(),
        detail: detail.into(),
        ..Default::default()
    }
}

impl Executor {
    pub fn new(robot: Robot, cfg: ExecConfig) -> Executor {
        let n = robot.model.dofs().len();
        Executor {
            robot,
            cfg,
            plans: HashMap::new(),
            order: VecDeque::new(),
            held_bytes: 0,
            plans_dropped: 0,
            plans_too_large: 0,
            used: HashMap::new(),
            used_order: VecDeque::new(),
            measured: None,
            commanded: vec![None; n],
            current: None,
            stopped: None,
            latch: None,
            last: status(exec_status_t::STATE_IDLE, "", "idle"),
            states_seen: 0,
            last_arrival: None,
            last_jump: None,
            pending_hold: None,
            faults: 0,
            start_refusals: 0,
            last_fault: None,
            driver_instance: None,
            wrench: Default::default(),
            reactive_stats: Default::default(),
            finished_tick_log: Vec::new(),
            grippers_forwarded: 0,
            grippers_refused: 0,
            last_gripper_refusal: None,
        }
    }

    /// Makes stops durable in `latch`: every STOP is written (and fsynced) there before it is
    /// acknowledged, CLEAR_STOP removes it, and an executor that finds a latched stop (or a latch
    /// file it cannot read) starts stopped, saying why, until an explicit CLEAR_STOP.
    pub fn with_stop_latch(mut self, latch: latch::StopLatch) -> Executor {
        let why = match latch.load() {
            Ok(None) => None,
            Ok(Some(stop)) => Some(format!(
                "{} at utime {}, latched in {} before this executor started",
                stop.reason,
                stop.utime,
                latch.path().display()
            )),
            Err(e) => Some(format!("stop latch unreadable, starting stopped: {e}")),
        };
        if let Some(why) = why {
            log::warn!("executor: starting stopped: {why}");
            self.last = status(exec_status_t::STATE_STOPPED, "", why.clone());
            self.stopped = Some(why);
        }
        self.latch = Some(latch);
        self
    }

    /// Why the executor is stopped, if it is.
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The last measured position of every robot coordinate.
    pub fn measured(&self) -> Option<&[f64]> {
        self.measured.as_ref().map(|(_, q)| q.as_slice())
    }

    /// Remember a plan for a later approval (the newest `max_plans` are kept). The same plan
    /// again is a no-op; other content under an id that is held, or was approved or rejected, is
    /// refused and the first plan kept.
    pub fn on_plan(&mut self, plan: plan_t) -> Result<(), PlanRefusal> {
        if plan.plan_id.trim().is_empty() {
            return Err(PlanRefusal::Malformed {
                plan: plan.plan_id,
                reason: "empty plan id: a plan must be named to be approved".into(),
            });
        }
        let (digest, size) = apprentice_service::plan_digest_and_size(&plan).map_err(|e| {
            PlanRefusal::Malformed {
                plan: plan.plan_id.clone(),
                reason: e.to_string(),
            }
        })?;
        let first = match (self.plans.get(&plan.plan_id), self.used.get(&plan.plan_id)) {
            (Some((_, d, _)), _) => Some((d.clone(), false)),
            (None, Some(d)) => Some((d.clone(), true)),
            (None, None) => None,
        };
        if let Some((first, ran)) = first {
            if first == digest {
                return Ok(());
            }
            return Err(PlanRefusal::Republished {
                plan: plan.plan_id,
                first,
                new: digest,
                ran,
            });
        }
        if size > self.cfg.max_plan_bytes {
            self.plans_too_large += 1;
            return Err(PlanRefusal::TooLarge {
                plan: plan.plan_id,
                bytes: size,
                budget: self.cfg.max_plan_bytes,
            });
        }
        self.order.push_back(plan.plan_id.clone());
        self.plans
            .insert(plan.plan_id.clone(), (plan, digest, size));
        self.held_bytes += size;
        while self.order.len() > self.cfg.max_plans || self.held_bytes > self.cfg.max_plan_bytes {
            let Some(old) = self.order.pop_front() else {
                break;
            };
            if let Some((_, _, n)) = self.plans.remove(&old) {
                self.held_bytes -= n;
                self.plans_dropped += 1;
                log::warn!(
                    "executor: plan '{old}' dropped unapproved to keep within the plan budget"
                );
            }
        }
        Ok(())
    }

    /// Bytes (wire encoding) of the plans held for approval.
    pub fn held_plan_bytes(&self) -> usize {
        self.held_bytes
    }

    /// Plans dropped unapproved to keep within `max_plans` / `max_plan_bytes`, and plans refused
    /// for being larger than `max_plan_bytes` alone.
    pub fn plans_dropped(&self) -> (u64, u64) {
        (self.plans_dropped, self.plans_too_large)
    }

    /// The digest of the plan held under `plan_id` (what a preview shows with it).
    pub fn held_digest(&self, plan_id: &str) -> Option<&str> {
        self.plans.get(plan_id).map(|(_, d, _)| d.as_str())
    }

    /// Takes the held plan `plan_id` out; its id is used from now on.
    fn take_plan(&mut self, plan_id: &str) {
        if let Some((_, digest, size)) = self.plans.remove(plan_id) {
            self.held_bytes -= size;
            self.order.retain(|id| id != plan_id);
            self.used.insert(plan_id.to_string(), digest);
            self.used_order.push_back(plan_id.to_string());
            while self.used_order.len() > USED_IDS {
                if let Some(old) = self.used_order.pop_front() {
                    self.used.remove(&old);
                }
            }
        }
    }

    /// Record the measured joints and floating base, arrived at the state's own utime (the
    /// lock-step harness, where both clocks are the simulation's). See [`Executor::on_robot_state_at`].
    pub fn on_robot_state(&mut self, rs: &robot_state_t) -> Result<(), String> {
        self.on_robot_state_at(rs, rs.utime)
    }

    /// Record the measured joints and floating base, arrived at `now` (executor clock). Unknown
    /// names are ignored; NaN values are refused. A state inconsistent with the previous one (a
    /// joint faster than its velocity limit allows between their utimes, or time going
    /// backwards) aborts a running plan ([`Fault::Jump`]) and refuses a plan waiting to start.
    /// The first state after an approval confirms the plan's start (or refuses it: stale,
    /// inconsistent) before anything is commanded.
    pub fn on_robot_state_at(&mut self, rs: &robot_state_t, now: i64) -> Result<(), String> {
        if rs.joint_name.len() != rs.joint_position.len()
            || rs.joint_name.len() != rs.num_joints.max(0) as usize
        {
            return Err(format!(
                "robot state with {} names, {} positions, num_joints {}",
                rs.joint_name.len(),
                rs.joint_position.len(),
                rs.num_joints
            ));
        }
        let mut q = match &self.measured {
            Some((_, q)) => q.clone(),
            None => self.robot.nominal.clone(),
        };
        let bad =
            |e: apprentice_robot::NonFinite| format!("robot state: '{}' is {}", e.name, e.value);
        self.robot
            .model
            .set_named(&mut q, &rs.joint_name, &rs.joint_position)
            .map_err(bad)?;
        // A floating base (legged robots) is the state's pose, as bot_core carries it; its
        // rotation must be a unit quaternion within the contract's tolerance (a zero one would
        // leave the previous orientation in place).
        let (t, r) = (&rs.pose.translation, &rs.pose.rotation);
        if self.robot.model.floating_base().is_some() {
            let n = (r.w * r.w + r.x * r.x + r.y * r.y + r.z * r.z).sqrt();
            // (a NaN is refused by name below)
            if (n - 1.0).abs() > apprentice_contract::Quat::NORM_TOLERANCE {
                return Err(format!(
                    "robot state: the base rotation (w, x, y, z) = ({}, {}, {}, {}) is not a unit quaternion (norm {n:e}, tolerance {})",
                    r.w,
                    r.x,
                    r.y,
                    r.z,
                    apprentice_contract::Quat::NORM_TOLERANCE
                ));
            }
        }
        self.robot
            .model
            .set_floating_base(&mut q, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
            .map_err(bad)?;
        // Moved while nothing executes (a simulator reset, a jog from the pendant): the last
        // commands no longer say where the controller's setpoint is.
        if self.current.is_none() {
            if let Some((_, old)) = &self.measured {
                if old
                    .iter()
                    .zip(&q)
                    .any(|(a, b)| (a - b).abs() > self.cfg.stale_tolerance)
                {
                    self.commanded.iter_mut().for_each(|c| *c = None);
                }
            }
        }
        let jump = self
            .measured
            .as_ref()
            .and_then(|(t0, old)| self.jump(*t0, old, rs.utime, &q));
        self.states_seen += 1;
        if let Some(j) = &jump {
            log::warn!("executor: robot state inconsistent with the previous one: {j}");
            self.last_jump = Some((now, j.clone()));
        }
        self.measured = Some((rs.utime, q));
        self.wrench = rs.force_torque.clone();
        self.last_arrival = Some(now);
        let Some(c) = &self.current else {
            return Ok(());
        };
        let plan_id = c.plan.plan_id.clone();
        match c.phase {
            Phase::Starting { approved, after } if self.states_seen > after => {
                let confirmed = self
                    .check_consistent(&plan_id, now)
                    .and_then(|()| self.check_start(&c.plan, &c.dof));
                match confirmed {
                    Ok(()) => {
                        if let Some(c) = self.current.as_mut() {
                            c.phase = Phase::Running;
                            c.started = now.max(approved);
                        }
                    }
                    Err(r) => self.refuse_start(r),
                }
            }
            Phase::Starting { .. } => {}
            _ => {
                if let Some(j) = jump {
                    self.abort(
                        Fault::Jump {
                            plan: plan_id,
                            jump: j,
                        },
                        now,
                    );
                }
            }
        }
        Ok(())
    }

    /// What jumped between the state `old` at `t0` and `q` at `t1`, if anything.
    fn jump(&self, t0: i64, old: &[f64], t1: i64, q: &[f64]) -> Option<String> {
        if t1 < t0 {
            return Some(format!("its time went backwards from utime {t0} to {t1}"));
        }
        let dt = (t1 - t0) as f64 * 1e-6;
        let vmax = self.robot.velocity_limits();
        let dofs = self.robot.model.dofs();
        old.iter().zip(q).enumerate().find_map(|(i, (a, b))| {
            let v = vmax.get(i).copied().unwrap_or(f64::INFINITY);
            if !v.is_finite() {
                return None;
            }
            let allowed = v * self.cfg.jump_factor * dt + self.cfg.jump_slack;
            let moved = (b - a).abs();
            (moved > allowed).then(|| {
                format!(
                    "'{}' moved {moved:.4} in {dt:.4} s, at most {allowed:.4} at its velocity limit",
                    dofs[i].name
                )
            })
        })
    }

    /// No jump arrived within [`ExecConfig::consistency_s`] before `now`.
    fn check_consistent(&self, plan: &str, now: i64) -> Result<(), Refusal> {
        match &self.last_jump {
            Some((at, jump)) if ((now - at) as f64) < self.cfg.consistency_s * 1e6 => {
                Err(Refusal::Inconsistent {
                    plan: plan.to_string(),
                    jump: jump.clone(),
                })
            }
            _ => Ok(()),
        }
    }

    /// The plan's first knot against the measured state.
    fn check_start(&self, plan: &plan_t, idx: &[usize]) -> Result<(), Refusal> {
        let Some((_, q)) = &self.measured else {
            return Err(Refusal::NoRobotState);
        };
        for (j, &i) in idx.iter().enumerate() {
            let (start, current) = (plan.q[0][j], q[i]);
            if (start - current).abs() > self.cfg.stale_tolerance {
                return Err(Refusal::Stale {
                    plan: plan.plan_id.clone(),
                    joint: plan.joint_names[j].clone(),
                    start,
                    current,
                    tolerance: self.cfg.stale_tolerance,
                });
            }
        }
        Ok(())
    }

    /// A plan waiting to start is refused (nothing was commanded for it).
    fn refuse_start(&mut self, r: Refusal) {
        if let Some(c) = self.current.take() {
            log::warn!("executor: {r}");
            self.last = status(exec_status_t::STATE_REFUSED, &c.plan.plan_id, r.to_string());
            self.start_refusals += 1;
        }
    }

    /// Abort the running plan for `fault`: FAILED naming it. After a tracking fault (the state
    /// stream is consistent, so the measured state is where the robot is) the moving joints are
    /// held there (a command sent by the next [`Executor::tick`]). After a jump, a silent stream
    /// or a driver restart the measured state cannot be trusted (a spoofed state, the posture
    /// before the restart): nothing more is commanded, the driver keeps its last target (a
    /// restarted one its own posture), since commanding a stale position would move the robot.
    fn abort(&mut self, fault: Fault, now: i64) {
        let Some(c) = self.current.take() else {
            return;
        };
        log::warn!("executor: {fault}");
        let p = &c.plan;
        let hold = matches!(fault, Fault::Tracking { .. });
        if let (true, Some((_, m))) = (hold, &self.measured) {
            let hold = joint_command_t {
                utime: now,
                plan_id: p.plan_id.clone(),
                num_joints: c.moving.len() as i32,
                joint_names: c.moving.iter().map(|&j| p.joint_names[j].clone()).collect(),
                positions: c.moving.iter().map(|&j| m[c.dof[j]]).collect(),
                max_velocity: vec![0.0; c.moving.len()],
                // (signed by the service loop when it has the session's command key)
                ..Default::default()
            };
            for (&j, v) in c.moving.iter().zip(&hold.positions) {
                self.commanded[c.dof[j]] = Some(*v);
            }
            self.pending_hold = Some(hold);
        }
        let mut st = status(exec_status_t::STATE_FAILED, &p.plan_id, fault.to_string());
        st.max_tracking_error = c.max_tracking;
        self.last = st;
        self.faults += 1;
        self.last_fault = Some(fault);
    }

    /// A heartbeat of the robot's driver (`service` = [`ExecConfig::driver_service`]): a new
    /// instance while a plan runs or waits to start means the driver restarted under it (a
    /// simulator back at its nominal posture), and the plan is aborted.
    pub fn on_driver_heartbeat(&mut self, service: &str, instance: &str, now: i64) {
        if service != self.cfg.driver_service {
            return;
        }
        let old = self.driver_instance.replace(instance.to_string());
        let Some(old) = old.filter(|o| o != instance) else {
            return;
        };
        log::warn!("executor: driver '{service}' restarted ('{old}' -> '{instance}')");
        if let Some(c) = &self.current {
            let fault = Fault::DriverRestart {
                plan: c.plan.plan_id.clone(),
                service: service.to_string(),
                old,
                new: instance.to_string(),
            };
            if matches!(c.phase, Phase::Starting { .. }) {
                let plan = c.plan.plan_id.clone();
                self.refuse_start(Refusal::Inconsistent {
                    plan,
                    jump: fault.to_string(),
                });
            } else {
                self.abort(fault, now);
            }
        }
    }

    /// Plans aborted by a fault, plans refused when their start was confirmed, and the last fault.
    pub fn faults(&self) -> (u64, u64, Option<&Fault>) {
        (self.faults, self.start_refusals, self.last_fault.as_ref())
    }

    /// The per-joint tracking bound ([`ExecConfig::tracking_bound`]) of robot coordinate `dof`.
    pub fn tracking_bound(&self, dof: usize) -> f64 {
        if self.cfg.tracking_bound > 0.0 {
            return self.cfg.tracking_bound;
        }
        self.robot
            .velocity_limits()
            .get(dof)
            .map_or(f64::INFINITY, |v| v * self.cfg.tracking_horizon_s)
    }

    /// Check every refusal reason for `plan`.
    fn check(&self, plan: &plan_t) -> Result<Vec<usize>, Refusal> {
        let id = plan.plan_id.clone();
        if plan.status != plan_t::STATUS_SOLVED {
            let worst = serde_json::from_str::<PlanReport>(&plan.report_json)
                .ok()
                .and_then(|r| r.worst_violation());
            return Err(Refusal::NotSolved {
                plan: id,
                status: plan.status,
                worst,
            });
        }
        if !plan.robot.is_empty() && plan.robot != self.robot.name {
            return Err(Refusal::WrongRobot {
                plan: id,
                robot: plan.robot.clone(),
                ours: self.robot.name.clone(),
            });
        }
        let nj = plan.joint_names.len();
        if nj == 0
            || plan.q.is_empty()
            || plan.q.len() != plan.t.len()
            || plan.q.iter().any(|k| k.len() != nj)
        {
            return Err(Refusal::Malformed {
                plan: id,
                reason: format!(
                    "{} knots x {} joints, {} times",
                    plan.q.len(),
                    nj,
                    plan.t.len()
                ),
            });
        }
        if plan
            .t
            .windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
            || plan
                .t
                .iter()
                .chain(plan.q.iter().flatten())
                .any(|v| !v.is_finite())
        {
            return Err(Refusal::Malformed {
                plan: id,
                reason: "knot times must increase and all values be finite".into(),
            });
        }
        let dofs = self.robot.model.dofs();
        let mut idx = Vec::with_capacity(nj);
        for n in &plan.joint_names {
            match self.robot.model.dof_index(n) {
                Some(i) => idx.push(i),
                None => {
                    return Err(Refusal::UnknownJoint {
                        plan: id,
                        joint: n.clone(),
                        robot: self.robot.name.clone(),
                    })
                }
            }
        }
        for (k, knot) in plan.q.iter().enumerate() {
            for (j, &v) in knot.iter().enumerate() {
                let d = &dofs[idx[j]];
                if v < d.lower - self.cfg.limit_margin || v > d.upper + self.cfg.limit_margin {
                    return Err(Refusal::OutsideLimits {
                        plan: id,
                        joint: d.name.clone(),
                        knot: k,
                        value: v,
                        lower: d.lower,
                        upper: d.upper,
                    });
                }
            }
        }
        let vmax = self.robot.velocity_limits();
        for k in 0..plan.q.len() - 1 {
            let dt = plan.t[k + 1] - plan.t[k];
            for j in 0..nj {
                let v = (plan.q[k + 1][j] - plan.q[k][j]).abs() / dt;
                let limit = vmax[idx[j]] * self.cfg.velocity_factor;
                if v > limit * (1.0 + 1e-9) {
                    return Err(Refusal::TooFast {
                        plan: id,
                        joint: plan.joint_names[j].clone(),
                        knot: k,
                        next: k + 1,
                        velocity: v,
                        limit,
                    });
                }
            }
        }
        self.check_start(plan, &idx)?;
        Ok(idx)
    }

    /// An operator's decision on a plan, naming the digest of the plan previewed (a reject needs
    /// none). On success the plan starts at `now`.
    pub fn on_approval(
        &mut self,
        plan_id: &str,
        digest: &str,
        approve: bool,
        now: i64,
    ) -> Result<(), Refusal> {
        let result = self.approve(plan_id, digest, approve, now);
        if let Err(r) = &result {
            self.last = status(exec_status_t::STATE_REFUSED, plan_id, r.to_string());
        }
        result
    }

    fn approve(
        &mut self,
        plan_id: &str,
        digest: &str,
        approve: bool,
        now: i64,
    ) -> Result<(), Refusal> {
        if let Some(why) = &self.stopped {
            return Err(Refusal::Stopped { why: why.clone() });
        }
        // A paused plan gives way to the next approved one (pause, nudge, go on: the operator's
        // correction in the middle of a motion); a running one does not.
        if let Some(c) = &self.current {
            if !matches!(c.phase, Phase::Paused { .. }) || c.plan.plan_id == plan_id {
                return Err(Refusal::Busy {
                    running: c.plan.plan_id.clone(),
                });
            }
        }
        let (plan, held, _) = self
            .plans
            .get(plan_id)
            .cloned()
            .ok_or_else(|| Refusal::UnknownPlan(plan_id.to_string()))?;
        if !approve {
            self.take_plan(plan_id);
            return Err(Refusal::Rejected {
                plan: plan_id.to_string(),
            });
        }
        if digest.is_empty() {
            return Err(Refusal::NoDigest {
                plan: plan_id.to_string(),
            });
        }
        if !digest.eq_ignore_ascii_case(&held) {
            return Err(Refusal::DigestMismatch {
                plan: plan_id.to_string(),
                approved: digest.to_string(),
                held,
            });
        }
        let dof = self.check(&plan)?;
        self.check_consistent(plan_id, now)?;
        self.take_plan(plan_id);
        let moving = moving_joints(&plan);
        let offset = self.hold_offset(&plan, &dof, &moving);
        let reactive = self.reactive_run(&plan, &dof, &moving)?;
        if let Some(old) = &self.current {
            log::info!("paused plan {} replaced by {plan_id}", old.plan.plan_id);
        }
        self.current = Some(Execution {
            moving,
            offset,
            plan,
            dof,
            started: now,
            paused_us: 0,
            phase: Phase::Starting {
                approved: now,
                after: self.states_seen,
            },
            max_tracking: 0.0,
            reactive,
        });
        Ok(())
    }

    /// Per plan joint: the offset to hold (last command - measured start) for the moving joints
    /// that were commanded before (not finger joints), 0 elsewhere; all 0 when one exceeds `max_hold_offset`.
    fn hold_offset(&self, plan: &plan_t, dof: &[usize], moving: &[usize]) -> Vec<f64> {
        let mut off = vec![0.0; plan.joint_names.len()];
        let Some((_, m)) = &self.measured else {
            return off;
        };
        // Finger joints are commanded by GRIPPER_COMMAND as well: their last command here says
        // nothing about their setpoint.
        let fingers = self.robot.gripper_dofs();
        for &j in moving {
            if fingers.contains(&dof[j]) {
                continue;
            }
            if let Some(c) = self.commanded[dof[j]] {
                off[j] = c - m[dof[j]];
            }
        }
        if off.iter().any(|o| o.abs() > self.cfg.max_hold_offset) {
            log::info!(
                "plan {}: last commands are {:.3} from the measured state (more than {}): commanded as planned",
                plan.plan_id,
                off.iter().fold(0.0f64, |a, o| a.max(o.abs())),
                self.cfg.max_hold_offset
            );
            off.iter_mut().for_each(|o| *o = 0.0);
        }
        off
    }

    /// A gripper request: the GRIPPER_COMMAND to send to the driver (unsigned; the service loop
    /// signs it), or why not. Refused while stopped (a latched stop included) or while the plan
    /// is paused, and for an end effector the robot does not have; every refusal is counted
    /// ([`Executor::gripper_counts`]).
    pub fn on_gripper_request(
        &mut self,
        req: &gripper_request_t,
        now: i64,
    ) -> Result<gripper_command_t, GripperRefusal> {
        let action = if req.close { "close" } else { "open" };
        let refusal = if let Some(why) = &self.stopped {
            Some(GripperRefusal::Stopped {
                request: req.header.request_id.clone(),
                effector: req.effector.clone(),
                action,
                why: why.clone(),
            })
        } else if let Some(c) = self
            .current
            .as_ref()
            .filter(|c| matches!(c.phase, Phase::Paused { .. }))
        {
            Some(GripperRefusal::Paused {
                request: req.header.request_id.clone(),
                effector: req.effector.clone(),
                action,
                plan: c.plan.plan_id.clone(),
            })
        } else if self.robot.end_effector(&req.effector).is_none() {
            Some(GripperRefusal::UnknownEffector {
                request: req.header.request_id.clone(),
                effector: req.effector.clone(),
                robot: self.robot.name.clone(),
                known: self
                    .robot
                    .end_effectors
                    .iter()
                    .map(|e| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
        } else {
            None
        };
        if let Some(r) = refusal {
            self.grippers_refused += 1;
            self.last_gripper_refusal = Some(r.clone());
            return Err(r);
        }
        self.grippers_forwarded += 1;
        Ok(gripper_command_t {
            utime: now,
            plan_id: req.plan_id.clone(),
            effector: req.effector.clone(),
            close: req.close,
            ..Default::default()
        })
    }

    /// Gripper requests forwarded and refused so far, and the last refusal.
    pub fn gripper_counts(&self) -> (u64, u64, Option<&GripperRefusal>) {
        (
            self.grippers_forwarded,
            self.grippers_refused,
            self.last_gripper_refusal.as_ref(),
        )
    }

    /// STOP / PAUSE / RESUME / CLEAR_STOP. Returns a description of what happened.
    pub fn on_control(&mut self, command: i8, now: i64) -> Result<&'static str, String> {
        match command {
            exec_control_t::STOP => {
                // Motion ends first; making the stop durable comes after.
                let plan = self
                    .current
                    .take()
                    .map(|c| c.plan.plan_id)
                    .unwrap_or_default();
                let why = "stopped by operator".to_string();
                self.last = status(exec_status_t::STATE_STOPPED, &plan, why.clone());
                self.stopped = Some(why.clone());
                if let Some(l) = &self.latch {
                    if let Err(e) = l.set(&latch::LatchedStop {
                        utime: now,
                        reason: why,
                    }) {
                        let msg = format!(
                            "stopped, but the stop could not be latched in {} (a restarted executor would not start stopped): {e}",
                            l.path().display()
                        );
                        self.last = status(exec_status_t::STATE_STOPPED, &plan, msg.clone());
                        return Err(msg);
                    }
                }
                Ok("stopped")
            }
            exec_control_t::CLEAR_STOP => {
                if let Some(l) = &self.latch {
                    if let Err(e) = l.clear() {
                        return Err(format!(
                            "stop not cleared: could not remove the latch {}: {e}",
                            l.path().display()
                        ));
                    }
                }
                self.stopped = None;
                self.last = status(exec_status_t::STATE_IDLE, "", "stop cleared");
                Ok("stop cleared")
            }
            // (settling on the last knot pauses too: the operator wants the arm held, now)
            exec_control_t::PAUSE => match self.current.as_mut() {
                Some(c) if matches!(c.phase, Phase::Starting { .. }) => {
                    Err("the plan has not started (waiting for a robot state newer than the approval): nothing to pause; STOP cancels it".into())
                }
                Some(c) if !matches!(c.phase, Phase::Paused { .. }) => {
                    c.phase = Phase::Paused { since: now };
                    Ok("paused")
                }
                _ => Err("nothing is executing".into()),
            },
            exec_control_t::RESUME => match self.current.as_mut() {
                Some(c) => match c.phase {
                    Phase::Paused { since } => {
                        c.paused_us += now - since;
                        c.phase = Phase::Running;
                        Ok("resumed")
                    }
                    _ => Err("not paused".into()),
                },
                None => Err("nothing is executing".into()),
            },
            other => Err(format!("unknown command {other}")),
        }
    }

    /// Advance to `now`: the command to send (while a plan runs) and the current status.
    pub fn tick(&mut self, now: i64) -> (Option<joint_command_t>, exec_status_t) {
        if let Some(hold) = self.pending_hold.take() {
            return (Some(hold), self.last_status(now));
        }
        let timeout_us = (self.cfg.state_timeout_s * 1e6) as i64;
        match self
            .current
            .as_ref()
            .map(|c| (c.phase, c.plan.plan_id.clone()))
        {
            None => return (None, self.last_status(now)),
            Some((Phase::Starting { approved, .. }, plan)) => {
                if now - approved > timeout_us {
                    self.refuse_start(Refusal::NoFreshState {
                        plan,
                        limit_s: self.cfg.state_timeout_s,
                    });
                    return (None, self.last_status(now));
                }
                let mut st = status(
                    exec_status_t::STATE_EXECUTING,
                    &plan,
                    "starting: waiting for a robot state newer than the approval",
                );
                st.utime = now;
                return (None, st);
            }
            Some((_, plan)) => {
                let age = now - self.last_arrival.unwrap_or(i64::MIN / 2);
                if age > timeout_us {
                    self.abort(
                        Fault::StateStale {
                            plan,
                            age_s: age as f64 * 1e-6,
                            limit_s: self.cfg.state_timeout_s,
                        },
                        now,
                    );
                    return self.tick(now);
                }
            }
        }
        let bounds: Vec<f64> = (0..self.robot.model.dofs().len())
            .map(|i| self.tracking_bound(i))
            .collect();
        let fingers = self.robot.gripper_dofs();
        let Some(c) = self.current.as_mut() else {
            return (None, self.last_status(now));
        };
        if c.reactive.is_some() {
            return self.tick_reactive(now, &bounds, &fingers);
        }
        let p = &c.plan;
        let end = *p.t.last().unwrap_or(&0.0);
        let tau = match c.phase {
            Phase::Paused { since } => (since - c.started - c.paused_us) as f64 * 1e-6,
            _ => (now - c.started - c.paused_us) as f64 * 1e-6,
        }
        .clamp(0.0, end.max(0.0));
        // Segment k .. k+1 containing tau.
        let k =
            p.t.partition_point(|&t| t <= tau)
                .saturating_sub(1)
                .min(p.t.len().saturating_sub(2));
        let (q_cmd, knot) = if p.t.len() < 2 {
            (p.q[0].clone(), 0)
        } else {
            let a = ((tau - p.t[k]) / (p.t[k + 1] - p.t[k])).clamp(0.0, 1.0);
            (
                p.q[k]
                    .iter()
                    .zip(&p.q[k + 1])
                    .map(|(x, y)| x + a * (y - x))
                    .collect::<Vec<f64>>(),
                k + 1,
            )
        };
        let measured = self.measured.as_ref().map(|(_, q)| q);
        let err = measured.map_or(0.0, |m| {
            c.moving
                .iter()
                .map(|&j| (m[c.dof[j]] - q_cmd[j]).abs())
                .fold(0.0, f64::max)
        });
        c.max_tracking = c.max_tracking.max(err);
        // Beyond its bound on any moving joint (not a finger: the gripper commands those too, and
        // an object stops them), the robot is not where the plan has it: abort and hold.
        if let Some(m) = measured {
            let over = c.moving.iter().find_map(|&j| {
                let (i, e) = (c.dof[j], (m[c.dof[j]] - q_cmd[j]).abs());
                (!fingers.contains(&i) && e > bounds[i]).then(|| (j, e, bounds[i]))
            });
            if let Some((j, error, bound)) = over {
                let fault = Fault::Tracking {
                    plan: p.plan_id.clone(),
                    joint: p.joint_names[j].clone(),
                    error,
                    bound,
                };
                self.abort(fault, now);
                return self.tick(now);
            }
        }
        if c.phase == Phase::Running && tau >= end {
            c.phase = Phase::Settling;
        }
        let mut st = exec_status_t {
            utime: now,
            state: exec_status_t::STATE_EXECUTING,
            plan_id: p.plan_id.clone(),
            request_id: String::new(),
            detail: String::new(),
            progress: if end > 0.0 { tau / end } else { 1.0 },
            max_tracking_error: c.max_tracking,
            tracking_error: err,
            knot: knot as i32,
        };
        match c.phase {
            Phase::Paused { .. } => {
                st.state = exec_status_t::STATE_PAUSED;
                st.detail = "paused".into();
            }
            // (handled above: nothing is commanded before the start is confirmed)
            Phase::Starting { .. } => {}
            Phase::Running => st.detail = format!("executing, knot {knot}/{}", p.q.len() - 1),
            Phase::Settling => {
                let last = &p.q[p.q.len() - 1];
                let arrived = measured.is_some_and(|m| {
                    c.moving
                        .iter()
                        .all(|&j| (m[c.dof[j]] - last[j]).abs() <= self.cfg.goal_tolerance)
                });
                let late = (now - c.started - c.paused_us) as f64 * 1e-6 - end;
                if arrived {
                    st.state = exec_status_t::STATE_DONE;
                    st.detail = format!(
                        "reached the last knot (max tracking error {:.4})",
                        c.max_tracking
                    );
                } else if late > self.cfg.settle_timeout_s {
                    st.state = exec_status_t::STATE_FAILED;
                    st.detail = format!(
                        "did not reach the last knot within {} s: error {err:.4}",
                        self.cfg.settle_timeout_s
                    );
                } else {
                    st.detail = "settling on the last knot".into();
                }
            }
        }
        let cmd = joint_command_t {
            utime: now,
            plan_id: p.plan_id.clone(),
            num_joints: c.moving.len() as i32,
            joint_names: c.moving.iter().map(|&j| p.joint_names[j].clone()).collect(),
            positions: c.moving.iter().map(|&j| q_cmd[j] + c.offset[j]).collect(),
            max_velocity: vec![0.0; c.moving.len()],
            // (signed by the service loop when it has the session's command key)
            ..Default::default()
        };
        for (&j, v) in c.moving.iter().zip(&cmd.positions) {
            self.commanded[c.dof[j]] = Some(*v);
        }
        if st.state == exec_status_t::STATE_DONE || st.state == exec_status_t::STATE_FAILED {
            self.last = st.clone();
            self.current = None;
        }
        (Some(cmd), st)
    }

    /// The last terminal status (DONE, FAILED, REFUSED, STOPPED ...), stamped `now`: what an
    /// approval that was refused while another plan runs answers.
    pub fn last_status(&self, now: i64) -> exec_status_t {
        let mut s = self.last.clone();
        s.utime = now;
        s
    }

    pub fn is_executing(&self) -> bool {
        self.current.is_some()
    }
}
