//! `apprentice soak` (issue 19), the short version: 30 s of the stack (kb, perception, planner,
//! sim, executor) in its own private namespace under 1 kHz robot states, 30 Hz 1280x720 camera
//! images, a plan request a second and a KB write every two seconds, with a kill -9 of a random
//! service every 5 s: no acknowledged KB write is missing from the read-back, every killed
//! service was started again and sent a heartbeat from its new pid, and the memory of the
//! services that were not restarted grew by at most 64 MiB plus their start size.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_tests::workspace_bin;
use std::process::Command;

#[test]
fn a_short_soak_loses_no_acknowledged_write_and_restarts_every_killed_service() {
    let logs = apprentice_tests::temp_dir("soak-test");
    let out = Command::new(workspace_bin("apprentice"))
        .args([
            "soak",
            "--minutes",
            "0.5",
            "--seed",
            "3",
            "--kill-every-s",
            "5",
        ])
        .arg("--logs")
        .arg(&logs)
        .arg("--json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let r: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON report");
    eprintln!("{r:#}");
    // KB: writes acknowledged, and every acknowledged one read back.
    assert!(r["kb"]["read_back"].as_bool().unwrap());
    assert!(
        r["kb"]["acknowledged"].as_u64().unwrap() >= 5,
        "{}",
        r["kb"]
    );
    assert_eq!(
        r["kb"]["missing"].as_array().unwrap().len(),
        0,
        "{}",
        r["kb"]
    );
    // Kills at 5 and 10 s (none in the last 15 s): each came back.
    let kills = r["kills"].as_array().unwrap();
    assert_eq!(kills.len(), 2, "{kills:?}");
    for k in kills {
        assert!(k["restarted_after_s"].as_f64().is_some(), "{k}");
        assert!(k["heartbeat_after_s"].as_f64().unwrap() < 30.0, "{k}");
        let s = k["service"].as_str().unwrap();
        assert!(r["services"][s]["restarts"].as_u64().unwrap() >= 1, "{s}");
    }
    // Memory of the services that ran throughout.
    for (name, s) in r["services"].as_object().unwrap() {
        let (a, b) = (s["rss_start_kib"].as_u64(), s["rss_end_kib"].as_u64());
        let (Some(a), Some(b)) = (a, b) else {
            panic!("{name}: no RSS sample: {s}");
        };
        if s["restarts"].as_u64() == Some(0) {
            assert!(b <= 2 * a + 64 * 1024, "{name}: {a} kB -> {b} kB");
        }
    }
    // The load ran: robot states, images and plan requests flowed.
    assert!(
        r["channels"]["EST_ROBOT_STATE"]["received"]
            .as_u64()
            .unwrap()
            > 1000
    );
    assert!(r["channels"]["CAMERA_IMAGE"]["received"].as_u64().unwrap() > 10);
    assert!(r["plans"]["sent"].as_u64().unwrap() >= 25);
    let _ = std::fs::remove_dir_all(&logs);
}
