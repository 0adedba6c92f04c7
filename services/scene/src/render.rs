//! A rendering pinhole camera: boxes with tag36h11 tags on their faces, ray-cast per sub-sample.
//!
//! Conventions match the detector's exactly (see [`crate::camera`]): pixel `(u, v)` integrates the
//! continuous image over `[u, u+1) x [v, v+1)` with an `s x s` grid of sub-samples at
//! `u + (i + 0.5) / s`; a tag's frame has x right, y down and z into the tag, cell columns along x
//! and rows along y, and its size is the edge of the black square. After sampling, an optional
//! Gaussian blur (sigma in pixels) and additive Gaussian noise (sigma in grey levels, from the
//! caller's seeded RNG) are applied, then values are rounded and clamped to 0..=255.

use crate::camera::Intrinsics;
use crate::error::RenderError;
use crate::image::GrayImage;
use crate::tag_image::{
    tag36h11_cells, tag_corners_in_tag_frame, tag_outer_size, TagCells, TAG36H11_COUNT,
};
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rand::RngCore;

/// Image size, camera and photometry of a render.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    pub width: usize,
    pub height: usize,
    pub camera: Intrinsics,
    /// Sub-samples per pixel side (s x s per pixel). Default 4.
    pub supersample: u32,
    /// Gaussian blur sigma in pixels (0 = none). Default 0.
    pub blur_sigma: f64,
    /// Additive Gaussian noise sigma in grey levels (0 = none). Default 0.
    pub noise_sigma: f64,
    /// Grey level of empty space. Default 90.
    pub background: f32,
    /// Grey level of a tag's white cells. Default 235.
    pub white: f32,
    /// Grey level of a tag's black cells. Default 25.
    pub black: f32,
    /// Shading strength: a face seen at angle theta from its normal is scaled by
    /// `1 - shading * (1 - cos theta)`. Default 0.3.
    pub shading: f32,
}

impl RenderSettings {
    pub fn new(width: usize, height: usize, camera: Intrinsics) -> Self {
        Self {
            width,
            height,
            camera,
            supersample: 4,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            background: 90.0,
            white: 235.0,
            black: 25.0,
            shading: 0.3,
        }
    }

    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |name, value: f64, reason| {
            Err(RenderError::Setting {
                name,
                value,
                reason,
            })
        };
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return bad(
                "width/height",
                self.width as f64,
                "each side must be in 1..=16384",
            );
        }
        if !(1..=16).contains(&self.supersample) {
            return bad("supersample", self.supersample.into(), "must be in 1..=16");
        }
        if !(0.0..=50.0).contains(&self.blur_sigma) {
            return bad("blur_sigma", self.blur_sigma, "must be in 0..=50 px");
        }
        if !(0.0..=255.0).contains(&self.noise_sigma) {
            return bad("noise_sigma", self.noise_sigma, "must be in 0..=255");
        }
        if !(0.0..=1.0).contains(&self.shading) {
            return bad("shading", self.shading.into(), "must be in 0..=1");
        }
        if self.camera.validate().is_err() {
            return bad(
                "camera",
                self.camera.fx,
                "focal lengths must be positive and finite",
            );
        }
        Ok(())
    }
}

/// A tag on an object: id, size (black-square edge, metres) and its pose in the object frame.
/// The tag must lie on a face of the object's box with its z axis pointing into the box.
#[derive(Debug, Clone, PartialEq)]
pub struct TagPlacement {
    pub id: u32,
    pub size: f64,
    pub object_from_tag: Isometry3<f64>,
}

/// A box centred on its object frame, `2 * half_extents` in size, with a uniform albedo (grey
/// level) and tags on its faces. A transparent box (a glass pane) shows only its tags: rays that
/// miss them pass through to what lies behind.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderObject {
    pub camera_from_object: Isometry3<f64>,
    pub half_extents: Vector3<f64>,
    pub albedo: f32,
    pub tags: Vec<TagPlacement>,
    pub transparent: bool,
}

impl RenderObject {
    /// Check that every tag id exists and every tag lies flat on a face, inside it, facing out.
    pub fn validate(&self) -> Result<(), RenderError> {
        prepare_tags(self).map(|_| ())
    }

    /// A thin plate just large enough for the tag plus a margin, with the tag on its front face
    /// and the tag frame at `camera_from_tag`: the single-tag test target.
    pub fn tag_plate(id: u32, size: f64, camera_from_tag: Isometry3<f64>) -> Self {
        let half = tag_outer_size(size) / 2.0 * 1.3;
        let thickness = size * 0.02;
        let object_from_tag = Isometry3::translation(0.0, 0.0, -thickness);
        Self {
            camera_from_object: camera_from_tag * object_from_tag.inverse(),
            half_extents: Vector3::new(half, half, thickness),
            albedo: 200.0,
            tags: vec![TagPlacement {
                id,
                size,
                object_from_tag,
            }],
            transparent: false,
        }
    }
}

/// Image positions of a tag's corners, in the detector's order; `None` if any is behind the camera.
pub fn project_tag_corners(
    camera: &Intrinsics,
    camera_from_tag: &Isometry3<f64>,
    size: f64,
) -> Option<[Point2<f64>; 4]> {
    let c = tag_corners_in_tag_frame(size);
    Some([
        camera.project(&(camera_from_tag * c[0]))?,
        camera.project(&(camera_from_tag * c[1]))?,
        camera.project(&(camera_from_tag * c[2]))?,
        camera.project(&(camera_from_tag * c[3]))?,
    ])
}

struct PreparedTag {
    tag_from_object: Isometry3<f64>,
    axis: usize,
    positive: bool,
    half_outer: f64,
    inv_cell: f64,
    cells: TagCells,
}

struct PreparedObject {
    object_from_camera: Isometry3<f64>,
    half: Vector3<f64>,
    albedo: f32,
    tags: Vec<PreparedTag>,
    /// Pixel bounding box (inclusive) in which this object can appear.
    bbox: (i64, i64, i64, i64),
    transparent: bool,
}

/// Distance tolerance for a tag lying on a face (metres).
const ON_FACE_TOL: f64 = 1e-6;

fn prepare_tags(obj: &RenderObject) -> Result<Vec<PreparedTag>, RenderError> {
    let half = obj.half_extents;
    for k in 0..3 {
        if !(half[k] > 0.0 && half[k].is_finite()) {
            return Err(RenderError::Setting {
                name: "half_extents",
                value: half[k],
                reason: "must be positive and finite",
            });
        }
    }
    let mut tags = Vec::new();
    for t in &obj.tags {
        let cells = tag36h11_cells(t.id).ok_or(RenderError::TagId {
            id: t.id,
            count: TAG36H11_COUNT,
        })?;
        if !(t.size > 0.0 && t.size.is_finite()) {
            return Err(RenderError::Setting {
                name: "tag size",
                value: t.size,
                reason: "must be positive",
            });
        }
        let z = t.object_from_tag.rotation * Vector3::z();
        let p = t.object_from_tag.translation.vector;
        let axis = z.iamax();
        // The tag's z points into the box, so the face normal (outwards) is -z.
        let positive = z[axis] < 0.0;
        let face = if positive { half[axis] } else { -half[axis] };
        let distance = (p[axis] - face).abs().max(1.0 - z[axis].abs());
        if distance > ON_FACE_TOL {
            return Err(RenderError::TagOffFace {
                id: t.id,
                distance_m: distance,
            });
        }
        let half_outer = tag_outer_size(t.size) / 2.0;
        // The outer square must fit inside the face (its corners in the object frame).
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let c = t.object_from_tag * Point3::new(sx * half_outer, sy * half_outer, 0.0);
            for k in 0..3 {
                if k != axis && c[k].abs() > half[k] + ON_FACE_TOL {
                    return Err(RenderError::TagOverhang { id: t.id });
                }
            }
        }
        tags.push(PreparedTag {
            tag_from_object: t.object_from_tag.inverse(),
            axis,
            positive,
            half_outer,
            inv_cell: 1.0 / (t.size / 8.0),
            cells,
        });
    }
    Ok(tags)
}

fn prepare(obj: &RenderObject, settings: &RenderSettings) -> Result<PreparedObject, RenderError> {
    let half = obj.half_extents;
    let tags = prepare_tags(obj)?;
    // Bounding box of the projected box corners; whole image if any corner is behind the camera.
    let (w, h) = (settings.width as i64, settings.height as i64);
    let mut bbox = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    let mut behind = false;
    for i in 0..8 {
        let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
        let c = Point3::new(sign(1) * half.x, sign(2) * half.y, sign(4) * half.z);
        let pc = obj.camera_from_object * c;
        match settings.camera.project(&pc) {
            Some(q) if pc.z > 1e-6 => {
                bbox.0 = bbox.0.min(q.x.floor() as i64 - 1);
                bbox.1 = bbox.1.min(q.y.floor() as i64 - 1);
                bbox.2 = bbox.2.max(q.x.floor() as i64 + 1);
                bbox.3 = bbox.3.max(q.y.floor() as i64 + 1);
            }
            _ => behind = true,
        }
    }
    if behind {
        bbox = (0, 0, w - 1, h - 1);
    }
    bbox = (
        bbox.0.max(0),
        bbox.1.max(0),
        bbox.2.min(w - 1),
        bbox.3.min(h - 1),
    );
    Ok(PreparedObject {
        object_from_camera: obj.camera_from_object.inverse(),
        half,
        albedo: obj.albedo,
        tags,
        bbox,
        transparent: obj.transparent,
    })
}

/// Renders grey images of boxes and tags.
#[derive(Debug, Clone)]
pub struct Renderer {
    settings: RenderSettings,
}

impl Renderer {
    pub fn new(settings: RenderSettings) -> Result<Self, RenderError> {
        settings.validate()?;
        Ok(Self { settings })
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Render `objects`; `rng` drives the noise (pass a seeded RNG for reproducible images).
    pub fn render(
        &self,
        objects: &[RenderObject],
        rng: &mut dyn RngCore,
    ) -> Result<GrayImage, RenderError> {
        let s = &self.settings;
        let prepared = objects
            .iter()
            .map(|o| prepare(o, s))
            .collect::<Result<Vec<_>, _>>()?;
        let (w, h) = (s.width, s.height);
        let mut img = vec![s.background; w * h];
        let n = s.supersample as usize;
        let inv_n = 1.0 / n as f64;
        let inv_samples = 1.0 / (n * n) as f32;
        let mut candidates: Vec<&PreparedObject> = Vec::with_capacity(prepared.len());
        for v in 0..h {
            for u in 0..w {
                candidates.clear();
                let (ui, vi) = (u as i64, v as i64);
                candidates.extend(prepared.iter().filter(|o| {
                    ui >= o.bbox.0 && ui <= o.bbox.2 && vi >= o.bbox.1 && vi <= o.bbox.3
                }));
                if candidates.is_empty() {
                    continue;
                }
                let mut acc = 0.0f32;
                for j in 0..n {
                    let y = v as f64 + (j as f64 + 0.5) * inv_n;
                    for i in 0..n {
                        let x = u as f64 + (i as f64 + 0.5) * inv_n;
                        acc += self.sample(&candidates, x, y);
                    }
                }
                img[v * w + u] = acc * inv_samples;
            }
        }
        if s.blur_sigma > 0.0 {
            gaussian_blur(&mut img, w, h, s.blur_sigma);
        }
        if s.noise_sigma > 0.0 {
            for p in img.iter_mut() {
                *p += (gaussian(rng) * s.noise_sigma) as f32;
            }
        }
        let bytes = img
            .iter()
            .map(|&p| p.round().clamp(0.0, 255.0) as u8)
            .collect();
        Ok(GrayImage::from_vec(w, h, bytes).unwrap_or_else(|_| GrayImage::filled(w, h, 0)))
    }

    /// Grey level seen along the ray through continuous pixel coordinates `(x, y)`.
    fn sample(&self, objects: &[&PreparedObject], x: f64, y: f64) -> f32 {
        let s = &self.settings;
        let d_cam = s.camera.ray(x, y);
        let mut best: Option<(f64, &PreparedObject, usize, bool)> = None;
        for obj in objects {
            let o = obj.object_from_camera.translation.vector;
            let d = obj.object_from_camera.rotation * d_cam;
            let mut t_near = f64::NEG_INFINITY;
            let mut t_far = f64::INFINITY;
            let mut axis = 0;
            let mut positive = false;
            let mut hit = true;
            for k in 0..3 {
                if d[k].abs() < 1e-15 {
                    if o[k].abs() > obj.half[k] {
                        hit = false;
                        break;
                    }
                    continue;
                }
                let t1 = (-obj.half[k] - o[k]) / d[k];
                let t2 = (obj.half[k] - o[k]) / d[k];
                let (lo, hi, lo_positive) = if t1 < t2 {
                    (t1, t2, false)
                } else {
                    (t2, t1, true)
                };
                if lo > t_near {
                    t_near = lo;
                    axis = k;
                    positive = lo_positive;
                }
                t_far = t_far.min(hi);
            }
            if !hit || t_near > t_far || t_near <= 0.0 {
                continue;
            }
            // Glass: only its tags stop the ray.
            if obj.transparent
                && tag_at(obj, &Point3::from(o + d * t_near), axis, positive).is_none()
            {
                continue;
            }
            if best.as_ref().is_none_or(|b| t_near < b.0) {
                best = Some((t_near, obj, axis, positive));
            }
        }
        let Some((t, obj, axis, positive)) = best else {
            return s.background;
        };
        let o = obj.object_from_camera.translation.vector;
        let d = obj.object_from_camera.rotation * d_cam;
        let p = Point3::from(o + d * t);
        let value = match tag_at(obj, &p, axis, positive) {
            Some(true) => s.white,
            Some(false) => s.black,
            None => obj.albedo,
        };
        let cos = (d[axis].abs() / d.norm()) as f32;
        value * (1.0 - s.shading * (1.0 - cos))
    }
}

/// The tag cell at object point `p` on the face (`axis`, `positive`): white (true) or black,
/// None off every tag.
fn tag_at(obj: &PreparedObject, p: &Point3<f64>, axis: usize, positive: bool) -> Option<bool> {
    obj.tags
        .iter()
        .filter(|g| g.axis == axis && g.positive == positive)
        .find_map(|tag| {
            let q = tag.tag_from_object * p;
            (q.x.abs() < tag.half_outer && q.y.abs() < tag.half_outer).then(|| {
                let col = ((q.x * tag.inv_cell) + 5.0).floor().clamp(0.0, 9.0) as usize;
                let row = ((q.y * tag.inv_cell) + 5.0).floor().clamp(0.0, 9.0) as usize;
                tag.cells[row][col]
            })
        })
}

/// Standard normal sample (Box-Muller).
fn gaussian(rng: &mut dyn RngCore) -> f64 {
    let u1 = (f64::from(rng.next_u32()) + 0.5) / 4_294_967_296.0;
    let u2 = f64::from(rng.next_u32()) / 4_294_967_296.0;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Separable Gaussian blur, edges clamped.
fn gaussian_blur(img: &mut [f32], w: usize, h: usize, sigma: f64) {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / sum).collect();
    let mut tmp = vec![0.0f32; img.len()];
    let clamp = |i: i64, n: usize| i.clamp(0, n as i64 - 1) as usize;
    for v in 0..h {
        for u in 0..w {
            let mut acc = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                acc += kv * img[v * w + clamp(u as i64 + k as i64 - radius, w)];
            }
            tmp[v * w + u] = acc;
        }
    }
    for v in 0..h {
        for u in 0..w {
            let mut acc = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                acc += kv * tmp[clamp(v as i64 + k as i64 - radius, h) * w + u];
            }
            img[v * w + u] = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn camera() -> Intrinsics {
        Intrinsics::new(100.0, 100.0, 32.0, 24.0).unwrap()
    }

    #[test]
    fn empty_scene_is_background_and_noise_is_seeded() {
        let mut s = RenderSettings::new(64, 48, camera());
        let r = Renderer::new(s.clone()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let img = r.render(&[], &mut rng).unwrap();
        assert!(img.as_bytes().iter().all(|&p| p == 90));
        s.noise_sigma = 5.0;
        let r = Renderer::new(s).unwrap();
        let a = r
            .render(&[], &mut rand_chacha::ChaCha8Rng::seed_from_u64(7))
            .unwrap();
        let b = r
            .render(&[], &mut rand_chacha::ChaCha8Rng::seed_from_u64(7))
            .unwrap();
        assert_eq!(a, b);
        let mean: f64 = a.as_bytes().iter().map(|&p| f64::from(p)).sum::<f64>() / 3072.0;
        assert!((mean - 90.0).abs() < 0.5, "mean {mean}");
    }

    #[test]
    fn a_transparent_pane_shows_its_tags_and_what_is_behind() {
        let s = RenderSettings {
            shading: 0.0,
            background: 0.0,
            supersample: 1,
            ..RenderSettings::new(64, 48, camera())
        };
        let r = Renderer::new(s).unwrap();
        // A grey wall at z = 1.2 behind a pane at z = 1 (both fill the view); a 6 cm tag on the
        // pane's face, centred 12 cm to the right (u = 32 + 12 px).
        let wall = RenderObject {
            camera_from_object: Isometry3::translation(0.0, 0.0, 1.25),
            half_extents: Vector3::new(2.0, 2.0, 0.05),
            albedo: 90.0,
            tags: vec![],
            transparent: false,
        };
        let pane = |transparent| RenderObject {
            camera_from_object: Isometry3::translation(0.0, 0.0, 1.01),
            half_extents: Vector3::new(2.0, 2.0, 0.01),
            albedo: 200.0,
            tags: vec![TagPlacement {
                id: 3,
                size: 0.06,
                object_from_tag: Isometry3::translation(0.12, 0.0, -0.01),
            }],
            transparent,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let glass = r.render(&[wall.clone(), pane(true)], &mut rng).unwrap();
        let opaque = r.render(&[wall, pane(false)], &mut rng).unwrap();
        // Off the tag: the wall through glass, the pane's own grey when opaque.
        assert_eq!(glass.get(10, 24), Some(90));
        assert_eq!(opaque.get(10, 24), Some(200));
        // On the tag's black border (cells of 0.75 cm, the second from its left edge at
        // u = 44 - 3.75: pixel 41), the same either way.
        let black = Some(RenderSettings::new(1, 1, camera()).black as u8);
        assert_eq!((glass.get(41, 24), opaque.get(41, 24)), (black, black));
    }

    #[test]
    fn half_covered_pixel_is_half_grey() {
        // A face whose edge falls on the pixel boundary x = 32 vs. the middle of pixel 32.
        let k = camera();
        let s = RenderSettings {
            shading: 0.0,
            background: 0.0,
            supersample: 8,
            ..RenderSettings::new(64, 48, k)
        };
        let r = Renderer::new(s).unwrap();
        // Box spanning camera x in [0, 1] at z = 1..1.1: its left edge projects to u = cx = 32.0.
        let obj = |x0: f64| RenderObject {
            camera_from_object: Isometry3::translation(x0 + 0.5, 0.0, 1.05),
            half_extents: Vector3::new(0.5, 1.0, 0.05),
            albedo: 200.0,
            tags: vec![],
            transparent: false,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let img = r.render(&[obj(0.0)], &mut rng).unwrap();
        assert_eq!(img.get(31, 24), Some(0));
        assert_eq!(img.get(32, 24), Some(200));
        // Edge at u = 32.5: pixel 32 half covered.
        let img = r.render(&[obj(0.005)], &mut rng).unwrap();
        assert_eq!(img.get(32, 24), Some(100));
    }

    #[test]
    fn rejects_tags_off_faces() {
        let r = Renderer::new(RenderSettings::new(64, 48, camera())).unwrap();
        let mut obj = RenderObject::tag_plate(3, 0.05, Isometry3::translation(0.0, 0.0, 1.0));
        obj.tags[0].object_from_tag = Isometry3::translation(0.0, 0.0, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        assert!(matches!(
            r.render(&[obj.clone()], &mut rng),
            Err(RenderError::TagOffFace { id: 3, .. })
        ));
        obj.tags[0].object_from_tag = Isometry3::translation(0.0, 0.0, -0.001);
        obj.tags[0].id = 587;
        assert!(matches!(
            r.render(&[obj], &mut rng),
            Err(RenderError::TagId { id: 587, .. })
        ));
    }
}
