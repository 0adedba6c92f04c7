#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The loader reads the 2018 files and refuses malformed ones by file and field.

use std::path::{Path, PathBuf};

use apprentice_cclfd::config::{Axis, ConstraintKind, HeightDirection};
use apprentice_cclfd::{Demonstration, LoadError};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

const FRAME: &str = r#"{"applied_constraints": [], "items": [], "robot": {"gripper": 0.03, "id": 1,
  "joints": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], "orientation": [0.0, 0.0, 0.0, 1.0],
  "position": [0.8, 0.3, -0.1]}, "time": 17.7, "triggered_constraints": [2]}"#;

fn demo_text(frame: &str) -> String {
    format!("[{FRAME}, {frame}]")
}

fn field_of(e: &LoadError) -> (&Path, &str) {
    match e {
        LoadError::Field { path, field, .. } => (path, field),
        LoadError::UnknownField { path, field } => (path, field),
        LoadError::UnknownClass { path, field, .. } => (path, field),
        LoadError::DuplicateId { path, field, .. } => (path, field),
        other => panic!("not a field error: {other}"),
    }
}

#[test]
fn reads_a_recorded_demo_with_every_field() {
    let d =
        Demonstration::load(&data("cup_pour_repair/raw/constrained_demonstration.json")).unwrap();
    assert_eq!(d.name, "constrained_demonstration");
    assert_eq!(d.observations.len(), 1444);
    let o = &d.observations[0];
    assert_eq!(o.time, 17.778154134750366);
    assert_eq!(o.robot.joints[0], -0.2531904296875);
    assert_eq!(o.robot.position.z, -0.09555281940481017);
    // File order x, y, z, w (normalised on reading: the recorded norm is 1 within 1e-6).
    assert!((o.robot.orientation.w - -0.17181077500155933).abs() < 1e-6);
    assert!((o.robot.orientation.i - 0.7462049454908473).abs() < 1e-6);
    assert_eq!(o.robot.gripper, 0.0317428108581436);
    assert_eq!(d.observations[39].triggered, vec![2]);
    assert_eq!(d.observations[39].applied, vec![2]);
    assert!(o.keyframe.is_none());
}

#[test]
fn reads_both_configs() {
    let c = apprentice_cclfd::config::load(&data("cup_pour_repair/config.json")).unwrap();
    assert_eq!(c.constraints.len(), 2);
    assert_eq!(
        c.constraint(1).unwrap().kind,
        ConstraintKind::Height {
            item: 1,
            reference_height: 0.0,
            threshold_distance: 0.25,
            direction: HeightDirection::Either,
            axis: Axis::Z
        }
    );
    assert_eq!(
        c.constraint(2).unwrap().kind,
        ConstraintKind::Upright {
            item: 1,
            threshold_angle_deg: 20.0,
            axis: Axis::X
        }
    );
    assert_eq!(
        c.constraint(2).unwrap().button.as_deref(),
        Some("right_button_circle")
    );
    let up = c.upright_pose(1).unwrap();
    assert!((up.orientation.w - -0.00430119065513).abs() < 1e-6);
    assert!((up.orientation.x - 0.712590112587).abs() < 1e-6);
    let p = apprentice_cclfd::config::load(&data("place_atop_repair/config.json")).unwrap();
    assert!(
        matches!(p.constraint(1).unwrap().kind, ConstraintKind::Height { threshold_distance, .. } if threshold_distance == 0.235)
    );
}

#[test]
fn a_demo_directory_loads_every_json_file_in_name_order() {
    let ds = Demonstration::load_dir(&data("place_atop_repair/raw")).unwrap();
    let names: Vec<&str> = ds.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "constrained_repair",
            "poor_demonstration0",
            "poor_demonstration1",
            "poor_demonstration2"
        ]
    );
    let e = Demonstration::load_dir(&data("place_atop_repair")).unwrap_err();
    // config.json is not a demonstration: the error names it and its root.
    let (path, field) = field_of(&e);
    assert!(path.ends_with("config.json"), "{e}");
    assert_eq!(field, "<root>");
}

#[test]
fn malformed_demos_are_refused_by_file_and_field() {
    let p = Path::new("demo7.json");
    let cases = [
        (
            FRAME.replace("0.4, 0.5", "0.4, \"x\""),
            "[1].robot.joints[4]",
            "expected a number",
        ),
        (
            FRAME.replace(", 0.7]", "]"),
            "[1].robot.joints",
            "6 joint angles",
        ),
        (FRAME.replace("\"time\": 17.7, ", ""), "[1].time", "missing"),
        (
            FRAME.replace("[0.0, 0.0, 0.0, 1.0]", "[0.0, 0.0, 0.0, 3.0]"),
            "[1].robot.orientation",
            "norm",
        ),
        (
            FRAME.replace("[0.8, 0.3, -0.1]", "[0.8, 0.3]"),
            "[1].robot.position",
            "expected 3 numbers",
        ),
        (
            FRAME.replace(
                "\"triggered_constraints\": [2]",
                "\"triggered_constraints\": [-2]",
            ),
            "[1].triggered_constraints[0]",
            "integer id",
        ),
        (
            FRAME.replace("\"items\": []", "\"items\": {}"),
            "[1].items",
            "expected an array",
        ),
    ];
    for (frame, field, detail) in cases {
        let e = Demonstration::from_str(p, &demo_text(&frame)).unwrap_err();
        match &e {
            LoadError::Field {
                path,
                field: f,
                detail: d,
            } => {
                assert_eq!((path.as_path(), f.as_str()), (p, field), "{e}");
                assert!(d.contains(detail), "{e}");
            }
            other => panic!("{field}: {other}"),
        }
        assert!(e.to_string().starts_with("demo7.json: field `"), "{e}");
    }
    let e =
        Demonstration::from_str(p, &demo_text(&FRAME.replace("\"time\"", "\"tiem\""))).unwrap_err();
    assert!(
        matches!(&e, LoadError::UnknownField { field, .. } if field == "[1].tiem"),
        "{e}"
    );
    let e = Demonstration::from_str(p, &demo_text(&FRAME.replace("\"gripper\"", "\"grip\"")))
        .unwrap_err();
    assert!(
        matches!(&e, LoadError::UnknownField { field, .. } if field == "[1].robot.grip"),
        "{e}"
    );
    let e = Demonstration::from_str(p, "[1, 2").unwrap_err();
    assert!(
        matches!(&e, LoadError::Json { path, .. } if path == p),
        "{e}"
    );
    let e = Demonstration::from_str(p, "[]").unwrap_err();
    assert!(
        matches!(&e, LoadError::Field { detail, .. } if detail == "no observations"),
        "{e}"
    );
    let labeled = FRAME.replace(
        "\"time\"",
        "\"keyframe_id\": 3, \"keyframe_type\": \"middle\", \"time\"",
    );
    let e = Demonstration::from_str(p, &demo_text(&labeled)).unwrap_err();
    assert!(
        matches!(&e, LoadError::Field { field, detail, .. } if field == "[1].keyframe_type" && detail.contains("middle")),
        "{e}"
    );
}

const CONFIG: &str = r#"{"constraints": [{"class": "UprightConstraint", "init_args": {"id": 2, "item": 1,
  "button": "b", "threshold_angle": 20, "axis": "x"}}], "items": [],
  "robots": [{"class": "SawyerRobot", "init_args": {"id": 1, "upright_pose":
  {"position": [0.6, -0.4, 0.16], "orientation": [0.7126, -0.0099, 0.7015, -0.0043]}}}]}"#;

#[test]
fn malformed_configs_are_refused_by_file_and_field() {
    let p = Path::new("config.json");
    apprentice_cclfd::config::from_str(p, CONFIG).unwrap();
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("UprightConstraint", "UprightnessConstraint"),
    )
    .unwrap_err();
    match &e {
        LoadError::UnknownClass {
            field,
            class,
            known,
            ..
        } => {
            assert_eq!(
                (field.as_str(), class.as_str()),
                ("constraints[0].class", "UprightnessConstraint")
            );
            assert!(known.contains("HeightConstraint"));
        }
        other => panic!("{other}"),
    }
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("\"axis\": \"x\"", "\"axis\": \"w\""),
    )
    .unwrap_err();
    assert_eq!(field_of(&e).1, "constraints[0].init_args.axis", "{e}");
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("\"threshold_angle\": 20", "\"threshold_angel\": 20"),
    )
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::UnknownField { field, .. } if field == "constraints[0].init_args.threshold_angel"),
        "{e}"
    );
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("\"threshold_angle\": 20", "\"threshold_angle\": 200"),
    )
    .unwrap_err();
    assert_eq!(
        field_of(&e).1,
        "constraints[0].init_args.threshold_angle",
        "{e}"
    );
    let e = apprentice_cclfd::config::from_str(p, &CONFIG.replace("\"item\": 1", "\"item\": 5"))
        .unwrap_err();
    assert_eq!(field_of(&e).1, "constraints[0].init_args", "{e}");
    let e = apprentice_cclfd::config::from_str(p, &CONFIG.replace("SawyerRobot", "BaxterRobot"))
        .unwrap_err();
    assert_eq!(field_of(&e).1, "robots[0].class", "{e}");
    let two = CONFIG.replace("\"constraints\": [", "\"constraints\": [{\"class\": \"HeightConstraint\", \"init_args\": {\"id\": 2, \"item\": 1, \"reference_height\": 0.0, \"threshold_distance\": 0.25}}, ");
    let e = apprentice_cclfd::config::from_str(p, &two).unwrap_err();
    assert!(
        matches!(&e, LoadError::DuplicateId { field, id: 2, .. } if field == "constraints[1].init_args.id"),
        "{e}"
    );
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("\"items\": [],", "\"items\": [], \"extras\": 1,"),
    )
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::UnknownField { field, .. } if field == "extras"),
        "{e}"
    );
    let e = apprentice_cclfd::config::from_str(
        p,
        &CONFIG.replace("\"threshold_angle\": 20", "\"threshold_angle\": \"20\""),
    )
    .unwrap_err();
    assert_eq!(
        field_of(&e).1,
        "constraints[0].init_args.threshold_angle",
        "{e}"
    );
}
