//! Perception: AprilTag detection (the reference C library, through a safe wrapper), tag poses,
//! and object poses through the tag-to-object map of a scene file.
//!
//! Scene files, the camera model, grey images and the renderer that makes ground-truth images
//! are apprentice-scene's; the conventions (camera frame, pixel squares, tag frame and corner
//! order) are stated there and shared by the detector.
#![deny(unsafe_code)]

pub mod detector;
pub mod error;
pub mod fusion;
pub mod image;
pub mod mount;
pub mod objects;
pub mod service;

pub use detector::{estimate_tag_pose, Detection, Detector, TagPose};
pub use error::{DetectError, ImageError, PoseError};
pub use objects::{ObjectEstimate, ObjectMap, TagObservation};
// The scene crate's types this crate's API takes.
pub use apprentice_scene::{DetectorConfig, Family, GrayImage, Intrinsics, Scene};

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
    scene: Scene,
    map: ObjectMap,
}

impl Perception {
    pub fn new(scene: Scene) -> Result<Self, DetectError> {
        let detector = Detector::new(scene.detector.clone())?;
        Ok(Self {
            detector,
            camera: scene.camera.intrinsics(),
            map: ObjectMap::new(&scene),
            scene,
        })
    }

    pub fn scene(&self) -> &Scene {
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
