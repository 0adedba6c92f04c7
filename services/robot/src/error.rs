//! Error types. Loading errors ([`ModelError`], [`ConfigError`], [`RobotError`]) say which file,
//! key, link or joint is at fault; [`KinematicsError`] is what the hot-path calls return when
//! handed inputs of the wrong size.

use std::path::PathBuf;

/// A URDF that cannot be turned into a kinematic model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read URDF {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// urdf-rs rejected the XML.
    #[error("cannot parse URDF: {message}")]
    Parse { message: String },
    /// Two links share a name.
    #[error("link `{link}` is defined twice")]
    DuplicateLink { link: String },
    /// Two joints share a name.
    #[error("joint `{joint}` is defined twice")]
    DuplicateJoint { joint: String },
    /// A joint names a parent or child link that does not exist.
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink { joint: String, link: String },
    /// A link is the child of more than one joint.
    #[error("link `{link}` is the child of both `{first}` and `{second}`")]
    SeveralParents {
        link: String,
        first: String,
        second: String,
    },
    /// The links do not form a single tree: no root, several roots or a cycle.
    #[error("the links must form one tree: {detail}")]
    NotATree { detail: String },
    /// A joint type this library does not model (planar, spherical).
    #[error("joint `{joint}` has unsupported type `{kind}`")]
    UnsupportedJoint { joint: String, kind: String },
    /// Mimic joints are not modelled; they would silently get their own coordinate otherwise.
    #[error("joint `{joint}` is a mimic joint, which is not supported")]
    UnsupportedMimic { joint: String },
    /// A revolute or prismatic joint whose axis has (near) zero length.
    #[error("joint `{joint}` has a zero-length axis")]
    ZeroAxis { joint: String },
    /// A joint whose lower limit exceeds its upper limit.
    #[error("joint `{joint}` has lower limit {lower} above upper limit {upper}")]
    InvertedLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
    /// A negative mass or a non-finite number in the model.
    #[error("link `{link}`: {detail}")]
    BadInertial { link: String, detail: String },
}

/// A robot TOML that is malformed or inconsistent with its URDF. `key` is the dotted TOML path
/// of the offending entry, e.g. `end_effectors.right_hand.frame`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read robot config {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// TOML syntax error, a wrong type or an unknown key (the message names it).
    #[error("robot config: {message}")]
    Toml { message: String },
    /// A key refers to a link that the URDF lacks.
    #[error("`{key}` refers to link `{link}`, which the URDF does not have")]
    UnknownLink { key: String, link: String },
    /// A key refers to a joint that the URDF lacks (or that is fixed, where a moving joint is
    /// needed).
    #[error("`{key}` refers to joint `{joint}`, which the URDF does not have as a moving joint")]
    UnknownJoint { key: String, joint: String },
    /// A value outside what the key allows (zero axis, polygon with fewer than 3 vertices, a
    /// posture outside the joint limits, ...).
    #[error("`{key}`: {detail}")]
    Invalid { key: String, detail: String },
}

/// Loading a robot directory (URDF + TOML).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    #[error("robot `{name}` not found; searched {}. Name a directory of robots with --robots-dir DIR[:DIR...] or {}=DIR[:DIR...], or pass the path of the robot's TOML", searched_list(.searched), crate::search::ROBOTS_DIR_ENV)]
    NotFound {
        name: String,
        searched: Vec<crate::search::SearchDir>,
    },
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: ModelError },
    #[error("{path}: {source}")]
    Config { path: PathBuf, source: ConfigError },
}

/// A NaN or infinite value handed to [`crate::Model::set_named`] or
/// [`crate::Model::set_floating_base`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{name}' is {value}")]
pub struct NonFinite {
    /// The coordinate's name, or `pose[i]` for the i-th of x, y, z, qw, qx, qy, qz.
    pub name: String,
    pub value: f64,
}

/// Inputs of the wrong size or from another model handed to a kinematics call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// `q` does not have one entry per degree of freedom.
    #[error("configuration has {got} entries, the model has {expected} degrees of freedom")]
    ConfigurationLength { expected: usize, got: usize },
    /// An output matrix with the wrong number of columns.
    #[error("output matrix has {got} columns, expected {expected}")]
    OutputColumns { expected: usize, got: usize },
    /// The state was made for another model.
    #[error("kinematic state has {got} bodies, the model has {expected}")]
    StateMismatch { expected: usize, got: usize },
    /// A frame id from another model.
    #[error("frame id {frame} is out of range ({count} frames)")]
    FrameOutOfRange { frame: usize, count: usize },
    /// The robot has no mass, so it has no centre of mass.
    #[error("the model has zero total mass")]
    ZeroMass,
}

fn searched_list(dirs: &[crate::search::SearchDir]) -> String {
    if dirs.is_empty() {
        return "no directory".into();
    }
    dirs.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
