//! Keyframe labeling of aligned demonstrations (the 2018 CC-LfD scheme, reproduced from its
//! labeled outputs):
//!
//! - the sequence of applied-constraint sets along an aligned demonstration gives its constraint
//!   transitions; every demonstration must show the same sequence;
//! - each aligned demonstration is cut into groups: a regular group before the first transition,
//!   then for each transition a transition group (the window of `transition_window + 1` frames
//!   centred on the first frame of the new set; the frames before it also stay in the preceding
//!   regular group, the centre frame is not in the next one) and the regular group after it;
//! - the number of keyframes of a group is the mean group length over the demonstrations
//!   (integer division) divided by `divisor` (at least 1);
//! - a group's frame indices are split into that many nearly equal chunks (the first ones one
//!   frame longer), and each chunk's keyframe is the window of `regular_window + 1` frames
//!   (`ct_window + 1` in a transition group) centred on its middle, shrunk at the edges; the
//!   other frames of the chunk belong to no keyframe;
//! - the frames of a constraint-transition keyframe take the applied set of the last frame of
//!   their transition group (the set being entered).

use serde::{Deserialize, Serialize};

use crate::data::KeyframeType;
use crate::error::LearnError;

/// Labeling parameters (2018 values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LabelParams {
    /// Group length per regular keyframe [20].
    pub divisor: usize,
    /// Window of a regular keyframe: `regular_window + 1` frames [10].
    pub regular_window: usize,
    /// Window of a constraint-transition group: `transition_window + 1` frames [6].
    pub transition_window: usize,
    /// Window of a constraint-transition keyframe: `ct_window + 1` frames [4].
    pub ct_window: usize,
}

impl Default for LabelParams {
    fn default() -> Self {
        LabelParams {
            divisor: 20,
            regular_window: 10,
            transition_window: 6,
            ct_window: 4,
        }
    }
}

/// One frame of a labeled demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct LabeledFrame {
    /// Index of the original observation.
    pub frame: usize,
    pub applied: Vec<u32>,
    pub keyframe: Option<(u32, KeyframeType)>,
}

/// The constraint transitions along one aligned sequence: the sets entered, in order.
pub fn transitions(applied: &[&[u32]]) -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    let mut curr: &[u32] = &[];
    for a in applied {
        if *a != curr {
            out.push(a.to_vec());
            curr = a;
        }
    }
    out
}

/// The window of up to `window + 1` items centred on `centre` (shrunk symmetrically at the edges).
fn window<T: Clone>(seq: &[T], centre: usize, window: usize) -> Vec<T> {
    for spread in (0..=window / 2).rev() {
        if centre >= spread && centre + spread < seq.len() {
            return seq[centre - spread..=centre + spread].to_vec();
        }
    }
    Vec::new()
}

type Frame = (usize, Vec<u32>);

fn groups(seq: &[Frame], n_transitions: usize, params: &LabelParams) -> Vec<Vec<Frame>> {
    let mut groups: Vec<Vec<Frame>> = vec![Vec::new(); 2 * n_transitions + 1];
    let mut counter = 0;
    let mut curr: Vec<u32> = Vec::new();
    for (idx, f) in seq.iter().enumerate() {
        if f.1 != curr {
            counter += 1;
            groups[counter].extend(window(seq, idx, params.transition_window));
            curr = f.1.clone();
            counter += 1;
        } else {
            groups[counter].push(f.clone());
        }
    }
    groups
}

/// Splits `0..len` into `n` chunks like numpy's `array_split`.
fn array_split(len: usize, n: usize) -> Vec<std::ops::Range<usize>> {
    let (q, r) = (len / n, len % n);
    let mut out = Vec::with_capacity(n);
    let mut start = 0;
    for k in 0..n {
        let size = q + usize::from(k < r);
        out.push(start..start + size);
        start += size;
    }
    out
}

/// Labels every aligned demonstration (`(original frame, applied set)` per aligned frame).
/// `names` name the demonstrations in errors.
pub fn label(
    aligned: &[Vec<Frame>],
    names: &[String],
    params: &LabelParams,
) -> Result<Vec<Vec<LabeledFrame>>, LearnError> {
    let first = aligned.first().ok_or(LearnError::NoDemos)?;
    let expected = transitions(&first.iter().map(|f| f.1.as_slice()).collect::<Vec<_>>());
    for (d, seq) in aligned.iter().enumerate() {
        let found = transitions(&seq.iter().map(|f| f.1.as_slice()).collect::<Vec<_>>());
        if found != expected {
            return Err(LearnError::TransitionMismatch {
                demo: names.get(d).cloned().unwrap_or_default(),
                expected,
                found,
            });
        }
    }
    let all: Vec<Vec<Vec<Frame>>> = aligned
        .iter()
        .map(|s| groups(s, expected.len(), params))
        .collect();
    let n_groups = 2 * expected.len() + 1;
    let counts: Vec<usize> = (0..n_groups)
        .map(|g| {
            let mean = all.iter().map(|gs| gs[g].len()).sum::<usize>() / all.len();
            (mean / params.divisor.max(1)).max(1)
        })
        .collect();
    let mut out = Vec::with_capacity(all.len());
    for gs in &all {
        let mut id = 0u32;
        let mut frames = Vec::new();
        for (g, group) in gs.iter().enumerate() {
            let (kind, w) = if g % 2 == 0 {
                (KeyframeType::Regular, params.regular_window)
            } else {
                (KeyframeType::ConstraintTransition, params.ct_window)
            };
            let entered = group.last().map(|f| f.1.clone()).unwrap_or_default();
            for chunk in array_split(group.len(), counts[g]) {
                id += 1;
                let idx: Vec<usize> = chunk.clone().collect();
                let picked = window(&idx, idx.len() / 2, w);
                for i in chunk {
                    let (frame, applied) = group[i].clone();
                    let keyed = picked.contains(&i);
                    let applied = if keyed && kind == KeyframeType::ConstraintTransition {
                        entered.clone()
                    } else {
                        applied
                    };
                    frames.push(LabeledFrame {
                        frame,
                        applied,
                        keyframe: keyed.then_some((id, kind)),
                    });
                }
            }
        }
        out.push(frames);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_split_matches_numpy() {
        assert_eq!(array_split(936, 46)[0], 0..21);
        assert_eq!(array_split(936, 46)[16], 336..356);
        assert_eq!(array_split(5, 3), vec![0..2, 2..4, 4..5]);
    }

    #[test]
    fn window_shrinks_at_the_edges() {
        let s: Vec<usize> = (0..10).collect();
        assert_eq!(window(&s, 5, 4), vec![3, 4, 5, 6, 7]);
        assert_eq!(window(&s, 1, 4), vec![0, 1, 2]);
        assert_eq!(window(&s, 0, 4), vec![0]);
    }

    #[test]
    fn one_transition_gives_regular_ct_regular() {
        // 60 frames without constraints, then 60 with constraint 2.
        let seq: Vec<Frame> = (0..120)
            .map(|i| (i, if i < 60 { vec![] } else { vec![2] }))
            .collect();
        let l = label(&[seq], &["d".into()], &LabelParams::default()).unwrap();
        let ids: Vec<(u32, KeyframeType)> = {
            let mut v: Vec<_> = l[0].iter().filter_map(|f| f.keyframe).collect();
            v.dedup();
            v
        };
        // group 0: 60 frames -> 3 keyframes; transition window 7 frames -> 1; group 2: 59 -> 2.
        assert_eq!(ids.len(), 6);
        assert_eq!(ids[3], (4, KeyframeType::ConstraintTransition));
        // 3 frames duplicated by the transition window (57..59), frame 60 only in the window.
        assert_eq!(l[0].len(), 120 + 6);
        let ct: Vec<&LabeledFrame> = l[0]
            .iter()
            .filter(|f| {
                f.keyframe
                    .is_some_and(|k| k.1 == KeyframeType::ConstraintTransition)
            })
            .collect();
        assert_eq!(
            ct.iter().map(|f| f.frame).collect::<Vec<_>>(),
            vec![58, 59, 60, 61, 62]
        );
        assert!(ct.iter().all(|f| f.applied == vec![2]));
    }

    #[test]
    fn differing_transition_sequences_are_refused() {
        let a: Vec<Frame> = (0..40)
            .map(|i| (i, if i < 20 { vec![] } else { vec![2] }))
            .collect();
        let b: Vec<Frame> = (0..40).map(|i| (i, vec![])).collect();
        let e = label(&[a, b], &["a".into(), "b".into()], &LabelParams::default()).unwrap_err();
        assert!(
            matches!(e, LearnError::TransitionMismatch { ref demo, .. } if demo == "b"),
            "{e}"
        );
    }
}
