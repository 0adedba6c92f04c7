//! Recorded demonstrations in the 2018 CC-LfD format: a JSON array of observations, each
//!
//! ```json
//! {"time": 17.77, "robot": {"id": 1, "joints": [7 angles, right_j0..right_j6],
//!   "position": [x, y, z], "orientation": [x, y, z, w], "gripper": 0.03},
//!  "items": [], "triggered_constraints": [2], "applied_constraints": [2],
//!  "keyframe_id": 3, "keyframe_type": "constraint_transition"}
//! ```
//!
//! `keyframe_id` / `keyframe_type` are present only in labeled files (null between keyframes).
//! Positions are metres in the robot base frame; the quaternion is stored x, y, z, w in the file
//! and held here as a nalgebra [`UnitQuaternion`]. Unknown fields are refused by name.

use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::error::LoadError;
use crate::json::{get, index, only_keys, opt, parse_file, parse_text, At};

pub use apprentice_contract::cclfd::KeyframeType;

/// Robot state of one observation.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    pub id: u32,
    /// Joint angles (rad), in the recording's order (Sawyer: right_j0..right_j6).
    pub joints: Vec<f64>,
    /// End-effector position (m), base frame.
    pub position: Vector3<f64>,
    /// End-effector orientation, base frame.
    pub orientation: UnitQuaternion<f64>,
    pub gripper: f64,
}

/// Pose of a tracked item in one observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ItemState {
    pub id: u32,
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

/// One recorded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Seconds (not starting at 0).
    pub time: f64,
    pub robot: RobotState,
    pub items: Vec<ItemState>,
    /// Constraint ids whose button was pressed at this frame.
    pub triggered: Vec<u32>,
    /// Constraint ids in force at this frame (sorted, as recorded or as computed).
    pub applied: Vec<u32>,
    /// Labeled files only: the keyframe this frame belongs to.
    pub keyframe: Option<(u32, KeyframeType)>,
}

/// One demonstration file.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    /// File name without `.json` (any further extension kept: `repair_demonstration15.json`).
    pub name: String,
    pub path: PathBuf,
    pub observations: Vec<Observation>,
}

/// Reads a quaternion stored `[x, y, z, w]`.
pub(crate) fn quat_xyzw(at: &At<'_>) -> Result<UnitQuaternion<f64>, LoadError> {
    let v = at.f64s(Some(4))?;
    let q = Quaternion::new(v[3], v[0], v[1], v[2]);
    let n = q.norm();
    if !(0.9..=1.1).contains(&n) {
        return Err(at.err(format!(
            "quaternion [x, y, z, w] has norm {n:.4}, expected 1"
        )));
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

pub(crate) fn vec3(at: &At<'_>) -> Result<Vector3<f64>, LoadError> {
    let v = at.f64s(Some(3))?;
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn sorted_ids(at: &At<'_>) -> Result<Vec<u32>, LoadError> {
    let mut ids = at.ids()?;
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

fn robot_state(at: &At<'_>) -> Result<RobotState, LoadError> {
    let obj = at.object()?;
    only_keys(
        at,
        obj,
        &["id", "joints", "position", "orientation", "gripper"],
    )?;
    let joints = get(at, obj, "joints")?.f64s(None)?;
    if joints.is_empty() {
        return Err(get(at, obj, "joints")?.err("no joint angles"));
    }
    Ok(RobotState {
        id: get(at, obj, "id")?.u32()?,
        joints,
        position: vec3(&get(at, obj, "position")?)?,
        orientation: quat_xyzw(&get(at, obj, "orientation")?)?,
        gripper: get(at, obj, "gripper")?.f64()?,
    })
}

fn item_state(at: &At<'_>) -> Result<ItemState, LoadError> {
    let obj = at.object()?;
    only_keys(at, obj, &["id", "name", "position", "orientation"])?;
    Ok(ItemState {
        id: get(at, obj, "id")?.u32()?,
        position: vec3(&get(at, obj, "position")?)?,
        orientation: quat_xyzw(&get(at, obj, "orientation")?)?,
    })
}

fn observation(at: &At<'_>) -> Result<Observation, LoadError> {
    let obj = at.object()?;
    only_keys(
        at,
        obj,
        &[
            "time",
            "robot",
            "items",
            "triggered_constraints",
            "applied_constraints",
            "keyframe_id",
            "keyframe_type",
        ],
    )?;
    let items_at = get(at, obj, "items")?;
    let items = items_at
        .array()?
        .iter()
        .enumerate()
        .map(|(i, v)| item_state(&index(&items_at, i, v)))
        .collect::<Result<Vec<_>, _>>()?;
    let keyframe = match (opt(at, obj, "keyframe_id"), opt(at, obj, "keyframe_type")) {
        (None, None) => None,
        (Some(id), Some(ty)) => {
            let kind = match ty.str()? {
                "regular" => KeyframeType::Regular,
                "constraint_transition" => KeyframeType::ConstraintTransition,
                other => {
                    return Err(ty.err(format!(
                        "unknown keyframe type `{other}` (regular, constraint_transition)"
                    )))
                }
            };
            Some((id.u32()?, kind))
        }
        (Some(id), None) => return Err(id.err("keyframe_id without keyframe_type")),
        (None, Some(ty)) => return Err(ty.err("keyframe_type without keyframe_id")),
    };
    Ok(Observation {
        time: get(at, obj, "time")?.f64()?,
        robot: robot_state(&get(at, obj, "robot")?)?,
        items,
        triggered: sorted_ids(&get(at, obj, "triggered_constraints")?)?,
        applied: sorted_ids(&get(at, obj, "applied_constraints")?)?,
        keyframe,
    })
}

impl Demonstration {
    /// Reads one demonstration file.
    pub fn load(path: &Path) -> Result<Demonstration, LoadError> {
        let v = parse_file(path)?;
        Demonstration::from_value(path, &v)
    }

    /// Reads a demonstration from JSON text; `path` names it in errors.
    pub fn from_str(path: &Path, text: &str) -> Result<Demonstration, LoadError> {
        let v = parse_text(path, text)?;
        Demonstration::from_value(path, &v)
    }

    fn from_value(path: &Path, v: &serde_json::Value) -> Result<Demonstration, LoadError> {
        let root = At::root(path, v);
        let observations = root
            .array()?
            .iter()
            .enumerate()
            .map(|(i, o)| observation(&index(&root, i, o)))
            .collect::<Result<Vec<_>, _>>()?;
        if observations.is_empty() {
            return Err(root.err("no observations"));
        }
        let dof = observations[0].robot.joints.len();
        for (i, o) in observations.iter().enumerate() {
            if o.robot.joints.len() != dof {
                return Err(LoadError::Field {
                    path: path.to_path_buf(),
                    field: format!("[{i}].robot.joints"),
                    detail: format!(
                        "{} joint angles, the first observation has {dof}",
                        o.robot.joints.len()
                    ),
                });
            }
        }
        let file = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let name = file.strip_suffix(".json").unwrap_or(&file).to_string();
        Ok(Demonstration {
            name,
            path: path.to_path_buf(),
            observations,
        })
    }

    /// Every `*.json` file of `dir` (any names), in file-name order.
    pub fn load_dir(dir: &Path) -> Result<Vec<Demonstration>, LoadError> {
        let entries = std::fs::read_dir(dir).map_err(|source| LoadError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut files: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "json"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(LoadError::NoDemos {
                path: dir.to_path_buf(),
            });
        }
        files.iter().map(|p| Demonstration::load(p)).collect()
    }

    /// Joint angles of every observation.
    pub fn joints(&self) -> impl Iterator<Item = &[f64]> {
        self.observations.iter().map(|o| o.robot.joints.as_slice())
    }
}
