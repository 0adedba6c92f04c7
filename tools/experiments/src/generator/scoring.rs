//! Scoring a learned KB entry against its generating spec and a learned task model against its
//! task's truth (what `apprentice kb score` prints and the learner's tests assert).

use serde::{Deserialize, Serialize};

use super::specs::{EntrySpec, MatchTruth, TaskTruth};
use apprentice_contract::clearn::{KbEntry, TaskModel};
use apprentice_contract::constraints::{Constraint, Interval};

/// Per-keyframe comparison of a learned entry with its spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntryScore {
    pub entry: String,
    pub keyframe_count_ok: bool,
    /// Effector-keyframes whose learned CAD lock set equals the truth / total.
    pub locks_ok: usize,
    /// Effector-keyframes with the right TSR-vs-pose-target decision.
    pub tsr_decision_ok: usize,
    /// Position dimensions (3 per effector-keyframe) whose learned bounds contain the true interval.
    pub region_dims_contained: usize,
    pub region_dims_total: usize,
    /// Sum over free dimensions of learned width / true width, and their count.
    pub free_width_ratio_sum: f64,
    pub free_dims: usize,
    /// Move-in-line decisions that match the truth.
    pub line_ok: usize,
    pub total: usize,
    pub problems: Vec<String>,
}

impl EntryScore {
    /// Structure right: keyframe count, every CAD lock set, TSR-vs-pose decision and move-in-line.
    pub fn structure_ok(&self) -> bool {
        self.keyframe_count_ok
            && self.locks_ok == self.total
            && self.tsr_decision_ok == self.total
            && self.line_ok == self.total
    }
}

/// Position constraint's box (absolute, goal frame) of a learned effector.
fn learned_box(c: &[Constraint]) -> Option<[Interval; 3]> {
    c.iter().find_map(|c| match c {
        Constraint::Tsr(t) => {
            let o = t.origin.translation();
            Some([0, 1, 2].map(|i| Interval {
                lo: o[i] + t.position_bounds_m[i].lo,
                hi: o[i] + t.position_bounds_m[i].hi,
            }))
        }
        Constraint::PoseTarget(p) => {
            let o = p.pose.translation();
            let r = p.position_tolerance_m;
            Some([0, 1, 2].map(|i| Interval {
                lo: o[i] - r,
                hi: o[i] + r,
            }))
        }
        Constraint::AxisLock(_) => None,
    })
}

pub fn score_entry(entry: &KbEntry, spec: &EntrySpec) -> EntryScore {
    let mut s = EntryScore {
        entry: spec.key(),
        keyframe_count_ok: entry.keyframes.len() == spec.keyframes.len(),
        locks_ok: 0,
        tsr_decision_ok: 0,
        region_dims_contained: 0,
        region_dims_total: 0,
        free_width_ratio_sum: 0.0,
        free_dims: 0,
        line_ok: 0,
        total: spec.keyframes.iter().map(Vec::len).sum(),
        problems: Vec::new(),
    };
    for (k, slots) in spec.keyframes.iter().enumerate() {
        for (slot, es) in slots.iter().enumerate() {
            let Some(le) = entry.keyframes.get(k).and_then(|kf| kf.effectors.get(slot)) else {
                s.problems
                    .push(format!("keyframe {k} slot {slot}: missing"));
                continue;
            };
            let mut want = es.locks();
            want.sort();
            let mut got: Vec<_> = le
                .constraints
                .iter()
                .filter_map(|c| {
                    if let Constraint::AxisLock(a) = c {
                        Some(a.key())
                    } else {
                        None
                    }
                })
                .collect();
            got.sort();
            if want == got {
                s.locks_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: locks {got:?}, truth {want:?}"
                ));
            }
            let want_tsr = es.free_position_m.iter().any(|f| *f > 0.0);
            let got_tsr = le
                .constraints
                .iter()
                .any(|c| matches!(c, Constraint::Tsr(_)));
            if want_tsr == got_tsr {
                s.tsr_decision_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: tsr {got_tsr}, truth {want_tsr}"
                ));
            }
            let truth = es.region();
            s.region_dims_total += 3;
            if let Some(b) = learned_box(&le.constraints) {
                for i in 0..3 {
                    if b[i].contains(&truth[i]) {
                        s.region_dims_contained += 1;
                    } else {
                        s.problems.push(format!(
                            "keyframe {k} slot {slot} axis {i}: [{:.3}, {:.3}] misses truth [{:.3}, {:.3}]",
                            b[i].lo, b[i].hi, truth[i].lo, truth[i].hi
                        ));
                    }
                    if es.free_position_m[i] > 0.0 {
                        s.free_dims += 1;
                        s.free_width_ratio_sum += (b[i].hi - b[i].lo) / (truth[i].hi - truth[i].lo);
                    }
                }
            }
            let want_line = spec.line_truth(k, slot);
            if want_line == le.move_in_line.is_some() {
                s.line_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: move-in-line {}, truth {want_line}",
                    !want_line
                ));
            }
        }
    }
    s
}

/// Comparison of a learned task model with its truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskScore {
    pub task: String,
    pub matches_ok: bool,
    pub lines_ok: bool,
    pub problems: Vec<String>,
}

pub fn score_task(model: &TaskModel, truth: &TaskTruth) -> TaskScore {
    let got: Vec<MatchTruth> = model
        .matches
        .iter()
        .map(|m| MatchTruth {
            entry: m.entry.clone(),
            roles: m.roles.clone(),
            first_keyframe: m.first_keyframe,
            last_keyframe: m.last_keyframe,
        })
        .collect();
    let mut lines = model.move_in_line_steps();
    lines.sort();
    let mut want_lines = truth.move_in_line.clone();
    want_lines.sort();
    let mut problems = Vec::new();
    if got != truth.matches {
        problems.push(format!("matches {got:?}, truth {:?}", truth.matches));
    }
    if lines != want_lines {
        problems.push(format!("move-in-line {lines:?}, truth {want_lines:?}"));
    }
    TaskScore {
        task: truth.task.clone(),
        matches_ok: got == truth.matches,
        lines_ok: lines == want_lines,
        problems,
    }
}
