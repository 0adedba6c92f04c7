//! Error types of the scene library (one per concern, structured fields).

use std::path::PathBuf;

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
    #[error("scene file {path}: extends {reason}")]
    Extends { path: PathBuf, reason: String },
    #[error("scene cannot be written as TOML: {source}")]
    Write {
        #[source]
        source: toml::ser::Error,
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
    #[error("task '{task}' needs an object of type '{object_type}'")]
    TaskObjectMissing {
        task: &'static str,
        object_type: &'static str,
    },
    #[error("{context} names object '{name}', which the scene does not have")]
    UnknownObject { name: String, context: String },
    #[error(transparent)]
    Camera(#[from] IntrinsicsError),
    #[error(transparent)]
    Detector(#[from] DetectorConfigError),
}

/// Pinhole intrinsics that no camera has.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("invalid camera intrinsics fx={fx} fy={fy} cx={cx} cy={cy}: focal lengths must be positive and all finite")]
pub struct IntrinsicsError {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// A detector setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid detector setting {name} = {value}: {reason}")]
pub struct DetectorConfigError {
    pub name: &'static str,
    pub value: f64,
    pub reason: &'static str,
}

/// A tag family name the AprilTag library does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown tag family {name:?} (known: {known})")]
pub struct UnknownFamily {
    pub name: String,
    pub known: &'static str,
}

/// A task name that is not one of the simulator's tasks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown task '{name}' (expected one of {expected})")]
pub struct UnknownTask {
    pub name: String,
    pub expected: String,
}

/// A pixel buffer whose length does not match its image size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("image buffer has {len} bytes, {width}x{height} needs {needed}")]
pub struct BufferSizeError {
    pub width: usize,
    pub height: usize,
    pub len: usize,
    pub needed: usize,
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
