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

pub use apprentice_contract::cclfd::{
    Axis, ConstraintDef, ConstraintKind, HeightDirection, ItemDef, RobotDef, TaskConfig,
};
use apprentice_contract::Pose;

use crate::data::{quat_xyzw, vec3};
use crate::error::LoadError;
use crate::json::{get, index, only_keys, opt, parse_file, parse_text, At};

fn parse_axis(at: &At<'_>) -> Result<Axis, LoadError> {
    match at.str()? {
        "x" => Ok(Axis::X),
        "y" => Ok(Axis::Y),
        "z" => Ok(Axis::Z),
        other => Err(at.err(format!("unknown axis `{other}` (x, y, z)"))),
    }
}

/// `{"position": [x, y, z], "orientation": [x, y, z, w]}` (the 2018 order).
fn parse_pose(at: &At<'_>) -> Result<Pose, LoadError> {
    let obj = at.object()?;
    only_keys(at, obj, &["position", "orientation"])?;
    let p = vec3(&get(at, obj, "position")?)?;
    let q = quat_xyzw(&get(at, obj, "orientation")?)?;
    Ok(Pose::from_parts(p, q))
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
    opt(args, obj, "axis").map_or(Ok(Axis::Z), |a| parse_axis(&a))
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
            .map(|p| parse_pose(&p))
            .transpose()?,
        upright_pose: opt(&args, obj, "upright_pose")
            .map(|p| parse_pose(&p))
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
            .map(|p| parse_pose(&p))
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

/// Reads a `config.json`.
pub fn load(path: &Path) -> Result<TaskConfig, LoadError> {
    let v = parse_file(path)?;
    from_value(path, &v)
}

/// Reads a config from JSON text; `path` names it in errors.
pub fn from_str(path: &Path, text: &str) -> Result<TaskConfig, LoadError> {
    let v = parse_text(path, text)?;
    from_value(path, &v)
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
    dup("robots", cfg.robots.iter().map(|r| r.id).collect())?;
    // Items and robots share one id space (a predicate's `item` may be the robot).
    for (i, it) in cfg.items.iter().enumerate() {
        if cfg.is_robot(it.id) || cfg.items[..i].iter().any(|o| o.id == it.id) {
            return Err(LoadError::DuplicateId {
                path: path.to_path_buf(),
                field: format!("items[{i}].init_args.id"),
                id: it.id,
            });
        }
    }
    if cfg.robots.is_empty() {
        return Err(root.err("`robots` is empty: one robot entry is needed"));
    }
    for (i, c) in cfg.constraints.iter().enumerate() {
        for id in c.kind.items() {
            if !cfg.robots.iter().any(|r| r.id == id) && !cfg.items.iter().any(|it| it.id == id) {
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
