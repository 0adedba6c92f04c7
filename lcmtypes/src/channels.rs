//! The one table of channel names and their message types. Services subscribe and publish
//! through these constants, never through string literals.

use apprentice_lcm::Channel;

use crate::apprentice::{
    bench_t, error_reply_t, heartbeat_t, kb_delete_t, kb_demo_t, kb_fetch_task_t, kb_learn_entry_t,
    kb_learn_task_t, kb_query_t, kb_reply_t, kb_submit_task_t, kb_task_model_t, object_poses_t,
    plan_request_t, plan_t, tag_detections_t,
};
use crate::apprentice::{
    control_tick_t, exec_control_t, exec_status_t, gripper_request_t, plan_approval_t,
};
use crate::apprentice::{
    gripper_command_t, joint_command_t, sim_clock_t, sim_reset_t, sim_scene_state_t,
};
use crate::apprentice::{sequencer_command_t, task_status_t, task_step_t};
use crate::bot_core::{image_t, pose_t, robot_state_t};

/// Every service publishes a heartbeat here at 1 Hz.
pub const HEARTBEAT: Channel<heartbeat_t> = Channel::new("HEARTBEAT");
/// Error replies to requests that could not be served (request id echoed).
pub const ERROR_REPLY: Channel<error_reply_t> = Channel::new("ERROR_REPLY");
/// Camera images (bot_core-compatible).
pub const CAMERA_IMAGE: Channel<image_t> = Channel::new("CAMERA_IMAGE");
/// Robot joint state (bot_core-compatible), from the robot driver or the simulator.
pub const ROBOT_STATE: Channel<robot_state_t> = Channel::new("EST_ROBOT_STATE");
/// Camera pose in the robot base frame.
pub const CAMERA_POSE: Channel<pose_t> = Channel::new("CAMERA_POSE");
/// AprilTag detections per camera image (apprentice-perception).
pub const TAG_DETECTIONS: Channel<tag_detections_t> = Channel::new("TAG_DETECTIONS");
/// Tracked object poses in the robot base frame (apprentice-perception).
pub const OBJECT_POSES: Channel<object_poses_t> = Channel::new("OBJECT_POSES");
/// Knowledge base requests (apprentice-kb) and replies.
pub const KB_DEMO: Channel<kb_demo_t> = Channel::new("KB_DEMO");
pub const KB_LEARN_ENTRY: Channel<kb_learn_entry_t> = Channel::new("KB_LEARN_ENTRY");
pub const KB_QUERY: Channel<kb_query_t> = Channel::new("KB_QUERY");
pub const KB_TASK_LEARN: Channel<kb_learn_task_t> = Channel::new("KB_TASK_LEARN");
pub const KB_TASK_FETCH: Channel<kb_fetch_task_t> = Channel::new("KB_TASK_FETCH");
pub const KB_DELETE: Channel<kb_delete_t> = Channel::new("KB_DELETE");
pub const KB_TASK_SUBMIT: Channel<kb_submit_task_t> = Channel::new("KB_TASK_SUBMIT");
pub const KB_REPLY: Channel<kb_reply_t> = Channel::new("KB_REPLY");
pub const KB_TASK_MODEL: Channel<kb_task_model_t> = Channel::new("KB_TASK_MODEL");
/// Plan requests to the planner (request id echoed on PLAN or ERROR_REPLY).
pub const PLAN_REQUEST: Channel<plan_request_t> = Channel::new("PLAN_REQUEST");
/// Plans from the planner.
pub const PLAN: Channel<plan_t> = Channel::new("PLAN");
/// Joint position targets for the robot (executor -> robot driver / apprentice-sim).
pub const ROBOT_COMMAND: Channel<joint_command_t> = Channel::new("ROBOT_COMMAND");
/// Open/close one end effector's gripper (executor -> robot driver / apprentice-sim).
pub const GRIPPER_COMMAND: Channel<gripper_command_t> = Channel::new("GRIPPER_COMMAND");
/// Gripper requests to the executor (sequencer / console / CLI -> executor), forwarded by it on
/// GRIPPER_COMMAND unless stopped or paused (refusals on ERROR_REPLY).
pub const GRIPPER_REQUEST: Channel<gripper_request_t> = Channel::new("GRIPPER_REQUEST");
/// The simulation clock (apprentice-sim, every step); services may follow it instead of wall time.
pub const SIM_CLOCK: Channel<sim_clock_t> = Channel::new("SIM_CLOCK");
/// Reset the simulated scene (answered on SIM_SCENE_STATE with last_reset_id echoed).
pub const SIM_RESET: Channel<sim_reset_t> = Channel::new("SIM_RESET");
/// Ground truth of the simulated scene and the task's physical success checks (apprentice-sim).
pub const SIM_SCENE_STATE: Channel<sim_scene_state_t> = Channel::new("SIM_SCENE_STATE");
/// `apprentice bench lcm` traffic.
pub const BENCH_PING: Channel<bench_t> = Channel::new("BENCH_PING");
pub const BENCH_PONG: Channel<bench_t> = Channel::new("BENCH_PONG");

/// Operator approval (or rejection) of a previewed plan, naming its plan id (apprentice-executor).
pub const PLAN_APPROVAL: Channel<plan_approval_t> = Channel::new("PLAN_APPROVAL");
/// Stop / pause / resume / clear stop (apprentice-executor).
pub const EXEC_CONTROL: Channel<exec_control_t> = Channel::new("EXEC_CONTROL");
/// Execution state and tracking error (apprentice-executor).
pub const EXEC_STATUS: Channel<exec_status_t> = Channel::new("EXEC_STATUS");
/// The reactive executor's controller ticks: inputs, active constraints, outputs, solve time
/// (apprentice-executor --mode reactive, at a decimated rate or every tick with --log-ticks all).
pub const CONTROL_TICK: Channel<control_tick_t> = Channel::new("CONTROL_TICK");

/// The running task's current step, phase and plan to preview (apprentice-sequencer).
pub const TASK_STEP: Channel<task_step_t> = Channel::new("TASK_STEP");
/// The running task as a whole: state, step, interventions (apprentice-sequencer).
pub const TASK_STATUS: Channel<task_status_t> = Channel::new("TASK_STATUS");
/// Operator decisions for the sequencer: start, retry, skip, abort, nudge.
pub const SEQUENCER_COMMAND: Channel<sequencer_command_t> = Channel::new("SEQUENCER_COMMAND");
/// Start the learned task `task_name` (the operator console's Start): `apprentice up` starts
/// apprentice-sequencer for it (the model fetched from the KB), replacing an idle one.
pub const TASK_START: Channel<kb_fetch_task_t> = Channel::new("TASK_START");

/// Every channel in this table with its type name, for tools and tests.
pub const ALL: &[(&str, &str)] = &[
    (PLAN_APPROVAL.name(), PLAN_APPROVAL.type_name()),
    (EXEC_CONTROL.name(), EXEC_CONTROL.type_name()),
    (EXEC_STATUS.name(), EXEC_STATUS.type_name()),
    (CONTROL_TICK.name(), CONTROL_TICK.type_name()),
    (HEARTBEAT.name(), HEARTBEAT.type_name()),
    (ERROR_REPLY.name(), ERROR_REPLY.type_name()),
    (CAMERA_IMAGE.name(), CAMERA_IMAGE.type_name()),
    (ROBOT_STATE.name(), ROBOT_STATE.type_name()),
    (CAMERA_POSE.name(), CAMERA_POSE.type_name()),
    (TAG_DETECTIONS.name(), TAG_DETECTIONS.type_name()),
    (OBJECT_POSES.name(), OBJECT_POSES.type_name()),
    (KB_DEMO.name(), KB_DEMO.type_name()),
    (KB_LEARN_ENTRY.name(), KB_LEARN_ENTRY.type_name()),
    (KB_QUERY.name(), KB_QUERY.type_name()),
    (KB_TASK_LEARN.name(), KB_TASK_LEARN.type_name()),
    (KB_TASK_FETCH.name(), KB_TASK_FETCH.type_name()),
    (KB_DELETE.name(), KB_DELETE.type_name()),
    (KB_TASK_SUBMIT.name(), KB_TASK_SUBMIT.type_name()),
    (KB_REPLY.name(), KB_REPLY.type_name()),
    (KB_TASK_MODEL.name(), KB_TASK_MODEL.type_name()),
    (PLAN_REQUEST.name(), PLAN_REQUEST.type_name()),
    (PLAN.name(), PLAN.type_name()),
    (ROBOT_COMMAND.name(), ROBOT_COMMAND.type_name()),
    (GRIPPER_COMMAND.name(), GRIPPER_COMMAND.type_name()),
    (GRIPPER_REQUEST.name(), GRIPPER_REQUEST.type_name()),
    (SIM_CLOCK.name(), SIM_CLOCK.type_name()),
    (SIM_RESET.name(), SIM_RESET.type_name()),
    (SIM_SCENE_STATE.name(), SIM_SCENE_STATE.type_name()),
    (BENCH_PING.name(), BENCH_PING.type_name()),
    (BENCH_PONG.name(), BENCH_PONG.type_name()),
    (TASK_STEP.name(), TASK_STEP.type_name()),
    (TASK_STATUS.name(), TASK_STATUS.type_name()),
    (SEQUENCER_COMMAND.name(), SEQUENCER_COMMAND.type_name()),
    (TASK_START.name(), TASK_START.type_name()),
];

#[cfg(test)]
mod tests {
    #[test]
    fn channel_names_are_unique_and_valid() {
        let mut names: Vec<&str> = super::ALL.iter().map(|(n, _)| *n).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), super::ALL.len());
        assert!(names
            .iter()
            .all(|n| apprentice_lcm::packet::valid_channel(n)));
    }
}
