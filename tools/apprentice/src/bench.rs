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
