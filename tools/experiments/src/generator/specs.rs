//! The paper's four tasks and the six KB entries they use, as generating specs with their
//! ground truth: per entry and keyframe the nominal hand pose in the object frame, the free
//! position region, which rotations are free (so the true CAD lock set) and the true
//! move-in-line segments; per task the expected KB matches.
//!
//! Hand frame convention: z = approach (out of the palm), y = finger opening, x = z × y's complement.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use apprentice_contract::constraints::{AxisRelation, Gripper, Interval, Role};
use apprentice_contract::pose::basis;

/// The paper's four tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PaperTask {
    /// (1) pick a cylinder (side grasp) and drop it in a container.
    PickDrop,
    /// (2) dual-arm: hold a box handle with the left hand, extract a cylinder coaxially with the right.
    Extract,
    /// (3) open a door with the left hand, push a button inside with the right.
    DoorButton,
    /// (4) lift a tray with both hands keeping it level.
    Tray,
}

impl PaperTask {
    pub const ALL: [PaperTask; 4] = [
        PaperTask::PickDrop,
        PaperTask::Extract,
        PaperTask::DoorButton,
        PaperTask::Tray,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PaperTask::PickDrop => "pick-drop",
            PaperTask::Extract => "extract",
            PaperTask::DoorButton => "door-button",
            PaperTask::Tray => "tray",
        }
    }

    pub fn parse(s: &str) -> Result<PaperTask, ExperimentError> {
        PaperTask::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| ExperimentError::UnknownTask {
                name: s.to_string(),
                expected: PaperTask::ALL.map(PaperTask::name).join(", "),
            })
    }

    /// KB entries (`object_type/mode`) its task demo should match, in keyframe order.
    pub fn entries(self) -> Vec<&'static str> {
        match self {
            PaperTask::PickDrop => vec!["cylinder/side-grasp"],
            PaperTask::Extract => vec!["box/handle-grasp", "cylinder/top-grasp"],
            PaperTask::DoorButton => vec!["door/handle-grasp", "button/push"],
            PaperTask::Tray => vec!["tray/two-hand-grasp"],
        }
    }
}

/// How the hand's orientation varies at a keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationSpec {
    /// Fully constrained.
    Tight,
    /// Free spin about this hand axis (0 = x, 1 = y, 2 = z), the rest constrained.
    Spin(usize),
    /// Loosely demonstrated about every axis: no CAD lock.
    Loose,
}

/// One effector at one keyframe of an entry, in the canonical object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectorSpec {
    pub position: [f64; 3],
    /// Uniform half-widths of the free position directions (0 = constrained).
    pub free_position_m: [f64; 3],
    /// Hand z (approach) and hand x in the object frame (signed basis vectors).
    pub hand_z: [f64; 3],
    pub hand_x: [f64; 3],
    pub rotation: RotationSpec,
    pub gripper: Gripper,
}

impl EffectorSpec {
    pub fn rotation0(&self) -> UnitQuaternion<f64> {
        hand_rotation(Vector3::from(self.hand_z), Vector3::from(self.hand_x))
    }

    /// Ground-truth CAD locks (minimal form: hand z then hand x).
    pub fn locks(&self) -> Vec<(AxisRelation, [i8; 3], [i8; 3])> {
        let q = |v: &[f64; 3]| v.map(|c| c.round() as i8);
        match self.rotation {
            RotationSpec::Tight => vec![
                (AxisRelation::Parallel, [0, 0, 1], q(&self.hand_z)),
                (AxisRelation::Parallel, [1, 0, 0], q(&self.hand_x)),
            ],
            RotationSpec::Spin(a) => {
                let r = self.rotation0() * Vector3::from(basis(a, 1.0));
                vec![(
                    AxisRelation::Parallel,
                    q(&basis(a, 1.0)),
                    q(&[r.x, r.y, r.z]),
                )]
            }
            RotationSpec::Loose => Vec::new(),
        }
    }

    /// The true position region in the canonical object frame.
    pub fn region(&self) -> [Interval; 3] {
        [0, 1, 2].map(|i| Interval {
            lo: self.position[i] - self.free_position_m[i],
            hi: self.position[i] + self.free_position_m[i],
        })
    }
}

/// Ground truth and generating spec of one (object type, mode) entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntrySpec {
    pub object_type: String,
    pub mode: String,
    pub roles: Vec<Role>,
    pub symmetry_axis: Option<[f64; 3]>,
    /// `keyframes[k][slot]`.
    pub keyframes: Vec<Vec<EffectorSpec>>,
}

impl EntrySpec {
    pub fn key(&self) -> String {
        format!("{}/{}", self.object_type, self.mode)
    }

    /// Ground truth: move-in-line into keyframe k for slot s iff both k-1 and k carry CAD locks.
    pub fn line_truth(&self, k: usize, slot: usize) -> bool {
        let has = |k: usize| {
            self.keyframes
                .get(k)
                .and_then(|v| v.get(slot))
                .is_some_and(|e| !e.locks().is_empty())
        };
        k > 0 && has(k - 1) && has(k)
    }
}

pub(crate) fn hand_rotation(z: Vector3<f64>, x: Vector3<f64>) -> UnitQuaternion<f64> {
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn eff(
    position: [f64; 3],
    free: [f64; 3],
    hand_z: [f64; 3],
    hand_x: [f64; 3],
    rotation: RotationSpec,
    gripper: Gripper,
) -> EffectorSpec {
    EffectorSpec {
        position,
        free_position_m: free,
        hand_z,
        hand_x,
        rotation,
        gripper,
    }
}

pub(crate) const Z: [f64; 3] = [0.0, 0.0, 1.0];
const NZ: [f64; 3] = [0.0, 0.0, -1.0];
const X: [f64; 3] = [1.0, 0.0, 0.0];
const NX: [f64; 3] = [-1.0, 0.0, 0.0];
const Y: [f64; 3] = [0.0, 1.0, 0.0];
const NY: [f64; 3] = [0.0, -1.0, 0.0];
const F: f64 = 0.03;

/// The six KB entries the four tasks use.
pub fn entry_specs() -> Vec<EntrySpec> {
    use Gripper::{Closed, Open};
    use RotationSpec::{Loose, Spin, Tight};
    let r = |s: &str| vec![s.to_string()];
    vec![
        EntrySpec {
            object_type: "cylinder".into(),
            mode: "side-grasp".into(),
            roles: r("right"),
            symmetry_axis: Some(Z),
            keyframes: vec![
                vec![eff([0.10, 0.0, 0.0], [F, 0.0, F], NX, Z, Tight, Open)],
                vec![eff([0.0, 0.0, 0.0], [0.0, 0.0, F], NX, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "cylinder".into(),
            mode: "top-grasp".into(),
            roles: r("right"),
            symmetry_axis: Some(Z),
            keyframes: vec![
                vec![eff([0.0, 0.0, 0.17], [0.0, 0.0, F], NZ, X, Spin(2), Open)],
                vec![eff([0.0, 0.0, 0.05], [0.0; 3], NZ, X, Spin(2), Closed)],
            ],
        },
        EntrySpec {
            object_type: "box".into(),
            mode: "handle-grasp".into(),
            roles: r("left"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.0, -0.23, 0.05], [F, F, 0.0], Y, Z, Tight, Open)],
                vec![eff([0.0, -0.12, 0.05], [F, 0.0, 0.0], Y, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "door".into(),
            mode: "handle-grasp".into(),
            roles: r("left"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.16, 0.35, 0.0], [F, F, F], NX, Z, Loose, Open)],
                vec![eff([0.04, 0.35, 0.0], [0.0, 0.0, F], NX, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "button".into(),
            mode: "push".into(),
            roles: r("right"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.09, 0.0, 0.0], [F, 0.0, 0.0], NX, Z, Spin(2), Open)],
                vec![eff([0.005, 0.0, 0.0], [0.0; 3], NX, Z, Spin(2), Open)],
            ],
        },
        EntrySpec {
            object_type: "tray".into(),
            mode: "two-hand-grasp".into(),
            roles: vec!["left".into(), "right".into()],
            symmetry_axis: None,
            keyframes: vec![
                vec![
                    eff([0.0, 0.31, 0.0], [F, F, 0.0], NY, Z, Tight, Open),
                    eff([0.0, -0.31, 0.0], [F, F, 0.0], Y, Z, Tight, Open),
                ],
                vec![
                    eff([0.0, 0.20, 0.0], [F, 0.0, 0.0], NY, Z, Tight, Closed),
                    eff([0.0, -0.20, 0.0], [F, 0.0, 0.0], Y, Z, Tight, Closed),
                ],
            ],
        },
    ]
}

/// Expected match of a task demo window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchTruth {
    pub entry: String,
    pub roles: Vec<Role>,
    pub first_keyframe: usize,
    pub last_keyframe: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskTruth {
    pub task: String,
    pub matches: Vec<MatchTruth>,
    /// (demo keyframe, role) of every segment that must be a move-in-line.
    pub move_in_line: Vec<(usize, Role)>,
}

impl PaperTask {
    pub fn truth(self) -> TaskTruth {
        let m = |entry: &str, roles: &[&str], first: usize| MatchTruth {
            entry: entry.into(),
            roles: roles.iter().map(|r| r.to_string()).collect(),
            first_keyframe: first,
            last_keyframe: first + 1,
        };
        let l = |k: usize, r: &str| (k, r.to_string());
        let (matches, move_in_line) = match self {
            PaperTask::PickDrop => (
                vec![m("cylinder/side-grasp", &["right"], 1)],
                vec![l(2, "right"), l(3, "right")],
            ),
            PaperTask::Extract => (
                vec![
                    m("box/handle-grasp", &["left"], 1),
                    m("cylinder/top-grasp", &["right"], 3),
                ],
                vec![l(2, "left"), l(4, "right"), l(5, "right")],
            ),
            PaperTask::DoorButton => (
                vec![
                    m("door/handle-grasp", &["left"], 1),
                    m("button/push", &["right"], 5),
                ],
                vec![l(6, "right")],
            ),
            PaperTask::Tray => (
                vec![m("tray/two-hand-grasp", &["left", "right"], 1)],
                vec![l(2, "left"), l(2, "right"), l(3, "left"), l(3, "right")],
            ),
        };
        TaskTruth {
            task: self.name().into(),
            matches,
            move_in_line,
        }
    }
}
