//! `cargo run --release -p apprentice-experiments --bin planner-bench [-- OUT_DIR]`: writes the problem
//! sets to OUT_DIR/problems.json once, solves them here and in Drake (tools/bench/planner_drake.py,
//! SNOPT and IPOPT, run with .venv/bin/python in the same run) and prints median, p90, success
//! count and max violation per set, with ratios. `--repeat N` (default 1) solves every problem N
//! times on both sides and takes each problem's fastest (a shared machine's load only ever adds
//! time; the plans are deterministic). `--sets a,b` runs only the named sets (on both sides:
//! only they are written to problems.json). `--ours-only` skips Drake; `--no-clarabel-peer` skips the second solve of our side with
//! Clarabel for every subproblem (by default printed in a second table, the same run's peer of
//! the dense active-set subproblems); `--detail` prints
//! each problem's time, status, starts, QP solves, penalty raises and cost to stderr. The set
//! `unreachable` has only infeasible targets: there "solved" counts the problems correctly
//! reported infeasible (ours: `Infeasible`; Drake: the solver reports no success). The atlas
//! set carries its balance constraint as the planner builds it (`balance`: coordinate names, sole
//! frames, the shrunk support polygon's halfplanes) so that Drake solves it on its quaternion
//! floating base (tools/bench/planner_drake.py says how).
//!
//! The set `obstacle` (pose reaches past a cube, with the collision term; Drake with
//! `MinimumDistanceLowerBoundConstraint` at the knots and at 3 configurations between each two)
//! is also checked densely by [`problem_sets::motion_clearance`] on both sides' knots (32
//! configurations per segment): the line after the table gives, per solver, how many solved
//! motions keep the margin along the whole motion, how many touch, the smallest clearance, and
//! how many of the plans without the term (the same requests, `collision` removed) come within
//! the margin of the cube (all of them by construction: the set puts the cube on their path).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{PlanRequest, Status};
use apprentice_experiments::problem_sets::{self, seeded_rng};
use apprentice_planner::{plan, plan_with, SubproblemSolver, DENSE_MAX_COLUMNS};
use apprentice_robot::Robot;
use std::time::Instant;

/// A plan's knots (one joint vector per knot).
type Knots = Vec<Vec<f64>>;

/// A problem set's generator (its seed and count inside).
type MakeSet = fn(&Robot) -> Vec<PlanRequest>;

/// One set's figures on our side: name, median and p90 ms, solved, problems, max violation.
type Row = (String, f64, f64, usize, usize, f64);

/// Per set with the collision term: its name and each problem's solved plan's knots.
type SetKnots = (String, Vec<Option<Knots>>);

/// Solves every set on our side with `solver` for the subproblems: the rows, and per set with
/// the collision term the solved plans' knots (for the dense check).
fn solve_ours(
    sets: &[(&str, &Robot, Vec<PlanRequest>)],
    repeat: usize,
    detail: bool,
    solver: SubproblemSolver,
) -> (Vec<Row>, Vec<SetKnots>) {
    let mut ours = Vec::new();
    let mut our_knots = Vec::new();
    for (name, robot, probs) in sets {
        let mut knots = Vec::new();
        let _ = plan_with(robot, &probs[0], &Instant::now(), solver);
        let (mut times, mut ok, mut viol) = (Vec::new(), 0, 0.0f64);
        let infeasible_set = *name == "unreachable";
        for (i, p) in probs.iter().enumerate() {
            let mut ms = f64::INFINITY;
            let mut r = None;
            for _ in 0..repeat.max(1) {
                let t0 = Instant::now();
                r = Some(plan_with(robot, p, &t0, solver).unwrap());
                ms = ms.min(t0.elapsed().as_secs_f64() * 1e3);
            }
            let r = r.unwrap();
            times.push(ms);
            knots.push(r.status.is_solved().then(|| r.q.clone()));
            if detail {
                eprintln!(
                    "{name} {i:2}: {ms:8.2} ms status {} starts {} QPs {} raises {} cost {:.6}",
                    r.status.code(),
                    r.report.starts,
                    r.report.qp_solves,
                    r.report.penalty_raises,
                    r.report.cost
                );
            }
            if infeasible_set {
                if matches!(r.status, Status::Infeasible { .. }) {
                    ok += 1;
                }
                continue;
            }
            if r.status.is_solved() {
                ok += 1;
            }
            viol = viol
                .max(r.report.max_position_m)
                .max(r.report.max_rotation_rad);
        }
        let (med, p90) = stats(times);
        ours.push((name.to_string(), med, p90, ok, probs.len(), viol));
        if probs.iter().any(|p| p.collision.is_some()) {
            our_knots.push((name.to_string(), knots));
        }
    }
    (ours, our_knots)
}

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    let at = |p: f64| t[((t.len() as f64 - 1.0) * p).round() as usize];
    (at(0.5), at(0.9))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let (ours_only, detail) = (flag("--ours-only"), flag("--detail"));
    // Skips the second solve of our side with Clarabel subproblems.
    let no_clarabel_peer = flag("--no-clarabel-peer");
    let repeat: usize = args
        .iter()
        .position(|a| a == "--repeat")
        .and_then(|i| args.get(i + 1))
        .map_or(1, |n| n.parse().expect("--repeat N"));
    let only: Option<Vec<String>> = args.iter().position(|a| a == "--sets").map(|i| {
        args.get(i + 1)
            .expect("--sets a,b")
            .split(',')
            .map(String::from)
            .collect()
    });
    let out = args
        .iter()
        .enumerate()
        .find(|(i, a)| {
            !a.starts_with("--")
                && (*i == 0 || !["--repeat", "--sets"].contains(&args[i - 1].as_str()))
        })
        .map(|(_, a)| a)
        .cloned()
        .unwrap_or_else(|| "target/planner-bench".into());
    std::fs::create_dir_all(&out).unwrap();
    let iiwa = Robot::load("iiwa14").unwrap();
    let atlas = Robot::load("atlas").unwrap();
    let all: Vec<(&str, &Robot, MakeSet)> = vec![
        ("pose_ik", &iiwa, |r| {
            problem_sets::pose_targets(r, 30, &mut seeded_rng(101)).unwrap()
        }),
        ("axis_ik", &iiwa, |r| {
            problem_sets::axis_targets(r, 30, &mut seeded_rng(102)).unwrap()
        }),
        ("line_8_knots", &iiwa, |r| {
            problem_sets::line_segments(r, 10, &mut seeded_rng(103)).unwrap()
        }),
        ("atlas_com_ik", &atlas, |r| {
            problem_sets::atlas_hand_targets(r, 10, &mut seeded_rng(104)).unwrap()
        }),
        ("unreachable", &iiwa, |r| {
            problem_sets::unreachable_targets(r, 10, &mut seeded_rng(105)).unwrap()
        }),
        ("obstacle", &iiwa, |r| {
            problem_sets::obstacle_reaches(r, 10, &mut seeded_rng(106)).unwrap()
        }),
    ];
    if let Some(only) = &only {
        for n in only {
            assert!(
                all.iter().any(|(s, _, _)| s == n),
                "--sets: no set {n} (sets: {})",
                all.iter()
                    .map(|(s, _, _)| *s)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    // Only the chosen sets are generated and written, so the Drake peer solves the same ones.
    let sets: Vec<(&str, &Robot, Vec<PlanRequest>)> = all
        .into_iter()
        .filter(|(n, _, _)| only.as_ref().is_none_or(|o| o.iter().any(|s| s == n)))
        .map(|(n, r, make)| (n, r, make(r)))
        .collect();
    let json = serde_json::json!({
        "sets": sets.iter().map(|(n, r, p)| {
            let mut set = serde_json::json!({
                "name": n, "robot": r.name, "urdf": r.urdf_path, "problems": p,
                "expect_infeasible": *n == "unreachable",
            });
            if p.iter().any(|q| q.collision.is_some()) {
                set["collision_geometry"] = problem_sets::collision_geometry_json(r);
            }
            if let Some(b) = p.first().and_then(|q| q.balance.as_ref().map(|b| (q, b))) {
                // Every problem of a balance set starts at the same posture (the nominal).
                assert!(p.iter().all(|q| q.start == b.0.start));
                set["balance"] = problem_sets::balance_json(r, &b.0.start, b.1.margin_m).unwrap();
            }
            set
        }).collect::<Vec<_>>()
    });
    let path = format!("{out}/problems.json");
    std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
    // Ours: per set, one warm-up solve, then each problem `repeat` times; with the default
    // subproblem solver, then with Clarabel for every subproblem (the same run's peer of the
    // active-set subproblems).
    let (ours, our_knots) = solve_ours(&sets, repeat, detail, SubproblemSolver::Auto);
    let (clarabel, _) = if no_clarabel_peer {
        (Vec::new(), Vec::new())
    } else {
        solve_ours(&sets, repeat, false, SubproblemSolver::Clarabel)
    };
    let py = std::path::Path::new(".venv/bin/python");
    let drake: serde_json::Value = if ours_only {
        serde_json::Value::Null
    } else if py.exists() {
        let o = std::process::Command::new(py)
            .args(["tools/bench/planner_drake.py", &path, &repeat.to_string()])
            .output()
            .expect("run planner_drake.py");
        if !o.status.success() {
            eprintln!("drake peer failed: {}", String::from_utf8_lossy(&o.stderr));
        }
        serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null)
    } else {
        eprintln!("no .venv: Drake columns skipped");
        serde_json::Value::Null
    };
    println!("| set | ours median ms | ours p90 ms | ours solved | ours max viol | solver | Drake median ms | Drake p90 ms | Drake solved | Drake max viol | Drake/ours median | Drake/ours p90 |");
    println!("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|");
    for (name, med, p90, ok, n, viol) in &ours {
        for solver in ["snopt", "ipopt"] {
            let d = &drake[name.as_str()][solver];
            if d.is_null() {
                println!("| {name} | {med:.2} | {p90:.2} | {ok}/{n} | {viol:.1e} | {solver} | - | - | - | - | - | - |");
                continue;
            }
            let dm = d["median_ms"].as_f64().unwrap_or(f64::NAN);
            let dp = d["p90_ms"].as_f64().unwrap_or(f64::NAN);
            println!(
                "| {name} | {med:.2} | {p90:.2} | {ok}/{n} | {viol:.1e} | {solver} | {dm:.2} | {dp:.2} | {}/{n} | {:.1e} | {:.2} | {:.2} |",
                d["solved"].as_u64().unwrap_or(0),
                d["max_violation"].as_f64().unwrap_or(f64::NAN),
                dm / med,
                dp / p90
            );
        }
    }
    if !clarabel.is_empty() {
        println!();
        println!("Our subproblems: the default (dense active set up to {DENSE_MAX_COLUMNS} columns, else Clarabel) against Clarabel for every subproblem, same run:");
        println!("| set | default median ms | default p90 ms | default solved | Clarabel median ms | Clarabel p90 ms | Clarabel solved | Clarabel max viol | Clarabel/default median | Clarabel/default p90 |");
        println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for ((name, med, p90, ok, n, _), (_, cm, cp, cok, _, cv)) in ours.iter().zip(&clarabel) {
            println!(
                "| {name} | {med:.2} | {p90:.2} | {ok}/{n} | {cm:.2} | {cp:.2} | {cok}/{n} | {cv:.1e} | {:.2} | {:.2} |",
                cm / med,
                cp / p90
            );
        }
        println!();
    }
    for (name, knots) in &our_knots {
        let (robot, probs) = sets
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, r, p)| (*r, p))
            .unwrap();
        let margin = problem_sets::OBSTACLE_MARGIN_M;
        let clearance = |i: usize, q: &[Vec<f64>]| {
            let c = probs[i].collision.as_ref().unwrap();
            problem_sets::motion_clearance(robot, q, &c.objects, c.self_collision, 32).unwrap()
        };
        // Per solver: its solved motions, how many keep the margin along the dense check (within
        // 0.1 mm), how many touch the cube or the robot itself, and the smallest clearance.
        let summary = |sols: &mut dyn Iterator<Item = (usize, Vec<Vec<f64>>)>| {
            let c: Vec<(f64, String)> = sols.map(|(i, q)| clearance(i, &q)).collect();
            let keep = c.iter().filter(|(d, _)| *d >= margin - 1e-4).count();
            let touch = c.iter().filter(|(d, _)| *d < 0.0).count();
            c.iter().min_by(|a, b| a.0.total_cmp(&b.0)).map_or(
                "no solved motion".to_string(),
                |(d, pair)| {
                    format!(
                        "{keep}/{} keep the margin, {touch} touch, smallest {:.1} mm ({pair})",
                        c.len(),
                        d * 1e3
                    )
                },
            )
        };
        let mut line = format!(
            "{name}, dense check of the solved motions (32 configurations per segment, margin {:.0} mm): ours {}",
            margin * 1e3,
            summary(&mut knots.iter().enumerate().filter_map(|(i, q)| q.clone().map(|q| (i, q))))
        );
        for solver in ["snopt", "ipopt"] {
            if let Some(sols) = drake[name.as_str()][solver]["solutions"].as_array() {
                let mut it = sols.iter().enumerate().filter_map(|(i, s)| {
                    (s["success"].as_bool() == Some(true))
                        .then(|| serde_json::from_value(s["q"].clone()).ok())
                        .flatten()
                        .map(|q| (i, q))
                });
                line += &format!("; {solver} {}", summary(&mut it));
            }
        }
        // How many of the problems the term has to change: the plan without it near the cube.
        let near = probs
            .iter()
            .enumerate()
            .filter(|(i, p)| {
                let mut free = (*p).clone();
                free.collision = None;
                let r = plan(robot, &free, &Instant::now()).unwrap();
                r.status.is_solved() && clearance(*i, &r.q).0 < margin
            })
            .count();
        println!(
            "{line}; plans without the term within the margin: {near}/{}",
            probs.len()
        );
    }
}
