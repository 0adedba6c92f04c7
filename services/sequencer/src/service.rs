//! The bus loop of `apprentice-sequencer`: subscribe, feed the [`Sequencer`], publish its output.

use crate::{Output, Sequencer};
use apprentice_contract::{Pose, Quat};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{heartbeat_t, object_poses_t, sim_scene_state_t};
use apprentice_lcmtypes::channels;
use apprentice_service::{Clock, ServiceStats, Shutdown};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

/// Where object poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// OBJECT_POSES (apprentice-perception); stale objects are ignored.
    Perception,
    /// SIM_SCENE_STATE (the simulator's ground truth).
    SimGroundTruth,
}

/// A pose from a message's position [x, y, z] and orientation [w, x, y, z]: finite, and the
/// quaternion unit within the contract's tolerance (`apprentice_contract::Quat::NORM_TOLERANCE`,
/// 0.001; normalised within it), else why not.
fn pose(p: &[f64], q: &[f64]) -> Result<Pose, String> {
    if p.len() != 3 || q.len() != 4 {
        return Err(format!(
            "position has {} values and orientation {} (3 and 4 expected)",
            p.len(),
            q.len()
        ));
    }
    if let Some(v) = p.iter().find(|v| !v.is_finite()) {
        return Err(format!("position {v} is not finite"));
    }
    let quat = Quat {
        w: q[0],
        x: q[1],
        y: q[2],
        z: q[3],
    }
    .checked()?;
    Ok(Pose::from_parts(
        Vector3::new(p[0], p[1], p[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(quat.w, quat.x, quat.y, quat.z)),
    ))
}

/// Object poses read from a message, and what was refused in it (one line per object naming
/// it and why: an empty name, a name given twice in one message (the first is kept: an
/// overwrite is never silent), a non-finite position, a quaternion that is not unit).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckedPoses {
    pub poses: BTreeMap<String, Pose>,
    pub refused: Vec<String>,
}

fn checked<'a>(
    channel: &str,
    objects: impl Iterator<Item = (&'a str, &'a [f64], &'a [f64])>,
) -> CheckedPoses {
    let mut out = CheckedPoses::default();
    for (name, p, q) in objects {
        if name.trim().is_empty() {
            out.refused
                .push(format!("{channel}: an object with an empty name refused"));
            continue;
        }
        if out.poses.contains_key(name) {
            out.refused.push(format!(
                "{channel}: object '{name}' given twice in one message: the second refused"
            ));
            continue;
        }
        match pose(p, q) {
            Ok(pose) => {
                out.poses.insert(name.to_string(), pose);
            }
            Err(e) => out
                .refused
                .push(format!("{channel}: object '{name}' refused: {e}")),
        }
    }
    out
}

/// The object poses of OBJECT_POSES (perception) that are not stale, checked.
pub fn checked_perceived_poses(msg: &object_poses_t) -> CheckedPoses {
    checked(
        "OBJECT_POSES",
        msg.objects
            .iter()
            .filter(|o| !o.stale)
            .map(|o| (o.name.as_str(), &o.position[..], &o.orientation[..])),
    )
}

/// The object poses of SIM_SCENE_STATE (the simulator's ground truth), checked.
pub fn checked_scene_poses(msg: &sim_scene_state_t) -> CheckedPoses {
    checked(
        "SIM_SCENE_STATE",
        msg.objects
            .iter()
            .map(|o| (o.name.as_str(), &o.position[..], &o.orientation[..])),
    )
}

/// The valid object poses of OBJECT_POSES that are not stale ([`checked_perceived_poses`]
/// without the refusals).
pub fn perceived_poses(msg: &object_poses_t) -> BTreeMap<String, Pose> {
    checked_perceived_poses(msg).poses
}

/// The valid object poses of SIM_SCENE_STATE ([`checked_scene_poses`] without the refusals).
pub fn scene_poses(msg: &sim_scene_state_t) -> BTreeMap<String, Pose> {
    checked_scene_poses(msg).poses
}

/// Counts every refused object pose as an error and logs the first of each message.
fn count_refused(c: &CheckedPoses, stats: &ServiceStats) {
    for _ in &c.refused {
        stats.count_error();
    }
    if let Some(first) = c.refused.first() {
        log::warn!(
            "{first}{}",
            if c.refused.len() > 1 {
                format!(" (and {} more in the message)", c.refused.len() - 1)
            } else {
                String::new()
            }
        );
    }
}

/// Runs until the task finishes or aborts (then returns) or `shutdown`. Gripper requests go to
/// the executor (GRIPPER_REQUEST), which signs and forwards them to the robot unless it is stopped
/// or paused; its refusals (ERROR_REPLY) fail the step.
pub fn run(
    lcm: &Lcm,
    seq: &mut Sequencer,
    source: PoseSource,
    clock: Arc<dyn Clock>,
    stats: Arc<ServiceStats>,
    shutdown: &Shutdown,
) -> Result<(), apprentice_lcm::LcmError> {
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 16)?;
    let scene = lcm.subscribe_on(channels::SIM_SCENE_STATE, 16)?;
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 64)?;
    let plans = lcm.subscribe_on(channels::PLAN, 16)?;
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 16)?;
    let exec = lcm.subscribe_on(channels::EXEC_STATUS, 64)?;
    let commands = lcm.subscribe_on(channels::SEQUENCER_COMMAND, 16)?;
    stats.set_state(heartbeat_t::STATE_OK, "running");
    let required = seq.required_objects();
    while !shutdown.requested() {
        // 5 ms of the clock's time (a simulation at 5x: 1 ms of wall time), so that the line
        // watch reacts within a simulation step or so however fast the simulation runs.
        std::thread::sleep(Duration::from_secs_f64(
            0.005 / clock.speed().clamp(0.2, 20.0),
        ));
        while let Ok(m) = poses.recv_timeout(Duration::ZERO) {
            stats.count_in();
            if source == PoseSource::Perception {
                let c = checked_perceived_poses(&m.msg);
                count_refused(&c, &stats);
                let map = c.poses;
                // Before the start, a set with every object the first step needs; then any
                // (an object hidden at the start is taken when it is first seen).
                if !seq.waiting_start_inputs() || required.iter().all(|r| map.contains_key(r)) {
                    seq.on_object_poses(map);
                }
            }
        }
        while let Ok(m) = scene.recv_timeout(Duration::ZERO) {
            stats.count_in();
            if source == PoseSource::SimGroundTruth {
                let c = checked_scene_poses(&m.msg);
                count_refused(&c, &stats);
                seq.on_object_poses(c.poses);
            }
        }
        let mut last = None;
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            last = Some(m.msg);
        }
        if let Some(rs) = last {
            stats.count_in();
            if let Err(e) = seq.on_robot_state(&rs) {
                stats.count_error();
                log::warn!("{e}");
            }
        }
        while let Ok(m) = plans.recv_timeout(Duration::ZERO) {
            seq.on_plan(&m.msg);
        }
        while let Ok(m) = errors.recv_timeout(Duration::ZERO) {
            seq.on_error_reply(&m.msg);
        }
        while let Ok(m) = exec.recv_timeout(Duration::ZERO) {
            seq.on_exec_status(&m.msg);
        }
        while let Ok(m) = commands.recv_timeout(Duration::ZERO) {
            seq.on_command(&m.msg);
        }
        for o in seq.tick(clock.now_utime()) {
            let r = match &o {
                Output::PlanRequest(m) => lcm.publish_on(channels::PLAN_REQUEST, m),
                Output::Approval(m) => lcm.publish_on(channels::PLAN_APPROVAL, m),
                Output::Gripper(m) => lcm.publish_on(channels::GRIPPER_REQUEST, m),
                Output::Control(m) => lcm.publish_on(channels::EXEC_CONTROL, m),
                Output::Step(m) => {
                    log::info!(
                        "step {}/{} phase {}: {}",
                        m.step,
                        m.num_steps,
                        m.phase,
                        m.detail
                    );
                    lcm.publish_on(channels::TASK_STEP, m)
                }
                Output::Status(m) => lcm.publish_on(channels::TASK_STATUS, m),
            };
            match r {
                Ok(()) => stats.count_out(),
                Err(e) => {
                    stats.count_error();
                    log::warn!("publish: {e}");
                }
            }
        }
        if seq.done() {
            // Publish the final status once more, then return.
            let _ = lcm.publish_on(channels::TASK_STATUS, &seq.final_status(clock.now_utime()));
            return Ok(());
        }
    }
    Ok(())
}
