//! Detection speed: ms per frame at 640x480 and 1280x720, clean and noisy, decimate 1 and 2,
//! against apriltag-python 3.4.5 (the same C core) on the same PGM bytes, in the same run.
//!
//! `cargo bench -p apprentice-perception --bench detect` (needs `.venv` with
//! tools/python/requirements-bench.txt for the peer; without it only the Rust side runs).
//! Both sides: 1 thread, tag36h11, max hamming 2, refine_edges, no blur. Rust and Python batches
//! alternate (the peer runs as a child process answering requests on a pipe) and each figure is
//! the best of 5 batch means with the same iteration count on both sides, so machine load hits
//! both alike. The Rust figure includes the copy of the image into a C-owned buffer that the
//! wrapper makes on every call; apriltag-python lends its numpy buffer instead.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_perception::{Detector, DetectorConfig};
use apprentice_scene::tag_image::tag_outer_size;
use apprentice_scene::{GrayImage, Intrinsics, RenderObject, RenderSettings, Renderer};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

const BATCHES: usize = 5;

/// Eight tagged plates at 0.4..1.5 m in a 4 x 2 grid of directions, and four untagged boxes
/// behind them, seen by a camera with a 70 degree horizontal field of view.
fn scene_image(width: usize, height: usize, noise: f64, seed: u64) -> GrayImage {
    let f = width as f64 / 1.4;
    let k = Intrinsics::new(f, f, width as f64 / 2.0, height as f64 / 2.0).unwrap();
    let settings = RenderSettings {
        blur_sigma: 0.8,
        noise_sigma: noise,
        ..RenderSettings::new(width, height, k)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut objects = Vec::new();
    for i in 0..12u32 {
        let (z, u, v) = if i < 8 {
            let (col, row) = (f64::from(i % 4), f64::from(i / 4));
            let u = (col + 0.5 + rng.gen_range(-0.1..0.1)) * width as f64 / 4.0;
            let v = (row + 0.5 + rng.gen_range(-0.1..0.1)) * height as f64 / 2.0;
            (rng.gen_range(0.4..1.5), u, v)
        } else {
            let u = rng.gen_range(0.2..0.8) * width as f64;
            let v = rng.gen_range(0.2..0.8) * height as f64;
            (rng.gen_range(1.7..2.0), u, v)
        };
        let ray = k.ray(u, v);
        let phi: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let axis = Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0));
        let rot = UnitQuaternion::from_axis_angle(&axis, rng.gen_range(0.35..0.7))
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.gen_range(-3.0..3.0));
        let pose = Isometry3::from_parts(Translation3::from(ray * z), rot);
        if i < 8 {
            objects.push(RenderObject::tag_plate(i, 0.05, pose));
        } else {
            objects.push(RenderObject {
                camera_from_object: pose,
                half_extents: Vector3::repeat(tag_outer_size(0.05)),
                albedo: 40.0 + 35.0 * i as f32,
                tags: vec![],
                transparent: false,
            });
        }
    }
    Renderer::new(settings)
        .unwrap()
        .render(&objects, &mut rng)
        .unwrap()
}

fn detector(decimate: f32) -> Detector {
    Detector::new(DetectorConfig {
        decimate,
        ..DetectorConfig::default()
    })
    .unwrap()
}

/// Mean ms per frame over one batch.
fn rust_batch(det: &mut Detector, img: &GrayImage, iterations: usize) -> f64 {
    let t0 = Instant::now();
    for _ in 0..iterations {
        std::hint::black_box(det.detect(img).unwrap());
    }
    t0.elapsed().as_secs_f64() / iterations as f64 * 1e3
}

struct Peer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    fn spawn(python: &Path, script: &Path) -> Option<Peer> {
        let mut child = Command::new(python)
            .arg(script)
            .arg("--serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .ok()?;
        let stdin = child.stdin.take()?;
        let stdout = BufReader::new(child.stdout.take()?);
        Some(Peer {
            child,
            stdin,
            stdout,
        })
    }

    /// One batch on the peer: (ms per frame, tags found).
    fn batch(&mut self, file: &Path, decimate: f32, iterations: usize) -> Option<(f64, usize)> {
        writeln!(self.stdin, "{decimate} {iterations} {}", file.display()).ok()?;
        self.stdin.flush().ok()?;
        // Skip anything that is not the JSON answer (notices printed by imports).
        let mut line = String::new();
        while !line.trim_start().starts_with('{') {
            line.clear();
            if self.stdout.read_line(&mut line).ok()? == 0 {
                return None;
            }
        }
        let v: serde_json::Value = serde_json::from_str(&line).ok()?;
        Some((v["ms_per_frame"].as_f64()?, v["tags"].as_u64()? as usize))
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        // Closing stdin ends the peer's request loop.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = root.join(".venv/bin/python");
    let script = root.join("tools/bench/apriltag_python.py");
    let mut peer = if python.exists() {
        Peer::spawn(&python, &script)
    } else {
        eprintln!(
            "note: {} not found; run `python3 -m venv .venv && .venv/bin/pip install -r tools/python/requirements-bench.txt` for the apriltag-python comparison",
            python.display()
        );
        None
    };
    let dir = std::env::temp_dir().join(format!(
        "apprentice-perception-bench-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("640x480 clean", 640, 480, 0.0),
        ("640x480 noisy", 640, 480, 3.0),
        ("1280x720 clean", 1280, 720, 0.0),
        ("1280x720 noisy", 1280, 720, 3.0),
    ];
    println!(
        "AprilTag detection, ms/frame (best of {BATCHES} alternating batches), 1 thread, tag36h11; \
         noisy = Gaussian noise sigma 3 grey levels, all images blurred 0.8 px"
    );
    println!(
        "{:<16} {:>4} {:>6} {:>10} {:>12} {:>9} {:>10}",
        "image", "dec", "iters", "rust ms", "python ms", "py/rust", "tags r/py"
    );
    let mut ratios = Vec::new();
    for (i, (name, w, h, noise)) in cases.iter().enumerate() {
        let img = scene_image(*w, *h, *noise, 1000 + (i as u64 / 2));
        let file = dir.join(format!("{}.pgm", name.replace(' ', "_")));
        std::fs::write(&file, img.to_pgm()).unwrap();
        // Both sides read the same bytes.
        let img = apprentice_perception::image::open(&file).unwrap();
        for decimate in [1.0f32, 2.0] {
            let mut det = detector(decimate);
            let rust_tags = det.detect(&img).unwrap().len();
            // ~0.2 s per batch.
            let per = rust_batch(&mut det, &img, 2);
            let iterations = ((200.0 / per).round() as usize).clamp(2, 500);
            let (mut rust_ms, mut py_ms, mut py_tags) = (f64::INFINITY, f64::INFINITY, None);
            for _ in 0..BATCHES {
                rust_ms = rust_ms.min(rust_batch(&mut det, &img, iterations));
                if let Some(p) = peer.as_mut() {
                    match p.batch(&file, decimate, iterations) {
                        Some((ms, tags)) => {
                            py_ms = py_ms.min(ms);
                            py_tags = Some(tags);
                        }
                        None => {
                            eprintln!("peer stopped answering; continuing without it");
                            peer = None;
                        }
                    }
                }
            }
            match py_tags {
                Some(py_tags) => {
                    ratios.push(py_ms / rust_ms);
                    println!(
                        "{name:<16} {decimate:>4} {iterations:>6} {rust_ms:>10.3} {py_ms:>12.3} {:>9.3} {:>6}/{}",
                        py_ms / rust_ms,
                        rust_tags,
                        py_tags
                    );
                }
                None => println!(
                    "{name:<16} {decimate:>4} {iterations:>6} {rust_ms:>10.3} {:>12} {:>9} {:>6}/-",
                    "-", "-", rust_tags
                ),
            }
        }
    }
    if !ratios.is_empty() {
        let geo = (ratios.iter().map(|r| r.ln()).sum::<f64>() / ratios.len() as f64).exp();
        println!("geometric mean of python/rust time ratios: {geo:.3} (> 1: Rust faster)");
    }
    drop(peer);
    let _ = std::fs::remove_dir_all(&dir);
}
