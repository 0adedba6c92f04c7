//! The KB service over the bus (memq): every request kind, replies echo request ids, bad requests
//! get error replies, undecodable bytes do not stop the service.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::LearnConfig;
use apprentice_kb::bus::KbBus;
use apprentice_kb::service::KbService;
use apprentice_kb::store::Store;
use apprentice_kb::TaskConfig;
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{
    error_reply_t, kb_delete_t, kb_demo_t, kb_fetch_task_t, kb_learn_entry_t, kb_learn_task_t,
    kb_query_t,
};
use apprentice_lcmtypes::channels;
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use std::sync::Arc;
use std::time::Duration;

mod support;
use support::header;

/// The KB service over a store in `dir`, on its own thread, answering on `lcm`: `tune` sets the
/// service up, at most `queue` learns wait. Stop it with the returned shutdown, then join.
fn serve(
    lcm: &Lcm,
    dir: &std::path::Path,
    tune: impl FnOnce(KbService) -> KbService + Send + 'static,
    queue: usize,
) -> (
    Shutdown,
    Arc<ServiceStats>,
    std::thread::JoinHandle<Result<(), apprentice_lcm::LcmError>>,
) {
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let server = {
        let (lcm, shutdown, stats, dir) = (
            lcm.clone(),
            shutdown.clone(),
            stats.clone(),
            dir.to_path_buf(),
        );
        std::thread::spawn(move || {
            let svc = tune(KbService::new(
                Store::open(&dir).unwrap(),
                LearnConfig::default(),
                TaskConfig::default(),
            ));
            let mut kb = KbBus::new(svc, Arc::new(ManualClock::new(42)));
            apprentice_kb::bus::run_with_queue(&lcm, &mut kb, &stats, &shutdown, queue)
        })
    };
    (shutdown, stats, server)
}

#[test]
fn every_request_kind_over_the_bus() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-bus-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let lcm = Lcm::new("memq://kb-bus-test").unwrap();
    let replies = lcm.subscribe_on(channels::KB_REPLY, 1000).unwrap();
    let models = lcm.subscribe_on(channels::KB_TASK_MODEL, 10).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let (shutdown, stats, server) = serve(&lcm, &dir, |s| s, apprentice_kb::bus::LEARN_QUEUE);
    std::thread::sleep(Duration::from_millis(50));
    let wait = Duration::from_secs(30);

    // Undecodable bytes first: dropped, counted, nothing answered.
    lcm.publish_raw(channels::KB_DEMO.name(), b"garbage")
        .unwrap();

    let fixture = support::demos();
    let mut n = 0;
    for spec in &fixture.entries {
        for d in &spec.demos {
            n += 1;
            let id = format!("demo-{n}");
            lcm.publish_on(
                channels::KB_DEMO,
                &kb_demo_t {
                    header: header(&id),
                    demo_json: d.to_json().unwrap(),
                },
            )
            .unwrap();
            let r = replies.recv_timeout(wait).unwrap().msg;
            assert_eq!(
                (r.request_id.as_str(), r.keys.as_slice()),
                (id.as_str(), [d.id.clone()].as_slice())
            );
        }
        let id = format!("learn-{}", spec.object_type);
        let req = kb_learn_entry_t {
            header: header(&id),
            object_type: spec.object_type.clone(),
            mode: spec.mode.clone(),
            seed: 1,
        };
        lcm.publish_on(channels::KB_LEARN_ENTRY, &req).unwrap();
        let r = replies.recv_timeout(wait).unwrap().msg;
        assert_eq!((r.request_id.as_str(), r.nitems), (id.as_str(), 1));
        let entry: serde_json::Value = serde_json::from_str(&r.items_json[0]).unwrap();
        assert_eq!(entry["object_type"], spec.object_type.as_str());
    }
    lcm.publish_on(
        channels::KB_QUERY,
        &kb_query_t {
            header: header("q1"),
            kind: kb_query_t::KIND_ENTRY,
            filter: String::new(),
        },
    )
    .unwrap();
    let r = replies.recv_timeout(wait).unwrap().msg;
    assert_eq!((r.request_id.as_str(), r.nkeys, r.nitems), ("q1", 6, 6));

    let task = &fixture.task;
    lcm.publish_on(
        channels::KB_DEMO,
        &kb_demo_t {
            header: header("t-demo"),
            demo_json: task.to_json().unwrap(),
        },
    )
    .unwrap();
    replies.recv_timeout(wait).unwrap();
    lcm.publish_on(
        channels::KB_TASK_LEARN,
        &kb_learn_task_t {
            header: header("t-learn"),
            demo_id: task.id.clone(),
            task_name: "extract-a".into(),
        },
    )
    .unwrap();
    let m = models.recv_timeout(wait).unwrap().msg;
    assert_eq!(
        (m.request_id.as_str(), m.name.as_str()),
        ("t-learn", "extract-a")
    );
    let model: serde_json::Value = serde_json::from_str(&m.model_json).unwrap();
    assert_eq!(model["matches"].as_array().unwrap().len(), 2);
    lcm.publish_on(
        channels::KB_TASK_FETCH,
        &kb_fetch_task_t {
            header: header("t-fetch"),
            task_name: "extract-a".into(),
        },
    )
    .unwrap();
    let f = models.recv_timeout(wait).unwrap().msg;
    assert_eq!(
        (f.request_id.as_str(), f.model_json == m.model_json),
        ("t-fetch", true)
    );

    // Errors: unknown task, malformed demo JSON, bad kind; each echoes its id.
    lcm.publish_on(
        channels::KB_TASK_FETCH,
        &kb_fetch_task_t {
            header: header("e1"),
            task_name: "nope".into(),
        },
    )
    .unwrap();
    lcm.publish_on(
        channels::KB_DEMO,
        &kb_demo_t {
            header: header("e2"),
            demo_json: "{not json".into(),
        },
    )
    .unwrap();
    lcm.publish_on(
        channels::KB_DELETE,
        &kb_delete_t {
            header: header("e3"),
            kind: 9,
            key: "x".into(),
        },
    )
    .unwrap();
    // The task demo again under its id: refused (issue 19, finding 9: it replaced it silently).
    lcm.publish_on(
        channels::KB_DEMO,
        &kb_demo_t {
            header: header("e4"),
            demo_json: task.to_json().unwrap(),
        },
    )
    .unwrap();
    let got: Vec<error_reply_t> = (0..4)
        .map(|_| errors.recv_timeout(wait).unwrap().msg)
        .collect();
    let codes: Vec<(&str, i32)> = got
        .iter()
        .map(|e| (e.request_id.as_str(), e.code))
        .collect();
    assert_eq!(
        codes,
        [
            ("e1", error_reply_t::CODE_NOT_FOUND),
            ("e2", error_reply_t::CODE_MALFORMED),
            ("e3", error_reply_t::CODE_MALFORMED),
            ("e4", error_reply_t::CODE_REFUSED)
        ]
    );
    assert!(
        got[3]
            .message
            .starts_with(&format!("ALREADY_EXISTS: demo {:?}", task.id)),
        "{}",
        got[3].message
    );
    assert!(got
        .iter()
        .all(|e| e.service == "kb" && e.utime == 42 && !e.message.is_empty()));

    lcm.publish_on(
        channels::KB_DELETE,
        &kb_delete_t {
            header: header("d1"),
            kind: kb_query_t::KIND_TASK,
            key: "extract-a".into(),
        },
    )
    .unwrap();
    assert_eq!(replies.recv_timeout(wait).unwrap().msg.request_id, "d1");
    shutdown.request();
    server.join().unwrap().unwrap();
    // garbage + 4 error replies
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 5);
    // Nothing was lost: the store reopens with every demo and entry.
    let store = Store::open(&dir).unwrap();
    assert_eq!(
        store.keys(apprentice_kb::store::Kind::Demo).len(),
        6 * 7 + 1
    );
    assert_eq!(store.keys(apprentice_kb::store::Kind::Entry).len(), 6);
    assert!(store.keys(apprentice_kb::store::Kind::Task).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One labelled demo of `n` keyframes for a new entry ("big"/`mode`): the first fixture demo's
/// keyframes repeated with their times moved on, its label renamed.
fn big_demo(id: &str, mode: &str, n: usize) -> apprentice_contract::Demonstration {
    let mut d = support::demos().entries[0].demos[0].clone();
    let label = d.label.as_mut().unwrap();
    label.object_type = "big".into();
    label.mode = mode.into();
    d.id = id.into();
    let base = d.keyframes.clone();
    d.keyframes = (0..n)
        .map(|i| {
            let mut k = base[i % base.len()].clone();
            k.utime += (i / base.len()) as i64 * 10_000_000;
            k
        })
        .collect();
    d
}

/// Issue 19, finding 7: one large KB_DEMO plus KB_LEARN_ENTRY blocked the single-threaded KB
/// (48 s), a query waited as long, the heartbeat said "ok serving". Now learning runs on a
/// worker: a query sent while a learn runs is answered before the learn's reply, the heartbeat
/// says what is learned and how many wait, learns beyond the queue are BUSY, and a learn over
/// the keyframe limit is refused by name before any work.
#[test]
fn queries_are_answered_while_a_learn_runs() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-worker-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let lcm = Lcm::new("memq://kb-worker-test").unwrap();
    let replies = lcm.subscribe_on(channels::KB_REPLY, 1000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    // one learn running, one waiting
    let (shutdown, stats, server) = serve(&lcm, &dir, |s| s, 1);
    std::thread::sleep(Duration::from_millis(50));
    let wait = Duration::from_secs(120);
    // Three entries of one 64-keyframe demo each (64 x 64 = 4096 of the 8192 limit: seconds in
    // a debug build), and one over the limit.
    for (id, mode, n) in [
        ("big-a", "a", 64),
        ("big-b", "b", 64),
        ("big-c", "c", 64),
        ("huge", "d", 91),
    ] {
        lcm.publish_on(
            channels::KB_DEMO,
            &kb_demo_t {
                header: header(id),
                demo_json: big_demo(id, mode, n).to_json().unwrap(),
            },
        )
        .unwrap();
        assert_eq!(replies.recv_timeout(wait).unwrap().msg.request_id, id);
    }
    let learn = |id: &str, mode: &str| {
        lcm.publish_on(
            channels::KB_LEARN_ENTRY,
            &kb_learn_entry_t {
                header: header(id),
                object_type: "big".into(),
                mode: mode.into(),
                seed: 1,
            },
        )
        .unwrap();
    };
    // Over the limit: refused at once, by name, nothing learned.
    learn("learn-d", "d");
    let e = errors.recv_timeout(wait).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.code),
        ("learn-d", error_reply_t::CODE_REFUSED)
    );
    assert!(
        e.message.starts_with(
            "TOO_LARGE: learning big/d would cluster 91 keyframes from 1 demos into 91 clusters (91 x 91 = 8281), more than the limit of 8192"
        ),
        "{}",
        e.message
    );
    learn("learn-a", "a");
    // The heartbeat names the learn while it runs.
    let deadline = std::time::Instant::now() + wait;
    while !stats.state().1.starts_with("busy learning big/a") {
        assert!(std::time::Instant::now() < deadline, "{:?}", stats.state());
        std::thread::sleep(Duration::from_millis(1));
    }
    learn("learn-b", "b");
    learn("learn-c", "c");
    lcm.publish_on(
        channels::KB_QUERY,
        &kb_query_t {
            header: header("q-during"),
            kind: kb_query_t::KIND_DEMO,
            filter: String::new(),
        },
    )
    .unwrap();
    // learn-c finds the queue full (a running, b waiting): BUSY.
    let e = errors.recv_timeout(wait).unwrap().msg;
    assert_eq!(
        (e.request_id.as_str(), e.code),
        ("learn-c", error_reply_t::CODE_BUSY)
    );
    assert_eq!(
        e.message,
        "BUSY: 1 learns queued behind big/a (queue capacity 1); try again later"
    );
    let order: Vec<String> = (0..3)
        .map(|_| replies.recv_timeout(wait).unwrap().msg.request_id)
        .collect();
    // The query was sent after learn-a started and is answered before it finishes.
    assert_eq!(order, ["q-during", "learn-a", "learn-b"]);
    shutdown.request();
    server.join().unwrap().unwrap();
    let store = Store::open(&dir).unwrap();
    let mut entries: Vec<String> = store.entries().unwrap().iter().map(|e| e.key()).collect();
    entries.sort();
    assert_eq!(entries, ["big/a", "big/b"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, "the KB learns on a worker with a time budget": a learn that outruns the budget stops
/// with a TIMEOUT error reply naming the entry and the budget, stores nothing, and frees the
/// worker: the heartbeat says "serving" again, a query is answered and the next learn runs (and
/// stops the same way). A 64-keyframe demo (64 x 64 = 4096 of the 8192 work limit: seconds in a
/// debug build, well over 100 ms in a release one) under a 1 ms budget.
#[test]
fn a_learn_over_its_time_budget_stops_with_timeout_and_frees_the_worker() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-budget-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let lcm = Lcm::new("memq://kb-budget-test").unwrap();
    let replies = lcm.subscribe_on(channels::KB_REPLY, 1000).unwrap();
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 10).unwrap();
    let (shutdown, stats, server) = serve(
        &lcm,
        &dir,
        |s| s.with_learn_budget(Some(Duration::from_millis(1))),
        apprentice_kb::bus::LEARN_QUEUE,
    );
    std::thread::sleep(Duration::from_millis(50));
    let wait = Duration::from_secs(120);
    for (id, mode) in [("big-a", "a"), ("big-b", "b")] {
        lcm.publish_on(
            channels::KB_DEMO,
            &kb_demo_t {
                header: header(id),
                demo_json: big_demo(id, mode, 64).to_json().unwrap(),
            },
        )
        .unwrap();
        assert_eq!(replies.recv_timeout(wait).unwrap().msg.request_id, id);
    }
    for (id, mode) in [("learn-a", "a"), ("learn-b", "b")] {
        lcm.publish_on(
            channels::KB_LEARN_ENTRY,
            &kb_learn_entry_t {
                header: header(id),
                object_type: "big".into(),
                mode: mode.into(),
                seed: 1,
            },
        )
        .unwrap();
        let e = errors.recv_timeout(wait).unwrap().msg;
        assert_eq!(
            (e.request_id.as_str(), e.code),
            (id, error_reply_t::CODE_TIMEOUT)
        );
        let prefix =
            format!("TIMEOUT: learning big/{mode} (64 keyframes into 64 clusters) stopped after ");
        assert!(e.message.starts_with(&prefix), "{}", e.message);
        assert!(
            e.message
                .contains(", over the learn budget of 0.001 s; nothing stored"),
            "{}",
            e.message
        );
    }
    // The worker is free again and the loop serves.
    let deadline = std::time::Instant::now() + wait;
    while stats.state().1 != "serving" {
        assert!(std::time::Instant::now() < deadline, "{:?}", stats.state());
        std::thread::sleep(Duration::from_millis(1));
    }
    lcm.publish_on(
        channels::KB_QUERY,
        &kb_query_t {
            header: header("q-after"),
            kind: kb_query_t::KIND_ENTRY,
            filter: String::new(),
        },
    )
    .unwrap();
    let q = replies.recv_timeout(wait).unwrap().msg;
    assert_eq!(q.request_id, "q-after");
    shutdown.request();
    server.join().unwrap().unwrap();
    let store = Store::open(&dir).unwrap();
    assert!(store.entries().unwrap().is_empty());
    assert_eq!(store.keys(apprentice_kb::store::Kind::Demo).len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}
