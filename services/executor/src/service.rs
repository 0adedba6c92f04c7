//! The executor's bus loop.

use crate::{Executor, Refusal};
use apprentice_lcm::{Lcm, LcmError};
use apprentice_lcmtypes::apprentice::{error_reply_t, exec_status_t, heartbeat_t};
use apprentice_lcmtypes::channels;
use apprentice_service::command_auth::Signer;
use apprentice_service::{error_reply, Clock, ServiceStats, Shutdown, SystemClock};
use std::time::{Duration, Instant};

/// Command rate (Hz) and status rate while idle, in clock time (a simulation at 5x real time gets
/// its commands at 500 Hz of wall time, 100 Hz of its own).
pub const COMMAND_HZ: f64 = 100.0;
pub const STATUS_HZ: f64 = 10.0;

fn refusal_code(r: &Refusal) -> i32 {
    match r {
        Refusal::UnknownPlan(_) => error_reply_t::CODE_NOT_FOUND,
        Refusal::Busy { .. } => error_reply_t::CODE_BUSY,
        Refusal::WrongRobot { .. } => error_reply_t::CODE_UNKNOWN_ROBOT,
        Refusal::Malformed { .. } => error_reply_t::CODE_MALFORMED,
        _ => error_reply_t::CODE_REFUSED,
    }
}

/// Serve until `shutdown`: remember plans, act on approvals and controls, stream commands and
/// forward gripper requests (unsigned).
pub fn run(
    lcm: &Lcm,
    ex: &mut Executor,
    clock: &dyn Clock,
    stats: &ServiceStats,
    shutdown: &Shutdown,
) -> Result<(), LcmError> {
    run_signed(lcm, ex, clock, stats, shutdown, None)
}

/// [`run`], signing every ROBOT_COMMAND and forwarded GRIPPER_COMMAND with `signer` when given (its counter from the wall
/// clock, `apprentice_service::command_auth`).
pub fn run_signed(
    lcm: &Lcm,
    ex: &mut Executor,
    clock: &dyn Clock,
    stats: &ServiceStats,
    shutdown: &Shutdown,
    mut signer: Option<Signer>,
) -> Result<(), LcmError> {
    let plans = lcm.subscribe_on(channels::PLAN, 100)?;
    let approvals = lcm.subscribe_on(channels::PLAN_APPROVAL, 100)?;
    let controls = lcm.subscribe_on(channels::EXEC_CONTROL, 100)?;
    // (1 kHz states drained at 100 Hz: room for several cycles of them, so that consecutive states
    // are compared with each other, not with one 10 states older)
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 100)?;
    // The driver's heartbeat: a new instance is a restart under a running plan.
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 100)?;
    // Gripper requests: forwarded (signed) on GRIPPER_COMMAND unless stopped or paused.
    let grippers = lcm.subscribe_on(channels::GRIPPER_REQUEST, 100)?;
    stats.set_state(heartbeat_t::STATE_OK, "idle");
    // (the speed as the clock announces it, bounded so that a paused simulation still gets a
    // responsive loop and a runaway one a sane rate)
    let scaled = |hz: f64| Duration::from_secs_f64(1.0 / (hz * clock.speed().clamp(0.2, 20.0)));
    let mut last_status = Instant::now() - Duration::from_secs(1);
    let mut last_state = -1i8;
    while !shutdown.requested() {
        let t0 = Instant::now();
        // Controls first: a stop must win over anything else in the same cycle.
        while let Ok(m) = controls.recv_timeout(Duration::ZERO) {
            stats.count_in();
            let now = clock.now_utime();
            match ex.on_control(m.msg.command, now) {
                Ok(what) => log::info!("executor: {what} ({})", m.msg.header.request_id),
                Err(e) => {
                    stats.count_error();
                    lcm.publish_on(
                        channels::ERROR_REPLY,
                        &error_reply(
                            clock,
                            &m.msg.header.request_id,
                            "executor",
                            error_reply_t::CODE_REFUSED,
                            e,
                        ),
                    )?;
                }
            }
            let (_, mut st) = ex.tick(now);
            st.request_id = m.msg.header.request_id.clone();
            lcm.publish_on(channels::EXEC_STATUS, &st)?;
        }
        // (after the controls: a STOP in the same cycle blocks a gripper request behind it)
        while let Ok(m) = grippers.recv_timeout(Duration::ZERO) {
            stats.count_in();
            match ex.on_gripper_request(&m.msg, clock.now_utime()) {
                Ok(mut c) => {
                    if let Some(s) = &mut signer {
                        s.sign(
                            channels::GRIPPER_COMMAND.name(),
                            &mut c,
                            SystemClock.now_utime(),
                        );
                    }
                    lcm.publish_on(channels::GRIPPER_COMMAND, &c)?;
                    stats.count_out();
                }
                Err(r) => {
                    stats.count_error();
                    log::warn!("executor: {r}");
                    let code = match r {
                        crate::GripperRefusal::UnknownEffector { .. } => {
                            error_reply_t::CODE_MALFORMED
                        }
                        _ => error_reply_t::CODE_REFUSED,
                    };
                    lcm.publish_on(
                        channels::ERROR_REPLY,
                        &error_reply(
                            clock,
                            &m.msg.header.request_id,
                            "executor",
                            code,
                            r.to_string(),
                        ),
                    )?;
                }
            }
        }
        while let Ok(m) = heartbeats.recv_timeout(Duration::ZERO) {
            ex.on_driver_heartbeat(&m.msg.service, &m.msg.instance, clock.now_utime());
        }
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            if let Err(e) = ex.on_robot_state_at(&m.msg, clock.now_utime()) {
                stats.count_error();
                log::warn!("executor: {e}");
            }
        }
        while let Ok(m) = plans.recv_timeout(Duration::ZERO) {
            stats.count_in();
            let request_id = m.msg.request_id.clone();
            if let Err(e) = ex.on_plan(m.msg) {
                stats.count_error();
                log::warn!("executor: {e}");
                lcm.publish_on(
                    channels::ERROR_REPLY,
                    &error_reply(
                        clock,
                        &request_id,
                        "executor",
                        error_reply_t::CODE_REFUSED,
                        e.to_string(),
                    ),
                )?;
            }
        }
        while let Ok(m) = approvals.recv_timeout(Duration::ZERO) {
            stats.count_in();
            let a = m.msg;
            let now = clock.now_utime();
            let result = ex.on_approval(&a.plan_id, &a.plan_digest, a.approve, now);
            if let Err(r) = &result {
                if !matches!(r, Refusal::Rejected { .. }) {
                    stats.count_error();
                    log::warn!("executor: {r}");
                }
                lcm.publish_on(
                    channels::ERROR_REPLY,
                    &error_reply(
                        clock,
                        &a.header.request_id,
                        "executor",
                        refusal_code(r),
                        r.to_string(),
                    ),
                )?;
            } else {
                log::info!(
                    "executor: executing {} (approved by {})",
                    a.plan_id,
                    a.operator_name
                );
            }
            // A refusal answers with the refusal (naming the refused plan), not with the status
            // of a plan that is still running.
            let mut st = match &result {
                Ok(()) => ex.tick(now).1,
                Err(_) => ex.last_status(now),
            };
            st.request_id = a.header.request_id.clone();
            lcm.publish_on(channels::EXEC_STATUS, &st)?;
            last_state = st.state;
        }
        let (cmd, st) = ex.tick(clock.now_utime());
        // The reactive controller's logged ticks (decimated, every held one; none in stream
        // mode).
        for r in ex.take_tick_log() {
            lcm.publish_on(channels::CONTROL_TICK, &r.to_lcm())?;
        }
        if let Some(mut c) = cmd {
            if let Some(s) = &mut signer {
                s.sign(
                    channels::ROBOT_COMMAND.name(),
                    &mut c,
                    SystemClock.now_utime(),
                );
            }
            lcm.publish_on(channels::ROBOT_COMMAND, &c)?;
            stats.count_out();
        }
        if st.state != last_state || last_status.elapsed() >= scaled(STATUS_HZ) {
            lcm.publish_on(channels::EXEC_STATUS, &st)?;
            last_status = Instant::now();
            last_state = st.state;
            let hb = if st.state == exec_status_t::STATE_STOPPED {
                heartbeat_t::STATE_DEGRADED
            } else {
                heartbeat_t::STATE_OK
            };
            let mut detail = st.detail.clone();
            let (dropped, too_large) = ex.plans_dropped();
            if dropped + too_large > 0 {
                detail += &format!(
                    "; plans awaiting approval: {dropped} dropped unapproved, {too_large} refused as too large ({} bytes held)",
                    ex.held_plan_bytes()
                );
            }
            let (faults, start_refusals, last_fault) = ex.faults();
            if faults + start_refusals > 0 {
                detail += &format!(
                    "; robot watch: {faults} plans aborted, {start_refusals} starts refused{}",
                    last_fault
                        .map(|f| format!(" (last: {f})"))
                        .unwrap_or_default()
                );
            }
            let (_, refused, last_refusal) = ex.gripper_counts();
            if refused > 0 {
                detail += &format!(
                    "; gripper requests refused: {refused}{}",
                    last_refusal
                        .map(|r| format!(" (last: {}: {r})", r.kind()))
                        .unwrap_or_default()
                );
            }
            stats.set_state(hb, detail);
        }
        if let Some(rest) = scaled(ex.command_hz()).checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    Ok(())
}
