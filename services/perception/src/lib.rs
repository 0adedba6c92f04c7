//! Perception: AprilTag detection (the reference C library, through a safe wrapper), tag poses,
//! object poses through a tag-to-object map, and a rendering pinhole camera for simulation and
//! ground-truth tests.
//!
//! Conventions (shared by the detector and the renderer):
//! - camera frame x right, y down, z forward, metres;
//! - pixel `(u, v)` covers `[u, u+1) x [v, v+1)` (centre at `+0.5`), as in the C library;
//! - tag frame: origin at the tag centre, x right, y down, z into the tag; the tag size is the
//!   edge of the black square; corners are reported in the order (-s,+s), (+s,+s), (+s,-s),
//!   (-s,-s) of that frame.
#![deny(unsafe_code)]

pub mod camera;
pub mod detector;
pub mod error;
pub mod fusion;
pub mod image;
pub mod mount;
pub mod render;
pub mod scene;
pub mod service;
#[rustfmt::skip]
pub mod tag36h11;
pub mod tag_image;

pub use camera::Intrinsics;
pub use detector::{estimate_tag_pose, Detection, Detector, DetectorConfig, Family, TagPose};
pub use error::{DetectError, ImageError, PoseError, RenderError, SceneError};
pub use image::GrayImage;
pub use render::{RenderObject, RenderSettings, Renderer, TagPlacement};
pub use scene::{ObjectEstimate, ObjectMap, SceneConfig, TagObservation};

/// Result of processing one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub tags: Vec<TagObservation>,
    pub objects: Vec<ObjectEstimate>,
}

/// The whole pipeline for one camera: detector + tag sizes + tag-to-object map.
#[derive(Debug)]
pub struct Perception {
    detector: Detector,
    camera: Intrinsics,
    scene: SceneConfig,
    map: ObjectMap,
}

impl Perception {
    pub fn new(scene: SceneConfig) -> Result<Self, DetectError> {
        let detector = Detector::new(scene.detector.clone())?;
        Ok(Self {
            detector,
            camera: scene.camera.intrinsics(),
            map: ObjectMap::new(&scene),
            scene,
        })
    }

    pub fn scene(&self) -> &SceneConfig {
        &self.scene
    }

    /// Mutable access to the tag-to-object map (e.g. to set the camera mount).
    pub fn map_mut(&mut self) -> &mut ObjectMap {
        &mut self.map
    }

    /// Detect tags, estimate each tag's pose (size from the scene) and the objects' poses.
    pub fn process(&mut self, image: &GrayImage) -> Result<Frame, DetectError> {
        let detections = self.detector.detect(image)?;
        let min_margin = self.map.min_margin();
        let tags: Vec<TagObservation> = detections
            .into_iter()
            .map(|detection| {
                let tag_size = self.scene.tag_size_for(detection.id);
                let pose = estimate_tag_pose(&detection, &self.camera, tag_size).ok();
                TagObservation {
                    low_margin: detection.margin < min_margin,
                    detection,
                    tag_size,
                    pose,
                }
            })
            .collect();
        let objects = self.map.estimate(&tags, &self.camera);
        Ok(Frame { tags, objects })
    }
}

/// The `--json` form of detections used by `apprentice perceive`:
/// `{"detections": [{"id", "family", "hamming", "corners": [[u, v] x4], "margin",
/// "pose": {"t": [x, y, z], "R": [[..], [..], [..]]} | null, "error": f64 | null}]}`,
/// corners in the detector's order, pose camera-from-tag in metres.
pub fn detections_json(detections: &[(Detection, Option<TagPose>)]) -> serde_json::Value {
    use serde_json::json;
    let list: Vec<serde_json::Value> = detections
        .iter()
        .map(|(d, pose)| {
            let corners: Vec<[f64; 2]> = d.corners.iter().map(|p| [p.x, p.y]).collect();
            let (pose_json, error) = match pose {
                Some(p) => {
                    let r: Vec<[f64; 3]> = (0..3)
                        .map(|i| [p.rotation[(i, 0)], p.rotation[(i, 1)], p.rotation[(i, 2)]])
                        .collect();
                    let t = [p.translation.x, p.translation.y, p.translation.z];
                    (json!({ "t": t, "R": r }), json!(p.error))
                }
                None => (serde_json::Value::Null, serde_json::Value::Null),
            };
            json!({
                "id": d.id,
                "family": d.family.name(),
                "hamming": d.hamming,
                "corners": corners,
                "margin": d.margin,
                "pose": pose_json,
                "error": error,
            })
        })
        .collect();
    json!({ "detections": list })
}
