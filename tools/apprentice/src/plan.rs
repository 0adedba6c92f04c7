//! `apprentice plan --robot R --request FILE.json`: solve one plan request in-process and print
//! the plan and its report.
//!
//! Exit status: 0 the plan is solved; 3 it is not (infeasible, iteration limit or timeout: the
//! plan and its report are printed all the same); 1 an error (unreadable or malformed request,
//! unknown robot); 2 a usage error.

use anyhow::Context;
use apprentice_contract::PlanRequest;
use apprentice_planner::plan;
use apprentice_robot::Robot;

#[derive(clap::Args)]
pub struct Args {
    /// Robot name (under robots/) or path to its TOML.
    #[arg(long)]
    robot: String,
    /// A PlanRequest JSON file (see services/planner/README.md).
    #[arg(long)]
    request: std::path::PathBuf,
    /// Print the whole plan as JSON instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<Option<crate::Unsuccessful>> {
    let robot =
        Robot::load(&args.robot).with_context(|| format!("loading robot {}", args.robot))?;
    let text = std::fs::read_to_string(&args.request)
        .with_context(|| format!("reading {}", args.request.display()))?;
    let req: PlanRequest = serde_json::from_str(&text)
        .with_context(|| format!("parsing {}", args.request.display()))?;
    let t0 = std::time::Instant::now();
    let p = plan(&robot, &req, &t0)?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let outcome = (!p.status.is_solved()).then_some(crate::Unsuccessful { code: NOT_SOLVED });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
        return Ok(outcome);
    }
    println!("status: {}", serde_json::to_string(&p.status)?);
    println!(
        "{:.2} ms, {} starts, {} QPs, {} penalty raises, cost {:.6}",
        ms, p.report.starts, p.report.qp_solves, p.report.penalty_raises, p.report.cost
    );
    println!("joints: {}", p.joint_names.join(" "));
    for (k, q) in p.q.iter().enumerate() {
        let v: Vec<String> = q.iter().map(|x| format!("{x:.5}")).collect();
        println!("knot {k} t={:.3}: {}", p.t[k], v.join(" "));
    }
    println!("residuals (constraint, effector, target, knot, m, rad):");
    for r in &p.report.residuals {
        println!(
            "  {:<15} {:<12} {:<18} {:>3} {:>10.3e} {:>10.3e} {}{}",
            r.constraint,
            r.effector,
            r.target_frame,
            r.knot,
            r.position_m,
            r.rotation_rad,
            if r.satisfied { "ok" } else { "VIOLATED" },
            if r.detail.is_empty() {
                String::new()
            } else {
                format!(" ({})", r.detail)
            }
        );
    }
    Ok(outcome)
}

/// Exit status of an unsolved plan.
pub const NOT_SOLVED: u8 = 3;
