//! Constraint propagation within one demonstration: a constraint applies from the frame its button
//! triggers it until the frame it stops holding. At each frame the constraints applied at the
//! previous frame are re-evaluated (those that no longer hold drop out) and the newly triggered
//! ones are added without evaluation (the operator's annotation is taken as true when given).

use crate::config::TaskConfig;
use crate::data::Observation;
use crate::error::EvalError;
use crate::predicate::{evaluate, State};

/// The applied-constraint set (sorted ids) of every frame, replayed from the triggered ones.
pub fn applied_sets(cfg: &TaskConfig, obs: &[Observation]) -> Result<Vec<Vec<u32>>, EvalError> {
    let mut prev: Vec<u32> = Vec::new();
    let mut out = Vec::with_capacity(obs.len());
    for o in obs {
        let state = State::from_observation(o);
        let mut applied = Vec::with_capacity(prev.len() + o.triggered.len());
        for &id in &prev {
            if evaluate(cfg, id, &state)? {
                applied.push(id);
            }
        }
        for &id in &o.triggered {
            if !prev.contains(&id) && !applied.contains(&id) {
                applied.push(id);
            }
        }
        applied.sort_unstable();
        prev = applied.clone();
        out.push(applied);
    }
    Ok(out)
}

/// A frame whose recorded applied set differs from the replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    pub frame: usize,
    pub recorded: Vec<u32>,
    pub replayed: Vec<u32>,
}

/// Frames whose recorded `applied_constraints` differ from the replay.
pub fn mismatches(cfg: &TaskConfig, obs: &[Observation]) -> Result<Vec<Mismatch>, EvalError> {
    Ok(applied_sets(cfg, obs)?
        .into_iter()
        .enumerate()
        .filter(|(i, s)| obs[*i].applied != *s)
        .map(|(frame, replayed)| Mismatch {
            frame,
            recorded: obs[frame].applied.clone(),
            replayed,
        })
        .collect())
}
