//! `apprentice-planner --robot <name>`: serves PLAN_REQUEST with plans on PLAN.

use std::sync::Arc;

use anyhow::Context;
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_planner::service::{run, PlannerService, SERVICE};
use apprentice_robot::Robot;
use apprentice_service::{BusArgs, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "apprentice-planner",
    about = "C-LEARN trajectory optimisation service"
)]
struct Args {
    /// Robot name (under robots/) or path to its TOML.
    #[arg(long)]
    robot: String,
    /// Worker threads [number of cores].
    #[arg(long)]
    workers: Option<usize>,
    /// Largest time budget any request gets, seconds.
    #[arg(long, default_value_t = 5.0)]
    max_budget_s: f64,
    /// Requests waiting for a worker, at most; more are answered BUSY at once.
    #[arg(long, default_value_t = apprentice_planner::service::QUEUE_CAPACITY)]
    queue: usize,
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
    let robot =
        Robot::load(&args.robot).with_context(|| format!("loading robot {}", args.robot))?;
    let lcm = args.bus.open().context("opening the bus")?;
    let shutdown = Shutdown::install().context("installing signal handlers")?;
    let clock = Arc::new(SystemClock);
    let stats = Arc::new(ServiceStats::default());
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // OK once `run` has subscribed to PLAN_REQUEST.
    stats.set_state(heartbeat_t::STATE_STARTING, "subscribing");
    let _hb = Heartbeat::start(lcm.clone(), SERVICE, stats.clone(), clock.clone());
    let service = Arc::new(
        PlannerService::new(Arc::new(robot), clock, args.max_budget_s)
            .with_queue_capacity(args.queue),
    );
    log::info!(
        "planner serving {} with {workers} workers",
        service.robot.name
    );
    run(&lcm, service, stats.clone(), &shutdown, workers).context("planner loop")?;
    stats.set_state(heartbeat_t::STATE_STOPPING, "shutting down");
    Ok(())
}
