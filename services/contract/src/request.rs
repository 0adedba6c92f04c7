//! Planner requests: what the sequencer (or any peer) asks `apprentice-planner` to solve.
//!
//! [`PlanRequest`] is the JSON carried in `plan_request_t.request_json`
//! (`lcmtypes/schemas/plan_request.schema.json`). Its effector goals are [`EffectorRequest`]s as
//! [`crate::clearn::TaskModel::plan_requests`] makes them: every frame resolved to a fixed world
//! pose, constraints in that frame.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use nalgebra::Vector3;

use crate::constraints::{
    Constraint, FrameRef, GoalFrame, Gripper, MoveInLine, PoseTarget, Residual, Role,
};
use crate::pose::Pose;

/// Straight-line segment in the world for one effector frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LineRequest {
    pub start: Pose,
    pub end: Pose,
    pub constraint: MoveInLine,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EffectorRequest {
    pub role: Role,
    pub ee_frame: String,
    /// `frame` is `Fixed` (a world pose) after resolution.
    pub goal: GoalFrame,
    /// In the goal frame, for the robot's end-effector frame.
    pub constraints: Vec<Constraint>,
    /// Nominal world pose of the robot's end-effector frame at the goal (θ = 0).
    pub nominal_world: Pose,
    pub gripper: Gripper,
    pub hold: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<LineRequest>,
}

impl EffectorRequest {
    /// `frame` moved to the world pose `goal` (0.5 mm, 0.01 rad), the gripper as given: an
    /// operator's nudge or a teach move.
    pub fn to_world_pose(frame: &str, goal: Pose, gripper: Gripper) -> Self {
        EffectorRequest {
            role: frame.to_string(),
            ee_frame: frame.to_string(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![Constraint::PoseTarget(PoseTarget {
                pose: goal,
                position_tolerance_m: 5e-4,
                orientation_tolerance_rad: Some(0.01),
            })],
            nominal_world: goal,
            gripper,
            hold: false,
            line: None,
        }
    }
}

/// One planner request: the segment from the previous step to step `step`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SegmentRequest {
    pub task: String,
    pub robot: String,
    pub step: usize,
    pub effectors: Vec<EffectorRequest>,
}

/// One segment to plan: knot 0 is `start`; knots 1..num_knots are optimised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// Robot name; empty = whichever robot the planner serves.
    #[serde(default)]
    pub robot: String,
    /// Task and step this segment belongs to (informational, from `SegmentRequest`).
    #[serde(default)]
    pub task: String,
    #[serde(default)]
    pub step: usize,
    /// Full start configuration (all coordinates, in model order).
    pub start: Vec<f64>,
    /// Effector goals, as `TaskModel::plan_requests` makes them: each constraint
    /// applies at the final knot; a `line` applies at every knot.
    #[serde(default)]
    pub effectors: Vec<EffectorRequest>,
    /// Further constraints at chosen knots (e.g. a TSR held along the whole segment).
    #[serde(default)]
    pub knot_constraints: Vec<KnotConstraint>,
    /// Tool points kept on a circle about an axis at chosen knots (a hand holding a door on its
    /// hinge). Left out of the JSON when empty, as requests were before it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub circles: Vec<CircleConstraint>,
    /// Knots including the start (>= 2) [8].
    #[serde(default = "default_knots")]
    pub num_knots: usize,
    /// Segment duration in seconds; when set, joint velocity limits bind between knots. When
    /// absent the knots are 1 s apart for the cost and velocities are not bounded.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Coordinates held at their start value.
    #[serde(default)]
    pub fixed_joints: Vec<String>,
    /// Joint groups held at their start value.
    #[serde(default)]
    pub fixed_groups: Vec<String>,
    /// Quasi-static balance (legged robots).
    #[serde(default)]
    pub balance: Option<Balance>,
    /// Posture of the eq. 1 nominal term [the start].
    #[serde(default)]
    pub nominal: Option<Vec<f64>>,
    #[serde(default)]
    pub weights: Weights,
    #[serde(default)]
    pub options: SolverOptions,
    /// Collision avoidance (scene objects, clearance, allowed contacts). Absent: no collision
    /// term.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision: Option<crate::collision::CollisionRequest>,
}

fn default_knots() -> usize {
    8
}

/// Constraints on one frame at chosen knots, in a goal frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KnotConstraint {
    /// Name of the target frame in the report (e.g. the object's name).
    pub target_frame: String,
    pub ee_frame: String,
    pub goal: GoalFrame,
    pub constraints: Vec<Constraint>,
    /// Knot indices (1..num_knots); empty = every optimised knot.
    #[serde(default)]
    pub knots: Vec<usize>,
}

/// A frame's origin kept on a circle about an axis (world frame) at chosen knots: at
/// `radius_m` from the axis and `height_m` along it (from `axis_point`, in the direction of
/// `axis`), each within `tolerance_m` together (the distance to the circle). A hand holding a
/// hinged object turns it about the hinge only while it stays where it grasped: a path that
/// leaves the circle pulls the hand off the handle (the simulator lets go at 2 grasp radii + 2 cm
/// from the handle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CircleConstraint {
    /// Name of the target in the report (e.g. `hinge:door`).
    pub target_frame: String,
    pub ee_frame: String,
    /// A point of the axis (world, m).
    pub axis_point: [f64; 3],
    /// The axis direction (world; normalised by the planner, must not be zero).
    pub axis: [f64; 3],
    /// Distance of the frame's origin from the axis (m, > 0).
    pub radius_m: f64,
    /// Its coordinate along the axis, from `axis_point` (m).
    pub height_m: f64,
    /// Distance to the circle accepted (m, >= 0).
    pub tolerance_m: f64,
    /// Knot indices (1..num_knots); empty = every optimised knot.
    #[serde(default)]
    pub knots: Vec<usize>,
}

impl CircleConstraint {
    /// `(ρ − radius, h − height)` of the world point `p`: its radial distance `ρ` from the axis
    /// and its coordinate `h` along it, against the circle's.
    pub fn offsets(&self, p: &Vector3<f64>) -> (f64, f64) {
        let a = Vector3::from(self.axis).normalize();
        let v = p - Vector3::from(self.axis_point);
        let h = a.dot(&v);
        let rho = (v - a * h).norm();
        (rho - self.radius_m, h - self.height_m)
    }

    /// Distance of `p` from the circle beyond the tolerance (0 on it).
    pub fn residual(&self, p: &Vector3<f64>) -> Residual {
        let (dr, dh) = self.offsets(p);
        Residual {
            position_m: ((dr * dr + dh * dh).sqrt() - self.tolerance_m).max(0.0),
            rotation_rad: 0.0,
        }
    }

    /// The circle through the world point `p` about the axis through `axis_point` along `axis`
    /// (its radius and height those of `p`).
    pub fn through(
        target_frame: &str,
        ee_frame: &str,
        axis_point: [f64; 3],
        axis: [f64; 3],
        p: &Vector3<f64>,
        tolerance_m: f64,
    ) -> CircleConstraint {
        let mut c = CircleConstraint {
            target_frame: target_frame.to_string(),
            ee_frame: ee_frame.to_string(),
            axis_point,
            axis,
            radius_m: 0.0,
            height_m: 0.0,
            tolerance_m,
            knots: Vec::new(),
        };
        let (r, h) = c.offsets(p);
        c.radius_m = r;
        c.height_m = h;
        c
    }
}

/// Feet fixed at their start poses and the centre of mass inside the support polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Balance {
    /// Support polygon shrink (m) [0.02].
    #[serde(default = "default_margin")]
    pub margin_m: f64,
    /// Support contacts to use; empty = all of the robot's.
    #[serde(default)]
    pub contacts: Vec<String>,
}

fn default_margin() -> f64 {
    0.02
}

/// Eq. 1 weights (scalar multiples of the identity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Weights {
    /// `(q_nom - q_j)ᵀ W (q_nom - q_j)` [1.0]
    pub nominal: f64,
    /// `q̇_jᵀ W_v q̇_j`, finite differences over the knot spacing [1.0]
    pub velocity: f64,
    /// `q̈_jᵀ W_a q̈_j` [0.1]
    pub acceleration: f64,
    /// `W_g ‖p_ee(q_K) − F(θ)·p_nom‖²` per effector at the final knot, in 1/m² [10000]: pulls the
    /// hand towards the demonstrated mean (`nominal_world`) inside its constraints. Eq. 1 alone
    /// (joint-space terms) puts the hand on the face of a learned TSR nearest the start, and a
    /// TSR learned from seven demonstrations is wider than what was shown (the kb's 3.5σ bounds);
    /// the demonstrated mean is where the demonstrations agree. 0 = the paper's eq. 1 exactly.
    pub goal_position: f64,
    /// `W_a ‖R_ee a − b‖²` for each parallel CAD lock of an effector goal (`((R_ee a)·b)²` for a
    /// perpendicular one) at the final knot [1000]: the lock's exact direction, not the edge of
    /// its tolerance. A keyframe left at the edge of its lock leaves the next move-in-line (whose
    /// orientation may turn by its own small tolerance only) unable to meet the next lock.
    pub goal_axis: f64,
    /// `W_o ‖log(R_nom⁻¹ R_ee)‖²` per effector goal without CAD locks, at the final knot, in
    /// 1/rad² [100]: the demonstrated mean orientation. Where the demonstrations left the
    /// orientation loose (an approach) it pre-orients the hand as the demonstrator did, instead of
    /// leaving the whole turn to the next, tight keyframe. Not with locks: one lock means the spin
    /// about it was free (its mean is arbitrary), two hold the orientation through `goal_axis`.
    pub goal_orientation: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Weights {
            nominal: 1.0,
            velocity: 1.0,
            acceleration: 0.1,
            goal_position: 10000.0,
            goal_axis: 1000.0,
            goal_orientation: 100.0,
        }
    }
}

/// SQP parameters; the defaults are TrajOpt's where it has them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SolverOptions {
    /// Seed of the multi-start RNG [0].
    pub seed: u64,
    /// Wall-time budget in seconds, all starts together [2.0].
    pub time_budget_s: f64,
    /// Subproblem solves allowed per start [400].
    pub max_qp_solves: usize,
    /// Starts (the first from the start configuration, the others perturbed) [3].
    pub max_starts: usize,
    /// Constraint violation (m, rad) accepted as satisfied by the solver [1e-7].
    pub feasibility_tol: f64,
    /// Initial trust radius (rad or m per coordinate) [0.2].
    pub trust_radius: f64,
    /// Initial l1 penalty [100].
    pub penalty: f64,
    /// Penalty multiplier per raise [10].
    pub penalty_factor: f64,
    /// Largest penalty before declaring the request infeasible [1e6].
    pub max_penalty: f64,
    /// Every knot after the start kept this far inside the joint limits (rad, or m for a
    /// prismatic joint) [0]: room for a closed-loop executor to command past the plan where
    /// the arm tracks short of it (a start within the margin bounds its coordinate instead). A
    /// request that does not solve with the margin is solved again without it. (Left out of
    /// the JSON when 0, as requests were before it.)
    #[serde(skip_serializing_if = "is_zero")]
    pub joint_limit_margin: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            seed: 0,
            time_budget_s: 2.0,
            max_qp_solves: 400,
            max_starts: 3,
            feasibility_tol: 1e-7,
            trust_radius: 0.2,
            penalty: 100.0,
            penalty_factor: 10.0,
            max_penalty: 1e6,
            joint_limit_margin: 0.0,
        }
    }
}
