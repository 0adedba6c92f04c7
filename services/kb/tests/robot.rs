#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `apprentice-kb --robot R`: a task the robot cannot perform is refused when it is learned.

use apprentice_contract::{ContractError, Demonstration, KbEntry, LearnConfig};
use apprentice_kb::service::KbService;
use apprentice_kb::store::{Kind, Store};
use apprentice_kb::{KbError, TaskConfig};
use apprentice_robot::{effector_map, Robot};
use std::path::Path;

fn example(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../lcmtypes/schemas/examples")
            .join(name),
    )
    .unwrap()
}

fn service(robot: &str, tag: &str) -> KbService {
    let dir =
        std::env::temp_dir().join(format!("apprentice-kb-robot-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut store = Store::open(&dir).unwrap();
    let entry: KbEntry = serde_json::from_str(&example("kb_entry.json")).unwrap();
    store.put_entry(&entry).unwrap();
    let mut svc = KbService::new(store, LearnConfig::default(), TaskConfig::default())
        .for_robot(effector_map(&Robot::load(robot).unwrap()));
    let demo = Demonstration::from_json(&example("demonstration.json")).unwrap();
    assert_eq!(svc.submit_demo(&demo.to_json().unwrap()).unwrap(), demo.id);
    svc
}

#[test]
fn a_two_handed_task_is_refused_for_a_one_armed_robot_and_learned_for_a_two_armed_one() {
    let demo_id = Demonstration::from_json(&example("demonstration.json"))
        .unwrap()
        .id;
    let mut iiwa = service("iiwa14", "iiwa");
    let err = iiwa.learn_task(&demo_id, Some("extract")).unwrap_err();
    assert!(
        matches!(&err, KbError::Contract(ContractError::UnmappedRole { robot, role })
            if robot == "iiwa14" && role == "left"),
        "{err}"
    );
    assert_eq!(iiwa.list(Kind::Task), Vec::<String>::new());

    let mut dual = service("dual_arm", "dual");
    let model = dual.learn_task(&demo_id, Some("extract")).unwrap();
    assert_eq!(model.roles, vec!["left".to_string(), "right".to_string()]);
    assert_eq!(dual.list(Kind::Task), vec!["extract".to_string()]);
}
