//! The sequencer's configuration: what to do when a step fails, tolerances and timing.

use crate::SERVICE;

/// What to do when a step fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorMode {
    /// Wait for SEQUENCER_COMMAND (retry, skip, abort, nudge).
    Manual,
    /// Shared autonomy's scripted operator: nudge by the observed error, retry unsolved plans.
    Scripted,
    /// No operator: a missed keyframe is ignored, an unsolved step is replanned then aborted.
    Autonomous,
}

/// Tolerances and timing. Defaults in brackets.
#[derive(Debug, Clone)]
pub struct SequencerConfig {
    /// Keyframe reached when every effector is within this distance [0.01 m] and angle
    /// [0.1 rad] of the plan's end pose.
    pub keyframe_tolerance_m: f64,
    pub keyframe_tolerance_rad: f64,
    /// Publish PLAN_APPROVAL for each plan (scripted approval) [false].
    pub auto_approve: bool,
    pub operator: OperatorMode,
    /// Nudges per step before the scripted operator accepts the miss [3].
    pub max_nudges: u32,
    /// The scripted operator watches every move-in-line while it runs: when a hand is further
    /// from its line than this fraction of the line's lateral tolerance [0.5], it pauses the
    /// executor, nudges the hand back onto the line and replans the rest of the step, up to
    /// `max_corrections` [4] times per step. 0 turns the watch off.
    pub line_watch_fraction: f64,
    pub max_corrections: u32,
    /// Replans of a step whose plan failed [2].
    pub max_retries: u32,
    /// Give up waiting for a plan (then the step failed) [30 s].
    pub plan_timeout_s: f64,
    /// Give up waiting for the pose of an object a step needs [30 s].
    pub object_timeout_s: f64,
    /// Give up waiting for the executor to start or finish a plan [60 s].
    pub exec_timeout_s: f64,
    /// Wait after gripper commands [0.8 s].
    pub gripper_settle_s: f64,
    /// Knots per segment [8], tool speed for the segment duration [0.15 m/s], shortest segment [1.5 s].
    pub num_knots: usize,
    /// Knots per segment for robots that balance (support contacts) [16]: the executor
    /// interpolates joints between knots, and only at knots are the feet exactly fixed.
    pub balance_knots: usize,
    pub tool_speed_mps: f64,
    pub min_duration_s: f64,
    /// Every request asks the planner to keep the knots this far inside the joint limits [0
    /// rad]: the reactive executor commands past the plan where the arm tracks short of it,
    /// and cannot past a limit (a door-button grasp planned with the elbow 0.05 rad from its
    /// limit under a 0.06 rad tracking error ended 16 mm outside its learned constraint; three
    /// nudges to the same pose did not move it). The planner drops the margin for a request
    /// that does not solve with it. `apprentice demo --executor reactive` uses 0.1.
    pub joint_limit_margin_rad: f64,
    /// Planner time budget per request [5 s].
    pub plan_budget_s: f64,
    /// Seed of the planner's multi-start (plus the attempt number).
    pub plan_seed: u64,
    /// Start without waiting for a START command [true].
    pub autostart: bool,
    /// Sender name in request headers.
    pub sender: String,
    /// Planner cost weights of every request [the planner's defaults].
    pub weights: apprentice_contract::Weights,
    /// The scene the task runs in [None]: a hand that closes on a hinged object (a door) is then
    /// kept on its circle about the hinge at every knot of the step plans while it holds it
    /// (`PlanRequest.circles`, through the tool point where it grasped, within
    /// [`crate::HINGE_CIRCLE_TOLERANCE_M`]). With `collision` its scene is used when this is None.
    pub scene: Option<apprentice_scene::Scene>,
    /// Collision avoidance in step requests: the scene's solids, held objects and the step's
    /// allowed contacts (see [`crate::collision`]) [None: requests without `collision`].
    pub collision: Option<crate::collision::CollisionConfig>,
}

impl SequencerConfig {
    /// The scene of the task: `scene`, else the collision term's.
    pub fn task_scene(&self) -> Option<&apprentice_scene::Scene> {
        self.scene
            .as_ref()
            .or(self.collision.as_ref().map(|c| &c.scene))
    }
}

impl Default for SequencerConfig {
    fn default() -> Self {
        SequencerConfig {
            keyframe_tolerance_m: 0.01,
            keyframe_tolerance_rad: 0.1,
            auto_approve: false,
            operator: OperatorMode::Manual,
            max_nudges: 3,
            line_watch_fraction: 0.5,
            max_corrections: 4,
            max_retries: 2,
            plan_timeout_s: 30.0,
            object_timeout_s: 30.0,
            exec_timeout_s: 60.0,
            gripper_settle_s: 0.8,
            num_knots: 8,
            balance_knots: 16,
            tool_speed_mps: 0.15,
            min_duration_s: 1.5,
            joint_limit_margin_rad: 0.0,
            plan_budget_s: 5.0,
            plan_seed: 0,
            autostart: true,
            sender: SERVICE.to_string(),
            weights: apprentice_contract::Weights::default(),
            scene: None,
            collision: None,
        }
    }
}
