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
    let p: Vec<f64> = serde_json::from_value(v["position"].clone()).unwrap();
    let q: Vec<f64> = serde_json::from_value(v["quaternion"].clone()).unwrap();
    assert_eq!(p.len(), 3);
    assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9, "{p:?}");
    assert!((p[2] - 1.306).abs() < 1e-9, "{p:?}");
    // x axis out of the flange, i.e. up: a -90 degree rotation about y.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    assert_eq!(q.len(), 4);
    assert!(
        (q[1].abs() - s).abs() < 1e-9 && (q[3].abs() - s).abs() < 1e-9,
        "{q:?}"
    );
    assert!(q[1] * q[3] < 0.0, "{q:?}");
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
    let p: Vec<f64> = serde_json::from_value(v["position"].clone()).unwrap();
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
