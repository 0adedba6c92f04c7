//! The CC-LfD pipeline from recordings to a keyframe model, and sampling of a waypoint sequence.

use crate::align::{align, Aligned};
use crate::config::TaskConfig;
use crate::data::Demonstration;
use crate::error::LearnError;
use crate::keyframe::{label, LabelParams, LabeledFrame};
use crate::propagate::applied_sets;

/// Demonstrations aligned and labeled with keyframes.
#[derive(Debug, Clone)]
pub struct Labeling {
    pub aligned: Aligned,
    /// Per input demonstration (input order).
    pub labeled: Vec<Vec<LabeledFrame>>,
}

/// Replays the triggered constraints of every demonstration, aligns them and labels keyframes.
pub fn label_demos(
    cfg: &TaskConfig,
    demos: &[Demonstration],
    params: &LabelParams,
) -> Result<Labeling, LearnError> {
    if demos.is_empty() {
        return Err(LearnError::NoDemos);
    }
    let applied = demos
        .iter()
        .map(|d| applied_sets(cfg, &d.observations))
        .collect::<Result<Vec<_>, _>>()?;
    let aligned = align(demos, applied);
    let seqs: Vec<Vec<(usize, Vec<u32>)>> = aligned
        .frames
        .iter()
        .enumerate()
        .map(|(d, fr)| {
            fr.iter()
                .map(|&i| (i, aligned.applied[d][i].clone()))
                .collect()
        })
        .collect();
    let names: Vec<String> = demos.iter().map(|d| d.name.clone()).collect();
    let labeled = label(&seqs, &names, params)?;
    Ok(Labeling { aligned, labeled })
}
