//! Simulation scene files (TOML): camera, tagged objects with their poses and physical roles
//! (grasp regions, container, bore, hinge, button), the table height, the task whose success
//! checks apply, and the randomisation groups used by `SIM_RESET`.
//!
//! The perception part (camera, detector, tag size, objects and tags) is the same as
//! apprentice-perception's scene file; [`SimScene::perception_scene`] derives the file the
//! perception service needs, so one scene file drives both.

use crate::error::SimError;
use apprentice_perception::scene::{CameraConfig, ObjectConfig, PoseConfig, TagConfig};
use apprentice_perception::{DetectorConfig, RenderObject, SceneConfig, TagPlacement};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A region an end effector grasps: the tool point within `radius` of the box
/// `point +- half_lengths` (object frame; zero half-lengths make it a sphere).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspRegion {
    /// Name for messages ("handle", "body", ...). Default "".
    #[serde(default)]
    pub name: String,
    /// Centre in the object frame, metres.
    pub point: [f64; 3],
    /// Metres, per object axis. Default zero.
    #[serde(default)]
    pub half_lengths: [f64; 3],
    /// Metres. The gripper must close with its tool point at most this far from the region.
    pub radius: f64,
}

impl GraspRegion {
    /// Distance from a point in the object frame to the region's core box.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let excess = ((p[k] - self.point[k]).abs() - self.half_lengths[k]).max(0.0);
            d2 += excess * excess;
        }
        d2.sqrt()
    }
}

/// An open-topped container: things released above its opening drop onto its floor.
/// Axis = the object's z axis through its origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContainerConfig {
    /// Inner radius of the opening, metres.
    pub inner_radius: f64,
    /// Inner floor height in the object frame, metres.
    pub floor_z: f64,
    /// Rim height in the object frame, metres.
    pub rim_z: f64,
}

/// A cylindrical bore (the extraction task's box): axis = the object's z axis through its origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoreConfig {
    pub radius: f64,
    /// Height of the bore's mouth in the object frame, metres.
    pub top_z: f64,
}

/// A hinge: the object rotates about `axis` (object frame, at its initial pose) through `point`.
/// Angle 0 = closed (the pose in the file); positive angles open it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HingeConfig {
    #[serde(default)]
    pub point: [f64; 3],
    #[serde(default = "default_hinge_axis")]
    pub axis: [f64; 3],
    /// Default 120.
    #[serde(default = "default_max_angle")]
    pub max_angle_deg: f64,
}

fn default_hinge_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn default_max_angle() -> f64 {
    120.0
}

/// A push button whose face is the object's x = 0 plane, facing +x. It is pressed while a tool
/// point is at `x <= press_x` (and `x >= -0.05`) within `radius` of the x axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButtonConfig {
    /// Metres. Default 0.01.
    #[serde(default = "default_press_x")]
    pub press_x: f64,
    /// Metres. Default 0.03.
    #[serde(default = "default_button_radius")]
    pub radius: f64,
    /// A hinged object in front of the button: pressing registers only once it is open past
    /// `unblocked_angle_deg`. Default none.
    #[serde(default)]
    pub blocked_by: Option<String>,
    /// Default 40.
    #[serde(default = "default_unblocked")]
    pub unblocked_angle_deg: f64,
}

fn default_press_x() -> f64 {
    0.01
}
fn default_button_radius() -> f64 {
    0.03
}
fn default_unblocked() -> f64 {
    40.0
}

/// `[[objects]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimObjectConfig {
    pub name: String,
    /// KB object type. Default: the name.
    #[serde(default, rename = "type")]
    pub object_type: Option<String>,
    /// Extents of the rendered box (metres), centred at `visual_offset`.
    pub size: [f64; 3],
    /// Centre of the rendered box in the object frame. Default origin.
    #[serde(default)]
    pub visual_offset: [f64; 3],
    /// Radius for the container and bore checks (cylinders). Default: half the smaller of
    /// `size[0]`, `size[1]`.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Grey level. Default 180.
    #[serde(default = "default_albedo")]
    pub albedo: f32,
    /// `base_from_object` at the start.
    pub pose: PoseConfig,
    /// Tags, with poses in the object frame (perception's tag-to-object map).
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

impl SimObjectConfig {
    pub fn object_type(&self) -> &str {
        self.object_type.as_deref().unwrap_or(&self.name)
    }
    pub fn radius(&self) -> f64 {
        self.radius
            .unwrap_or_else(|| self.size[0].min(self.size[1]) / 2.0)
    }
    /// `object_from_visual`: the rendered box's frame.
    pub fn visual(&self) -> Isometry3<f64> {
        let [x, y, z] = self.visual_offset;
        Isometry3::translation(x, y, z)
    }
    /// Lowest point of the rendered box below the object origin along base z, for `pose`.
    pub fn bottom_below_origin(&self, base_from_object: &Isometry3<f64>) -> f64 {
        let v = self.visual();
        let mut lo = f64::INFINITY;
        for i in 0..8 {
            let s = |b: usize| if i & b == 0 { -0.5 } else { 0.5 };
            let c = Point3::new(
                s(1) * self.size[0],
                s(2) * self.size[1],
                s(4) * self.size[2],
            );
            let w = base_from_object.rotation * (v * c).coords;
            lo = lo.min(w.z);
        }
        -lo
    }
}

/// `[[randomize]]`: objects moved together by one random planar transform at a randomised
/// reset, about the first object's origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomizeGroup {
    pub objects: Vec<String>,
    /// Uniform +- this in x and y, metres. Default 0.05.
    #[serde(default = "default_jitter_m")]
    pub position_m: f64,
    /// Uniform +- this about z, degrees. Default 10.
    #[serde(default = "default_jitter_deg")]
    pub yaw_deg: f64,
}

fn default_jitter_m() -> f64 {
    0.05
}
fn default_jitter_deg() -> f64 {
    10.0
}

/// `[checks]`: thresholds of the physical success checks (every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChecksConfig {
    /// door-button: the door must be open at least this far, degrees [35].
    pub door_open_deg: f64,
    /// tray: lifted at least this far above its start, metres [0.08].
    pub tray_lift_m: f64,
    /// tray: tilt from level never above this while lifted (> 1 cm up), degrees [6].
    pub tray_tilt_deg: f64,
    /// extract: the cylinder's bottom must end at least this far above the bore mouth, m [0.01].
    pub extract_clear_m: f64,
    /// Legged robots (every task): no foot may move more than this from where it stood at the
    /// reset, m [0.005]. (Their centre of mass must also stay over the support polygon.)
    pub foot_drift_m: f64,
}

impl Default for ChecksConfig {
    fn default() -> Self {
        ChecksConfig {
            door_open_deg: 35.0,
            tray_lift_m: 0.08,
            tray_tilt_deg: 6.0,
            foot_drift_m: 0.005,
            extract_clear_m: 0.01,
        }
    }
}

/// `[render]`: camera image synthesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Sub-samples per pixel side [2].
    pub supersample: u32,
    /// Gaussian blur sigma, pixels [0].
    pub blur_sigma: f64,
    /// Additive noise sigma, grey levels [0] (seeded by --seed).
    pub noise_sigma: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            supersample: 2,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
        }
    }
}

/// A scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimScene {
    /// Scene name (messages, logs). Default: the file stem.
    #[serde(default)]
    pub name: String,
    /// Paper task whose success checks apply: "pick-drop", "extract", "door-button", "tray".
    /// Default none.
    #[serde(default)]
    pub task: Option<String>,
    /// Robot this scene is laid out for (`apprentice up` default). Default none.
    #[serde(default)]
    pub robot: Option<String>,
    /// Where floating-base robots stand, by robot name: the floating base of the nominal posture
    /// moved by this pose's x, y, z and yaw (roll and pitch must be 0). Fixed-base robots are
    /// bolted at the origin and ignore it. Default: every robot at its nominal pose.
    #[serde(default)]
    pub stand: std::collections::BTreeMap<String, PoseConfig>,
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
    /// Perception's low-margin threshold. Default 30.
    #[serde(default = "default_min_margin")]
    pub min_margin: f32,
    pub camera: CameraConfig,
    #[serde(default)]
    pub detector: DetectorConfig,
    #[serde(default)]
    pub render: RenderConfig,
    #[serde(default)]
    pub checks: ChecksConfig,
    pub objects: Vec<SimObjectConfig>,
    #[serde(default)]
    pub randomize: Vec<RandomizeGroup>,
}

fn default_true() -> bool {
    true
}
fn default_min_margin() -> f32 {
    30.0
}

/// The four paper tasks (names as in apprentice-kb's generator).
pub const TASKS: [&str; 4] = ["pick-drop", "extract", "door-button", "tray"];

/// Object types each task's checks need.
pub fn task_objects(task: &str) -> &'static [&'static str] {
    match task {
        "pick-drop" => &["cylinder", "container"],
        "extract" => &["box", "cylinder"],
        "door-button" => &["door", "button"],
        "tray" => &["tray"],
        _ => &[],
    }
}

/// Where shipped scenes live.
pub fn builtin_scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// A scene name (file stem under the shipped `scenes/`) or a path.
pub fn resolve_scene(spec: &str) -> Result<PathBuf, SimError> {
    let p = Path::new(spec);
    if p.exists() {
        return Ok(p.to_path_buf());
    }
    let shipped = builtin_scenes_dir().join(format!("{spec}.toml"));
    if shipped.exists() {
        return Ok(shipped);
    }
    Err(SimError::SceneNotFound {
        spec: spec.to_string(),
        tried: vec![p.to_path_buf(), shipped],
    })
}

fn bad(field: String, value: f64, reason: &'static str) -> SimError {
    SimError::SceneValue {
        field,
        value,
        reason,
    }
}

impl SimScene {
    pub fn load(spec: &str) -> Result<SimScene, SimError> {
        let path = resolve_scene(spec)?;
        let text = std::fs::read_to_string(&path).map_err(|source| SimError::SceneIo {
            path: path.clone(),
            source,
        })?;
        let mut scene = SimScene::from_toml_str(&text, &path)?;
        if scene.name.is_empty() {
            scene.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        Ok(scene)
    }

    pub fn from_toml_str(text: &str, path: &Path) -> Result<SimScene, SimError> {
        let scene: SimScene = toml::from_str(text).map_err(|e| SimError::SceneParse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn object(&self, name: &str) -> Option<&SimObjectConfig> {
        self.objects.iter().find(|o| o.name == name)
    }

    pub fn validate(&self) -> Result<(), SimError> {
        // Camera, detector, tag ids, duplicate names/tags: perception's own checks.
        self.perception_scene()
            .validate()
            .map_err(|e| SimError::Perception {
                message: e.to_string(),
            })?;
        if let Some(t) = &self.task {
            if !TASKS.contains(&t.as_str()) {
                return Err(SimError::UnknownTask {
                    task: t.clone(),
                    expected: TASKS.join(", "),
                });
            }
            for ty in task_objects(t) {
                if !self.objects.iter().any(|o| o.object_type() == *ty) {
                    return Err(SimError::TaskObjectMissing {
                        task: t.clone(),
                        object_type: (*ty).to_string(),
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
        for o in &self.objects {
            for (k, v) in o.size.iter().enumerate() {
                if !(*v > 0.0 && v.is_finite()) {
                    return Err(bad(
                        format!("objects.{}.size[{k}]", o.name),
                        *v,
                        "must be positive",
                    ));
                }
            }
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
                        return Err(SimError::UnknownObject {
                            name: d.clone(),
                            context: format!(
                                "objects.{}.button.blocked_by (a hinged object)",
                                o.name
                            ),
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
            }
            // The render box must carry the tags on its faces.
            self.render_object(o, &Isometry3::identity())
                .validate()
                .map_err(|e| SimError::Perception {
                    message: format!("object {}: {e}", o.name),
                })?;
        }
        for g in &self.randomize {
            for n in &g.objects {
                if self.object(n).is_none() {
                    return Err(SimError::UnknownObject {
                        name: n.clone(),
                        context: "randomize.objects".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The scene file apprentice-perception needs: camera, detector, tag sizes and each object's
    /// tags (no render geometry: the object frame need not be the render box's centre).
    pub fn perception_scene(&self) -> SceneConfig {
        SceneConfig {
            tag_size: self.tag_size,
            min_margin: self.min_margin,
            camera: self.camera.clone(),
            detector: self.detector.clone(),
            objects: self
                .objects
                .iter()
                .filter(|o| !o.tags.is_empty())
                .map(|o| ObjectConfig {
                    name: o.name.clone(),
                    size: None,
                    albedo: o.albedo,
                    pose: Some(o.pose),
                    tags: o.tags.clone(),
                })
                .collect(),
        }
    }

    /// The perception scene as TOML text (what `apprentice up` hands to apprentice-perception).
    pub fn perception_scene_toml(&self) -> Result<String, SimError> {
        toml::to_string(&self.perception_scene()).map_err(|e| SimError::Perception {
            message: e.to_string(),
        })
    }

    /// The render box of `o` at `camera_from_object`.
    pub fn render_object(
        &self,
        o: &SimObjectConfig,
        camera_from_object: &Isometry3<f64>,
    ) -> RenderObject {
        let visual = o.visual();
        let visual_inv = visual.inverse();
        RenderObject {
            camera_from_object: camera_from_object * visual,
            half_extents: Vector3::from(o.size) / 2.0,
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_scene_loads_and_feeds_perception() {
        let mut names = Vec::new();
        for entry in std::fs::read_dir(builtin_scenes_dir()).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let scene = SimScene::load(path.to_str().unwrap()).unwrap();
                // The derived perception scene round-trips through TOML and validates.
                let text = scene.perception_scene_toml().unwrap();
                let p = SceneConfig::from_toml_str(&text, &path).unwrap();
                assert_eq!(
                    p.objects.len(),
                    scene.objects.iter().filter(|o| !o.tags.is_empty()).count()
                );
                names.push(scene.task.clone().unwrap_or_default());
            }
        }
        names.sort();
        // one scene per paper task at least
        for t in TASKS {
            assert!(
                names.iter().any(|n| n == t),
                "no shipped scene for {t}: {names:?}"
            );
        }
    }

    #[test]
    fn scene_errors_are_specific() {
        let text = std::fs::read_to_string(builtin_scenes_dir().join("pick_drop.toml")).unwrap();
        let p = Path::new("x.toml");
        let typo = text.replacen("table_z", "tablez", 1);
        assert!(matches!(
            SimScene::from_toml_str(&typo, p),
            Err(SimError::SceneParse { .. })
        ));
        let task = text.replacen("task = \"pick-drop\"", "task = \"juggle\"", 1);
        assert!(matches!(
            SimScene::from_toml_str(&task, p),
            Err(SimError::UnknownTask { .. })
        ));
        let missing = text.replacen("type = \"container\"", "type = \"bucket\"", 1);
        assert!(matches!(
            SimScene::from_toml_str(&missing, p),
            Err(SimError::TaskObjectMissing { ref object_type, .. }) if object_type == "container"
        ));
        assert!(matches!(
            SimScene::load("no-such-scene"),
            Err(SimError::SceneNotFound { .. })
        ));
    }
}
