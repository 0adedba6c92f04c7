//! PPCA models inside the QP (`[[ppca]]`, the default task file of Table I): χ̇ are feature
//! variables beside q̇ and ṡ. iiwa14 at 200 Hz with its real kinematics; every joint limit and
//! the workspace box checked on every tick. Each task function converges: the path's end to the
//! target (first order, τ = 0.125 s), the tool onto f(s, χ), the progress to the end, χ to zero
//! without a target; χ stays at zero when the target is the demonstrated mean's end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::PpcaModel;
use apprentice_control::ppca::{default_task, TABLE_I_TOML};
use apprentice_control::{Controller, SoftKind, TaskConfig, TaskError};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;

mod common;
use common::{arcs_model, DT};

struct Rig {
    robot: Robot,
    q: Vec<f64>,
    p0: Vector3<f64>,
    model: PpcaModel,
}

fn rig() -> Rig {
    let robot = Robot::load("iiwa14").unwrap();
    let q = robot.nominal.clone();
    let p0 = tool(&robot, &q);
    let model = arcs_model(p0);
    Rig {
        robot,
        q,
        p0,
        model,
    }
}

fn tool(robot: &Robot, q: &[f64]) -> Vector3<f64> {
    let mut state = robot.model.new_state();
    let frame = robot.end_effector("flange").unwrap().frame;
    robot.model.forward_kinematics(q, &mut state).unwrap();
    state.pose(frame).unwrap().translation
}

fn soft(ctl: &Controller, kind: SoftKind) -> f64 {
    ctl.report()
        .soft
        .iter()
        .find(|e| e.kind == kind)
        .map(|e| e.error)
        .unwrap()
}

/// What a run measured.
#[derive(Debug, Default)]
struct Run {
    /// |f(1, χ) - target| per tick.
    end_err: Vec<f64>,
    /// Tool point to path point per tick.
    attach: Vec<f64>,
    chi_norm: Vec<f64>,
    top: f64,
    lowest: f64,
}

/// Integrates q̇ for `ticks`, checking every joint limit and the workspace floor each tick.
fn run(r: &mut Rig, ctl: &mut Controller, target: Option<Vector3<f64>>, ticks: usize) -> Run {
    let vmax = r.robot.velocity_limits().to_vec();
    let mut out = Run {
        top: f64::NEG_INFINITY,
        lowest: f64::INFINITY,
        ..Default::default()
    };
    for tick in 0..ticks {
        if tick == 0 {
            ctl.inputs.ppca_targets[0] = target.map(|t| [t.x, t.y, t.z]);
        }
        ctl.tick(&r.q, DT).unwrap();
        for (i, v) in ctl.report().qdot.iter().enumerate() {
            assert!(
                v.abs() <= 0.5 * vmax[i] * (1.0 + 1e-6) + 1e-9,
                "tick {tick} joint {i}: {v} over half its limit {}",
                vmax[i]
            );
            r.q[i] += v * DT;
        }
        assert!(r.robot.model.within_limits(&r.q, 1e-6), "tick {tick}");
        let p = tool(&r.robot, &r.q);
        assert!(p.z >= 0.02 - 1e-4, "tick {tick}: below the workspace floor");
        out.top = out.top.max(p.z);
        out.lowest = out.lowest.min(p.z);
        out.end_err.push(soft(ctl, SoftKind::PpcaTarget));
        out.attach.push(soft(ctl, SoftKind::Path));
        out.chi_norm.push(soft(ctl, SoftKind::PpcaLatent));
    }
    out
}

#[test]
fn the_default_task_file_is_table_one_and_is_validated() {
    let t = TaskConfig::from_toml_str(TABLE_I_TOML).unwrap();
    assert_eq!(t.ppca.len(), 1);
    let p = &t.ppca[0];
    assert_eq!(p.time_constant_s, 0.125);
    assert!(p.latent_weight < 1e-3 * p.target_weight);
    assert!(p.rate_weight < 1e-3 * p.latent_weight);
    assert_eq!((t.orientation.len(), t.workspace.len()), (1, 1));
    // Without its model the controller refuses it, naming the field.
    let robot = Robot::load("iiwa14").unwrap();
    let err = Controller::new(&robot, t.clone())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("ppca[0].model") && err.contains("not set"),
        "{err}"
    );
    // Out-of-range gains and unknown keys are named.
    let bad = TABLE_I_TOML.replace("time_constant_s = 0.125", "time_constant_s = -1.0");
    let err = TaskConfig::from_toml_str(&bad).unwrap_err().to_string();
    assert!(err.contains("ppca[0].time_constant_s"), "{err}");
    let bad = TABLE_I_TOML.replace("latent_gain = 1.0", "latent_gain = 1.0\nlatent = 2");
    assert!(matches!(
        TaskConfig::from_toml_str(&bad),
        Err(TaskError::Toml { .. })
    ));
    let bad = TABLE_I_TOML.replace("effector = \"flange\"\ngain", "effector = \"left\"\ngain");
    let mut bad = TaskConfig::from_toml_str(&bad).unwrap();
    bad.set_ppca_model(0, rig().model).unwrap();
    let err = Controller::new(&robot, bad).err().unwrap().to_string();
    assert!(
        err.contains("ppca[0].effector") && err.contains("left"),
        "{err}"
    );
    // A model of 2-D points or with NaN is refused by set_ppca_model.
    let demos: Vec<Vec<Vec<f64>>> = (0..3)
        .map(|k| {
            (0..10)
                .map(|i| vec![i as f64, (k * i) as f64 * 0.1])
                .collect()
        })
        .collect();
    let m2 = apprentice_ppca::learn("2d", &demos, &Default::default()).unwrap();
    let err = default_task(m2).unwrap_err().to_string();
    assert!(
        err.contains("ppca[0].model") && err.contains("dim 2"),
        "{err}"
    );
    let mut nan = rig().model;
    nan.mean_mut()[3 * 3 + 1] = f64::NAN;
    let err = default_task(nan).unwrap_err().to_string();
    assert!(err.contains("ppca[0].model"), "{err}");
    // The QP: 7 joints, one progress, four latent columns, then the slacks.
    let ctl = Controller::new(&robot, default_task(rig().model).unwrap()).unwrap();
    let (n, neq, _, _) = ctl.qp_size();
    assert_eq!(n, 7 + 1 + 4 + neq);
    assert_eq!(ctl.ppca_path_index(0), Some(0));
}

#[test]
fn the_path_end_reaches_an_undemonstrated_target_first_order_and_the_tool_follows() {
    let mut r = rig();
    let target = r.p0 + Vector3::new(0.12, 0.22, -0.05);
    let mean_end = Vector3::from_vec(r.model.eval(1.0, &[]));
    assert!(
        (mean_end - target).norm() > 0.02,
        "the mean already ends there"
    );
    let mut ctl = Controller::new(&r.robot, default_task(r.model.clone()).unwrap()).unwrap();
    let m = run(&mut r, &mut ctl, Some(target), 1600);
    // End-to-target error (before tick k's update) is e0 exp(-k dt / τ): at τ (25 ticks) e^-1.
    let e0 = m.end_err[0];
    let at_tau = m.end_err[25] / e0;
    assert!(
        (at_tau - (-1.0f64).exp()).abs() < 0.03,
        "e(τ)/e(0) = {at_tau}, first order wants 0.368"
    );
    // After 1 s (8 τ) pure first order leaves e0 e^-8 = 3e-4 e0; the tool attachment rows
    // (the path also yields to the tool, the paper's coupling) leave a little more.
    let e1 = m.end_err[200];
    assert!(e1 < 5e-4, "after 1 s the end is {e1} m off (e0 = {e0})");
    let e_end = *m.end_err.last().unwrap();
    assert!(e_end < 5e-4, "{e_end}");
    // The tool stays on the moving path and ends at the target, over the obstacle.
    let worst = m.attach.iter().copied().fold(0.0, f64::max);
    assert!(worst < 5e-3, "tool up to {worst} m off the path");
    let p = tool(&r.robot, &r.q);
    assert!(
        (p - target).norm() < 2e-3,
        "tool {} m from the target",
        (p - target).norm()
    );
    assert!(ctl.paths_done(2e-3));
    assert!(
        m.top > r.p0.z + 0.1,
        "highest {} vs start {}",
        m.top,
        r.p0.z
    );
    eprintln!(
        "ppca in the QP: e(τ)/e0 = {at_tau:.3}, end {e1:.2e} m off after 1 s, {e_end:.2e} m at 8 s, tool {:.2e} m from the target, attachment at most {worst:.2e} m, |χ| = {:.3}",
        (p - target).norm(),
        m.chi_norm.last().unwrap()
    );
}

#[test]
fn chi_stays_at_zero_when_the_target_is_the_demonstrated_mean_end() {
    let mut r = rig();
    let mean_end = Vector3::from_vec(r.model.eval(1.0, &[]));
    let mut ctl = Controller::new(&r.robot, default_task(r.model.clone()).unwrap()).unwrap();
    let m = run(&mut r, &mut ctl, Some(mean_end), 1600);
    // χ ~ N(0, I): |χ| of a demonstrated path is about 1; here it stays two orders below.
    let worst = m.chi_norm.iter().copied().fold(0.0, f64::max);
    assert!(worst < 0.01, "|χ| reached {worst}");
    let path = ctl.ppca_path(0).unwrap();
    let dev = path
        .iter()
        .zip(r.model.mean_points())
        .map(|(p, b)| (Vector3::from(*p) - Vector3::from_column_slice(b)).norm())
        .fold(0.0, f64::max);
    assert!(dev < 1e-3, "path {dev} m off the mean");
    let p = tool(&r.robot, &r.q);
    assert!((p - mean_end).norm() < 2e-3);
    eprintln!(
        "target at the mean end: |χ| at most {worst:.2e}, path within {dev:.2e} m of the mean"
    );
}

#[test]
fn without_a_target_chi_relaxes_to_zero_at_the_latent_gain() {
    let mut r = rig();
    let mut ctl = Controller::new(&r.robot, default_task(r.model.clone()).unwrap()).unwrap();
    ctl.set_ppca_latent(0, &[0.8, -0.5, 0.3, 0.2]).unwrap();
    let m = run(&mut r, &mut ctl, None, 400);
    let c0 = m.chi_norm[0];
    // 0.1 s at k_χ = 1/s: e^-0.1 (the tool still near the start, where W(s) ~ 0); 1 s: e^-1
    // less what the attachment rows add once the tool moves along the path (the path yields
    // towards the tool: faster).
    let r01 = m.chi_norm[20] / c0;
    let r1 = m.chi_norm[200] / c0;
    let r2 = m.chi_norm[399] / c0;
    eprintln!("latent relaxation: {r01:.4} at 0.1 s, {r1:.4} at 1 s, {r2:.4} at 2 s");
    assert!((r01 - (-0.1f64).exp()).abs() < 0.005, "0.1 s: {r01}");
    assert!(r1 > 0.30 && r1 < (-1.0f64).exp() + 0.01, "1 s: {r1}");
    assert!(r2 > 0.03 && r2 < (-2.0f64).exp() + 0.01, "2 s: {r2}");
    // No target: the end-to-target rows are idle.
    assert!(m.end_err.iter().all(|&e| e == 0.0));
    assert!(ctl.set_ppca_latent(0, &[1.0]).is_err());
    assert!(ctl.set_ppca_latent(1, &[0.0; 4]).is_err());
}

#[test]
fn a_push_against_the_motion_holds_and_reverses_the_progress() {
    let mut r = rig();
    let mut task = default_task(r.model.clone()).unwrap();
    task.ppca[0].force_gain_mps_per_n = 0.01;
    let mut ctl = Controller::new(&r.robot, task).unwrap();
    let target = r.p0 + Vector3::new(0.12, 0.22, -0.05);
    run(&mut r, &mut ctl, Some(target), 300);
    let s_before = ctl.progress(0).unwrap();
    assert!(ctl.report().paths[0].s_rate > 0.05);
    // A 30 N push against the path's direction of travel (the tool's velocity direction).
    let path = ctl.ppca_path(0).unwrap();
    let len = ctl.report().paths[0].length;
    let frac = s_before / len;
    let k = ((frac * (path.len() - 1) as f64) as usize).min(path.len() - 2);
    let t = (Vector3::from(path[k + 1]) - Vector3::from(path[k])).normalize();
    let f = -30.0 * t;
    ctl.inputs.wrench[0] = [f.x, f.y, f.z, 0.0, 0.0, 0.0];
    run(&mut r, &mut ctl, None, 100);
    let rate = ctl.report().paths[0].s_rate;
    let s_after = ctl.progress(0).unwrap();
    assert!(rate < -0.02, "ṡ = {rate} under the push");
    assert!(s_after < s_before, "{s_after} >= {s_before}");
}
