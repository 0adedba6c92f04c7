//! `apprentice bench perception`: end-to-end image-in to pose-out latency over LCM. A rendered
//! camera image is published on CAMERA_IMAGE; the perception service (its library loop, in a
//! thread, on the same real bus) answers on OBJECT_POSES; latency is from publish to the receipt
//! of the poses for that image. Run inside a private network namespace:
//! `tools/netns-run target/release/apprentice bench perception`.

use super::lcm::percentile;
use anyhow::{bail, Context};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_lcmtypes::channels;
use apprentice_perception::service::{run as serve, PerceptionService};
use apprentice_scene::{Renderer, Scene};
use apprentice_service::{ServiceStats, Shutdown, SystemClock};
use rand::SeedableRng;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct PerceptionArgs {
    /// Bus URL.
    #[arg(long, default_value = "udpm://239.255.76.67:7667?ttl=0")]
    url: String,
    /// Frames per resolution.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Frame rate of the simulated camera.
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Scene (camera, tags, objects); rendered at 1280x720 and scaled to 640x480.
    #[arg(long)]
    scene: Option<std::path::PathBuf>,
}

fn scaled(mut scene: Scene, w: usize, h: usize) -> Scene {
    let s = w as f64 / scene.camera.width as f64;
    scene.camera.width = w;
    scene.camera.height = h;
    scene.camera.fx *= s;
    scene.camera.fy *= s;
    scene.camera.cx *= s;
    scene.camera.cy *= s;
    scene
}

pub fn run(a: PerceptionArgs) -> anyhow::Result<()> {
    let path = a.scene.clone().unwrap_or_else(|| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../services/perception/scenes/three_objects.toml")
    });
    let base = Scene::load(&path).with_context(|| format!("scene {}", path.display()))?;
    let lcm = Lcm::new(&a.url)?;
    println!(
        "perception end-to-end latency over {} ({} frames at {} Hz per resolution)",
        a.url, a.frames, a.rate
    );
    println!(
        "{:>10} {:>8} {:>9} {:>9} {:>9} {:>12} {:>8}",
        "image", "objects", "p50 ms", "p99 ms", "max ms", "detect p50", "lost"
    );
    for (w, h) in [(640usize, 480usize), (1280, 720)] {
        let scene = if w == base.camera.width {
            base.clone()
        } else {
            scaled(base.clone(), w, h)
        };
        let mut settings = scene.render_settings();
        settings.noise_sigma = 2.0;
        settings.blur_sigma = 0.8;
        let img = Renderer::new(settings)?.render(
            &scene.render_objects(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        )?;
        let poses = lcm.subscribe_on(channels::OBJECT_POSES, 100)?;
        let tags = lcm.subscribe_on(channels::TAG_DETECTIONS, 100)?;
        let shutdown = Shutdown::manual();
        let server = {
            let (lcm, shutdown, scene) = (lcm.clone(), shutdown.clone(), scene.clone());
            std::thread::spawn(move || -> anyhow::Result<()> {
                let mut svc = PerceptionService::new(scene, Arc::new(SystemClock))?;
                serve(&lcm, &mut svc, &ServiceStats::default(), &shutdown)?;
                Ok(())
            })
        };
        std::thread::sleep(Duration::from_millis(300));
        let mut sent: HashMap<i64, Instant> = HashMap::new();
        let mut lat = Vec::new();
        let mut nobj = 0;
        let period = Duration::from_secs_f64(1.0 / a.rate.max(0.1));
        for i in 0..a.frames as i64 {
            let msg = image_t {
                utime: i + 1,
                width: w as i32,
                height: h as i32,
                row_stride: w as i32,
                pixelformat: image_t::PIXEL_FORMAT_GRAY,
                size: (w * h) as i32,
                data: img.as_bytes().to_vec(),
                nmetadata: 0,
                metadata: vec![],
            };
            let t = Instant::now();
            sent.insert(i + 1, t);
            lcm.publish_on(channels::CAMERA_IMAGE, &msg)?;
            while let Ok(p) = poses.recv_timeout(period.saturating_sub(t.elapsed())) {
                if let Some(t0) = sent.get(&p.msg.image_utime) {
                    lat.push(t0.elapsed().as_secs_f64() * 1e3);
                    nobj = p.msg.nobjects;
                }
            }
        }
        let drain = Instant::now() + Duration::from_secs(2);
        while lat.len() < a.frames && Instant::now() < drain {
            if let Ok(p) = poses.recv_timeout(Duration::from_millis(50)) {
                if let Some(t0) = sent.get(&p.msg.image_utime) {
                    lat.push(t0.elapsed().as_secs_f64() * 1e3);
                }
            }
        }
        shutdown.request();
        match server.join() {
            Ok(r) => r?,
            Err(_) => bail!("perception thread panicked"),
        }
        let mut detect: Vec<f64> = std::iter::from_fn(|| tags.recv_timeout(Duration::ZERO).ok())
            .map(|t| t.msg.detect_ms)
            .collect();
        detect.sort_by(f64::total_cmp);
        lat.sort_by(f64::total_cmp);
        println!(
            "{:>10} {:>8} {:>9.2} {:>9.2} {:>9.2} {:>12.2} {:>8}",
            format!("{w}x{h}"),
            nobj,
            percentile(&lat, 0.5),
            percentile(&lat, 0.99),
            lat.last().copied().unwrap_or(f64::NAN),
            percentile(&detect, 0.5),
            a.frames - lat.len()
        );
    }
    Ok(())
}
