//! `apprentice demos generate`: synthetic C-LEARN keyframe demonstrations with ground truth.

use std::path::PathBuf;

use anyhow::Context;
use apprentice_experiments::generator::{generate, NoiseModel, PaperTask};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Reaching demos for all six KB entries, task demos, and ground_truth.json.
    ///
    /// Layout: OUT/kb/<object>__<mode>/*.json, OUT/tasks/<task>__NNN.json, OUT/ground_truth.json.
    Generate {
        /// pick-drop, extract, door-button, tray, or all.
        #[arg(long)]
        task: String,
        /// Reaching demos per KB entry.
        #[arg(long, default_value_t = 7)]
        n: usize,
        /// Demos of each selected task.
        #[arg(long, default_value_t = 1)]
        task_demos: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Noise model overrides (JSON object with fields of `NoiseModel`).
        #[arg(long)]
        noise: Option<PathBuf>,
        /// Keyframe time of the first keyframe, microseconds.
        #[arg(long, default_value_t = 0)]
        utime: i64,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Cmd::Generate {
            task,
            n,
            task_demos,
            seed,
            noise,
            utime,
            out,
        } => {
            let tasks: Vec<PaperTask> = if task == "all" {
                PaperTask::ALL.to_vec()
            } else {
                vec![PaperTask::parse(&task)?]
            };
            let noise = match noise {
                Some(p) => serde_json::from_str(&std::fs::read_to_string(&p)?)
                    .with_context(|| format!("noise model {}", p.display()))?,
                None => NoiseModel::default(),
            };
            let g = generate(&tasks, n, task_demos, seed, &noise, utime)?;
            g.write(&out)?;
            for (key, demos) in &g.entry_demos {
                let kfs: Vec<String> = demos
                    .iter()
                    .map(|d| d.keyframes.len().to_string())
                    .collect();
                println!(
                    "{key:<24} {} demos, keyframes per demo [{}]",
                    demos.len(),
                    kfs.join(" ")
                );
            }
            for d in &g.task_demos {
                println!("task {:<19} {} keyframes", d.id, d.keyframes.len());
            }
            println!("wrote {}", out.display());
            Ok(())
        }
    }
}
