//! `apprentice-sim --robot R --scene S`: the kinematic simulator on the bus.
use anyhow::Context;
use apprentice_robot::Robot;
use apprentice_service::{BusArgs, Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use apprentice_sim::service::{run, Rates, SimService, SERVICE};
use apprentice_sim::{CalibrationModel, ContactConfig, Push, Sim, SimConfig, TrackingModel};
use clap::Parser;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-sim",
    version,
    about = "Kinematic robot, object and camera simulator"
)]
struct Args {
    /// Robot (name under robots/ or a path to its TOML).
    #[arg(long)]
    robot: String,
    /// Scene (name of a shipped scene, e.g. pick_drop, or a path to a scene TOML).
    #[arg(long)]
    scene: String,
    /// Steps (robot states) per simulated second.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Camera images per simulated second (0: no camera).
    #[arg(long, default_value_t = 10.0)]
    camera_hz: f64,
    /// Scene states (SIM_SCENE_STATE) per simulated second.
    #[arg(long, default_value_t = 10.0)]
    scene_hz: f64,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Tracking error model: none | field:RMS_M[:LENGTH_M] (e.g. field:0.02, the experiments' 2 cm RMS).
    #[arg(long, default_value = "none")]
    tracking_error: String,
    /// Contact and wrench model: none | on (the documented defaults) | PATH of a contact TOML
    /// file (see the README's "Contacts, wrench, pushes"). The wrist wrench is reported in
    /// EST_ROBOT_STATE's force_torque.
    #[arg(long, default_value = "none")]
    contact: String,
    /// Scripted push on a tool, EFFECTOR:FX,FY,FZ:START_S:DURATION_S (N in the base frame,
    /// seconds of sim time after each reset), e.g. right:0,20,0:1:0.5. Repeatable.
    #[arg(long)]
    push: Vec<String>,
    /// Kinematic calibration error: none | MM:MRAD (every moving joint's origin off by MM
    /// millimetres and MRAD milliradians, seeded by --seed; e.g. 5:5). Encoders stay exact.
    #[arg(long, default_value = "none")]
    calibration_error: String,
    /// Seed of the tracking field, the calibration offsets and the render noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulation time at start, microseconds (default: the wall clock at start).
    #[arg(long)]
    start_utime: Option<i64>,
    /// Keep the camera at the scene's fixed mount even when the robot has a camera_mount.
    #[arg(long)]
    fixed_camera: bool,
    /// Oldest command counter accepted behind this process's wall clock, seconds (with
    /// --command-key; 0: counter order only).
    #[arg(long, default_value_t = 5.0)]
    command_max_age_s: f64,
    #[command(flatten)]
    key: apprentice_service::command_auth::CommandKeyArgs,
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
    let mut scene = apprentice_sim::scene::load(&args.scene)
        .with_context(|| format!("scene {}", args.scene))?;
    if args.fixed_camera {
        scene.camera_on_robot = false;
    }
    let robot = Robot::load(&args.robot).with_context(|| format!("robot {}", args.robot))?;
    let wall: Arc<dyn Clock> = Arc::new(SystemClock);
    let cfg = SimConfig {
        tracking: TrackingModel::parse(&args.tracking_error)?,
        seed: args.seed,
        start_utime: args.start_utime.unwrap_or_else(|| wall.now_utime()),
    };
    let rates = Rates {
        rate_hz: args.rate_hz,
        camera_hz: args.camera_hz,
        scene_hz: args.scene_hz,
        speed: args.speed,
    };
    let contact = ContactConfig::parse_spec(&args.contact)?;
    let pushes = args
        .push
        .iter()
        .map(|p| Push::parse(p))
        .collect::<Result<Vec<_>, _>>()?;
    let calibration = CalibrationModel::parse(&args.calibration_error)?;
    let mut sim = Sim::new(robot, scene, cfg)?;
    if let Some(c) = contact {
        sim.set_contact(c)?;
    }
    for p in pushes {
        sim.add_push(p)?;
    }
    sim.set_calibration(calibration)?;
    if !(args.command_max_age_s.is_finite() && args.command_max_age_s >= 0.0) {
        anyhow::bail!(
            "--command-max-age-s {}: seconds, 0 or more",
            args.command_max_age_s
        );
    }
    let mut service = SimService::new(sim, rates, wall)?;
    if let Some(key) = args.key.load()? {
        service = service.with_command_key(key, (args.command_max_age_s * 1e6).round() as i64);
    }
    let lcm = args.bus.open()?;
    let stats = Arc::new(ServiceStats::default());
    let _heartbeat = Heartbeat::start(
        lcm.clone(),
        SERVICE,
        stats.clone(),
        Arc::new(service.time()),
    );
    let shutdown = Shutdown::install()?;
    log::info!(
        "sim: {} in scene {} at {} Hz, camera {} Hz, speed {}x on {:?}; contact {}, {} push(es), calibration error {}; commands {}",
        args.robot,
        service.sim().scene().name,
        rates.rate_hz,
        rates.camera_hz,
        rates.speed,
        lcm.url(),
        args.contact,
        args.push.len(),
        args.calibration_error,
        if service.auth_counts().is_some() {
            "authenticated"
        } else {
            "NOT authenticated"
        }
    );
    run(&lcm, &mut service, stats, &shutdown)?;
    log::info!("sim: stopped");
    Ok(())
}
