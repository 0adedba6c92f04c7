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

/// Largest nudge rotation, rad (about 29 degrees).
pub(crate) const MAX_NUDGE_ROTATION_RAD: f64 = 0.5;

/// What a NUDGE command asks for: a displacement (m) and a rotation vector (rad), in the base
/// frame or in the tool frame as it stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NudgeMotion {
    pub displacement: [f64; 3],
    pub rotation: [f64; 3],
    pub tool_frame: bool,
}

/// A NUDGE command's motion: three finite values each (missing ones 0), the displacement at
/// most 0.1 m long, the rotation at most [`MAX_NUDGE_ROTATION_RAD`], a known frame.
pub(crate) fn nudge_motion(cmd: &sequencer_command_t) -> Result<NudgeMotion, String> {
    let three = |v: &[f64]| {
        [
            v.first().copied().unwrap_or(0.0),
            v.get(1).copied().unwrap_or(0.0),
            v.get(2).copied().unwrap_or(0.0),
        ]
    };
    let d = three(&cmd.displacement);
    let r = three(&cmd.rotation);
    if d.iter().any(|v| !v.is_finite()) || d.iter().map(|v| v * v).sum::<f64>() > 0.01 {
        return Err("nudge refused: displacement not finite or over 0.1 m".into());
    }
    if r.iter().any(|v| !v.is_finite())
        || r.iter().map(|v| v * v).sum::<f64>().sqrt() > MAX_NUDGE_ROTATION_RAD
    {
        return Err(format!(
            "nudge refused: rotation not finite or over {MAX_NUDGE_ROTATION_RAD} rad"
        ));
    }
    let tool_frame = match cmd.nudge_frame {
        sequencer_command_t::FRAME_BASE => false,
        sequencer_command_t::FRAME_TOOL => true,
        f => return Err(format!("nudge refused: unknown frame {f} (0 base, 1 tool)")),
    };
    Ok(NudgeMotion {
        displacement: d,
        rotation: r,
        tool_frame,
    })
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
                match nudge_motion(cmd) {
                    Ok(m) => {
                        self.motion.paused_plan = Some(plan_id);
                        self.nudge_by(now, &cmd.effector, m, Purpose::Correction, out);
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
            sequencer_command_t::NUDGE => match nudge_motion(cmd) {
                Ok(m) => self.nudge_by(now, &cmd.effector, m, Purpose::Nudge, out),
                Err(why) => self.report.detail = why,
            },
            _ => self.report.detail = format!("unknown command {}", cmd.command),
        }
    }
}
