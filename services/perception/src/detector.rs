//! Safe wrapper around the AprilTag 3 C library (apriltag-sys 0.4.0, C 3.4.5, built statically).
//!
//! Every call into C happens in this module. Ownership rules kept here:
//! - the detector owns its `apriltag_detector_t` and the family structs it registered, and frees
//!   them in `Drop` (detector first, then families);
//! - every image handed to C is a copy in a C-allocated buffer that the detector owns (reused while
//!   the size stays the same, refilled on every call): C 3.4.5 blurs the input buffer in place
//!   when `quad_sigma > 0` and `quad_decimate == 1`, so a caller's buffer is never lent to it;
//! - detections and pose matrices are copied into Rust values and the C allocations freed before
//!   returning.
#![allow(unsafe_code)]

use crate::error::{DetectError, PoseError};
use apprentice_scene::tag_image::tag_corners_in_tag_frame;
use apprentice_scene::{DetectorConfig, Family, GrayImage, Intrinsics};
use apriltag_sys as sys;
use nalgebra::{Matrix3, Point2, Point3, Vector3};
use std::os::raw::c_int;

/// The C library's constructor and destructor of each family.
fn family_create(family: Family) -> *mut sys::apriltag_family_t {
    // SAFETY: the *_create functions take no arguments and return a malloc'ed family (or
    // null on allocation failure, checked by the caller).
    unsafe {
        match family {
            Family::Tag36h11 => sys::tag36h11_create(),
            Family::Tag25h9 => sys::tag25h9_create(),
            Family::Tag16h5 => sys::tag16h5_create(),
            Family::TagCircle21h7 => sys::tagCircle21h7_create(),
            Family::TagCircle49h12 => sys::tagCircle49h12_create(),
            Family::TagCustom48h12 => sys::tagCustom48h12_create(),
            Family::TagStandard41h12 => sys::tagStandard41h12_create(),
            Family::TagStandard52h13 => sys::tagStandard52h13_create(),
        }
    }
}

/// # Safety
/// `fam` must come from `family_create(family)` and not be used afterwards.
unsafe fn family_destroy(family: Family, fam: *mut sys::apriltag_family_t) {
    // SAFETY: guaranteed by the caller.
    unsafe {
        match family {
            Family::Tag36h11 => sys::tag36h11_destroy(fam),
            Family::Tag25h9 => sys::tag25h9_destroy(fam),
            Family::Tag16h5 => sys::tag16h5_destroy(fam),
            Family::TagCircle21h7 => sys::tagCircle21h7_destroy(fam),
            Family::TagCircle49h12 => sys::tagCircle49h12_destroy(fam),
            Family::TagCustom48h12 => sys::tagCustom48h12_destroy(fam),
            Family::TagStandard41h12 => sys::tagStandard41h12_destroy(fam),
            Family::TagStandard52h13 => sys::tagStandard52h13_destroy(fam),
        }
    }
}

/// One decoded tag, copied out of the C detection.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub family: Family,
    pub id: u32,
    /// Bit errors corrected.
    pub hamming: u32,
    /// Decision margin: mean distance of the bit intensities from the threshold. Low values
    /// (below ~20 for tag36h11) mean an unreliable decode.
    pub margin: f32,
    /// Centre in pixels.
    pub center: Point2<f64>,
    /// Corners in pixels, in the C library's order: the tag-frame points (-s, +s), (+s, +s),
    /// (+s, -s), (-s, -s) (s = half the tag size; tag frame x right, y down, z into the tag), that
    /// is bottom-left, bottom-right, top-right, top-left of an upright tag seen from the front.
    pub corners: [Point2<f64>; 4],
    /// Homography from tag coordinates ([-1, 1]^2, same axes) to pixels, row-major.
    pub homography: Matrix3<f64>,
}

/// Tag pose from one detection: `camera_from_tag` as rotation + translation.
#[derive(Debug, Clone, PartialEq)]
pub struct TagPose {
    /// Rotation camera-from-tag (columns: tag axes in the camera frame), as the C library returns it.
    pub rotation: Matrix3<f64>,
    /// Tag centre in the camera frame, metres.
    pub translation: Vector3<f64>,
    /// Object-space error of the orthogonal iteration (the C library's `err`), m^2 units of the
    /// normalised image-plane residual; small is good.
    pub error: f64,
    /// RMS distance in pixels between the detected corners and the corners reprojected from this
    /// pose.
    pub reprojection_px: f64,
    /// The other local minimum of the planar pose ambiguity and its error, if the C library found
    /// one (the pose above is always the lower-error one).
    pub alternative: Option<(Matrix3<f64>, Vector3<f64>, f64)>,
}

impl TagPose {
    /// As a rigid transform (rotation re-orthonormalised).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let rot = nalgebra::Rotation3::from_matrix(&self.rotation);
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(self.translation),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
        )
    }
}

/// The AprilTag detector. Not `Sync`: use one per thread (it is `Send`).
pub struct Detector {
    td: *mut sys::apriltag_detector_t,
    families: Vec<(Family, *mut sys::apriltag_family_t)>,
    config: DetectorConfig,
    /// C-owned input buffer, reused while the image size stays the same; refilled from the
    /// caller's image on every call (C may blur it in place).
    scratch: *mut sys::image_u8_t,
}

impl std::fmt::Debug for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Detector")
            .field("config", &self.config)
            .finish()
    }
}

// SAFETY: the detector's C state is only touched through `&mut self` (or in Drop), so moving it to
// another thread is fine; the C library keeps no thread-local state.
unsafe impl Send for Detector {}

impl Detector {
    pub fn new(config: DetectorConfig) -> Result<Self, DetectError> {
        config.validate()?;
        // SAFETY: plain constructor; null checked below.
        let td = unsafe { sys::apriltag_detector_create() };
        if td.is_null() {
            return Err(DetectError::Null {
                call: "apriltag_detector_create",
            });
        }
        let mut det = Detector {
            td,
            families: Vec::new(),
            config: config.clone(),
            scratch: std::ptr::null_mut(),
        };
        // SAFETY: td is a valid detector we own; these are plain fields.
        unsafe {
            (*td).quad_decimate = config.decimate;
            (*td).quad_sigma = config.sigma;
            (*td).refine_edges = config.refine_edges;
            (*td).decode_sharpening = config.decode_sharpening;
            (*td).nthreads = config.threads as c_int;
        }
        let mut seen = Vec::new();
        for family in config.families {
            if seen.contains(&family) {
                continue;
            }
            seen.push(family);
            let fam = family_create(family);
            if fam.is_null() {
                return Err(DetectError::Null {
                    call: "tag family create",
                });
            }
            // Record before adding so Drop frees it whatever happens next.
            det.families.push((family, fam));
            // SAFETY: td and fam are valid; the family outlives its registration (freed in Drop
            // after the detector).
            unsafe { sys::apriltag_detector_add_family_bits(td, fam, config.max_hamming as c_int) };
        }
        Ok(det)
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Detect tags. The image is copied into a C-owned buffer first (the C code may modify it), so
    /// `image` is never changed and repeated calls on the same image give the same result.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<Detection>, DetectError> {
        let (w, h) = (image.width(), image.height());
        if !(8..=32767).contains(&w) || !(8..=32767).contains(&h) {
            return Err(DetectError::ImageSize {
                width: w,
                height: h,
            });
        }
        let im = self.scratch_image(w, h)?;
        // SAFETY: `im` is our scratch image of width w, height h and stride >= w; each row copy
        // stays within row `v` of both buffers.
        unsafe {
            let stride = (*im).stride as usize;
            let src = image.as_bytes();
            for v in 0..h {
                std::ptr::copy_nonoverlapping(
                    src.as_ptr().add(v * w),
                    (*im).buf.add(v * stride),
                    w,
                );
            }
        }
        // SAFETY: td is valid and `im` is ours to lend: C may modify it, it keeps no reference
        // after returning, and we overwrite it before every use.
        let arr = unsafe { sys::apriltag_detector_detect(self.td, im) };
        if arr.is_null() {
            return Err(DetectError::Null {
                call: "apriltag_detector_detect",
            });
        }
        let mut out = Vec::new();
        // SAFETY: `arr` is a zarray of `apriltag_detection_t*` (el_sz = pointer size) returned by
        // detect; we read `size` elements and every pointer is a valid detection until
        // apriltag_detections_destroy, which frees the detections and the array.
        unsafe {
            let n = (*arr).size.max(0) as usize;
            let ptrs = (*arr).data as *const *const sys::apriltag_detection_t;
            for i in 0..n {
                let d = *ptrs.add(i);
                if d.is_null() {
                    continue;
                }
                let d = &*d;
                let family = self
                    .families
                    .iter()
                    .find(|(_, f)| std::ptr::eq(*f, d.family))
                    .map(|(fam, _)| *fam);
                let Some(family) = family else { continue };
                let homography = copy_matd3(d.H).unwrap_or_else(Matrix3::zeros);
                out.push(Detection {
                    family,
                    id: d.id.max(0) as u32,
                    hamming: d.hamming.max(0) as u32,
                    margin: d.decision_margin,
                    center: Point2::new(d.c[0], d.c[1]),
                    corners: d.p.map(|p| Point2::new(p[0], p[1])),
                    homography,
                });
            }
            sys::apriltag_detections_destroy(arr);
        }
        Ok(out)
    }
}

impl Detector {
    /// The C-owned scratch image, (re)allocated for a `w` x `h` input.
    fn scratch_image(&mut self, w: usize, h: usize) -> Result<*mut sys::image_u8_t, DetectError> {
        if !self.scratch.is_null() {
            // SAFETY: scratch is a live image we allocated.
            let (sw, sh) = unsafe { ((*self.scratch).width, (*self.scratch).height) };
            if sw as usize == w && sh as usize == h {
                return Ok(self.scratch);
            }
            // SAFETY: allocated by image_u8_create, not referenced by C.
            unsafe { sys::image_u8_destroy(self.scratch) };
            self.scratch = std::ptr::null_mut();
        }
        // SAFETY: dimensions were checked to be in 8..=32767 by the caller.
        let im = unsafe { sys::image_u8_create(w as u32, h as u32) };
        if im.is_null() {
            return Err(DetectError::Null {
                call: "image_u8_create",
            });
        }
        self.scratch = im;
        Ok(im)
    }
}

impl Drop for Detector {
    fn drop(&mut self) {
        if !self.scratch.is_null() {
            // SAFETY: allocated by image_u8_create and only referenced by us.
            unsafe { sys::image_u8_destroy(self.scratch) };
        }
        // SAFETY: td is valid and owned; it is destroyed once, before the families it references.
        unsafe { sys::apriltag_detector_destroy(self.td) };
        for (family, fam) in self.families.drain(..) {
            // SAFETY: each fam came from family_create(family) and is no longer registered
            // anywhere.
            unsafe { family_destroy(family, fam) };
        }
    }
}

/// # Safety
/// `m` must be null or a valid matd_t.
unsafe fn copy_matd3(m: *const sys::matd_t) -> Option<Matrix3<f64>> {
    if m.is_null() {
        return None;
    }
    // SAFETY: caller guarantees validity; we check the shape before reading 9 doubles.
    unsafe {
        if (*m).nrows != 3 || (*m).ncols != 3 || (*m).data.is_null() {
            return None;
        }
        let d = std::slice::from_raw_parts((*m).data, 9);
        Some(Matrix3::from_row_slice(d))
    }
}

/// # Safety
/// `m` must be null or a valid matd_t.
unsafe fn copy_matd_vec3(m: *const sys::matd_t) -> Option<Vector3<f64>> {
    if m.is_null() {
        return None;
    }
    // SAFETY: caller guarantees validity; we check the shape before reading 3 doubles.
    unsafe {
        if (*m).nrows * (*m).ncols != 3 || (*m).data.is_null() {
            return None;
        }
        let d = std::slice::from_raw_parts((*m).data, 3);
        Some(Vector3::new(d[0], d[1], d[2]))
    }
}

/// Take a C pose apart: copy R and t out and free both (null-safe).
///
/// # Safety
/// `pose.R` and `pose.t` must each be null or a matd_t allocated by the C library and not freed.
unsafe fn take_pose(pose: sys::apriltag_pose_t) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    // SAFETY: guaranteed by the caller; each matrix is freed exactly once.
    unsafe {
        let r = copy_matd3(pose.R);
        let t = copy_matd_vec3(pose.t);
        if !pose.R.is_null() {
            sys::matd_destroy(pose.R);
        }
        if !pose.t.is_null() {
            sys::matd_destroy(pose.t);
        }
        Some((r?, t?))
    }
}

/// Iterations of orthogonal iteration (the C library's `estimate_tag_pose` uses 50).
const ORTHO_ITERS: c_int = 50;

/// Pose of the tag of edge `tag_size` (metres, the black square) seen in `det`: homography
/// initialisation, orthogonal iteration, the planar-ambiguity second solution, and the
/// lower-error one of the two kept.
pub fn estimate_tag_pose(
    det: &Detection,
    camera: &Intrinsics,
    tag_size: f64,
) -> Result<TagPose, PoseError> {
    camera.validate()?;
    if !(tag_size > 0.0 && tag_size.is_finite()) {
        return Err(PoseError::TagSize { size: tag_size });
    }
    // Row-major copy of H that C reads through a borrowed matd_t header.
    let mut h: [f64; 9] = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            h[r * 3 + c] = det.homography[(r, c)];
        }
    }
    let mut hm = sys::matd_t {
        nrows: 3,
        ncols: 3,
        data: h.as_mut_ptr(),
    };
    let mut cdet = sys::apriltag_detection_t {
        family: std::ptr::null_mut(),
        id: det.id as c_int,
        hamming: det.hamming as c_int,
        decision_margin: det.margin,
        H: &mut hm,
        c: [det.center.x, det.center.y],
        p: det.corners.map(|p| [p.x, p.y]),
    };
    let mut info = sys::apriltag_detection_info_t {
        det: &mut cdet,
        tagsize: tag_size,
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
    };
    let null_pose = || sys::apriltag_pose_t {
        R: std::ptr::null_mut(),
        t: std::ptr::null_mut(),
    };
    let (mut p1, mut p2) = (null_pose(), null_pose());
    let (mut e1, mut e2) = (f64::INFINITY, f64::INFINITY);
    // SAFETY: info points at live stack values for the whole call; C only reads det->H/p and
    // allocates p1.R/t and (when it finds a second solution) p2.R/t, which we take and free
    // below. When p2.R is null, p2.t is left untouched (null).
    unsafe {
        sys::estimate_tag_pose_orthogonal_iteration(
            &mut info,
            &mut e1,
            &mut p1,
            &mut e2,
            &mut p2,
            ORTHO_ITERS,
        );
    }
    // SAFETY: p1/p2 hold null or C-allocated matrices from the call above.
    let s1 = unsafe { take_pose(p1) };
    // SAFETY: as above.
    let s2 = unsafe { take_pose(p2) };
    let mut sols: Vec<(Matrix3<f64>, Vector3<f64>, f64)> = Vec::new();
    for (sol, err) in [(s1, e1), (s2, e2)] {
        if let Some((r, t)) = sol {
            if r.iter().chain(t.iter()).all(|v| v.is_finite()) && err.is_finite() {
                sols.push((r, t, err));
            }
        }
    }
    sols.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut it = sols.into_iter();
    let (rotation, translation, error) = it.next().ok_or(PoseError::NoSolution { id: det.id })?;
    let alternative = it.next();
    let reprojection_px = reprojection_rms(det, camera, tag_size, &rotation, &translation);
    if !reprojection_px.is_finite() {
        return Err(PoseError::NonFinite { id: det.id });
    }
    Ok(TagPose {
        rotation,
        translation,
        error,
        reprojection_px,
        alternative,
    })
}

fn reprojection_rms(
    det: &Detection,
    camera: &Intrinsics,
    tag_size: f64,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> f64 {
    let mut sum = 0.0;
    for (obj, px) in tag_corners_in_tag_frame(tag_size)
        .iter()
        .zip(det.corners.iter())
    {
        let pc = Point3::from(r * obj.coords + t);
        match camera.project(&pc) {
            Some(q) => sum += (q - px).norm_squared(),
            None => return f64::INFINITY,
        }
    }
    (sum / 4.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_scene::tag_image::{tag36h11_cells, TAG36H11_COUNT};

    #[test]
    fn rendered_cells_match_the_c_library_tag_images() {
        // The project's tag36h11 table + layout must give the same 10x10 images as C's
        // apriltag_to_image for every id.
        let fam = family_create(Family::Tag36h11);
        assert!(!fam.is_null());
        for id in 0..TAG36H11_COUNT as u32 {
            let cells = tag36h11_cells(id).unwrap();
            // SAFETY: fam is a valid family; the returned image is checked and freed.
            unsafe {
                let im = sys::apriltag_to_image(fam, id);
                assert!(!im.is_null());
                assert_eq!(((*im).width, (*im).height), (10, 10));
                for (row, cell_row) in cells.iter().enumerate() {
                    for (col, cell) in cell_row.iter().enumerate() {
                        let px = *(*im).buf.add(row * (*im).stride as usize + col);
                        assert_eq!(px == 255, *cell, "id {id} cell ({col}, {row})");
                    }
                }
                sys::image_u8_destroy(im);
            }
        }
        // SAFETY: created above, no longer used.
        unsafe { family_destroy(Family::Tag36h11, fam) };
    }

    #[test]
    fn config_and_image_errors() {
        let bad = DetectorConfig {
            decimate: 0.5,
            ..DetectorConfig::default()
        };
        assert!(matches!(
            Detector::new(bad),
            Err(DetectError::Config(apprentice_scene::DetectorConfigError {
                name: "decimate",
                ..
            }))
        ));
        let mut det = Detector::new(DetectorConfig::default()).unwrap();
        assert!(matches!(
            det.detect(&GrayImage::filled(4, 100, 0)),
            Err(DetectError::ImageSize {
                width: 4,
                height: 100
            })
        ));
        assert_eq!(det.detect(&GrayImage::filled(8, 8, 128)).unwrap(), vec![]);
        for f in Family::ALL {
            // Every family can be created and registered.
            let d = Detector::new(DetectorConfig {
                families: vec![f],
                max_hamming: 1,
                ..DetectorConfig::default()
            });
            assert!(d.is_ok(), "{f}");
        }
    }

    #[test]
    fn pose_rejects_bad_inputs() {
        let det = Detection {
            family: Family::Tag36h11,
            id: 3,
            hamming: 0,
            margin: 50.0,
            center: Point2::new(10.0, 10.0),
            corners: [Point2::new(0.0, 0.0); 4],
            homography: Matrix3::identity(),
        };
        let k = Intrinsics {
            fx: 0.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
        };
        assert!(matches!(
            estimate_tag_pose(&det, &k, 0.05),
            Err(PoseError::Intrinsics(
                apprentice_scene::IntrinsicsError { .. }
            ))
        ));
        let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0).unwrap();
        assert!(matches!(
            estimate_tag_pose(&det, &k, -1.0),
            Err(PoseError::TagSize { .. })
        ));
    }
}
