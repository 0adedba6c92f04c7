//! The operator: what happens when a step fails, by [`OperatorMode`] (wait for the manual
//! operator's SEQUENCER_COMMAND, the scripted operator of shared autonomy, or none), and the
//! commands a manual operator sends (start, retry, skip, abort, nudge).

use crate::config::{OperatorMode, SequencerConfig};
use crate::machine::{Phase, Purpose, Sequencer};
use crate::messages::Output;
use apprentice_lcmtypes::apprentice::{sequencer_command_t, task_step_t};

/// What the operator does about a failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Decision {
    /// Fail the step and wait for SEQUENCER_COMMAND.
    WaitOperator,
    /// Accept the step as it is (go on to its gripper commands).
    Accept,
    /// Nudge the missed effector by the observed error.
    Nudge,
    /// Plan the step again; `counted`: as an intervention (the scripted operator's).
    Retry { counted: bool },
    /// Give the task up.
    Abort,
}

/// A keyframe was missed after a motion, `nudges` nudges into the step.
pub(crate) fn on_missed_keyframe(cfg: &SequencerConfig, nudges: u32) -> Decision {
    match cfg.operator {
        OperatorMode::Manual => Decision::WaitOperator,
        OperatorMode::Autonomous => Decision::Accept,
        OperatorMode::Scripted if nudges < cfg.max_nudges => Decision::Nudge,
        OperatorMode::Scripted => Decision::Accept,
    }
}

/// A plan for `purpose` failed (unsolved, planner error, timeout, refused or ended execution)
/// after `retries` replans of the step. (A failed correction is not asked: the paused motion
/// resumes.)
pub(crate) fn on_plan_failed(cfg: &SequencerConfig, purpose: Purpose, retries: u32) -> Decision {
    match cfg.operator {
        OperatorMode::Manual => Decision::WaitOperator,
        // Give up nudging; accept the step as it is.
        _ if purpose == Purpose::Nudge => Decision::Accept,
        mode if retries < cfg.max_retries => Decision::Retry {
            counted: mode == OperatorMode::Scripted,
        },
        _ => Decision::Abort,
    }
}

/// The objects a step needs were not seen within the timeout.
pub(crate) fn on_objects_missing(cfg: &SequencerConfig) -> Decision {
    match cfg.operator {
        OperatorMode::Manual => Decision::WaitOperator,
        _ => Decision::Abort,
    }
}

/// The scripted operator watches the running step's move-in-line paths: not while the motion is
/// paused, nor after `corrections` reached the step's limit (or with the watch off).
pub(crate) fn watches_lines(cfg: &SequencerConfig, paused: bool, corrections: u32) -> bool {
    cfg.operator == OperatorMode::Scripted
        && cfg.line_watch_fraction > 0.0
        && !paused
        && corrections < cfg.max_corrections
}

/// A NUDGE command's displacement: three finite values (missing ones 0), at most 0.1 m long.
pub(crate) fn nudge_displacement(cmd: &sequencer_command_t) -> Result<[f64; 3], String> {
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

impl Sequencer {
    /// One SEQUENCER_COMMAND. START starts a sequencer waiting for it, ABORT ends the task in any
    /// phase, a NUDGE while the executor has the step's motion paused is a correction; RETRY,
    /// SKIP and NUDGE otherwise answer a failed step.
    pub(crate) fn command(&mut self, now: i64, cmd: &sequencer_command_t, out: &mut Vec<Output>) {
        self.report.answer_id = cmd.header.request_id.clone();
        match cmd.command {
            sequencer_command_t::START => {
                if matches!(self.phase, Phase::WaitStart) {
                    self.phase = Phase::WaitInputs;
                }
            }
            sequencer_command_t::ABORT => {
                self.report.detail = "aborted by operator".into();
                self.phase = Phase::Aborted;
            }
            // A nudge while the step's motion is paused (`apprentice pause`): a correction, after
            // which the rest of the step is replanned from where the hand is.
            sequencer_command_t::NUDGE if self.motion.exec_paused => {
                let Phase::Executing {
                    plan_id,
                    purpose: Purpose::Step,
                    ..
                } = self.phase.clone()
                else {
                    self.report.detail =
                        "nudge refused: the paused motion is not a task step".into();
                    return;
                };
                match nudge_displacement(cmd) {
                    Ok(d) => {
                        self.motion.paused_plan = Some(plan_id);
                        self.nudge(now, &cmd.effector, d, None, Purpose::Correction, out);
                    }
                    Err(why) => self.report.detail = why,
                }
            }
            _ if !matches!(self.phase, Phase::WaitOperator) => {
                self.report.detail = "command ignored: no step is waiting for the operator".into();
            }
            sequencer_command_t::RETRY => {
                self.report.counts.retries += 1;
                self.request_step(now, out);
            }
            sequencer_command_t::SKIP => {
                self.report.counts.skips += 1;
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
                Err(why) => self.report.detail = why,
            },
            _ => self.report.detail = format!("unknown command {}", cmd.command),
        }
    }
}
