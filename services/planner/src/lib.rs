//! `apprentice-planner`: C-LEARN's trajectory optimisation (Pérez-D'Arpino & Shah, eq. 1) under the
//! learned geometric constraints, solved by a trust-region SQP with l1 penalties (TrajOpt-style)
//! whose convex subproblems (QPs with second-order cones) are solved by a dense active-set
//! method (small ones, cones by cutting planes) or Clarabel ([`SubproblemSolver`]).
//!
//! - `PlanRequest` (the contract's, JSON): start configuration, the effector requests exactly as
//!   `apprentice_contract::TaskModel::plan_requests` produces them, knots, limits, balance, options.
//! - [`plan`]: solves it and returns a `Plan` whose `Status` is Solved / Infeasible (naming the
//!   violated constraints) / IterationLimit / Timeout, with a per-constraint, per-knot residual
//!   report in metres and radians and the SQP history. `Err` only for malformed requests.
//! - [`constraints`]: the catalogue, one module per constraint behind one trait
//!   ([`constraints::Linearize`]: name, linearised pieces, residual), each with its own tests.
//! - [`service`]: the bus service core (plan request in, plan or error reply out).
//!
//! Inside, one job per module: `validate` (every check of a request and its named
//! [`PlanError`], names resolved against the robot), `layout` (knots x coordinates, free goal
//! angles θ, slacks), `cost` (eq. 1) and `attraction` (goal attraction, Gauss-Newton rows),
//! `problem` (the terms assembled and evaluated through the trait), `sqp` (the trust-region loop)
//! and `qp` (one subproblem, active-set or Clarabel).
//!
//! Time and randomness are inputs: [`plan`] takes a [`Stopwatch`] and the request carries the
//! seed; the same request and seed give the same plan unless the time budget runs out.

mod attraction;
pub mod constraints;
mod cost;
pub mod eval;
#[cfg(test)]
mod fixtures;
pub mod geom;
mod layout;
mod problem;
mod qp;
mod reach;
pub mod service;
mod sqp;
mod validate;

pub use qp::{SubproblemSolver, DENSE_MAX_COLUMNS};
pub use sqp::{plan, plan_with};

/// Residuals at or below this (metres, radians) count as satisfied in the report.
pub const REPORT_TOLERANCE: f64 = 1e-6;

/// Elapsed time since the solve started, in seconds (an input, so tests and replays control it).
pub trait Stopwatch {
    fn elapsed_s(&self) -> f64;
}

impl Stopwatch for std::time::Instant {
    fn elapsed_s(&self) -> f64 {
        self.elapsed().as_secs_f64()
    }
}

/// A stopwatch that never advances (no timeout).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoClock;

impl Stopwatch for NoClock {
    fn elapsed_s(&self) -> f64 {
        0.0
    }
}

/// A malformed request (the solver's outcomes, including infeasibility, are a [`Status`](apprentice_contract::Status)).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    #[error("request is not valid JSON for a plan request: {message}")]
    Json { message: String },
    #[error("request is for robot {requested}, this planner serves {served}")]
    WrongRobot { requested: String, served: String },
    #[error("start has {got} coordinates, robot {robot} has {expected}")]
    StartLength {
        robot: String,
        expected: usize,
        got: usize,
    },
    #[error("nominal has {got} coordinates, robot has {expected}")]
    NominalLength { expected: usize, got: usize },
    #[error("start coordinate {name} = {value} is outside its limits [{lo}, {hi}]")]
    StartOutsideLimits {
        name: String,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("{field} is not finite")]
    NonFinite { field: String },
    #[error("robot has no frame {frame}")]
    UnknownFrame { frame: String },
    #[error("robot has no coordinate {name}")]
    UnknownJoint { name: String },
    #[error("robot has no joint group {name}")]
    UnknownGroup { name: String },
    #[error("robot has no support contact {name}")]
    UnknownContact { name: String },
    #[error("effector {role}: goal frame is {kind}, a planner request needs a resolved (fixed or world) frame")]
    UnresolvedFrame { role: String, kind: String },
    #[error("balance requested but robot {robot} has no support contacts spanning a polygon")]
    NoSupport { robot: String },
    #[error("invalid {field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("kinematics: {0}")]
    Kinematics(#[from] apprentice_robot::KinematicsError),
}
