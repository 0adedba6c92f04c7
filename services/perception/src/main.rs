//! `apprentice-perception --scene FILE`: AprilTag detection on camera images from the bus.
use anyhow::Context;
use apprentice_perception::service::{run, PerceptionService};
use apprentice_perception::Scene;
use apprentice_service::{BusArgs, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-perception",
    version,
    about = "AprilTag perception service"
)]
struct Args {
    /// Scene file (TOML): camera, tag family and sizes, tag-to-object map.
    #[arg(long)]
    scene: std::path::PathBuf,
    /// Robot whose `camera_mount` frame carries the camera (name under robots/ or a path): the
    /// camera pose then follows EST_ROBOT_STATE instead of the scene's fixed mount.
    #[arg(long)]
    robot: Option<String>,
    /// Refuse camera images whose declared decoded size (width x height x bytes per pixel; for
    /// MJPEG what the JPEG header declares) exceeds this many bytes, before decoding them. The
    /// default, 48 MiB, holds a 4096x2160 frame at 4 bytes a pixel with 42 % to spare.
    #[arg(long, value_name = "BYTES", default_value_t = apprentice_perception::image::DEFAULT_MAX_IMAGE_BYTES)]
    max_image_bytes: usize,
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    robots: apprentice_robot::RobotsDirArgs,
}

fn main() -> std::process::ExitCode {
    apprentice_service::exit_with(real_main())
}

fn real_main() -> anyhow::Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let args = Args::parse();
    args.robots.apply();
    let scene =
        Scene::load(&args.scene).with_context(|| format!("scene {}", args.scene.display()))?;
    let lcm = args.bus.open()?;
    let clock = Arc::new(SystemClock);
    let mut service =
        PerceptionService::new(scene, clock.clone())?.with_max_image_bytes(args.max_image_bytes);
    if let Some(r) = &args.robot {
        let robot = apprentice_robot::Robot::load(r).with_context(|| format!("robot {r}"))?;
        service = service.with_robot_mount(apprentice_perception::mount::RobotMount::new(robot)?);
    }
    let stats = Arc::new(ServiceStats::default());
    let _heartbeat = Heartbeat::start(lcm.clone(), "perception", stats.clone(), clock);
    let shutdown = Shutdown::install()?;
    log::info!("perception: serving {:?}", lcm.url());
    run(&lcm, &mut service, &stats, &shutdown)?;
    log::info!("perception: stopped");
    Ok(())
}
