//! apprentice-scene: what a scene is made of, shared by the simulator and perception (floor 2 of
//! the workspace: it depends on no project crate).
//!
//! - [`scene`]: scene files (TOML): camera, detector settings, tagged objects with their rendered
//!   boxes, poses and physical roles, the [`Task`] whose success checks apply, randomisation.
//! - [`physical`]: the simulator's part of a scene file (grasp regions, container, bore, hinge,
//!   button, check thresholds, randomisation groups, render settings).
//! - [`collision`]: the scene's collision solids (table, container walls, bore walls, boxes).
//! - [`task`]: [`Task`], the tasks a scene can carry.
//! - [`detector`]: the AprilTag detector settings of a scene file and the tag family names (the
//!   detector itself is apprentice-perception's).
//! - [`camera`]: the pinhole camera model and the pixel convention.
//! - [`image`]: [`GrayImage`], the renderer's output and the detector's input.
//! - [`render`]: [`Renderer`], boxes with tag36h11 tags on their faces ray-cast per sub-sample.
//! - [`tag_image`], `tag36h11`: tag images from the published tag36h11 code table.
//!
//! Conventions (shared with the detector):
//! - camera frame x right, y down, z forward, metres;
//! - pixel `(u, v)` covers `[u, u+1) x [v, v+1)` (centre at `+0.5`), as in the AprilTag C library;
//! - tag frame: origin at the tag centre, x right, y down, z into the tag; the tag size is the
//!   edge of the black square; corners are in the order (-s,+s), (+s,+s), (+s,-s), (-s,-s) of
//!   that frame ([`tag_image::tag_corners_in_tag_frame`]).
#![deny(unsafe_code)]

pub mod camera;
pub mod collision;
pub mod detector;
pub mod error;
pub mod image;
pub mod physical;
pub mod render;
pub mod scene;
pub mod tag_image;
pub mod task;
#[rustfmt::skip]
pub mod tag36h11;

pub use camera::Intrinsics;
pub use collision::{SceneSolid, Solid};
pub use detector::{DetectorConfig, Family};
pub use error::{
    BufferSizeError, DetectorConfigError, IntrinsicsError, RenderError, SceneError, UnknownFamily,
    UnknownTask,
};
pub use image::GrayImage;
pub use render::{RenderObject, RenderSettings, Renderer, TagPlacement};
pub use scene::{CameraConfig, ObjectConfig, PoseConfig, Scene, TagConfig};
pub use task::Task;
