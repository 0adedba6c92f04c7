//! `apprentice-logger`: every message on the bus into MCAP files under `--out`.
use anyhow::Context;
use apprentice_logger::schema::Catalog;
use apprentice_logger::service::{run, Logger, LoggerConfig};
use apprentice_logger::session::Session;
use apprentice_service::{BusArgs, Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-logger",
    version,
    about = "MCAP logger of the LCM bus"
)]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    robots: apprentice_robot::RobotsDirArgs,
    /// Output directory (created if missing).
    #[arg(long, default_value = "logs")]
    out: std::path::PathBuf,
    /// Robot whose TOML and URDF are attached (name under robots/ or a path).
    #[arg(long)]
    robot: Option<String>,
    /// Scene file attached (name under services/perception/scenes/ or a path).
    #[arg(long)]
    scene: Option<String>,
    /// Seed of the session, recorded in the session metadata.
    #[arg(long)]
    seed: Option<u64>,
    /// Start a new file after N MB (10^6 bytes).
    #[arg(long)]
    rotate_mb: Option<f64>,
    /// Start a new file after N seconds.
    #[arg(long)]
    rotate_s: Option<f64>,
    /// File name prefix.
    #[arg(long, default_value = "apprentice")]
    prefix: String,
    /// Subscription queue capacity in messages (drops are counted and reported).
    #[arg(long, default_value_t = 20_000)]
    queue: usize,
}

fn main() -> std::process::ExitCode {
    apprentice_service::exit_with(real_main())
}

fn real_main() -> anyhow::Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let args = Args::parse();
    args.robots.apply();
    let clock = Arc::new(SystemClock);
    let lcm = args.bus.open()?;
    let mut session = Session::new(clock.now_utime(), format!("bus {:?}", lcm.url()));
    session.seed = args.seed;
    if let Some(r) = &args.robot {
        session = session.with_robot(r)?;
    }
    if let Some(s) = &args.scene {
        session = session.with_scene(s)?;
    }
    let mut config = LoggerConfig::new(&args.out);
    config.prefix = args.prefix.clone();
    config.rotate_bytes = args.rotate_mb.map(|mb| (mb * 1e6) as u64);
    config.rotate_us = args.rotate_s.map(|s| (s * 1e6) as i64);
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
    let logger = Logger::new(config, catalog, session).context("starting the log")?;
    log::info!("logger: writing {:?}", logger.current_path());
    let stats = Arc::new(ServiceStats::default());
    let _heartbeat = Heartbeat::start(lcm.clone(), "logger", stats.clone(), clock.clone());
    let shutdown = Shutdown::install()?;
    let summary = run(&lcm, logger, &stats, &shutdown, clock.as_ref(), args.queue)?;
    let s = &summary.stats;
    println!(
        "logged {} messages ({} payload bytes) in {} file(s), {} dropped by the queue, {} not logged (write errors: {})",
        s.messages,
        s.payload_bytes,
        s.files.len(),
        summary.dropped,
        s.not_logged,
        s.write_errors
    );
    for f in &s.files {
        println!("  {}", f.display());
    }
    if s.write_errors > 0 {
        anyhow::bail!("{} write error(s); see the log above", s.write_errors);
    }
    Ok(())
}
