//! `apprentice-sequencer --robot R --task T (--model FILE.json | --kb)`: steps a learned task
//! (from a file, or fetched by name from the running apprentice-kb).
use anyhow::{bail, Context};
use apprentice_contract::{SkillModel, TaskModel};
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_robot::Robot;
use apprentice_sequencer::kb_fetch::fetch_task_model;
use apprentice_sequencer::service::{run, PoseSource};
use apprentice_sequencer::{kin, OperatorMode, Phase, Sequencer, SequencerConfig, SERVICE};
use apprentice_service::sim_clock::SimClockFollower;
use apprentice_service::{BusArgs, Clock, Heartbeat, ServiceStats, Shutdown, SystemClock};
use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "apprentice-sequencer",
    version,
    about = "Steps a learned C-LEARN task model"
)]
struct Args {
    /// Robot (name under robots/ or a path to its TOML).
    #[arg(long)]
    robot: String,
    /// Task name (pick-drop, extract, door-button, tray, or the model's name).
    #[arg(long)]
    task: String,
    /// The learned task model (JSON, as `apprentice kb learn-task` writes it).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Fetch the model named --task from the KB service over the bus (KB_TASK_FETCH).
    #[arg(long)]
    kb: bool,
    /// --kb: seconds to wait for the KB's answer (the fetch is sent again every 2 s).
    #[arg(long, default_value_t = 30.0)]
    kb_timeout: f64,
    /// Approve every plan (scripted operator) instead of waiting for an operator's PLAN_APPROVAL.
    #[arg(long)]
    auto_approve: bool,
    /// On a failed step: wait for SEQUENCER_COMMAND (manual), nudge/retry by script (shared), or
    /// carry on (autonomous).
    #[arg(long, default_value = "manual", value_parser = ["manual", "shared", "autonomous"])]
    operator: String,
    /// Object poses from the simulator's SIM_SCENE_STATE instead of OBJECT_POSES.
    #[arg(long)]
    sim_ground_truth: bool,
    /// Wait for a START command instead of starting at once.
    #[arg(long)]
    wait_start: bool,
    /// Seed of the planner's multi-start in this sequencer's requests.
    #[arg(long, default_value_t = 0)]
    plan_seed: u64,
    /// Shared operator: correct a move-in-line at this fraction of its lateral tolerance (0: off).
    #[arg(long, default_value_t = SequencerConfig::default().line_watch_fraction)]
    line_watch: f64,
    /// Ask the planner to keep the knots this far inside the joint limits, rad (room for the
    /// reactive executor to compensate a tracking error; 0.1 with it; dropped for a request
    /// that does not solve with it).
    #[arg(long, default_value_t = SequencerConfig::default().joint_limit_margin_rad)]
    joint_limit_margin: f64,
    /// Sender name in request headers (request ids are SENDER-TASK-N).
    #[arg(long, default_value = SERVICE)]
    sender: String,
    /// The scene (TOML): step requests then avoid its solids at the perceived poses, with the
    /// held objects and each step's allowed contacts (`PlanRequest.collision`), and a hand
    /// holding a hinged object keeps to its circle about the hinge (`PlanRequest.circles`).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Plan without the collision term even with --scene (the ablation; the hinge circles stay).
    #[arg(long)]
    no_collision: bool,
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
    let robot = Robot::load(&args.robot).with_context(|| format!("robot {}", args.robot))?;
    let lcm = args.bus.open()?;
    let clock: Arc<dyn Clock> = Arc::new(SimClockFollower::new(&lcm, Arc::new(SystemClock))?);
    // (heartbeat from the start: fetching the model from the KB may take a while)
    let stats = Arc::new(ServiceStats::default());
    // named as `apprentice up` names it (its heartbeat watch)
    // STARTING until its loop has subscribed (`service::run`): a peer that waits for OK knows
    // its messages are heard.
    stats.set_state(heartbeat_t::STATE_STARTING, "loading the task model");
    let _hb = Heartbeat::start(lcm.clone(), "sequencer", stats.clone(), clock.clone());
    let model: TaskModel = match (&args.model, args.kb) {
        (Some(_), true) => bail!("--model and --kb: give one"),
        (Some(p), false) => SkillModel::from_json(
            &std::fs::read_to_string(p).with_context(|| format!("read {}", p.display()))?,
        )
        .and_then(SkillModel::into_clearn)
        .with_context(|| format!("parse {}", p.display()))?,
        (None, true) => {
            if !(args.kb_timeout.is_finite() && args.kb_timeout > 0.0) {
                bail!("--kb-timeout {}: seconds, more than 0", args.kb_timeout);
            }
            let m = fetch_task_model(
                &lcm,
                &args.task,
                &args.sender,
                &*clock,
                std::time::Duration::from_secs_f64(args.kb_timeout),
                std::time::Duration::from_secs(2),
            )?;
            log::info!(
                "task model {} fetched from the KB ({} steps)",
                m.name,
                m.steps.len()
            );
            m
        }
        (None, false) => bail!("one of --model FILE or --kb is required"),
    };
    if model.name != args.task {
        log::warn!(
            "task model is named {:?}, --task {:?}",
            model.name,
            args.task
        );
    }
    let scene = match &args.scene {
        Some(p) => Some(
            apprentice_scene::Scene::load(p).with_context(|| format!("scene {}", p.display()))?,
        ),
        None => None,
    };
    let collision = match (&scene, args.no_collision) {
        (Some(s), false) => Some(apprentice_sequencer::CollisionConfig::new(s.clone())),
        _ => None,
    };
    let cfg = SequencerConfig {
        scene,
        collision,
        auto_approve: args.auto_approve,
        operator: match args.operator.as_str() {
            "shared" => OperatorMode::Scripted,
            "autonomous" => OperatorMode::Autonomous,
            _ => OperatorMode::Manual,
        },
        autostart: !args.wait_start,
        plan_seed: args.plan_seed,
        line_watch_fraction: args.line_watch,
        joint_limit_margin_rad: args.joint_limit_margin,
        sender: args.sender.clone(),
        ..Default::default()
    };
    let map = kin::effector_map(&robot);
    let mut seq = Sequencer::new(robot, model, map, cfg)?;
    let shutdown = Shutdown::install()?;
    let source = if args.sim_ground_truth {
        PoseSource::SimGroundTruth
    } else {
        PoseSource::Perception
    };
    run(&lcm, &mut seq, source, clock.clone(), stats, &shutdown)?;
    let st = seq.final_status(clock.now_utime());
    // One line: the final task_status_t, plus the run's counters and whether every step planned.
    let mut out = serde_json::to_value(&st)?;
    out["counts"] = serde_json::to_value(seq.counts())?;
    out["finished"] = seq.finished().into();
    println!("{out}");
    if seq.finished() {
        Ok(())
    } else if shutdown.requested() && matches!(seq.phase(), Phase::WaitStart) {
        // stopped (SIGTERM / Ctrl-C) while waiting for START: nothing was run, nothing failed
        log::info!("stopped before the task was started");
        Ok(())
    } else {
        bail!("task {}: {}", st.task, st.detail)
    }
}
