//! `apprentice-executor --robot R`: executes approved plans, the only process that moves the robot.
use anyhow::Context;
use apprentice_executor::{service::run_signed, ExecConfig, Executor};
use apprentice_service::sim_clock::SimClockFollower;
use apprentice_service::{BusArgs, Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-executor",
    version,
    about = "Executes approved plans"
)]
struct Args {
    /// Robot (name under robots/ or a path to its TOML).
    #[arg(long)]
    robot: String,
    /// Largest |plan start - measured| per joint for a plan to be fresh (rad or m).
    #[arg(long, default_value_t = ExecConfig::default().stale_tolerance)]
    stale_tolerance: f64,
    /// Per-joint distance to the last knot that counts as arrived (rad or m).
    #[arg(long, default_value_t = ExecConfig::default().goal_tolerance)]
    goal_tolerance: f64,
    /// Directory of the durable stop latch (executor-stop.json): a STOP is written there before it
    /// is acknowledged, and an executor that finds it starts stopped until CLEAR_STOP. Without it
    /// a stop lasts only as long as this process. `apprentice up` passes <logs>/state.
    #[arg(long)]
    state_dir: Option<std::path::PathBuf>,
    /// Bytes (wire encoding) of the plans awaiting approval, together: the oldest are dropped
    /// (counted in the heartbeat) to stay within it, a plan larger than it alone is refused.
    #[arg(long, value_name = "BYTES", default_value_t = apprentice_executor::DEFAULT_MAX_PLAN_BYTES)]
    max_plan_bytes: usize,
    /// Per-joint bound on |setpoint - measured| while a plan runs (rad or m): beyond it the plan
    /// is aborted and the robot held. 0: each joint's velocity limit x 0.25 s.
    #[arg(long, default_value_t = 0.0)]
    tracking_bound: f64,
    /// The robot driver's service name in heartbeats: a new instance of it aborts a running plan.
    #[arg(long, default_value = "sim")]
    driver_service: String,
    /// stream: the plan's knots streamed open loop (default). reactive: each plan run through
    /// the constraint-based controller (apprentice-control) on the measured joints and wrist
    /// wrench, at --rate-hz.
    #[arg(long, default_value = "stream", value_parser = ["stream", "reactive"])]
    mode: String,
    /// Reactive mode: control rate in clock time (Hz).
    #[arg(long, default_value_t = 200.0)]
    rate_hz: f64,
    /// Reactive mode: a tick whose computation takes longer than this (wall ms) holds the robot
    /// and is counted; default one period (1000 / --rate-hz); 0: no deadline.
    #[arg(long)]
    tick_deadline_ms: Option<f64>,
    /// Reactive mode: a measured contact force above this (N) stops the motion.
    #[arg(long, default_value_t = 50.0)]
    force_limit: f64,
    /// Reactive mode: controller ticks published on CONTROL_TICK (the logger records them):
    /// a rate in Hz of clock time (the nearest divisor of --rate-hz; ticks held for a missed
    /// deadline are always published) or `all` (every tick).
    #[arg(long, default_value = "20")]
    log_ticks: String,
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
    let robot = apprentice_robot::Robot::load(&args.robot)
        .with_context(|| format!("robot {}", args.robot))?;
    let reactive = match args.mode.as_str() {
        "reactive" => {
            let deadline = args.tick_deadline_ms.unwrap_or(1000.0 / args.rate_hz);
            let rc = apprentice_executor::reactive::ReactiveConfig {
                rate_hz: args.rate_hz,
                deadline_s: (deadline > 0.0).then_some(deadline * 1e-3),
                force_limit_n: args.force_limit,
                log_every: apprentice_executor::reactive::log_every_for(
                    &args.log_ticks,
                    args.rate_hz,
                )
                .map_err(anyhow::Error::msg)?,
                ..Default::default()
            };
            rc.validate().map_err(anyhow::Error::msg)?;
            Some(rc)
        }
        _ => None,
    };
    let cfg = ExecConfig {
        reactive,
        stale_tolerance: args.stale_tolerance,
        goal_tolerance: args.goal_tolerance,
        max_plan_bytes: args.max_plan_bytes,
        tracking_bound: args.tracking_bound,
        driver_service: args.driver_service.clone(),
        ..Default::default()
    };
    if !(args.tracking_bound >= 0.0 && args.tracking_bound.is_finite()) {
        anyhow::bail!(
            "--tracking-bound {} must be a finite number >= 0 (0: from the velocity limits)",
            args.tracking_bound
        );
    }
    let signer = args
        .key
        .load()?
        .map(apprentice_service::command_auth::Signer::new);
    if signer.is_none() {
        log::warn!("executor: no --command-key: ROBOT_COMMAND is sent unsigned");
    }
    let lcm = args.bus.open()?;
    // The simulator's clock when one publishes SIM_CLOCK (plans run in simulated time), else the
    // wall clock.
    let clock: Arc<dyn Clock> = Arc::new(SimClockFollower::new(&lcm, Arc::new(SystemClock))?);
    let mut ex = Executor::new(robot, cfg);
    match &args.state_dir {
        Some(dir) => {
            let latch = apprentice_executor::latch::StopLatch::new(dir)
                .with_context(|| format!("state directory {}", dir.display()))?;
            ex = ex.with_stop_latch(latch);
        }
        None => log::warn!("executor: no --state-dir: a STOP does not survive a restart"),
    }
    let stats = Arc::new(ServiceStats::default());
    let _heartbeat = Heartbeat::start(lcm.clone(), "executor", stats.clone(), clock.clone());
    let shutdown = Shutdown::install()?;
    run_signed(&lcm, &mut ex, &*clock, &stats, &shutdown, signer)?;
    Ok(())
}
