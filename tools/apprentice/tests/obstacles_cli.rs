#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice demo --obstacles`: the extraction in its obstacle scene (a wall across the right
//! hand's reach) succeeds with the collision term, the simulator's collision check on, and fails
//! without the term, the check naming the wall.

use std::process::Command;

/// One extraction trial in the obstacle scene; the trial's JSON record.
fn trial(term: &str, out: &std::path::Path) -> serde_json::Value {
    let run = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args([
            "demo",
            "--task",
            "2",
            "--trials",
            "1",
            "--tracking-error",
            "none",
        ])
        .args(["--obstacles", "--collision-check", term, "--json", "--out"])
        .arg(out)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{term}: {stderr}");
    let d: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(d["obstacles"], true);
    assert_eq!(d["collision_term"], term == "--collision");
    let task = &d["tasks"][0];
    assert_eq!(task["name"], "extract");
    task["trial_results"][0].clone()
}

#[test]
fn the_obstacle_scene_needs_the_collision_term() {
    let dir = std::env::temp_dir().join(format!("apprentice-obstacles-{}", std::process::id()));
    let with = trial("--collision", &dir);
    assert_eq!(with["planned"], true, "{with}");
    assert_eq!(with["success"], true, "{with}");
    assert_eq!(with["failed"], serde_json::Value::Null, "{with}");
    let collision = with["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "collision")
        .expect("the collision check ran");
    assert_eq!(collision["ok"], true, "{with}");

    let without = trial("--no-collision", &dir);
    assert_eq!(without["planned"], true, "{without}");
    assert_eq!(without["success"], false, "{without}");
    let failed = without["failed"].as_str().unwrap();
    assert!(
        failed.starts_with("collision: right_gripper") && failed.contains(" / wall ("),
        "{failed}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_task_without_an_obstacle_scene_is_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("apprentice-no-obstacle-{}", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args([
            "demo",
            "--task",
            "4",
            "--trials",
            "1",
            "--obstacles",
            "--out",
        ])
        .arg(&dir)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains(
            "--obstacles: task 4 tray has no obstacle scene: scene 'tray_obstacle' not found"
        ),
        "{stderr}"
    );
    assert!(!stderr.contains("learned the KB"), "{stderr}");
    assert!(!dir.exists(), "wrote {}", dir.display());
}
