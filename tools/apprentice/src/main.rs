//! `apprentice`: the one user-facing command-line tool.
//!
//! Each subcommand family lives in its own module (`lcm.rs`, `robot.rs`, ...) that exposes a clap
//! `Args` type and a `run(args) -> anyhow::Result<()>` function; this file only dispatches.

use clap::{Parser, Subcommand};

mod bench;
mod cclfd;
mod cclfd_run;
mod demo;
mod demos;
mod experiment;
mod kb;
mod kb_remote;
mod lcm;
mod log;
mod log2mcap;
mod operator;
mod perceive;
mod plan;
mod ppca;
mod ppca_experiment;
mod ppca_plan;
mod ppca_plot;
mod ppca_teach;
mod replay;
mod robot;
mod robot_collision;
mod soak;
mod up;

#[derive(Parser)]
#[command(name = "apprentice", version, about = "Shared-autonomy LfD on LCM", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    robots: apprentice_robot::RobotsDirArgs,
}

#[derive(Subcommand)]
enum Command {
    /// AprilTag detection and tag poses for one image file (PGM/PNG/JPEG).
    Perceive(perceive::Args),
    /// Approve a previewed plan for execution: `approve PLAN_ID --digest HEX` (the executor runs
    /// nothing else, and only the plan content with that digest).
    Approve(operator::ApproveArgs),
    /// Preview plans as they are published on PLAN: id, robot, status, joints, knots, duration,
    /// residuals and the content digest an approval must name.
    Plans(operator::PlansArgs),
    /// Reject a previewed plan.
    Reject(operator::ApproveArgs),
    /// Stop the robot now; everything is refused until `clear-stop`.
    Stop(operator::ControlArgs),
    /// Pause the executing plan (hold position).
    Pause(operator::ControlArgs),
    /// Resume the paused plan.
    Resume(operator::ControlArgs),
    /// Clear a stop.
    ClearStop(operator::ControlArgs),
    /// LCM tools: code generation, fingerprints, spy, publish.
    Lcm(lcm::Args),
    /// LCM event log (lcm-logger) to MCAP in the logger's layout.
    Log2mcap(log2mcap::Args),
    /// MCAP logs: info, play (republish on LCM with the original timing).
    Replay(replay::Args),
    /// MCAP logs: add Foxglove channels (`log foxglove IN.mcap OUT.mcap`).
    Log(log::Args),
    /// Robot models: list, show, forward kinematics.
    Robot(robot::Args),
    /// Solve one planner request: `plan --robot R --request FILE.json`.
    Plan(plan::Args),
    /// Benchmarks: `bench lcm` (Rust LCM against C liblcm), more targets later.
    Bench(bench::Args),
    /// C-LEARN knowledge base: learn entries and task models, score, planner requests, store.
    Kb(kb::Args),
    /// CC-LfD skills from recorded demonstrations: learn, sample.
    Cclfd(cclfd::Args),
    /// PPCA path models: learn from demonstrations, show (summary and PNG plot).
    Ppca(ppca::Args),
    /// Synthetic keyframe demonstrations of the four C-LEARN tasks, with ground truth.
    Demos(demos::Args),
    /// The C-LEARN experiments (Table I): learn, then run trials of each task in the simulator.
    Demo(demo::Args),
    /// Start the stack (simulator in a private network namespace, or --bus for a real robot).
    Up(up::Args),
    /// Services whose heartbeats are on the bus.
    Status(up::StatusArgs),
    /// Experiments outside the demo: `experiment push` (the reactive executor under a push).
    Experiment(experiment::Args),
    /// The stack under load and faults for a while (private namespace): 1 kHz robot states,
    /// 30 Hz 1280x720 images, plan requests with deadlines, KB writes read back, kill -9 of a
    /// random service; prints drops, late plans, memory, restarts, missing writes.
    Soak(soak::Args),
}

/// Exit status of a command that ran but whose answer is "no" (`apprentice plan`: the plan is not
/// solved). Errors exit 1 ([`apprentice_service::exit_with`]), usage errors 2 (clap).
#[derive(Debug)]
pub struct Unsuccessful {
    pub code: u8,
}

fn main() -> std::process::ExitCode {
    restore_sigpipe();
    env_logger_init();
    let cli = Cli::parse();
    cli.robots.apply();
    match dispatch(cli) {
        Ok(None) => std::process::ExitCode::SUCCESS,
        Ok(Some(Unsuccessful { code })) => std::process::ExitCode::from(code),
        // One line, each cause once, no backtrace: this is a user-facing tool.
        Err(e) => apprentice_service::exit_with(Err(e)),
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<Option<Unsuccessful>> {
    let done = match cli.command {
        Command::Plan(args) => return plan::run(args),
        Command::Cclfd(args) => return cclfd::run(args),
        Command::Ppca(args) => ppca::run(args),
        Command::Perceive(args) => perceive::run(args),
        Command::Lcm(args) => lcm::run(args),
        Command::Log2mcap(args) => log2mcap::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Experiment(args) => experiment::run(args),
        Command::Log(args) => log::run(args),
        Command::Approve(a) => operator::approve(a, true),
        Command::Reject(a) => operator::approve(a, false),
        Command::Plans(a) => operator::plans(a),
        Command::Stop(a) => {
            operator::control(a, apprentice_lcmtypes::apprentice::exec_control_t::STOP)
        }
        Command::Pause(a) => {
            operator::control(a, apprentice_lcmtypes::apprentice::exec_control_t::PAUSE)
        }
        Command::Resume(a) => {
            operator::control(a, apprentice_lcmtypes::apprentice::exec_control_t::RESUME)
        }
        Command::ClearStop(a) => operator::control(
            a,
            apprentice_lcmtypes::apprentice::exec_control_t::CLEAR_STOP,
        ),
        Command::Robot(args) => robot::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Kb(args) => kb::run(args),
        Command::Demos(args) => demos::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Up(args) => up::run(args),
        Command::Status(args) => up::status(args),
        Command::Soak(args) => soak::run(args),
    };
    done.map(|()| None)
}

/// Die quietly on a closed pipe (`apprentice robot show atlas | head`), as command-line tools
/// do, instead of panicking in `println!`.
fn restore_sigpipe() {
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a valid handler.
    #[allow(unsafe_code)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn env_logger_init() {
    // Logging goes to stderr; RUST_LOG selects the level (default: warnings).
    let _ = env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .try_init();
}
