//! Fuzz targets on the stable toolchain (issue 19), with bolero's test engine: each target
//! replays its kept inputs (`tests/__fuzz__/<target>/corpus/*` and `.../crashes/*`: every crash
//! ever found is a regression test) and then runs random inputs for
//! `BOLERO_RANDOM_TEST_TIME_MS` (default 1 s) or `BOLERO_RANDOM_ITERATIONS`. `tools/fuzz.sh
//! SECONDS` runs each target for SECONDS. Why bolero: cargo-fuzz needs nightly (sanitizer flags)
//! and AFL a separately built AFL++ with its LLVM plugins; bolero's engine runs inside plain
//! `cargo test` on stable (random inputs, no coverage feedback), and the same targets run under
//! libFuzzer / AFL through `cargo bolero` where those are available.
//!
//! Also the KB store reader, perception's image decoders (PNG / JPEG / PNM, bot_core `image_t`
//! frames incl. MJPEG, under the declared-size cap, with the peak allocation measured) and the
//! AprilTag detector on small grey images. Every target asserts what must hold for any input: no panic, termination, bounded memory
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

/// Allocation accounting for the image targets: the bytes this thread holds now and the most it
/// held since [`alloc_peak_reset`] (per thread, so that targets running beside each other do not
/// count each other's buffers; the decoders allocate on the calling thread).
mod alloc_track {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    pub struct Tracking;

    thread_local! {
        static NOW: Cell<isize> = const { Cell::new(0) };
        static PEAK: Cell<isize> = const { Cell::new(0) };
    }

    fn add(n: isize) {
        // (try_with: no accounting while the thread's locals are being torn down)
        let _ = NOW.try_with(|c| {
            let v = c.get() + n;
            c.set(v);
            let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
        });
    }

    // SAFETY: every call is forwarded to the system allocator unchanged; the counters are
    // const-initialised thread locals (no allocation inside the allocator).
    unsafe impl GlobalAlloc for Tracking {
        unsafe fn alloc(&self, l: Layout) -> *mut u8 {
            add(l.size() as isize);
            // SAFETY: as the caller's contract.
            unsafe { System.alloc(l) }
        }
        unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
            add(l.size() as isize);
            // SAFETY: as the caller's contract.
            unsafe { System.alloc_zeroed(l) }
        }
        unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
            add(-(l.size() as isize));
            // SAFETY: as the caller's contract.
            unsafe { System.dealloc(p, l) }
        }
        unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
            add(n as isize - l.size() as isize);
            // SAFETY: as the caller's contract.
            unsafe { System.realloc(p, l, n) }
        }
    }

    /// Starts a measurement: the peak becomes what the thread holds now.
    pub fn reset() -> isize {
        let now = NOW.with(Cell::get);
        PEAK.with(|p| p.set(now));
        now
    }

    /// Bytes allocated above `base` at the peak since [`reset`].
    pub fn peak_above(base: isize) -> isize {
        PEAK.with(Cell::get) - base
    }
}

#[global_allocator]
static ALLOC: alloc_track::Tracking = alloc_track::Tracking;

/// The declared-size cap the image targets decode under (1 MiB: a 1024 x 1024 grey image).
const FUZZ_MAX_IMAGE_BYTES: usize = 1 << 20;
/// What a decode under that cap may allocate at its peak: the capped output, the decoder's
/// own buffers (PNG: its output buffer and inflate window; JPEG: component planes and
/// coefficient blocks, a few times the output) and the input copy. A header that lies about
/// its size must be refused before anything near the declared size is allocated.
const FUZZ_MAX_DECODE_ALLOC: isize = 16 << 20;

/// PNG, JPEG and PNM decoding (perception's `image::decode_limited`, what `apprentice
/// perceive` and the MJPEG path use) under the declared-size cap: the input as given and behind
/// each format's magic (so random bytes reach every decoder); a decoded image is within the
/// cap, and no decode allocates more than [`FUZZ_MAX_DECODE_ALLOC`] at its peak (a lying header
/// is refused before allocating).
#[test]
fn image_decoders() {
    use apprentice_perception::image::decode_limited;
    bolero::check!().for_each(|data: &[u8]| {
        let prefixes: [&[u8]; 4] = [b"", b"\x89PNG\r\n\x1a\n", b"\xff\xd8", b"P5"];
        for prefix in prefixes {
            let bytes = [prefix, data].concat();
            let base = alloc_track::reset();
            let r = decode_limited(&bytes, FUZZ_MAX_IMAGE_BYTES);
            let peak = alloc_track::peak_above(base);
            assert!(
                peak <= FUZZ_MAX_DECODE_ALLOC,
                "decoding {} input bytes allocated {peak} bytes at the peak ({:?})",
                bytes.len(),
                r.as_ref().map(|i| (i.width(), i.height()))
            );
            if let Ok(img) = r {
                assert!(img.width() * img.height() <= FUZZ_MAX_IMAGE_BYTES);
                assert_eq!(img.as_bytes().len(), img.width() * img.height());
            }
        }
    });
}

/// bot_core `image_t` frames (perception's `image::from_camera_frame_limited`, the service's
/// path for CAMERA_IMAGE): byte 0 picks the pixel format (GRAY, RGB, BGR, RGBA, BGRA, MJPEG, or
/// an unknown code), bytes 1-4 width and height (u16 LE), byte 5 the row padding, the rest is
/// `data`. A frame converts to an image of the declared size within the cap, or a named error;
/// the peak allocation stays bounded as for the decoders.
#[test]
fn camera_frames() {
    use apprentice_perception::image::{from_camera_frame_limited, pixel_format as pf};
    bolero::check!().for_each(|data: &[u8]| {
        let Some((head, rest)) = data.split_first_chunk::<6>() else {
            return;
        };
        let (format, channels) = match head[0] % 7 {
            0 => (pf::GRAY, 1),
            1 => (pf::RGB, 3),
            2 => (pf::BGR, 3),
            3 => (pf::RGBA, 4),
            4 => (pf::BGRA, 4),
            5 => (pf::MJPEG, 0),
            _ => (i32::from(head[0]), 1),
        };
        let w = usize::from(u16::from_le_bytes([head[1], head[2]]));
        let h = usize::from(u16::from_le_bytes([head[3], head[4]]));
        let stride = w * channels + usize::from(head[5]);
        let base = alloc_track::reset();
        let r = from_camera_frame_limited(w, h, stride, format, rest, FUZZ_MAX_IMAGE_BYTES);
        let peak = alloc_track::peak_above(base);
        assert!(
            peak <= FUZZ_MAX_DECODE_ALLOC,
            "a {w}x{h} frame of {} bytes allocated {peak} bytes at the peak",
            rest.len()
        );
        if let Ok(img) = r {
            assert_eq!((img.width(), img.height()), (w, h));
            assert!(w * h <= FUZZ_MAX_IMAGE_BYTES);
        }
    });
}

/// The image of an AprilTag detector input: byte 0 and 1 give width and height (8 + b % 57:
/// 8-64 pixels), the rest the grey pixels row by row (cycled to fill the image; white when none).
fn detector_image(data: &[u8]) -> apprentice_scene::GrayImage {
    let w = 8 + usize::from(data.first().copied().unwrap_or(0)) % 57;
    let h = 8 + usize::from(data.get(1).copied().unwrap_or(0)) % 57;
    let px = data.get(2..).unwrap_or_default();
    let pixels: Vec<u8> = if px.is_empty() {
        vec![255; w * h]
    } else {
        px.iter().copied().cycle().take(w * h).collect()
    };
    apprentice_scene::GrayImage::from_vec(w, h, pixels).unwrap()
}

/// The AprilTag detector (apriltag-sys, C) on arbitrary small grey images with perception's
/// default configuration (tag36h11): no crash, and every detection is sane: a tag36h11 id
/// (< 587), at most the configured Hamming distance, finite corners and centre.
#[test]
fn apriltag_detector() {
    use apprentice_perception::detector::Detector;
    let config = apprentice_scene::DetectorConfig::default();
    let max_hamming = config.max_hamming;
    // (a Mutex, not a RefCell: the closure must be RefUnwindSafe)
    let det = std::sync::Mutex::new(Detector::new(config).unwrap());
    bolero::check!().for_each(|data: &[u8]| {
        let img = detector_image(data);
        let found = det.lock().unwrap().detect(&img).unwrap();
        for d in &found {
            assert!(d.id < 587 && d.hamming <= max_hamming, "{d:?}");
            assert!(d.margin.is_finite(), "{d:?}");
            assert!(
                d.corners
                    .iter()
                    .chain([&d.center])
                    .all(|p| p.x.is_finite() && p.y.is_finite()),
                "{d:?}"
            );
        }
    });
}

/// The detector's kept seed is a real tag (tag36h11 id 0, 4 px cells, 48 x 48): the target
/// starts from an input that reaches the decoding of a quad, not only from noise.
#[test]
fn the_detector_seed_holds_a_tag_it_finds() {
    use apprentice_perception::detector::Detector;
    let seed = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("__fuzz__/apriltag_detector/corpus/tag36h11_id0_48x48"),
    )
    .unwrap();
    let img = detector_image(&seed);
    assert_eq!((img.width(), img.height()), (48, 48));
    let found = Detector::new(apprentice_scene::DetectorConfig::default())
        .unwrap()
        .detect(&img)
        .unwrap();
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!((found[0].id, found[0].hamming), (0, 0));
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
        "image_decoders",
        "camera_frames",
        "apriltag_detector",
    ] {
        let corpus = dir.join(target).join("corpus");
        let n = std::fs::read_dir(&corpus)
            .map(|d| d.filter_map(Result::ok).count())
            .unwrap_or(0);
        assert!(n > 0, "{} holds no inputs", corpus.display());
    }
}
