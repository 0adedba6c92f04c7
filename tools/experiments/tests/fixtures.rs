//! The services' test data that comes from experiment code, checked against it (as the generated
//! LCM code is): the KB's demonstrations (`services/kb/tests/data/extract-seed5`, what
//! `apprentice demos generate --task extract --seed 5` writes) and the planner's reachable
//! requests (`services/planner/tests/data/iiwa14_requests.json`, from the problem sets). A change
//! of the generator or the problem sets fails here; `APPRENTICE_REGEN_FIXTURES=1 cargo nextest
//! run -p apprentice-experiments --test fixtures` rewrites the files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_experiments::generator::{generate, NoiseModel, PaperTask};
use apprentice_experiments::problem_sets::{self, seeded_rng};
use apprentice_robot::Robot;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn regen() -> bool {
    std::env::var_os("APPRENTICE_REGEN_FIXTURES").is_some()
}

/// Every file under `dir`, relative path -> bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.file_name().is_some_and(|n| n != "README.md") {
                let rel = p.strip_prefix(root).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn kb_fixture() {
    let fixture = repo().join("services/kb/tests/data/extract-seed5");
    let g = generate(&[PaperTask::Extract], 7, 1, 5, &NoiseModel::default(), 0).unwrap();
    let fresh = std::env::temp_dir().join(format!("apprentice-kb-fixture-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&fresh);
    g.write(&fresh).unwrap();
    let want = tree(&fresh);
    let _ = std::fs::remove_dir_all(&fresh);
    assert_eq!(
        want.len(),
        6 * 7 + 1 + 1,
        "42 reaching demos, a task demo, the truth"
    );
    if regen() {
        for (rel, bytes) in &want {
            let p = fixture.join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, bytes).unwrap();
        }
    }
    let have = tree(&fixture);
    let names = |t: &BTreeMap<PathBuf, Vec<u8>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&have), names(&want), "files of {}", fixture.display());
    for (rel, bytes) in &want {
        assert!(
            have[rel] == *bytes,
            "{} differs from the generator's output (APPRENTICE_REGEN_FIXTURES=1 rewrites it)",
            fixture.join(rel).display()
        );
    }
}

/// The first request of each seed's stream the planner's tests use.
fn planner_requests() -> serde_json::Value {
    let r = Robot::load("iiwa14").unwrap();
    let first =
        |reqs: Vec<apprentice_contract::PlanRequest>| serde_json::to_value(&reqs[0]).unwrap();
    let mut pose = serde_json::Map::new();
    for seed in [0u64, 1, 2, 3, 4, 6, 9] {
        let reqs = problem_sets::pose_targets(&r, 1, &mut seeded_rng(seed)).unwrap();
        pose.insert(seed.to_string(), first(reqs));
    }
    let mut axis = serde_json::Map::new();
    let reqs = problem_sets::axis_targets(&r, 1, &mut seeded_rng(5)).unwrap();
    axis.insert("5".to_string(), first(reqs));
    serde_json::json!({"pose_targets": pose, "axis_targets": axis})
}

#[test]
fn planner_fixture() {
    let path = repo().join("services/planner/tests/data/iiwa14_requests.json");
    let want = planner_requests();
    if regen() {
        std::fs::write(&path, serde_json::to_string_pretty(&want).unwrap() + "\n").unwrap();
    }
    let have: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(
        have == want,
        "{} differs from the problem sets (APPRENTICE_REGEN_FIXTURES=1 rewrites it)",
        path.display()
    );
}
