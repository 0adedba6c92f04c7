//! `apprentice cclfd ...`: CC-LfD skills from recorded demonstrations (apprentice-cclfd).
//!
//! - `learn --demos DIR --config config.json --out MODEL.json`: every `*.json` file of DIR (the raw
//!   demonstrations as recorded, any names) -> a `SkillModel` of family `cclfd`;
//! - `sample MODEL --seed S [--json]`: one waypoint sequence;
//! - `run NAME --bus ...`: the model served by apprentice-kb, executed through the services
//!   (`cclfd_run`).
use std::path::PathBuf;

use anyhow::Context;
use apprentice_cclfd::model::{learn, sample, LearnParams, SampledSkill};
use apprentice_cclfd::{Demonstration, KeyframeType};
use apprentice_contract::SkillModel;
use apprentice_robot::Robot;
use clap::Subcommand;

use crate::Unsuccessful;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: CclfdCommand,
}

#[derive(Subcommand)]
enum CclfdCommand {
    /// Learn a keyframe model from a directory of demonstrations and the task's config.json.
    Learn {
        /// Directory of demonstration files (`*.json`, the 2018 CC-LfD format).
        #[arg(long)]
        demos: PathBuf,
        /// The task's config.json (constraints, items, robot).
        #[arg(long)]
        config: PathBuf,
        /// Where to write the model (SkillModel JSON, family `cclfd`).
        #[arg(long)]
        out: PathBuf,
        /// Model name [the demo directory's name; its parent's when it is called `raw`].
        #[arg(long)]
        name: Option<String>,
        /// Gaussian kernel bandwidth stored with the model (rad).
        #[arg(long, default_value_t = 0.008)]
        bandwidth: f64,
        /// Culling threshold on mean log-likelihood.
        #[arg(long, default_value_t = -1000.0, allow_hyphen_values = true)]
        threshold: f64,
        /// Valid samples per keyframe.
        #[arg(long, default_value_t = 50)]
        samples: usize,
        /// The robot frame the recordings' positions and orientations are of [right_hand; the
        /// lab's later recordings: right_gripper_tip].
        #[arg(long)]
        frame: Option<String>,
    },
    /// The skill-repair experiment in kinematic simulation: broken, constrained, hq7/14/21/28.
    Repair {
        /// pour (cup_pour_repair) or place (place_atop_repair).
        #[arg(long, value_parser = ["pour", "place"])]
        task: String,
        /// Executions per condition (seeds S..S+N-1).
        #[arg(long, default_value_t = 10)]
        trials: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The task's recordings: a directory with config.json and repairs/{broken,
        /// constraint_repaired,28_repairs}/raw [$APPRENTICE_CCLFD_DATA/<task folder>].
        #[arg(long)]
        data: Option<PathBuf>,
        /// Print `{"task", "conditions": [{"condition", "trials", "successes"}]}`.
        #[arg(long)]
        json: bool,
    },
    /// Run a model served by apprentice-kb on the bus: sample, plan each waypoint
    /// (apprentice-planner), approve solved plans, execute (apprentice-executor), and print a
    /// JSON summary with the simulator's verdict (exit 3 unless executed and successful).
    Run(crate::cclfd_run::RunArgs),
    /// Sample one waypoint sequence from a learned model (exit 3 when a constraint-transition
    /// keyframe has no valid sample).
    Sample {
        /// The model written by `cclfd learn`.
        model: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print `{"waypoints": [{"keyframe", "type", "q", "constraints", "log_likelihood"}],
        /// "skipped": [..], "culled": [..], "failed": null | "reason"}`.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: Args) -> anyhow::Result<Option<Unsuccessful>> {
    match args.command {
        CclfdCommand::Run(a) => crate::cclfd_run::run(a),
        CclfdCommand::Learn {
            demos,
            config,
            out,
            name,
            bandwidth,
            threshold,
            samples,
            frame,
        } => {
            let cfg = apprentice_cclfd::config::load(&config)?;
            let ds = Demonstration::load_dir(&demos)?;
            let name = name.unwrap_or_else(|| {
                let dir = demos.canonicalize().unwrap_or_else(|_| demos.clone());
                let named = if dir.file_name().is_some_and(|f| f == "raw") {
                    dir.parent().map(|p| p.to_path_buf()).unwrap_or(dir)
                } else {
                    dir
                };
                named
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "cclfd".into())
            });
            let mut params = LearnParams::default();
            params.sampling.bandwidth = bandwidth;
            params.sampling.log_likelihood_threshold = threshold;
            params.sampling.samples = samples;
            let mut model = learn(&name, &cfg, &ds, &params)?;
            if let Some(f) = frame {
                let robot = Robot::load(&model.robot)?;
                anyhow::ensure!(
                    robot.model.frame_id(&f).is_some(),
                    "robot {} has no frame {f}",
                    model.robot
                );
                model.frame = f;
            }
            let ct = model
                .keyframes
                .iter()
                .filter(|k| k.kind == KeyframeType::ConstraintTransition)
                .count();
            eprintln!(
                "{}: {} demonstrations, {} keyframes ({} constraint-transition)",
                model.name,
                ds.len(),
                model.keyframes.len(),
                ct
            );
            let mut text = serde_json::to_string(&SkillModel::Cclfd(model))?;
            text.push('\n');
            std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))?;
            Ok(None)
        }
        CclfdCommand::Repair {
            task,
            trials,
            seed,
            data,
            json,
        } => repair(&task, trials, seed, data, json).map(|()| None),
        CclfdCommand::Sample { model, seed, json } => {
            let text = std::fs::read_to_string(&model)
                .with_context(|| format!("reading {}", model.display()))?;
            let m = SkillModel::from_json(&text)
                .and_then(SkillModel::into_cclfd)
                .with_context(|| format!("{}", model.display()))?;
            let robot = Robot::load(&m.robot)?;
            let s = sample(&m, &robot, seed)?;
            if json {
                println!("{}", serde_json::to_string(&s)?);
            } else {
                print_table(&s);
            }
            Ok(s.failed.is_some().then_some(Unsuccessful { code: 3 }))
        }
    }
}

fn print_table(s: &SampledSkill) {
    println!(
        "{:>8}  {:<21}  {:>11}  {:<10}  q (rad)",
        "keyframe", "type", "log-lik", "constraints"
    );
    for w in &s.waypoints {
        let q: Vec<String> = w.q.iter().map(|x| format!("{x:+.3}")).collect();
        println!(
            "{:>8}  {:<21}  {:>11.2}  {:<11}  {}",
            w.keyframe,
            w.kind.as_str(),
            w.log_likelihood,
            format!("{:?}", w.constraints),
            q.join(" ")
        );
    }
    println!("skipped: {:?}", s.skipped);
    println!("culled: {:?}", s.culled);
    match &s.failed {
        Some(r) => println!("failed: {r}"),
        None => println!("failed: no"),
    }
}

/// `K` of `raw_demonstration<K>` / `repair_demonstration<K>.json.json`.
fn demo_number(name: &str) -> Option<u32> {
    let stem = name.split('.').next()?;
    let digits: String = stem
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.chars().rev().collect::<String>().parse().ok()
}

fn repair(
    task: &str,
    trials: usize,
    seed: u64,
    data: Option<PathBuf>,
    json: bool,
) -> anyhow::Result<()> {
    use apprentice_cclfd::repair::{run_trials, Scene, Task};
    let (t, folder) = match task {
        "pour" => (Task::Pour, "cup_pour_repair"),
        _ => (Task::Place, "place_atop_repair"),
    };
    let dir = match data {
        Some(d) => d,
        None => match std::env::var_os("APPRENTICE_CCLFD_DATA") {
            Some(root) => PathBuf::from(root).join(folder),
            None => anyhow::bail!(
                "no recordings: give --data DIR (the {folder} folder) or set APPRENTICE_CCLFD_DATA to the folder holding it"
            ),
        },
    };
    let cfg = apprentice_cclfd::config::load(&dir.join("config.json"))?;
    let robot = Robot::load("sawyer")?;
    let repairs = dir.join("repairs");
    let broken = Demonstration::load_dir(&repairs.join("broken/raw"))?;
    let repaired = Demonstration::load_dir(&repairs.join("constraint_repaired/raw"))?;
    let constrained = repaired
        .iter()
        .find(|d| !broken.iter().any(|b| b.name == d.name))
        .context("constraint_repaired/raw holds no demonstration beyond the broken ones")?;
    let scene = Scene::from_constrained(t, &cfg, constrained)?;
    let mut conditions: Vec<(String, Vec<Demonstration>)> = vec![
        ("broken".into(), broken.clone()),
        ("constrained".into(), repaired.clone()),
    ];
    let hq_dir = repairs.join("28_repairs/raw");
    if hq_dir.is_dir() {
        let mut good: Vec<Demonstration> = Demonstration::load_dir(&hq_dir)?
            .into_iter()
            .filter(|d| !broken.iter().any(|b| b.name == d.name))
            .collect();
        good.sort_by_key(|d| demo_number(&d.name));
        for k in [7, 14, 21, 28] {
            if good.len() >= k {
                let mut ds = broken.clone();
                ds.extend(good[..k].iter().cloned());
                conditions.push((format!("hq{k}"), ds));
            }
        }
    } else {
        eprintln!("note: {} not found: no hq conditions", hq_dir.display());
    }
    let mut results = Vec::new();
    for (name, ds) in &conditions {
        let model = learn(name, &cfg, ds, &LearnParams::default())?;
        let r = run_trials(name, &model, &robot, &scene, trials, seed)?;
        results.push(r);
    }
    if json {
        let v = serde_json::json!({
            "task": task,
            "conditions": results.iter().map(|r| serde_json::json!({
                "condition": r.condition, "trials": r.trials, "successes": r.successes,
            })).collect::<Vec<_>>(),
        });
        println!("{v}");
        return Ok(());
    }
    let paper = std::fs::read_to_string(dir.join("results.csv")).unwrap_or_default();
    let paper_row = |cond: &str| -> Option<String> {
        let label = match cond {
            "broken" => "Broken".to_string(),
            "constrained" => "Constrained".to_string(),
            other => format!("{} Repairs", other.trim_start_matches("hq")),
        };
        paper.lines().find_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c.first() == Some(&label.as_str()) && c.len() > 4)
                .then(|| format!("{}/{}", c[4], c[3]))
        })
    };
    println!(
        "{task}: {trials} executions per condition, seeds {seed}..{}",
        seed + trials as u64 - 1
    );
    println!(
        "{:<12} {:>10} {:>14}  first failure",
        "condition", "successes", "paper (2018)"
    );
    for r in &results {
        println!(
            "{:<12} {:>10} {:>14}  {}",
            r.condition,
            format!("{}/{}", r.successes, r.trials),
            paper_row(&r.condition).unwrap_or_else(|| "-".into()),
            r.failures
                .first()
                .map(|f| format!("seed {}: {}", f.0, f.1))
                .unwrap_or_default()
        );
    }
    Ok(())
}
