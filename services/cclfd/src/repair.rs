//! The skill-repair experiment of the paper in kinematic simulation: skills learned from the poor
//! demonstrations ("broken"), from those plus one constrained demonstration ("constrained"), and
//! from those plus K good unannotated ones ("hqK"), each executed N times (one sampled waypoint
//! sequence per seed) on the Sawyer model with perfect tracking; success is judged along the
//! executed path by [`Scene::judge`], not by the learner.
//!
//! The recordings hold no object poses, so the scene is read from the constrained demonstration
//! (the one the operator annotated), never from the good ones:
//! - pour: the plate is where the constrained demonstration's upright constraint stops holding
//!   (the cup tips there); success = the cup stays upright (the config's upright predicate) until
//!   the hand is over the plate (within [`OVER_RADIUS_M`] in x, y), and the path ends tipped over
//!   the plate;
//! - place: the placement zone is the constrained demonstration's last position; the hidden
//!   obstacle stands where the operator annotated "stay above the safe height": its footprint is
//!   the x, y box of the constrained demonstration's positions while its height constraint
//!   applied, widened by [`OVER_RADIUS_M`] across the direction of travel (x), less the placement
//!   disc; its top is the config's safe height. Success = the hand never enters it and the path
//!   ends in the zone within [`GOAL_HEIGHT_TOLERANCE_M`] of its height.
//!
//! The executed path is the joint-space straight line between consecutive waypoints, evaluated
//! every [`PATH_STEP_RAD`] (largest joint change) by forward kinematics of the model's frame.

use apprentice_contract::cclfd::{CclfdModel, ConstraintKind};
use apprentice_robot::Robot;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::data::Demonstration;
use crate::error::LearnError;
use crate::model::{sample, Arm, SampledSkill};
use crate::predicate::{upright_angle_deg, PoseState};
use crate::propagate::applied_sets;
use crate::TaskConfig;

/// Radius (m) of "over the plate" and of the pick-up and placement discs.
pub const OVER_RADIUS_M: f64 = 0.10;
/// Height tolerance (m) of the placement goal.
pub const GOAL_HEIGHT_TOLERANCE_M: f64 = 0.05;
/// Largest joint change (rad) between two checked configurations of the executed path.
pub const PATH_STEP_RAD: f64 = 0.01;

/// The two tasks of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    Pour,
    Place,
}

/// What the simulator checks, read from the config and the constrained demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub task: Task,
    /// Plate (pour) or placement zone (place): x, y, z of the hand there.
    pub target: Vector3<f64>,
    /// Hidden obstacle footprint (place): `[x_min, x_max, y_min, y_max]`, top at `safe_height`.
    pub obstacle: Option<[f64; 4]>,
    /// Upright predicate: reference orientation, axis, threshold (degrees).
    pub upright: (
        nalgebra::UnitQuaternion<f64>,
        apprentice_contract::cclfd::Axis,
        f64,
    ),
    /// Safe height (m, along z): the height constraint's reference + threshold.
    pub safe_height: f64,
}

fn xy_dist(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

impl Scene {
    /// Reads the scene from `cfg` and the annotated demonstration `constrained`.
    pub fn from_constrained(
        task: Task,
        cfg: &TaskConfig,
        constrained: &Demonstration,
    ) -> Result<Scene, LearnError> {
        let mut upright = None;
        let mut safe_height = None;
        let mut upright_id = None;
        let mut height_id = None;
        for c in &cfg.constraints {
            match c.kind {
                ConstraintKind::Upright {
                    item,
                    threshold_angle_deg,
                    axis,
                } if cfg.is_robot(item) => {
                    let q = cfg
                        .upright_pose(item)
                        .ok_or(crate::EvalError::NoUprightPose { item })?
                        .rotation();
                    upright = Some((q, axis, threshold_angle_deg));
                    upright_id = Some(c.id);
                }
                ConstraintKind::Height {
                    item,
                    reference_height,
                    threshold_distance,
                    ..
                } if cfg.is_robot(item) => {
                    safe_height = Some(reference_height + threshold_distance);
                    height_id = Some(c.id);
                }
                _ => {}
            }
        }
        let upright = upright.ok_or_else(|| {
            LearnError::Model("the config has no upright constraint on the robot".into())
        })?;
        let safe_height = safe_height.ok_or_else(|| {
            LearnError::Model("the config has no height constraint on the robot".into())
        })?;
        let obs = &constrained.observations;
        if obs.is_empty() {
            return Err(LearnError::EmptyDemo {
                demo: constrained.name.clone(),
            });
        }
        let applied = applied_sets(cfg, obs)?;
        let target = match task {
            Task::Pour => {
                let id = upright_id.unwrap_or_default();
                let released = (1..obs.len())
                    .rev()
                    .find(|&i| applied[i - 1].contains(&id) && !applied[i].contains(&id))
                    .ok_or_else(|| {
                        LearnError::Model(format!(
                            "{}: the upright constraint is never released",
                            constrained.name
                        ))
                    })?;
                obs[released].robot.position
            }
            Task::Place => obs[obs.len() - 1].robot.position,
        };
        let obstacle = match task {
            Task::Pour => None,
            Task::Place => {
                let id = height_id.unwrap_or_default();
                let held: Vec<&Vector3<f64>> = obs
                    .iter()
                    .zip(&applied)
                    .filter(|(_, a)| a.contains(&id))
                    .map(|(o, _)| &o.robot.position)
                    .collect();
                if held.is_empty() {
                    return Err(LearnError::Model(format!(
                        "{}: the height constraint never applies",
                        constrained.name
                    )));
                }
                let f = |g: fn(&Vector3<f64>) -> f64, m: fn(f64, f64) -> f64, init: f64| {
                    held.iter().map(|p| g(p)).fold(init, m)
                };
                Some([
                    f(|p| p.x, f64::min, f64::INFINITY) - OVER_RADIUS_M,
                    f(|p| p.x, f64::max, f64::NEG_INFINITY) + OVER_RADIUS_M,
                    f(|p| p.y, f64::min, f64::INFINITY),
                    f(|p| p.y, f64::max, f64::NEG_INFINITY),
                ])
            }
        };
        Ok(Scene {
            task,
            target,
            obstacle,
            upright,
            safe_height,
        })
    }

    /// Success of an executed path (poses of the hand), or the reason it fails.
    pub fn judge(&self, path: &[PoseState]) -> Result<(), String> {
        let last = path.last().ok_or("empty path")?;
        let (up, axis, threshold) = self.upright;
        match self.task {
            Task::Pour => {
                for p in path {
                    let a = upright_angle_deg(&up, &p.orientation, axis);
                    let d = xy_dist(&p.position, &self.target);
                    if a >= threshold && d > OVER_RADIUS_M {
                        return Err(format!(
                            "cup tipped {a:.0} deg at ({:.2}, {:.2}, {:.2}), {d:.2} m from the plate",
                            p.position.x, p.position.y, p.position.z
                        ));
                    }
                }
                let a = upright_angle_deg(&up, &last.orientation, axis);
                let d = xy_dist(&last.position, &self.target);
                if d > OVER_RADIUS_M || a < threshold {
                    return Err(format!(
                        "did not pour over the plate: ends {d:.2} m from it, tipped {a:.0} deg"
                    ));
                }
            }
            Task::Place => {
                let [x0, x1, y0, y1] = self.obstacle.ok_or("no obstacle in a place scene")?;
                for p in path {
                    let (x, y) = (p.position.x, p.position.y);
                    let over_obstacle = (x0..=x1).contains(&x)
                        && (y0..=y1).contains(&y)
                        && xy_dist(&p.position, &self.target) > OVER_RADIUS_M;
                    if over_obstacle && p.position.z < self.safe_height {
                        return Err(format!(
                            "hit the hidden obstacle: z {:.3} m below the safe height {:.3} m at ({:.2}, {:.2})",
                            p.position.z, self.safe_height, p.position.x, p.position.y
                        ));
                    }
                }
                let d = xy_dist(&last.position, &self.target);
                let dz = (last.position.z - self.target.z).abs();
                if d > OVER_RADIUS_M || dz > GOAL_HEIGHT_TOLERANCE_M {
                    return Err(format!(
                        "did not reach the placement zone: ends {d:.2} m from it, {dz:.2} m off its height"
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The hand poses along the executed path of a sampled sequence (from its first waypoint).
pub fn execute(
    model: &CclfdModel,
    robot: &Robot,
    s: &SampledSkill,
) -> Result<Vec<PoseState>, LearnError> {
    let mut arm = Arm::new(robot, &model.frame, &model.joints)?;
    let mut path = Vec::new();
    let mut push = |arm: &mut Arm<'_>, q: &[f64]| -> Result<(), LearnError> {
        // Interpolated configurations stay within the limits (between two configurations that are).
        if let Some(p) = arm.pose(q)? {
            path.push(p);
        }
        Ok(())
    };
    for (i, w) in s.waypoints.iter().enumerate() {
        if i == 0 {
            push(&mut arm, &w.q)?;
            continue;
        }
        let a = &s.waypoints[i - 1].q;
        let dmax = a
            .iter()
            .zip(&w.q)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let n = ((dmax / PATH_STEP_RAD).ceil() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            let q: Vec<f64> = a.iter().zip(&w.q).map(|(x, y)| x + t * (y - x)).collect();
            push(&mut arm, &q)?;
        }
    }
    Ok(path)
}

/// One condition's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionResult {
    pub condition: String,
    pub trials: usize,
    pub successes: usize,
    /// Why each failed trial failed (seed, reason).
    pub failures: Vec<(u64, String)>,
}

/// Runs `trials` executions (seeds `seed..seed + trials`) of `model` and judges each.
pub fn run_trials(
    condition: &str,
    model: &CclfdModel,
    robot: &Robot,
    scene: &Scene,
    trials: usize,
    seed: u64,
) -> Result<ConditionResult, LearnError> {
    let mut out = ConditionResult {
        condition: condition.to_string(),
        trials,
        successes: 0,
        failures: Vec::new(),
    };
    for t in 0..trials as u64 {
        let s = sample(model, robot, seed + t)?;
        let verdict = match &s.failed {
            Some(r) => Err(format!("sampling failed: {r}")),
            None => scene.judge(&execute(model, robot, &s)?),
        };
        match verdict {
            Ok(()) => out.successes += 1,
            Err(r) => out.failures.push((seed + t, r)),
        }
    }
    Ok(out)
}
