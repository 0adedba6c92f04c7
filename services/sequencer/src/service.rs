//! The bus loop of `apprentice-sequencer`: subscribe, feed the [`Sequencer`], publish its output.

use crate::{Output, Sequencer};
use apprentice_contract::Pose;
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{object_poses_t, sim_scene_state_t};
use apprentice_lcmtypes::channels;
use apprentice_service::command_auth::Signer;
use apprentice_service::{Clock, ServiceStats, Shutdown, SystemClock};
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

/// A pose from a message's position [x, y, z] and orientation [w, x, y, z]; None when either
/// has the wrong length.
fn pose(p: &[f64], q: &[f64]) -> Option<Pose> {
    if p.len() != 3 || q.len() != 4 {
        return None;
    }
    Some(Pose::from_parts(
        Vector3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
    ))
}

/// The object poses of OBJECT_POSES (perception) that are not stale.
pub fn perceived_poses(msg: &object_poses_t) -> BTreeMap<String, Pose> {
    msg.objects
        .iter()
        .filter(|o| !o.stale)
        .filter_map(|o| Some((o.name.clone(), pose(&o.position, &o.orientation)?)))
        .collect()
}

/// The object poses of SIM_SCENE_STATE (the simulator's ground truth).
pub fn scene_poses(msg: &sim_scene_state_t) -> BTreeMap<String, Pose> {
    msg.objects
        .iter()
        .filter_map(|o| Some((o.name.clone(), pose(&o.position, &o.orientation)?)))
        .collect()
}

/// Runs until the task finishes or aborts (then returns) or `shutdown`; gripper commands unsigned.
pub fn run(
    lcm: &Lcm,
    seq: &mut Sequencer,
    source: PoseSource,
    clock: Arc<dyn Clock>,
    stats: Arc<ServiceStats>,
    shutdown: &Shutdown,
) -> Result<(), apprentice_lcm::LcmError> {
    run_signed(lcm, seq, source, clock, stats, shutdown, None)
}

/// [`run`], signing every GRIPPER_COMMAND with `signer` when given
/// (`apprentice_service::command_auth`).
pub fn run_signed(
    lcm: &Lcm,
    seq: &mut Sequencer,
    source: PoseSource,
    clock: Arc<dyn Clock>,
    stats: Arc<ServiceStats>,
    shutdown: &Shutdown,
    mut signer: Option<Signer>,
) -> Result<(), apprentice_lcm::LcmError> {
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 16)?;
    let scene = lcm.subscribe_on(channels::SIM_SCENE_STATE, 16)?;
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 64)?;
    let plans = lcm.subscribe_on(channels::PLAN, 16)?;
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 16)?;
    let exec = lcm.subscribe_on(channels::EXEC_STATUS, 64)?;
    let commands = lcm.subscribe_on(channels::SEQUENCER_COMMAND, 16)?;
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
                let map = perceived_poses(&m.msg);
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
                seq.on_object_poses(scene_poses(&m.msg));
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
                Output::Gripper(m) => {
                    let mut m = m.clone();
                    if let Some(s) = &mut signer {
                        s.sign(
                            channels::GRIPPER_COMMAND.name(),
                            &mut m,
                            SystemClock.now_utime(),
                        );
                    }
                    lcm.publish_on(channels::GRIPPER_COMMAND, &m)
                }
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
