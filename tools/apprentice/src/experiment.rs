//! `apprentice experiment push [--force N] [--seconds S] [--force-limit N] [--json]`: the
//! reactive executor's disturbance experiment (issue 15, `apprentice_experiments::push`): a
//! move-in-line of dual_arm's right hand in lock step with the contact model on, pushed across
//! the line from 1 s; printed beside the same motion without the push.

use apprentice_experiments::push;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: ExperimentCommand,
}

#[derive(clap::Subcommand)]
enum ExperimentCommand {
    /// A push across a move-in-line under the reactive executor: how far the hand yields,
    /// whether it returns to the line, or (above the force limit) that the motion stops.
    Push {
        /// Push force across the line, N.
        #[arg(long, default_value_t = 20.0)]
        force: f64,
        /// Push duration, s (from 1 s into the 2.5 s motion).
        #[arg(long, default_value_t = 0.5)]
        seconds: f64,
        /// The executor's force limit, N.
        #[arg(long, default_value_t = 50.0)]
        force_limit: f64,
        /// One JSON document (the pushed run and the calm one) instead of lines.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ExperimentCommand::Push {
        force,
        seconds,
        force_limit,
        json,
    } = args.command;
    for (name, v) in [
        ("--force", force),
        ("--seconds", seconds),
        ("--force-limit", force_limit),
    ] {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("{name} {v}: must be > 0 and finite");
        }
    }
    let calm = push::run(0.0, seconds, force_limit).map_err(anyhow::Error::msg)?;
    let pushed = push::run(force, seconds, force_limit).map_err(anyhow::Error::msg)?;
    let (c, p) = (calm.to_json(), pushed.to_json());
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({"calm": c, "pushed": p}))?
        );
        return Ok(());
    }
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "no push: {} at {:.2} s, the tool at most {:.2} mm off the straight line",
        c["state"].as_str().unwrap_or("?"),
        f(&c, "end_s"),
        f(&c, "max_off_line_mm")
    );
    println!(
        "{force} N for {seconds} s from {} s (limit {force_limit} N): {} at {:.3} s; off the line {:.2} mm before, {:.2} mm at most during, {:.2} mm at most from 0.3 s after, {:.2} mm at the end; wrist force up to {:.1} N{}",
        push::PUSH_START_S,
        p["state"].as_str().unwrap_or("?"),
        f(&p, "end_s"),
        f(&p, "before_push_mm"),
        f(&p, "during_push_mm"),
        f(&p, "after_push_mm"),
        f(&p, "end_mm"),
        f(&p, "max_force_n"),
        if p["force_limit_stop"].as_bool() == Some(true) {
            format!("; stopped by the force limit: {}", p["detail"].as_str().unwrap_or(""))
        } else {
            String::new()
        }
    );
    Ok(())
}
