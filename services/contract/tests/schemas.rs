#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The committed JSON Schemas are what this build generates (drift check), and every golden
//! example reads as its payload's Rust type and writes back to the same JSON.

use std::path::{Path, PathBuf};

use apprentice_contract::schema::{payload, write_all, PAYLOADS};

fn schemas_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../lcmtypes/schemas")
}

#[test]
fn committed_schemas_match_the_rust_types() {
    let stale = write_all(&schemas_dir(), true).unwrap();
    assert!(
        stale.is_empty(),
        "stale JSON Schemas (run tools/regen-lcmtypes.sh): {stale:?}"
    );
}

/// `examples/<payload>.json` and `examples/<payload>.<variant>.json`.
fn examples() -> Vec<(String, PathBuf)> {
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(schemas_dir().join("examples"))
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".json")?;
            Some((stem.split('.').next()?.to_string(), e.path()))
        })
        .collect();
    v.sort();
    v
}

#[test]
fn every_payload_has_a_golden_example_and_every_example_a_payload() {
    let ex = examples();
    for p in PAYLOADS {
        assert!(
            ex.iter().any(|(n, _)| n == p.name),
            "no example for payload {}",
            p.name
        );
    }
    for (name, path) in &ex {
        assert!(
            payload(name).is_some(),
            "{} names no payload",
            path.display()
        );
    }
    assert_eq!(ex.len(), 8, "{ex:?}");
}

#[test]
fn golden_examples_read_and_write_back_unchanged() {
    for (name, path) in examples() {
        let text = std::fs::read_to_string(&path).unwrap();
        let p = payload(&name).unwrap();
        let back = (p.round_trip)(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let original: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, original, "{} does not round-trip", path.display());
    }
}

#[test]
fn a_quaternion_array_in_a_plan_request_is_refused_by_name() {
    let text = std::fs::read_to_string(schemas_dir().join("examples/plan_request.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["effectors"][0]["nominal_world"]["orientation"] = serde_json::json!([1.0, 0.0, 0.0, 0.0]);
    let e = (payload("plan_request").unwrap().round_trip)(&v.to_string()).unwrap_err();
    assert!(e.contains("ambiguous"), "{e}");
}

/// `circles` (issue 18) is optional and left out when empty: the golden request, written before
/// it, reads with none and writes back without the key; one with a circle keeps it, field by
/// field, and a misspelt field in it is refused by name.
#[test]
fn a_plan_request_without_circles_reads_and_writes_back_as_before() {
    use apprentice_contract::{CircleConstraint, PlanRequest};
    let text = std::fs::read_to_string(schemas_dir().join("examples/plan_request.json")).unwrap();
    let original: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(original.get("circles").is_none());
    let req: PlanRequest = serde_json::from_str(&text).unwrap();
    assert!(req.circles.is_empty());
    let back = serde_json::to_value(&req).unwrap();
    assert!(back.get("circles").is_none(), "{back}");
    assert_eq!(back, original);

    let mut with = req.clone();
    with.circles = vec![CircleConstraint {
        target_frame: "hinge:door".into(),
        ee_frame: "left_gripper_tcp".into(),
        axis_point: [0.85, 0.6, 1.0],
        axis: [0.0, 0.0, -1.0],
        radius_m: 0.352,
        height_m: -0.003,
        tolerance_m: 0.02,
        knots: vec![1, 2],
    }];
    let v = serde_json::to_value(&with).unwrap();
    assert_eq!(
        v["circles"][0],
        serde_json::json!({
            "target_frame": "hinge:door", "ee_frame": "left_gripper_tcp",
            "axis_point": [0.85, 0.6, 1.0], "axis": [0.0, 0.0, -1.0], "radius_m": 0.352,
            "height_m": -0.003, "tolerance_m": 0.02, "knots": [1, 2]
        })
    );
    let again: PlanRequest = serde_json::from_value(v.clone()).unwrap();
    assert_eq!(again, with);
    // knots default to none (every optimised knot)
    let mut no_knots = v.clone();
    no_knots["circles"][0]
        .as_object_mut()
        .unwrap()
        .remove("knots");
    let read: PlanRequest = serde_json::from_value(no_knots).unwrap();
    assert!(read.circles[0].knots.is_empty());
    let mut bad = v;
    bad["circles"][0]["radius"] = serde_json::json!(0.3);
    let e = serde_json::from_value::<PlanRequest>(bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `radius`"), "{e}");
}
