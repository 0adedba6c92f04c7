//! PPCA path models in the closed loop on iiwa14 (200 Hz, real kinematics): the model learned
//! by apprentice-ppca from five arcs over an obstacle; the path's end pulled to a target that no
//! demonstration ended at (first order, τ = 0.125 s); the tool follows f(s, χ) with the path
//! rows, orientation held, every joint limit checked on every tick.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_control::ppca::PpcaReference;
use apprentice_control::{Controller, TaskConfig};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;

mod common;
use common::{arcs_model, DT};

#[test]
fn the_path_bends_to_an_undemonstrated_target_and_the_tool_follows_it() {
    let robot = Robot::load("iiwa14").unwrap();
    let mut q = robot.nominal.clone();
    let mut state = robot.model.new_state();
    let frame = robot.end_effector("flange").unwrap().frame;
    let mut tool = |q: &[f64]| {
        robot.model.forward_kinematics(q, &mut state).unwrap();
        state.pose(frame).unwrap().translation
    };
    let p0 = tool(&q);
    let model = arcs_model(p0);
    let mut r = PpcaReference::new(model).unwrap();
    let target = p0 + Vector3::new(0.12, 0.22, -0.05);
    let wp = r.waypoints();
    let toml = format!(
        "[[path]]\neffector = \"flange\"\nwaypoints = {:?}\nmax_speed_mps = 0.15\nmax_accel_mps2 = 0.5\n\n[[orientation]]\neffector = \"flange\"\n",
        wp
    );
    let mut ctl = Controller::new(&robot, TaskConfig::from_toml_str(&toml).unwrap()).unwrap();
    let start_end = Vector3::from(r.end());
    assert!(
        (start_end - target).norm() > 0.02,
        "the mean already ends at the target"
    );
    let vmax = robot.velocity_limits().to_vec();
    let (mut top, mut end_err_1s) = (f64::NEG_INFINITY, f64::INFINITY);
    for tick in 0..1600 {
        r.step(Some([target.x, target.y, target.z]), DT);
        ctl.set_path_waypoints(0, &r.waypoints()).unwrap();
        ctl.tick(&q, DT).unwrap();
        for (i, v) in ctl.report().qdot.iter().enumerate() {
            assert!(
                v.abs() <= vmax[i] * (1.0 + 1e-6) + 1e-9,
                "tick {tick} joint {i}"
            );
            q[i] += v * DT;
        }
        assert!(robot.model.within_limits(&q, 1e-6), "tick {tick}");
        top = top.max(tool(&q).z);
        if tick == 199 {
            end_err_1s = (Vector3::from(r.end()) - target).norm();
        }
    }
    // The end reached the target in 1 s (8 τ), and the latent pull barely biases it.
    assert!(
        end_err_1s < 1e-3,
        "path end {end_err_1s} m from the target after 1 s"
    );
    let end_err = (Vector3::from(r.end()) - target).norm();
    assert!(end_err < 5e-4, "{end_err}");
    // The tool went over the obstacle as demonstrated and stopped at the target.
    assert!(top > p0.z + 0.1, "highest {} vs start {}", top, p0.z);
    let final_err = (tool(&q) - target).norm();
    assert!(final_err < 2e-3, "tool {final_err} m from the target");
    assert!(ctl.paths_done(1e-3));
    eprintln!(
        "ppca closed loop: path end {end_err_1s:.2e} m from the target after 1 s, {end_err:.2e} m at 8 s; tool {final_err:.2e} m; highest {:.3} m above the start",
        top - p0.z
    );

    // Without a target the latent variables relax to zero (the mean path) at k_chi = 1/s.
    let chi0: f64 = r.chi.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..600 {
        r.step(None, DT);
    }
    let chi1: f64 = r.chi.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(
        chi1 < 0.06 * chi0 && chi1 > 0.04 * chi0,
        "{chi0} -> {chi1} (e^-3 = 0.0498)"
    );
}

#[test]
fn a_model_of_other_dimension_is_refused() {
    let demos: Vec<Vec<Vec<f64>>> = (0..3)
        .map(|k| {
            (0..10)
                .map(|i| vec![i as f64, (k * i) as f64 * 0.1])
                .collect()
        })
        .collect();
    let m = apprentice_ppca::learn("2d", &demos, &Default::default()).unwrap();
    let err = PpcaReference::new(m).unwrap_err();
    assert!(
        err.to_string().contains("dim 2 (tool positions need 3)"),
        "{err}"
    );
}
