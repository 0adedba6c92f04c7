//! `config.json` of a CC-LfD task: the constraint definitions (class + init_args), the items and
//! the robot. Unknown classes and fields are refused by name.
//!
//! ```json
//! {"constraints": [{"class": "UprightConstraint", "init_args": {"id": 2, "item": 1,
//!    "button": "right_button_circle", "threshold_angle": 20, "axis": "x"}}],
//!  "items": [],
//!  "robots": [{"class": "SawyerRobot", "init_args": {"id": 1,
//!    "upright_pose": {"position": [x, y, z], "orientation": [x, y, z, w]}}}]}
//! ```

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::data::{quat_xyzw, vec3};
use crate::error::LoadError;
use crate::json::{get, index, only_keys, opt, parse_file, parse_text, At};

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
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

    fn parse(at: &At<'_>) -> Result<Axis, LoadError> {
        match at.str()? {
            "x" => Ok(Axis::X),
            "y" => Ok(Axis::Y),
            "z" => Ok(Axis::Z),
            other => Err(at.err(format!("unknown axis `{other}` (x, y, z)"))),
        }
    }
}

/// A pose in the config (position m, orientation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ConfigPose {
    pub position: [f64; 3],
    /// Quaternion w, x, y, z.
    pub orientation_wxyz: [f64; 4],
}

impl ConfigPose {
    pub fn position(&self) -> Vector3<f64> {
        Vector3::from(self.position)
    }

    pub fn orientation(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.orientation_wxyz;
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    }

    fn parse(at: &At<'_>) -> Result<ConfigPose, LoadError> {
        let obj = at.object()?;
        only_keys(at, obj, &["position", "orientation"])?;
        let p = vec3(&get(at, obj, "position")?)?;
        let q = quat_xyzw(&get(at, obj, "orientation")?)?;
        Ok(ConfigPose {
            position: [p.x, p.y, p.z],
            orientation_wxyz: [q.w, q.i, q.j, q.k],
        })
    }
}

/// Which side of a height threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "predicate", rename_all = "snake_case")]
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

/// One constraint definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ConstraintDef {
    pub id: u32,
    /// The class name in the config (`UprightConstraint`, ...).
    pub class: String,
    /// The button that triggers it during recording, if any.
    pub button: Option<String>,
    pub kind: ConstraintKind,
}

/// An item of the environment (objects that predicates name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ItemDef {
    pub id: u32,
    pub class: String,
    pub name: Option<String>,
    /// Fixed pose when the item is not tracked in the observations.
    pub pose: Option<ConfigPose>,
    pub upright_pose: Option<ConfigPose>,
    /// Polygon (metres, in the plane of the perimeter constraint's axis) for perimeter predicates.
    pub perimeter: Option<Vec<[f64; 2]>>,
}

/// The robot entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RobotDef {
    pub id: u32,
    pub class: String,
    pub upright_pose: Option<ConfigPose>,
}

/// A task's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskConfig {
    pub constraints: Vec<ConstraintDef>,
    pub items: Vec<ItemDef>,
    pub robots: Vec<RobotDef>,
}

/// Constraint classes this crate reads.
pub const CONSTRAINT_CLASSES: &[&str] = &[
    "HeightConstraint",
    "UprightConstraint",
    "OverUnderConstraint",
    "PerimeterConstraint",
];
/// Item classes this crate reads.
pub const ITEM_CLASSES: &[&str] = &["StaticItem", "StaticObject"];
/// Robot classes this crate reads.
pub const ROBOT_CLASSES: &[&str] = &["SawyerRobot"];

fn class_and_args<'a>(
    at: &At<'a>,
    known: &[&str],
) -> Result<
    (
        String,
        At<'a>,
        &'a serde_json::Map<String, serde_json::Value>,
    ),
    LoadError,
> {
    let obj = at.object()?;
    only_keys(at, obj, &["class", "init_args"])?;
    let class_at = get(at, obj, "class")?;
    let class = class_at.str()?;
    if !known.contains(&class) {
        return Err(LoadError::UnknownClass {
            path: at.pathbuf(),
            field: class_at.field.clone(),
            class: class.to_string(),
            known: known.join(", "),
        });
    }
    let args = get(at, obj, "init_args")?;
    let args_obj = args.object()?;
    Ok((class.to_string(), args, args_obj))
}

fn axis_or_z(
    args: &At<'_>,
    obj: &serde_json::Map<String, serde_json::Value>,
) -> Result<Axis, LoadError> {
    opt(args, obj, "axis").map_or(Ok(Axis::Z), |a| Axis::parse(&a))
}

fn button(
    args: &At<'_>,
    obj: &serde_json::Map<String, serde_json::Value>,
) -> Result<Option<String>, LoadError> {
    opt(args, obj, "button")
        .map(|b| b.str().map(str::to_string))
        .transpose()
}

fn constraint(at: &At<'_>) -> Result<ConstraintDef, LoadError> {
    let (class, args, obj) = class_and_args(at, CONSTRAINT_CLASSES)?;
    let num = |k: &str| get(&args, obj, k).and_then(|a| a.f64());
    let id_of = |k: &str| get(&args, obj, k).and_then(|a| a.u32());
    let kind = match class.as_str() {
        "HeightConstraint" => {
            only_keys(
                &args,
                obj,
                &[
                    "id",
                    "item",
                    "button",
                    "reference_height",
                    "threshold_distance",
                    "direction",
                    "axis",
                ],
            )?;
            let direction = match opt(&args, obj, "direction") {
                None => HeightDirection::Either,
                Some(d) => match d.str()? {
                    "positive" => HeightDirection::Above,
                    "negative" => HeightDirection::Below,
                    other => {
                        return Err(
                            d.err(format!("unknown direction `{other}` (positive, negative)"))
                        )
                    }
                },
            };
            ConstraintKind::Height {
                item: id_of("item")?,
                reference_height: num("reference_height")?,
                threshold_distance: num("threshold_distance")?,
                direction,
                axis: axis_or_z(&args, obj)?,
            }
        }
        "UprightConstraint" => {
            only_keys(
                &args,
                obj,
                &["id", "item", "button", "threshold_angle", "axis"],
            )?;
            let t = num("threshold_angle")?;
            if !(0.0..=180.0).contains(&t) {
                return Err(get(&args, obj, "threshold_angle")?
                    .err(format!("{t} degrees is outside [0, 180]")));
            }
            ConstraintKind::Upright {
                item: id_of("item")?,
                threshold_angle_deg: t,
                axis: axis_or_z(&args, obj)?,
            }
        }
        "OverUnderConstraint" => {
            only_keys(
                &args,
                obj,
                &[
                    "id",
                    "above_item",
                    "below_item",
                    "button",
                    "threshold_distance",
                    "axis",
                ],
            )?;
            ConstraintKind::OverUnder {
                above_item: id_of("above_item")?,
                below_item: id_of("below_item")?,
                threshold_distance: num("threshold_distance")?,
                axis: axis_or_z(&args, obj)?,
            }
        }
        _ => {
            only_keys(
                &args,
                obj,
                &[
                    "id",
                    "perimeter_item",
                    "traversing_item",
                    "button",
                    "inside",
                    "axis",
                ],
            )?;
            let inside = match opt(&args, obj, "inside") {
                None => true,
                Some(b) => b
                    .value
                    .as_bool()
                    .ok_or_else(|| b.err("expected true or false"))?,
            };
            ConstraintKind::Perimeter {
                perimeter_item: id_of("perimeter_item")?,
                traversing_item: id_of("traversing_item")?,
                inside,
                axis: axis_or_z(&args, obj)?,
            }
        }
    };
    Ok(ConstraintDef {
        id: id_of("id")?,
        button: button(&args, obj)?,
        class,
        kind,
    })
}

fn item(at: &At<'_>) -> Result<ItemDef, LoadError> {
    let (class, args, obj) = class_and_args(at, ITEM_CLASSES)?;
    only_keys(
        &args,
        obj,
        &["id", "name", "pose", "upright_pose", "perimeter"],
    )?;
    let perimeter = match opt(&args, obj, "perimeter") {
        None => None,
        Some(p) => {
            let pts = p
                .array()?
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let xy = index(&p, i, v).f64s(Some(2))?;
                    Ok([xy[0], xy[1]])
                })
                .collect::<Result<Vec<_>, LoadError>>()?;
            if pts.len() < 3 {
                return Err(p.err(format!(
                    "a perimeter needs 3 or more points, found {}",
                    pts.len()
                )));
            }
            Some(pts)
        }
    };
    Ok(ItemDef {
        id: get(&args, obj, "id")?.u32()?,
        class,
        name: opt(&args, obj, "name")
            .map(|n| n.str().map(str::to_string))
            .transpose()?,
        pose: opt(&args, obj, "pose")
            .map(|p| ConfigPose::parse(&p))
            .transpose()?,
        upright_pose: opt(&args, obj, "upright_pose")
            .map(|p| ConfigPose::parse(&p))
            .transpose()?,
        perimeter,
    })
}

fn robot(at: &At<'_>) -> Result<RobotDef, LoadError> {
    let (class, args, obj) = class_and_args(at, ROBOT_CLASSES)?;
    only_keys(&args, obj, &["id", "upright_pose"])?;
    Ok(RobotDef {
        id: get(&args, obj, "id")?.u32()?,
        class,
        upright_pose: opt(&args, obj, "upright_pose")
            .map(|p| ConfigPose::parse(&p))
            .transpose()?,
    })
}

fn list<T>(
    root: &At<'_>,
    obj: &serde_json::Map<String, serde_json::Value>,
    key: &str,
    f: fn(&At<'_>) -> Result<T, LoadError>,
) -> Result<Vec<T>, LoadError> {
    let at = get(root, obj, key)?;
    at.array()?
        .iter()
        .enumerate()
        .map(|(i, v)| f(&index(&at, i, v)))
        .collect()
}

impl TaskConfig {
    pub fn load(path: &Path) -> Result<TaskConfig, LoadError> {
        let v = parse_file(path)?;
        TaskConfig::from_value(path, &v)
    }

    /// Reads a config from JSON text; `path` names it in errors.
    pub fn from_str(path: &Path, text: &str) -> Result<TaskConfig, LoadError> {
        let v = parse_text(path, text)?;
        TaskConfig::from_value(path, &v)
    }

    fn from_value(path: &Path, v: &serde_json::Value) -> Result<TaskConfig, LoadError> {
        let root = At::root(path, v);
        let obj = root.object()?;
        only_keys(&root, obj, &["constraints", "items", "robots"])?;
        let cfg = TaskConfig {
            constraints: list(&root, obj, "constraints", constraint)?,
            items: list(&root, obj, "items", item)?,
            robots: list(&root, obj, "robots", robot)?,
        };
        let dup = |field: &str, ids: Vec<u32>| -> Result<(), LoadError> {
            let mut seen = std::collections::BTreeSet::new();
            for (i, id) in ids.into_iter().enumerate() {
                if !seen.insert(id) {
                    return Err(LoadError::DuplicateId {
                        path: path.to_path_buf(),
                        field: format!("{field}[{i}].init_args.id"),
                        id,
                    });
                }
            }
            Ok(())
        };
        dup(
            "constraints",
            cfg.constraints.iter().map(|c| c.id).collect(),
        )?;
        // Items and robots share one id space (a predicate's `item` may be the robot).
        let mut all: Vec<u32> = cfg.robots.iter().map(|r| r.id).collect();
        all.extend(cfg.items.iter().map(|i| i.id));
        dup("items", all)?;
        if cfg.robots.is_empty() {
            return Err(root.err("`robots` is empty: one robot entry is needed"));
        }
        for (i, c) in cfg.constraints.iter().enumerate() {
            for id in c.kind.items() {
                if !cfg.robots.iter().any(|r| r.id == id) && !cfg.items.iter().any(|it| it.id == id)
                {
                    return Err(LoadError::Field {
                        path: path.to_path_buf(),
                        field: format!("constraints[{i}].init_args"),
                        detail: format!("item {id} is neither a robot nor an item of the config"),
                    });
                }
            }
        }
        Ok(cfg)
    }

    pub fn constraint(&self, id: u32) -> Option<&ConstraintDef> {
        self.constraints.iter().find(|c| c.id == id)
    }

    pub fn robot(&self) -> &RobotDef {
        &self.robots[0]
    }

    pub fn item(&self, id: u32) -> Option<&ItemDef> {
        self.items.iter().find(|i| i.id == id)
    }

    /// The upright pose of `id` (robot or item).
    pub fn upright_pose(&self, id: u32) -> Option<&ConfigPose> {
        if let Some(r) = self.robots.iter().find(|r| r.id == id) {
            return r.upright_pose.as_ref();
        }
        self.item(id).and_then(|i| i.upright_pose.as_ref())
    }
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
