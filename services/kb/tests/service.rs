//! The KB service's request handling without a transport: every request kind through a store
//! that is reopened in between; error kinds and their reply codes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{LearnConfig, SkillModel};
use apprentice_kb::service::{codes, KbService};
use apprentice_kb::store::{Kind, Store};
use apprentice_kb::{KbError, TaskConfig};

mod support;

#[test]
fn requests_round_trip_through_a_reopened_store() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-service-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let fixture = support::demos();
    let mut svc = KbService::new(
        Store::open(&dir).unwrap(),
        LearnConfig::default(),
        TaskConfig::default(),
    );
    for spec in &fixture.entries {
        for d in &spec.demos {
            svc.submit_demo(&d.to_json().unwrap()).unwrap();
        }
        let e = svc.learn_entry(&spec.object_type, &spec.mode, 1).unwrap();
        assert_eq!(e.keyframes.len(), 2);
    }
    let task = &fixture.task;
    svc.submit_demo(&task.to_json().unwrap()).unwrap();
    let model = svc.learn_task(&task.id, Some("extract-a")).unwrap();
    assert_eq!(model.matches.len(), 2);
    assert_eq!(svc.query_entries(Some("cylinder")).unwrap().len(), 2);
    drop(svc);

    let mut svc = KbService::new(
        Store::open(&dir).unwrap(),
        LearnConfig::default(),
        TaskConfig::default(),
    );
    assert_eq!(
        svc.task_model("extract-a").unwrap(),
        SkillModel::Clearn(model)
    );
    assert_eq!(svc.list(Kind::Demo).len(), 6 * 7 + 1);
    assert_eq!(svc.list(Kind::Entry).len(), 6);
    svc.delete(Kind::Task, "extract-a").unwrap();
    let err = svc.task_model("extract-a").unwrap_err();
    assert_eq!(err.reply_code(), codes::NOT_FOUND);
    let err = svc.learn_entry("teapot", "handle", 0).unwrap_err();
    assert_eq!(err.reply_code(), codes::NOT_FOUND);
    let err = svc
        .submit_demo("{\"id\": \"x\", \"keyframes\": []}")
        .unwrap_err();
    assert!(matches!(
        err,
        KbError::Contract(apprentice_contract::ContractError::EmptyDemo { .. })
    ));
    assert_eq!(err.reply_code(), codes::MALFORMED);
    let _ = std::fs::remove_dir_all(&dir);
}
