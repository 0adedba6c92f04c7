//! `apprentice bench cclfd`: the CC-LfD learner's numeric kernels against their Python peers, on
//! the same arrays, in the same run:
//! - exact DTW of the pour demonstrations (end-effector positions, each demonstration against the
//!   shortest: exactly the calls `align` makes) against dtaidistance (C library, same steps,
//!   Euclidean inner distance);
//! - the keyframe densities of the model learned from them (joint configurations, Gaussian,
//!   bandwidth 0.008): fit, sample and score against scikit-learn `KernelDensity`.
//!
//! The arrays go to a temporary JSON file that tools/bench/cclfd_python.py reads; it runs with
//! `<venv>/bin/python` (`--venv`, default `.venv` of the checkout: `tools/setup.sh --bench`).
//! Each figure is the median over rounds of the time for all pairs / all keyframes. The results
//! are checked too: DTW costs and paths against dtaidistance's, log densities of every
//! keyframe's own points against scikit-learn's.

use anyhow::{bail, Context};
use apprentice_cclfd::align::features;
use apprentice_cclfd::dtw::dtw;
use apprentice_cclfd::kde::Kde;
use apprentice_cclfd::model::{learn, LearnParams};
use apprentice_cclfd::Demonstration;
use rand::SeedableRng;
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct CclfdArgs {
    /// Raw demonstrations (default: the repaired pour set copied in
    /// services/cclfd/tests/data/cup_pour_repair/raw: 3 poor + 1 constrained).
    #[arg(long)]
    demos: Option<PathBuf>,
    /// The task's config.json (default: beside the default demos).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Rounds; each figure is the median.
    #[arg(long, default_value_t = 7)]
    rounds: usize,
    /// Draws per keyframe for sample and score.
    #[arg(long, default_value_t = 1000)]
    draws: usize,
    /// Python virtualenv with dtaidistance and scikit-learn (tools/python/requirements-bench.txt).
    #[arg(long)]
    venv: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Deserialize)]
struct Peer {
    dtaidistance: String,
    sklearn: String,
    numpy: String,
    dtw_distance_s: f64,
    dtw_paths_s: f64,
    dtw_path_fast_s: f64,
    dtw_costs: Vec<f64>,
    dtw_paths: Vec<Vec<(usize, usize)>>,
    dtw_path_costs: Vec<f64>,
    dtw_path_fast_costs: Vec<f64>,
    kde_fit_s: f64,
    kde_sample_s: f64,
    kde_score_s: f64,
    kde_own_log_density: Vec<Vec<f64>>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median time of `rounds` calls (at least one) and the last call's result.
fn timed<T>(rounds: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::with_capacity(rounds.max(1));
    let t0 = Instant::now();
    let mut out = std::hint::black_box(f());
    times.push(t0.elapsed().as_secs_f64());
    for _ in 1..rounds {
        let t0 = Instant::now();
        out = std::hint::black_box(f());
        times.push(t0.elapsed().as_secs_f64());
    }
    (median(times), out)
}

pub fn run(a: CclfdArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.rounds >= 1, "--rounds must be at least 1");
    let root = super::lcm::repo_root()
        .context("cannot find the checkout (tools/bench/cclfd_python.py); run from it")?;
    let default_set = root.join("services/cclfd/tests/data/cup_pour_repair");
    let demos_dir = a.demos.clone().unwrap_or_else(|| default_set.join("raw"));
    let config = match (&a.config, &a.demos) {
        (Some(c), _) => c.clone(),
        (None, None) => default_set.join("config.json"),
        (None, Some(d)) => bail!("--demos {} needs --config", d.display()),
    };
    let cfg = apprentice_cclfd::config::load(&config)?;
    let demos = Demonstration::load_dir(&demos_dir)?;
    anyhow::ensure!(
        demos.len() >= 2,
        "{}: DTW needs at least 2 demonstrations",
        demos_dir.display()
    );

    // DTW arrays: as align() makes them.
    let feats: Vec<Vec<[f64; 3]>> = demos.iter().map(features).collect();
    let mut order: Vec<usize> = (0..demos.len()).collect();
    order.sort_by_key(|&i| feats[i].len());
    let reference = &feats[order[0]];
    let others: Vec<&Vec<[f64; 3]>> = order[1..].iter().map(|&i| &feats[i]).collect();
    let cells: usize = others.iter().map(|o| o.len() * reference.len()).sum();

    // KDE arrays: the keyframe configurations of the learned model.
    let params = LearnParams::default();
    let model = learn("bench", &cfg, &demos, &params)?;
    let h = model.sampling.bandwidth;
    let kfs: Vec<Vec<Vec<f64>>> = model.keyframes.iter().map(|k| k.points.clone()).collect();
    let seed = 1u64;

    let job = serde_json::json!({
        "rounds": a.rounds,
        "dtw": {"reference": reference, "others": others},
        "kde": {"bandwidth": h, "draws": a.draws, "seed": seed, "keyframes": kfs},
    });

    // Ours.
    let (t_dtw, ours_dtw) = timed(a.rounds, || {
        others
            .iter()
            .map(|o| dtw(o.as_slice(), reference.as_slice()))
            .collect::<Vec<_>>()
    });
    // A Gaussian KDE has nothing to fit: ours keeps the points. Timed: copying them (what the
    // model holds), against scikit-learn's fit (which builds a KD tree).
    let (t_fit, _) = timed(a.rounds, || kfs.to_vec());
    let kdes: Vec<Kde> = kfs
        .iter()
        .map(|p| Kde {
            points: p,
            bandwidth: h,
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (t_sample, samples) = timed(a.rounds, || {
        kdes.iter()
            .map(|k| {
                // Every keyframe has points (learn() makes a keyframe from its frames).
                (0..a.draws)
                    .filter_map(|_| k.sample(&mut rng))
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    });
    let (t_score, _) = timed(a.rounds, || {
        kdes.iter()
            .zip(&samples)
            .map(|(k, s)| s.iter().map(|x| k.log_density(x)).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    });

    // Peers.
    let peer: Peer = super::PythonPeer::new(
        &root,
        a.venv.as_deref(),
        "cclfd_python.py",
        "dtaidistance and scikit-learn",
    )?
    .run("cclfd", &job)?;

    // Same results?
    let cost_rel = ours_dtw
        .iter()
        .zip(&peer.dtw_costs)
        .map(|(o, p)| ((o.cost - p) / p.abs().max(1e-12)).abs())
        .fold(0.0f64, f64::max);
    let same_paths = ours_dtw
        .iter()
        .zip(&peer.dtw_paths)
        .filter(|(o, p)| &o.path == *p)
        .count();
    let path_pairs: usize = ours_dtw.iter().map(|o| o.path.len()).sum();
    // Our path's cost against the cost of the peers' paths (Euclidean, summed along the path):
    // equal for every optimal path, whatever its tie breaks.
    let path_cost = |o: &[[f64; 3]], p: &[(usize, usize)]| -> f64 {
        p.iter()
            .map(|&(i, j)| {
                (0..3)
                    .map(|k| (o[i][k] - reference[j][k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .sum()
    };
    let ours_path_costs: Vec<f64> = others
        .iter()
        .zip(&ours_dtw)
        .map(|(o, al)| path_cost(o, &al.path))
        .collect();
    let rel = |x: f64, y: f64| ((x - y) / y.abs().max(1e-12)).abs();
    let path_cost_rel = ours_path_costs
        .iter()
        .zip(&peer.dtw_path_costs)
        .map(|(o, p)| rel(*o, *p))
        .fold(0.0f64, f64::max);
    let fast_excess = ours_path_costs
        .iter()
        .zip(&peer.dtw_path_fast_costs)
        .map(|(o, p)| p / o - 1.0)
        .fold(0.0f64, f64::max);
    let mut kde_diff = 0.0f64;
    for ((k, pts), theirs) in kdes.iter().zip(&kfs).zip(&peer.kde_own_log_density) {
        for (x, t) in pts.iter().zip(theirs) {
            kde_diff = kde_diff.max((k.log_density(x) - t).abs());
        }
    }
    let n_points: usize = kfs.iter().map(Vec::len).sum();

    let rows = [
        (
            "dtw",
            t_dtw,
            peer.dtw_paths_s,
            "dtaidistance warping_paths (C) + best_path",
        ),
        (
            "dtw",
            t_dtw,
            peer.dtw_path_fast_s,
            "dtaidistance warping_path (C, suboptimal path)",
        ),
        (
            "dtw",
            t_dtw,
            peer.dtw_distance_s,
            "dtaidistance distance (C, cost only)",
        ),
        ("kde fit", t_fit, peer.kde_fit_s, "KernelDensity.fit"),
        (
            "kde sample",
            t_sample,
            peer.kde_sample_s,
            "KernelDensity.sample",
        ),
        (
            "kde score",
            t_score,
            peer.kde_score_s,
            "KernelDensity.score_samples",
        ),
    ];
    if a.json {
        let r: Vec<_> = rows
            .iter()
            .map(|(name, o, p, peer_name)| {
                serde_json::json!({"op": name, "ours_s": o, "peer": peer_name, "peer_s": p, "ratio": o / p})
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "demos": demos_dir, "rounds": a.rounds, "draws": a.draws,
                "dtw_pairs": others.len(), "dtw_cells": cells,
                "keyframes": kfs.len(), "keyframe_points": n_points, "bandwidth": h,
                "dtaidistance": peer.dtaidistance, "sklearn": peer.sklearn, "numpy": peer.numpy,
                "dtw_cost_max_rel_diff": cost_rel, "dtw_identical_paths": same_paths,
                "dtw_path_cost_max_rel_diff": path_cost_rel,
                "dtw_fast_path_max_excess": fast_excess,
                "kde_log_density_max_abs_diff": kde_diff,
                "results": r,
            })
        );
        return Ok(());
    }
    println!(
        "CC-LfD kernels, {} (median of {} rounds)\n\
         DTW: {} demonstrations against the shortest ({} positions), {} cells, {} path pairs\n\
         KDE: {} keyframes, {} configurations (7-D), bandwidth {h}; {} draws per keyframe\n\
         peers: dtaidistance {}, scikit-learn {} (numpy {})",
        demos_dir.display(),
        a.rounds,
        others.len(),
        reference.len(),
        cells,
        path_pairs,
        kfs.len(),
        n_points,
        a.draws,
        peer.dtaidistance,
        peer.sklearn,
        peer.numpy
    );
    println!(
        "{:<14} {:>12} {:>12} {:>8}  peer",
        "op", "ours", "peer", "ratio"
    );
    for (name, o, p, peer_name) in rows {
        println!(
            "{name:<14} {:>12} {:>12} {:>8.3}  {peer_name}",
            human(o),
            human(p),
            o / p
        );
    }
    println!(
        "checks: DTW cost vs distance max rel diff {cost_rel:.1e}; our path's cost vs best_path's \
         {path_cost_rel:.1e} (identical paths {same_paths}/{}); \
         warping_path's path costs up to {:.2}% more; log density of the keyframes' own points \
         max abs diff {kde_diff:.1e}",
        ours_dtw.len(),
        100.0 * fast_excess
    );
    Ok(())
}

fn human(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.3} s")
    } else if s >= 1e-3 {
        format!("{:.3} ms", s * 1e3)
    } else {
        format!("{:.1} us", s * 1e6)
    }
}
