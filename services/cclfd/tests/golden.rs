#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Golden checks against the real Sawyer recordings (trimmed copy in tests/data, see its LICENCE.md).

use std::path::{Path, PathBuf};

use apprentice_cclfd::propagate::mismatches;
use apprentice_cclfd::Demonstration;

fn data(task: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(task)
}

#[test]
fn replaying_triggered_constraints_reproduces_every_recorded_applied_set() {
    let mut frames = 0;
    let mut annotated = 0;
    for (task, file) in [
        ("cup_pour_repair", "constrained_demonstration.json"),
        ("place_atop_repair", "constrained_repair.json"),
    ] {
        let cfg = apprentice_cclfd::config::load(&data(task).join("config.json")).unwrap();
        let demo = Demonstration::load(&data(task).join("raw").join(file)).unwrap();
        let bad = mismatches(&cfg, &demo.observations).unwrap();
        assert!(
            bad.is_empty(),
            "{task}: {} mismatches, first {:?}",
            bad.len(),
            bad.first()
        );
        frames += demo.observations.len();
        annotated += demo
            .observations
            .iter()
            .filter(|o| !o.applied.is_empty())
            .count();
    }
    assert_eq!(frames, 1444 + 634);
    eprintln!("{frames} frames, {annotated} with constraints applied, 0 mismatches");
    assert_eq!(annotated, 1220);
    // The held-out gold example: three annotated placement demonstrations.
    let cfg =
        apprentice_cclfd::config::load(&data("place_atop_repair").join("config.json")).unwrap();
    let gold =
        Demonstration::load_dir(&data("place_atop_repair").join("gold_example/raw")).unwrap();
    let mut gold_annotated = 0;
    for demo in &gold {
        let bad = mismatches(&cfg, &demo.observations).unwrap();
        assert!(
            bad.is_empty(),
            "{}: {} mismatches, first {:?}",
            demo.name,
            bad.len(),
            bad.first()
        );
        gold_annotated += demo
            .observations
            .iter()
            .filter(|o| !o.applied.is_empty())
            .count();
    }
    let gold_frames: usize = gold.iter().map(|d| d.observations.len()).sum();
    eprintln!("gold example: {gold_frames} frames, {gold_annotated} with constraints applied, 0 mismatches");
    assert_eq!((gold_frames, gold_annotated), (2809, 869));
}

mod labeled {
    use super::*;
    use apprentice_cclfd::keyframe::LabelParams;
    use apprentice_cclfd::model::label_demos;
    use apprentice_cclfd::KeyframeType;
    use serde_json::Value;

    pub struct Summary {
        pub keyframes: usize,
        pub ct_frames: usize,
    }

    /// Keyframe count and constraint-transition frames of one labeled demonstration.
    pub fn summarise(frames: &[(Option<(u32, KeyframeType)>, usize)]) -> Summary {
        let mut ids: Vec<u32> = frames.iter().filter_map(|f| f.0.map(|k| k.0)).collect();
        ids.dedup();
        Summary {
            keyframes: ids.len(),
            ct_frames: frames
                .iter()
                .filter(|f| {
                    f.0.is_some_and(|k| k.1 == KeyframeType::ConstraintTransition)
                })
                .count(),
        }
    }

    pub fn run(task: &str, set: &str) -> Vec<(String, Summary, Summary, usize, usize)> {
        let dir = data(task);
        let cfg = apprentice_cclfd::config::load(&dir.join("config.json")).unwrap();
        let summary: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("labeled_summary.json")).unwrap(),
        )
        .unwrap();
        let files: Vec<String> = summary[set]["raw"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        let demos: Vec<Demonstration> = files
            .iter()
            .map(|f| Demonstration::load(&dir.join("raw").join(f)).unwrap())
            .collect();
        let l = label_demos(&cfg, &demos, &LabelParams::default()).unwrap();
        let mut out = Vec::new();
        for entry in summary[set]["labeled"].as_array().unwrap() {
            let raw = entry["raw"].as_str().unwrap();
            let d = files.iter().position(|f| f == raw).unwrap();
            let ours: Vec<(Option<(u32, KeyframeType)>, usize)> =
                l.labeled[d].iter().map(|f| (f.keyframe, 0)).collect();
            let mut theirs_ids = 0;
            let mut theirs_ct = 0;
            for k in entry["keyframes"].as_array().unwrap() {
                theirs_ids += 1;
                if k["type"] == "constraint_transition" {
                    theirs_ct += k["frames"].as_u64().unwrap() as usize;
                }
            }
            out.push((
                raw.to_string(),
                summarise(&ours),
                Summary {
                    keyframes: theirs_ids,
                    ct_frames: theirs_ct,
                },
                l.labeled[d].len(),
                entry["frames"].as_u64().unwrap() as usize,
            ));
        }
        out
    }
}

#[test]
fn keyframe_counts_and_types_match_the_labeled_files() {
    let mut bad = Vec::new();
    for (task, set, kf, ct) in [
        ("cup_pour_repair", "broken", 46, 0),
        ("cup_pour_repair", "constraint_repaired", 61, 20),
        ("place_atop_repair", "broken", 33, 0),
        ("place_atop_repair", "constraint_repaired", 35, 15),
    ] {
        let _ = &mut bad;
        for (raw, ours, theirs, n_ours, n_theirs) in labeled::run(task, set) {
            eprintln!(
                "{task}/{set}/{raw}: ours {} keyframes, {} CT frames, {n_ours} labeled frames; 2018 {} keyframes, {} CT frames, {n_theirs} frames",
                ours.keyframes, ours.ct_frames, theirs.keyframes, theirs.ct_frames
            );
            assert_eq!((theirs.keyframes, theirs.ct_frames), (kf, ct));
            if (ours.keyframes, ours.ct_frames) != (kf, ct) {
                bad.push(format!("{task}/{set}/{raw}"));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}

/// `(keyframe id, type, frames, applied set of its first frame)`.
type Segment = (u32, String, usize, Vec<u32>);
type Labeled = (Option<(u32, apprentice_cclfd::KeyframeType)>, Vec<u32>);

/// Every keyframe of a labeled demonstration, in order.
fn segments(frames: &[Labeled]) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    let mut prev = None;
    for (k, applied) in frames {
        match k {
            Some((id, ty)) if prev == Some((*id, *ty)) => {
                if let Some(last) = out.last_mut() {
                    last.2 += 1;
                }
            }
            Some((id, ty)) => out.push((*id, ty.as_str().to_string(), 1, applied.clone())),
            None => {}
        }
        prev = *k;
    }
    out
}

/// Labels the raw demonstrations of `set` and compares every keyframe, and every labeled frame
/// where the summary has them, with the 2018 labels: (keyframes, frames) compared.
fn compare_with_2018(dir: &Path, raw_dir: &Path, summary: &Path, set: &str) -> (usize, usize) {
    use apprentice_cclfd::keyframe::LabelParams;
    use apprentice_cclfd::model::label_demos;
    let cfg = apprentice_cclfd::config::load(&dir.join("config.json")).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap();
    let files: Vec<&str> = summary[set]["raw"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let demos: Vec<Demonstration> = files
        .iter()
        .map(|f| Demonstration::load(&raw_dir.join(f)).unwrap())
        .collect();
    let l = label_demos(&cfg, &demos, &LabelParams::default()).unwrap();
    let (mut keyframes, mut frames_checked) = (0, 0);
    for entry in summary[set]["labeled"].as_array().unwrap() {
        let raw = entry["raw"].as_str().unwrap();
        let d = files.iter().position(|f| *f == raw).unwrap();
        let ours: Vec<_> = l.labeled[d]
            .iter()
            .map(|f| (f.keyframe, f.applied.clone()))
            .collect();
        let theirs: Vec<Segment> = entry["keyframes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| {
                (
                    k["id"].as_u64().unwrap() as u32,
                    k["type"].as_str().unwrap().to_string(),
                    k["frames"].as_u64().unwrap() as usize,
                    k["applied"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_u64().unwrap() as u32)
                        .collect(),
                )
            })
            .collect();
        assert_eq!(segments(&ours), theirs, "{}/{set}/{raw}", dir.display());
        keyframes += theirs.len();
        if let Some(ta) = entry.get("time_applied") {
            let ta = ta.as_array().unwrap();
            assert_eq!(ta.len(), l.labeled[d].len());
            for (k, (f, t)) in l.labeled[d].iter().zip(ta).enumerate() {
                let time = demos[d].observations[f.frame].time;
                let applied: Vec<u32> = t[1]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap() as u32)
                    .collect();
                assert_eq!(
                    (time, &f.applied),
                    (t[0].as_f64().unwrap(), &applied),
                    "{set}/{raw} labeled frame {k}"
                );
                frames_checked += 1;
            }
        }
    }
    (keyframes, frames_checked)
}

#[test]
fn every_keyframe_and_every_labeled_applied_set_matches_the_2018_labels() {
    let (mut keyframes, mut frames_checked) = (0, 0);
    for task in ["cup_pour_repair", "place_atop_repair"] {
        let dir = data(task);
        for set in ["broken", "constraint_repaired"] {
            let (k, f) = compare_with_2018(
                &dir,
                &dir.join("raw"),
                &dir.join("labeled_summary.json"),
                set,
            );
            keyframes += k;
            frames_checked += f;
        }
    }
    eprintln!("{keyframes} keyframes and {frames_checked} labeled frames of the constrained demonstrations identical to the 2018 labels");
    assert_eq!(keyframes, 3 * 46 + 4 * 61 + 3 * 33 + 4 * 35);
    assert_eq!(frames_checked, 1498 + 726);
}

/// Recordings not used while writing the pipeline (checked once it matched the repair sets): the
/// placement `gold_example`, 3 demonstrations all annotated.
#[test]
fn the_held_out_gold_example_matches_the_2018_labels_too() {
    let dir = data("place_atop_repair");
    let gold = dir.join("gold_example");
    let (k, f) = compare_with_2018(
        &dir,
        &gold.join("raw"),
        &gold.join("labeled_summary.json"),
        "gold_example",
    );
    assert_eq!((k, f), (3 * 57, 1227 + 1000 + 1227));
}
