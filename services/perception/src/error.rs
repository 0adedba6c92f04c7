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
    #[error("{format} image declares {width}x{height} ({bytes} bytes decoded), over the limit of {limit} bytes (--max-image-bytes); refused before decoding")]
    TooLarge {
        format: &'static str,
        width: usize,
        height: usize,
        bytes: u128,
        limit: usize,
    },
    #[error("unsupported pixel layout: {what}")]
    Unsupported { what: String },
    #[error(transparent)]
    BufferSize(#[from] apprentice_scene::BufferSizeError),
}

/// Creating or running the AprilTag detector.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    #[error("image {width}x{height} is too small or too large (each side must be in 8..=32767)")]
    ImageSize { width: usize, height: usize },
    #[error(transparent)]
    Config(#[from] apprentice_scene::DetectorConfigError),
    #[error("the C library returned a null pointer from {call}")]
    Null { call: &'static str },
}

/// Estimating a pose from a detection.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PoseError {
    #[error(transparent)]
    Intrinsics(#[from] apprentice_scene::IntrinsicsError),
    #[error("invalid tag size {size} m: must be positive and finite")]
    TagSize { size: f64 },
    #[error("pose estimation for tag {id} produced non-finite values")]
    NonFinite { id: u32 },
    #[error("pose estimation for tag {id}: the C library returned no solution")]
    NoSolution { id: u32 },
}
