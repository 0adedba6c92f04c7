#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The logger in-process: layout, JSON copies, unknown types, rotation, disk full, the bus loop,
//! corrupt and truncated inputs, log2mcap, replay timing and filters.

use apprentice_lcm::eventlog::EventLogWriter;
use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::apprentice::{heartbeat_t, kb_query_t, request_header_t};
use apprentice_lcmtypes::bot_core::{image_t, robot_state_t};
use apprentice_logger::reader::{Contents, ReadError};
use apprentice_logger::replay::{self, anchored, Pacer, PlayOptions};
use apprentice_logger::schema::Catalog;
use apprentice_logger::service::{Logger, LoggerConfig, LoggerError};
use apprentice_logger::session::Session;
use apprentice_logger::writer::{LogWriter, WriteError, WriterOptions};
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("apprentice-logger-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn catalog() -> Arc<Catalog> {
    Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap())
}

fn state(utime: i64) -> Vec<u8> {
    robot_state_t {
        utime,
        num_joints: 2,
        joint_name: vec!["a".into(), "b".into()],
        joint_position: vec![0.5, -0.25],
        joint_velocity: vec![0.0, 0.0],
        joint_effort: vec![0.0, 0.0],
        ..Default::default()
    }
    .encode()
    .unwrap()
}

fn query(utime: i64, id: &str) -> Vec<u8> {
    kb_query_t {
        header: request_header_t {
            utime,
            request_id: id.into(),
            sender: "test".into(),
            timeout_us: 0,
        },
        kind: kb_query_t::KIND_ENTRY,
        filter: "cup".into(),
    }
    .encode()
    .unwrap()
}

/// Incompressible bytes (xorshift64).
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

const T0: i64 = 1_700_000_000_000_000;

#[test]
fn layout_schemas_channels_json_copies_unknown_types_and_session() {
    let d = dir("layout");
    let session = Session::new(T0, "test")
        .with_robot("sawyer")
        .unwrap()
        .with_scene("three_objects")
        .unwrap();
    let mut cfg = LoggerConfig::new(&d);
    cfg.prefix = "t".into();
    let mut l = Logger::new(cfg, catalog(), session).unwrap();
    l.log("EST_ROBOT_STATE", &state(T0 + 5), T0 + 10).unwrap();
    l.log("KB_QUERY", &query(T0 + 15, "q-1"), T0 + 20).unwrap();
    l.log("EST_ROBOT_STATE", &state(T0 + 25), T0 + 30).unwrap();
    let unknown = b"\xde\xad\xbe\xef\x00\x00\x00\x01other team";
    l.log("FOREIGN", unknown, T0 + 40).unwrap();
    l.log("TINY", b"abc", T0 + 50).unwrap();
    let stats = l.finish().unwrap();
    assert_eq!((stats.messages, stats.files.len()), (5, 1));
    let c = Contents::read(&stats.files[0]).unwrap();
    assert!(c.error.is_none(), "{:?}", c.error);
    assert_eq!(c.profile, "apprentice-lcm");
    // Schemas: robot_state_t (lcm), kb_query_t (lcm + jsonschema).
    let names: Vec<(&str, &str)> = c
        .schemas
        .iter()
        .map(|s| (s.name.as_str(), s.encoding.as_str()))
        .collect();
    assert_eq!(
        names,
        [
            ("bot_core.robot_state_t", "lcm"),
            ("apprentice.kb_query_t", "lcm"),
            ("apprentice.kb_query_t", "jsonschema")
        ]
    );
    let rs = String::from_utf8(c.schemas[0].data.clone()).unwrap();
    assert!(rs.starts_with(robot_state_t::SOURCE));
    assert!(rs.contains("struct twist_t"));
    let topics: Vec<(&str, &str, u16)> = c
        .channels
        .iter()
        .map(|c| (c.topic.as_str(), c.message_encoding.as_str(), c.schema_id))
        .collect();
    assert_eq!(
        topics,
        [
            ("EST_ROBOT_STATE", "lcm", c.schemas[0].id),
            ("KB_QUERY", "lcm", c.schemas[1].id),
            ("KB_QUERY/json", "json", c.schemas[2].id),
            ("FOREIGN", "lcm", 0),
            ("TINY", "lcm", 0),
        ]
    );
    assert_eq!(c.channels[0].metadata["lcm.type"], "bot_core.robot_state_t");
    assert_eq!(
        c.channels[0].metadata["lcm.fingerprint"],
        format!("{:#018x}", robot_state_t::FINGERPRINT)
    );
    assert_eq!(
        c.channels[3].metadata["lcm.fingerprint"],
        "0xdeadbeef00000001"
    );
    assert!(!c.channels[3].metadata.contains_key("lcm.type"));
    assert_eq!(
        c.channels[4].metadata["lcm.fingerprint"],
        "none (3-byte payload)"
    );
    // Messages: raw bytes kept, log time = receive time, publish time = the message's utime.
    assert_eq!(c.messages.len(), 6);
    let m = &c.messages[0];
    assert_eq!(m.data, state(T0 + 5));
    assert_eq!(
        (m.log_time, m.publish_time, m.sequence),
        ((T0 as u64 + 10) * 1000, (T0 as u64 + 5) * 1000, 1)
    );
    assert_eq!(c.messages[1].publish_time, (T0 as u64 + 15) * 1000);
    let json: serde_json::Value = serde_json::from_slice(&c.messages[2].data).unwrap();
    assert_eq!(json["header"]["request_id"], "q-1");
    assert_eq!(json["filter"], "cup");
    assert_eq!(c.messages[3].sequence, 2);
    assert_eq!(c.messages[4].data, unknown);
    assert_eq!(c.messages[4].publish_time, c.messages[4].log_time);
    // Session metadata and attachments.
    assert_eq!(c.metadata.len(), 1);
    let (name, meta) = &c.metadata[0];
    assert_eq!(name, "apprentice.session");
    assert_eq!(meta["robot"], "sawyer");
    assert_eq!(meta["scene"], "three_objects");
    assert_eq!(meta["seed"], "none");
    assert_eq!(meta["product_version"], env!("CARGO_PKG_VERSION"));
    assert!(meta["git_revision"].len() == 40 || meta["git_revision"] == "unknown");
    let atts: Vec<(&str, &str)> = c
        .attachments
        .iter()
        .map(|(n, t, _)| (n.as_str(), t.as_str()))
        .collect();
    assert_eq!(
        atts,
        [
            ("robot/sawyer.toml", "application/toml"),
            ("robot/sawyer.urdf", "application/xml"),
            ("scene/three_objects.toml", "application/toml"),
        ]
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    assert_eq!(
        c.attachments[1].2,
        std::fs::read(root.join("robots/sawyer/sawyer.urdf")).unwrap()
    );
}

#[test]
fn rotation_by_size_and_time_repeats_the_session_in_every_file() {
    let d = dir("rotate");
    let mut cfg = LoggerConfig::new(&d);
    cfg.rotate_bytes = Some(200_000);
    cfg.rotate_us = Some(10_000_000);
    let mut l = Logger::new(cfg, catalog(), Session::new(T0, "test")).unwrap();
    let img = |i: u64| {
        image_t {
            utime: T0,
            width: 100,
            height: 100,
            row_stride: 100,
            size: 10_000,
            data: noise(10_000, i + 1),
            ..Default::default()
        }
        .encode()
        .unwrap()
    };
    for i in 0..50 {
        let t = T0 + i * 100_000;
        l.log("CAMERA_IMAGE", &img(i as u64), t).unwrap();
        l.tick(t).unwrap();
    }
    // Then 12 s of silence: the time limit starts another file.
    l.tick(T0 + 17_000_000).unwrap();
    l.log("EST_ROBOT_STATE", &state(T0), T0 + 17_000_001)
        .unwrap();
    let stats = l.finish().unwrap();
    assert!(stats.files.len() >= 3, "{:?}", stats.files);
    let mut total = 0;
    for (i, f) in stats.files.iter().enumerate() {
        let c = Contents::read(f).unwrap();
        assert!(c.error.is_none(), "{}: {:?}", f.display(), c.error);
        assert_eq!(c.metadata[0].1["file_index"], i.to_string());
        total += c.messages.len();
        assert!(std::fs::metadata(f).unwrap().len() < 200_000 + 200_000);
    }
    assert_eq!(total, 51);
}

/// A sink that fails with ENOSPC after `limit` bytes, like a full disk.
struct FullDisk {
    inner: Cursor<Vec<u8>>,
    limit: u64,
}

impl Write for FullDisk {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.inner.position() + buf.len() as u64 > self.limit {
            return Err(std::io::Error::from_raw_os_error(28));
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(p)
    }
}

#[test]
fn disk_full_is_an_error_that_says_so_not_a_panic() {
    let sink = FullDisk {
        inner: Cursor::new(Vec::new()),
        limit: 50_000,
    };
    let mut w = LogWriter::new(
        sink,
        Path::new("full.mcap"),
        catalog(),
        &Session::new(T0, "test"),
        &WriterOptions {
            chunk_size: 8_000,
            zstd_level: 0,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let noise = noise(4000, 3);
    let mut err = None;
    for i in 0..1000 {
        if let Err(e) = w.write("NOISE", &noise, i, None) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("the sink fills up");
    assert!(e.is_disk_full(), "{e}");
    assert!(e.to_string().contains("full.mcap"), "{e}");
    // Later writes fail cleanly too.
    assert!(matches!(
        w.write("NOISE", &noise, 0, None),
        Err(WriteError::Broken { .. })
    ));
}

#[test]
fn logger_on_a_full_disk_counts_what_it_could_not_log_and_retries() {
    // A file in a directory that vanishes: creating the next file fails, the logger reports it
    // and keeps counting; the real ENOSPC path is the test above.
    let d = dir("retry");
    let mut cfg = LoggerConfig::new(&d);
    cfg.rotate_bytes = Some(1);
    cfg.retry_us = 1_000_000;
    let mut l = Logger::new(cfg, catalog(), Session::new(T0, "test")).unwrap();
    std::fs::remove_dir_all(&d).unwrap();
    let e = l.log("EST_ROBOT_STATE", &state(T0), T0).unwrap_err();
    assert!(
        matches!(e, LoggerError::Write(WriteError::Create { .. })),
        "{e}"
    );
    assert!(l.failure().is_some());
    l.log("EST_ROBOT_STATE", &state(T0), T0 + 1).unwrap();
    assert_eq!(l.stats().not_logged, 1);
    std::fs::create_dir_all(&d).unwrap();
    l.tick(T0 + 2_000_000).unwrap();
    assert!(l.failure().is_none());
    l.log("EST_ROBOT_STATE", &state(T0), T0 + 2_000_001)
        .unwrap();
    assert_eq!(l.stats().messages, 2);
}

#[test]
fn bus_loop_logs_every_message_and_finishes_on_shutdown() {
    let d = dir("bus");
    let lcm = Lcm::new("memq://logger-bus-test").unwrap();
    let logger = Logger::new(LoggerConfig::new(&d), catalog(), Session::new(T0, "memq")).unwrap();
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let clock = Arc::new(ManualClock::new(T0));
    let (l2, s2, st2, c2) = (lcm.clone(), shutdown.clone(), stats.clone(), clock.clone());
    let t = std::thread::spawn(move || {
        apprentice_logger::service::run(&l2, logger, &st2, &s2, c2.as_ref(), 10_000).unwrap()
    });
    std::thread::sleep(Duration::from_millis(200));
    for i in 0..500 {
        lcm.publish_raw("EST_ROBOT_STATE", &state(T0 + i)).unwrap();
        if i % 100 == 0 {
            let hb = heartbeat_t {
                utime: T0 + i,
                service: "x".into(),
                ..Default::default()
            };
            lcm.publish("HEARTBEAT", &hb).unwrap();
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    shutdown.request();
    let summary = t.join().unwrap();
    assert_eq!((summary.stats.messages, summary.dropped), (505, 0));
    let c = Contents::read(&summary.stats.files[0]).unwrap();
    assert!(c.error.is_none());
    let n = |topic: &str| {
        c.messages
            .iter()
            .filter(|m| m.channel.topic == topic)
            .count()
    };
    assert_eq!(
        (n("EST_ROBOT_STATE"), n("HEARTBEAT"), n("HEARTBEAT/json")),
        (500, 5, 5)
    );
    assert_eq!(
        stats.messages_in.load(std::sync::atomic::Ordering::Relaxed),
        505
    );
}

fn small_log(path: &Path) {
    let cat = catalog();
    let (mut w, _) = apprentice_logger::writer::FileWriter::create(
        path,
        cat,
        &Session::new(T0, "test"),
        &WriterOptions::default(),
    )
    .unwrap();
    for i in 0..100 {
        w.write(
            "EST_ROBOT_STATE",
            &state(T0 + i),
            (T0 as u64 + i as u64) * 1000,
            None,
        )
        .unwrap();
        if i == 49 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn truncated_files_yield_their_prefix_then_an_error_naming_the_offset() {
    let d = dir("trunc");
    let full = d.join("full.mcap");
    small_log(&full);
    let bytes = std::fs::read(&full).unwrap();
    let whole = Contents::read(&full).unwrap();
    assert!(whole.error.is_none());
    assert_eq!(whole.messages.len(), 100);
    // Cut inside the second chunk: the first chunk (50 messages) survives.
    let first_chunk_end = {
        // The second chunk starts after the first flush; find it by reading cut points.
        let mut best = 0;
        for cut in (100..bytes.len()).step_by(97) {
            let p = d.join("cut.mcap");
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let c = Contents::read(&p).unwrap();
            let e = c.error.expect("a cut file has no footer");
            assert!(e.is_truncation(), "cut at {cut}: {e}");
            let off = e.offset().unwrap();
            assert!(off <= cut as u64, "cut {cut}: offset {off}");
            assert!(e.to_string().contains(&format!("offset {off}")));
            if c.messages.len() == 50 && best == 0 {
                best = cut;
            }
            assert!(
                [0, 50, 100].contains(&c.messages.len()),
                "cut {cut}: {} messages",
                c.messages.len()
            );
            for (a, b) in c.messages.iter().zip(&whole.messages) {
                assert_eq!(a.data, b.data);
            }
        }
        best
    };
    assert!(first_chunk_end > 0);
}

#[test]
fn corrupt_bytes_give_a_crc_or_parse_error_naming_the_offset() {
    let d = dir("corrupt");
    let full = d.join("full.mcap");
    small_log(&full);
    let bytes = std::fs::read(&full).unwrap();
    // Bad magic.
    let mut b = bytes.clone();
    b[1] = b'X';
    std::fs::write(d.join("magic.mcap"), &b).unwrap();
    let e = Contents::read(d.join("magic.mcap")).unwrap().error.unwrap();
    assert!(matches!(e, ReadError::BadMagic { offset: 0, .. }), "{e}");
    // Flip one byte in every position of the data section: never a panic, always an error
    // with an offset, or (for bytes in a field nobody checks, e.g. a timestamp inside a CRC'd
    // chunk) a CRC error.
    let mut kinds = std::collections::BTreeMap::new();
    for pos in (8..bytes.len() - 8).step_by(7) {
        let mut b = bytes.clone();
        b[pos] ^= 0x5a;
        let p = d.join("flip.mcap");
        std::fs::write(&p, &b).unwrap();
        let c = Contents::read(&p).unwrap();
        if let Some(e) = c.error {
            assert!(e.offset().is_some(), "flip at {pos}: {e}");
            let kind = match e {
                ReadError::Crc { .. } => "crc",
                ReadError::Corrupt { .. } => "corrupt",
                ReadError::Truncated { .. } => "truncated",
                ReadError::BadMagic { .. } => "magic",
                ReadError::Io { .. } => "io",
            };
            *kinds.entry(kind).or_insert(0) += 1;
        } else {
            *kinds.entry("undetected").or_insert(0) += 1;
        }
    }
    assert!(kinds.get("crc").copied().unwrap_or(0) > 10, "{kinds:?}");
    // Every flip is detected somewhere: data bytes by the chunk CRC, framing by parsing, the
    // summary by its CRC.
    assert_eq!(kinds.get("undetected"), None, "{kinds:?}");
}

#[test]
fn log2mcap_keeps_every_event_byte_for_byte() {
    let d = dir("l2m");
    let input = d.join("in.lcmlog");
    let mut events = Vec::new();
    {
        let mut w = EventLogWriter::create(&input).unwrap();
        for i in 0..200i64 {
            let (ch, data) = match i % 4 {
                0 => ("EST_ROBOT_STATE", state(T0 + i)),
                1 => ("KB_QUERY", query(T0 + i, &format!("q{i}"))),
                2 => ("FOREIGN", vec![i as u8; 20]),
                _ => ("EMPTY", vec![]),
            };
            let t = T0 + i * 1000;
            let n = w.write(t, ch, &data).unwrap();
            events.push((n, t, ch.to_string(), data));
        }
        w.flush().unwrap();
    }
    let out = d.join("out.mcap");
    let stats = apprentice_logger::log2mcap::convert(&input, &out, catalog(), Session::new(0, "x"))
        .unwrap();
    assert_eq!(
        (stats.events, stats.truncated, stats.skipped_bytes),
        (200, false, 0)
    );
    let c = Contents::read(&out).unwrap();
    assert!(c.error.is_none());
    let raw: Vec<_> = c
        .messages
        .iter()
        .filter(|m| m.channel.message_encoding == "lcm")
        .collect();
    assert_eq!(raw.len(), 200);
    for (m, (n, t, ch, data)) in raw.iter().zip(&events) {
        assert_eq!(
            (&m.channel.topic, m.log_time, m.sequence, &m.data),
            (ch, *t as u64 * 1000, *n as u32, data)
        );
    }
    assert_eq!(c.metadata[0].1["start_utime"], T0.to_string());
}

/// A pacer whose time only moves when the player sleeps.
#[derive(Default)]
struct FakePacer {
    now: Duration,
}

impl Pacer for FakePacer {
    fn elapsed(&self) -> Duration {
        self.now
    }
    fn sleep(&mut self, d: Duration) {
        self.now += d;
    }
}

#[test]
fn play_keeps_the_original_spacing_scaled_and_filters_channels() {
    let d = dir("play");
    let path = d.join("p.mcap");
    {
        let (mut w, _) = apprentice_logger::writer::FileWriter::create(
            &path,
            catalog(),
            &Session::new(T0, "t"),
            &WriterOptions::default(),
        )
        .unwrap();
        for i in 0..20u64 {
            let ch = if i % 2 == 0 { "A_STATE" } else { "B_QUERY" };
            let data = if i % 2 == 0 { state(1) } else { query(1, "x") };
            w.write(ch, &data, 1_000_000_000 + i * 50_000_000, None)
                .unwrap();
        }
        w.finish().unwrap();
    }
    let mut got: Vec<(String, Duration)> = Vec::new();
    let mut pacer = FakePacer::default();
    let opts = PlayOptions {
        rate: 2.0,
        ..Default::default()
    };
    let mut publish = |c: &str, _d: &[u8]| {
        got.push((c.to_string(), Duration::ZERO));
        Ok(())
    };
    let s = replay::play(&path, &opts, &mut publish, &mut pacer, &|| true).unwrap();
    // JSON copies are not republished: 20 LCM messages.
    assert_eq!(s.published, 20);
    assert_eq!(pacer.now, Duration::from_millis(19 * 25));
    drop(got);
    // Filters and start offset.
    let mut topics = Vec::new();
    let mut pacer = FakePacer::default();
    let opts = PlayOptions {
        channels: Some(anchored("channels", "B_.*").unwrap()),
        exclude: Some(anchored("exclude", "B_QUERY/json").unwrap()),
        start_offset_s: 0.5,
        ..Default::default()
    };
    let mut publish = |c: &str, _d: &[u8]| {
        topics.push(c.to_string());
        Ok(())
    };
    let s = replay::play(&path, &opts, &mut publish, &mut pacer, &|| true).unwrap();
    // Messages at >= 0.5 s: i = 10..19, of which odd are B_QUERY: 5.
    assert_eq!(s.published, 5);
    assert!(topics.iter().all(|t| t == "B_QUERY"));
    assert_eq!(pacer.now, Duration::from_millis(400));
    let bad = replay::play(
        &path,
        &PlayOptions {
            rate: 0.0,
            ..Default::default()
        },
        &mut |_, _| Ok(()),
        &mut FakePacer::default(),
        &|| true,
    );
    assert!(matches!(bad, Err(replay::ReplayError::Rate(_))));
}
