//! The CC-LfD pipeline from recordings to a keyframe model, and sampling of a waypoint sequence.

use std::collections::BTreeMap;

use apprentice_contract::cclfd::{CclfdKeyframe, CclfdModel, KeyframeType, SamplingParams};
use apprentice_robot::{FrameId, KinematicState, Robot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::align::{align, Aligned};
use crate::config::TaskConfig;
use crate::data::Demonstration;
use crate::error::LearnError;
use crate::kde::Kde;
use crate::keyframe::{label, LabelParams, LabeledFrame};
use crate::predicate::{all_hold, PoseState, State};
use crate::propagate::applied_sets;

/// Demonstrations aligned and labeled with keyframes.
#[derive(Debug, Clone)]
pub struct Labeling {
    pub aligned: Aligned,
    /// Per input demonstration (input order).
    pub labeled: Vec<Vec<LabeledFrame>>,
}

/// Replays the triggered constraints of every demonstration, aligns them and labels keyframes.
pub fn label_demos(
    cfg: &TaskConfig,
    demos: &[Demonstration],
    params: &LabelParams,
) -> Result<Labeling, LearnError> {
    if demos.is_empty() {
        return Err(LearnError::NoDemos);
    }
    let applied = demos
        .iter()
        .map(|d| applied_sets(cfg, &d.observations))
        .collect::<Result<Vec<_>, _>>()?;
    let aligned = align(demos, applied);
    let seqs: Vec<Vec<(usize, Vec<u32>)>> = aligned
        .frames
        .iter()
        .enumerate()
        .map(|(d, fr)| {
            fr.iter()
                .map(|&i| (i, aligned.applied[d][i].clone()))
                .collect()
        })
        .collect();
    let names: Vec<String> = demos.iter().map(|d| d.name.clone()).collect();
    let labeled = label(&seqs, &names, params)?;
    Ok(Labeling { aligned, labeled })
}

/// Learner parameters (2018 values by default).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearnParams {
    pub label: LabelParams,
    pub sampling: SamplingParams,
}

/// The arm the 2018 recordings are of.
pub const SAWYER_JOINTS: [&str; 7] = [
    "right_j0", "right_j1", "right_j2", "right_j3", "right_j4", "right_j5", "right_j6",
];

/// Learns a CC-LfD model named `name` from `demos` under `cfg`.
pub fn learn(
    name: &str,
    cfg: &TaskConfig,
    demos: &[Demonstration],
    params: &LearnParams,
) -> Result<CclfdModel, LearnError> {
    let robot = cfg
        .robot()
        .ok_or_else(|| LearnError::Robot("the config names no robot".into()))?;
    let (robot_name, frame, joints): (&str, &str, Vec<String>) = match robot.class.as_str() {
        "SawyerRobot" => (
            "sawyer",
            "right_hand",
            SAWYER_JOINTS.iter().map(|s| s.to_string()).collect(),
        ),
        other => {
            return Err(LearnError::Robot(format!(
                "no robot model for class {other}"
            )))
        }
    };
    for d in demos {
        let n = d.observations.first().map_or(0, |o| o.robot.joints.len());
        if n != joints.len() {
            return Err(LearnError::Robot(format!(
                "demonstration {} has {n} joint angles, {robot_name} has {}",
                d.name,
                joints.len()
            )));
        }
    }
    let labeling = label_demos(cfg, demos, &params.label)?;
    let mut keyframes: BTreeMap<u32, CclfdKeyframe> = BTreeMap::new();
    for (d, frames) in labeling.labeled.iter().enumerate() {
        for f in frames {
            let Some((id, kind)) = f.keyframe else {
                continue;
            };
            let k = keyframes.entry(id).or_insert_with(|| CclfdKeyframe {
                id,
                kind,
                constraints: Vec::new(),
                points: Vec::new(),
            });
            for c in &f.applied {
                if !k.constraints.contains(c) {
                    k.constraints.push(*c);
                }
            }
            k.points
                .push(demos[d].observations[f.frame].robot.joints.clone());
        }
    }
    let mut keyframes: Vec<CclfdKeyframe> = keyframes.into_values().collect();
    for k in &mut keyframes {
        k.constraints.sort_unstable();
    }
    Ok(CclfdModel {
        name: name.to_string(),
        robot: robot_name.to_string(),
        frame: frame.to_string(),
        joints,
        config: cfg.clone(),
        sampling: params.sampling,
        demonstrations: demos.iter().map(|d| d.name.clone()).collect(),
        keyframes,
    })
}

/// One waypoint of a sampled sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    pub keyframe: u32,
    #[serde(rename = "type")]
    pub kind: KeyframeType,
    /// Joint angles, in the model's joint order.
    pub q: Vec<f64>,
    /// Constraint ids that hold at `q`.
    pub constraints: Vec<u32>,
    /// Log density of `q` under its keyframe's KDE.
    pub log_likelihood: f64,
}

/// A sampled waypoint sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampledSkill {
    pub waypoints: Vec<Waypoint>,
    /// Regular keyframes with no sample satisfying their constraints.
    pub skipped: Vec<u32>,
    /// Regular keyframes culled as redundant: the mean log-likelihood of their demonstrated
    /// configurations under the previous kept keyframe's density is above the threshold (the
    /// last keyframe is never culled).
    pub culled: Vec<u32>,
    /// Why sampling stopped (a constraint-transition keyframe with no valid sample), if it did.
    pub failed: Option<String>,
}

/// Forward kinematics of the model's frame for arm configurations.
pub struct Arm<'a> {
    robot: &'a Robot,
    frame: FrameId,
    dofs: Vec<usize>,
    q: Vec<f64>,
    state: KinematicState,
}

impl<'a> Arm<'a> {
    pub fn new(robot: &'a Robot, frame: &str, joints: &[String]) -> Result<Arm<'a>, LearnError> {
        let model = &robot.model;
        let frame_id = model.frame_id(frame).ok_or_else(|| {
            LearnError::Robot(format!("robot {} has no frame {frame}", robot.name))
        })?;
        let dofs = joints
            .iter()
            .map(|j| {
                model.dof_index(j).ok_or_else(|| {
                    LearnError::Robot(format!("robot {} has no joint {j}", robot.name))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Arm {
            robot,
            frame: frame_id,
            dofs,
            q: robot.nominal.clone(),
            state: model.new_state(),
        })
    }

    /// The frame's pose at arm configuration `q`, or None outside the joint limits.
    pub fn pose(&mut self, q: &[f64]) -> Result<Option<PoseState>, LearnError> {
        for (&d, &v) in self.dofs.iter().zip(q) {
            self.q[d] = v;
        }
        if !self.robot.model.within_limits(&self.q, 0.0) {
            return Ok(None);
        }
        self.robot
            .model
            .forward_kinematics(&self.q, &mut self.state)
            .map_err(|e| LearnError::Robot(e.to_string()))?;
        let p = self
            .state
            .pose(self.frame)
            .map_err(|e| LearnError::Robot(e.to_string()))?;
        Ok(Some(PoseState {
            position: p.translation,
            orientation: p.quaternion(),
        }))
    }
}

/// Samples one waypoint sequence from `model` on `robot` with `seed`: per keyframe, rejection
/// sampling from its KDE until `samples` configurations satisfy its constraints (checked on the
/// frame's pose by forward kinematics; outside the joint limits counts as invalid) or
/// `max_attempts` draws; a regular keyframe with none is skipped, a constraint-transition
/// keyframe with none stops the sequence with the reason in `failed`; consecutive culling (see
/// [`SampledSkill::culled`]); the waypoint is the most likely valid sample.
pub fn sample(model: &CclfdModel, robot: &Robot, seed: u64) -> Result<SampledSkill, LearnError> {
    let mut arm = Arm::new(robot, &model.frame, &model.joints)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let p = model.sampling;
    let mut out = SampledSkill {
        waypoints: Vec::new(),
        skipped: Vec::new(),
        culled: Vec::new(),
        failed: None,
    };
    let mut prev: Option<&CclfdKeyframe> = None;
    let last = model.keyframes.last().map(|k| k.id);
    for k in &model.keyframes {
        let is_last = Some(k.id) == last;
        if k.points.iter().any(|pt| pt.len() != model.joints.len()) {
            return Err(LearnError::Model(format!(
                "keyframe {}: a point does not have {} joint angles",
                k.id,
                model.joints.len()
            )));
        }
        let kde = Kde {
            points: &k.points,
            bandwidth: p.bandwidth,
        };
        let mut valid: Vec<Vec<f64>> = Vec::new();
        let mut attempts = 0;
        while valid.len() < p.samples && attempts < p.max_attempts {
            attempts += 1;
            let Some(q) = kde.sample(&mut rng) else { break };
            let Some(pose) = arm.pose(&q)? else { continue };
            let state = State {
                robot: pose,
                items: Vec::new(),
            };
            if all_hold(&model.config, &k.constraints, &state)? {
                valid.push(q);
            }
        }
        if valid.is_empty() {
            match k.kind {
                KeyframeType::Regular => {
                    out.skipped.push(k.id);
                    continue;
                }
                KeyframeType::ConstraintTransition => {
                    out.failed = Some(format!(
                        "keyframe {} (constraint_transition, constraints {:?}): none of {attempts} samples satisfies the constraints",
                        k.id, k.constraints
                    ));
                    break;
                }
            }
        }
        // Consecutive culling: a regular keyframe (not the last) whose demonstrated points are,
        // on average, likely under the previous kept keyframe's density is redundant.
        if k.kind == KeyframeType::Regular && !is_last {
            if let Some(pk) = prev {
                let under_prev = Kde {
                    points: &pk.points,
                    bandwidth: p.bandwidth,
                }
                .mean_log_density(&k.points);
                if under_prev > p.log_likelihood_threshold {
                    out.culled.push(k.id);
                    continue;
                }
            }
        }
        let (best, ll) = valid.iter().map(|q| (q, kde.log_density(q))).fold(
            (None, f64::NEG_INFINITY),
            |(bq, bl), (q, l)| {
                if l > bl {
                    (Some(q), l)
                } else {
                    (bq, bl)
                }
            },
        );
        let Some(best) = best else { continue };
        out.waypoints.push(Waypoint {
            keyframe: k.id,
            kind: k.kind,
            q: best.clone(),
            constraints: k.constraints.clone(),
            log_likelihood: ll,
        });
        prev = Some(k);
    }
    Ok(out)
}
