//! `apprentice cclfd ...`: CC-LfD skills from recorded demonstrations (apprentice-cclfd).
//!
//! - `learn --demos DIR --config config.json --out MODEL.json`: every `*.json` file of DIR (the raw
//!   demonstrations as recorded, any names) -> a `SkillModel` of family `cclfd`;
//! - `sample MODEL --seed S [--json]`: one waypoint sequence.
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
    },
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
        CclfdCommand::Learn {
            demos,
            config,
            out,
            name,
            bandwidth,
            threshold,
            samples,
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
            let model = learn(&name, &cfg, &ds, &params)?;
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
