//! Scene files (TOML, every table rejects unknown keys): one format read by the simulator and by
//! perception.
//!
//! - What a camera sees and perception needs: `tag_size`, `min_margin`, `[camera]` (image size,
//!   intrinsics, mount), `[detector]`, and per object its `name` and `tags` (the tag-to-object
//!   map).
//! - What the renderer needs besides: an object's `size` (the box drawn, centred at
//!   `visual_offset`), `albedo`, `transparent`, and its `pose`; `[render]`.
//! - What the simulator needs besides: every object's `size` and `pose`, its physical roles
//!   (`grasps`, `fixed`, `container`, `bore`, `hinge`, `button`, `radius`, `type`), the `task`
//!   whose success checks apply and their `[checks]`, `table_z`, where a legged robot stands
//!   (`[stand.<robot>]`), `camera_on_robot`, and the `[[randomize]]` groups of a reset.
//!
//! Everything beyond `tag_size`, `[camera]` and each object's `name` is optional, so a scene for
//! perception on a real robot lists only the camera and the tags; the simulator refuses a scene
//! whose objects lack a size or a pose.

use crate::camera::Intrinsics;
use crate::detector::{DetectorConfig, Family};
use crate::error::{RenderError, SceneError};
use crate::physical::{
    BoreConfig, ButtonConfig, ChecksConfig, ContainerConfig, GraspRegion, HingeConfig,
    RandomizeGroup, RenderConfig,
};
use crate::render::{RenderObject, RenderSettings, TagPlacement};
use crate::task::Task;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A rigid transform in a config file: translation (metres) and roll-pitch-yaw (degrees,
/// `R = Rz(yaw) * Ry(pitch) * Rx(roll)`). Both default to zero.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    pub translation: [f64; 3],
    pub rpy_deg: [f64; 3],
}

impl PoseConfig {
    pub fn isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.translation;
        let [r, p, w] = self.rpy_deg.map(f64::to_radians);
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, w),
        )
    }

    fn validate(&self, field: &str) -> Result<(), SceneError> {
        for v in self.translation.iter().chain(self.rpy_deg.iter()) {
            if !v.is_finite() {
                return Err(SceneError::Value {
                    field: field.to_string(),
                    value: *v,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }
}

/// `[camera]`: image size, intrinsics (pixels) and the camera's pose in the robot base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// `base_from_camera` (camera frame: x right, y down, z forward). Default identity (object
    /// poses are then in the camera frame). A robot config's camera mount overrides it.
    #[serde(default)]
    pub mount: PoseConfig,
}

impl CameraConfig {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        }
    }
}

/// `[[objects.tags]]`: one tag on an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagConfig {
    pub id: u32,
    /// Black-square edge in metres. Default: the scene's `tag_size`.
    #[serde(default)]
    pub size: Option<f64>,
    /// The tag's pose in the object frame (`object_from_tag`; tag frame x right, y down, z into
    /// the tag). Default identity.
    #[serde(default)]
    pub pose: PoseConfig,
}

/// `[[objects]]`: an object, its tags, its rendered box and pose, and its physical roles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectConfig {
    pub name: String,
    /// KB object type. Default: the name.
    #[serde(default, rename = "type")]
    pub object_type: Option<String>,
    /// Extents of the rendered box (metres), centred at `visual_offset`. Needed to render the
    /// object and to simulate it; when given, every tag must lie on one of the box's faces.
    /// Default: none.
    #[serde(default)]
    pub size: Option<[f64; 3]>,
    /// Centre of the rendered box in the object frame. Default origin.
    #[serde(default)]
    pub visual_offset: [f64; 3],
    /// Radius for the container and bore checks (cylinders). Default: half the smaller of
    /// `size[0]`, `size[1]`.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Grey level of the object's faces in renders. Default 180.
    #[serde(default = "default_albedo")]
    pub albedo: f32,
    /// `base_from_object` at the start (the simulator places the object there). Default: none
    /// (not rendered, not simulated).
    #[serde(default)]
    pub pose: Option<PoseConfig>,
    /// Tags, with poses in the object frame (perception's tag-to-object map). Default none.
    #[serde(default)]
    pub tags: Vec<TagConfig>,
    #[serde(default)]
    pub grasps: Vec<GraspRegion>,
    /// Never moves (it can still be held, e.g. a box handle). Default false.
    #[serde(default)]
    pub fixed: bool,
    /// Glass to the camera: only its tags are rendered, what is behind shows through (it still
    /// blocks physically, e.g. a door in front of a button). Default false.
    #[serde(default)]
    pub transparent: bool,
    #[serde(default)]
    pub container: Option<ContainerConfig>,
    #[serde(default)]
    pub bore: Option<BoreConfig>,
    #[serde(default)]
    pub hinge: Option<HingeConfig>,
    #[serde(default)]
    pub button: Option<ButtonConfig>,
}

fn default_albedo() -> f32 {
    180.0
}

impl ObjectConfig {
    pub fn object_type(&self) -> &str {
        self.object_type.as_deref().unwrap_or(&self.name)
    }

    /// The check radius: `radius`, else half the smaller of `size[0]`, `size[1]`; none without
    /// either.
    pub fn radius(&self) -> Option<f64> {
        self.radius
            .or_else(|| self.size.map(|s| s[0].min(s[1]) / 2.0))
    }

    /// `object_from_visual`: the rendered box's frame.
    pub fn visual(&self) -> Isometry3<f64> {
        let [x, y, z] = self.visual_offset;
        Isometry3::translation(x, y, z)
    }
}

fn default_min_margin() -> f32 {
    30.0
}

fn default_true() -> bool {
    true
}

/// A scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name (messages, logs). Default: the file stem ([`Scene::load`]).
    #[serde(default)]
    pub name: String,
    /// Task whose success checks apply (`pick-drop`, `extract`, `door-button`, `tray`, `pour`).
    /// Default none.
    #[serde(default)]
    pub task: Option<Task>,
    /// Robot this scene is laid out for (`apprentice up` default). Default none.
    #[serde(default)]
    pub robot: Option<String>,
    /// Where floating-base robots stand, by robot name: the floating base of the nominal posture
    /// moved by this pose's x, y, z and yaw (roll and pitch must be 0). Fixed-base robots are
    /// bolted at the origin and ignore it. Default: every robot at its nominal pose.
    #[serde(default)]
    pub stand: BTreeMap<String, PoseConfig>,
    /// The posture robots start in (and return to on a robot reset), by robot name: one of the
    /// robot's named poses (`[poses.NAME]` of its TOML). Default: its nominal posture.
    #[serde(default)]
    pub start_pose: BTreeMap<String, String>,
    /// Height of the table top in the base frame: released objects fall onto it. Default none
    /// (released objects stay where they are).
    #[serde(default)]
    pub table_z: Option<f64>,
    /// Use the robot's `camera_mount` frame when it has one (default true); otherwise, or when
    /// false, the camera is fixed at `camera.mount`.
    #[serde(default = "default_true")]
    pub camera_on_robot: bool,
    /// Default tag size (black-square edge), metres.
    pub tag_size: f64,
    /// Detections whose decision margin is below this are flagged `low_margin` and fused only
    /// when an object has no better tag. Default 30.
    #[serde(default = "default_min_margin")]
    pub min_margin: f32,
    pub camera: CameraConfig,
    /// Detector settings; every key optional (see [`DetectorConfig`]).
    #[serde(default)]
    pub detector: DetectorConfig,
    #[serde(default)]
    pub render: RenderConfig,
    #[serde(default)]
    pub checks: ChecksConfig,
    #[serde(default)]
    pub objects: Vec<ObjectConfig>,
    #[serde(default)]
    pub randomize: Vec<RandomizeGroup>,
}

/// How many `extends` a scene file may chain (a cycle is refused once this deep).
pub const MAX_EXTENDS_DEPTH: usize = 4;

fn read_scene_text(path: &Path) -> Result<String, SceneError> {
    std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A scene file's TOML table, parsed.
fn table_of(path: &Path, text: &str) -> Result<toml::Table, SceneError> {
    toml::from_str(text).map_err(|e| SceneError::Parse {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// `table` (the file `path`'s) with its `extends` chain resolved, `depth` files below the one
/// loaded ([`Scene::load`]); a table without `extends` as it is.
fn resolve_extends(
    path: &Path,
    mut table: toml::Table,
    depth: usize,
) -> Result<toml::Table, SceneError> {
    let Some(base) = table.remove("extends") else {
        return Ok(table);
    };
    let extends = |reason: String| SceneError::Extends {
        path: path.to_path_buf(),
        reason,
    };
    let base = base
        .as_str()
        .ok_or_else(|| extends(format!("must be a file name, not {}", base.type_str())))?;
    if depth >= MAX_EXTENDS_DEPTH {
        return Err(extends(format!(
            "more than {MAX_EXTENDS_DEPTH} files deep (a cycle?) at {base:?}"
        )));
    }
    let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
    let base_table = table_of(&base_path, &read_scene_text(&base_path)?)?;
    let mut merged = resolve_extends(&base_path, base_table, depth + 1)?;
    merged.remove("name");
    for (key, value) in table {
        match (merged.get_mut(&key), value) {
            (Some(toml::Value::Array(ours)), toml::Value::Array(more))
                if key == "objects" || key == "randomize" =>
            {
                ours.extend(more)
            }
            (_, value) => {
                merged.insert(key, value);
            }
        }
    }
    Ok(merged)
}

fn positive(field: &str, value: f64) -> Result<(), SceneError> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::Value {
            field: field.to_string(),
            value,
            reason: "must be positive and finite",
        })
    }
}

fn bad(field: String, value: f64, reason: &'static str) -> SceneError {
    SceneError::Value {
        field,
        value,
        reason,
    }
}

impl Scene {
    /// Parse and validate a scene; `path` names it in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Read a scene file; an empty `name` becomes the file stem.
    ///
    /// A file may start from another: `extends = "base.toml"` (a path relative to the file's
    /// directory) reads the base first; the file's `[[objects]]` and `[[randomize]]` are appended
    /// to the base's and every other key replaces the base's (a whole table, e.g. `[camera]`, is
    /// replaced, not merged key by key). The base's `name` is not inherited. Bases may extend
    /// bases, at most [`MAX_EXTENDS_DEPTH`] deep. The obstacle scenes
    /// (`services/sim/scenes/*_obstacle.toml`) are a task's scene plus one solid in the way.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text = read_scene_text(path)?;
        // Without `extends` the text is parsed as it is, so errors keep their line and column
        // (a text that does not parse as TOML has no `extends`: its error is the plain parser's).
        let mut scene = match toml::from_str::<toml::Table>(&text) {
            Ok(table) if table.contains_key("extends") => {
                let scene: Scene =
                    resolve_extends(path, table, 0)?
                        .try_into()
                        .map_err(|e| SceneError::Parse {
                            path: path.to_path_buf(),
                            source: Box::new(e),
                        })?;
                scene.validate()?;
                scene
            }
            _ => Self::from_toml_str(&text, path)?,
        };
        if scene.name.is_empty() {
            scene.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        Ok(scene)
    }

    /// The scene as TOML text.
    pub fn to_toml(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|source| SceneError::Write { source })
    }

    pub fn object(&self, name: &str) -> Option<&ObjectConfig> {
        self.objects.iter().find(|o| o.name == name)
    }

    pub fn validate(&self) -> Result<(), SceneError> {
        positive("tag_size", self.tag_size)?;
        if !(self.min_margin >= 0.0 && self.min_margin.is_finite()) {
            return Err(bad(
                "min_margin".into(),
                self.min_margin.into(),
                "must be >= 0 and finite",
            ));
        }
        self.camera.intrinsics().validate()?;
        if self.camera.width == 0 || self.camera.height == 0 {
            return Err(bad("camera.width/height".into(), 0.0, "must be positive"));
        }
        self.camera.mount.validate("camera.mount")?;
        self.detector.validate()?;
        self.render_settings().validate().map_err(|e| match e {
            RenderError::Setting {
                name,
                value,
                reason,
            } => bad(format!("render.{name}"), value, reason),
            other => bad(format!("render ({other})"), f64::NAN, "invalid"),
        })?;
        let mut names: Vec<&str> = Vec::new();
        let mut owners: HashMap<u32, &str> = HashMap::new();
        for obj in &self.objects {
            if names.contains(&obj.name.as_str()) {
                return Err(SceneError::DuplicateObject {
                    name: obj.name.clone(),
                });
            }
            names.push(&obj.name);
            for tag in &obj.tags {
                if let Some(first) = owners.insert(tag.id, &obj.name) {
                    return Err(SceneError::DuplicateTag {
                        id: tag.id,
                        first: first.to_string(),
                        second: obj.name.clone(),
                    });
                }
                if let Some(size) = tag.size {
                    positive(&format!("objects.{}.tags.{}.size", obj.name, tag.id), size)?;
                }
                tag.pose
                    .validate(&format!("objects.{}.tags.{}.pose", obj.name, tag.id))?;
            }
            if let Some(size) = obj.size {
                for (k, v) in size.iter().enumerate() {
                    positive(&format!("objects.{}.size[{k}]", obj.name), *v)?;
                }
            }
            // The render box must carry the tags on its faces.
            if let Some(r) = self.render_object(obj, &Isometry3::identity()) {
                r.validate().map_err(|e| render_to_scene(e, &obj.name))?;
            }
            if let Some(pose) = &obj.pose {
                pose.validate(&format!("objects.{}.pose", obj.name))?;
            }
            self.validate_roles(obj)?;
        }
        if let Some(t) = self.task {
            for ty in t.object_types() {
                if !self.objects.iter().any(|o| o.object_type() == *ty) {
                    return Err(SceneError::TaskObjectMissing {
                        task: t.name(),
                        object_type: ty,
                    });
                }
            }
        }
        for (robot, p) in &self.stand {
            let field = |w: &str| format!("stand.{robot}.{w}");
            for (k, v) in p.translation.iter().enumerate() {
                if !v.is_finite() {
                    return Err(bad(
                        field(&format!("translation[{k}]")),
                        *v,
                        "must be finite",
                    ));
                }
            }
            for k in 0..2 {
                if p.rpy_deg[k] != 0.0 {
                    return Err(bad(
                        field(&format!("rpy_deg[{k}]")),
                        p.rpy_deg[k],
                        "a robot stands upright: only yaw (rpy_deg[2]) may be set",
                    ));
                }
            }
            if !p.rpy_deg[2].is_finite() {
                return Err(bad(field("rpy_deg[2]"), p.rpy_deg[2], "must be finite"));
            }
        }
        for g in &self.randomize {
            for n in &g.objects {
                if self.object(n).is_none() {
                    return Err(SceneError::UnknownObject {
                        name: n.clone(),
                        context: "randomize.objects".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Grasp regions, hinge, button and container of one object.
    fn validate_roles(&self, o: &ObjectConfig) -> Result<(), SceneError> {
        for g in &o.grasps {
            if !(g.radius > 0.0 && g.radius.is_finite()) {
                return Err(bad(
                    format!("objects.{}.grasps.radius", o.name),
                    g.radius,
                    "must be positive",
                ));
            }
        }
        if let Some(h) = &o.hinge {
            if Vector3::from(h.axis).norm() < 1e-9 {
                return Err(bad(
                    format!("objects.{}.hinge.axis", o.name),
                    0.0,
                    "must be non-zero",
                ));
            }
        }
        if let Some(b) = &o.button {
            if let Some(d) = &b.blocked_by {
                if self.object(d).and_then(|x| x.hinge.as_ref()).is_none() {
                    return Err(SceneError::UnknownObject {
                        name: d.clone(),
                        context: format!("objects.{}.button.blocked_by (a hinged object)", o.name),
                    });
                }
            }
        }
        if let Some(c) = &o.container {
            if !(c.inner_radius > 0.0 && c.rim_z > c.floor_z) {
                return Err(bad(
                    format!("objects.{}.container", o.name),
                    c.inner_radius,
                    "needs inner_radius > 0 and rim_z > floor_z",
                ));
            }
            if !(c.chamfer_m >= 0.0 && c.chamfer_m < c.rim_z - c.floor_z) {
                return Err(bad(
                    format!("objects.{}.container.chamfer_m", o.name),
                    c.chamfer_m,
                    "must be >= 0 and less than the depth rim_z - floor_z",
                ));
            }
        }
        if let Some(b) = &o.bore {
            if !(b.chamfer_m >= 0.0 && b.chamfer_m.is_finite()) {
                return Err(bad(
                    format!("objects.{}.bore.chamfer_m", o.name),
                    b.chamfer_m,
                    "must be >= 0 and finite",
                ));
            }
        }
        Ok(())
    }

    /// Tag size for `id`: the object's tag entry, else the scene default.
    pub fn tag_size_for(&self, id: u32) -> f64 {
        self.objects
            .iter()
            .flat_map(|o| o.tags.iter())
            .find(|t| t.id == id)
            .and_then(|t| t.size)
            .unwrap_or(self.tag_size)
    }

    /// The family that object tags belong to: the first configured detector family.
    pub fn object_family(&self) -> Family {
        self.detector
            .families
            .first()
            .copied()
            .unwrap_or(Family::Tag36h11)
    }

    /// The render box of `o` with the object frame at `camera_from_object`; none for an object
    /// without a `size`.
    pub fn render_object(
        &self,
        o: &ObjectConfig,
        camera_from_object: &Isometry3<f64>,
    ) -> Option<RenderObject> {
        let size = o.size?;
        let visual = o.visual();
        let visual_inv = visual.inverse();
        Some(RenderObject {
            camera_from_object: camera_from_object * visual,
            half_extents: Vector3::from(size) / 2.0,
            albedo: o.albedo,
            tags: o
                .tags
                .iter()
                .map(|t| TagPlacement {
                    id: t.id,
                    size: t.size.unwrap_or(self.tag_size),
                    object_from_tag: visual_inv * t.pose.isometry(),
                })
                .collect(),
            transparent: o.transparent,
        })
    }

    /// Render boxes of the objects that have a `size` and a `pose`, at their poses in the file,
    /// seen from the fixed camera mount (`camera_from_object = mount^-1 * base_from_object`).
    pub fn render_objects(&self) -> Vec<RenderObject> {
        let camera_from_base = self.camera.mount.isometry().inverse();
        self.objects
            .iter()
            .filter_map(|o| {
                let base_from_object = o.pose?.isometry();
                self.render_object(o, &(camera_from_base * base_from_object))
            })
            .collect()
    }

    /// Render settings for this scene's camera and `[render]` section (photometry at the
    /// renderer's defaults).
    pub fn render_settings(&self) -> RenderSettings {
        RenderSettings {
            supersample: self.render.supersample,
            blur_sigma: self.render.blur_sigma,
            noise_sigma: self.render.noise_sigma,
            ..RenderSettings::new(
                self.camera.width,
                self.camera.height,
                self.camera.intrinsics(),
            )
        }
    }
}

fn render_to_scene(e: RenderError, object: &str) -> SceneError {
    match e {
        RenderError::TagId { id, .. } => SceneError::Tag {
            id,
            reason: format!("on object {object:?}: not a tag36h11 id, so it cannot be rendered"),
        },
        RenderError::TagOffFace { id, distance_m } => SceneError::Tag {
            id,
            reason: format!(
                "on object {object:?}: not flat on a face of the box with z pointing in (off by {distance_m} m)"
            ),
        },
        RenderError::TagOverhang { id } => SceneError::Tag {
            id,
            reason: format!("on object {object:?}: tag with its white border overhangs its face"),
        },
        other => SceneError::Tag {
            id: 0,
            reason: format!("on object {object:?}: {other}"),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
tag_size = 0.05
[camera]
width = 640
height = 480
fx = 500.0
fy = 500.0
cx = 320.0
cy = 240.0
[[objects]]
name = "a"
tags = [{ id = 1 }]
"#;

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::from_toml_str(text, Path::new("t.toml"))
    }

    #[test]
    fn a_scene_extends_another_adding_objects_and_replacing_keys() {
        let dir = std::env::temp_dir().join(format!("scene-extends-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("base.toml"), format!("name = \"base\"\n{MINIMAL}")).unwrap();
        let child = "extends = \"base.toml\"\ntag_size = 0.07\n\
                     [[objects]]\nname = \"wall\"\nsize = [0.2, 0.02, 0.2]\n";
        std::fs::write(dir.join("child.toml"), child).unwrap();
        let s = Scene::load(dir.join("child.toml")).unwrap();
        assert_eq!(s.name, "child", "the base's name is not inherited");
        assert_eq!(s.tag_size, 0.07);
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["a", "wall"]);
        assert_eq!(s.camera.width, 640);

        // A duplicate name across the two files is the validator's named error.
        std::fs::write(
            dir.join("dup.toml"),
            "extends = \"base.toml\"\n[[objects]]\nname = \"a\"\n",
        )
        .unwrap();
        assert!(matches!(
            Scene::load(dir.join("dup.toml")),
            Err(SceneError::DuplicateObject { ref name }) if name == "a"
        ));
        // A cycle stops at the depth limit, naming the file.
        std::fs::write(dir.join("loop.toml"), "extends = \"loop.toml\"\n").unwrap();
        let e = Scene::load(dir.join("loop.toml")).unwrap_err();
        assert!(matches!(e, SceneError::Extends { .. }), "{e}");
        assert!(e.to_string().contains("more than 4 files deep"), "{e}");
        // Not a string; a missing base is the I/O error naming the base.
        std::fs::write(dir.join("num.toml"), "extends = 3\n").unwrap();
        let e = Scene::load(dir.join("num.toml")).unwrap_err();
        assert!(
            e.to_string().contains("must be a file name, not integer"),
            "{e}"
        );
        std::fs::write(dir.join("gone.toml"), "extends = \"nope.toml\"\n").unwrap();
        assert!(matches!(
            Scene::load(dir.join("gone.toml")),
            Err(SceneError::Io { ref path, .. }) if path.ends_with("nope.toml")
        ));
        // Without extends, a parse error keeps its line.
        std::fs::write(
            dir.join("typo.toml"),
            MINIMAL.replace("tag_size", "tagsize"),
        )
        .unwrap();
        let e = Scene::load(dir.join("typo.toml")).unwrap_err();
        assert!(e.to_string().contains("line"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn defaults_apply() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.min_margin, 30.0);
        assert_eq!(s.detector, DetectorConfig::default());
        assert_eq!(s.camera.mount, PoseConfig::default());
        assert_eq!(s.objects[0].albedo, 180.0);
        assert_eq!(s.objects[0].object_type(), "a");
        assert_eq!(s.objects[0].radius(), None);
        assert_eq!(s.tag_size_for(1), 0.05);
        assert_eq!(s.tag_size_for(99), 0.05);
        assert_eq!((s.task, s.table_z, s.camera_on_robot), (None, None, true));
        assert_eq!(s.render, RenderConfig::default());
        assert_eq!(s.checks, ChecksConfig::default());
        // Without size and pose an object is not rendered.
        assert!(s.render_objects().is_empty());
        assert_eq!(s.render_settings().supersample, 2);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors() {
        let typo = MINIMAL.replace("tag_size", "tagsize");
        assert!(matches!(parse(&typo), Err(SceneError::Parse { .. })));
        let extra = MINIMAL.replace("name = \"a\"", "name = \"a\"\ncolour = 3");
        assert!(matches!(parse(&extra), Err(SceneError::Parse { .. })));
        let dup = format!("{MINIMAL}\n[[objects]]\nname = \"b\"\ntags = [{{ id = 1 }}]\n");
        assert!(matches!(
            parse(&dup),
            Err(SceneError::DuplicateTag { id: 1, .. })
        ));
        let neg = MINIMAL.replace("0.05", "-0.05");
        assert!(matches!(parse(&neg), Err(SceneError::Value { .. })));
        let off_face = MINIMAL.replace("name = \"a\"", "name = \"a\"\nsize = [0.1, 0.1, 0.1]");
        assert!(matches!(
            parse(&off_face),
            Err(SceneError::Tag { id: 1, .. })
        ));
        let fx = MINIMAL.replace("fx = 500.0", "fx = 0.0");
        assert!(matches!(parse(&fx), Err(SceneError::Camera(_))));
        let det = format!("{MINIMAL}\n[detector]\ndecimate = 0.5\n");
        assert!(matches!(
            parse(&det),
            Err(SceneError::Detector(crate::DetectorConfigError {
                name: "decimate",
                ..
            }))
        ));
        let render = format!("{MINIMAL}\n[render]\nsupersample = 0\n");
        assert!(matches!(
            parse(&render),
            Err(SceneError::Value { ref field, .. }) if field == "render.supersample"
        ));
        // A chamfer deeper than the container, or negative on a bore, names its field; a valid
        // one round-trips and a zero one is not written.
        let cup = |c: &str| {
            format!(
                "{MINIMAL}\n[[objects]]\nname = \"cup\"\ncontainer = {{ inner_radius = 0.01, \
                 floor_z = 0.0, rim_z = 0.04{c} }}\n"
            )
        };
        assert!(matches!(
            parse(&cup(", chamfer_m = 0.04")),
            Err(SceneError::Value { ref field, value, .. })
                if field == "objects.cup.container.chamfer_m" && value == 0.04
        ));
        let ok = parse(&cup(", chamfer_m = 0.005")).unwrap();
        assert_eq!(ok.objects[1].container.unwrap().chamfer_m, 0.005);
        assert!(ok.to_toml().unwrap().contains("chamfer_m = 0.005"));
        let sharp = parse(&cup("")).unwrap();
        assert_eq!(sharp.objects[1].container.unwrap().chamfer_m, 0.0);
        assert!(!sharp.to_toml().unwrap().contains("chamfer_m"));
        let bore = format!(
            "{MINIMAL}\n[[objects]]\nname = \"b\"\nbore = {{ radius = 0.01, top_z = 0.0, chamfer_m = -0.001 }}\n"
        );
        assert!(matches!(
            parse(&bore),
            Err(SceneError::Value { ref field, .. }) if field == "objects.b.bore.chamfer_m"
        ));
    }

    #[test]
    fn task_names_parse_into_the_enum_and_unknown_ones_list_the_allowed() {
        let with = |task: &str, ty: &str| {
            MINIMAL.replace("tag_size", &format!("task = \"{task}\"\ntag_size"))
                + &format!("[[objects]]\nname = \"t\"\ntype = \"{ty}\"\n")
        };
        assert_eq!(parse(&with("tray", "tray")).unwrap().task, Some(Task::Tray));
        match parse(&with("juggle", "tray")) {
            Err(SceneError::Parse { source, .. }) => {
                let m = source.to_string();
                assert!(
                    m.contains("unknown task 'juggle' (expected one of pick-drop, extract, door-button, tray, pour, place)"),
                    "{m}"
                );
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
        assert!(matches!(
            parse(&with("pick-drop", "cylinder")),
            Err(SceneError::TaskObjectMissing {
                task: "pick-drop",
                object_type: "container"
            })
        ));
    }

    #[test]
    fn roles_and_stands_are_checked() {
        let obj = |extra: &str| format!("{MINIMAL}[[objects]]\nname = \"d\"\n{extra}\n");
        assert!(matches!(
            parse(&obj("hinge = { axis = [0.0, 0.0, 0.0] }")),
            Err(SceneError::Value { ref field, .. }) if field == "objects.d.hinge.axis"
        ));
        assert!(matches!(
            parse(&obj("button = { blocked_by = \"a\" }")),
            Err(SceneError::UnknownObject { ref name, .. }) if name == "a"
        ));
        assert!(matches!(
            parse(&obj("container = { inner_radius = 0.05, floor_z = 0.1, rim_z = 0.0 }")),
            Err(SceneError::Value { ref field, .. }) if field == "objects.d.container"
        ));
        assert!(matches!(
            parse(&obj("grasps = [{ point = [0.0, 0.0, 0.0], radius = 0.0 }]")),
            Err(SceneError::Value { ref field, .. }) if field == "objects.d.grasps.radius"
        ));
        let tilted = MINIMAL.replace(
            "tag_size",
            "stand.atlas = { rpy_deg = [5.0, 0.0, 0.0] }\ntag_size",
        );
        assert!(matches!(
            parse(&tilted),
            Err(SceneError::Value { ref field, .. }) if field == "stand.atlas.rpy_deg[0]"
        ));
        let group = format!("{MINIMAL}[[randomize]]\nobjects = [\"a\", \"nope\"]\n");
        assert!(matches!(
            parse(&group),
            Err(SceneError::UnknownObject { ref name, .. }) if name == "nope"
        ));
    }

    #[test]
    fn render_box_follows_the_visual_offset_and_radius_defaults_to_the_box() {
        let text = MINIMAL.replace(
            "tags = [{ id = 1 }]",
            "size = [0.06, 0.08, 0.12]\nvisual_offset = [0.0, 0.0, 0.06]\npose = { translation = [0.0, 0.0, 1.0] }\n\
             tags = [{ id = 1, size = 0.04, pose = { translation = [0.0, 0.0, 0.12], rpy_deg = [180.0, 0.0, 0.0] } }]",
        );
        let s = parse(&text).unwrap();
        let o = &s.objects[0];
        assert_eq!(o.radius(), Some(0.03));
        let r = s.render_object(o, &Isometry3::identity()).unwrap();
        assert_eq!(
            r.camera_from_object.translation.vector,
            Vector3::new(0.0, 0.0, 0.06)
        );
        assert_eq!(r.tags[0].object_from_tag.translation.vector.z, 0.06);
        assert_eq!(r.half_extents, Vector3::new(0.03, 0.04, 0.06));
        assert_eq!(s.render_objects().len(), 1);
        // The TOML form reads back as the same scene.
        assert_eq!(parse(&s.to_toml().unwrap()).unwrap(), s);
    }

    #[test]
    fn rpy_is_zyx() {
        let p = PoseConfig {
            translation: [1.0, 2.0, 3.0],
            rpy_deg: [0.0, 0.0, 90.0],
        };
        let x = p.isometry().rotation * Vector3::x();
        assert!((x - Vector3::y()).norm() < 1e-12);
    }
}
