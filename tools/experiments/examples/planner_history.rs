#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Prints the SQP history of one generated problem: `cargo run -p apprentice-experiments --example planner_history -- pose 3 [SEED]`
//! (SEED: of the problem set's RNG; planner-bench's are 101-104 for pose, axis, line, atlas).
use apprentice_experiments::problem_sets::{self, seeded_rng};
use apprentice_planner::plan;
use apprentice_robot::Robot;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let set = args.get(1).map_or("pose", |s| s.as_str());
    let idx: usize = args.get(2).map_or(0, |s| s.parse().unwrap());
    let robot_name = if set == "atlas" { "atlas" } else { "iiwa14" };
    let r = Robot::load(robot_name).unwrap();
    let seed = args.get(3).map(|s| s.parse().unwrap());
    let mut rng = seeded_rng(seed.unwrap_or(match set {
        "pose" => 1,
        "axis" => 2,
        "line" => 3,
        _ => 4,
    }));
    let reqs = match set {
        "pose" => problem_sets::pose_targets(&r, idx + 1, &mut rng),
        "axis" => problem_sets::axis_targets(&r, idx + 1, &mut rng),
        "line" => problem_sets::line_segments(&r, idx + 1, &mut rng),
        _ => problem_sets::atlas_hand_targets(&r, idx + 1, &mut rng),
    }
    .unwrap();
    let t = std::time::Instant::now();
    let p = plan(&r, &reqs[idx], &t).unwrap();
    println!(
        "{:?} in {:.2} ms, {} QPs, {} raises",
        p.status,
        t.elapsed().as_secs_f64() * 1e3,
        p.report.qp_solves,
        p.report.penalty_raises
    );
    for h in &p.report.history {
        println!(
            "{:3} merit {:12.6e} cost {:10.4e} viol {:9.2e} Δ {:8.2e} μ {:8.1e} ratio {:7.3} {}",
            h.qp, h.merit, h.cost, h.violation, h.trust_radius, h.penalty, h.ratio, h.accepted
        );
    }
}
