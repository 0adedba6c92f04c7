//! What the sequencer publishes ([`Output`]) and what it reports about a run: the counters, the
//! operator-facing detail, the last keyframe check, request ids and the TASK_STATUS cadence.

use apprentice_lcmtypes::apprentice::{
    exec_control_t, gripper_request_t, plan_approval_t, plan_request_t, request_header_t,
    task_status_t, task_step_t,
};

/// A message to publish.
#[derive(Debug, Clone)]
pub enum Output {
    PlanRequest(plan_request_t),
    Approval(plan_approval_t),
    /// EXEC_CONTROL (the scripted operator pausing a motion to correct it).
    Control(exec_control_t),
    /// GRIPPER_REQUEST to the executor (it forwards them to the robot unless stopped or paused).
    Gripper(gripper_request_t),
    Step(task_step_t),
    Status(task_status_t),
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

/// The worst effector of the last keyframe check.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeyframeError {
    pub position_m: f64,
    pub angle_rad: f64,
    /// Its tool frame ("" before the first check).
    pub frame: String,
}

/// What the run reports: counters, the detail line of TASK_STEP / TASK_STATUS, the last keyframe
/// check, the request id of the command being answered, and when the last status went out.
#[derive(Debug, Clone)]
pub(crate) struct Report {
    pub counts: Counts,
    pub detail: String,
    pub last_error: KeyframeError,
    pub answer_id: String,
    pub last_status_us: i64,
    next_id: u64,
}

impl Report {
    pub fn new() -> Report {
        Report {
            counts: Counts::default(),
            detail: String::new(),
            last_error: KeyframeError::default(),
            answer_id: String::new(),
            last_status_us: i64::MIN,
            next_id: 0,
        }
    }

    /// A new request id, `SENDER-TASK-N`.
    pub fn new_id(&mut self, sender: &str, task: &str) -> String {
        self.next_id += 1;
        format!("{sender}-{task}-{}", self.next_id)
    }

    /// TASK_STATUS is due: on a phase change, else every 0.5 s.
    pub fn status_due(&self, now: i64, phase_changed: bool) -> bool {
        phase_changed || now.saturating_sub(self.last_status_us) >= 500_000
    }
}

pub(crate) fn header(now: i64, id: &str, sender: &str, timeout_s: f64) -> request_header_t {
    request_header_t {
        utime: now,
        request_id: id.to_string(),
        sender: sender.to_string(),
        timeout_us: (timeout_s * 1e6) as i64,
    }
}
