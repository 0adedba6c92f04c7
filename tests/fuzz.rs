//! Fuzz targets on the stable toolchain (issue 19), with bolero's test engine: each target
//! replays its kept inputs (`tests/__fuzz__/<target>/corpus/*` and `.../crashes/*`: every crash
//! ever found is a regression test) and then runs random inputs for
//! `BOLERO_RANDOM_TEST_TIME_MS` (default 1 s) or `BOLERO_RANDOM_ITERATIONS`. `tools/fuzz.sh
//! SECONDS` runs each target for SECONDS. Why bolero: cargo-fuzz needs nightly (sanitizer flags)
//! and AFL a separately built AFL++ with its LLVM plugins; bolero's engine runs inside plain
//! `cargo test` on stable (random inputs, no coverage feedback), and the same targets run under
//! libFuzzer / AFL through `cargo bolero` where those are available.
//!
//! Also the KB store reader. Every target asserts what must hold for any input: no panic, termination, bounded memory
//! (the reassembler's budget), and for the readers an error or a value, never both nor a hang.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Cursor;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// LCM datagrams and fragment reassembly: the input is split into datagrams at 0xFE bytes, the
/// sender chosen by each datagram's first byte; parsing never panics and reassembly stays
/// within its memory budget.
#[test]
fn lcm_datagrams() {
    use apprentice_lcm::packet::{parse_datagram, Datagram, Reassembler};
    bolero::check!().for_each(|data: &[u8]| {
        let mut r = Reassembler::new(1 << 20, 4 << 20, 16);
        let mut evicted = 0;
        for chunk in data.split(|&b| b == 0xFE) {
            let port = u16::from(chunk.first().copied().unwrap_or(0)) % 4;
            let sender = SocketAddr::from(([127, 0, 0, 1], port));
            if let Ok(Datagram::Fragment(f)) = parse_datagram(chunk) {
                let _ = r.feed(sender, &f, &|c| !c.starts_with('X'), &mut evicted);
            }
            assert!(r.memory_used() <= 4 << 20);
        }
    });
}

/// Every generated decoder: the input behind each type's fingerprint decodes to a value or a
/// named error; a decoded value converts to JSON and back without panicking.
#[test]
fn lcm_decoders() {
    bolero::check!().for_each(|data: &[u8]| {
        for t in apprentice_lcmtypes::TYPES {
            let mut bytes = t.fingerprint.to_be_bytes().to_vec();
            bytes.extend_from_slice(data);
            if let Ok(v) = (t.decode_json)(&bytes) {
                let _ = (t.encode_json)(v);
            }
        }
    });
}

/// The LCM event log reader (resynchronising past corrupt bytes) terminates: at most one
/// event per input byte.
#[test]
fn lcm_eventlog() {
    use apprentice_lcm::eventlog::EventLogReader;
    bolero::check!().for_each(|data: &[u8]| {
        let mut r =
            EventLogReader::new("fuzz".into(), Cursor::new(data.to_vec()), data.len() as u64);
        let mut n = 0;
        while let Ok(Some(_)) = r.next_event() {
            n += 1;
            assert!(n <= data.len());
        }
    });
}

/// The `.lcm` parser: any text parses or fails with a positioned error.
#[test]
fn lcm_schema_parser() {
    bolero::check!().for_each(|data: &[u8]| {
        if let Ok(text) = std::str::from_utf8(data) {
            let _ = apprentice_lcmgen::parse::parse_str(Path::new("fuzz.lcm"), text);
        }
    });
}

/// The MCAP reader: any bytes read to the end or to a named error, at most one item per byte
/// (a lying length never makes it allocate or loop).
#[test]
fn mcap_reader() {
    use apprentice_logger::reader::McapReader;
    bolero::check!().for_each(|data: &[u8]| {
        let mut r = McapReader::new(
            PathBuf::from("fuzz.mcap"),
            Cursor::new(data.to_vec()),
            data.len() as u64,
        );
        let mut n = 0;
        while let Ok(Some(_)) = r.next_item() {
            n += 1;
            assert!(n <= data.len());
        }
    });
}

/// Scene files (TOML): parsed and validated, or a named error.
#[test]
fn scene_toml() {
    bolero::check!().for_each(|data: &[u8]| {
        if let Ok(text) = std::str::from_utf8(data) {
            let _ = apprentice_scene::Scene::from_toml_str(text, Path::new("fuzz.toml"));
        }
    });
}

/// Robot configs: the input split at its first NUL into the TOML and the URDF.
#[test]
fn robot_toml_and_urdf() {
    bolero::check!().for_each(|data: &[u8]| {
        let Ok(text) = std::str::from_utf8(data) else {
            return;
        };
        let (toml, urdf) = text.split_once('\0').unwrap_or((text, ""));
        let _ = apprentice_robot::Robot::from_strs(toml, urdf);
    });
}

/// The JSON payloads inside messages: plan requests, demonstrations, skill models.
#[test]
fn json_payloads() {
    bolero::check!().for_each(|data: &[u8]| {
        let Ok(text) = std::str::from_utf8(data) else {
            return;
        };
        let _ = serde_json::from_str::<apprentice_contract::PlanRequest>(text);
        let _ = apprentice_contract::Demonstration::from_json(text);
        let _ = apprentice_contract::SkillModel::from_json(text);
    });
}

/// The KB store reader (read-only open): any log opens or fails with a named error, and the
/// read-only open never writes (the file is byte for byte what it was).
#[test]
fn kb_store() {
    let dir = std::env::temp_dir().join(format!("apprentice-fuzz-kb-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("kb.log");
    bolero::check!().for_each(|data: &[u8]| {
        std::fs::write(&log, data).unwrap();
        let _ = apprentice_kb::store::Store::open_read_only(&dir);
        assert_eq!(std::fs::read(&log).unwrap(), data, "a read-only open wrote");
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// The kept inputs are where bolero looks for them (`tests/__fuzz__/<target>/corpus`): a moved
/// or emptied directory would make every target above run on random bytes alone, silently.
#[test]
fn every_target_has_its_kept_corpus() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("__fuzz__");
    for target in [
        "lcm_datagrams",
        "lcm_decoders",
        "lcm_eventlog",
        "lcm_schema_parser",
        "mcap_reader",
        "scene_toml",
        "robot_toml_and_urdf",
        "json_payloads",
        "kb_store",
    ] {
        let corpus = dir.join(target).join("corpus");
        let n = std::fs::read_dir(&corpus)
            .map(|d| d.filter_map(Result::ok).count())
            .unwrap_or(0);
        assert!(n > 0, "{} holds no inputs", corpus.display());
    }
}
