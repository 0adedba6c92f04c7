//! Errors of the simulator library.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error("scene '{spec}' not found (tried {tried:?})")]
    SceneNotFound { spec: String, tried: Vec<PathBuf> },
    #[error(transparent)]
    Scene(#[from] apprentice_scene::SceneError),
    #[error("scene: object '{object}' has no {missing}; the simulator needs every object's size and pose")]
    ObjectIncomplete {
        object: String,
        missing: &'static str,
    },
    #[error("{arg} = {value}: {reason}")]
    Rate {
        arg: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("tracking error model '{spec}': {reason} (expected none | field:RMS_M[:LENGTH_M])")]
    TrackingModel { spec: String, reason: &'static str },
    #[error("contact model: {field} = {value}: {reason}")]
    Contact {
        field: String,
        value: f64,
        reason: &'static str,
    },
    #[error("contact model file {path}: {message}")]
    ContactFile { path: String, message: String },
    #[error("push '{spec}': {reason} (expected EFFECTOR:FX,FY,FZ:START_S:DURATION_S, e.g. right:0,20,0:1:0.5)")]
    PushSpec { spec: String, reason: &'static str },
    #[error("push on '{effector}': no such end effector (robot has {known:?})")]
    PushEffector {
        effector: String,
        known: Vec<String>,
    },
    #[error("calibration error model '{spec}': {reason} (expected none | MM:MRAD, e.g. 5:5)")]
    Calibration { spec: String, reason: &'static str },
    #[error("robot '{robot}': {message}")]
    Robot { robot: String, message: String },
    #[error(transparent)]
    Render(#[from] apprentice_scene::RenderError),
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
    #[error("joint '{name}': max_velocity {value} is negative (a speed cap is >= 0, 0 = the joint's limit)")]
    NegativeVelocity { name: String, value: f64 },
    #[error("joint '{name}' named twice (entries {first} and {second})")]
    DuplicateJoint {
        name: String,
        first: usize,
        second: usize,
    },
    #[error("unknown end effector '{name}' (robot has {known:?})")]
    UnknownEffector { name: String, known: Vec<String> },
    #[error("refused: {0}")]
    Unauthenticated(#[from] apprentice_service::command_auth::AuthError),
}
