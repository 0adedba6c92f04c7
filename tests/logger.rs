#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The MCAP logger against independent readers and real peers: Python `mcap` 1.6 (CRCs on) and
//! `pymcap-cli doctor` read what Rust wrote; `apprentice-logger` killed with SIGKILL leaves a
//! readable prefix; SIGTERM finishes the file; `apprentice log2mcap` keeps every event of a
//! real `lcm-logger` log; `apprentice replay play` keeps the original timing and filters.

use apprentice_lcm::eventlog::EventLogReader;
use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::apprentice::{error_reply_t, heartbeat_t, kb_reply_t};
use apprentice_lcmtypes::bot_core::{image_t, robot_state_t};
use apprentice_logger::reader::Contents;
use apprentice_logger::schema::Catalog;
use apprentice_logger::service::{Logger, LoggerConfig};
use apprentice_logger::session::Session;
use apprentice_tests::{isolated, mcap_check, repo_root, temp_dir, workspace_bin, ChildGuard};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";
const T0: i64 = 1_700_000_000_000_000;

fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

fn state(utime: i64) -> robot_state_t {
    robot_state_t {
        utime,
        num_joints: 7,
        joint_name: (0..7).map(|i| format!("joint_{i}")).collect(),
        joint_position: (0..7).map(|i| i as f32 * 0.1).collect(),
        joint_velocity: vec![0.0; 7],
        joint_effort: vec![0.0; 7],
        ..Default::default()
    }
}

/// The Rust reader's view of messages in the shape mcap_check.py prints.
fn rust_messages(c: &Contents) -> Vec<Value> {
    c.messages
        .iter()
        .map(|m| {
            serde_json::json!([
                m.channel.topic,
                m.sequence,
                m.log_time,
                m.publish_time,
                m.data.len(),
                crc32fast::hash(&m.data)
            ])
        })
        .collect()
}

#[test]
fn python_mcap_reads_every_message_schema_attachment_and_metadata_rust_wrote() {
    let dir = temp_dir("mcap-python");
    let session = Session::new(T0, "test")
        .with_robot("iiwa14")
        .unwrap()
        .with_scene("three_objects")
        .unwrap();
    let mut session = session;
    session.seed = Some(42);
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
    let mut l = Logger::new(LoggerConfig::new(&dir), catalog, session).unwrap();
    let mut sent = 0u64;
    for i in 0..2000i64 {
        let t = T0 + i * 1000;
        l.log("EST_ROBOT_STATE", &state(t).encode().unwrap(), t + 3)
            .unwrap();
        sent += 1;
        if i % 100 == 0 {
            let img = image_t {
                utime: t,
                width: 320,
                height: 240,
                row_stride: 320,
                size: 320 * 240,
                data: noise(320 * 240, i as u64),
                ..Default::default()
            };
            l.log("CAMERA_IMAGE", &img.encode().unwrap(), t + 5)
                .unwrap();
            let hb = heartbeat_t {
                utime: t,
                service: "kb".into(),
                detail: "ok \"quoted\" ü".into(),
                ..Default::default()
            };
            l.log("HEARTBEAT", &hb.encode().unwrap(), t + 6).unwrap();
            let reply = kb_reply_t {
                utime: t,
                request_id: format!("r{i}"),
                nkeys: 1,
                keys: vec!["cup".into()],
                ..Default::default()
            };
            l.log("KB_REPLY", &reply.encode().unwrap(), t + 7).unwrap();
            let err = error_reply_t {
                utime: t,
                request_id: format!("r{i}"),
                service: "kb".into(),
                code: error_reply_t::CODE_NOT_FOUND,
                message: "no such entry".into(),
            };
            l.log("ERROR_REPLY", &err.encode().unwrap(), t + 8).unwrap();
            l.log("OTHER_TEAM", &noise(100, 9), t + 9).unwrap();
            sent += 5;
        }
        l.tick(t).unwrap();
    }
    let stats = l.finish().unwrap();
    assert_eq!(stats.messages, sent);
    let path = &stats.files[0];
    let rust = Contents::read(path).unwrap();
    assert!(rust.error.is_none());
    let py = mcap_check(path, false);
    assert_eq!(py["complete"], true);
    // Messages: the same list, in the same order, with the same bytes (CRC32) and times.
    let expected_json = rust
        .messages
        .iter()
        .filter(|m| m.channel.message_encoding == "json")
        .count();
    assert_eq!(expected_json, 60, "HEARTBEAT, KB_REPLY, ERROR_REPLY x 20");
    assert_eq!(rust.messages.len() as u64, sent + 60);
    assert_eq!(
        py["messages"]["list"].as_array().unwrap(),
        &rust_messages(&rust)
    );
    assert_eq!(py["messages"]["count"], sent + 60);
    assert_eq!(py["json"]["parsed"], 60);
    assert_eq!(py["json"]["missing_keys"], 0);
    // Schemas (name, encoding, bytes), channels, attachments, metadata.
    let schemas: Vec<Value> = rust
        .schemas
        .iter()
        .map(|s| {
            serde_json::json!({"id": s.id, "name": s.name, "encoding": s.encoding,
                "size": s.data.len(), "crc32": crc32fast::hash(&s.data)})
        })
        .collect();
    assert_eq!(py["schemas"].as_array().unwrap(), &schemas);
    assert_eq!(
        schemas.len(),
        2 + 3 * 2,
        "state, image, 3 types x (lcm + json)"
    );
    let channels = py["channels"].as_array().unwrap();
    assert_eq!(channels.len(), rust.channels.len());
    assert_eq!(channels.len(), 2 + 3 * 2 + 1);
    for (p, r) in channels.iter().zip(&rust.channels) {
        assert_eq!(p["topic"], r.topic.as_str());
        assert_eq!(p["schema_id"], r.schema_id);
        assert_eq!(
            p["metadata"],
            serde_json::to_value(&r.metadata).unwrap(),
            "{}",
            r.topic
        );
    }
    let atts: Vec<Value> = rust
        .attachments
        .iter()
        .map(|(n, t, d)| {
            serde_json::json!({"name": n, "media_type": t, "size": d.len(),
                "crc32": crc32fast::hash(d)})
        })
        .collect();
    assert_eq!(py["attachments"].as_array().unwrap(), &atts);
    assert_eq!(atts.len(), 3);
    assert_eq!(py["raw"]["attachment_crcs_ok"], 3);
    assert_eq!(py["raw"]["summary_crc"], "ok");
    assert_eq!(py["metadata"][0]["name"], "apprentice.session");
    assert_eq!(py["metadata"][0]["metadata"]["seed"], "42");
    assert_eq!(py["metadata"][0]["metadata"]["robot"], "iiwa14");
    // The indexed (seeking) reader agrees with the stream.
    assert_eq!(py["summary"]["message_count"], sent + 60);
    assert_eq!(py["summary"]["iterated_messages"], sent + 60);
    assert_eq!(py["summary"]["indexed_attachments"], 3);
    assert_eq!(py["summary"]["indexed_metadata"], 1);
    // pymcap-cli doctor: no errors.
    let doctor = Command::new(repo_root().join(".venv/bin/pymcap-cli"))
        .args(["doctor", "--format", "jsonl"])
        .arg(path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&doctor.stdout);
    assert!(doctor.status.success(), "doctor: {text}");
    let errors: Vec<&str> = text.lines().filter(|l| l.contains("\"error\"")).collect();
    assert!(errors.is_empty(), "doctor errors: {errors:?}");
}

fn start_logger(out: &Path, extra: &[&str]) -> ChildGuard {
    let child = Command::new(workspace_bin("apprentice-logger"))
        .args(["--bus", URL, "--out"])
        .arg(out)
        .args(["--robot", "sawyer"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Until its first heartbeat is on the bus, it is not subscribed yet.
    let lcm = Lcm::new(URL).unwrap();
    let hb = lcm
        .subscribe_on(apprentice_lcmtypes::channels::HEARTBEAT, 10)
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let m = hb.recv_timeout(Duration::from_millis(500));
        if matches!(&m, Ok(r) if r.msg.service == "logger") {
            break;
        }
        assert!(Instant::now() < deadline, "logger sent no heartbeat");
    }
    // The heartbeat starts just before the bus subscription.
    std::thread::sleep(Duration::from_millis(300));
    ChildGuard(Some(child))
}

fn only_file(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

#[test]
fn kill_9_leaves_every_message_before_the_last_flush_readable() {
    if !isolated("kill_9_leaves_every_message_before_the_last_flush_readable") {
        return;
    }
    let dir = temp_dir("mcap-kill9");
    let mut logger = start_logger(&dir, &[]);
    let lcm = Lcm::new(URL).unwrap();
    // 200 Hz for 3.5 s; remember when each message went out.
    let start = Instant::now();
    let mut sent = Vec::new();
    for i in 0..700i64 {
        let due = start + Duration::from_millis(5 * i as u64);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let bytes = state(i).encode().unwrap();
        lcm.publish_raw("EST_ROBOT_STATE", &bytes).unwrap();
        sent.push((Instant::now(), bytes));
    }
    let killed_at = Instant::now();
    let mut child = logger.0.take().unwrap();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let path = only_file(&dir);
    let rust = Contents::read(&path).unwrap();
    let err = rust.error.as_ref().expect("no footer after SIGKILL");
    assert!(err.is_truncation(), "{err}");
    let states: Vec<&Vec<u8>> = rust
        .messages
        .iter()
        .filter(|m| m.channel.topic == "EST_ROBOT_STATE")
        .map(|m| &m.data)
        .collect();
    // A prefix of what was sent, byte for byte, holding at least everything sent more than
    // 1.5 s (flush period 1 s + scheduling) before the kill.
    assert!(states.len() <= sent.len());
    for (got, (_, want)) in states.iter().zip(&sent) {
        assert_eq!(*got, want);
    }
    let old_enough = sent
        .iter()
        .filter(|(t, _)| killed_at.duration_since(*t) > Duration::from_millis(1500))
        .count();
    assert!(
        states.len() >= old_enough,
        "{} readable, {old_enough} sent >= 1.5 s before the kill",
        states.len()
    );
    assert!(old_enough >= 350);
    // Python's reader sees the same prefix.
    let py = mcap_check(&path, true);
    assert_eq!(py["complete"], false);
    assert_eq!(
        py["messages"]["list"].as_array().unwrap(),
        &rust_messages(&rust)
    );
    assert_eq!(py["attachments"].as_array().unwrap().len(), 2);
    eprintln!(
        "kill -9: {} of {} messages readable ({old_enough} sent >= 1.5 s before); rust: {err}; python: {}",
        states.len(),
        sent.len(),
        py["error"]
    );
    // Issue 19 finding 11: the ordinary reader fails on it; `apprentice log recover` makes it
    // a complete file that the ordinary reader reads whole.
    let out = dir.join("recovered.mcap");
    let printed = assert_recovers(&path, &out, &rust);
    assert!(
        printed.contains("bytes dropped at the torn tail"),
        "{printed}"
    );
}

#[test]
fn kill_9_with_rotation_leaves_only_the_newest_file_without_its_summary() {
    if !isolated("kill_9_with_rotation_leaves_only_the_newest_file_without_its_summary") {
        return;
    }
    let dir = temp_dir("mcap-kill9-rotate");
    let mut logger = start_logger(&dir, &["--rotate-s", "1"]);
    let lcm = Lcm::new(URL).unwrap();
    let mut sent = Vec::new();
    for i in 0..350i64 {
        let bytes = state(i).encode().unwrap();
        lcm.publish_raw("EST_ROBOT_STATE", &bytes).unwrap();
        sent.push(bytes);
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut child = logger.0.take().unwrap();
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort(); // <prefix>-<start>-<index>.mcap: index order
    assert!(files.len() >= 3, "{files:?}");
    let (newest, older) = files.split_last().unwrap();
    let mut states = Vec::new();
    for (i, f) in older.iter().enumerate() {
        // Every rotated file is complete: the ordinary reader opens it.
        let py = ordinary_python_read(f);
        assert!(py["error"].is_null(), "{}: {py}", f.display());
        let c = Contents::read(f).unwrap();
        assert!(c.error.is_none(), "{}: {:?}", f.display(), c.error);
        assert_eq!(c.metadata[0].1["file_index"], i.to_string());
        states.extend(
            c.messages
                .into_iter()
                .filter(|m| m.channel.topic == "EST_ROBOT_STATE")
                .map(|m| m.data),
        );
    }
    let last = Contents::read(newest).unwrap();
    assert!(last.error.as_ref().unwrap().is_truncation());
    states.extend(
        last.messages
            .iter()
            .filter(|m| m.channel.topic == "EST_ROBOT_STATE")
            .map(|m| m.data.clone()),
    );
    // Across the files, a prefix of what was sent, byte for byte.
    assert!(
        states.len() <= sent.len() && states.len() >= 100,
        "{}",
        states.len()
    );
    assert_eq!(states[..], sent[..states.len()]);
    eprintln!(
        "kill -9 with --rotate-s 1: {} files, {} of {} states readable, the newest cut",
        files.len(),
        states.len(),
        sent.len()
    );
}

/// The ordinary Python reader (`make_reader(f, validate_crcs=True).iter_messages()`, which
/// reads the summary first): each message as [topic, sequence, log_time, publish_time, hex],
/// or `{"error": ...}` when it raises.
const ORDINARY_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
try:
    with open(sys.argv[1], "rb") as f:
        r = make_reader(f, validate_crcs=True)
        out = [[c.topic, m.sequence, m.log_time, m.publish_time, m.data.hex()]
               for _, c, m in r.iter_messages()]
        s = r.get_summary()
        print(json.dumps({"messages": out, "count": s.statistics.message_count,
                          "chunks": len(s.chunk_indexes), "attachments": len(s.attachment_indexes),
                          "metadata": len(s.metadata_indexes)}))
except Exception as e:
    print(json.dumps({"error": f"{type(e).__name__}: {e}"}))
"#;

fn ordinary_python_read(path: &Path) -> Value {
    let out = Command::new(apprentice_tests::python())
        .arg("-c")
        .arg(ORDINARY_READER)
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `cut` (Rust's streaming reading of it: `prefix`) fails the ordinary Python reader;
/// `apprentice log recover cut out` succeeds, and the ordinary reader reads from `out` every
/// message of the prefix with equal bytes, sequence and times. Returns the command's stdout.
fn assert_recovers(cut: &Path, out: &Path, prefix: &Contents) -> String {
    let before = ordinary_python_read(cut);
    assert!(
        before["error"].is_string(),
        "the ordinary reader read a cut file: {before}"
    );
    let r = Command::new(workspace_bin("apprentice"))
        .args(["log", "recover"])
        .arg(cut)
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(
        r.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let n = prefix.messages.len();
    assert!(
        stdout.starts_with(&format!(
            "recovered {n} messages on {} channels",
            prefix.channels.len()
        )),
        "{stdout}"
    );
    let after = ordinary_python_read(out);
    assert!(after["error"].is_null(), "{after}");
    let want: Vec<Value> = prefix
        .messages
        .iter()
        .map(|m| {
            serde_json::json!([
                m.channel.topic,
                m.sequence,
                m.log_time,
                m.publish_time,
                m.data
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect::<String>()
            ])
        })
        .collect();
    assert!(n > 0);
    assert_eq!(after["messages"].as_array().unwrap(), &want);
    assert_eq!(after["count"], n);
    assert_eq!(after["attachments"], prefix.attachments.len());
    assert_eq!(after["metadata"], prefix.metadata.len());
    // And the product's reader finds it complete, with the same schemas and channels.
    let back = Contents::read(out).unwrap();
    assert!(back.error.is_none(), "{:?}", back.error);
    assert_eq!(back.schemas, prefix.schemas);
    assert_eq!(back.channels, prefix.channels);
    assert_eq!(back.attachments, prefix.attachments);
    assert_eq!(back.metadata, prefix.metadata);
    eprintln!("{}: {stdout}", cut.display());
    stdout
}

#[test]
fn log_recover_completes_cut_logs_for_the_ordinary_reader() {
    let golden = repo_root().join("logs/golden/plan_session.mcap");
    let full = Contents::read(&golden).unwrap();
    assert!(full.error.is_none());
    let index = apprentice_logger::reader::read_summary(&golden).unwrap();
    assert!(index.chunks.len() >= 3, "{:?}", index.chunks);
    let bytes = std::fs::read(&golden).unwrap();
    let dir = temp_dir("mcap-recover");
    let (last, last_len) = *index.chunks.last().unwrap();
    let cuts = [
        // No summary: the file ends after its last chunk's message indexes (data end cut off).
        ("no-summary", index.data_end as usize),
        // A torn last chunk, and a torn record header.
        ("mid-chunk", (last + last_len / 2) as usize),
        ("mid-record-header", last as usize + 5),
    ];
    for (name, at) in cuts {
        let cut = dir.join(format!("{name}.mcap"));
        std::fs::write(&cut, &bytes[..at]).unwrap();
        let prefix = Contents::read(&cut).unwrap();
        assert!(prefix.error.as_ref().unwrap().is_truncation(), "{name}");
        let out = dir.join(format!("{name}.recovered.mcap"));
        let printed = assert_recovers(&cut, &out, &prefix);
        if name == "no-summary" {
            // Every message of the complete file survives.
            assert_eq!(prefix.messages.len(), full.messages.len());
            assert!(
                printed.contains("0 bytes dropped at the torn tail"),
                "{printed}"
            );
        } else {
            assert!(prefix.messages.len() < full.messages.len(), "{name}");
            let dropped = at as u64 - last;
            assert!(
                printed.contains(&format!(
                    "{dropped} bytes dropped at the torn tail (from offset {last} of {at})"
                )),
                "{name}: {printed}"
            );
        }
    }
    // Refusals: OUT == IN, and an input that is not MCAP; neither writes anything.
    let cut = dir.join("mid-chunk.mcap");
    let before = std::fs::read(&cut).unwrap();
    let same = Command::new(workspace_bin("apprentice"))
        .args(["log", "recover"])
        .arg(&cut)
        .arg(dir.join(".").join("mid-chunk.mcap"))
        .output()
        .unwrap();
    assert_eq!(same.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&same.stderr).contains("onto itself"),
        "{}",
        String::from_utf8_lossy(&same.stderr)
    );
    assert_eq!(std::fs::read(&cut).unwrap(), before);
    let text = dir.join("notes.txt");
    std::fs::write(&text, "not a log at all\n").unwrap();
    let out = dir.join("notes.mcap");
    let bad = Command::new(workspace_bin("apprentice"))
        .args(["log", "recover"])
        .arg(&text)
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("notes.txt: not an MCAP file: its first 8 bytes are not the MCAP magic"),
        "{err}"
    );
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(&dir)
            .unwrap()
            .filter(|e| e
                .as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(".notes"))
            .count(),
        0
    );
}

#[test]
fn sigterm_finishes_the_file_with_every_message() {
    if !isolated("sigterm_finishes_the_file_with_every_message") {
        return;
    }
    let dir = temp_dir("mcap-sigterm");
    let mut logger = start_logger(&dir, &["--scene", "three_objects", "--seed", "7"]);
    let lcm = Lcm::new(URL).unwrap();
    for i in 0..300i64 {
        lcm.publish_raw("EST_ROBOT_STATE", &state(i).encode().unwrap())
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(300));
    let st = logger.terminate(10).expect("logger exits on SIGTERM");
    assert!(st.success(), "{st:?}");
    let path = only_file(&dir);
    let py = mcap_check(&path, false);
    assert_eq!(py["complete"], true);
    assert_eq!(py["messages"]["by_topic"]["EST_ROBOT_STATE"], 300);
    assert_eq!(py["metadata"][0]["metadata"]["seed"], "7");
    assert_eq!(py["metadata"][0]["metadata"]["scene"], "three_objects");
    let names: Vec<&str> = py["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "robot/sawyer.toml",
            "robot/sawyer.urdf",
            "scene/three_objects.toml"
        ]
    );
}

#[test]
fn log2mcap_keeps_every_event_of_a_real_lcm_logger_log() {
    if !isolated("log2mcap_keeps_every_event_of_a_real_lcm_logger_log") {
        return;
    }
    let dir = temp_dir("mcap-l2m");
    let lcmlog = dir.join("session.lcmlog");
    let bin = repo_root().join(".venv/lib/python3.11/site-packages/bin/lcm-logger");
    let mut child = ChildGuard(Some(
        Command::new(&bin)
            .env("LCM_DEFAULT_URL", URL)
            .arg("--quiet")
            .arg(&lcmlog)
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(700));
    let lcm = Lcm::new(URL).unwrap();
    for i in 0..50i64 {
        lcm.publish("EST_ROBOT_STATE", &state(i)).unwrap();
        if i % 10 == 0 {
            let img = image_t {
                utime: i,
                size: 200_000,
                data: noise(200_000, i as u64),
                ..Default::default()
            };
            lcm.publish("CAMERA_IMAGE", &img).unwrap();
            lcm.publish_raw("OTHER_TEAM", &noise(64, i as u64)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(500));
    let c = child.0.take().unwrap();
    let _ = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status();
    let mut c = c;
    c.wait().unwrap();
    let events: Vec<_> = EventLogReader::open(&lcmlog)
        .unwrap()
        .map(|e| e.unwrap())
        .collect();
    assert_eq!(events.len(), 50 + 5 + 5);
    let out = dir.join("session.mcap");
    let st = Command::new(workspace_bin("apprentice"))
        .arg("log2mcap")
        .arg(&lcmlog)
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let rust = Contents::read(&out).unwrap();
    assert!(rust.error.is_none());
    let raw: Vec<_> = rust
        .messages
        .iter()
        .filter(|m| m.channel.message_encoding == "lcm")
        .collect();
    assert_eq!(raw.len(), events.len());
    for (m, e) in raw.iter().zip(&events) {
        assert_eq!(m.channel.topic, e.channel);
        assert_eq!(m.data, e.data);
        assert_eq!(m.log_time, e.utime as u64 * 1000);
        assert_eq!(m.sequence, e.eventnum as u32);
    }
    let other = rust
        .channels
        .iter()
        .find(|c| c.topic == "OTHER_TEAM")
        .unwrap();
    assert_eq!(other.schema_id, 0);
    let py = mcap_check(&out, false);
    assert_eq!(py["messages"]["count"], events.len());
    assert_eq!(
        py["messages"]["list"].as_array().unwrap(),
        &rust_messages(&rust)
    );
}

#[test]
fn replay_play_republishes_with_the_original_timing_and_filters() {
    if !isolated("replay_play_republishes_with_the_original_timing_and_filters") {
        return;
    }
    let dir = temp_dir("mcap-play");
    let path = dir.join("play.mcap");
    // 40 states 25 ms apart with irregular extra gaps, plus a filtered channel.
    let mut times = Vec::new();
    {
        let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
        let (mut w, _) = apprentice_logger::writer::FileWriter::create(
            &path,
            catalog,
            &Session::new(T0, "t"),
            &Default::default(),
        )
        .unwrap();
        let mut t = T0 as u64 * 1000;
        for i in 0..40i64 {
            t += 25_000_000 + if i % 7 == 0 { 60_000_000 } else { 0 };
            times.push(t);
            w.write("EST_ROBOT_STATE", &state(i).encode().unwrap(), t, None)
                .unwrap();
            w.write("NOISY", &noise(20, i as u64), t + 1_000_000, None)
                .unwrap();
        }
        w.finish().unwrap();
    }
    let lcm = Lcm::new(URL).unwrap();
    let sub = lcm.subscribe_raw(".*", 1000).unwrap();
    let mut player = ChildGuard(Some(
        Command::new(workspace_bin("apprentice"))
            .args(["replay", "play"])
            .arg(&path)
            .args(["--url", URL, "--exclude", "NOI.*", "--rate", "1"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let mut arrivals = Vec::new();
    while arrivals.len() < 40 {
        let m = sub.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(m.channel, "EST_ROBOT_STATE");
        arrivals.push((Instant::now(), m.data.to_vec()));
    }
    let st = player.0.as_mut().unwrap().wait().unwrap();
    assert!(st.success());
    assert!(
        sub.recv_timeout(Duration::from_millis(300)).is_err(),
        "NOISY was excluded"
    );
    let mut errors = Vec::new();
    for i in 1..40 {
        let want = (times[i] - times[i - 1]) as f64 / 1e6;
        let got = arrivals[i]
            .0
            .duration_since(arrivals[i - 1].0)
            .as_secs_f64()
            * 1e3;
        errors.push((got - want).abs());
        assert_eq!(arrivals[i].1, state(i as i64).encode().unwrap());
    }
    errors.sort_by(f64::total_cmp);
    let (median, worst) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    let span_want = (times[39] - times[0]) as f64 / 1e6;
    let span_got = arrivals[39].0.duration_since(arrivals[0].0).as_secs_f64() * 1e3;
    eprintln!(
        "replay play: inter-arrival error median {median:.2} ms, worst {worst:.2} ms over 39 gaps; \
         span {span_got:.1} ms for {span_want:.1} ms logged"
    );
    // Gaps of 25 or 85 ms: each within 25 ms even on a loaded 2-core CI machine, typically
    // well under 1 ms; the whole span (no accumulated drift) within 10 ms.
    assert!(median < 3.0, "median inter-arrival error {median:.2} ms");
    assert!(worst < 25.0, "worst inter-arrival error {worst:.2} ms");
    assert!(
        (span_got - span_want).abs() < 10.0,
        "span {span_got:.1} ms vs {span_want:.1} ms"
    );
}

fn golden(name: &str) -> PathBuf {
    repo_root().join("logs/golden").join(name)
}

/// Writes the golden logs (run with APPRENTICE_REGEN_GOLDEN=1; they are committed).
fn regenerate_golden() {
    use apprentice_lcmtypes::apprentice::{plan_request_t, request_header_t};
    use apprentice_logger::writer::{FileWriter, WriterOptions};
    use apprentice_planner::service::{PlannerService, Reply};
    use rand::SeedableRng;
    std::fs::create_dir_all(golden("")).unwrap();
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
    let mut session = Session::new(T0, "golden").with_robot("iiwa14").unwrap();
    session.seed = Some(1);
    session.git_revision = "golden".into();
    let robot = Arc::new(apprentice_robot::Robot::load("iiwa14").unwrap());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let reqs = apprentice_experiments::problem_sets::pose_targets(&robot, 3, &mut rng).unwrap();
    let path = golden("plan_session.mcap");
    let (mut w, _) =
        FileWriter::create(&path, catalog.clone(), &session, &WriterOptions::default()).unwrap();
    let ns = |us: i64| us as u64 * 1000;
    let mut t = T0;
    for (i, r) in reqs.iter().enumerate() {
        for k in 0..10 {
            t += 10_000;
            w.write(
                "EST_ROBOT_STATE",
                &state(t + k).encode().unwrap(),
                ns(t),
                None,
            )
            .unwrap();
        }
        let msg = plan_request_t {
            header: request_header_t {
                utime: t,
                request_id: format!("golden-{i}"),
                sender: "golden".into(),
                timeout_us: 0,
            },
            robot: if i == 2 {
                "sawyer".into()
            } else {
                "iiwa14".into()
            },
            request_json: serde_json::to_string(r).unwrap(),
        };
        w.write("PLAN_REQUEST", &msg.encode().unwrap(), ns(t), None)
            .unwrap();
        let clock = Arc::new(apprentice_service::ManualClock::new(t));
        let svc = PlannerService::new(robot.clone(), clock, f64::INFINITY);
        t += 50_000;
        match svc.handle(&msg) {
            Reply::Plan(p) => w.write("PLAN", &p.encode().unwrap(), ns(t), None).unwrap(),
            Reply::Error(e) => w
                .write("ERROR_REPLY", &e.encode().unwrap(), ns(t), None)
                .unwrap(),
        }
        let hb = heartbeat_t {
            utime: t,
            service: "planner".into(),
            state: heartbeat_t::STATE_OK,
            ..Default::default()
        };
        w.write("HEARTBEAT", &hb.encode().unwrap(), ns(t), None)
            .unwrap();
        w.write("OTHER_TEAM", &noise(24, i as u64), ns(t), None)
            .unwrap();
        w.flush().unwrap();
    }
    w.finish().unwrap();
    // The same cut inside its last chunk, as a killed logger leaves it.
    let bytes = std::fs::read(&path).unwrap();
    let c = Contents::read(&path).unwrap();
    let last_chunk = c.messages.last().unwrap().offset as usize;
    std::fs::write(golden("truncated.mcap"), &bytes[..last_chunk + 40]).unwrap();
    // An LCM event log converted.
    let lcmlog = temp_dir("golden-lcmlog").join("g.lcmlog");
    {
        let mut lw = apprentice_lcm::eventlog::EventLogWriter::create(&lcmlog).unwrap();
        for i in 0..30i64 {
            lw.write(
                T0 + i * 1000,
                "EST_ROBOT_STATE",
                &state(i).encode().unwrap(),
            )
            .unwrap();
            if i % 10 == 0 {
                lw.write(T0 + i * 1000 + 1, "OTHER_TEAM", &noise(16, i as u64))
                    .unwrap();
            }
        }
        lw.flush().unwrap();
    }
    let mut s = Session::new(0, "lcmlog golden");
    s.git_revision = "golden".into();
    apprentice_logger::log2mcap::convert(&lcmlog, &golden("from_lcmlog.mcap"), catalog, s).unwrap();
}

fn apprentice(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(workspace_bin("apprentice"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn golden_logs_read_back_and_replan_without_regressions() {
    if std::env::var_os("APPRENTICE_REGEN_GOLDEN").is_some() {
        regenerate_golden();
    }
    for name in ["plan_session.mcap", "truncated.mcap", "from_lcmlog.mcap"] {
        let len = std::fs::metadata(golden(name)).unwrap().len();
        assert!(len < 200_000, "{name}: {len} bytes");
    }
    // plan_session: 3 requests (one for the wrong robot), 2 plans, 1 error reply.
    let c = Contents::read(golden("plan_session.mcap")).unwrap();
    assert!(c.error.is_none());
    let n = |t: &str| c.messages.iter().filter(|m| m.channel.topic == t).count();
    assert_eq!(
        [
            n("EST_ROBOT_STATE"),
            n("PLAN_REQUEST"),
            n("PLAN_REQUEST/json"),
            n("PLAN"),
            n("PLAN/json"),
            n("ERROR_REPLY"),
            n("HEARTBEAT"),
            n("OTHER_TEAM")
        ],
        [30, 3, 3, 2, 2, 1, 3, 3]
    );
    let names: Vec<&str> = c.attachments.iter().map(|a| a.0.as_str()).collect();
    assert_eq!(names, ["robot/iiwa14.toml", "robot/iiwa14.urdf"]);
    assert_eq!(c.metadata[0].1["seed"], "1");
    let py = mcap_check(&golden("plan_session.mcap"), false);
    assert_eq!(
        py["messages"]["list"].as_array().unwrap(),
        &rust_messages(&c)
    );
    // replay replan: the planner today gives the logged answers.
    let diff = temp_dir("golden-diff").join("diff.mcap");
    let (ok, out, err) = apprentice(&[
        "replay",
        "replan",
        golden("plan_session.mcap").to_str().unwrap(),
        "--diff",
        diff.to_str().unwrap(),
    ]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("3 passed, 0 failed"), "{out}");
    let d = Contents::read(&diff).unwrap();
    let dn = |t: &str| d.messages.iter().filter(|m| m.channel.topic == t).count();
    assert_eq!(
        (dn("PLAN_REQUEST"), dn("PLAN"), dn("PLAN_REPLAN")),
        (3, 2, 2)
    );
    // A logged plan moved by 0.01 rad at one knot is a regression.
    let tampered = temp_dir("golden-tamper").join("t.mcap");
    {
        use apprentice_lcmtypes::apprentice::plan_t;
        use apprentice_logger::writer::{FileWriter, WriterOptions};
        let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
        let mut s = Session::new(T0, "tampered");
        s.attachments = c
            .attachments
            .iter()
            .map(|(n, t, d)| apprentice_logger::session::Attachment {
                name: n.clone(),
                media_type: t.clone(),
                data: d.clone(),
            })
            .collect();
        let (mut w, _) =
            FileWriter::create(&tampered, catalog, &s, &WriterOptions::default()).unwrap();
        let mut first = true;
        for m in c
            .messages
            .iter()
            .filter(|m| m.channel.message_encoding == "lcm")
        {
            let mut data = m.data.clone();
            if m.channel.topic == "PLAN" && first {
                let mut p = plan_t::decode(&data).unwrap();
                p.q[1][2] += 0.01;
                data = p.encode().unwrap();
                first = false;
            }
            w.write(&m.channel.topic, &data, m.log_time, None).unwrap();
        }
        w.finish().unwrap();
    }
    let (ok, out, _) = apprentice(&["replay", "replan", tampered.to_str().unwrap()]);
    assert!(!ok);
    assert!(out.contains("2 passed, 1 failed"), "{out}");
    assert!(
        out.contains("FAIL golden-0: max |dq| 1.00e-2 (knot 1"),
        "{out}"
    );
    // truncated: the prefix up to the last chunk, an error naming its offset.
    let t = Contents::read(golden("truncated.mcap")).unwrap();
    let e = t.error.unwrap();
    let last_chunk = c.messages.last().unwrap().offset;
    assert_eq!(e.offset(), Some(last_chunk), "{e}");
    assert!(e.is_truncation());
    assert!(t.messages.len() < c.messages.len() && !t.messages.is_empty());
    let (ok, _, err) = apprentice(&["replay", "info", golden("truncated.mcap").to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains(&format!("truncated at offset {last_chunk}")),
        "{err}"
    );
    let (ok, out, _) = apprentice(&[
        "replay",
        "info",
        "--allow-truncated",
        golden("truncated.mcap").to_str().unwrap(),
    ]);
    assert!(ok);
    assert!(out.contains("robot/iiwa14.urdf"), "{out}");
    // from_lcmlog: 30 states + 3 unknown, event numbers as sequences.
    let l = Contents::read(golden("from_lcmlog.mcap")).unwrap();
    assert!(l.error.is_none());
    assert_eq!(l.messages.len(), 33);
    let seqs: Vec<u32> = l.messages.iter().map(|m| m.sequence).collect();
    assert_eq!(seqs, (0..33).collect::<Vec<u32>>());
    assert_eq!(
        l.channels
            .iter()
            .find(|c| c.topic == "OTHER_TEAM")
            .unwrap()
            .schema_id,
        0
    );
}

#[test]
fn a_full_filesystem_is_reported_with_its_error_not_a_panic() {
    // A real ENOSPC: a 256 kB tmpfs in a private mount namespace (the host's mounts are
    // untouched); needs root, as CI has. Elsewhere the in-process tests cover the error path.
    let probe = Command::new("unshare")
        .args(["-m", "true"])
        .stderr(Stdio::null())
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        eprintln!("skipped: unshare -m not permitted here");
        return;
    }
    let dir = temp_dir("mcap-enospc");
    let lcmlog = dir.join("big.lcmlog");
    {
        let mut w = apprentice_lcm::eventlog::EventLogWriter::create(&lcmlog).unwrap();
        for i in 0..40i64 {
            w.write(T0 + i, "NOISE", &noise(20_000, i as u64)).unwrap();
        }
        w.flush().unwrap();
    }
    let mnt = dir.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs '{m}' && '{bin}' log2mcap '{inp}' '{m}/out.mcap'",
        m = mnt.display(),
        bin = workspace_bin("apprentice").display(),
        inp = lcmlog.display()
    );
    let out = Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("out.mcap"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn json_copies_carry_payloads_valid_against_the_schemas_they_point_at() {
    // The golden session's plan requests and plans, and KB messages carrying the golden payload
    // examples, written by the logger now; Python `jsonschema` validates each payload text
    // against the contentSchema of its copy's schema record (the contract's schema, resolved in
    // the record's $defs).
    use apprentice_lcmtypes::apprentice::{kb_demo_t, kb_task_model_t};
    use apprentice_logger::writer::{FileWriter, WriterOptions};
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
    let golden_log = Contents::read(golden("plan_session.mcap")).unwrap();
    let example = |name: &str| {
        std::fs::read_to_string(repo_root().join("lcmtypes/schemas/examples").join(name)).unwrap()
    };
    let path = temp_dir("json-copy-schemas").join("copies.mcap");
    let (mut w, _) = FileWriter::create(
        &path,
        catalog,
        &Session::new(T0, "json copies"),
        &WriterOptions::default(),
    )
    .unwrap();
    let mut t = 1_000u64;
    for m in golden_log
        .messages
        .iter()
        .filter(|m| m.channel.message_encoding == "lcm")
    {
        w.write(&m.channel.topic, &m.data, t, None).unwrap();
        t += 1_000;
    }
    let demo = kb_demo_t {
        demo_json: example("demonstration.json"),
        ..Default::default()
    };
    w.write("KB_DEMO", &demo.encode().unwrap(), t, None)
        .unwrap();
    let reply = kb_reply_t {
        nitems: 3,
        items_json: ["demonstration.json", "kb_entry.json", "skill_model.json"]
            .map(example)
            .to_vec(),
        ..Default::default()
    };
    w.write("KB_REPLY", &reply.encode().unwrap(), t + 1, None)
        .unwrap();
    let model = kb_task_model_t {
        model_json: example("skill_model.json"),
        ..Default::default()
    };
    w.write("KB_TASK_MODEL", &model.encode().unwrap(), t + 2, None)
        .unwrap();
    w.finish().unwrap();
    let out = Command::new(apprentice_tests::python())
        .arg(repo_root().join("tests/interop/json_copy_check.py"))
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["error_count"], 0, "{v}");
    assert_eq!(
        v["validated"],
        serde_json::json!({
            "PLAN_REQUEST/json.request_json": 3,
            "PLAN/json.report_json": 2,
            "KB_DEMO/json.demo_json": 1,
            "KB_REPLY/json.items_json": 3,
            "KB_TASK_MODEL/json.model_json": 1,
        }),
        "{v}"
    );
    // A payload that breaks its schema is caught: a plan request without its start.
    let mut bad: Value = serde_json::from_str(&example("plan_request.json")).unwrap();
    bad.as_object_mut().unwrap().remove("start");
    let bad_path = temp_dir("json-copy-schemas-bad").join("bad.mcap");
    let (mut w, _) = FileWriter::create(
        &bad_path,
        Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap()),
        &Session::new(T0, "bad copy"),
        &WriterOptions::default(),
    )
    .unwrap();
    let req = apprentice_lcmtypes::apprentice::plan_request_t {
        request_json: bad.to_string(),
        ..Default::default()
    };
    w.write("PLAN_REQUEST", &req.encode().unwrap(), 1, None)
        .unwrap();
    w.finish().unwrap();
    let out = Command::new(apprentice_tests::python())
        .arg(repo_root().join("tests/interop/json_copy_check.py"))
        .arg(&bad_path)
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["error_count"], 1, "{v}");
    assert!(
        v["errors"][0]["error"]
            .as_str()
            .unwrap()
            .contains("'start' is a required property"),
        "{v}"
    );
}
