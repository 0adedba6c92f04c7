#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The bus and log tools as LCM and MCAP users drive them (issue 20): `apprentice lcm pub` and
//! `spy`, `replay play` on damaged files, `log2mcap` on bad input, error texts, the JSON
//! convention for non-finite floats. Each test drives the real binary; the ones that need
//! multicast re-run themselves inside a private network namespace. `APPRENTICE_BIN_DIR` points
//! them at another build (how each was seen failing on the binaries before its fix).

use apprentice_lcm::eventlog::{EventLogReader, EventLogWriter};
use apprentice_lcm::Message;
use apprentice_lcmtypes::bot_core::{image_t, pose_t, vector_3d_t};
use apprentice_logger::reader::{read_summary, Contents};
use apprentice_logger::schema::Catalog;
use apprentice_logger::session::Session;
use apprentice_logger::writer::{FileWriter, WriterOptions};
use apprentice_tests::{isolated, run_apprentice, temp_dir, workspace_bin, Run};
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

fn apprentice(args: &[&str], stdin: Option<&[u8]>) -> Run {
    run_apprentice(None, args, stdin)
}

/// `apprentice lcm spy` on udpm for `secs` with `extra` options, its output piped.
fn spawn_spy(secs: &str, extra: &[&str]) -> std::process::Child {
    Command::new(workspace_bin("apprentice"))
        .args(["lcm", "spy", "--url", URL, "--duration", secs])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn events(path: &Path) -> Vec<(String, Vec<u8>)> {
    if !path.exists() {
        return vec![];
    }
    EventLogReader::open(path)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.channel, e.data)
        })
        .collect()
}

fn file_url(path: &Path, mode: &str) -> String {
    format!("file://{}?mode={mode}&speed=0", path.display())
}

fn write_log(path: &Path, events: &[(i64, &str, Vec<u8>)]) {
    let mut w = EventLogWriter::create(path).unwrap();
    for (t, ch, data) in events {
        w.write(*t, ch, data).unwrap();
    }
    w.flush().unwrap();
}

/// `spy --json` over an event log: the message lines (stats lines left out).
fn spy_json(log: &Path) -> Vec<Value> {
    let r = apprentice(
        &["lcm", "spy", "--json", "--url", &file_url(log, "r")],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    r.stdout
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v.get("stats").is_none())
        .collect()
}

fn image(bytes: usize) -> image_t {
    image_t {
        utime: 7,
        width: 1000,
        height: (bytes / 1000) as i32,
        row_stride: 1000,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: bytes as i32,
        data: (0..bytes).map(|i| (i * 7 % 251) as u8).collect(),
        ..Default::default()
    }
}

// Finding 1: pub took the JSON only as an argument (over 128 KiB: "Argument list too long").
#[test]
fn pub_reads_the_message_from_a_file_and_from_stdin() {
    let dir = temp_dir("tools-pub");
    let img = image(400_000);
    let text = serde_json::to_string(&img).unwrap();
    assert!(text.len() > 1_000_000, "{}", text.len());
    let file = dir.join("img.json");
    std::fs::write(&file, &text).unwrap();
    let log = dir.join("a.lcmlog");
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&log, "w"),
            "IMG",
            "image_t",
            &format!("@{}", file.display()),
        ],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    let log2 = dir.join("b.lcmlog");
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&log2, "w"),
            "IMG",
            "image_t",
            "-",
        ],
        Some(text.as_bytes()),
    );
    assert!(r.ok, "{}", r.stderr);
    let want = img.encode().unwrap();
    for l in [&log, &log2] {
        let ev = events(l);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].0, "IMG");
        assert_eq!(ev[0].1, want);
    }
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&log, "w"),
            "X",
            "vector_3d_t",
            "@/nonexistent/m.json",
        ],
        None,
    );
    assert!(!r.ok);
    assert_eq!(
        r.stderr.trim(),
        "error: cannot read the message from /nonexistent/m.json: No such file or directory (os error 2)"
    );
}

// Finding 2: the rejected-datagram counters were never shown.
#[test]
fn spy_reports_rejected_datagrams_by_reason() {
    if !isolated("spy_reports_rejected_datagrams_by_reason") {
        return;
    }
    let spawn = |extra: &[&str]| spawn_spy("2.6", extra);
    let json = spawn(&["--json", "--stats"]);
    let table = spawn(&[]);
    std::thread::sleep(Duration::from_millis(600));
    let sock = std::net::UdpSocket::bind("0.0.0.0:0").unwrap();
    for _ in 0..3 {
        sock.send_to(b"XXXX\0\0\0\0CH\0data", "239.255.76.67:7667")
            .unwrap();
    }
    for _ in 0..2 {
        sock.send_to(&[0x4c, 0x43], "239.255.76.67:7667").unwrap();
    }
    let lcm = apprentice_lcm::Lcm::new(URL).unwrap();
    lcm.publish("GOOD", &vector_3d_t::default()).unwrap();
    let json = json.wait_with_output().unwrap();
    let table = table.wait_with_output().unwrap();
    assert!(json.status.success() && table.status.success());
    let lines: Vec<Value> = String::from_utf8_lossy(&json.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let stats: Vec<&Value> = lines.iter().filter_map(|l| l.get("stats")).collect();
    assert!(
        stats.len() >= 2,
        "a stats line each second and one at the end: {lines:?}"
    );
    let last = stats.last().unwrap();
    assert_eq!(last["rejected"]["bad_magic"], 3);
    assert_eq!(last["rejected"]["truncated"], 2);
    assert_eq!(last["rejected_total"], 5);
    assert_eq!(last["messages"], 1);
    let stderr = String::from_utf8_lossy(&json.stderr);
    assert!(
        stderr
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["rejected", "bad_magic", "3"]),
        "{stderr}"
    );
    let out = String::from_utf8_lossy(&table.stdout);
    let footer = out
        .lines()
        .rev()
        .find(|l| l.starts_with("rejected datagrams:"))
        .unwrap();
    assert_eq!(footer, "rejected datagrams: 5 (truncated 2, bad_magic 3)");
}

/// The last table spy printed, row by row (whitespace-split), keyed by channel.
fn last_table(stdout: &str) -> Vec<Vec<String>> {
    let start = stdout.rfind("channel ").unwrap();
    stdout[start..]
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with("rejected datagrams:"))
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect()
}

// Finding 3: the row kept the first message's type; unknown types showed as "?".
#[test]
fn spy_table_follows_the_latest_type_and_shows_unknown_fingerprints() {
    let dir = temp_dir("tools-spy-types");
    let log = dir.join("a.lcmlog");
    let mut ev: Vec<(i64, &str, Vec<u8>)> = vec![(1, "P", vec![0xde; 12])];
    for i in 0..100 {
        ev.push((
            2 + i,
            "P",
            pose_t {
                utime: i,
                ..Default::default()
            }
            .encode()
            .unwrap(),
        ));
    }
    ev.push((200, "U", hex("0102030405060708ff")));
    ev.push((201, "S", vec![1, 2, 3]));
    write_log(&log, &ev);
    let r = apprentice(&["lcm", "spy", "--url", &file_url(&log, "r")], None);
    assert!(r.ok, "{}", r.stderr);
    let rows = last_table(&r.stdout);
    let row = |ch: &str| rows.iter().find(|r| r[0] == ch).unwrap().clone();
    assert_eq!(row("P")[1..3], ["bot_core.pose_t", "101"]);
    assert_eq!(row("U")[1..3], ["0x0102030405060708", "1"]);
    assert_eq!(row("S")[1..4], ["(3-byte", "payload)", "1"]);
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

// Finding 4: channel names reached the terminal raw.
#[test]
fn spy_table_escapes_control_characters_in_channel_names() {
    let dir = temp_dir("tools-spy-escape");
    let log = dir.join("a.lcmlog");
    let evil = "EVIL\x1b[2J\x07\nX";
    write_log(&log, &[(1, evil, vector_3d_t::default().encode().unwrap())]);
    let r = apprentice(&["lcm", "spy", "--url", &file_url(&log, "r")], None);
    assert!(r.ok, "{}", r.stderr);
    assert!(!r.stdout.contains('\x1b') && !r.stdout.contains('\x07'));
    assert!(
        r.stdout.contains("EVIL\\u{1b}[2J\\u{7}\\nX "),
        "{}",
        r.stdout
    );
    // JSON mode keeps the exact name (JSON escapes it).
    assert_eq!(spy_json(&log)[0]["channel"], evil);
}

/// A log of 3 chunks of 10 noise messages each (flushes close chunks), as the logger writes it.
fn three_chunk_log(path: &Path) {
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
    let (mut w, _) = FileWriter::create(
        path,
        catalog,
        &Session::new(0, "test"),
        &WriterOptions::default(),
    )
    .unwrap();
    for i in 0..30u64 {
        let data: Vec<u8> = (0..2000u64)
            .map(|j| ((i * 2000 + j).wrapping_mul(0x9e37_79b9) >> 13) as u8)
            .collect();
        w.write("NOISE", &data, 1_000_000_000 + i * 1_000_000, None)
            .unwrap();
        if i % 10 == 9 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
}

fn damaged_copy(src: &Path, dst: &Path, f: impl FnOnce(&mut Vec<u8>, &[(u64, u64)])) {
    let ix = read_summary(src).unwrap();
    assert_eq!(ix.chunks.len(), 3);
    let mut b = std::fs::read(src).unwrap();
    f(&mut b, &ix.chunks);
    std::fs::write(dst, b).unwrap();
}

fn play(log: &Path, out: &Path, extra: &[&str]) -> Run {
    let _ = std::fs::remove_file(out);
    let url = file_url(out, "w");
    let mut args = vec!["replay", "play", "--rate", "1000", "--url", url.as_str()];
    args.extend_from_slice(extra);
    let l = log.display().to_string();
    args.push(&l);
    apprentice(&args, None)
}

// Finding 5: a truncated or CRC-damaged file published a few messages before failing.
#[test]
fn replay_play_publishes_nothing_from_a_damaged_file_unless_streaming_is_asked() {
    let dir = temp_dir("tools-replay-validate");
    let good = dir.join("good.mcap");
    three_chunk_log(&good);
    let crc = dir.join("crc.mcap");
    damaged_copy(&good, &crc, |b, chunks| {
        let (o, l) = chunks[1];
        b[(o + l / 2) as usize] ^= 0x5a;
    });
    let cut = dir.join("cut.mcap");
    damaged_copy(&good, &cut, |b, chunks| {
        let (o, l) = chunks[2];
        b.truncate((o + l / 2) as usize);
    });
    let out = dir.join("out.lcmlog");
    let r = play(&good, &out, &[]);
    assert!(r.ok, "{}", r.stderr);
    assert_eq!(events(&out).len(), 30);
    for bad in [&crc, &cut] {
        let r = play(bad, &out, &[]);
        assert!(!r.ok);
        assert_eq!(events(&out).len(), 0, "{}: {}", bad.display(), r.stderr);
    }
    // Streaming the prefix of the truncated file is asked for: the first two chunks.
    let r = play(&cut, &out, &["--allow-truncated"]);
    assert!(r.ok, "{}", r.stderr);
    assert_eq!(events(&out).len(), 20);
    assert!(
        r.stdout.contains("file truncated at offset"),
        "{}",
        r.stdout
    );
}

// Finding 6: one bad chunk stopped replay although the chunk index was intact.
#[test]
fn replay_skip_damaged_recovers_the_chunks_after_a_bad_one() {
    let dir = temp_dir("tools-replay-skip");
    let good = dir.join("good.mcap");
    three_chunk_log(&good);
    let want: Vec<Vec<u8>> = Contents::read(&good)
        .unwrap()
        .messages
        .iter()
        .map(|m| m.data.clone())
        .collect();
    let out = dir.join("out.lcmlog");
    // Damage in the compressed data (CRC or zstd error), and in the chunk's length field.
    for (name, field) in [("data", false), ("length", true)] {
        let bad = dir.join(format!("{name}.mcap"));
        let mut damaged_at = 0;
        damaged_copy(&good, &bad, |b, chunks| {
            let (o, l) = chunks[1];
            damaged_at = o;
            if field {
                b[(o + 3) as usize] ^= 0x01;
            } else {
                b[(o + l / 2) as usize] ^= 0x5a;
            }
        });
        let r = play(&bad, &out, &[]);
        assert!(!r.ok, "{name}");
        let r = play(&bad, &out, &["--skip-damaged"]);
        assert!(r.ok, "{name}: {}", r.stderr);
        let got: Vec<Vec<u8>> = events(&out).into_iter().map(|e| e.1).collect();
        assert_eq!(got.len(), 20, "{name}");
        assert_eq!(got[..10], want[..10]);
        assert_eq!(got[10..], want[20..]);
        assert!(
            r.stdout.contains(&format!(
                "skipped 1 damaged chunk(s), damaged records at offsets {damaged_at}"
            )),
            "{name}: {}",
            r.stdout
        );
    }
    // Without an index (a cut file) skipping is refused with the reason.
    let cut = dir.join("cut.mcap");
    damaged_copy(&good, &cut, |b, _| b.truncate(b.len() - 10));
    let r = play(&cut, &out, &["--skip-damaged"]);
    assert!(!r.ok);
    assert!(
        r.stderr
            .contains("damaged chunks can only be skipped with the file's chunk index"),
        "{}",
        r.stderr
    );
}

// Finding 7: log2mcap warnings had no offsets, a failed conversion left a partial output, an
// empty or 30-byte input converted to a header-only MCAP.
#[test]
fn log2mcap_names_offsets_leaves_no_partial_output_and_refuses_input_without_an_event() {
    let dir = temp_dir("tools-log2mcap");
    let log = dir.join("a.lcmlog");
    let ev: Vec<(i64, &str, Vec<u8>)> = (0..6)
        .map(|i| (1_000 + i, "V", vector_3d_t::default().encode().unwrap()))
        .collect();
    write_log(&log, &ev);
    let mut b = std::fs::read(&log).unwrap();
    let event_len = b.len() / 6;
    // 37 bytes of garbage after event 2, and the last event cut short.
    let garbage_at = 2 * event_len;
    b.splice(garbage_at..garbage_at, vec![0x55u8; 37]);
    let last_at = 5 * event_len + 37;
    b.truncate(b.len() - 5);
    std::fs::write(&log, &b).unwrap();
    let out = dir.join("a.mcap");
    let r = apprentice(
        &[
            "log2mcap",
            &log.display().to_string(),
            &out.display().to_string(),
        ],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    assert!(
        r.stderr
            .contains(&format!("skipped 37 corrupt bytes at offset {garbage_at}")),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains(&format!(
            "the last event, at offset {last_at}, is cut short"
        )),
        "{}",
        r.stderr
    );
    assert_eq!(Contents::read(&out).unwrap().messages.len(), 5);
    // Inputs without one whole event: an error, and no output (an existing one untouched).
    let cases: [(&str, Vec<u8>, &str); 3] = [
        ("empty", vec![], "holds no complete LCM event (the file is empty)"),
        ("header30", b[..30].to_vec(), "holds no complete LCM event (30 bytes; it ends inside the event that starts at offset 0)"),
        ("noise", vec![0x42; 500], "holds no complete LCM event (500 bytes, no LCM sync word 0xEDA1DA01 in them: not an LCM event log)"),
    ];
    for (name, bytes, msg) in cases {
        let input = dir.join(format!("{name}.lcmlog"));
        std::fs::write(&input, &bytes).unwrap();
        let out = dir.join(format!("{name}.mcap"));
        let r = apprentice(
            &[
                "log2mcap",
                &input.display().to_string(),
                &out.display().to_string(),
            ],
            None,
        );
        assert!(!r.ok, "{name}");
        assert_eq!(
            r.stderr.trim(),
            format!("error: {} {msg}", input.display()),
            "{name}"
        );
        assert!(!out.exists(), "{name}: partial output left");
        std::fs::write(&out, b"keep").unwrap();
        let r = apprentice(
            &[
                "log2mcap",
                &input.display().to_string(),
                &out.display().to_string(),
            ],
            None,
        );
        assert!(!r.ok);
        assert_eq!(std::fs::read(&out).unwrap(), b"keep", "{name}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

// Finding 8: `pose_t.pos: 3 = 3 but the array has 2 elements`; serde messages doubled.
#[test]
fn error_texts_read_as_sentences_and_say_each_cause_once() {
    let dir = temp_dir("tools-errors");
    let url = file_url(&dir.join("x.lcmlog"), "w");
    let publish = |ty: &str, json: &str| {
        let r = apprentice(&["lcm", "pub", "--url", &url, "C", ty, json], None);
        assert!(!r.ok, "{json}");
        r.stderr.trim().to_string()
    };
    assert_eq!(
        publish("pose_t", r#"{"pos": [1, 2]}"#),
        "error: bot_core.pose_t.pos has 2 elements but its declared length is 3"
    );
    assert_eq!(
        publish("image_t", r#"{"size": 2}"#),
        "error: bot_core.image_t.data has 0 elements but its length member size says 2"
    );
    assert_eq!(
        publish("vector_3d_t", r#"{"x": true}"#),
        "error: the JSON does not fit bot_core.vector_3d_t: invalid type: boolean `true`, expected a double: a number, \"NaN\", \"Infinity\" or \"-Infinity\""
    );
    assert_eq!(
        publish("vector_3d_t", r#"{"x": 1,"#),
        "error: the message is not valid JSON (EOF while parsing a value at line 1 column 8)"
    );
    let missing = dir.join("missing.lcmlog").display().to_string();
    let r = apprentice(&["log2mcap", &missing, "/tmp/never.mcap"], None);
    assert_eq!(
        r.stderr.trim(),
        format!("error: event log {missing}: No such file or directory (os error 2)")
    );
    let notmcap = dir.join("x.mcap");
    std::fs::write(&notmcap, b"hello, world, not an mcap").unwrap();
    let p = notmcap.display().to_string();
    for args in [
        vec!["replay", "info", &p],
        vec!["replay", "play", "--url", &url, &p],
    ] {
        let r = apprentice(&args, None);
        assert_eq!(
            r.stderr.trim(),
            format!("error: {p}: not an MCAP file (bad magic at offset 0)"),
            "{args:?}"
        );
    }
}

// Finding 9: NaN / +inf / -inf printed as null; 1e39 into a float field silently sent inf.
#[test]
fn non_finite_floats_round_trip_through_spy_and_pub_and_f32_range_is_checked() {
    let dir = temp_dir("tools-nonfinite");
    let a = dir.join("a.lcmlog");
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&a, "w"),
            "POSE",
            "pose_t",
            r#"{"pos": ["NaN", "Infinity", "-Infinity"], "orientation": [1, 0, 0, 0]}"#,
        ],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    let sent = events(&a);
    let p = pose_t::decode(&sent[0].1).unwrap();
    assert!(p.pos[0].is_nan());
    assert_eq!(p.pos[1..], [f64::INFINITY, f64::NEG_INFINITY]);
    let lines = spy_json(&a);
    assert_eq!(
        lines[0]["msg"]["pos"],
        json!(["NaN", "Infinity", "-Infinity"])
    );
    // What spy printed goes back through pub to the same bytes.
    let b = dir.join("b.lcmlog");
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&b, "w"),
            "POSE",
            "pose_t",
            "-",
        ],
        Some(lines[0]["msg"].to_string().as_bytes()),
    );
    assert!(r.ok, "{}", r.stderr);
    assert_eq!(events(&b)[0].1, sent[0].1);
    let r = apprentice(
        &[
            "lcm",
            "pub",
            "--url",
            &file_url(&b, "w"),
            "STATE",
            "robot_state_t",
            r#"{"num_joints": 1, "joint_name": ["j"], "joint_position": [1e39], "joint_velocity": [0], "joint_effort": [0]}"#,
        ],
        None,
    );
    assert!(!r.ok);
    assert!(
        r.stderr
            .contains("1e39 is out of the range of a 32-bit float"),
        "{}",
        r.stderr
    );
}

// Spy as lcm-spy users use it: one channel followed, distinct senders, inter-arrival times.
#[test]
fn spy_follows_a_channel_counts_senders_and_histograms_inter_arrival() {
    if !isolated("spy_follows_a_channel_counts_senders_and_histograms_inter_arrival") {
        return;
    }
    let spawn = |extra: &[&str]| spawn_spy("2.5", extra);
    let follow = spawn(&["--channel", "A.B", "--follow"]);
    let table = spawn(&[]);
    std::thread::sleep(Duration::from_millis(600));
    for x in [1.5, 2.5] {
        // Each `lcm pub` is its own process with its own socket: two senders.
        let r = apprentice(
            &[
                "lcm",
                "pub",
                "--url",
                URL,
                "A.B",
                "vector_3d_t",
                &format!(r#"{{"x": {x}}}"#),
            ],
            None,
        );
        assert!(r.ok, "{}", r.stderr);
    }
    let r = apprentice(
        &["lcm", "pub", "--url", URL, "AXB", "vector_3d_t", "{}"],
        None,
    );
    assert!(r.ok);
    let follow = follow.wait_with_output().unwrap();
    let table = table.wait_with_output().unwrap();
    let f = String::from_utf8_lossy(&follow.stdout);
    // Only the exact channel (not the regex A.B), each message pretty-printed.
    assert_eq!(f.matches("-- A.B bot_core.vector_3d_t").count(), 2, "{f}");
    assert!(!f.contains("AXB"));
    assert!(
        f.contains("{\n  \"x\": 2.5,\n  \"y\": 0.0,\n  \"z\": 0.0\n}"),
        "{f}"
    );
    let t = String::from_utf8_lossy(&table.stdout);
    let rows = last_table(&t);
    let row = rows.iter().find(|r| r[0] == "A.B").unwrap();
    assert_eq!(row[2], "2");
    assert_eq!(row.last().unwrap(), "2", "two senders: {t}");
    // --jitter: inter-arrival times from the log's own times (file playback).
    let dir = temp_dir("tools-jitter");
    let log = dir.join("j.lcmlog");
    let mut ev: Vec<(i64, &str, Vec<u8>)> = (0..10)
        .map(|i| (1_000_000 + i * 15_000, "J", vec![1u8; 9]))
        .collect();
    ev.push((1_000_000 + 9 * 15_000 + 600_000, "J", vec![1u8; 9]));
    write_log(&log, &ev);
    let r = apprentice(
        &["lcm", "spy", "--jitter", "--url", &file_url(&log, "r")],
        None,
    );
    assert!(r.ok, "{}", r.stderr);
    let hist = r
        .stdout
        .lines()
        .rev()
        .find(|l| l.starts_with("J "))
        .unwrap();
    let cols: Vec<&str> = hist.split_whitespace().collect();
    // p50 p99 max, then the buckets <1 1-2 2-5 5-10 10-20 20-50 50-100 100-200 200-500 500-1000 >1000
    assert_eq!(cols[1..4], ["15.00", "600.00", "600.00"]);
    assert_eq!(
        cols[4..],
        ["0", "0", "0", "0", "9", "0", "0", "0", "0", "1", "0"]
    );
}
