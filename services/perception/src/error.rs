//! Error types of the perception library (one enum per concern, structured fields).

use std::path::PathBuf;

/// Reading or decoding an image file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    #[error("cannot read image file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("unrecognised image format (first bytes {magic:02x?}); expected PGM/PPM, PNG or JPEG")]
    UnknownFormat { magic: Vec<u8> },
    #[error("malformed PNM header: {reason}")]
    PnmHeader { reason: &'static str },
    #[error("PNM data too short: need {needed} bytes, have {available}")]
    PnmTruncated { needed: usize, available: usize },
    #[error("PNG decode failed: {message}")]
    Png { message: String },
    #[error("JPEG decode failed: {message}")]
    Jpeg { message: String },
    #[error("unsupported pixel layout: {what}")]
    Unsupported { what: String },
    #[error("image buffer has {len} bytes, {width}x{height} needs {needed}")]
    BufferSize {
        width: usize,
        height: usize,
        len: usize,
        needed: usize,
    },
}

/// Creating or running the AprilTag detector.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    #[error("image {width}x{height} is too small or too large (each side must be in 8..=32767)")]
    ImageSize { width: usize, height: usize },
    #[error("invalid detector setting {name} = {value}: {reason}")]
    Config {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("the C library returned a null pointer from {call}")]
    Null { call: &'static str },
    #[error("unknown tag family {name:?} (known: {known})")]
    UnknownFamily { name: String, known: &'static str },
}

/// Estimating a pose from a detection.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PoseError {
    #[error("invalid camera intrinsics fx={fx} fy={fy} cx={cx} cy={cy}: focal lengths must be positive and all finite")]
    Intrinsics { fx: f64, fy: f64, cx: f64, cy: f64 },
    #[error("invalid tag size {size} m: must be positive and finite")]
    TagSize { size: f64 },
    #[error("pose estimation for tag {id} produced non-finite values")]
    NonFinite { id: u32 },
    #[error("pose estimation for tag {id}: the C library returned no solution")]
    NoSolution { id: u32 },
}

/// Loading or validating a scene file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    #[error("cannot read scene file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("scene file {path}: {source}")]
    Parse {
        path: PathBuf,
        #[source]
        source: Box<toml::de::Error>,
    },
    #[error("tag {id} is listed on object {first:?} and again on {second:?}")]
    DuplicateTag {
        id: u32,
        first: String,
        second: String,
    },
    #[error("object name {name:?} is used twice")]
    DuplicateObject { name: String },
    #[error("tag {id}: {reason}")]
    Tag { id: u32, reason: String },
    #[error("invalid value for {field}: {value} ({reason})")]
    Value {
        field: String,
        value: f64,
        reason: &'static str,
    },
    #[error(transparent)]
    Pose(#[from] PoseError),
}

/// Building a render scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error("tag id {id} is outside the tag36h11 table (0..{count})")]
    TagId { id: u32, count: usize },
    #[error("tag {id} does not lie on a face of its object's box (off by {distance_m} m), or faces outwards")]
    TagOffFace { id: u32, distance_m: f64 },
    #[error("tag {id} (with its white border) does not fit on its face")]
    TagOverhang { id: u32 },
    #[error("invalid render setting {name} = {value}: {reason}")]
    Setting {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
}
