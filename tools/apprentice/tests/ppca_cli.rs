#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `apprentice ppca learn / show`: a model from a directory of demo files, its summary and PNG;
//! a bad demo file named in the error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn apprentice(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args(args)
        .output()
        .unwrap()
}

fn dir(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("ppca-cli-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Arcs over a hump of height `h`, lateral offset `y0` at the start.
fn demo(h: f64, y0: f64) -> String {
    let pts: Vec<[f64; 3]> = (0..60)
        .map(|i| {
            let s = i as f64 / 59.0;
            [
                0.4 + 0.3 * s,
                y0 * (1.0 - s),
                0.1 + h * (std::f64::consts::PI * s).sin(),
            ]
        })
        .collect();
    serde_json::json!({ "points": pts }).to_string()
}

#[test]
fn learn_then_show_writes_a_model_and_a_plot() {
    let d = dir("ok");
    let demos = d.join("transfer");
    std::fs::create_dir_all(&demos).unwrap();
    for (k, (h, y)) in [(0.15, 0.0), (0.2, 0.05), (0.25, -0.05), (0.18, 0.02)]
        .iter()
        .enumerate()
    {
        std::fs::write(demos.join(format!("d{k}.json")), demo(*h, *y)).unwrap();
    }
    let model = d.join("model.json");
    let out = apprentice(&[
        "ppca",
        "learn",
        "--demos",
        demos.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--components",
        "2",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("ppca model transfer: 4 demos, 100 points x 3 dims, 2 basis functions"),
        "{stdout}"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(m["family"], "ppca");
    assert_eq!(m["basis"].as_array().unwrap().len(), 2);
    assert_eq!(m["mean"].as_array().unwrap().len(), 100);

    let png = d.join("plot.png");
    let out = apprentice(&[
        "ppca",
        "show",
        model.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (900, 40 + 3 * 220 + 20));
    // The variance band, the mean and at least two basis colours are drawn.
    let px: Vec<[u8; 3]> = buf[..info.buffer_size()]
        .chunks(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let count = |c: [u8; 3]| px.iter().filter(|p| **p == c).count();
    assert!(
        count([190, 210, 235]) > 5000,
        "band {}",
        count([190, 210, 235])
    );
    assert!(count([204, 0, 0]) > 300 && count([52, 101, 164]) > 300);
}

#[test]
fn a_bad_demo_file_is_named() {
    let d = dir("bad");
    let demos = d.join("demos");
    std::fs::create_dir_all(&demos).unwrap();
    std::fs::write(demos.join("a.json"), demo(0.2, 0.0)).unwrap();
    std::fs::write(demos.join("b.json"), r#"{"points": [[0, 0], [1, 1]]}"#).unwrap();
    let model = d.join("model.json");
    let out = apprentice(&[
        "ppca",
        "learn",
        "--demos",
        demos.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("b.json: demonstration 1, point 0: 2 coordinates, demonstration 0 has 3"),
        "{err}"
    );
    assert!(!model.exists());
    // One demo only.
    std::fs::remove_file(demos.join("b.json")).unwrap();
    let out = apprentice(&[
        "ppca",
        "learn",
        "--demos",
        demos.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("PPCA needs at least 2 demonstrations, got 1"),
        "{err}"
    );
}

#[test]
fn the_table_ii_experiment_prints_its_json() {
    // Short version of the README's run: seed 1, models from 4 and 6 demonstrations, the first
    // 6 of the 18 targets, closed loop (iiwa14 in the simulator through the controller, the
    // peg carried and inserted by force with 3 mm of perception error).
    let out = apprentice(&[
        "ppca",
        "experiment",
        "--demos",
        "4,6",
        "--seed",
        "1",
        "--targets",
        "6",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let models = v["models"].as_array().unwrap();
    let got: Vec<(u64, u64, u64, u64, u64)> = models
        .iter()
        .map(|m| {
            (
                m["demos"].as_u64().unwrap(),
                m["targets"].as_u64().unwrap(),
                m["successes"].as_u64().unwrap(),
                m["insertions_attempted"].as_u64().unwrap(),
                m["insertions_succeeded"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got, vec![(4, 6, 6, 6, 6), (6, 6, 6, 6, 6)]);
    assert_eq!(v["insertions"]["attempted"], 12);
    assert_eq!(v["insertions"]["succeeded"], 12);
    assert_eq!(v["insertions"]["perception_error_m"], 0.003);
    // Every insertion: the tip past 35 mm and on the floor (40 mm, 1-2 mm into its 50 kN/m
    // spring at ~95 N), pressing 95-100 N, never above the 150 N limit, against the wall (1 mm
    // clearance) at the end; it started up to 5 mm off the axis, more than the clearance in
    // most runs: the chamfer took it in.
    let mut wider = 0;
    for m in models {
        for pair in m["insertions"].as_array().unwrap() {
            let i = &pair[1];
            let f = |k: &str| i[k].as_f64().unwrap();
            assert_eq!(i["succeeded"], true, "{i}");
            assert_eq!(i["force_stop"], false, "{i}");
            assert!((0.040..0.043).contains(&f("depth_m")), "{i}");
            assert!((95.0..=100.0).contains(&f("final_force_n")), "{i}");
            assert!(f("max_force_n") <= 100.0, "{i}");
            assert!((0.0009..0.0012).contains(&f("final_offset_m")), "{i}");
            assert!(f("start_offset_m") < 0.005, "{i}");
            assert!(f("seconds") < 1.0, "{i}");
            if f("start_offset_m") > 0.0012 {
                wider += 1;
            }
        }
    }
    assert_eq!(wider, 12, "insertions that started beyond the clearance");
    // The model's path alone (--kinematic): seed 1 reaches every target too.
    let out = apprentice(&[
        "ppca",
        "experiment",
        "--demos",
        "4",
        "--seed",
        "1",
        "--json",
        "--kinematic",
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["models"][0]["successes"], 18);
    let out = apprentice(&["ppca", "experiment", "--demos", "1", "--seed", "1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--demos: every count must be >= 2"));
}

#[test]
fn guided_teaching_meets_a_stiff_and_a_soft_section_and_refits() {
    // Seed 1, a model from 5 demonstrations: the force for 1 cm across the path at the
    // least-variance section (the lift, s = 0.14) is the attachment's ~2000 N/m, at the
    // most-variance one (s = 0.90, near the holes) a fraction of a newton; the scripted hand's
    // path becomes the 6th demonstration.
    let d = dir("teach");
    let model = d.join("refit.json");
    let demo = d.join("taught.json");
    let out = apprentice(&[
        "ppca",
        "teach",
        "--demos",
        "5",
        "--seed",
        "1",
        "--json",
        "--out",
        model.to_str().unwrap(),
        "--demo-out",
        demo.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let t = &v["teach"];
    let f = |sec: &str, k: &str| t[sec][k].as_f64().unwrap();
    assert!((f("low", "s") - 0.14).abs() < 1e-9 && (f("high", "s") - 0.90).abs() < 1e-9);
    assert!((12.0..20.0).contains(&f("low", "force_per_cm_n")), "{t}");
    assert!(f("high", "force_per_cm_n") < 0.5, "{t}");
    assert!(f("low", "force_per_cm_n") > 30.0 * f("high", "force_per_cm_n"));
    // The second push deviates the tool 1 cm (the rows are linear) within 1 mm.
    for sec in ["low", "high"] {
        assert!((f(sec, "deviation_m") - 0.01).abs() < 1e-3, "{t}");
    }
    assert!(f("low", "sd_m") < 0.01 && f("high", "sd_m") > 0.05, "{t}");
    // The taught path ends near the hand's hole (the model is soft there) and the refit
    // has six demonstrations.
    assert!(t["end_to_hole_m"].as_f64().unwrap() < 0.04, "{t}");
    assert!(t["max_hand_force_n"].as_f64().unwrap() <= 40.0 + 1e-9);
    assert_eq!(v["before"]["demos"], 5);
    assert_eq!(v["after"]["demos"], 6);
    let refit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(refit["demos"], 6);
    let taught: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&demo).unwrap()).unwrap();
    assert_eq!(
        taught["points"].as_array().unwrap().len() as u64,
        t["recorded_points"].as_u64().unwrap()
    );
}
