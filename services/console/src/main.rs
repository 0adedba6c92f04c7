//! `apprentice-console --robot R [--console-addr 127.0.0.1:8642] [--allow-remote]`: the operator
//! console, a local web page bridged to the bus.
use anyhow::Context;
use apprentice_console::access::Access;
use apprentice_console::bridge::Bridge;
use apprentice_console::{server, DEFAULT_ADDR, SERVICE};
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_robot::Robot;
use apprentice_service::sim_clock::SimClockFollower;
use apprentice_service::{BusArgs, Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use serde_json::json;
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "apprentice-console",
    version,
    about = "Operator console: watch, preview, approve, nudge and stop from a web page"
)]
struct Args {
    /// Robot (name under robots/ or a path to its TOML): the page draws it from its URDF.
    #[arg(long)]
    robot: String,
    /// Address to listen on. Loopback only unless --allow-remote.
    #[arg(long, default_value = DEFAULT_ADDR)]
    console_addr: String,
    /// Listen on a non-loopback address: a token is printed and every request must carry it.
    #[arg(long)]
    allow_remote: bool,
    /// Operator name recorded with approvals.
    #[arg(long, default_value = "console")]
    operator: String,
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    robots: apprentice_robot::RobotsDirArgs,
}

fn main() -> std::process::ExitCode {
    apprentice_service::exit_with(real_main())
}

fn robot_json(r: &Robot) -> serde_json::Value {
    let frame = |id| r.model.frame(id).map(|f| f.name.clone());
    let floating = r
        .model
        .floating_base()
        .map(|i| r.model.dofs()[i[0]].joint.clone());
    json!({
        "name": r.name,
        "urdf": r.urdf,
        "floating_joint": floating,
        "end_effectors": r.end_effectors.iter().map(|e| json!({
            "name": e.name, "frame": frame(e.frame),
        })).collect::<Vec<_>>(),
        "camera_mount": r.camera_mount.and_then(frame),
    })
}

fn real_main() -> anyhow::Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let args = Args::parse();
    args.robots.apply();
    let access = Access::new(&args.console_addr, args.allow_remote)?;
    let robot = Robot::load(&args.robot).with_context(|| format!("robot {}", args.robot))?;
    let lcm = args.bus.open()?;
    let clock: Arc<dyn Clock> = Arc::new(SimClockFollower::new(&lcm, Arc::new(SystemClock))?);
    let stats = Arc::new(ServiceStats::default());
    stats.set_state(heartbeat_t::STATE_STARTING, "binding");
    let _heartbeat = Heartbeat::start(lcm.clone(), SERVICE, stats.clone(), clock.clone());
    let shutdown = Shutdown::install()?;
    let bridge = Bridge::with_teacher(
        lcm,
        clock,
        stats.clone(),
        &args.operator,
        robot_json(&robot),
        Some(robot),
    );
    bridge.start(&shutdown)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("start the HTTP runtime")?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(access.addr)
            .await
            .with_context(|| format!("listen on {}", access.addr))?;
        let bound = listener.local_addr()?;
        let url = access.url(bound);
        // The URL (with the token when there is one) on stdout for the operator and `apprentice
        // up`; the heartbeat names it without the token, so `apprentice status` shows it.
        println!("console: {url}");
        stats.set_state(
            heartbeat_t::STATE_OK,
            Access {
                token: None,
                ..access.clone()
            }
            .url(bound),
        );
        let sd = shutdown.clone();
        let stop = async move {
            while !sd.requested() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        };
        server::serve(listener, bridge, access.token.clone(), stop)
            .await
            .context("serve")
    })?;
    log::info!("console: stopped");
    Ok(())
}
