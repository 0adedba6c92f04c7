#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice demo --calibration-error / --contact / --executor`: bad values refused by name before
//! anything is learned or run (nothing written).

use std::process::Command;

fn demo(args: &[&str], out: &std::path::Path) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .arg("demo")
        .args(args)
        .args(["--task", "1", "--trials", "1", "--out"])
        .arg(out)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn bad_sim_model_flags_are_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("apprentice-sim-models-{}", std::process::id()));
    for (args, says) in [
        (
            &["--calibration-error", "5"][..],
            "calibration error model '5': expected two ':'-separated numbers",
        ),
        (
            &["--calibration-error", "5:-1"][..],
            "calibration error model '5:-1': not a finite number >= 0",
        ),
        (
            &["--contact", "/no/such/contact.toml"][..],
            "contact model file /no/such/contact.toml",
        ),
        (
            &["--executor", "fast"][..],
            "--executor fast: stream | reactive",
        ),
    ] {
        let (ok, stderr) = demo(args, &dir);
        assert!(!ok, "{args:?} accepted");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!stderr.contains("learned the KB"), "{args:?}: {stderr}");
        assert!(!dir.exists(), "{args:?} wrote {}", dir.display());
    }
}
