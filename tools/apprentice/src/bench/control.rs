//! `apprentice bench control`: the reactive controller's tick (apprentice-control) in a closed
//! loop at 200 Hz on iiwa14 and on dual_arm (14 arm joints, two path-progress variables), and the
//! same QPs (exported matrices of every `--every`-th tick) solved by Python peers in the same run:
//! qpsolvers with OSQP and with proxqp, and proxsuite's dense ProxQP called directly.
//!
//! Ours runs twice per robot, on each QP backend (`[solver] backend`): the dense active-set
//! solver (the default) and Clarabel. Timed for ours: the whole tick (forward kinematics,
//! Jacobians, task functions, the solve) and the solve alone; for the peers: one solve call per
//! problem (`--repeat` times each) on the active-set run's exported QPs. Each exported QP is also
//! solved by Clarabel afresh in Rust: the active-set solution and each peer's are compared with
//! that (infinity norm).
//! The scenario: the tool follows a two-segment path (trapezoidal progress) with its orientation
//! held, compliant translation, a workspace box, a TSR box around the path and an axis-lock cone,
//! joint position and velocity limits; a scripted 5 N push along the path for 0.5 s.
//! The peers have no second-order cones, so the scenario has no line tube.

use anyhow::{bail, Context};
use apprentice_control::{Backend, Controller, Outcome, QpSnapshot, TaskConfig};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct ControlArgs {
    /// Ticks per robot (200 Hz simulated).
    #[arg(long, default_value_t = 2000)]
    ticks: usize,
    /// Export every N-th tick's QP to the peers.
    #[arg(long, default_value_t = 10)]
    every: usize,
    /// Solves per exported QP for each peer.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Peers' absolute tolerance (Clarabel keeps its 1e-8: see services/control/README.md).
    #[arg(long, default_value_t = 1e-6)]
    eps: f64,
    /// Python virtualenv with qpsolvers, osqp and proxsuite (tools/python/requirements-bench.txt).
    #[arg(long)]
    venv: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Deserialize)]
struct PeerRun {
    times_s: Vec<f64>,
    /// Against Clarabel's solution of the same QP.
    max_abs_diff: f64,
    /// Against the active-set backend's.
    max_abs_diff_ours: f64,
    failed: usize,
}

/// The agreement every solution is held to (the peers run at 1e-6).
const BAR: f64 = 5e-5;

#[derive(Deserialize)]
struct Peer {
    qpsolvers: String,
    osqp: String,
    proxsuite: String,
    qpsolvers_osqp: PeerRun,
    qpsolvers_proxqp: PeerRun,
    proxqp_dense: PeerRun,
}

fn pct(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (s.len() - 1) as f64).round() as usize;
    s[i.min(s.len() - 1)]
}

fn v3(v: Vector3<f64>) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// The task block for one effector starting at tool pose (`p`, `r`).
fn effector_task(
    name: &str,
    p: Vector3<f64>,
    r: &apprentice_robot::nalgebra::Matrix3<f64>,
    sign: f64,
) -> String {
    let p1 = p + Vector3::new(0.0, sign * 0.12, 0.0);
    let p2 = p1 + Vector3::new(0.0, 0.0, -0.08);
    let x = r.column(0).into_owned();
    format!(
        r#"
[[path]]
effector = "{name}"
waypoints = [{}, {}, {}]
max_speed_mps = 0.08
max_accel_mps2 = 0.4
force_gain_mps_per_n = 0.005
[[orientation]]
effector = "{name}"
[[admittance]]
effector = "{name}"
directions = []
force_n = []
gain_mps_per_n = 0.001
compliance_mps_per_n = 0.002
compliance_weight = 1.0
[[workspace]]
effector = "{name}"
min = [{}, {}, {}]
max = [{}, {}, {}]
[[tsr]]
effector = "{name}"
[tsr.constraint]
origin = {{ position = {}, orientation = {{ w = 1.0, x = 0.0, y = 0.0, z = 0.0 }} }}
ee_offset = {{ position = [0.0, 0.0, 0.0], orientation = {{ w = 1.0, x = 0.0, y = 0.0, z = 0.0 }} }}
position_bounds_m = [[-0.03, 0.03], [-0.2, 0.2], [-0.15, 0.05]]
rpy_bounds_rad = [[-3.141592653589793, 3.141592653589793], [-3.141592653589793, 3.141592653589793], [-3.141592653589793, 3.141592653589793]]
[[axis_lock]]
effector = "{name}"
[axis_lock.constraint]
effector_axis = [1.0, 0.0, 0.0]
frame_axis = {}
relation = "parallel"
tolerance_rad = 0.2
"#,
        v3(p),
        v3(p1),
        v3(p2),
        p.x - 0.3,
        p.y - 0.3,
        p.z - 0.2,
        p.x + 0.3,
        p.y + 0.3,
        p.z + 0.3,
        v3(p),
        v3(x),
    )
}

struct Run {
    robot: String,
    dofs: usize,
    size: (usize, usize, usize, usize),
    tick_s: Vec<f64>,
    solve_s: Vec<f64>,
    iterations: Vec<u32>,
    setups: u32,
    snapshots: Vec<QpSnapshot>,
    path_end_m: f64,
}

/// Both backends' runs on one robot, and the exported QPs' Clarabel solutions.
struct Pair {
    active: Run,
    clarabel: Run,
    /// Clarabel's solution of each of `active.snapshots`.
    reference: Vec<Vec<f64>>,
    /// max |x_active - x_Clarabel| over them.
    active_diff: f64,
}

fn run_pair(name: &str, effectors: &[&str], joints: &str, a: &ControlArgs) -> anyhow::Result<Pair> {
    let active = run_robot(name, effectors, joints, a, "active_set")?;
    let clarabel = run_robot(name, effectors, joints, a, "clarabel")?;
    let mut reference = Vec::new();
    let mut active_diff = 0.0f64;
    for (k, s) in active.snapshots.iter().enumerate() {
        let x = s
            .solve(Backend::Clarabel)
            .map_err(|e| anyhow::anyhow!("{name}: Clarabel on exported QP {k}: {e}"))?;
        for (u, v) in x.iter().zip(&s.x) {
            active_diff = active_diff.max((u - v).abs());
        }
        reference.push(x);
    }
    Ok(Pair {
        active,
        clarabel,
        reference,
        active_diff,
    })
}

fn run_robot(
    name: &str,
    effectors: &[&str],
    joints: &str,
    a: &ControlArgs,
    backend: &str,
) -> anyhow::Result<Run> {
    let robot = Robot::load(name)?;
    let mut q = robot.nominal.clone();
    let mut state = robot.model.new_state();
    robot.model.forward_kinematics(&q, &mut state)?;
    let mut toml = format!(
        "[solver]\nbackend = \"{backend}\"\n[limits]\njoints = {joints}\nforce_limit_n = 60.0\n"
    );
    let mut ends = Vec::new();
    for (k, e) in effectors.iter().enumerate() {
        let f = robot
            .end_effector(e)
            .with_context(|| format!("{name} has no effector {e}"))?
            .frame;
        let pose = state.pose(f)?;
        let sign = if k == 0 { 1.0 } else { -1.0 };
        toml += &effector_task(e, pose.translation, &pose.rotation, sign);
        ends.push((f, pose.translation + Vector3::new(0.0, sign * 0.12, -0.08)));
    }
    let task = TaskConfig::from_toml_str(&toml).context("bench task")?;
    let mut ctl = Controller::new(&robot, task)?;
    let dt = 0.005;
    let mut run = Run {
        robot: name.to_string(),
        dofs: ctl.active_dofs().len(),
        size: (0, 0, 0, 0),
        tick_s: Vec::with_capacity(a.ticks),
        solve_s: Vec::with_capacity(a.ticks),
        iterations: Vec::with_capacity(a.ticks),
        setups: 0,
        snapshots: Vec::new(),
        path_end_m: 0.0,
    };
    for k in 0..a.ticks {
        // A 5 N push against the first path's motion from 1.0 s to 1.5 s.
        let push = if (200..300).contains(&k) { -5.0 } else { 0.0 };
        ctl.inputs.wrench[0] = [0.0, push, 0.0, 0.0, 0.0, 0.0];
        let t0 = Instant::now();
        let out = ctl.tick(&q, dt)?;
        run.tick_s.push(t0.elapsed().as_secs_f64());
        if out != Outcome::Move {
            bail!("{name}: tick {k} stopped: {out:?}");
        }
        let rep = ctl.report();
        run.solve_s.push(rep.solve_time_s);
        run.iterations.push(rep.iterations);
        run.setups = rep.solver_setups;
        for (qi, v) in q.iter_mut().zip(&rep.qdot) {
            *qi += v * dt;
        }
        if a.every > 0 && k % a.every == 0 {
            run.snapshots.push(ctl.snapshot());
        }
    }
    run.size = ctl.qp_size();
    robot.model.forward_kinematics(&q, &mut state)?;
    for (f, end) in ends {
        run.path_end_m = run
            .path_end_m
            .max((state.pose(f)?.translation - end).norm());
    }
    Ok(run)
}

pub fn run(a: ControlArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.ticks >= 1 && a.every >= 1 && a.repeat >= 1,
        "--ticks, --every and --repeat must be >= 1"
    );
    let root = super::lcm::repo_root()
        .context("cannot find the checkout (tools/bench/control_qp.py); run from it")?;
    let pairs = [
        run_pair("iiwa14", &["flange"], "[\"arm\"]", &a)?,
        run_pair(
            "dual_arm",
            &["left", "right"],
            "[\"left_arm\", \"right_arm\"]",
            &a,
        )?,
    ];
    let peer = super::PythonPeer::new(
        &root,
        a.venv.as_deref(),
        "control_qp.py",
        "qpsolvers, osqp and proxsuite",
    )?;
    let mut results = Vec::new();
    for pr in &pairs {
        let r = &pr.active;
        let problems: Vec<_> = r
            .snapshots
            .iter()
            .zip(&pr.reference)
            .map(|(s, x)| {
                serde_json::json!({"n": s.n, "p_diag": s.p_diag, "a_eq": s.a_eq, "b_eq": s.b_eq,
                                   "g": s.g, "h": s.h, "x": x, "x_ours": s.x})
            })
            .collect();
        let job = serde_json::json!({"repeat": a.repeat, "eps": a.eps, "problems": problems});
        let p: Peer = peer.run(&format!("control-{}", r.robot), &job)?;
        results.push(p);
    }

    if a.json {
        let v: Vec<_> = pairs
            .iter()
            .zip(&results)
            .map(|(pair, p)| {
                let r = &pair.active;
                let c = &pair.clarabel;
                let peer = |name: &str, pr: &PeerRun| {
                    serde_json::json!({"peer": name, "p50_s": pct(&pr.times_s, 50.0),
                        "p99_s": pct(&pr.times_s, 99.0), "max_abs_diff": pr.max_abs_diff,
                        "max_abs_diff_active_set": pr.max_abs_diff_ours, "failed": pr.failed})
                };
                serde_json::json!({
                    "robot": r.robot, "joints": r.dofs, "variables": r.size.0,
                    "eq_rows": r.size.1, "ineq_rows": r.size.2, "ticks": r.tick_s.len(),
                    "tick_p50_s": pct(&r.tick_s, 50.0), "tick_p99_s": pct(&r.tick_s, 99.0),
                    "tick_max_s": pct(&r.tick_s, 100.0),
                    "solve_p50_s": pct(&r.solve_s, 50.0), "solve_p99_s": pct(&r.solve_s, 99.0),
                    "iterations_p50": pct(&r.iterations.iter().map(|&i| f64::from(i)).collect::<Vec<_>>(), 50.0),
                    "path_end_error_m": r.path_end_m, "solver_setups": r.setups,
                    "exported": r.snapshots.len(),
                    "active_set_max_abs_diff": pair.active_diff,
                    "clarabel": {"tick_p50_s": pct(&c.tick_s, 50.0), "tick_p99_s": pct(&c.tick_s, 99.0),
                        "tick_max_s": pct(&c.tick_s, 100.0),
                        "solve_p50_s": pct(&c.solve_s, 50.0), "solve_p99_s": pct(&c.solve_s, 99.0),
                        "iterations_p50": pct(&c.iterations.iter().map(|&i| f64::from(i)).collect::<Vec<_>>(), 50.0),
                        "path_end_error_m": c.path_end_m, "solver_setups": c.setups},
                    "qpsolvers": p.qpsolvers, "osqp": p.osqp, "proxsuite": p.proxsuite,
                    "peers": [peer("qpsolvers+osqp", &p.qpsolvers_osqp),
                              peer("qpsolvers+proxqp", &p.qpsolvers_proxqp),
                              peer("proxqp dense", &p.proxqp_dense)],
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"eps": a.eps, "repeat": a.repeat, "runs": v})
        );
        return Ok(());
    }
    let us = |s: f64| format!("{:.1} us", s * 1e6);
    if let Some(p) = results.first() {
        println!(
            "controller tick, 200 Hz closed loop, {} ticks per robot and backend; peers on every \
             {}-th tick's QP of the active-set run x {} (qpsolvers {}, osqp {}, proxsuite {}; eps {:e}); \
             Clarabel 0.11.1: tolerances 1e-8, iterative refinement off; active set: Goldfarb-Idnani, \
             warm started, slacks eliminated",
            a.ticks, a.every, a.repeat, p.qpsolvers, p.osqp, p.proxsuite, a.eps
        );
    }
    let head = [
        "robot",
        "joints",
        "vars/eq/ineq",
        "",
        "p50",
        "p99",
        "AS p50 r",
        "AS p99 r",
        "Cl p50 r",
        "Cl p99 r",
        "|dx| Cl",
        "|dx| AS",
    ];
    println!(
        "{:<9} {:>6} {:>13} {:<27} {:>10} {:>10} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        head[0],
        head[1],
        head[2],
        head[3],
        head[4],
        head[5],
        head[6],
        head[7],
        head[8],
        head[9],
        head[10],
        head[11]
    );
    // Worst distances: the peers from the active set, the peers from Clarabel, the active set
    // from Clarabel.
    let (mut peer_as, mut peer_cl, mut as_cl) = (0.0f64, 0.0f64, 0.0f64);
    let mut failed = 0;
    for (pair, p) in pairs.iter().zip(&results) {
        let r = &pair.active;
        let c = &pair.clarabel;
        let size = format!("{}/{}/{}", r.size.0, r.size.1, r.size.2);
        let (a50, a99) = (pct(&r.tick_s, 50.0), pct(&r.tick_s, 99.0));
        let (c50, c99) = (pct(&c.tick_s, 50.0), pct(&c.tick_s, 99.0));
        let ours = |robot: &str, dofs: &str, size: &str, what: &str, v: &[f64], dx: &str| {
            println!(
                "{:<9} {:>6} {:>13} {:<27} {:>10} {:>10} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
                robot,
                dofs,
                size,
                what,
                us(pct(v, 50.0)),
                us(pct(v, 99.0)),
                "",
                "",
                "",
                "",
                dx,
                ""
            );
        };
        as_cl = as_cl.max(pair.active_diff);
        ours(
            &r.robot,
            &r.dofs.to_string(),
            &size,
            "ours AS: whole tick",
            &r.tick_s,
            "",
        );
        ours(
            "",
            "",
            "",
            "ours AS: active-set solve",
            &r.solve_s,
            &format!("{:.1e}", pair.active_diff),
        );
        ours("", "", "", "ours Cl: whole tick", &c.tick_s, "");
        ours("", "", "", "ours Cl: Clarabel solve", &c.solve_s, "");
        for (name, pr) in [
            ("qpsolvers + OSQP", &p.qpsolvers_osqp),
            ("qpsolvers + proxqp", &p.qpsolvers_proxqp),
            ("proxsuite dense (direct)", &p.proxqp_dense),
        ] {
            let (p50, p99) = (pct(&pr.times_s, 50.0), pct(&pr.times_s, 99.0));
            peer_cl = peer_cl.max(pr.max_abs_diff);
            peer_as = peer_as.max(pr.max_abs_diff_ours);
            failed += pr.failed;
            println!(
                "{:<9} {:>6} {:>13} {:<27} {:>10} {:>10} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.1e} {:>8.1e}{}",
                "",
                "",
                "",
                name,
                us(p50),
                us(p99),
                a50 / p50,
                a99 / p99,
                c50 / p50,
                c99 / p99,
                pr.max_abs_diff,
                pr.max_abs_diff_ours,
                if pr.failed > 0 {
                    format!("  ({} failed)", pr.failed)
                } else {
                    String::new()
                }
            );
        }
        let it = |v: &[u32]| pct(&v.iter().map(|&i| f64::from(i)).collect::<Vec<_>>(), 50.0);
        println!(
            "{:<9} tick max {} AS / {} Cl; active-set steps p50 {}, Clarabel iterations p50 {} \
             (solver setups {}); path end error {:.2e} m AS / {:.2e} m Cl; {} QPs exported",
            "",
            us(pct(&r.tick_s, 100.0)),
            us(pct(&c.tick_s, 100.0)),
            it(&r.iterations),
            it(&c.iterations),
            c.setups,
            r.path_end_m,
            c.path_end_m,
            r.snapshots.len()
        );
    }
    println!(
        "AS: the active-set backend (default), Cl: Clarabel. Ratios: our whole tick on that backend / \
         the peer's solve alone (< 1: ours faster). |dx|: max |x - x_Clarabel| and |x - x_active_set| \
         on the same exported QPs (Clarabel solving each afresh)."
    );
    let verdict = |d: f64| if d <= BAR { "within" } else { "NOT within" };
    println!(
        "solutions (bar {BAR:e}): peers - active set {peer_as:.1e} ({}), peers - Clarabel \
         {peer_cl:.1e} ({}), active set - Clarabel {as_cl:.1e} ({}); {failed} peer solves failed",
        verdict(peer_as),
        verdict(peer_cl),
        verdict(as_cl)
    );
    Ok(())
}
