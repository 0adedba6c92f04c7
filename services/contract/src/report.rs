//! What `apprentice-planner` answers: the [`Plan`] (its joint trajectory travels typed in `plan_t`)
//! and the [`PlanReport`] carried in `plan_t.report_json`
//! (`lcmtypes/schemas/plan_report.schema.json`): the solver's [`Status`] and a per-constraint,
//! per-knot residual [`Report`] in metres and radians.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Solver outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Status {
    /// Every constraint satisfied; the trajectory is a local optimum of eq. 1.
    Solved,
    /// The penalty reached its maximum with constraints still violated: these ones, by these
    /// amounts (the best start's).
    Infeasible { violated: Vec<ResidualEntry> },
    /// Subproblem budget exhausted before convergence.
    IterationLimit,
    /// Time budget exhausted before convergence.
    Timeout,
}

impl Status {
    pub fn is_solved(&self) -> bool {
        matches!(self, Status::Solved)
    }
    /// The `plan_t.STATUS_*` code.
    pub fn code(&self) -> i8 {
        match self {
            Status::Solved => 0,
            Status::Infeasible { .. } => 1,
            Status::IterationLimit => 2,
            Status::Timeout => 3,
        }
    }
}

/// The residual of one constraint at one knot (0 = satisfied).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ResidualEntry {
    /// `pose_target`, `tsr`, `axis_lock`, `move_in_line`, `foot_fixed`, `com_support`,
    /// `joint_limits`, `joint_velocity`.
    pub constraint: String,
    /// Effector role / support contact name ("" for whole-robot constraints).
    pub effector: String,
    /// The robot frame constrained.
    pub frame: String,
    /// What it is constrained relative to (`goal:<role>`, `line:<role>`, `world`, ...).
    pub target_frame: String,
    pub knot: usize,
    pub position_m: f64,
    pub rotation_rad: f64,
    /// e.g. the coordinate of a limit residual (velocity residuals are in rad/s, in
    /// `rotation_rad`).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
    pub satisfied: bool,
}

/// One SQP step (accepted or not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SqpIteration {
    pub start: usize,
    pub qp: usize,
    pub merit: f64,
    pub cost: f64,
    pub violation: f64,
    pub trust_radius: f64,
    pub penalty: f64,
    /// Actual / predicted merit improvement.
    pub ratio: f64,
    pub accepted: bool,
}

/// Everything the operator needs to see why a plan looks the way it does.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Report {
    pub residuals: Vec<ResidualEntry>,
    pub max_position_m: f64,
    pub max_rotation_rad: f64,
    /// Eq. 1 cost of the returned trajectory.
    pub cost: f64,
    pub starts: usize,
    pub qp_solves: usize,
    pub penalty_raises: usize,
    pub seed: u64,
    pub history: Vec<SqpIteration>,
}

/// The result of `apprentice_planner::plan`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Plan {
    pub status: Status,
    pub joint_names: Vec<String>,
    /// `q[knot][coordinate]`, knot 0 = start.
    pub q: Vec<Vec<f64>>,
    /// Knot times in seconds.
    pub t: Vec<f64>,
    pub report: Report,
}

/// `plan_t.report_json`: the solver's outcome and the residual report of the returned trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanReport {
    pub status: Status,
    pub report: Report,
    /// A PPCA plan's model and target (issue 16), run by the executor's reactive mode; absent
    /// for a planner's plan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ppca: Option<crate::ppca::PpcaPlan>,
}

impl PlanReport {
    pub fn of(plan: &Plan) -> PlanReport {
        PlanReport {
            status: plan.status.clone(),
            report: plan.report.clone(),
            ppca: None,
        }
    }

    /// The most violated constraint (an infeasible status lists them worst first), as
    /// "move_in_line right line:right knot 7 0.0000 m / 0.0101 rad", or for a collision entry
    /// the pair and the planner's detail, "collision right_gripper_palm / container/wall+y knot 1
    /// 0.0014 m inside the margin (distance 0.0036 m, margin 0.0050 m)"; None when none is named.
    pub fn worst_violation(&self) -> Option<String> {
        let Status::Infeasible { violated } = &self.status else {
            return None;
        };
        let w = violated.first()?;
        if w.constraint == "collision" {
            return Some(format!(
                "collision {} / {} knot {} {:.4} m inside the margin ({})",
                w.frame, w.target_frame, w.knot, w.position_m, w.detail
            ));
        }
        Some(format!(
            "{} {} {} knot {} {:.4} m / {:.4} rad",
            w.constraint, w.effector, w.target_frame, w.knot, w.position_m, w.rotation_rad
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn infeasible(constraint: &str, effector: &str, frame: &str, target: &str) -> PlanReport {
        PlanReport {
            status: Status::Infeasible {
                violated: vec![ResidualEntry {
                    constraint: constraint.into(),
                    effector: effector.into(),
                    frame: frame.into(),
                    target_frame: target.into(),
                    knot: 1,
                    position_m: 0.0014,
                    rotation_rad: 0.0,
                    detail: "distance 0.0036 m, margin 0.0050 m".into(),
                    satisfied: false,
                }],
            },
            report: Report::default(),
            ppca: None,
        }
    }

    /// A collision entry names both sides of the pair (the link and the object) and the
    /// planner's distance; other entries keep their effector / target form.
    #[test]
    fn the_worst_violation_names_a_collision_pair() {
        let c = infeasible("collision", "", "right_gripper_palm", "container/wall+y");
        assert_eq!(
            c.worst_violation().as_deref(),
            Some(
                "collision right_gripper_palm / container/wall+y knot 1 0.0014 m inside the \
                 margin (distance 0.0036 m, margin 0.0050 m)"
            )
        );
        let t = infeasible("tsr", "right", "right_gripper_tcp", "goal:right");
        assert_eq!(
            t.worst_violation().as_deref(),
            Some("tsr right goal:right knot 1 0.0014 m / 0.0000 rad")
        );
    }
}
