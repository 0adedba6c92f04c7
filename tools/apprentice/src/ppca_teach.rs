//! `apprentice ppca teach`: guided kinesthetic teaching in simulation (issue 16). iiwa14 in
//! the simulator (lock step, 200 Hz, the arm's Cartesian impedance of the contact model: 2000
//! N/m), the controller running the model's task with no target and the tool compliant to the
//! measured wrench, so that it yields where the model is soft:
//!
//! - Task: the Table I task file (tool axis held down as in the experiment) with the latent
//!   rows' weight raised to [`TEACH_LATENT_WEIGHT`] (Table I's 1e-4 lets χ absorb any push) and
//!   an `[[admittance]]` with no force direction and every direction compliant
//!   ([`TEACH_COMPLIANCE`] m/s per N, weight [`TEACH_COMPLIANCE_WEIGHT`]). At a held progress the
//!   rows balance where `e_⊥ = w_a c F / (w_p k)` off the path across the model's basis (the
//!   attachment's 100 x 10 /s against 50 x 0.01 m/s per N: 2000 N/m) and where the path itself has
//!   moved by `W χ`, `χ = w_a c Wᵀ F / (w_χ k_χ)`: a compliance `w_a c |W(s)|² / (w_χ k_χ)`
//!   that grows with the model's variance at `s`. That is the variable impedance.
//! - Stiffness: at the section of least and of most variance (largest eigenvalue of
//!   `W(s) W(s)ᵀ` over s in [0.1, 0.9]) the progress is held, a 5 N push along that section's
//!   direction of largest variance across the path (its component along the mean's tangent
//!   removed: along the path the tool moves with the progress) acts for 6 s; the settled deviation gives the force for 1 cm
//!   by proportion, and a second push with that force measures the deviation it really gives
//!   (the force reported: that push x 1 cm / its deviation).
//! - Teaching: the scripted hand pulls the tool along a new demonstration (the generator's, to
//!   a hole drawn after the model's): a spring of [`HAND_STIFFNESS`] (capped at [`HAND_MAX_N`])
//!   to a point that moves along the demonstration's arc length on a trapezoid
//!   ([`HAND_SPEED`], [`HAND_ACCEL`]); the tool moves with the hand's force (the admittance
//!   rows: 0.01 m/s per N, so ~10 N at the hand's pace), the progress follows the tool through
//!   the attachment rows, and across the path the model's impedance resists. The
//!   executed tool path is the new demonstration; the model is refitted from all of them
//!   (`apprentice_ppca::Learner` semantics: every demonstration kept, refit on add).

use crate::ppca_experiment::{self as ex, Cell};
use apprentice_contract::PpcaModel;
use apprentice_control::{Controller, Outcome, TaskConfig};
use apprentice_ppca::{Components, LearnConfig};
use apprentice_robot::nalgebra::{Isometry3, Matrix3, SymmetricEigen, Vector3};
use apprentice_sim::Push;
use rand::Rng;

pub const TEACH_LATENT_WEIGHT: f64 = 0.1;
pub const TEACH_COMPLIANCE: f64 = 0.01;
pub const TEACH_COMPLIANCE_WEIGHT: f64 = 50.0;
pub const PUSH_N: f64 = 5.0;
pub const PUSH_S: f64 = 6.0;
pub const HAND_STIFFNESS: f64 = 1000.0;
pub const HAND_MAX_N: f64 = 40.0;
/// The hand's pace along its demonstration (trapezoid), m/s and m/s².
pub const HAND_SPEED: f64 = 0.1;
pub const HAND_ACCEL: f64 = 0.2;

/// The teaching task for `model` (see the module doc).
pub fn teaching_task(model: PpcaModel) -> anyhow::Result<TaskConfig> {
    let text = format!(
        "{}\n[[admittance]]\neffector = \"flange\"\ndirections = []\nforce_n = []\n\
         gain_mps_per_n = 0.001\ncompliance_mps_per_n = {TEACH_COMPLIANCE}\n\
         compliance_weight = {TEACH_COMPLIANCE_WEIGHT}\n",
        apprentice_control::ppca::TABLE_I_TOML
    );
    let mut t = TaskConfig::from_toml_str(&text)?;
    t.orientation.clear();
    t.axis_lock.push(ex::axis_down());
    t.ppca[0].latent_weight = TEACH_LATENT_WEIGHT;
    t.set_ppca_model(0, model)?;
    Ok(t)
}

/// Largest eigenvalue of `W(s) W(s)ᵀ` and its direction.
fn spread(model: &PpcaModel, s: f64) -> (f64, Vector3<f64>) {
    let w = model.basis_at(s);
    let mut c: Matrix3<f64> = Matrix3::zeros();
    for a in 0..3 {
        for b in 0..3 {
            c[(a, b)] = (0..model.components()).map(|k| w[a][k] * w[b][k]).sum();
        }
    }
    let e: SymmetricEigen<f64, apprentice_robot::nalgebra::U3> = SymmetricEigen::new(c);
    let i = e.eigenvalues.imax();
    (
        e.eigenvalues[i].max(0.0),
        e.eigenvectors.column(i).into_owned(),
    )
}

/// Arc length along `path` at model parameter `u` (points equally spaced in `u`).
fn arc_at(path: &[[f64; 3]], u: f64) -> f64 {
    let x = u.clamp(0.0, 1.0) * (path.len() - 1) as f64;
    let mut arc = 0.0;
    for k in 0..path.len() - 1 {
        let d = Vector3::from(path[k + 1]) - Vector3::from(path[k]);
        if (k + 1) as f64 <= x {
            arc += d.norm();
        } else {
            arc += d.norm() * (x - k as f64).max(0.0);
            break;
        }
    }
    arc
}

fn wrench(cell: &Cell) -> [f64; 6] {
    match cell.sim.wrench("flange") {
        Some(w) => [
            w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z,
        ],
        None => [0.0; 6],
    }
}

fn flange(cell: &Cell) -> anyhow::Result<Vector3<f64>> {
    Ok(cell
        .sim
        .effector_pose("flange")
        .ok_or_else(|| anyhow::anyhow!("iiwa14 has no flange"))?
        .translation
        .vector)
}

/// One tick: the controller at the measured joints and wrench, its velocities integrated into
/// the commanded setpoint `cmd`, one simulator step.
fn tick(cell: &mut Cell, ctl: &mut Controller, cmd: &mut [f64]) -> anyhow::Result<()> {
    let q = cell.sim.q().to_vec();
    ctl.inputs.wrench[0] = wrench(cell);
    if let Outcome::Stop(s) = ctl.tick(&q, ex::DT)? {
        anyhow::bail!("teaching stopped: {s:?}");
    }
    for (c, v) in cmd.iter_mut().zip(&ctl.report().qdot) {
        *c += v * ex::DT;
    }
    cell.sim.command_joints(&ex::command(&cell.robot, cmd))?;
    cell.sim.step(ex::DT_US)?;
    Ok(())
}

/// The stiffness the hand meets at one section.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Section {
    /// Model parameter.
    pub s: f64,
    /// Standard deviation of the model (`W Wᵀ`) along the push direction, m.
    pub sd_m: f64,
    pub direction: [f64; 3],
    /// Settled deviation under the first, 5 N push, m.
    pub deviation_5n_m: f64,
    /// The second push (5 N x 1 cm / that deviation), N, and its settled deviation, m.
    pub push_n: f64,
    pub deviation_m: f64,
    /// How much the second deviation still changed over the push's last second, m.
    pub change_last_s_m: f64,
    /// The force that deviates the tool 1 cm there: push x 1 cm / deviation, N.
    pub force_per_cm_n: f64,
}

/// The settled deviation (m) along `dir` under a `push_n` push at held progress `s`, and how
/// much it still changed over the last second.
fn deviation(
    model: &PpcaModel,
    s: f64,
    dir: Vector3<f64>,
    push_n: f64,
) -> anyhow::Result<(f64, f64)> {
    let start = model.eval(s, &[]);
    let mut cell = Cell::new([start[0], start[1], start[2]])?;
    cell.sim
        .set_object_pose("plate", Isometry3::translation(0.0, 0.0, -2.0));
    let mut ctl = Controller::new(&cell.robot, teaching_task(model.clone())?)?;
    let pi = ctl
        .ppca_path_index(0)
        .ok_or_else(|| anyhow::anyhow!("no ppca path"))?;
    let mut cmd = cell.q0.clone();
    let hold = |ctl: &mut Controller| {
        if let Some(path) = ctl.ppca_path(0) {
            ctl.set_progress(pi, arc_at(&path, s));
        }
    };
    // Settle on the path, then push.
    for _ in 0..200 {
        hold(&mut ctl);
        tick(&mut cell, &mut ctl, &mut cmd)?;
    }
    let p0 = flange(&cell)?;
    cell.sim.reset(None, false, "teach-push")?;
    cell.sim.add_push(Push {
        effector: "flange".into(),
        force: dir * push_n,
        start_s: 0.0,
        duration_s: PUSH_S + 1.0,
    })?;
    let ticks = (PUSH_S / ex::DT).round() as usize;
    let mut before_last = 0.0;
    for k in 0..ticks {
        hold(&mut ctl);
        tick(&mut cell, &mut ctl, &mut cmd)?;
        if k + 1 == ticks - 200 {
            before_last = (flange(&cell)? - p0).dot(&dir);
        }
    }
    let dev = (flange(&cell)? - p0).dot(&dir);
    Ok((dev, dev - before_last))
}

/// The stiffness at section `s`: a 5 N push gives the force for 1 cm by proportion; a second
/// push with that force measures the deviation it really gives.
fn section(model: &PpcaModel, s: f64) -> anyhow::Result<Section> {
    let (_, widest) = spread(model, s);
    let d = model.ds(s, &[]);
    let t = Vector3::new(d[0], d[1], d[2]).normalize();
    let dir = (widest - t * t.dot(&widest)).normalize();
    // The model's variance along the push direction: |W(s)ᵀ dir|².
    let w = model.basis_at(s);
    let var: f64 = (0..model.components())
        .map(|k| (0..3).map(|a| w[a][k] * dir[a]).sum::<f64>().powi(2))
        .sum();
    let (dev5, _) = deviation(model, s, dir, PUSH_N)?;
    let push = PUSH_N * 0.01 / dev5;
    let (dev, change) = deviation(model, s, dir, push)?;
    Ok(Section {
        s,
        sd_m: var.sqrt(),
        direction: [dir.x, dir.y, dir.z],
        deviation_5n_m: dev5,
        push_n: push,
        deviation_m: dev,
        change_last_s_m: change,
        force_per_cm_n: push * 0.01 / dev,
    })
}

/// What guided teaching did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Teach {
    pub low: Section,
    pub high: Section,
    /// The new demonstration's hole.
    pub hole: [f64; 2],
    /// RMS distance (over 100 points by arc length) of the recorded path to the hand's
    /// demonstration and to the model's mean.
    pub rms_to_hand_m: f64,
    pub rms_to_mean_m: f64,
    /// The recorded path's end from the new hole (table height), m.
    pub end_to_hole_m: f64,
    pub max_hand_force_n: f64,
    pub recorded_points: usize,
    pub seconds: f64,
    #[serde(skip)]
    pub before: PpcaModel,
    #[serde(skip)]
    pub after: PpcaModel,
    #[serde(skip)]
    pub recorded: Vec<Vec<f64>>,
}

fn rms(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum::<f64>())
        .sum();
    (s / a.len() as f64).sqrt()
}

/// The model from the seed's first `n` demonstrations, its two sections, one taught
/// demonstration and the refit.
pub fn run(n: usize, seed: u64) -> anyhow::Result<Teach> {
    let (_, mut demos, mut rng) = ex::scenario(seed, n);
    let cfg = LearnConfig {
        components: Components::ExplainedVariance(0.99),
        ..Default::default()
    };
    let before = apprentice_ppca::learn(&format!("transfer-{n}"), &demos, &cfg)?;
    let grid: Vec<f64> = (10..=90).map(|k| k as f64 / 100.0).collect();
    let var = |s: &f64| spread(&before, *s).0;
    let s_low = *grid
        .iter()
        .min_by(|a, b| var(a).total_cmp(&var(b)))
        .unwrap_or(&0.1);
    let s_high = *grid
        .iter()
        .max_by(|a, b| var(a).total_cmp(&var(b)))
        .unwrap_or(&0.5);
    let low = section(&before, s_low)?;
    let high = section(&before, s_high)?;

    // The hand's demonstration: the generator's, to a new hole.
    let hole = [
        rng.gen_range(ex::RECT.0[0]..ex::RECT.0[1]),
        rng.gen_range(ex::RECT.1[0]..ex::RECT.1[1]),
    ];
    let hand_demo = ex::demonstration(&mut rng, hole);
    let hand = apprentice_ppca::resample::by_arc_length(&hand_demo, 200)
        .ok_or_else(|| anyhow::anyhow!("the hand's demonstration has no length"))?;
    // The hand's demonstration by arc length (200 points, equally spaced).
    let at = |u: f64| -> Vector3<f64> {
        let x = u.clamp(0.0, 1.0) * (hand.len() - 1) as f64;
        let i = (x.floor() as usize).min(hand.len() - 2);
        let t = x - i as f64;
        let a = Vector3::new(hand[i][0], hand[i][1], hand[i][2]);
        let b = Vector3::new(hand[i + 1][0], hand[i + 1][1], hand[i + 1][2]);
        a + (b - a) * t
    };
    let start = before.eval(0.0, &[]);
    let mut cell = Cell::new([start[0], start[1], start[2]])?;
    cell.sim
        .set_object_pose("plate", Isometry3::translation(0.0, 0.0, -2.0));
    let mut ctl = Controller::new(&cell.robot, teaching_task(before.clone())?)?;
    let mut cmd = cell.q0.clone();
    let mut recorded = vec![start.clone()];
    let mut max_hand: f64 = 0.0;
    let mut ticks = 0;
    // The hand's point along its demonstration: a trapezoid over its arc length.
    let hand_len = arc_at(
        &hand.iter().map(|p| [p[0], p[1], p[2]]).collect::<Vec<_>>(),
        1.0,
    );
    let (mut a, mut v) = (0.0f64, 0.0f64);
    let mut after_end = 0;
    for _ in 0..8000 {
        let brake = (2.0 * HAND_ACCEL * (hand_len - a).max(0.0)).sqrt();
        v = (v + HAND_ACCEL * ex::DT).min(HAND_SPEED).min(brake);
        a = (a + v * ex::DT).min(hand_len);
        let p = flange(&cell)?;
        let mut f = (at(a / hand_len) - p) * HAND_STIFFNESS;
        if f.norm() > HAND_MAX_N {
            f *= HAND_MAX_N / f.norm();
        }
        max_hand = max_hand.max(f.norm());
        cell.sim.clear_pushes();
        let now = (cell.sim.utime() as f64) * 1e-6;
        cell.sim.add_push(Push {
            effector: "flange".into(),
            force: f,
            start_s: now,
            duration_s: ex::DT * 1.5,
        })?;
        tick(&mut cell, &mut ctl, &mut cmd)?;
        ticks += 1;
        let p = flange(&cell)?;
        recorded.push(vec![p.x, p.y, p.z]);
        // The hand at its end and then held there for 1.5 s.
        if a >= hand_len {
            after_end += 1;
            if after_end >= 300 {
                break;
            }
        }
    }
    let n_rs = 100;
    let rec_rs = apprentice_ppca::resample::by_arc_length(&recorded, n_rs)
        .ok_or_else(|| anyhow::anyhow!("the recorded path has no length"))?;
    let hand_rs = apprentice_ppca::resample::by_arc_length(&hand_demo, n_rs)
        .ok_or_else(|| anyhow::anyhow!("the hand's demonstration has no length"))?;
    let before_mean: Vec<Vec<f64>> = before.mean_points().map(<[f64]>::to_vec).collect();
    let mean_rs = apprentice_ppca::resample::by_arc_length(&before_mean, n_rs)
        .ok_or_else(|| anyhow::anyhow!("the model's mean has no length"))?;
    let end = recorded.last().cloned().unwrap_or_default();
    demos.push(recorded.clone());
    let after = apprentice_ppca::learn(&format!("transfer-{n}+taught"), &demos, &cfg)?;
    Ok(Teach {
        low,
        high,
        hole,
        rms_to_hand_m: rms(&rec_rs, &hand_rs),
        rms_to_mean_m: rms(&rec_rs, &mean_rs),
        end_to_hole_m: ((end[0] - hole[0]).powi(2)
            + (end[1] - hole[1]).powi(2)
            + (end[2] - ex::TABLE_Z).powi(2))
        .sqrt(),
        max_hand_force_n: max_hand,
        recorded_points: recorded.len(),
        seconds: ticks as f64 * ex::DT,
        before,
        after,
        recorded,
    })
}
