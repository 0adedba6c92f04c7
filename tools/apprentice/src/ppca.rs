//! `apprentice ppca ...`: PPCA path models (apprentice-ppca).
//!
//! - `learn --demos DIR --out MODEL.json`: every `*.json` file of DIR (in name order), each
//!   `{"points": [[x, y, z], ...]}`, -> a `SkillModel` of family `ppca`;
//! - `plan --model MODEL.json|--kb-entry NAME --target-object OBJ`: a PPCA plan to a perceived
//!   object published on PLAN (`crate::ppca_plan`);
//! - `show MODEL [--png PLOT.png]`: the model's summary, and a plot of `b(s)` with the model's
//!   ±2 standard deviations and the basis functions `W(s)`, per coordinate.
use std::path::{Path, PathBuf};

use anyhow::Context;
use apprentice_contract::SkillModel;
use apprentice_ppca::{Components, LearnConfig};
use clap::Subcommand;
use serde::Deserialize;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: PpcaCommand,
}

#[derive(Subcommand)]
enum PpcaCommand {
    /// Learn a PPCA path model from a directory of demonstrations.
    Learn {
        /// Directory of `*.json` files, each `{"points": [[x, y, z], ...]}`.
        #[arg(long)]
        demos: PathBuf,
        /// Where to write the model (SkillModel JSON, family `ppca`).
        #[arg(long)]
        out: PathBuf,
        /// Model name [the demo directory's name].
        #[arg(long)]
        name: Option<String>,
        /// Points per demonstration after arc-length resampling.
        #[arg(long, default_value_t = 100)]
        points: usize,
        /// Basis functions kept [by --explained].
        #[arg(long)]
        components: Option<usize>,
        /// Explained-variance fraction that picks the number of basis functions.
        #[arg(long, default_value_t = 0.95)]
        explained: f64,
        /// DTW-against-the-average passes (0: none).
        #[arg(long, default_value_t = 5)]
        align: usize,
    },
    /// Table II in process: models from N demonstrations driven to 18 targets by the
    /// controller (iiwa14 in the simulator), then the insertion by force.
    Experiment {
        /// Demonstration counts, e.g. 4,5,6.
        #[arg(long, value_delimiter = ',', default_value = "4,5,6")]
        demos: Vec<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// One JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// The model's path bent alone (no robot, no simulator, no insertion), as before the
        /// closed loop.
        #[arg(long)]
        kinematic: bool,
        /// Only the first N of the 18 targets (short runs).
        #[arg(long)]
        targets: Option<usize>,
    },
    /// Guided kinesthetic teaching in simulation: the force that deviates the tool 1 cm at the
    /// model's stiffest and softest sections, one demonstration taught by a scripted hand, the
    /// model refitted with it.
    Teach {
        /// Demonstrations of the seed's set the model starts from.
        #[arg(long, default_value_t = 5)]
        demos: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// One JSON object instead of the text.
        #[arg(long)]
        json: bool,
        /// Write the refitted model here (the contract's PpcaModel JSON).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the taught demonstration here (`{"points": [...]}`, as `learn --demos` reads).
        #[arg(long)]
        demo_out: Option<PathBuf>,
    },
    /// Make a PPCA plan to a perceived object (OBJECT_POSES) from the robot's state and publish
    /// it on PLAN for the operator to approve (the executor's reactive mode runs it).
    Plan(crate::ppca_plan::PlanArgs),
    /// Print a model's summary and plot its mean, variance and basis functions as a PNG.
    Show {
        model: PathBuf,
        /// The plot [MODEL with .png].
        #[arg(long)]
        png: Option<PathBuf>,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DemoFile {
    points: Vec<Vec<f64>>,
}

/// The demonstrations of DIR (`*.json`, name order), each named on error.
pub fn load_demos(dir: &Path) -> anyhow::Result<Vec<(PathBuf, Vec<Vec<f64>>)>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    if files.is_empty() {
        anyhow::bail!("{} has no *.json demonstrations", dir.display());
    }
    files
        .into_iter()
        .map(|p| {
            let text =
                std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
            let d: DemoFile =
                serde_json::from_str(&text).with_context(|| format!("{}", p.display()))?;
            Ok((p, d.points))
        })
        .collect()
}

pub fn read_model(path: &Path) -> anyhow::Result<apprentice_contract::PpcaModel> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let m = SkillModel::from_json(&text)
        .and_then(SkillModel::into_ppca)
        .with_context(|| format!("{}", path.display()))?;
    m.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(m)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        PpcaCommand::Learn {
            demos,
            out,
            name,
            points,
            components,
            explained,
            align,
        } => {
            let loaded = load_demos(&demos)?;
            let name = name.unwrap_or_else(|| {
                demos
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "ppca".into())
            });
            let config = LearnConfig {
                points,
                components: components
                    .map_or(Components::ExplainedVariance(explained), Components::Fixed),
                align_iterations: align,
            };
            let paths: Vec<&PathBuf> = loaded.iter().map(|(p, _)| p).collect();
            let demos: Vec<Vec<Vec<f64>>> = loaded.iter().map(|(_, d)| d.clone()).collect();
            // Errors carry the demo's index: name its file.
            let model = apprentice_ppca::learn(&name, &demos, &config).map_err(|e| {
                let file = match &e {
                    apprentice_ppca::PpcaError::DimensionMismatch { demo, .. }
                    | apprentice_ppca::PpcaError::NonFinite { demo, .. }
                    | apprentice_ppca::PpcaError::TooShort { demo, .. }
                    | apprentice_ppca::PpcaError::ZeroLength { demo }
                    | apprentice_ppca::PpcaError::EmptyPoint { demo } => {
                        paths.get(*demo).map(|p| p.display().to_string())
                    }
                    _ => None,
                };
                match file {
                    Some(f) => anyhow::anyhow!("{f}: {e}"),
                    None => anyhow::anyhow!("{}: {e}", demos_dir_label(&paths)),
                }
            })?;
            println!("{}", summary(&model));
            let text = serde_json::to_string(&SkillModel::Ppca(model))?;
            std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {}", out.display());
            Ok(())
        }
        PpcaCommand::Plan(a) => crate::ppca_plan::run(a),
        PpcaCommand::Experiment {
            demos,
            seed,
            json,
            kinematic,
            targets,
        } => {
            if demos.iter().any(|&n| n < 2) {
                anyhow::bail!("--demos: every count must be >= 2");
            }
            if targets == Some(0) {
                anyhow::bail!("--targets: must be >= 1");
            }
            let res = crate::ppca_experiment::run(&demos, seed, kinematic, targets)?;
            let attempted: usize = res.iter().map(|r| r.insertions_attempted).sum();
            let succeeded: usize = res.iter().map(|r| r.insertions_succeeded).sum();
            let all: Vec<_> = res.iter().flat_map(|r| r.insertions.iter()).collect();
            let max_of = |f: fn(&crate::ppca_experiment::Insertion) -> f64| {
                all.iter().map(|(_, i)| f(i)).fold(0.0f64, f64::max)
            };
            let out = serde_json::json!({
                "models": res,
                "insertions": {
                    "attempted": attempted,
                    "succeeded": succeeded,
                    "perception_error_m": crate::ppca_experiment::PERCEPTION_ERROR_M,
                    "force_n": crate::ppca_experiment::INSERT_FORCE_N,
                    "force_limit_n": crate::ppca_experiment::INSERT_FORCE_LIMIT_N,
                    "depth_m": crate::ppca_experiment::INSERT_DEPTH_M,
                    "hole_depth_m": crate::ppca_experiment::HOLE_DEPTH_M,
                    "max_force_n": max_of(|i| i.max_force_n),
                    "max_seconds": max_of(|i| i.seconds),
                },
            });
            if json {
                println!("{out}");
            } else {
                let paper = |n: usize| match n {
                    4 => "10",
                    5 => "15",
                    6 => "18",
                    _ => "-",
                };
                let how = if kinematic {
                    "kinematic"
                } else {
                    "closed loop"
                };
                println!(
                    "demos  targets  successes (ours, {how:>11})  paper (Table II)  insertions (succeeded / attempted)"
                );
                for r in &res {
                    let ins = if kinematic {
                        "-".to_string()
                    } else {
                        format!("{} / {}", r.insertions_succeeded, r.insertions_attempted)
                    };
                    println!(
                        "{:>5}  {:>7}  {:>29}  {:>16}  {:>34}",
                        r.demos,
                        r.targets,
                        r.successes,
                        paper(r.demos),
                        ins
                    );
                }
                if !kinematic {
                    println!(
                        "insertions: {succeeded} / {attempted} (100 N down, {} mm perception error; \
                         tip {} mm deep, force <= {} N); max force {:.1} N, slowest {:.2} s",
                        crate::ppca_experiment::PERCEPTION_ERROR_M * 1e3,
                        crate::ppca_experiment::INSERT_DEPTH_M * 1e3,
                        crate::ppca_experiment::INSERT_FORCE_LIMIT_N,
                        max_of(|i| i.max_force_n),
                        max_of(|i| i.seconds),
                    );
                }
            }
            Ok(())
        }
        PpcaCommand::Teach {
            demos,
            seed,
            json,
            out,
            demo_out,
        } => {
            if demos < 2 {
                anyhow::bail!("--demos: must be >= 2");
            }
            let t = crate::ppca_teach::run(demos, seed)?;
            if let Some(path) = &out {
                let text = serde_json::to_string_pretty(&t.after)?;
                std::fs::write(path, text)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            if let Some(path) = &demo_out {
                let text = serde_json::to_string(&serde_json::json!({"points": t.recorded}))?;
                std::fs::write(path, text)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            if json {
                let v = serde_json::json!({
                    "teach": t,
                    "before": {"components": t.before.components(), "demos": t.before.demos,
                               "explained_variance": t.before.explained_variance},
                    "after": {"components": t.after.components(), "demos": t.after.demos,
                              "explained_variance": t.after.explained_variance},
                });
                println!("{v}");
            } else {
                for (name, x) in [("low-variance", &t.low), ("high-variance", &t.high)] {
                    println!(
                        "{name} section s = {:.2} (model sd {:.1} mm across the path): 5 N deviates the \
                         tool {:.2} mm; {:.2} N deviates it {:.2} mm -> {:.2} N for 1 cm",
                        x.s,
                        x.sd_m * 1e3,
                        x.deviation_5n_m * 1e3,
                        x.push_n,
                        x.deviation_m * 1e3,
                        x.force_per_cm_n
                    );
                }
                println!(
                    "taught demonstration to ({:.3}, {:.3}): {} points over {:.2} s, RMS {:.1} mm from the \
                     hand's path, {:.1} mm from the model's mean, end {:.1} mm from the hole, hand force <= {:.1} N",
                    t.hole[0],
                    t.hole[1],
                    t.recorded_points,
                    t.seconds,
                    t.rms_to_hand_m * 1e3,
                    t.rms_to_mean_m * 1e3,
                    t.end_to_hole_m * 1e3,
                    t.max_hand_force_n
                );
                println!("before: {}", summary(&t.before));
                println!("after:  {}", summary(&t.after));
            }
            Ok(())
        }
        PpcaCommand::Show { model, png } => {
            let m = read_model(&model)?;
            println!("{}", summary(&m));
            let png = png.unwrap_or_else(|| model.with_extension("png"));
            crate::ppca_plot::save(&m, &png)?;
            println!("wrote {}", png.display());
            Ok(())
        }
    }
}

fn demos_dir_label(paths: &[&PathBuf]) -> String {
    paths
        .first()
        .and_then(|p| p.parent())
        .map_or_else(|| "demos".into(), |d| d.display().to_string())
}

/// One line per fact: demos, points, dim, m, σ², explained variance, variance range along s.
pub fn summary(m: &apprentice_contract::PpcaModel) -> String {
    let sd: Vec<f64> = (0..=20)
        .map(|k| m.variance_at(k as f64 / 20.0).iter().sum::<f64>().sqrt())
        .collect();
    let (lo, hi) = sd
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    format!(
        "ppca model {}: {} demos, {} points x {} dims, {} basis functions ({:.1} % of the variance), sigma2 {:.3e}, standard deviation along s {:.4} .. {:.4}",
        m.name,
        m.demos,
        m.points(),
        m.dim(),
        m.components(),
        100.0 * m.explained_variance,
        m.sigma2,
        lo,
        hi
    )
}
