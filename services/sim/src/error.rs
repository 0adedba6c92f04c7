//! Errors of the simulator library.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error("scene '{spec}' not found (tried {tried:?})")]
    SceneNotFound { spec: String, tried: Vec<PathBuf> },
    #[error("scene {path}: {source}")]
    SceneIo {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("scene {path}: {message}")]
    SceneParse { path: PathBuf, message: String },
    #[error("scene: {field} = {value}: {reason}")]
    SceneValue {
        field: String,
        value: f64,
        reason: &'static str,
    },
    #[error("scene: unknown task '{task}' (expected one of {expected})")]
    UnknownTask { task: String, expected: String },
    #[error("scene: task '{task}' needs an object of type '{object_type}'")]
    TaskObjectMissing { task: String, object_type: String },
    #[error("scene: {context} names object '{name}', which the scene does not have")]
    UnknownObject { name: String, context: String },
    #[error("scene (perception part): {message}")]
    Perception { message: String },
    #[error("tracking error model '{spec}': {reason} (expected none | field:RMS_M[:LENGTH_M])")]
    TrackingModel { spec: String, reason: &'static str },
    #[error("robot '{robot}': {message}")]
    Robot { robot: String, message: String },
    #[error("render: {message}")]
    Render { message: String },
}

/// Why one command was not applied (the service counts it, logs it, replies with an error and
/// goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    #[error("{field} has {got} entries for num_joints = {num_joints}")]
    Lengths {
        field: &'static str,
        got: usize,
        num_joints: i32,
    },
    #[error("unknown joint '{name}'")]
    UnknownJoint { name: String },
    #[error("joint '{name}': {field} is NaN or infinite")]
    NotFinite { name: String, field: &'static str },
    #[error("unknown end effector '{name}' (robot has {known:?})")]
    UnknownEffector { name: String, known: Vec<String> },
}
