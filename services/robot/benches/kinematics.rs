//! Kinematics benchmark: apprentice-robot against the `k` crate (same process) and Pinocchio
//! (tools/bench/robot_pinocchio.py, run by this binary when `.venv/bin/python` exists), on the
//! same URDFs (robots/iiwa14, robots/atlas).
//!
//! Run: `cargo bench -p apprentice-robot --bench kinematics` (add `-- --quick` for a short run).
//!
//! Per-call times are the best of several rounds over a fixed set of random configurations.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use apprentice_robot::nalgebra::{Matrix3xX, Matrix6xX};
use apprentice_robot::Robot;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CONFIGS: usize = 256;

struct Case {
    robot: &'static str,
    /// Frame whose Jacobian is taken.
    frame: &'static str,
    /// k's name for the joint whose child is `frame` (k's nodes are joints).
    k_end_joint: &'static str,
}

const CASES: [Case; 2] = [
    Case {
        robot: "iiwa14",
        frame: "iiwa_link_ee",
        k_end_joint: "tool0_joint",
    },
    Case {
        robot: "atlas",
        frame: "l_hand_mount",
        k_end_joint: "l_hand_mount_frame",
    },
];

/// Best per-call time in nanoseconds of `f` over `rounds` rounds of `iters` calls.
fn time_ns(rounds: usize, iters: usize, mut f: impl FnMut(usize)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let start = Instant::now();
        for i in 0..iters {
            f(i % CONFIGS);
        }
        best = best.min(start.elapsed().as_nanos() as f64 / iters as f64);
    }
    best
}

#[derive(Clone, Copy)]
struct Figures {
    fk: f64,
    fk_jac: f64,
    com_jac: f64,
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let quick = std::env::args().any(|a| a == "--quick");
    let (rounds, iters) = if quick { (3, 20_000) } else { (7, 200_000) };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut ours = Vec::new();
    let mut peers_k = Vec::new();
    println!(
        "apprentice-robot kinematics benchmark ({rounds} rounds x {iters} calls (atlas: {}), best round)",
        iters / 8
    );
    for case in &CASES {
        let robot = Robot::load(case.robot)?;
        let model = &robot.model;
        let n = model.dof_count();
        // About the same wall time per row for both robots (atlas has ~6x the bodies).
        let iters = if model.frame_count() > 20 {
            iters / 8
        } else {
            iters
        };
        let frame = model.frame_id(case.frame).ok_or("frame missing")?;
        let configs: Vec<Vec<f64>> = (0..CONFIGS)
            .map(|_| {
                model
                    .lower_limits()
                    .iter()
                    .zip(model.upper_limits())
                    .map(|(&lo, &hi)| rng.gen_range(lo.max(-1.0)..=hi.min(1.0)))
                    .collect()
            })
            .collect();

        // apprentice-robot
        let mut state = model.new_state();
        let mut jac = Matrix6xX::zeros(n);
        let mut cjac = Matrix3xX::zeros(n);
        let fk = time_ns(rounds, iters, |i| {
            let _ = model.forward_kinematics(black_box(&configs[i]), &mut state);
            black_box(&state);
        });
        let fk_jac = time_ns(rounds, iters, |i| {
            let _ = model.forward_kinematics(black_box(&configs[i]), &mut state);
            let _ = model.frame_jacobian(&state, frame, &mut jac);
            black_box(&jac);
        });
        let com_jac = time_ns(rounds, iters, |i| {
            let _ = model.forward_kinematics(black_box(&configs[i]), &mut state);
            let c = model.com_jacobian(&mut state, &mut cjac);
            black_box((&cjac, c.ok()));
        });
        ours.push(Figures {
            fk,
            fk_jac,
            com_jac,
        });

        // k: the same URDF; a floating base is not modelled by k (its root stays fixed), so
        // for atlas it has the 30 joint coordinates only.
        let chain = k::Chain::<f64>::from_urdf_file(&robot.urdf_path)?;
        let end = chain.find(case.k_end_joint).ok_or("k: end joint missing")?;
        let arm = k::SerialChain::from_end(end);
        let k_names: Vec<String> = chain.iter_joints().map(|j| j.name.clone()).collect();
        let k_configs: Vec<Vec<f64>> = configs
            .iter()
            .map(|q| {
                k_names
                    .iter()
                    .map(|name| model.dof_index(name).map_or(0.0, |d| q[d]))
                    .collect()
            })
            .collect();
        let fk = time_ns(rounds, iters, |i| {
            chain.set_joint_positions_unchecked(black_box(&k_configs[i]));
            black_box(chain.update_transforms());
        });
        let fk_jac = time_ns(rounds, iters, |i| {
            chain.set_joint_positions_unchecked(black_box(&k_configs[i]));
            black_box(chain.update_transforms());
            black_box(k::jacobian(&arm));
        });
        // k has no centre-of-mass Jacobian; this is its centre of mass (value) for reference.
        let com_jac = time_ns(rounds, iters, |i| {
            chain.set_joint_positions_unchecked(black_box(&k_configs[i]));
            black_box(k::center_of_mass(&chain));
        });
        let kf = Figures {
            fk,
            fk_jac,
            com_jac,
        };
        peers_k.push((kf, chain.dof(), arm.dof()));
    }

    let pin = run_pinocchio(quick);

    for (c, case) in CASES.iter().enumerate() {
        let robot = Robot::load(case.robot)?;
        let (f, (kf, k_dof, k_arm)) = (ours[c], peers_k[c]);
        println!(
            "\n{} ({} coordinates; Jacobian of {}: 6x{}; k: {} joints, arm 6x{})",
            case.robot,
            robot.model.dof_count(),
            case.frame,
            robot.model.dof_count(),
            k_dof,
            k_arm
        );
        println!(
            "  {:<22} {:>12} {:>12} {:>8} {:>16} {:>8}",
            "", "ours (ns)", "k (ns)", "k/ours", "pinocchio (ns)", "pin/ours"
        );
        let p = pin.as_ref().and_then(|v| v.get(case.robot));
        let rows = [
            ("FK all frames", f.fk, kf.fk, p.and_then(|p| p.get("fk"))),
            (
                "FK + frame Jacobian",
                f.fk_jac,
                kf.fk_jac,
                p.and_then(|p| p.get("fk_jac")),
            ),
            (
                "FK + CoM Jacobian",
                f.com_jac,
                kf.com_jac,
                p.and_then(|p| p.get("com_jac")),
            ),
        ];
        for (name, o, k, p) in rows {
            let k_note = if name.contains("CoM") { "*" } else { "" };
            let pin_cell = match p.and_then(|v| v.as_f64()) {
                Some(p) => format!("{p:>16.1} {:>8.2}", p / o),
                None => format!("{:>16} {:>8}", "n/a", "n/a"),
            };
            println!(
                "  {name:<22} {o:>12.1} {:>12} {:>8.2} {pin_cell}",
                format!("{k:.1}{k_note}"),
                k / o
            );
        }
    }
    println!("\n* k has no CoM Jacobian: its figure is FK + centre of mass (value only).");
    match &pin {
        Some(v) => println!(
            "Pinocchio {} via Python: per-call times minus the measured Python call overhead \
             ({:.0} ns per binding call, {} calls per row: see tools/bench/robot_pinocchio.py); \
             raw times: {}",
            v["version"].as_str().unwrap_or("?"),
            v["overhead_ns"].as_f64().unwrap_or(f64::NAN),
            v["calls"].as_str().unwrap_or("?"),
            v["raw"]
        ),
        None => println!(
            "Pinocchio: skipped (needs .venv with `pin`: python3 -m venv .venv && \
             .venv/bin/pip install -r tools/python/requirements-bench.txt)"
        ),
    }
    Ok(())
}

/// Runs the Pinocchio script and returns its JSON, or None (with a note) when unavailable.
fn run_pinocchio(quick: bool) -> Option<serde_json::Value> {
    let root = workspace_root();
    let python = root.join(".venv/bin/python");
    let script = root.join("tools/bench/robot_pinocchio.py");
    if !python.is_file() || !script.is_file() {
        return None;
    }
    let mut cmd = Command::new(&python);
    cmd.arg(&script)
        .arg("--robots-dir")
        .arg(root.join("robots"));
    if quick {
        cmd.arg("--quick");
    }
    let out = match cmd.output() {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            eprintln!(
                "pinocchio script failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            return None;
        }
        Err(e) => {
            eprintln!("cannot run {}: {e}", python.display());
            return None;
        }
    };
    match serde_json::from_slice(&out.stdout) {
        Ok(v) => Some(v),
        Err(e) => {
            eprintln!("pinocchio script printed no JSON: {e}");
            None
        }
    }
}
