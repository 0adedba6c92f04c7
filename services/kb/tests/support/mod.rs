//! The demonstrations the KB's tests learn from, read from `tests/data/extract-seed5/`: what
//! `apprentice demos generate --task extract --seed 5` writes (42 labelled reaching demos, 7 for
//! each of the six entries, one extraction task demo and the generator's ground truth). The
//! generator lives in apprentice-experiments, above the services; its test `kb_fixture` checks
//! that these files are still what it generates.

#![allow(dead_code)]

use apprentice_contract::Demonstration;
use std::path::PathBuf;

/// The labelled demos of one KB entry.
pub struct EntryDemos {
    pub object_type: String,
    pub mode: String,
    pub demos: Vec<Demonstration>,
}

pub struct Fixture {
    /// In the generator's entry order.
    pub entries: Vec<EntryDemos>,
    pub task: Demonstration,
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/extract-seed5")
}

fn read(path: &std::path::Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn demos() -> Fixture {
    let truth: serde_json::Value =
        serde_json::from_str(&read(&dir().join("ground_truth.json"))).expect("ground truth");
    let entries = truth["entries"]
        .as_array()
        .expect("entries")
        .iter()
        .map(|spec| {
            let object_type = spec["object_type"]
                .as_str()
                .expect("object_type")
                .to_string();
            let mode = spec["mode"].as_str().expect("mode").to_string();
            let mut files: Vec<PathBuf> =
                std::fs::read_dir(dir().join("kb").join(format!("{object_type}__{mode}")))
                    .expect("entry directory")
                    .map(|f| f.expect("directory entry").path())
                    .collect();
            files.sort();
            let demos = files
                .iter()
                .map(|f| Demonstration::from_json(&read(f)).expect("demo"))
                .collect();
            EntryDemos {
                object_type,
                mode,
                demos,
            }
        })
        .collect();
    let task =
        Demonstration::from_json(&read(&dir().join("tasks/extract__000.json"))).expect("task demo");
    Fixture { entries, task }
}

/// A request header from the test (`utime` 1, no timeout).
pub fn header(id: &str) -> apprentice_lcmtypes::apprentice::request_header_t {
    apprentice_lcmtypes::apprentice::request_header_t {
        utime: 1,
        request_id: id.into(),
        sender: "test".into(),
        timeout_us: 0,
    }
}

/// An empty store directory for one test (`apprentice-kb-<family>-<tag>-<pid>` under the
/// temporary directory).
pub fn store_dir(family: &str, tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "apprentice-kb-{family}-{tag}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A KB service on the store in `dir` serving `robot` (default learning and task settings).
pub fn service_for(dir: &std::path::Path, robot: &str) -> apprentice_kb::service::KbService {
    apprentice_kb::service::KbService::new(
        apprentice_kb::store::Store::open(dir).unwrap(),
        apprentice_contract::LearnConfig::default(),
        apprentice_kb::TaskConfig::default(),
    )
    .for_robot(apprentice_robot::effector_map(
        &apprentice_robot::Robot::load(robot).unwrap(),
    ))
}
