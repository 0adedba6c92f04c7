//! Errors of the loader, the predicate parser and the learner. Every loading error names the file
//! and the field (a JSON path such as `[12].robot.joints[3]`).

use std::path::PathBuf;

/// A recording or a `config.json` that does not read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not JSON: {message}")]
    Json { path: PathBuf, message: String },
    /// A field is missing, has the wrong type or an invalid value.
    #[error("{path}: field `{field}`: {detail}")]
    Field {
        path: PathBuf,
        field: String,
        detail: String,
    },
    /// A field this format does not have (a typo or another format).
    #[error("{path}: unknown field `{field}`")]
    UnknownField { path: PathBuf, field: String },
    /// A constraint, item or robot `class` this crate does not know.
    #[error("{path}: field `{field}`: unknown class `{class}` (known: {known})")]
    UnknownClass {
        path: PathBuf,
        field: String,
        class: String,
        known: String,
    },
    /// A demonstration names a constraint id that the config does not define.
    #[error("{path}: field `{field}`: constraint id {id} is not defined in the config")]
    UndefinedConstraint {
        path: PathBuf,
        field: String,
        id: u32,
    },
    /// Two constraints (or items, robots) share an id.
    #[error("{path}: field `{field}`: id {id} is defined twice")]
    DuplicateId {
        path: PathBuf,
        field: String,
        id: u32,
    },
    #[error("{path}: no demonstration files (*.json) in this directory")]
    NoDemos { path: PathBuf },
}

/// A predicate expression that does not parse, with the byte offset of the fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    #[error("empty expression")]
    Empty,
    #[error("offset {offset}: unexpected character `{found}`")]
    UnexpectedChar { offset: usize, found: char },
    #[error("offset {offset}: expected {expected}, found {found}")]
    Expected {
        offset: usize,
        expected: String,
        found: String,
    },
    #[error("offset {offset}: unknown predicate `{name}` (known: upright, height, over, under, inside, outside)")]
    UnknownPredicate { offset: usize, name: String },
    #[error("offset {offset}: `{name}` names no item, robot or constraint of the environment")]
    UnknownName { offset: usize, name: String },
    #[error("offset {offset}: no {predicate} constraint is defined for `{name}`")]
    NoDefinition {
        offset: usize,
        predicate: String,
        name: String,
    },
    #[error("offset {offset}: trailing input `{rest}`")]
    Trailing { offset: usize, rest: String },
}

/// Evaluating a predicate on a state that lacks what it needs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    #[error("constraint {id} is not defined")]
    UndefinedConstraint { id: u32 },
    #[error("item {item} has no pose in this state")]
    MissingItem { item: u32 },
    #[error("item {item} has no upright pose in the config")]
    NoUprightPose { item: u32 },
}

/// Learning or sampling a CC-LfD model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnError {
    #[error("no demonstrations to learn from")]
    NoDemos,
    #[error("demonstration {demo} has no observations")]
    EmptyDemo { demo: String },
    #[error("demonstrations disagree on the sequence of applied-constraint sets after alignment: {demo} has {found:?}, the reference {expected:?}")]
    TransitionMismatch {
        demo: String,
        expected: Vec<Vec<u32>>,
        found: Vec<Vec<u32>>,
    },
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("robot: {0}")]
    Robot(String),
    #[error("invalid model: {0}")]
    Model(String),
}
