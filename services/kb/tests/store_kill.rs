//! Crash test: a child process writes a burst of records and reports each acknowledged write; the
//! parent kills it with SIGKILL mid-burst, reopens the store and checks every acknowledged write.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use apprentice_kb::store::{Kind, Store};

const DIR_VAR: &str = "APPRENTICE_KB_KILL_DIR";

fn record(i: usize) -> serde_json::Value {
    serde_json::json!({ "i": i, "pad": "x".repeat(1500 + (i * 37) % 900) })
}

/// The writer; only does something when started by `store_survives_kill_9_during_write_burst`.
#[test]
#[ignore = "child process of store_survives_kill_9_during_write_burst"]
fn store_kill_child() {
    let Ok(dir) = std::env::var(DIR_VAR) else {
        return;
    };
    let mut store = Store::open(std::path::Path::new(&dir)).unwrap();
    let mut i = store.keys(Kind::Demo).len();
    loop {
        store
            .put_json(Kind::Demo, &format!("d{i:07}"), record(i))
            .unwrap();
        println!("ack {i}");
        i += 1;
    }
}

#[test]
fn store_survives_kill_9_during_write_burst() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let exe = std::env::current_exe().unwrap();
    let mut total_acked = 0usize;
    let mut torn = 0u64;
    for round in 0..6usize {
        let mut child = Command::new(&exe)
            .args([
                "--ignored",
                "--exact",
                "store_kill_child",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(DIR_VAR, &dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let mut lines = BufReader::new(stdout).lines();
        let kill_after = 40 + 23 * round;
        let mut acked: Vec<usize> = Vec::new();
        for line in lines.by_ref() {
            let line = line.unwrap();
            if let Some(n) = line.strip_prefix("ack ") {
                acked.push(n.parse().unwrap());
                if acked.len() == kill_after {
                    break;
                }
            }
        }
        // SIGKILL while the writer is in the middle of its burst
        std::thread::sleep(std::time::Duration::from_micros(150 * round as u64));
        child.kill().unwrap();
        // acks already in the pipe were acknowledged before the kill
        for line in lines.map_while(Result::ok) {
            if let Some(n) = line.strip_prefix("ack ") {
                if let Ok(n) = n.parse() {
                    acked.push(n);
                }
            }
        }
        child.wait().unwrap();
        assert!(
            acked.len() >= kill_after,
            "round {round}: only {} acks",
            acked.len()
        );
        let store = Store::open(&dir).unwrap();
        torn += store.recovery().truncated_bytes;
        let keys = store.keys(Kind::Demo);
        let max_acked = *acked.iter().max().unwrap();
        for &i in &acked {
            let v = store.get_json(Kind::Demo, &format!("d{i:07}"));
            assert_eq!(
                v,
                Some(&record(i)),
                "round {round}: acknowledged write {i} lost"
            );
        }
        // nothing beyond at most one unacknowledged record in flight, and no holes
        assert!(
            keys.len() == max_acked + 1 || keys.len() == max_acked + 2,
            "round {round}: {} keys, last ack {max_acked}",
            keys.len()
        );
        total_acked += acked.len();
        drop(store);
    }
    println!(
        "6 kills, {total_acked} acknowledged writes all present, {torn} torn-tail bytes truncated"
    );
    assert!(total_acked >= 6 * 40);
    let _ = std::fs::remove_dir_all(&dir);
}

const LOCK_VAR: &str = "APPRENTICE_KB_LOCK_DIR";

/// Holds the store open; only does something when started by
/// `a_second_process_is_refused_naming_the_holder_pid`.
#[test]
#[ignore = "child process of a_second_process_is_refused_naming_the_holder_pid"]
fn store_lock_child() {
    let Ok(dir) = std::env::var(LOCK_VAR) else {
        return;
    };
    let mut store = Store::open(std::path::Path::new(&dir)).unwrap();
    store
        .put_json(Kind::Demo, "held", serde_json::json!(1))
        .unwrap();
    println!("open {}", std::process::id());
    // the parent kills this process; never outlive it by much
    std::thread::sleep(std::time::Duration::from_secs(60));
}

/// Two writers on one store lost acknowledged writes (issue 19, finding 3): the second process now
/// gets `Locked` naming the first's pid, and the lock goes with the holder when it is killed.
#[test]
fn a_second_process_is_refused_naming_the_holder_pid() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-lock-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "store_lock_child",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(LOCK_VAR, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let pid: u32 = lines
        .by_ref()
        .map_while(Result::ok)
        // libtest prints `test store_lock_child ... ` before the child's first line
        .find_map(|l| {
            l.split_once("open ")
                .map(|(_, p)| p.trim().parse().unwrap())
        })
        .unwrap();
    assert_eq!(pid, child.id());
    let err = Store::open(&dir).unwrap_err();
    match &err {
        apprentice_kb::KbError::Locked { path, holder, .. } => {
            assert_eq!(*holder, Some(pid));
            assert!(path.ends_with("kb.log"), "{path}");
        }
        other => panic!("expected Locked, got {other}"),
    }
    let text = err.to_string();
    assert!(text.contains(&format!("process {pid}")), "{text}");
    assert!(text.contains(&dir.display().to_string()), "{text}");
    child.kill().unwrap();
    child.wait().unwrap();
    // kill -9 leaves no stale lock
    let store = Store::open(&dir).unwrap();
    assert_eq!(store.keys(Kind::Demo), vec!["held".to_string()]);
    drop(store);
    let _ = std::fs::remove_dir_all(&dir);
}
