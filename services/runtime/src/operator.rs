//! Operator actions as bus messages, shared by the command line (`apprentice approve|reject|stop
//! ...`) and the operator console: one way to build an approval, an executor control or a
//! sequencer command, so that every operator's actions look the same in the log.
use crate::{Clock, RequestIds};
use apprentice_lcmtypes::apprentice::{
    exec_control_t, exec_status_t, gripper_request_t, plan_approval_t, request_header_t,
    sequencer_command_t,
};
use std::time::Duration;

/// The request header of an operator action from `sender`.
pub fn header(
    clock: &dyn Clock,
    ids: &RequestIds,
    sender: &str,
    timeout: Duration,
) -> request_header_t {
    request_header_t {
        utime: clock.now_utime(),
        request_id: ids.next_id(),
        sender: sender.into(),
        timeout_us: timeout.as_micros() as i64,
    }
}

/// Approve (or reject) the plan `plan_id` whose content digest (`crate::plan_digest`) the
/// operator previewed. A rejection needs no digest.
pub fn approval(
    header: request_header_t,
    plan_id: &str,
    digest: &str,
    approve: bool,
    operator: &str,
) -> plan_approval_t {
    plan_approval_t {
        header,
        plan_id: plan_id.into(),
        plan_digest: digest.into(),
        approve,
        operator_name: operator.into(),
    }
}

/// Stop / pause / resume / clear-stop (`exec_control_t::*`).
pub fn control(header: request_header_t, command: i8) -> exec_control_t {
    exec_control_t { header, command }
}

/// A sequencer command (`sequencer_command_t::*`); `effector` and `displacement` (m, robot base
/// frame) matter for NUDGE only.
pub fn sequencer(
    header: request_header_t,
    command: i8,
    effector: &str,
    displacement: [f64; 3],
) -> sequencer_command_t {
    sequencer_command_t {
        header,
        command,
        effector: effector.into(),
        displacement: displacement.to_vec(),
        rotation: vec![0.0; 3],
        nudge_frame: sequencer_command_t::FRAME_BASE,
    }
}

/// A NUDGE of `effector`: `displacement` (m) and `rotation` (a rotation vector, rad) in `frame`
/// (`sequencer_command_t::FRAME_BASE` or `FRAME_TOOL`).
pub fn nudge(
    header: request_header_t,
    effector: &str,
    displacement: [f64; 3],
    rotation: [f64; 3],
    frame: i8,
) -> sequencer_command_t {
    sequencer_command_t {
        rotation: rotation.to_vec(),
        nudge_frame: frame,
        ..sequencer(header, sequencer_command_t::NUDGE, effector, displacement)
    }
}

/// Open (`close` false) or close the gripper of `effector` (its name in the robot config), a
/// manual grip (no plan): GRIPPER_REQUEST to the executor, which forwards it to the robot unless
/// it is stopped or a plan is paused.
pub fn gripper(header: request_header_t, effector: &str, close: bool) -> gripper_request_t {
    gripper_request_t {
        header,
        plan_id: String::new(),
        effector: effector.into(),
        close,
    }
}

/// The name of an `exec_status_t::STATE_*`.
pub fn exec_state_name(s: i8) -> &'static str {
    match s {
        exec_status_t::STATE_IDLE => "idle",
        exec_status_t::STATE_EXECUTING => "executing",
        exec_status_t::STATE_PAUSED => "paused",
        exec_status_t::STATE_STOPPED => "stopped",
        exec_status_t::STATE_DONE => "done",
        exec_status_t::STATE_FAILED => "failed",
        exec_status_t::STATE_REFUSED => "refused",
        _ => "?",
    }
}
