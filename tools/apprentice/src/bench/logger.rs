//! `apprentice bench logger`: the MCAP logger under a robot's load. A publisher sends a 1 kHz
//! `robot_state_t` stream (7 joints) and 30 Hz 640x480 RGB `image_t` frames on a real bus; the
//! logger (its library loop, in a thread of this process, as `apprentice-logger` runs it) writes
//! them to MCAP. Prints what was published, received, written and dropped, the sustained rate,
//! and then the writer's own capacity (the same stream written as fast as it goes, no bus).
//! Run inside a private network namespace:
//! `tools/netns-run target/release/apprentice bench logger`.

use anyhow::bail;
use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::bot_core::{image_t, robot_state_t};
use apprentice_lcmtypes::channels;
use apprentice_logger::foxglove::FoxgloveOptions;
use apprentice_logger::reader::Contents;
use apprentice_logger::schema::Catalog;
use apprentice_logger::service::{run as serve, Logger, LoggerConfig};
use apprentice_logger::session::Session;
use apprentice_service::{Clock, ServiceStats, Shutdown, SystemClock};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct LoggerArgs {
    /// Bus URL.
    #[arg(long, default_value = "udpm://239.255.76.67:7667?ttl=0")]
    url: String,
    /// Seconds of traffic.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Robot state rate (Hz).
    #[arg(long, default_value_t = 1000.0)]
    state_rate: f64,
    /// Image rate (Hz).
    #[arg(long, default_value_t = 30.0)]
    image_rate: f64,
    /// Output directory (default: a fresh directory under the system temp dir, removed after).
    #[arg(long)]
    out: Option<std::path::PathBuf>,
}

fn state(utime: i64, i: u64) -> robot_state_t {
    let q = |j: usize| ((i as f64) * 0.001 + j as f64).sin() as f32;
    robot_state_t {
        utime,
        num_joints: 7,
        joint_name: (0..7).map(|j| format!("iiwa_joint_{}", j + 1)).collect(),
        joint_position: (0..7).map(q).collect(),
        joint_velocity: (0..7).map(|j| q(j) * 0.1).collect(),
        joint_effort: (0..7).map(|j| q(j) * 3.0).collect(),
        ..Default::default()
    }
}

/// A camera-like frame: a moving gradient with sensor noise in the low bits (compresses about as
/// well as a real indoor scene, not as well as a constant image).
fn image(utime: i64, frame: u64) -> image_t {
    let (w, h) = (640usize, 480usize);
    let mut x = frame.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut data = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        for c in 0..w {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let n = (x >> 60) as usize;
            let base = (r + c + frame as usize * 4) & 0xff;
            data.push((base + n) as u8);
            data.push(((base / 2) + n) as u8);
            data.push((255 - base + n) as u8);
        }
    }
    image_t {
        utime,
        width: w as i32,
        height: h as i32,
        row_stride: (w * 3) as i32,
        pixelformat: image_t::PIXEL_FORMAT_RGB,
        size: data.len() as i32,
        data,
        nmetadata: 0,
        metadata: vec![],
    }
}

/// The publication schedule: (offset from start, is_image, index).
fn schedule(a: &LoggerArgs) -> Vec<(Duration, bool, u64)> {
    let mut v = Vec::new();
    let n_state = (a.duration * a.state_rate) as u64;
    let n_image = (a.duration * a.image_rate) as u64;
    for i in 0..n_state {
        v.push((Duration::from_secs_f64(i as f64 / a.state_rate), false, i));
    }
    for i in 0..n_image {
        v.push((Duration::from_secs_f64(i as f64 / a.image_rate), true, i));
    }
    v.sort_by_key(|e| e.0);
    v
}

pub fn run(a: LoggerArgs) -> anyhow::Result<()> {
    let tmp = std::env::temp_dir().join(format!("apprentice-bench-logger-{}", std::process::id()));
    let out = a.out.clone().unwrap_or_else(|| tmp.clone());
    let lcm = Lcm::new(&a.url)?;
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
    let clock = Arc::new(SystemClock);
    // As apprentice-logger runs by default: with the Foxglove channels, for a robot whose
    // joints the states name.
    let mut config = LoggerConfig::new(&out);
    config.writer.foxglove = Some(FoxgloveOptions::default());
    let logger = Logger::new(
        config,
        catalog.clone(),
        Session::new(clock.now_utime(), "bench").with_robot("iiwa14")?,
    )?;
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let server = {
        let (lcm, shutdown, stats, clock) =
            (lcm.clone(), shutdown.clone(), stats.clone(), clock.clone());
        std::thread::spawn(move || serve(&lcm, logger, &stats, &shutdown, clock.as_ref(), 20_000))
    };
    std::thread::sleep(Duration::from_millis(300));
    // Pre-encode the frames so that the publisher keeps its schedule.
    let frames: Vec<Vec<u8>> = (0..4)
        .map(|f| image(0, f).encode())
        .collect::<Result<_, _>>()?;
    let plan = schedule(&a);
    println!(
        "logger under load over {}: {:.0} Hz robot_state_t + {:.0} Hz 640x480 RGB image_t ({} B) for {:.0} s",
        a.url,
        a.state_rate,
        a.image_rate,
        frames[0].len(),
        a.duration
    );
    let (mut states, mut images, mut bytes, mut late) = (0u64, 0u64, 0u64, 0u64);
    let start = Instant::now();
    for (at, is_image, i) in &plan {
        let due = start + *at;
        match due.checked_duration_since(Instant::now()) {
            Some(d) => std::thread::sleep(d),
            None if Instant::now() - due > Duration::from_millis(5) => late += 1,
            None => {}
        }
        let now = clock.now_utime();
        if *is_image {
            let mut f = frames[(*i % 4) as usize].clone();
            f[8..16].copy_from_slice(&now.to_be_bytes());
            lcm.publish_raw(channels::CAMERA_IMAGE.name(), &f)?;
            images += 1;
            bytes += f.len() as u64;
        } else {
            let s = state(now, *i).encode()?;
            lcm.publish_raw(channels::ROBOT_STATE.name(), &s)?;
            states += 1;
            bytes += s.len() as u64;
        }
    }
    let sent_for = start.elapsed();
    std::thread::sleep(Duration::from_millis(500));
    shutdown.request();
    let summary = match server.join() {
        Ok(r) => r?,
        Err(_) => bail!("logger thread panicked"),
    };
    let elapsed = start.elapsed().as_secs_f64();
    let file = summary.stats.files.first().cloned();
    let file_bytes = file
        .as_ref()
        .and_then(|f| std::fs::metadata(f).ok())
        .map_or(0, |m| m.len());
    let published = states + images;
    println!(
        "published: {states} states + {images} images = {published} messages, {:.1} MB in {:.2} s ({} sent > 5 ms late)",
        bytes as f64 / 1e6,
        sent_for.as_secs_f64(),
        late
    );
    println!(
        "logged:    {} messages (+{} Foxglove), {:.1} MB payload; dropped by the queue: {}; not logged: {}; rejected datagrams: {}",
        summary.stats.messages,
        summary.stats.foxglove_messages,
        summary.stats.payload_bytes as f64 / 1e6,
        summary.dropped,
        summary.stats.not_logged,
        lcm.stats().rejected.iter().map(|(_, n)| n).sum::<u64>()
    );
    println!(
        "sustained: {:.0} messages/s, {:.1} MB/s payload; file {:.1} MB (zstd {:.2}x)",
        summary.stats.messages as f64 / sent_for.as_secs_f64(),
        summary.stats.payload_bytes as f64 / 1e6 / sent_for.as_secs_f64(),
        file_bytes as f64 / 1e6,
        summary.stats.payload_bytes as f64 / file_bytes.max(1) as f64
    );
    let _ = elapsed;
    // Read back: every message present.
    if let Some(f) = &file {
        let c = Contents::read(f)?;
        let n = |t: &str| c.messages.iter().filter(|m| m.channel.topic == t).count();
        println!(
            "read back: {} states, {} images, complete file: {}",
            n(channels::ROBOT_STATE.name()),
            n(channels::CAMERA_IMAGE.name()),
            c.error.is_none()
        );
    }
    // Writer capacity: the same stream into a file, no bus, as fast as it goes; then again
    // with the Foxglove channels apprentice-logger writes by default (robot iiwa14, whose
    // joints the states name: transforms at 20 Hz, images at 5 Hz).
    let raw = capacity(
        &plan,
        &frames,
        &out.join("capacity"),
        catalog.clone(),
        None,
        t0_now(&*clock),
    )?;
    let fox = capacity(
        &plan,
        &frames,
        &out.join("capacity-foxglove"),
        catalog,
        Some(FoxgloveOptions::default()),
        t0_now(&*clock),
    )?;
    for (label, (secs, bytes, file, extra)) in [("capacity:", raw), ("+foxglove:", fox)] {
        println!(
            "{label:<10} {} messages ({:.1} MB) written in {:.2} s = {:.0} messages/s, {:.1} MB/s ({:.1}x the live stream); file {:.1} MB, {} Foxglove messages",
            plan.len(),
            bytes as f64 / 1e6,
            secs,
            plan.len() as f64 / secs,
            bytes as f64 / 1e6 / secs,
            a.duration / secs,
            file as f64 / 1e6,
            extra
        );
    }
    println!(
        "foxglove cost: {:.2}x the writing time, {:.2}x the file size",
        fox.0 / raw.0,
        fox.2 as f64 / raw.2.max(1) as f64
    );
    if a.out.is_none() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    if summary.dropped > 0 || summary.stats.messages != published {
        bail!(
            "the logger lost messages: {} published, {} logged, {} dropped",
            published,
            summary.stats.messages,
            summary.dropped
        );
    }
    Ok(())
}

fn t0_now(clock: &dyn Clock) -> i64 {
    clock.now_utime()
}

/// Write the bench's stream into `dir` as fast as the writer goes: (seconds, payload bytes,
/// file bytes, Foxglove messages).
fn capacity(
    plan: &[(Duration, bool, u64)],
    frames: &[Vec<u8>],
    dir: &std::path::Path,
    catalog: Arc<Catalog>,
    foxglove: Option<FoxgloveOptions>,
    t0: i64,
) -> anyhow::Result<(f64, u64, u64, u64)> {
    let mut config = LoggerConfig::new(dir);
    let mut session = Session::new(t0, "bench capacity");
    if foxglove.is_some() {
        session = session.with_robot("iiwa14")?;
    }
    config.writer.foxglove = foxglove;
    let mut l = Logger::new(config, catalog, session)?;
    let t = Instant::now();
    let mut bytes = 0u64;
    for (at, is_image, i) in plan {
        let ut = t0 + at.as_micros() as i64;
        let data = if *is_image {
            frames[(*i % 4) as usize].clone()
        } else {
            state(ut, *i).encode()?
        };
        bytes += data.len() as u64;
        let ch = if *is_image {
            channels::CAMERA_IMAGE.name()
        } else {
            channels::ROBOT_STATE.name()
        };
        l.log(ch, &data, ut)?;
        l.tick(ut)?;
    }
    let summary = l.finish()?;
    let secs = t.elapsed().as_secs_f64();
    let file: u64 = summary
        .files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    Ok((secs, bytes, file, summary.foxglove_messages))
}
