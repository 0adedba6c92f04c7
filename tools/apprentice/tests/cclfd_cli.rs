#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice cclfd learn / sample` end to end on the recordings copied into apprentice-cclfd's
//! test data (MIT, see services/cclfd/tests/data/LICENCE.md).

use std::path::{Path, PathBuf};
use std::process::Command;

fn apprentice(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

fn data(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../services/cclfd/tests/data")
        .join(rel)
        .to_string_lossy()
        .into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("apprentice-cclfd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `apprentice cclfd learn` on the copied placement recordings into a temporary `name`: the
/// model's path and what learn printed on stderr.
fn learn_place(name: &str) -> (PathBuf, String) {
    let model = tmp(name);
    let (code, _, stderr) = apprentice(&[
        "cclfd",
        "learn",
        "--demos",
        &data("place_atop_repair/raw"),
        "--config",
        &data("place_atop_repair/config.json"),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    (model, stderr)
}

#[test]
fn learn_then_sample_prints_the_waypoint_sequence() {
    let (model, stderr) = learn_place("place.json");
    assert!(
        stderr.contains(
            "place_atop_repair: 4 demonstrations, 35 keyframes (3 constraint-transition)"
        ),
        "{stderr}"
    );
    let (code, stdout, stderr) = apprentice(&[
        "cclfd",
        "sample",
        model.to_str().unwrap(),
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let wps = v["waypoints"].as_array().unwrap();
    assert!(wps.len() >= 4, "{v}");
    for w in wps {
        assert_eq!(w["q"].as_array().unwrap().len(), 7);
        assert!(w["log_likelihood"].as_f64().unwrap().is_finite());
        assert!(["regular", "constraint_transition"].contains(&w["type"].as_str().unwrap()));
    }
    let cts: Vec<u64> = wps
        .iter()
        .filter(|w| w["type"] == "constraint_transition")
        .map(|w| w["keyframe"].as_u64().unwrap())
        .collect();
    assert_eq!(cts, vec![4, 21, 28]);
    assert_eq!(v["failed"], serde_json::Value::Null);
    assert!(v["skipped"].is_array() && v["culled"].is_array());
    // The same seed prints the same sequence.
    let (_, again, _) = apprentice(&[
        "cclfd",
        "sample",
        model.to_str().unwrap(),
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(again, stdout);
}

#[test]
fn a_bad_config_is_reported_by_file_and_field() {
    let cfg = tmp("bad_config.json");
    let text = std::fs::read_to_string(data("cup_pour_repair/config.json")).unwrap();
    std::fs::write(&cfg, text.replace("\"axis\": \"x\"", "\"axis\": \"q\"")).unwrap();
    let (code, _, stderr) = apprentice(&[
        "cclfd",
        "learn",
        "--demos",
        &data("cup_pour_repair/raw"),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        tmp("never.json").to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1));
    assert!(
        stderr.contains("bad_config.json: field `constraints[1].init_args.axis`: unknown axis `q`"),
        "{stderr}"
    );
}

#[test]
fn repair_prints_the_conditions_as_json() {
    // The layout of the recordings (repairs/{broken,constraint_repaired}/raw), from the copied
    // data; without 28_repairs there are no hq conditions.
    let dir = tmp("pour_layout");
    for (sub, poor_only) in [("broken", true), ("constraint_repaired", false)] {
        let raw = dir.join("repairs").join(sub).join("raw");
        std::fs::create_dir_all(&raw).unwrap();
        for e in std::fs::read_dir(data("cup_pour_repair/raw")).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if !poor_only || name.starts_with("poor") {
                std::fs::copy(&p, raw.join(&name)).unwrap();
            }
        }
    }
    std::fs::copy(data("cup_pour_repair/config.json"), dir.join("config.json")).unwrap();
    let (code, stdout, stderr) = apprentice(&[
        "cclfd",
        "repair",
        "--task",
        "pour",
        "--trials",
        "2",
        "--seed",
        "5",
        "--data",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("no hq conditions"), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"task": "pour", "conditions": [
            {"condition": "broken", "trials": 2, "successes": 0},
            {"condition": "constrained", "trials": 2, "successes": 2},
        ]})
    );
}

#[test]
fn learn_takes_the_recorded_frame_and_refuses_an_unknown_one() {
    let model = tmp("tip.json");
    let args = |frame: &'static str| {
        vec![
            "cclfd".to_string(),
            "learn".into(),
            "--demos".into(),
            data("place_atop_repair/raw"),
            "--config".into(),
            data("place_atop_repair/config.json"),
            "--out".into(),
            model.to_string_lossy().into_owned(),
            "--frame".into(),
            frame.into(),
        ]
    };
    let run = |a: Vec<String>| apprentice(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let (code, _, stderr) = run(args("right_gripper_tip"));
    assert_eq!(code, Some(0), "{stderr}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(v["family"], "cclfd");
    assert_eq!(v["frame"], "right_gripper_tip");
    let (code, _, stderr) = run(args("right_gripper_nope"));
    assert_eq!(code, Some(1));
    assert!(
        stderr.contains("robot sawyer has no frame right_gripper_nope"),
        "{stderr}"
    );
}

#[test]
fn a_learned_model_goes_through_the_kb_store_unchanged() {
    let (model, _) = learn_place("kb-place.json");
    let store = tmp("kb-store");
    let _ = std::fs::remove_dir_all(&store);
    let (code, stdout, stderr) = apprentice(&[
        "kb",
        "import",
        "--store",
        store.to_str().unwrap(),
        model.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(stdout.trim(), "imported task place_atop_repair (cclfd)");
    let out = tmp("kb-export");
    let _ = std::fs::remove_dir_all(&out);
    let (code, _, stderr) = apprentice(&[
        "kb",
        "export",
        "--store",
        store.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    let exported = out.join("task/place_atop_repair.json");
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    assert_eq!(read(&exported), read(&model));
    // The exported model samples like the learned one.
    let sample = |p: &Path| {
        let (code, stdout, stderr) = apprentice(&[
            "cclfd",
            "sample",
            p.to_str().unwrap(),
            "--seed",
            "4",
            "--json",
        ]);
        assert_eq!(code, Some(0), "{stderr}");
        stdout
    };
    assert_eq!(sample(&exported), sample(&model));
}
