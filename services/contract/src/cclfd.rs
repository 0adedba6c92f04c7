//! CC-LfD skill models (Mueller, Venicx, Hayes, IROS 2018): keyframes learned from demonstrations
//! annotated with conceptual constraints (boolean predicates), each a kernel density over joint
//! configurations with the constraints that must hold at it.
//!
//! Learning and sampling live in `apprentice-cclfd`; this module holds what is learned (the JSON
//! stored as a [`crate::SkillModel`] of family `cclfd`) and the task's constraint definitions
//! (read from the 2018 `config.json` by `apprentice-cclfd`, held here in this workspace's JSON
//! conventions: poses as [`Pose`] with named quaternion components).

use nalgebra::Vector3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    pub fn unit(self) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        v[self.index()] = 1.0;
        v
    }
}

/// Which side of a height threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum HeightDirection {
    /// 2018 semantics (no `direction` in the config): `|h - reference| >= threshold`.
    Either,
    /// `h >= reference` and `|h - reference| >= threshold`.
    Above,
    /// `h <= reference` and `|h - reference| >= threshold`.
    Below,
}

/// What a constraint tests (its classifier and parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "predicate", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConstraintKind {
    /// `HeightConstraint`: the item's coordinate along `axis` at least `threshold_distance` (m) from
    /// `reference_height`.
    Height {
        item: u32,
        reference_height: f64,
        threshold_distance: f64,
        direction: HeightDirection,
        axis: Axis,
    },
    /// `UprightConstraint`: the angle between the item's `axis` and the same axis of its upright
    /// pose is below `threshold_angle_deg`.
    Upright {
        item: u32,
        threshold_angle_deg: f64,
        axis: Axis,
    },
    /// `OverUnderConstraint`: `above_item` is higher along `axis` than `below_item` and within
    /// `threshold_distance` (m) of its vertical line.
    OverUnder {
        above_item: u32,
        below_item: u32,
        threshold_distance: f64,
        axis: Axis,
    },
    /// `PerimeterConstraint`: `traversing_item` projected on the plane normal to `axis` is inside
    /// (or outside) the polygon of `perimeter_item`.
    Perimeter {
        perimeter_item: u32,
        traversing_item: u32,
        inside: bool,
        axis: Axis,
    },
}

impl ConstraintKind {
    /// The robot / item ids this constraint refers to.
    pub fn items(&self) -> Vec<u32> {
        match *self {
            ConstraintKind::Height { item, .. } | ConstraintKind::Upright { item, .. } => {
                vec![item]
            }
            ConstraintKind::OverUnder {
                above_item,
                below_item,
                ..
            } => vec![above_item, below_item],
            ConstraintKind::Perimeter {
                perimeter_item,
                traversing_item,
                ..
            } => vec![perimeter_item, traversing_item],
        }
    }
}

/// One constraint definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConstraintDef {
    pub id: u32,
    /// The class name in the 2018 config (`UprightConstraint`, ...).
    pub class: String,
    /// The button that triggers it during recording, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub button: Option<String>,
    pub kind: ConstraintKind,
}

/// An item of the environment (objects that predicates name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ItemDef {
    pub id: u32,
    pub class: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Fixed pose when the item is not tracked in the observations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Pose>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upright_pose: Option<Pose>,
    /// Polygon (metres, in the plane normal to the perimeter constraint's axis).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perimeter: Option<Vec<[f64; 2]>>,
}

/// The robot entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotDef {
    pub id: u32,
    pub class: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upright_pose: Option<Pose>,
}

/// A task's constraint, item and robot definitions (the 2018 `config.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    pub constraints: Vec<ConstraintDef>,
    pub items: Vec<ItemDef>,
    /// At least one; the first is the robot the recordings are of.
    pub robots: Vec<RobotDef>,
}

impl TaskConfig {
    pub fn constraint(&self, id: u32) -> Option<&ConstraintDef> {
        self.constraints.iter().find(|c| c.id == id)
    }

    /// The robot (first entry). A config always has one (checked when it is read).
    pub fn robot(&self) -> Option<&RobotDef> {
        self.robots.first()
    }

    pub fn is_robot(&self, id: u32) -> bool {
        self.robots.iter().any(|r| r.id == id)
    }

    pub fn item(&self, id: u32) -> Option<&ItemDef> {
        self.items.iter().find(|i| i.id == id)
    }

    /// The upright pose of `id` (robot or item).
    pub fn upright_pose(&self, id: u32) -> Option<&Pose> {
        if let Some(r) = self.robots.iter().find(|r| r.id == id) {
            return r.upright_pose.as_ref();
        }
        self.item(id).and_then(|i| i.upright_pose.as_ref())
    }
}

/// The kind of a keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum KeyframeType {
    /// One of the keyframes spread at uniform intervals between constraint changes.
    Regular,
    /// The keyframe around a change of the applied-constraint set.
    ConstraintTransition,
}

impl KeyframeType {
    pub fn as_str(self) -> &'static str {
        match self {
            KeyframeType::Regular => "regular",
            KeyframeType::ConstraintTransition => "constraint_transition",
        }
    }
}

/// Sampling parameters (2018 values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingParams {
    /// Gaussian kernel bandwidth (rad, joint space) [0.008].
    pub bandwidth: f64,
    /// Culling threshold on mean log-likelihood [-1000] (see `apprentice-cclfd`'s README).
    pub log_likelihood_threshold: f64,
    /// Valid samples drawn per keyframe [50].
    pub samples: usize,
    /// Draws per keyframe before giving up [5000].
    pub max_attempts: usize,
}

impl Default for SamplingParams {
    fn default() -> Self {
        SamplingParams {
            bandwidth: 0.008,
            log_likelihood_threshold: -1000.0,
            samples: 50,
            max_attempts: 5000,
        }
    }
}

/// One learned keyframe: the demonstrated configurations (the kernel centres) and the constraints
/// applied there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CclfdKeyframe {
    pub id: u32,
    #[serde(rename = "type")]
    pub kind: KeyframeType,
    /// Constraint ids (sorted) that every sample must satisfy.
    pub constraints: Vec<u32>,
    /// Joint configurations (one per demonstrated frame of the keyframe, all demonstrations).
    pub points: Vec<Vec<f64>>,
}

/// A CC-LfD skill: a keyframe sequence over one robot arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CclfdModel {
    pub name: String,
    /// Robot name under `robots/`.
    pub robot: String,
    /// The frame whose pose the predicates test (`right_hand` for the 2018 recordings).
    pub frame: String,
    /// Joint names of the configurations, in order.
    pub joints: Vec<String>,
    pub config: TaskConfig,
    pub sampling: SamplingParams,
    /// The demonstrations it was learned from (names).
    pub demonstrations: Vec<String>,
    pub keyframes: Vec<CclfdKeyframe>,
}
