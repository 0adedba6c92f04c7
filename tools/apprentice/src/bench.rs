//! `apprentice bench ...`: benchmarks. Each target is a subcommand (`lcm` first; `robot` etc.
//! can join later as further variants with their own module under `bench/`).

use clap::Subcommand;

mod cclfd;
mod control;
mod lcm;
mod logger;
mod perception;
mod ppca;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// LCM over udpm: publish->receive latency (p50, p99) and throughput, Rust against C liblcm.
    ///
    /// Must run inside a private network namespace:
    /// `tools/netns-run target/release/apprentice bench lcm`.
    Lcm(lcm::LcmArgs),
    /// Perception end to end over LCM: camera image published -> object poses received.
    ///
    /// Must run inside a private network namespace:
    /// `tools/netns-run target/release/apprentice bench perception`.
    Perception(perception::PerceptionArgs),
    /// MCAP logger: 1 kHz robot_state_t + 30 Hz 640x480 images over LCM, zero drops, rates.
    ///
    /// Must run inside a private network namespace:
    /// `tools/netns-run target/release/apprentice bench logger`.
    Logger(logger::LoggerArgs),
    /// CC-LfD kernels (DTW of the pour demonstrations, keyframe KDE fit / sample / score)
    /// against dtaidistance and scikit-learn on the same arrays, in the same run.
    ///
    /// No bus: `target/release/apprentice bench cclfd` (needs `tools/setup.sh --bench`).
    Cclfd(cclfd::CclfdArgs),
    /// Reactive controller tick (apprentice-control) on iiwa14 and dual_arm, against the same
    /// QPs solved by qpsolvers (OSQP, proxqp) and proxsuite in the same run.
    ///
    /// No bus: `target/release/apprentice bench control` (needs `tools/setup.sh --bench`).
    Control(control::ControlArgs),
    /// PPCA fit (apprentice-ppca) on 6 demos x 100 points x 7 dims and on LASA shapes, against
    /// NumPy and scikit-learn on the same arrays, in the same run.
    ///
    /// No bus: `target/release/apprentice bench ppca` (needs tools/setup.sh's .venv).
    Ppca(ppca::PpcaArgs),
    /// One side of the LCM benchmark (used by `bench lcm`; the C twin is tools/bench/lcm_peer.c).
    #[command(hide = true)]
    LcmPeer(lcm::PeerArgs),
}

/// A Python peer of a benchmark: `<venv>/bin/python` (`venv`, default the checkout's `.venv`
/// that `tools/setup.sh --bench` makes) runs `tools/bench/<script>` on one JSON job file and
/// prints its figures as JSON on stdout. `needs` names the packages for the error message when
/// the interpreter is missing.
pub(crate) struct PythonPeer {
    python: std::path::PathBuf,
    script: std::path::PathBuf,
}

impl PythonPeer {
    pub(crate) fn new(
        root: &std::path::Path,
        venv: Option<&std::path::Path>,
        script: &str,
        needs: &str,
    ) -> anyhow::Result<Self> {
        let venv = venv.map_or_else(|| root.join(".venv"), std::path::Path::to_path_buf);
        let python = venv.join("bin/python");
        anyhow::ensure!(
            python.exists(),
            "{} not found: run tools/setup.sh --bench (or pass --venv DIR with {needs})",
            python.display()
        );
        Ok(Self {
            python,
            script: root.join("tools/bench").join(script),
        })
    }

    /// Runs the script on `job` (written to a temporary file, removed afterwards) and parses
    /// its stdout; a failing script is an error carrying its stderr.
    pub(crate) fn run<T: serde::de::DeserializeOwned>(
        &self,
        tag: &str,
        job: &serde_json::Value,
    ) -> anyhow::Result<T> {
        use anyhow::Context;
        let tmp = std::env::temp_dir().join(format!(
            "apprentice-bench-{tag}-{}.json",
            std::process::id()
        ));
        std::fs::write(&tmp, serde_json::to_vec(job)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        let out = std::process::Command::new(&self.python)
            .arg(&self.script)
            .arg(&tmp)
            .output()
            .with_context(|| format!("running {}", self.python.display()));
        let _ = std::fs::remove_file(&tmp);
        let out = out?;
        let name = self.script.display();
        anyhow::ensure!(
            out.status.success(),
            "{name} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).with_context(|| format!("{name} output"))
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Lcm(a) => lcm::run(a),
        BenchCommand::LcmPeer(a) => lcm::peer(a),
        BenchCommand::Perception(a) => perception::run(a),
        BenchCommand::Logger(a) => logger::run(a),
        BenchCommand::Cclfd(a) => cclfd::run(a),
        BenchCommand::Control(a) => control::run(a),
        BenchCommand::Ppca(a) => ppca::run(a),
    }
}
