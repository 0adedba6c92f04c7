#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice robot ...` end to end: the binary's output for shipped robots.

use std::process::Command;

fn apprentice(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn robot_fk_json_prints_the_frame_pose() {
    // iiwa14 at q = 0: the flange is straight above the base at 0.36+0.42+0.4+0.126+0.045 m.
    let (ok, stdout, stderr) = apprentice(&[
        "robot",
        "fk",
        "iiwa14",
        "--frame",
        "iiwa_link_ee",
        "--q",
        "0,0,0,0,0,0,0",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["frame"], "iiwa_link_ee");
    assert_eq!(v["base"], "base"); // the URDF root link
    let p: Vec<f64> = serde_json::from_value(v["pose"]["position"].clone()).unwrap();
    let q = &v["pose"]["orientation"];
    assert_eq!(p.len(), 3);
    assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9, "{p:?}");
    assert!((p[2] - 1.306).abs() < 1e-9, "{p:?}");
    // x axis out of the flange, i.e. up: a -90 degree rotation about y, w = cos 45, y = -sin 45.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let c = |k: &str| q[k].as_f64().unwrap();
    assert!((c("w").abs() - s).abs() < 1e-9, "{q}");
    assert!((c("y").abs() - s).abs() < 1e-9, "{q}");
    assert!(c("x").abs() < 1e-9 && c("z").abs() < 1e-9, "{q}");
    assert!(c("w") * c("y") < 0.0, "{q}");
}

/// The quaternion convention round trip a user makes: the pose `robot fk --json` prints, pasted
/// into a plan request's target, is the pose the planned hand reaches (checked by fk again).
#[test]
fn a_pose_printed_by_fk_means_the_same_pose_as_a_plan_target() {
    let goal_q = "0.3,0.5,-0.2,-1.2,0.4,0.8,0.1";
    let fk = |q: &str| -> serde_json::Value {
        let (ok, stdout, stderr) = apprentice(&[
            "robot",
            "fk",
            "iiwa14",
            "--frame",
            "iiwa_link_ee",
            "--q",
            q,
            "--json",
        ]);
        assert!(ok, "{stderr}");
        serde_json::from_str::<serde_json::Value>(stdout.trim()).unwrap()["pose"].clone()
    };
    let target = fk(goal_q);
    let request = serde_json::json!({
        "robot": "iiwa14",
        "start": [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
        "effectors": [{
            "role": "flange",
            "ee_frame": "iiwa_link_ee",
            "goal": {"frame": {"kind": "world"}},
            "constraints": [{
                "type": "pose_target",
                "pose": target,
                "position_tolerance_m": 0.0,
                "orientation_tolerance_rad": 0.0
            }],
            "nominal_world": target,
            "gripper": "open",
            "hold": false
        }]
    });
    let dir = std::env::temp_dir().join(format!("apprentice-fk-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("request.json");
    std::fs::write(&file, request.to_string()).unwrap();
    let (ok, stdout, stderr) = apprentice(&[
        "plan",
        "--robot",
        "iiwa14",
        "--request",
        file.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let plan: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(plan["status"]["kind"], "solved", "{stdout}");
    let last: Vec<f64> =
        serde_json::from_value(plan["q"].as_array().unwrap().last().unwrap().clone()).unwrap();
    let reached = fk(&last
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(","));
    let pos = |p: &serde_json::Value| -> Vec<f64> {
        serde_json::from_value(p["position"].clone()).unwrap()
    };
    let err: f64 = pos(&reached)
        .iter()
        .zip(pos(&target))
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 1e-6, "reached {reached} for target {target}");
    // Same rotation: |<q_reached, q_target>| = 1 (either sign of the quaternion).
    let dot: f64 = ["w", "x", "y", "z"]
        .iter()
        .map(|k| {
            reached["orientation"][k].as_f64().unwrap() * target["orientation"][k].as_f64().unwrap()
        })
        .sum();
    assert!(
        (dot.abs() - 1.0).abs() < 1e-9,
        "reached {reached} for target {target}"
    );
    // The same request with the quaternion as an array is refused, not read in another order.
    let mut bad = request.clone();
    let o = &target["orientation"];
    bad["effectors"][0]["constraints"][0]["pose"]["orientation"] =
        serde_json::json!([o["x"], o["y"], o["z"], o["w"]]);
    std::fs::write(&file, bad.to_string()).unwrap();
    let (ok, _, stderr) = apprentice(&[
        "plan",
        "--robot",
        "iiwa14",
        "--request",
        file.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("ambiguous"), "{stderr}");
}

#[test]
fn robot_fk_accepts_the_frame_chain_and_negative_values() {
    // Sawyer has 8 coordinates; 7 values are taken as the right_hand chain (the arm).
    let (ok, stdout, stderr) = apprentice(&[
        "robot",
        "fk",
        "sawyer",
        "--frame",
        "right_hand",
        "--q",
        "-0.1762333984375,0.863044921875,-0.9801630859375,-0.6606630859375,0.427078125,-0.322587890625,-1.1951962890625",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let p: Vec<f64> = serde_json::from_value(v["pose"]["position"].clone()).unwrap();
    // The recorded right_hand position of that CC-LfD frame, to within 4 mm.
    let recorded = [0.8562977, 0.3458846, -0.0832417];
    let err: f64 = p
        .iter()
        .zip(recorded)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 4e-3, "{p:?}");
}

#[test]
fn robot_show_and_errors() {
    let (ok, stdout, _) = apprentice(&["robot", "show", "atlas"]);
    assert!(ok);
    assert!(stdout.contains("coordinates: 36"), "{stdout}");
    assert!(stdout.contains("left_foot: frame l_foot_sole"), "{stdout}");
    let (ok, _, stderr) = apprentice(&["robot", "fk", "iiwa14", "--frame", "nope"]);
    assert!(!ok);
    assert!(stderr.contains("no frame `nope`"), "{stderr}");
    let (ok, _, stderr) = apprentice(&[
        "robot",
        "fk",
        "iiwa14",
        "--frame",
        "iiwa_link_ee",
        "--q",
        "1,2",
    ]);
    assert!(!ok);
    assert!(stderr.contains("--q has 2 values, expected 7"), "{stderr}");
    let (ok, stdout, _) = apprentice(&["robot", "list"]);
    assert!(ok);
    assert_eq!(
        stdout
            .lines()
            .filter(|l| ["atlas", "dual_arm", "iiwa14", "sawyer"].contains(l))
            .count(),
        4
    );
}

/// A copy of the binary run from elsewhere finds no robots by itself, says where it looked and
/// how to point it at them; `--robots-dir` and `APPRENTICE_ROBOTS_DIR` (a `:` list) find them;
/// a directory in the list that does not exist is reported; `robot list` marks a robot whose
/// config does not load, with the reason.
#[test]
fn robots_are_found_at_run_time_not_at_a_compiled_path() {
    let tmp = std::env::temp_dir().join(format!("apprentice-robots-dir-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let bin_dir = tmp.join("bin");
    let elsewhere = tmp.join("elsewhere");
    std::fs::create_dir_all(&bin_dir).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    let exe = bin_dir.join("apprentice");
    std::fs::copy(env!("CARGO_BIN_EXE_apprentice"), &exe).unwrap();
    let repo_robots = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
    let run = |args: &[&str], env: Option<&str>| {
        let mut c = Command::new(&exe);
        c.args(args)
            .current_dir(&elsewhere)
            .env_remove("APPRENTICE_ROBOTS_DIR");
        if let Some(v) = env {
            c.env("APPRENTICE_ROBOTS_DIR", v);
        }
        let out = c.output().unwrap();
        (
            out.status.success(),
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let (ok, _, stderr) = run(&["robot", "show", "iiwa14"], None);
    assert!(!ok);
    assert!(stderr.contains("robot `iiwa14` not found"), "{stderr}");
    assert!(
        stderr.contains("--robots-dir") && stderr.contains("APPRENTICE_ROBOTS_DIR"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");

    let dirs = repo_robots.to_str().unwrap();
    let (ok, stdout, stderr) = run(&["--robots-dir", dirs, "robot", "show", "iiwa14"], None);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("coordinates: 7"), "{stdout}");

    // A broken robot in a directory of its own, listed after a missing directory.
    let extra = tmp.join("extra");
    std::fs::create_dir_all(extra.join("broken")).unwrap();
    std::fs::write(
        extra.join("broken/broken.toml"),
        "name = \"broken\"\nbogus = 1\n",
    )
    .unwrap();
    let missing = tmp.join("missing");
    let list = format!("{}:{}:{}", missing.display(), extra.display(), dirs);
    let (ok, stdout, stderr) = run(
        &["robot", "fk", "iiwa14", "--frame", "iiwa_link_ee"],
        Some(&list),
    );
    assert!(ok, "{stderr}");
    assert!(stdout.contains("position:"), "{stdout}");
    let (ok, stdout, stderr) = run(&["robot", "list"], Some(&list));
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{} (APPRENTICE_ROBOTS_DIR; does not exist)",
            missing.display()
        )),
        "{stderr}"
    );
    let broken = stdout.lines().find(|l| l.starts_with("broken")).unwrap();
    assert!(
        broken.contains("BROKEN") && broken.contains("unknown field `bogus`"),
        "{stdout}"
    );
    assert_eq!(
        stdout
            .lines()
            .filter(|l| ["atlas", "dual_arm", "iiwa14", "sawyer"].contains(l))
            .count(),
        4,
        "{stdout}"
    );
    // The not-found error names the missing directory too.
    let (ok, _, stderr) = run(&["robot", "show", "nope"], Some(&list));
    assert!(!ok);
    assert!(stderr.contains("does not exist"), "{stderr}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Errors are printed once: a robot TOML error used to appear twice (`X: X`).
#[test]
fn a_robot_config_error_is_printed_once() {
    let tmp = std::env::temp_dir().join(format!("apprentice-robot-err-{}", std::process::id()));
    std::fs::create_dir_all(tmp.join("x")).unwrap();
    std::fs::write(tmp.join("x/x.toml"), "name = \"x\"\nbogus = 1\n").unwrap();
    let toml = tmp.join("x/x.toml");
    let (ok, _, stderr) = apprentice(&["robot", "show", toml.to_str().unwrap()]);
    assert!(!ok);
    assert_eq!(
        stderr.matches("unknown field `bogus`").count(),
        1,
        "{stderr}"
    );
    assert_eq!(stderr.matches("error:").count(), 1, "{stderr}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// `apprentice plan` exits 0 when the plan is solved, 3 when it is not (the plan is printed
/// all the same), 1 on an error.
#[test]
fn plan_exit_status_says_solved_not_solved_or_error() {
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../lcmtypes/schemas/examples/plan_request.json");
    let plan = |file: &std::path::Path| {
        let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
            .args([
                "plan",
                "--robot",
                "dual_arm",
                "--request",
                file.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let (code, stdout, stderr) = plan(&example);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stdout.contains(r#"status: {"kind":"solved"}"#), "{stdout}");

    let tmp = std::env::temp_dir().join(format!("apprentice-plan-exit-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut req: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&example).unwrap()).unwrap();
    // The moving hand's goal frame 3 m away: not solvable.
    let mut moved = 0;
    for e in req["effectors"].as_array_mut().unwrap() {
        if e["hold"] == false {
            e["goal"]["frame"]["pose"]["position"] = serde_json::json!([3.5, 0.0, 1.0]);
            moved += 1;
        }
    }
    assert_eq!(moved, 1);
    req["options"]["max_starts"] = serde_json::json!(1);
    let far = tmp.join("far.json");
    std::fs::write(&far, req.to_string()).unwrap();
    let (code, stdout, stderr) = plan(&far);
    assert_eq!(code, Some(3), "{stdout}{stderr}");
    assert!(stdout.contains("VIOLATED"), "{stdout}");

    let bad = tmp.join("bad.json");
    std::fs::write(&bad, "{\"start\": [0]}").unwrap();
    let (code, _, stderr) = plan(&bad);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    let _ = std::fs::remove_dir_all(&tmp);
}
