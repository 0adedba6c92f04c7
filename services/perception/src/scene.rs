//! Scene files (TOML): camera, detector settings, tag size, and objects with their tags; the
//! tag-to-object map and the multi-tag object pose estimate.

use crate::camera::Intrinsics;
use crate::detector::{tag_corners_in_tag_frame, Detection, DetectorConfig, Family, TagPose};
use crate::error::{RenderError, SceneError};
use crate::fusion::{refine_pose, Correspondence};
use crate::render::{RenderObject, RenderSettings, TagPlacement};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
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

/// `[[objects]]`: an object, its tags and (for simulation) its shape and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectConfig {
    pub name: String,
    /// Box extents in metres, centred on the object frame. Needed to render the object; when
    /// given, every tag must lie on one of its faces. Default: none.
    #[serde(default)]
    pub size: Option<[f64; 3]>,
    /// Grey level of the object's faces in renders. Default 180.
    #[serde(default = "default_albedo")]
    pub albedo: f32,
    /// `base_from_object` used by the simulator to place the object. Default: none (not rendered).
    #[serde(default)]
    pub pose: Option<PoseConfig>,
    pub tags: Vec<TagConfig>,
}

fn default_albedo() -> f32 {
    180.0
}

fn default_min_margin() -> f32 {
    30.0
}

/// A scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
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
    pub objects: Vec<ObjectConfig>,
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

impl SceneConfig {
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, SceneError> {
        let scene: SceneConfig = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    pub fn validate(&self) -> Result<(), SceneError> {
        positive("tag_size", self.tag_size)?;
        if !(self.min_margin >= 0.0 && self.min_margin.is_finite()) {
            return Err(SceneError::Value {
                field: "min_margin".into(),
                value: self.min_margin.into(),
                reason: "must be >= 0 and finite",
            });
        }
        self.camera.intrinsics().validate()?;
        if self.camera.width == 0 || self.camera.height == 0 {
            return Err(SceneError::Value {
                field: "camera.width/height".into(),
                value: 0.0,
                reason: "must be positive",
            });
        }
        self.camera.mount.validate("camera.mount")?;
        self.detector.validate().map_err(|e| SceneError::Value {
            field: "detector".into(),
            value: f64::NAN,
            reason: match e {
                crate::error::DetectError::Config { reason, .. } => reason,
                _ => "invalid",
            },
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
                for v in size {
                    positive(&format!("objects.{}.size", obj.name), v)?;
                }
                self.render_object(obj, &Isometry3::identity())
                    .validate()
                    .map_err(|e| render_to_scene(e, &obj.name))?;
            }
            if let Some(pose) = &obj.pose {
                pose.validate(&format!("objects.{}.pose", obj.name))?;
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

    fn render_object(
        &self,
        obj: &ObjectConfig,
        camera_from_object: &Isometry3<f64>,
    ) -> RenderObject {
        let size = obj.size.unwrap_or([0.0; 3]);
        RenderObject {
            camera_from_object: *camera_from_object,
            half_extents: Vector3::new(size[0], size[1], size[2]) / 2.0,
            albedo: obj.albedo,
            tags: obj
                .tags
                .iter()
                .map(|t| TagPlacement {
                    id: t.id,
                    size: t.size.unwrap_or(self.tag_size),
                    object_from_tag: t.pose.isometry(),
                })
                .collect(),
            transparent: false,
        }
    }

    /// Render objects for the objects that have a `size` and a `pose`, placed through the
    /// camera mount (`camera_from_object = mount^-1 * base_from_object`).
    pub fn render_objects(&self) -> Vec<RenderObject> {
        let camera_from_base = self.camera.mount.isometry().inverse();
        self.objects
            .iter()
            .filter(|o| o.size.is_some())
            .filter_map(|o| {
                let base_from_object = o.pose?.isometry();
                Some(self.render_object(o, &(camera_from_base * base_from_object)))
            })
            .collect()
    }

    /// Render settings for this scene's camera (supersampling etc. at their defaults).
    pub fn render_settings(&self) -> RenderSettings {
        RenderSettings::new(
            self.camera.width,
            self.camera.height,
            self.camera.intrinsics(),
        )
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

/// A detection with its pose (if estimable) and quality flag.
#[derive(Debug, Clone, PartialEq)]
pub struct TagObservation {
    pub detection: Detection,
    /// Tag size used for the pose, metres.
    pub tag_size: f64,
    pub pose: Option<TagPose>,
    /// Decision margin below the scene's `min_margin`.
    pub low_margin: bool,
}

/// An object pose estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectEstimate {
    pub name: String,
    pub camera_from_object: Isometry3<f64>,
    /// `mount * camera_from_object`.
    pub base_from_object: Isometry3<f64>,
    /// Ids of the tags fused.
    pub tag_ids: Vec<u32>,
    /// RMS pixel reprojection error of all fused corners.
    pub rms_px: f64,
    /// Only low-margin tags were available; the estimate is not to be trusted blindly.
    pub low_margin: bool,
    /// Smallest decision margin among the fused tags.
    pub min_margin: f32,
}

/// Tag-to-object map built from a scene.
#[derive(Debug, Clone)]
pub struct ObjectMap {
    family: Family,
    /// tag id -> (object index, object_from_tag, size)
    tags: HashMap<u32, (usize, Isometry3<f64>, f64)>,
    names: Vec<String>,
    base_from_camera: Isometry3<f64>,
    min_margin: f32,
}

impl ObjectMap {
    pub fn new(scene: &SceneConfig) -> Self {
        let mut tags = HashMap::new();
        for (i, obj) in scene.objects.iter().enumerate() {
            for t in &obj.tags {
                tags.insert(
                    t.id,
                    (i, t.pose.isometry(), t.size.unwrap_or(scene.tag_size)),
                );
            }
        }
        Self {
            family: scene.object_family(),
            tags,
            names: scene.objects.iter().map(|o| o.name.clone()).collect(),
            base_from_camera: scene.camera.mount.isometry(),
            min_margin: scene.min_margin,
        }
    }

    /// Replace the camera mount (e.g. with the one from the robot config).
    pub fn set_base_from_camera(&mut self, base_from_camera: Isometry3<f64>) {
        self.base_from_camera = base_from_camera;
    }

    pub fn min_margin(&self) -> f32 {
        self.min_margin
    }

    /// Object poses from tag observations: per object, the tags with margin >= `min_margin`
    /// (all of its tags if none passes, then flagged), started from the lowest-error single-tag
    /// pose and refined on the pixel error of all their corners. Objects with no pose-bearing
    /// observation are left out. Sorted by scene order.
    pub fn estimate(
        &self,
        observations: &[TagObservation],
        camera: &Intrinsics,
    ) -> Vec<ObjectEstimate> {
        let mut per_object: Vec<Vec<(&TagObservation, &Isometry3<f64>, f64)>> =
            vec![Vec::new(); self.names.len()];
        for obs in observations {
            if obs.detection.family != self.family || obs.pose.is_none() {
                continue;
            }
            if let Some((i, object_from_tag, size)) = self.tags.get(&obs.detection.id) {
                if let Some(list) = per_object.get_mut(*i) {
                    list.push((obs, object_from_tag, *size));
                }
            }
        }
        let mut out = Vec::new();
        for (i, list) in per_object.into_iter().enumerate() {
            let good: Vec<_> = list
                .iter()
                .filter(|(o, _, _)| !o.low_margin)
                .cloned()
                .collect();
            let low_margin = good.is_empty();
            let used = if low_margin { list } else { good };
            // Best single-tag start.
            let start = used
                .iter()
                .filter_map(|(o, oft, _)| o.pose.as_ref().map(|p| (p, oft)))
                .min_by(|a, b| a.0.error.total_cmp(&b.0.error))
                .map(|(p, oft)| p.isometry() * oft.inverse());
            let Some(start) = start else { continue };
            let mut pts = Vec::with_capacity(used.len() * 4);
            for (o, oft, size) in &used {
                for (c, px) in tag_corners_in_tag_frame(*size)
                    .iter()
                    .zip(o.detection.corners.iter())
                {
                    pts.push(Correspondence {
                        object: *oft * c,
                        pixel: *px,
                    });
                }
            }
            let refined = refine_pose(start, &pts, camera, 30);
            let min_margin = used
                .iter()
                .map(|(o, _, _)| o.detection.margin)
                .fold(f32::INFINITY, f32::min);
            let mut tag_ids: Vec<u32> = used.iter().map(|(o, _, _)| o.detection.id).collect();
            tag_ids.sort_unstable();
            out.push(ObjectEstimate {
                name: self.names.get(i).cloned().unwrap_or_default(),
                camera_from_object: refined.camera_from_object,
                base_from_object: self.base_from_camera * refined.camera_from_object,
                tag_ids,
                rms_px: refined.rms_px,
                low_margin,
                min_margin,
            });
        }
        out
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

    #[test]
    fn defaults_apply() {
        let s = SceneConfig::from_toml_str(MINIMAL, Path::new("m.toml")).unwrap();
        assert_eq!(s.min_margin, 30.0);
        assert_eq!(s.detector, DetectorConfig::default());
        assert_eq!(s.camera.mount, PoseConfig::default());
        assert_eq!(s.objects[0].albedo, 180.0);
        assert_eq!(s.tag_size_for(1), 0.05);
        assert_eq!(s.tag_size_for(99), 0.05);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors() {
        let typo = MINIMAL.replace("tag_size", "tagsize");
        assert!(matches!(
            SceneConfig::from_toml_str(&typo, Path::new("t.toml")),
            Err(SceneError::Parse { .. })
        ));
        let extra = MINIMAL.replace("name = \"a\"", "name = \"a\"\ncolour = 3");
        assert!(matches!(
            SceneConfig::from_toml_str(&extra, Path::new("t.toml")),
            Err(SceneError::Parse { .. })
        ));
        let dup = format!("{MINIMAL}\n[[objects]]\nname = \"b\"\ntags = [{{ id = 1 }}]\n");
        assert!(matches!(
            SceneConfig::from_toml_str(&dup, Path::new("t.toml")),
            Err(SceneError::DuplicateTag { id: 1, .. })
        ));
        let neg = MINIMAL.replace("0.05", "-0.05");
        assert!(matches!(
            SceneConfig::from_toml_str(&neg, Path::new("t.toml")),
            Err(SceneError::Value { .. })
        ));
        let off_face = MINIMAL.replace("name = \"a\"", "name = \"a\"\nsize = [0.1, 0.1, 0.1]");
        assert!(matches!(
            SceneConfig::from_toml_str(&off_face, Path::new("t.toml")),
            Err(SceneError::Tag { id: 1, .. })
        ));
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

#[cfg(test)]
mod shipped {
    use super::*;

    #[test]
    fn every_shipped_scene_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let scene = SceneConfig::load(&path).unwrap();
                assert!(!scene.objects.is_empty(), "{}", path.display());
                assert_eq!(scene.render_objects().len(), scene.objects.len());
                n += 1;
            }
        }
        assert!(n >= 1);
    }
}
