//! The tag-to-object map of a scene and the multi-tag object pose estimate.

use crate::detector::{Detection, TagPose};
use crate::fusion::{refine_pose, Correspondence};
use apprentice_scene::tag_image::tag_corners_in_tag_frame;
use apprentice_scene::{Family, Intrinsics, Scene};
use nalgebra::Isometry3;
use std::collections::HashMap;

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
    pub fn new(scene: &Scene) -> Self {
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
mod shipped {
    use super::*;
    use std::path::Path;

    #[test]
    fn every_shipped_scene_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let scene = Scene::load(&path).unwrap();
                assert!(!scene.objects.is_empty(), "{}", path.display());
                assert_eq!(scene.render_objects().len(), scene.objects.len());
                // Every tag maps to its object.
                let map = ObjectMap::new(&scene);
                let tags: usize = scene.objects.iter().map(|o| o.tags.len()).sum();
                assert_eq!(map.tags.len(), tags, "{}", path.display());
                n += 1;
            }
        }
        assert!(n >= 1);
    }
}
