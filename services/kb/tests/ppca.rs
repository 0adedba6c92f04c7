#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The KB stores and serves PPCA path models (family `ppca`): a model learned by
//! `apprentice-ppca` is submitted over KB_TASK_SUBMIT, stored, fetched back unchanged (from the
//! reopened store too); an inconsistent model is refused by name and nothing is stored.

mod support;
use support::header;

fn store_dir(tag: &str) -> PathBuf {
    support::store_dir("ppca", tag)
}

fn service(dir: &Path) -> KbService {
    support::service_for(dir, "iiwa14")
}

use apprentice_contract::{ContractError, SkillModel};
use apprentice_kb::bus::{KbBus, Outcome};
use apprentice_kb::service::KbService;
use apprentice_kb::store::Kind;
use apprentice_kb::KbError;
use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{error_reply_t, kb_fetch_task_t, kb_submit_task_t};
use apprentice_lcmtypes::channels;
use apprentice_service::ManualClock;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Three arcs from (0.5, -0.3, 0.2) over a hump of different heights to (0.5, 0.3, 0.2).
fn model() -> SkillModel {
    let demos: Vec<Vec<Vec<f64>>> = [0.15, 0.2, 0.27]
        .iter()
        .map(|h| {
            (0..80)
                .map(|i| {
                    let s = i as f64 / 79.0;
                    vec![
                        0.5,
                        -0.3 + 0.6 * s,
                        0.2 + h * (std::f64::consts::PI * s).sin(),
                    ]
                })
                .collect()
        })
        .collect();
    let m = apprentice_ppca::learn("transfer", &demos, &apprentice_ppca::LearnConfig::default())
        .unwrap();
    assert_eq!((m.demos, m.components()), (3, 1));
    SkillModel::Ppca(m)
}

#[test]
fn a_ppca_model_is_submitted_stored_and_served() {
    let model = model();
    let json = serde_json::to_string(&model).unwrap();
    assert!(
        json.starts_with(r#"{"family":"ppca","name":"transfer""#),
        "{}",
        &json[..60]
    );
    let dir = store_dir("submit");
    let mut kb = KbBus::new(service(&dir), Arc::new(ManualClock::new(7)));
    let req = kb_submit_task_t {
        header: header("s1"),
        model_json: json.clone(),
    };
    match kb.handle(channels::KB_TASK_SUBMIT.name(), &req.encode().unwrap()) {
        Outcome::Task(t) => {
            assert_eq!((t.request_id.as_str(), t.name.as_str()), ("s1", "transfer"));
            assert_eq!(SkillModel::from_json(&t.model_json).unwrap(), model);
        }
        other => panic!("{other:?}"),
    }
    drop(kb);
    // Reopened: the fetch serves the same model.
    let mut kb = KbBus::new(service(&dir), Arc::new(ManualClock::new(8)));
    assert_eq!(kb.service().list(Kind::Task), vec!["transfer".to_string()]);
    let req = kb_fetch_task_t {
        header: header("f1"),
        task_name: "transfer".into(),
    };
    match kb.handle(channels::KB_TASK_FETCH.name(), &req.encode().unwrap()) {
        Outcome::Task(t) => {
            let served = SkillModel::from_json(&t.model_json).unwrap();
            assert_eq!(served.family(), "ppca");
            assert_eq!(
                served.into_ppca().unwrap(),
                model.clone().into_ppca().unwrap()
            );
        }
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_inconsistent_ppca_model_is_refused_by_name() {
    let SkillModel::Ppca(mut m) = model() else {
        unreachable!()
    };
    // The JSON form with one point short in basis[0] (the flat model cannot hold one).
    let mut rows = apprentice_contract::PpcaModelRows::from(&m);
    rows.basis[0].pop();
    let mut ragged = serde_json::to_value(&rows).unwrap();
    ragged["family"] = "ppca".into();
    let dir = store_dir("bad");
    let mut svc = service(&dir);
    let err = svc.submit_task(&ragged.to_string()).unwrap_err();
    assert!(
        matches!(&err, KbError::Contract(ContractError::InvalidModel { model, message })
            if model == "transfer" && message == "basis[0]: has 99 points, mean has 100"),
        "{err}"
    );
    m.sigma2 = f64::NAN;
    // NaN is not JSON: serde writes null, the reader refuses it.
    let mut kb = KbBus::new(svc, Arc::new(ManualClock::new(7)));
    let req = kb_submit_task_t {
        header: header("s2"),
        model_json: serde_json::to_string(&SkillModel::Ppca(m)).unwrap(),
    };
    match kb.handle(channels::KB_TASK_SUBMIT.name(), &req.encode().unwrap()) {
        Outcome::Error(e) => {
            assert_eq!(
                (e.request_id.as_str(), e.code),
                ("s2", error_reply_t::CODE_MALFORMED)
            );
            assert!(e.message.contains("skill model"), "{}", e.message);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(kb.service().list(Kind::Task), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&dir);
}
