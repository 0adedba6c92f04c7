//! The perception service: camera images in, tag detections and object poses out.
//!
//! [`PerceptionService::handle_image`] is the whole per-image logic and takes the bus message, so
//! tests and log replay drive it without a bus; [`run`] is the loop the binary runs.

use crate::{Perception, Scene};
use apprentice_lcm::{Lcm, LcmError, RecvError};
use apprentice_lcmtypes::apprentice::{
    object_pose_t, object_poses_t, tag_detection_t, tag_detections_t,
};
use apprentice_lcmtypes::bot_core::{image_t, pose_t, robot_state_t};
use apprentice_lcmtypes::channels;
use apprentice_service::{Clock, ServiceStats, Shutdown};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

/// How far from 1 a quaternion's norm may be in a pose a peer sends (CAMERA_POSE, a floating
/// base's rotation in EST_ROBOT_STATE): the contract's `Quat::NORM_TOLERANCE`, 0.001.
pub const QUAT_NORM_TOLERANCE: f64 = 1e-3;

/// Why one image could not be processed (the service logs it, counts it and goes on).
#[derive(Debug, thiserror::Error)]
pub enum ImageRejected {
    #[error("image_t with negative or inconsistent geometry: {width}x{height}, stride {row_stride}, {size} bytes")]
    Geometry {
        width: i32,
        height: i32,
        row_stride: i32,
        size: i32,
    },
    #[error(transparent)]
    Decode(#[from] crate::ImageError),
    #[error(transparent)]
    Detect(#[from] crate::DetectError),
}

fn quat_wxyz(q: &UnitQuaternion<f64>) -> Vec<f64> {
    vec![q.w, q.i, q.j, q.k]
}

fn iso_parts(p: &Isometry3<f64>) -> (Vec<f64>, Vec<f64>) {
    (
        p.translation.vector.iter().copied().collect(),
        quat_wxyz(&p.rotation),
    )
}

/// Per-camera state: the pipeline plus the last known pose of every object.
pub struct PerceptionService {
    perception: Perception,
    clock: Arc<dyn Clock>,
    camera_channel: String,
    last: BTreeMap<String, object_pose_t>,
    /// The camera moves with the robot: its pose comes from robot states.
    mount: Option<crate::mount::RobotMount>,
    /// With a robot mount: whether a robot state has arrived yet.
    mount_known: bool,
    /// Images whose declared decoded size exceeds this are refused before decoding.
    max_image_bytes: usize,
    /// How many images were refused for their declared size.
    too_large: u64,
}

impl PerceptionService {
    pub fn new(scene: Scene, clock: Arc<dyn Clock>) -> Result<Self, crate::DetectError> {
        Ok(PerceptionService {
            perception: Perception::new(scene)?,
            clock,
            camera_channel: channels::CAMERA_IMAGE.name().to_string(),
            last: BTreeMap::new(),
            mount: None,
            mount_known: true,
            max_image_bytes: crate::image::DEFAULT_MAX_IMAGE_BYTES,
            too_large: 0,
        })
    }

    /// Refuse images whose declared decoded size (width x height x bytes per pixel; for MJPEG
    /// what the JPEG header declares) exceeds `max_bytes`
    /// (default [`crate::image::DEFAULT_MAX_IMAGE_BYTES`]).
    pub fn with_max_image_bytes(mut self, max_bytes: usize) -> Self {
        self.max_image_bytes = max_bytes;
        self
    }

    /// How many images were refused for their declared size ([`crate::ImageError::TooLarge`]).
    pub fn images_too_large(&self) -> u64 {
        self.too_large
    }

    /// Take the camera pose from the robot's `camera_mount` frame (by forward kinematics of each
    /// robot state) instead of the scene's fixed mount. Until the first robot state arrives,
    /// only tag detections are produced (object poses in the base frame are unknown).
    pub fn with_robot_mount(mut self, mount: crate::mount::RobotMount) -> Self {
        self.mount = Some(mount);
        self.mount_known = false;
        self
    }

    pub fn uses_robot_mount(&self) -> bool {
        self.mount.is_some()
    }

    /// A new robot state moves the camera (with a robot mount; ignored otherwise).
    pub fn set_robot_state(&mut self, rs: &robot_state_t) -> Result<(), crate::mount::MountError> {
        let Some(m) = self.mount.as_mut() else {
            return Ok(());
        };
        let iso = m.base_from_camera(rs)?;
        self.perception.map_mut().set_base_from_camera(iso);
        self.mount_known = true;
        Ok(())
    }

    /// A camera pose in the robot base frame (bot_core pose_t: orientation w, x, y, z) replaces
    /// the scene's camera mount. Refused (the previous pose kept) when a value is not finite or
    /// the quaternion's norm is not 1 within [`QUAT_NORM_TOLERANCE`] (a zero or 1e-13 one was
    /// normalised into some rotation before issue 19).
    pub fn set_camera_pose(&mut self, pose: &pose_t) -> Result<(), String> {
        if let Some(v) = pose
            .pos
            .iter()
            .chain(pose.orientation.iter())
            .find(|v| !v.is_finite())
        {
            return Err(format!("camera pose refused: {v} is not finite"));
        }
        let q = Quaternion::new(
            pose.orientation[0],
            pose.orientation[1],
            pose.orientation[2],
            pose.orientation[3],
        );
        let n = q.norm();
        if (n - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(format!(
                "camera pose refused: orientation {:?} has norm {n:.6}; a unit quaternion (w, x, y, z) is required (norm 1 within {QUAT_NORM_TOLERANCE})",
                pose.orientation
            ));
        }
        let iso = Isometry3::from_parts(
            Translation3::new(pose.pos[0], pose.pos[1], pose.pos[2]),
            UnitQuaternion::from_quaternion(q),
        );
        self.perception.map_mut().set_base_from_camera(iso);
        Ok(())
    }

    /// Process one camera image into the two messages to publish.
    pub fn handle_image(
        &mut self,
        img: &image_t,
    ) -> Result<(tag_detections_t, object_poses_t), ImageRejected> {
        let bad = || ImageRejected::Geometry {
            width: img.width,
            height: img.height,
            row_stride: img.row_stride,
            size: img.size,
        };
        let (w, h, stride) = (
            usize::try_from(img.width).map_err(|_| bad())?,
            usize::try_from(img.height).map_err(|_| bad())?,
            usize::try_from(img.row_stride).map_err(|_| bad())?,
        );
        if w == 0 || h == 0 {
            return Err(bad());
        }
        let gray = crate::image::from_camera_frame_limited(
            w,
            h,
            stride,
            img.pixelformat,
            &img.data,
            self.max_image_bytes,
        )
        .inspect_err(|e| {
            if matches!(e, crate::ImageError::TooLarge { .. }) {
                self.too_large += 1;
            }
        })?;
        let t0 = std::time::Instant::now();
        let frame = self.perception.process(&gray)?;
        let detect_ms = t0.elapsed().as_secs_f64() * 1e3;
        let now = self.clock.now_utime();
        let cam = self.perception.scene().camera.intrinsics();

        let detections: Vec<tag_detection_t> = frame
            .tags
            .iter()
            .map(|t| {
                let d = &t.detection;
                let (has_pose, position, orientation, error, reprojection_px) = match &t.pose {
                    Some(p) => {
                        let r = UnitQuaternion::from_matrix(&p.rotation);
                        (
                            true,
                            p.translation.iter().copied().collect(),
                            quat_wxyz(&r),
                            p.error,
                            p.reprojection_px,
                        )
                    }
                    None => (false, vec![0.0; 3], vec![1.0, 0.0, 0.0, 0.0], 0.0, 0.0),
                };
                tag_detection_t {
                    id: d.id as i32,
                    family: d.family.to_string(),
                    hamming: d.hamming as i32,
                    decision_margin: d.margin,
                    low_margin: t.low_margin,
                    center: vec![d.center.x, d.center.y],
                    corners: d.corners.iter().map(|c| vec![c.x, c.y]).collect(),
                    tag_size: t.tag_size,
                    has_pose,
                    position,
                    orientation,
                    error,
                    reprojection_px,
                }
            })
            .collect();
        let tags = tag_detections_t {
            utime: now,
            image_utime: img.utime,
            camera_channel: self.camera_channel.clone(),
            fx: cam.fx,
            fy: cam.fy,
            cx: cam.cx,
            cy: cam.cy,
            detect_ms,
            ndetections: detections.len() as i32,
            detections,
        };

        // Objects not seen in this image keep their last pose, flagged stale.
        for o in self.last.values_mut() {
            o.stale = true;
        }
        let objects_known = if self.mount_known {
            frame.objects.as_slice()
        } else {
            &[]
        };
        for e in objects_known {
            let (position, orientation) = iso_parts(&e.base_from_object);
            let (camera_position, camera_orientation) = iso_parts(&e.camera_from_object);
            self.last.insert(
                e.name.clone(),
                object_pose_t {
                    name: e.name.clone(),
                    position,
                    orientation,
                    camera_position,
                    camera_orientation,
                    ntags: e.tag_ids.len() as i32,
                    tag_ids: e.tag_ids.iter().map(|&i| i as i32).collect(),
                    rms_px: e.rms_px,
                    min_margin: e.min_margin,
                    low_margin: e.low_margin,
                    stale: false,
                    last_seen_utime: img.utime,
                },
            );
        }
        let objects: Vec<object_pose_t> = self.last.values().cloned().collect();
        let poses = object_poses_t {
            utime: now,
            image_utime: img.utime,
            frame: "base".to_string(),
            nobjects: objects.len() as i32,
            objects,
        };
        Ok((tags, poses))
    }
}

/// Serve until `shutdown`: every camera image in, detections and object poses out. Only the
/// newest images are kept (queue of 2): a slow detector skips frames instead of lagging.
pub fn run(
    lcm: &Lcm,
    service: &mut PerceptionService,
    stats: &ServiceStats,
    shutdown: &Shutdown,
) -> Result<(), LcmError> {
    let images = lcm.subscribe_on(channels::CAMERA_IMAGE, 2)?;
    let camera_poses = lcm.subscribe_on(channels::CAMERA_POSE, 2)?;
    let robot_states = lcm.subscribe_on(channels::ROBOT_STATE, 2)?;
    stats.set_state(
        apprentice_lcmtypes::apprentice::heartbeat_t::STATE_OK,
        "waiting for images",
    );
    while !shutdown.requested() {
        if service.uses_robot_mount() {
            // Only the newest state matters.
            let mut latest = None;
            while let Ok(s) = robot_states.recv_timeout(Duration::ZERO) {
                latest = Some(s.msg);
            }
            if let Some(rs) = latest {
                if let Err(e) = service.set_robot_state(&rs) {
                    stats.count_error();
                    log::warn!("ignoring robot state: {e}");
                }
            }
        } else {
            while robot_states.recv_timeout(Duration::ZERO).is_ok() {}
        }
        while let Ok(p) = camera_poses.recv_timeout(Duration::ZERO) {
            if let Err(e) = service.set_camera_pose(&p.msg) {
                stats.count_error();
                log::warn!("ignoring camera pose: {e}");
            }
        }
        let m = match images.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => m,
            Err(RecvError::Timeout) => continue,
            Err(RecvError::Closed) => break,
        };
        stats.count_in();
        match service.handle_image(&m.msg) {
            Ok((tags, poses)) => {
                let mut detail = format!("{} tags, {} objects", tags.ndetections, poses.nobjects);
                if service.images_too_large() > 0 {
                    detail += &format!(
                        "; {} images refused as too large",
                        service.images_too_large()
                    );
                }
                lcm.publish_on(channels::TAG_DETECTIONS, &tags)?;
                lcm.publish_on(channels::OBJECT_POSES, &poses)?;
                stats.count_out();
                stats.count_out();
                stats.set_state(
                    apprentice_lcmtypes::apprentice::heartbeat_t::STATE_OK,
                    detail,
                );
            }
            Err(e) => {
                stats.count_error();
                let mut detail = e.to_string();
                if service.images_too_large() > 0 {
                    detail += &format!(
                        "; {} images refused as too large",
                        service.images_too_large()
                    );
                }
                stats.set_state(
                    apprentice_lcmtypes::apprentice::heartbeat_t::STATE_DEGRADED,
                    detail,
                );
                log::warn!("image on {} rejected: {e}", m.channel);
            }
        }
        let undecodable = images.decode_errors();
        if undecodable > 0 {
            stats.set_state(
                apprentice_lcmtypes::apprentice::heartbeat_t::STATE_DEGRADED,
                format!("{undecodable} undecodable images"),
            );
        }
    }
    Ok(())
}
