//! The JSON payloads' contract as a C or Python peer meets it: a Python liblcm peer that knows
//! only `lcmtypes/schemas/*.schema.json` builds a plan request, sends it to `apprentice-planner`
//! over udpm (private network namespace) and validates the reply's report with `jsonschema`; the
//! golden examples validate against their schemas too.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_tests::{
    isolated, lcm_files, python, repo_root, temp_dir, workspace_bin, ChildGuard,
};
use serde_json::Value;
use std::process::Command;

#[test]
fn a_python_peer_plans_from_the_schema_alone_and_validates_the_report() {
    if !isolated("a_python_peer_plans_from_the_schema_alone_and_validates_the_report") {
        return;
    }
    let pydir = temp_dir("schema-peer-py");
    let gen = Command::new(python())
        .current_dir(repo_root())
        .args([
            "tests/interop/lcm_gen_python.py",
            "fingerprints",
            pydir.to_str().unwrap(),
        ])
        .args(lcm_files())
        .output()
        .unwrap();
    assert!(
        gen.status.success(),
        "{}",
        String::from_utf8_lossy(&gen.stderr)
    );
    let _planner = ChildGuard(Some(
        Command::new(workspace_bin("apprentice-planner"))
            .args(["--robot", "iiwa14"])
            .spawn()
            .unwrap(),
    ));
    let out = Command::new(python())
        .current_dir(repo_root())
        .args([
            "tests/interop/schema_peer.py",
            pydir.to_str().unwrap(),
            "lcmtypes/schemas",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["answer"], "plan", "{v}");
    assert_eq!(v["status"], 0, "{v}");
    assert_eq!(v["status_kind"], "solved", "{v}");
    assert_eq!(
        (v["knots"].as_i64(), v["joints"].as_i64()),
        (Some(4), Some(7)),
        "{v}"
    );
    assert_eq!(v["report_errors"], serde_json::json!([]), "{v}");
    assert!(v["max_position_m"].as_f64().unwrap() < 1e-6, "{v}");
    // The quaternion as an array: the schema refuses it, and so does the planner, by name.
    assert_eq!(v["schema_refuses_array"], true, "{v}");
    assert_eq!(v["bad_answer"], "error", "{v}");
    assert!(
        v["bad_message"].as_str().unwrap().contains("ambiguous"),
        "{v}"
    );
}

#[test]
fn golden_examples_validate_against_their_schemas() {
    let script = r#"
import json, os, sys
import jsonschema
d = sys.argv[1]
out = {}
for f in sorted(os.listdir(os.path.join(d, "examples"))):
    name = f.split(".")[0]
    schema = json.load(open(os.path.join(d, name + ".schema.json")))
    doc = json.load(open(os.path.join(d, "examples", f)))
    jsonschema.Draft202012Validator.check_schema(schema)
    out[f] = sorted(e.message for e in jsonschema.Draft202012Validator(schema).iter_errors(doc))
print(json.dumps(out))
"#;
    let out = Command::new(python())
        .current_dir(repo_root())
        .args(["-c", script, "lcmtypes/schemas"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let files = v.as_object().unwrap();
    assert_eq!(files.len(), 8, "{v}");
    for (f, errors) in files {
        assert_eq!(errors, &serde_json::json!([]), "{f}");
    }
}
