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

/// Issue 19, finding 9: the KB stored demos with an empty id and with zero quaternions, and a demo
/// under an existing id replaced the stored one silently. Each is refused by name now, the store
/// unchanged.
#[test]
fn empty_ids_zero_quaternions_and_silent_overwrites_are_refused() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-refuse-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let fixture = support::demos();
    let mut svc = KbService::new(
        Store::open(&dir).unwrap(),
        LearnConfig::default(),
        TaskConfig::default(),
    );
    let first = fixture.entries[0].demos[0].clone();
    assert_eq!(
        svc.submit_demo(&first.to_json().unwrap()).unwrap(),
        first.id
    );

    // Same id, other content: refused, the stored one kept.
    let mut other = fixture.entries[0].demos[1].clone();
    other.id = first.id.clone();
    assert_ne!(other, first);
    let err = svc.submit_demo(&other.to_json().unwrap()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "ALREADY_EXISTS: demo {:?} is already stored; delete it first or submit with --replace",
            first.id
        )
    );
    assert_eq!(
        err.reply_code(),
        apprentice_lcmtypes::apprentice::error_reply_t::CODE_REFUSED
    );
    assert_eq!(svc.store().get_demo(&first.id).unwrap().unwrap(), first);

    // An empty (or blank) id.
    for id in ["", "  "] {
        let mut d = fixture.entries[0].demos[2].clone();
        d.id = id.to_string();
        let err = svc.submit_demo(&d.to_json().unwrap()).unwrap_err();
        assert_eq!(err.to_string(), "demonstration has an empty id", "{id:?}");
        assert_eq!(err.reply_code(), codes::MALFORMED);
    }

    // Zero and 1e-13 quaternions (the contract's Pose reader refuses them: named, with the norm).
    let json = fixture.entries[0].demos[3].to_json().unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let kf = &mut v["keyframes"][1];
    let role = kf["effectors"]
        .as_object()
        .unwrap()
        .keys()
        .next()
        .unwrap()
        .clone();
    for (q, norm) in [
        (
            serde_json::json!({"w": 0.0, "x": 0.0, "y": 0.0, "z": 0.0}),
            "0.000000",
        ),
        (
            serde_json::json!({"w": 1e-13, "x": 0.0, "y": 0.0, "z": 0.0}),
            "0.000000",
        ),
    ] {
        let mut bad = v.clone();
        bad["keyframes"][1]["effectors"][&role]["pose"]["orientation"] = q.clone();
        let text = svc
            .submit_demo(&bad.to_string())
            .map(|_| ())
            .expect_err("bad quaternion refused")
            .to_string();
        assert!(
            text.starts_with("invalid demonstration JSON:")
                && text.contains(&format!("has norm {norm}")),
            "{q}: {text}"
        );
    }
    assert_eq!(svc.list(Kind::Demo), vec![first.id.clone()]);

    // An explicit replace overwrites, and it is durable.
    assert_eq!(
        svc.replace_demo(&other.to_json().unwrap()).unwrap(),
        first.id
    );
    drop(svc);
    let store = Store::open(&dir).unwrap();
    assert_eq!(store.get_demo(&first.id).unwrap().unwrap(), other);
    assert_eq!(store.keys(Kind::Demo).len(), 1);
    drop(store);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, finding 9 (audit beyond demos): every KB request that names something refuses an
/// empty or blank name as MALFORMED (`EmptyId`, saying which), instead of looking it up (NOT_FOUND
/// "no demos labelled /") or, for a delete, reporting an empty key missing.
#[test]
fn requests_naming_nothing_are_malformed() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-empty-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut svc = KbService::new(
        Store::open(&dir).unwrap(),
        LearnConfig::default(),
        TaskConfig::default(),
    );
    let empty = |e: KbError| match e {
        KbError::Contract(apprentice_contract::ContractError::EmptyId { what }) => {
            assert_eq!(e_code(&what), codes::MALFORMED);
            what
        }
        other => panic!("{other:?}"),
    };
    fn e_code(what: &str) -> i32 {
        KbError::Contract(apprentice_contract::ContractError::EmptyId { what: what.into() })
            .reply_code()
    }
    assert_eq!(
        empty(svc.learn_entry("", "side-grasp", 1).unwrap_err()),
        "learn request's object type"
    );
    assert_eq!(
        empty(svc.learn_entry("cylinder", " ", 1).unwrap_err()),
        "learn request's mode"
    );
    assert_eq!(
        empty(svc.learn_task("", None).unwrap_err()),
        "task learn request's demo"
    );
    assert_eq!(
        empty(svc.learn_task("demo-1", Some("")).unwrap_err()),
        "task learn request's task name"
    );
    assert_eq!(
        empty(svc.task_model("").unwrap_err()),
        "task fetch request's task name"
    );
    assert_eq!(
        empty(svc.delete(Kind::Demo, "\t").unwrap_err()),
        "delete request's key"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
