#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice demo --obstacles`: the extraction in its obstacle scene (a wall across the right
//! hand's reach) and the tray in its (a post where the left elbow swings out) succeed with the
//! collision term, the simulator's collision check on, and fail without the term, the check naming
//! the wall or the post.

use std::process::Command;

/// Trial `first` of task `task` (`2` extract, `4` tray) in the obstacle scene; the trial's JSON
/// record.
fn trial(task: &str, first: &str, term: &str, out: &std::path::Path) -> serde_json::Value {
    let run = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args([
            "demo",
            "--task",
            task,
            "--first-trial",
            first,
            "--trials",
            "1",
        ])
        .args(["--tracking-error", "none"])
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
    let t = &d["tasks"][0];
    let name = if task == "2" { "extract" } else { "tray" };
    assert_eq!(t["name"], name);
    t["trial_results"][0].clone()
}

/// With the term the trial succeeds and the collision check ran and held.
fn assert_clean(with: &serde_json::Value) {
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
}

#[test]
fn the_obstacle_scene_needs_the_collision_term() {
    let dir = std::env::temp_dir().join(format!("apprentice-obstacles-{}", std::process::id()));
    let with = trial("2", "1", "--collision", &dir);
    assert_clean(&with);

    let without = trial("2", "1", "--no-collision", &dir);
    assert_eq!(without["planned"], true, "{without}");
    assert_eq!(without["success"], false, "{without}");
    let failed = without["failed"].as_str().unwrap();
    assert!(
        failed.starts_with("collision: right_gripper") && failed.contains(" / wall ("),
        "{failed}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Trial 2 of the tray (the first collision is on the post in that trial; in others the left
/// finger touches the tray's edge first): with the term it succeeds; without it the left elbow
/// (iiwa link 4) goes through the post, 99.2 mm deep.
#[test]
fn the_tray_obstacle_scene_needs_the_collision_term() {
    let dir = std::env::temp_dir().join(format!("apprentice-tray-obstacle-{}", std::process::id()));
    assert_clean(&trial("4", "2", "--collision", &dir));
    let without = trial("4", "2", "--no-collision", &dir);
    assert_eq!(without["planned"], true, "{without}");
    assert_eq!(without["success"], false, "{without}");
    let failed = without["failed"].as_str().unwrap();
    assert!(
        failed.starts_with("collision: left_iiwa_link_4 / post (")
            && failed.contains("deepest left_iiwa_link_4 / post, 99.2 mm"),
        "{failed}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A scene directory with the tray's scene and no `tray_obstacle.toml`: `--task 4 --obstacles`
/// is refused by name, before anything is learned or written.
#[test]
fn a_task_without_an_obstacle_scene_is_refused_by_name() {
    let base = std::env::temp_dir().join(format!("apprentice-no-obstacle-{}", std::process::id()));
    let scenes = base.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    let shipped = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../services/sim/scenes/tray.toml"
    );
    std::fs::copy(shipped, scenes.join("tray.toml")).unwrap();
    let out = base.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args(["demo", "--task", "4", "--trials", "1", "--obstacles"])
        .arg("--scene-dir")
        .arg(&scenes)
        .arg("--out")
        .arg(&out)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    let want = format!(
        "--obstacles: task 4 tray has no obstacle scene: {} does not exist",
        scenes.join("tray_obstacle.toml").display()
    );
    assert!(stderr.contains(&want), "{stderr}");
    assert!(!stderr.contains("learned the KB"), "{stderr}");
    assert!(!out.exists(), "wrote {}", out.display());
    std::fs::remove_dir_all(&base).unwrap();
}
