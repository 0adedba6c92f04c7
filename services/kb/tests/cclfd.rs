#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The KB stores and serves CC-LfD skill models (family `cclfd`): a model learned from the 2018
//! Sawyer placement recordings (services/cclfd/tests/data) is submitted, fetched back unchanged
//! (from the reopened store too, and as `kb_task_model_t` through the request handler), and
//! refused by name by a KB serving another robot.

mod support;
use support::header;

fn store_dir(tag: &str) -> std::path::PathBuf {
    support::store_dir("cclfd", tag)
}

fn service(dir: &std::path::Path, robot: &str) -> KbService {
    support::service_for(dir, robot)
}

use apprentice_cclfd::model::{learn, LearnParams};
use apprentice_cclfd::Demonstration;
use apprentice_contract::{ContractError, SkillModel};
use apprentice_kb::bus::{KbBus, Outcome};
use apprentice_kb::service::KbService;
use apprentice_kb::store::Kind;
use apprentice_kb::KbError;
use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{
    error_reply_t, kb_fetch_task_t, kb_submit_task_t, request_header_t,
};
use apprentice_lcmtypes::channels;
use apprentice_service::ManualClock;
use std::path::Path;
use std::sync::Arc;

fn place_model() -> SkillModel {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cclfd/tests/data/place_atop_repair");
    let cfg = apprentice_cclfd::config::load(&data.join("config.json")).unwrap();
    let demos = Demonstration::load_dir(&data.join("raw")).unwrap();
    let m = learn("place", &cfg, &demos, &LearnParams::default()).unwrap();
    assert_eq!(m.robot, "sawyer");
    assert_eq!(m.keyframes.len(), 35);
    SkillModel::Cclfd(m)
}

#[test]
fn a_cclfd_model_is_stored_and_served_for_the_sawyer_and_refused_for_another_robot() {
    let model = place_model();
    let json = serde_json::to_string(&model).unwrap();

    let dir = store_dir("sawyer");
    let mut svc = service(&dir, "sawyer");
    assert_eq!(svc.submit_task(&json).unwrap(), model);
    assert_eq!(svc.list(Kind::Task), vec!["place".to_string()]);
    assert_eq!(svc.task_model("place").unwrap(), model);
    drop(svc);

    // Reopened, and through the request handler the bus binary uses.
    let svc = service(&dir, "sawyer");
    assert_eq!(svc.task_model("place").unwrap(), model);
    let mut kb = KbBus::new(svc, Arc::new(ManualClock::new(7)));
    let req = kb_fetch_task_t {
        header: request_header_t {
            utime: 1,
            request_id: "f1".into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        task_name: "place".into(),
    };
    match kb.handle(channels::KB_TASK_FETCH.name(), &req.encode().unwrap()) {
        Outcome::Task(t) => {
            assert_eq!(t.request_id, "f1");
            assert_eq!(t.name, "place");
            let served = SkillModel::from_json(&t.model_json).unwrap();
            assert_eq!(served.family(), "cclfd");
            assert_eq!(served, model);
        }
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);

    // A KB for the iiwa refuses the Sawyer's model by name and stores nothing.
    let dir = store_dir("iiwa");
    let mut svc = service(&dir, "iiwa14");
    let err = svc.submit_task(&json).unwrap_err();
    assert!(
        matches!(&err, KbError::Contract(ContractError::WrongRobot { model, model_robot, robot })
            if model == "place" && model_robot == "sawyer" && robot == "iiwa14"),
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        "skill model place is for robot sawyer, not iiwa14"
    );
    assert_eq!(svc.list(Kind::Task), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_or_unnamed_model_is_refused_by_name() {
    let dir = store_dir("bad");
    let mut svc = service(&dir, "sawyer");
    let err = svc
        .submit_task(r#"{"family": "cclfd", "name": "x"}"#)
        .unwrap_err();
    assert!(
        matches!(&err, KbError::Contract(ContractError::Json { what, message })
            if what == "skill model" && message.contains("missing field")),
        "{err}"
    );
    let SkillModel::Cclfd(mut m) = place_model() else {
        unreachable!()
    };
    m.name.clear();
    let err = svc
        .submit_task(&serde_json::to_string(&SkillModel::Cclfd(m)).unwrap())
        .unwrap_err();
    assert!(
        matches!(&err, KbError::Contract(ContractError::EmptyId { what })
            if what == "cclfd skill model name"),
        "{err}"
    );
    assert_eq!(svc.list(Kind::Task), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kb_task_submit_stores_a_cclfd_model_and_answers_with_it_or_refuses_by_name() {
    let model = place_model();
    let json = serde_json::to_string(&model).unwrap();
    let dir = store_dir("submit");
    let mut kb = KbBus::new(service(&dir, "sawyer"), Arc::new(ManualClock::new(7)));
    let req = kb_submit_task_t {
        header: header("s1"),
        model_json: json.clone(),
    };
    match kb.handle(channels::KB_TASK_SUBMIT.name(), &req.encode().unwrap()) {
        Outcome::Task(t) => {
            assert_eq!((t.request_id.as_str(), t.name.as_str()), ("s1", "place"));
            assert_eq!(SkillModel::from_json(&t.model_json).unwrap(), model);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(kb.service().task_model("place").unwrap(), model);
    let _ = std::fs::remove_dir_all(&dir);

    // The iiwa's KB refuses it with a named error reply echoing the request id; nothing stored.
    let dir = store_dir("submit-iiwa");
    let mut kb = KbBus::new(service(&dir, "iiwa14"), Arc::new(ManualClock::new(7)));
    let req = kb_submit_task_t {
        header: header("s2"),
        model_json: json,
    };
    match kb.handle(channels::KB_TASK_SUBMIT.name(), &req.encode().unwrap()) {
        Outcome::Error(e) => {
            assert_eq!(e.request_id, "s2");
            assert_ne!(e.code, 0);
            assert_eq!(
                e.message,
                "skill model place is for robot sawyer, not iiwa14"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(kb.service().list(Kind::Task), Vec::<String>::new());
    // A model that is not JSON: a malformed-request reply naming the skill model.
    let req = kb_submit_task_t {
        header: header("s3"),
        model_json: "{".into(),
    };
    match kb.handle(channels::KB_TASK_SUBMIT.name(), &req.encode().unwrap()) {
        Outcome::Error(e) => {
            assert_eq!(
                (e.request_id.as_str(), e.code),
                ("s3", error_reply_t::CODE_MALFORMED)
            );
            assert!(e.message.contains("skill model"), "{}", e.message);
        }
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
