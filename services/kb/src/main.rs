//! `apprentice-kb --store DIR [--robot R]`: the C-LEARN knowledge base service on the bus.
use anyhow::Context;
use apprentice_contract::LearnConfig;
use apprentice_kb::bus::{run, KbBus};
use apprentice_kb::service::KbService;
use apprentice_kb::store::Store;
use apprentice_kb::TaskConfig;
use apprentice_service::{BusArgs, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-kb",
    version,
    about = "C-LEARN knowledge base service"
)]
struct Args {
    /// Store directory (created if missing; survives crashes at any instant).
    #[arg(long)]
    store: std::path::PathBuf,
    /// The robot the KB's task models are for (name or TOML path, as for every service): a task
    /// whose roles it cannot realise is refused when it is learned, not when it is run.
    #[arg(long)]
    robot: Option<String>,
    /// The longest one learn (KB_LEARN_ENTRY) may run, in seconds, before it stops with a
    /// TIMEOUT error and stores nothing; 0: no limit.
    #[arg(long, default_value_t = apprentice_kb::service::DEFAULT_LEARN_BUDGET.as_secs_f64())]
    learn_budget_s: f64,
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
    anyhow::ensure!(
        args.learn_budget_s.is_finite() && args.learn_budget_s >= 0.0,
        "--learn-budget-s must be a finite number of seconds, 0 or more (got {})",
        args.learn_budget_s
    );
    let budget = (args.learn_budget_s > 0.0)
        .then(|| std::time::Duration::from_secs_f64(args.learn_budget_s));
    let store =
        Store::open(&args.store).with_context(|| format!("store {}", args.store.display()))?;
    let lcm = args.bus.open()?;
    let clock = Arc::new(SystemClock);
    let mut svc = KbService::new(store, LearnConfig::default(), TaskConfig::default())
        .with_learn_budget(budget);
    if let Some(r) = &args.robot {
        let robot = apprentice_robot::Robot::load(r)?;
        svc = svc.for_robot(apprentice_robot::effector_map(&robot));
    }
    let mut kb = KbBus::new(svc, clock.clone());
    let stats = Arc::new(ServiceStats::default());
    let _heartbeat = Heartbeat::start(lcm.clone(), "kb", stats.clone(), clock);
    let shutdown = Shutdown::install()?;
    log::info!("kb: serving {:?} from {}", lcm.url(), args.store.display());
    run(&lcm, &mut kb, &stats, &shutdown)?;
    log::info!("kb: stopped");
    Ok(())
}
