//! `apprentice demo`: the C-LEARN experiments (Table I). Builds the KB from generated demos,
//! learns each task from one demo, and runs trials on randomised scenes with the sequencer, the
//! planner, the executor and the simulator in lock step in this process (the loop of
//! `apprentice_experiments::lockstep`: the same messages the services exchange, on the simulation
//! clock, as fast as the CPU allows), or with `--processes` on the real stack: every service its
//! own process on udpm in a private network namespace ([`bus`]). Success is the simulator's
//! physical checks.

use anyhow::{bail, Context};
use apprentice_contract::LearnConfig;
use apprentice_executor::{ExecConfig, Executor};
use apprentice_experiments::generator::PaperTask;
use apprentice_experiments::lockstep::{run_trial_perceived, PerceptionNoise};
use apprentice_experiments::paper::learn_paper_tasks;
use apprentice_robot::Robot;
use apprentice_sequencer::{kin, OperatorMode, Sequencer, SequencerConfig};
use apprentice_sim::{CalibrationModel, ContactConfig, Sim, SimConfig, TrackingModel};
use std::io::Write;
use std::path::PathBuf;

mod bus;
pub(crate) mod plot;

/// What one trial gave, however it ran.
pub(crate) struct Outcome {
    pub success: bool,
    /// Every step planned and the task finished.
    pub planned: bool,
    pub counts: apprentice_sequencer::Counts,
    pub checks: Vec<apprentice_lcmtypes::apprentice::sim_check_t>,
    pub sim_s: f64,
    pub detail: String,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "dual_arm")]
    robot: String,
    /// 1..4 (pick-drop, extract, door-button, tray) or all.
    #[arg(long, default_value = "all")]
    task: String,
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// The number of the first trial (1-based; trial N's scene, tracking field and planner
    /// seed are the same whatever ran before it): `--first-trial 5 --trials 1` is trial 5 alone.
    #[arg(long, default_value_t = 1)]
    first_trial: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// No operator: a missed keyframe is not corrected (default).
    #[arg(long, conflicts_with = "shared")]
    autonomous: bool,
    /// Scripted operator: approves every plan, nudges a missed keyframe, retries a failed plan.
    #[arg(long)]
    shared: bool,
    /// Simulator tracking error: none | field:RMS_M[:LENGTH_M] (e.g. field:0.02, the experiments' 2 cm RMS).
    #[arg(long, default_value = "none")]
    tracking_error: String,
    /// Simulator kinematic calibration error, unobservable in the joint state: none | MM:MRAD
    /// (every moving joint's origin off by MM mm and MRAD mrad, seeded; e.g. 5:5).
    #[arg(long, default_value = "none")]
    calibration_error: String,
    /// Lock step: perception error on the object poses the sequencer and the planner see (not
    /// on the simulator's truth): none | POS_M:ROT_RAD, per trial and object a constant error
    /// of POS_M metres in a random direction and ROT_RAD about a random axis, seeded by the
    /// trial (e.g. 0.005:0.02).
    #[arg(long, default_value = "none", conflicts_with = "processes")]
    perception_noise: String,
    /// Simulator contact and wrench model: none | on | PATH of a contact TOML file.
    #[arg(long, default_value = "none")]
    contact: String,
    /// Learning ablation: none | no-cad-posture | no-cad-trajectory | tsr-only.
    #[arg(long, default_value = "none")]
    ablation: String,
    /// Lock step: the simulator checks every link and held object against the scene and the
    /// robot itself along the executed motion; a collision fails the trial (`"failed":
    /// "collision: <link> / <object> (.. mm deep)"` in the JSON).
    #[arg(long, conflicts_with = "processes")]
    collision_check: bool,
    /// Plan with the collision term: the sequencer's requests avoid the scene's solids, with
    /// each step's allowed contacts. Off by default until Table I passes with it (README).
    #[arg(long, conflicts_with = "no_collision")]
    collision: bool,
    /// Plan without the collision term (the ablation; today's default).
    #[arg(long)]
    no_collision: bool,
    /// The clearance the collision term keeps (m).
    #[arg(long, default_value_t = apprentice_sequencer::collision::DEFAULT_MARGIN_M)]
    collision_margin: f64,
    /// Planner cost: `attract` (eq. 1 plus the goal attraction, the product's default) or `eq1`
    /// (the paper's eq. 1 alone: the goal weights 0), e.g. to measure ablations as the paper did.
    #[arg(long, default_value = "attract")]
    planner: String,
    /// Shared mode: the scripted operator pauses and corrects a move-in-line once the hand is
    /// this fraction of the line's lateral tolerance off it (0 = it does not watch lines);
    /// default 1 with `--executor reactive` (the controller's hard tube holds the line: the
    /// operator corrects a hand that left it), 0.5 with `stream` (open loop: before it leaves).
    #[arg(long)]
    line_watch: Option<f64>,
    /// The planner keeps every knot this far inside the joint limits (rad; dropped for a
    /// request that does not solve with it): default 0.1 with `--executor reactive` (room to
    /// command past the plan where the arm tracks short of it), 0 with `stream`.
    #[arg(long)]
    joint_limit_margin: Option<f64>,
    /// Scene directory suffix per robot (scenes are services/sim/scenes/<task>.toml).
    #[arg(long)]
    scene_dir: Option<PathBuf>,
    /// Run each trial in its task's obstacle scene, `<scene>_obstacle.toml` (the task's scene
    /// plus a wall in the reach or carry path, services/sim/scenes): with the collision term
    /// the plans must go around it; with `--collision-check` a plan through it fails the trial.
    /// The task is still learned from its demo in the plain scene.
    #[arg(long)]
    obstacles: bool,
    /// Run on the real stack: simulator, perception, planner, executor, logger and one sequencer
    /// per trial as separate processes on udpm, in a private network namespace (object poses
    /// from perception, planner budgets in wall time: figures may differ slightly from the
    /// deterministic in-process default).
    #[arg(long)]
    processes: bool,
    /// With --processes: simulated seconds per wall second.
    #[arg(long, default_value_t = 5.0)]
    speed: f64,
    /// Executor mode: `stream` (the plan's knots streamed open loop, the default) or
    /// `reactive` (each plan run through apprentice-control at 200 Hz on the measured joints
    /// and wrench; in lock step the simulation then steps at 5 ms).
    #[arg(long, default_value = "stream")]
    executor: String,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Where to save the JSON result [logs/].
    #[arg(long, default_value = "logs")]
    out: PathBuf,
}

/// What failed a trial: `collision: <pair> (.. mm deep)` when the collision check failed, else
/// the first failed check's name; null when every check held.
fn failed_check(checks: &[apprentice_lcmtypes::apprentice::sim_check_t]) -> serde_json::Value {
    let collided = checks.iter().find(|c| !c.ok && c.name == "collision");
    match collided.or_else(|| checks.iter().find(|c| !c.ok)) {
        Some(c) if c.name == "collision" => format!("collision: {}", c.detail).into(),
        Some(c) => c.name.clone().into(),
        None => serde_json::Value::Null,
    }
}

fn scene_name(t: PaperTask) -> &'static str {
    match t {
        PaperTask::PickDrop => "pick_drop",
        PaperTask::Extract => "extract",
        PaperTask::DoorButton => "door_button",
        PaperTask::Tray => "tray",
    }
}

/// The scene file of `task`: `<scene_dir>/<scene>.toml`, or the shipped one; with
/// `--obstacles`, `<scene>_obstacle.toml` in the same place.
fn scene_file(args: &Args, task: PaperTask) -> anyhow::Result<PathBuf> {
    let name = match args.obstacles {
        true => format!("{}_obstacle", scene_name(task)),
        false => scene_name(task).to_string(),
    };
    Ok(match &args.scene_dir {
        Some(d) => d.join(format!("{name}.toml")),
        None => apprentice_sim::scene::resolve_scene(&name)?,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.processes {
        // Before anything else: this re-executes the command inside the namespace.
        crate::up::ensure_private_namespace()?;
        if !(args.speed.is_finite() && args.speed > 0.0) {
            bail!("--speed must be positive");
        }
    }
    // The simulator models' flags refused before anything is learned or started.
    let calibration = CalibrationModel::parse(&args.calibration_error)?;
    let reactive = match args.executor.as_str() {
        "stream" => None,
        "reactive" => Some(apprentice_executor::reactive::ReactiveConfig::default()),
        other => bail!("--executor {other}: stream | reactive"),
    };
    let line_watch_fraction = args
        .line_watch
        .unwrap_or(if reactive.is_some() { 1.0 } else { 0.5 });
    let joint_limit_margin =
        args.joint_limit_margin
            .unwrap_or(if reactive.is_some() { 0.1 } else { 0.0 });
    if !(joint_limit_margin.is_finite() && (0.0..=0.5).contains(&joint_limit_margin)) {
        bail!("--joint-limit-margin: 0 to 0.5 rad");
    }
    let contact = ContactConfig::parse_spec(&args.contact)?;
    // (checked before anything is learned; each trial draws its own error below)
    PerceptionNoise::parse(&args.perception_noise, 0).map_err(anyhow::Error::msg)?;
    let tasks: Vec<(usize, PaperTask)> = match args.task.as_str() {
        "all" => PaperTask::ALL
            .iter()
            .copied()
            .enumerate()
            .map(|(i, t)| (i + 1, t))
            .collect(),
        s => {
            let i: usize = s.parse().context("--task: 1..4 or all")?;
            if !(1..=4).contains(&i) {
                bail!("--task: 1..4 or all");
            }
            vec![(i, PaperTask::ALL[i - 1])]
        }
    };
    // With --obstacles, `all` is every task that has an obstacle scene (said on stderr); a
    // task asked for by number without one is refused by name, before anything is learned.
    let tasks: Vec<(usize, PaperTask)> = if args.obstacles {
        let mut kept = Vec::new();
        for (i, t) in tasks {
            let found = scene_file(&args, t)
                .map_err(|e| e.to_string())
                .and_then(|p| {
                    p.exists()
                        .then_some(())
                        .ok_or_else(|| format!("{} does not exist", p.display()))
                });
            match found {
                Ok(()) => kept.push((i, t)),
                Err(_) if args.task == "all" => {
                    eprintln!(
                        "--obstacles: task {i} {} has no obstacle scene, not run",
                        t.name()
                    )
                }
                Err(e) => bail!(
                    "--obstacles: task {i} {} has no obstacle scene: {e}",
                    t.name()
                ),
            }
        }
        kept
    } else {
        tasks
    };
    if args.first_trial == 0 {
        bail!("--first-trial: trials are numbered from 1");
    }
    let first0 = args.first_trial - 1;
    let mode = if args.shared { "shared" } else { "autonomous" };
    let robot = Robot::load(&args.robot).with_context(|| format!("robot {}", args.robot))?;
    let mut cfg = LearnConfig::default();
    match args.ablation.as_str() {
        "none" => {}
        "no-cad-posture" => cfg.ablation.drop_cad_posture = true,
        "no-cad-trajectory" => cfg.ablation.drop_cad_trajectory = true,
        "tsr-only" => cfg.ablation.tsr_only = true,
        other => bail!("--ablation {other}: none | no-cad-posture | no-cad-trajectory | tsr-only"),
    }
    let t_learn = std::time::Instant::now();
    let models = learn_paper_tasks(
        &tasks.iter().map(|t| t.1).collect::<Vec<_>>(),
        args.seed,
        &cfg,
    )?;
    if !args.json {
        eprintln!(
            "learned the KB (6 entries x 7 demos) and {} task model(s) in {:.2} s",
            models.len(),
            t_learn.elapsed().as_secs_f64()
        );
    }
    let tracking = TrackingModel::parse(&args.tracking_error)?;
    let weights = match args.planner.as_str() {
        "attract" => apprentice_contract::Weights::default(),
        "eq1" => apprentice_contract::Weights {
            goal_position: 0.0,
            goal_axis: 0.0,
            goal_orientation: 0.0,
            ..Default::default()
        },
        other => bail!("--planner {other}: attract | eq1"),
    };
    // The lock-step simulation steps at the executor's command rate.
    let dt_us = reactive
        .as_ref()
        .map_or(10_000, |r| (1e6 / r.rate_hz).round() as i64);
    // Every trial's messages go to one MCAP beside the JSON result (robot attached, so that
    // `apprentice replay replan` can re-solve the logged plan requests).
    std::fs::create_dir_all(&args.out).ok();
    // demo-ROBOT-MODE-ABLATION[-TRACKING][-eq1]-seedS (perfect tracking and the default
    // planner leave their parts out)
    let mut stem = format!("demo-{}-{}-{}", args.robot, mode, args.ablation);
    if tracking != TrackingModel::None {
        stem.push('-');
        stem.push_str(&args.tracking_error.replace(':', ""));
    }
    if !calibration.is_none() {
        stem.push_str("-cal");
        stem.push_str(&args.calibration_error.replace(':', "x"));
    }
    if contact.is_some() {
        stem.push_str("-contact");
    }
    if args.perception_noise != "none" {
        stem.push_str("-perc");
        stem.push_str(&args.perception_noise.replace(':', "x"));
    }
    if args.collision_check {
        stem.push_str("-collide");
    }
    if args.obstacles {
        stem.push_str("-obstacles");
    }
    let term = args.collision && !args.no_collision;
    if term {
        stem.push_str("-term");
    }
    if args.planner != "attract" {
        stem.push('-');
        stem.push_str(&args.planner);
    }
    if reactive.is_some() {
        stem.push_str("-reactive");
    }
    if args.processes {
        stem.push_str("-processes");
    }
    let stem = format!("{stem}-seed{}", args.seed);
    let bus_dir = args.out.join(&stem);
    let bin = crate::up::bin_dir()?;
    let mcap_path = args.out.join(format!("{stem}.mcap"));
    let mut session = apprentice_logger::session::Session::new(0, "apprentice demo (lockstep)")
        .with_robot(&args.robot)?;
    session.seed = Some(args.seed);
    for (_, task) in &tasks {
        session = session.with_scene(&scene_file(&args, *task)?.display().to_string())?;
    }
    let catalog = std::sync::Arc::new(apprentice_logger::schema::Catalog::new(
        apprentice_lcmtypes::TYPES,
    )?);
    let (mut log, _) = apprentice_logger::writer::FileWriter::create(
        &mcap_path,
        catalog,
        &session,
        &apprentice_logger::writer::WriterOptions::default(),
    )?;
    let mut log_error: Option<String> = None;
    let mut offset_us: i64 = 0;
    let map = kin::effector_map(&robot);
    let mut rows = Vec::new();
    let wall = std::time::Instant::now();
    // Progress: trials done of all, wall time so far and the estimate of what is left.
    let total_trials = tasks.len() * args.trials;
    let mut done_trials = 0usize;
    for ((num, task), model) in tasks.iter().zip(models) {
        let scene_path = scene_file(&args, *task)?;
        let scene_spec = scene_path.display().to_string();
        let scene = apprentice_sim::scene::load(&scene_spec)
            .with_context(|| format!("scene {scene_spec}"))?;
        let (mut planned, mut successes, mut interventions, mut sim_s) = (0, 0, 0, 0.0);
        let mut trials = Vec::new();
        let sim_seed = args.seed * 7919 + *num as u64;
        let line_watch = line_watch_fraction.to_string();
        let margin = joint_limit_margin.to_string();
        let task_dir = bus_dir.join(format!("task{num}"));
        let model_path = task_dir.join("model.json");
        let mut stack = if args.processes {
            std::fs::create_dir_all(&task_dir)?;
            std::fs::write(&model_path, serde_json::to_string_pretty(&model)?)?;
            Some(bus::Stack::start(
                &bin,
                &bus::StackConfig {
                    robot: &args.robot,
                    scene: &scene_path,
                    tracking_error: &args.tracking_error,
                    calibration_error: &args.calibration_error,
                    contact: &args.contact,
                    sim_seed,
                    speed: args.speed,
                    logs: &task_dir,
                    log_prefix: "demo",
                    executor_mode: &args.executor,
                },
            )?)
        } else {
            None
        };
        for trial in first0..first0 + args.trials {
            let reset_seed = args.seed * 100_000 + (*num as u64) * 1000 + trial as u64;
            let r = if let Some(stack) = stack.as_mut() {
                let mut seq_args: Vec<String> = [
                    "--operator",
                    if args.shared { "shared" } else { "autonomous" },
                    "--plan-seed",
                    &trial.to_string(),
                    "--line-watch",
                    &line_watch,
                    "--joint-limit-margin",
                    &margin,
                    "--sender",
                    &format!("demo-trial{}", trial + 1),
                ]
                .iter()
                .map(|s| s.to_string())
                .collect();
                // The scene always (a held door's hand keeps to its hinge circle), its
                // collision term only with --collision.
                seq_args.extend(["--scene".to_string(), scene_spec.clone()]);
                if !term {
                    seq_args.push("--no-collision".to_string());
                }
                stack.trial(
                    &model_path,
                    task.name(),
                    reset_seed,
                    &seq_args,
                    std::time::Duration::from_secs(600),
                )?
            } else {
                let mut sim = Sim::new(
                    robot.clone(),
                    scene.clone(),
                    SimConfig {
                        tracking,
                        seed: sim_seed,
                        start_utime: 0,
                    },
                )?;
                sim.set_calibration(calibration)?;
                if let Some(c) = contact {
                    sim.set_contact(c)?;
                }
                sim.set_collision_check(args.collision_check);
                sim.reset(Some(reset_seed), true, "demo")?;
                let mut ex = Executor::new(
                    robot.clone(),
                    ExecConfig {
                        reactive: reactive.clone(),
                        ..ExecConfig::default()
                    },
                );
                let scfg = SequencerConfig {
                    auto_approve: true,
                    operator: if args.shared {
                        OperatorMode::Scripted
                    } else {
                        OperatorMode::Autonomous
                    },
                    plan_seed: trial as u64,
                    weights: weights.clone(),
                    scene: Some(scene.clone()),
                    collision: term.then(|| apprentice_sequencer::CollisionConfig {
                        margin_m: args.collision_margin,
                        ..apprentice_sequencer::CollisionConfig::new(scene.clone())
                    }),
                    line_watch_fraction,
                    joint_limit_margin_rad: joint_limit_margin,
                    // Unique request ids across trials: the log pairs requests and plans by id.
                    sender: format!("demo-trial{}", trial + 1),
                    ..Default::default()
                };
                let mut seq = Sequencer::new(robot.clone(), model.clone(), map.clone(), scfg)?;
                let mut tap = |channel: &str, payload: &[u8], utime: i64| {
                    if log_error.is_none() {
                        let t = u64::try_from(offset_us + utime)
                            .unwrap_or(0)
                            .saturating_mul(1000);
                        if let Err(e) = log.write(channel, payload, t, None) {
                            log_error = Some(e.to_string());
                        }
                    }
                };
                let noise = PerceptionNoise::parse(&args.perception_noise, reset_seed)
                    .map_err(anyhow::Error::msg)?;
                let r = run_trial_perceived(
                    &mut sim,
                    &mut ex,
                    &mut seq,
                    dt_us,
                    600.0,
                    noise.as_ref(),
                    &mut tap,
                );
                offset_us += (r.sim_s * 1e6) as i64 + 1_000_000;
                Outcome {
                    success: r.success,
                    planned: r.counts.unplanned_steps == 0 && r.finished,
                    counts: r.counts,
                    checks: r.checks,
                    sim_s: r.sim_s,
                    detail: r.detail,
                }
            };
            let ok_plan = r.planned;
            planned += usize::from(ok_plan);
            successes += usize::from(r.success);
            let iv = r.counts.interventions();
            interventions += iv as usize;
            sim_s += r.sim_s;
            if !args.json {
                let failed: Vec<String> = r
                    .checks
                    .iter()
                    .filter(|c| !c.ok)
                    .map(|c| {
                        format!(
                            "{} = {:.3} (needs {} {:.3})",
                            c.name, c.value, c.relation, c.threshold
                        )
                    })
                    .collect();
                done_trials += 1;
                let elapsed = wall.elapsed().as_secs_f64();
                let left = elapsed / done_trials as f64 * (total_trials - done_trials) as f64;
                eprintln!(
                    "[{done_trials:>3}/{total_trials} {elapsed:>5.0} s, ~{left:.0} s left] task {num} {:<12} trial {:>2}: {} planned {} interventions {iv} (missed keyframes {}) {:.0} s sim {}",
                    task.name(),
                    trial + 1,
                    if r.success { "SUCCESS" } else { "failure" },
                    if ok_plan { "yes" } else { "no " },
                    r.counts.missed_keyframes,
                    r.sim_s,
                    if failed.is_empty() { r.detail.clone() } else { failed.join(", ") }
                );
            }
            trials.push(serde_json::json!({
                "trial": trial + 1, "success": r.success, "planned": ok_plan,
                "interventions": iv, "nudges": r.counts.nudges, "corrections": r.counts.corrections,
                "retries": r.counts.retries,
                "missed_keyframes": r.counts.missed_keyframes, "sim_s": r.sim_s,
                "failed": failed_check(&r.checks),
                "checks": r.checks.iter().map(|c| serde_json::json!({"name": c.name, "ok": c.ok, "value": c.value})).collect::<Vec<_>>(),
            }));
        }
        if let Some(s) = stack.take() {
            s.stop();
        }
        rows.push(serde_json::json!({
            "task": num, "name": task.name(), "trials": args.trials, "planned": planned,
            "successes": successes, "interventions": interventions, "sim_s": sim_s,
            "trial_results": trials,
        }));
    }
    let result = serde_json::json!({
        "robot": args.robot, "mode": mode, "executor": args.executor, "seed": args.seed, "tracking_error": args.tracking_error,
        "calibration_error": args.calibration_error, "contact": args.contact,
        "perception_noise": args.perception_noise,
        "line_watch": line_watch_fraction, "joint_limit_margin": joint_limit_margin,
        "collision_check": args.collision_check, "obstacles": args.obstacles,
        "collision_term": term,
        "collision_margin_m": term.then_some(args.collision_margin),
        "ablation": args.ablation, "planner": args.planner, "wall_s": wall.elapsed().as_secs_f64(),
        "stack": if args.processes { "processes" } else { "lockstep" },
        "speed": if args.processes { Some(args.speed) } else { None },
        "tasks": rows,
    });
    match (log.finish(), log_error) {
        // On the real stack apprentice-logger wrote the log (one MCAP per task).
        _ if args.processes => {
            let _ = std::fs::remove_file(&mcap_path);
            if !args.json {
                eprintln!(
                    "logs: {}/task*/ (MCAP by apprentice-logger, one log file per service)",
                    bus_dir.display()
                );
            }
        }
        (Ok(st), None) if !args.json => {
            eprintln!("log: {} ({} messages)", mcap_path.display(), st.messages)
        }
        (Ok(_), None) => {}
        (Ok(_), Some(e)) | (Err(_), Some(e)) => {
            eprintln!("log {} incomplete: {e}", mcap_path.display())
        }
        (Err(e), None) => eprintln!("log {} incomplete: {e}", mcap_path.display()),
    }
    let path = args.out.join(format!("{stem}.json"));
    if let Err(e) = std::fs::write(&path, serde_json::to_string_pretty(&result)?) {
        eprintln!("could not save {}: {e}", path.display());
    }
    let png_path = args.out.join(format!("{stem}.png"));
    if let Err(e) = plot::save(&result, &png_path) {
        eprintln!("could not save {}: {e}", png_path.display());
    }
    let mut stdout = std::io::stdout().lock();
    if args.json {
        writeln!(stdout, "{result}")?;
        return Ok(());
    }
    writeln!(
        stdout,
        "\n{} ({mode}, tracking error {}, ablation {}, seed {}): {:.1} s wall",
        args.robot,
        args.tracking_error,
        args.ablation,
        args.seed,
        wall.elapsed().as_secs_f64()
    )?;
    writeln!(
        stdout,
        "task                 trials  planned  successes  interventions"
    )?;
    for r in result["tasks"].as_array().into_iter().flatten() {
        writeln!(
            stdout,
            "{} {:<16} {:>6} {:>8} {:>10} {:>14}",
            // (serde_json values ignore width: take the numbers out)
            r["task"].as_i64().unwrap_or(0),
            r["name"].as_str().unwrap_or(""),
            r["trials"].as_i64().unwrap_or(0),
            r["planned"].as_i64().unwrap_or(0),
            r["successes"].as_i64().unwrap_or(0),
            r["interventions"].as_i64().unwrap_or(0)
        )?;
    }
    writeln!(
        stdout,
        "saved {} and {}",
        path.display(),
        png_path.display()
    )?;
    Ok(())
}

#[cfg(test)]
mod failed_tests {
    use super::failed_check;
    use apprentice_lcmtypes::apprentice::sim_check_t;

    fn check(name: &str, ok: bool, detail: &str) -> sim_check_t {
        sim_check_t {
            name: name.into(),
            ok,
            value: 0.0,
            threshold: 0.0,
            relation: "<=".into(),
            detail: detail.into(),
        }
    }

    #[test]
    fn a_collision_names_the_pair_before_other_failures() {
        let pair = "left_gripper_palm / container/wall+x (4.0 mm deep)";
        let checks = [
            check("cylinder_in_container", false, ""),
            check("collision", false, pair),
        ];
        assert_eq!(
            failed_check(&checks),
            serde_json::json!(format!("collision: {pair}"))
        );
        assert_eq!(
            failed_check(&checks[..1]),
            serde_json::json!("cylinder_in_container")
        );
        assert_eq!(
            failed_check(&[check("collision", true, "")]),
            serde_json::Value::Null
        );
    }
}
