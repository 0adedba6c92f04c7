//! Alignment of the demonstrations of one skill against a reference, propagating the applied
//! constraints across demonstrations (the 2018 pipeline, as its labeled outputs show it):
//!
//! - features: the end-effector position (m), Euclidean (the 2018 paths are exactly the exact-DTW
//!   paths over position: checked on the broken pour set, see README; position + joints gives
//!   other, longer paths);
//! - demonstrations are taken in order of length (shortest first, ties by input order) and the
//!   reference is the shortest;
//! - one pass aligns every demonstration in that order to the reference with exact DTW
//!   ([`crate::dtw`]) and, along the path, gives both aligned frames the union of their applied
//!   sets (frames are updated in place, so a constraint annotated in one demonstration reaches the
//!   reference and, in a later pass, every other demonstration);
//! - passes repeat until one changes no applied set (the 2018 code ran a fixed three passes);
//! - the aligned sequence of each demonstration is its side of its path to the reference; the
//!   reference's own aligned sequence is its side of the last path of the pass (the longest
//!   demonstration's), as in 2018.

use crate::data::Demonstration;
use crate::dtw::dtw;

/// Upper bound on propagation passes (each pass that changes something is followed by another).
pub const MAX_PASSES: usize = 16;

/// The result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct Aligned {
    /// Index (into the input) of the reference demonstration.
    pub reference: usize,
    /// Input indices in processing order (by length).
    pub order: Vec<usize>,
    /// Per input demonstration, per original frame: the applied set after propagation.
    pub applied: Vec<Vec<Vec<u32>>>,
    /// Per input demonstration: the original frame index of every aligned frame.
    pub frames: Vec<Vec<usize>>,
    /// Passes run (the last one changed nothing).
    pub passes: usize,
}

/// Feature vector of every frame: the end-effector position.
pub fn features(demo: &Demonstration) -> Vec<[f64; 3]> {
    demo.observations
        .iter()
        .map(|o| [o.robot.position.x, o.robot.position.y, o.robot.position.z])
        .collect()
}

fn union(a: &[u32], b: &[u32]) -> Vec<u32> {
    let mut u: Vec<u32> = a.iter().chain(b).copied().collect();
    u.sort_unstable();
    u.dedup();
    u
}

/// Aligns `demos` (with their per-frame applied sets `applied`, e.g. from
/// [`crate::propagate::applied_sets`]).
pub fn align(demos: &[Demonstration], mut applied: Vec<Vec<Vec<u32>>>) -> Aligned {
    let mut order: Vec<usize> = (0..demos.len()).collect();
    order.sort_by_key(|&i| demos[i].observations.len());
    let reference = order.first().copied().unwrap_or(0);
    let feats: Vec<Vec<[f64; 3]>> = demos.iter().map(features).collect();
    let paths: Vec<Vec<(usize, usize)>> = (0..demos.len())
        .map(|i| {
            if i == reference {
                (0..feats[i].len()).map(|k| (k, k)).collect()
            } else {
                dtw(&feats[i], &feats[reference]).path
            }
        })
        .collect();
    let mut passes = 0;
    loop {
        passes += 1;
        let mut changed = false;
        for &d in &order {
            if d == reference {
                continue;
            }
            for &(i, j) in &paths[d] {
                let u = union(&applied[d][i], &applied[reference][j]);
                if u != applied[d][i] || u != applied[reference][j] {
                    changed = true;
                    applied[d][i] = u.clone();
                    applied[reference][j] = u;
                }
            }
        }
        if !changed || passes >= MAX_PASSES {
            break;
        }
    }
    let mut frames: Vec<Vec<usize>> = paths
        .iter()
        .map(|p| p.iter().map(|&(i, _)| i).collect())
        .collect();
    if let Some(&last) = order.last() {
        frames[reference] = paths[last].iter().map(|&(_, j)| j).collect();
    }
    Aligned {
        reference,
        order,
        applied,
        frames,
        passes,
    }
}
