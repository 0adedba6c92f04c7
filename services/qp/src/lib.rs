//! `apprentice-qp`: a dense dual active-set solver (Goldfarb and Idnani, 1983) for the small,
//! strictly convex QPs the product solves many times a second: the reactive controller's tick
//! (`apprentice-control`, warm started across ticks) and the planner's SQP subproblems of
//! small requests (`apprentice-planner`, second-order cones by cutting planes).
//!
//! Why hand-written: quadprog 0.1.0 is GPL-2.0 with no warm start, quadprogpp is a one-release
//! C++ binding, OSQP missed the controller's 5e-5 agreement bar and has no cone, and Clarabel (an
//! interior-point method) has no warm start and costs about a million instructions per solve on
//! a 7-variable subproblem (services/control/README.md, services/planner/README.md).

pub mod active_set;

pub use active_set::{ActiveSet, Failure};

/// A small deterministic generator (xorshift64) for the random problems of the solver's tests
/// and of the tests of the crates that use it; not for anything else.
#[derive(Debug, Clone)]
pub struct TestRng(pub u64);

impl TestRng {
    /// Uniform in [-1, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
