//! `apprentice-cclfd`: Concept-Constrained Learning from Demonstration (Mueller, Venicx, Hayes,
//! IROS 2018) on recordings in the 2018 CC-LfD format. See README.md.

pub mod align;
pub mod config;
pub mod data;
pub mod dtw;
mod error;
mod json;
pub mod kde;
pub mod keyframe;
pub mod model;
pub mod plan;
pub mod predicate;
pub mod propagate;
pub mod repair;

pub use config::TaskConfig;
pub use data::{Demonstration, KeyframeType, Observation};
pub use error::{EvalError, LearnError, LoadError, ParseError};
pub use predicate::{Expr, State};
