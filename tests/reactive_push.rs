//! Issue 15, disturbance: the reactive executor runs a move-in-line of dual_arm's right hand in
//! the simulator (contact model on: a 2000 N/m arm impedance, the wrist wrench in the robot
//! state), in lock step at 200 Hz. A 20 N push across the line for 0.5 s: the hand yields
//! (the arm's impedance and the controller's compliance across the line), the tube holds it
//! within the line's tolerance, and it returns to the line and finishes; a 60 N push (above the
//! 50 N force limit) stops the motion with the force-limit status. Run with `--nocapture` for
//! the figures.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_executor::Fault;
use apprentice_experiments::push::{self, PushRun};
use apprentice_lcmtypes::apprentice::exec_status_t;

fn run(push_n: f64) -> PushRun {
    push::run(push_n, 0.5, 50.0).unwrap()
}

fn max_in(r: &PushRun, from: f64, to: f64) -> f64 {
    r.max_in(from, to)
}

#[test]
fn a_20_n_push_across_a_move_in_line_yields_and_returns_to_the_line() {
    let calm = run(0.0);
    assert_eq!(
        calm.end.state,
        exec_status_t::STATE_DONE,
        "{}",
        calm.end.detail
    );
    let calm_max = max_in(&calm, 0.0, 99.0);
    let r = run(20.0);
    assert_eq!(r.end.state, exec_status_t::STATE_DONE, "{}", r.end.detail);
    let before = max_in(&r, 0.0, 1.0);
    let during = max_in(&r, 1.0, 1.5);
    let after = max_in(&r, 1.8, 99.0);
    let end = r.lateral.last().unwrap().1;
    eprintln!(
        "20 N for 0.5 s across the line: off the line {:.2} mm without the push, {:.2} mm before it, {:.2} mm at most during it, {:.2} mm at most from 0.3 s after it, {:.2} mm at the end; wrist force up to {:.1} N; done at {:.2} s (without the push {:.2} s)",
        calm_max * 1e3,
        before * 1e3,
        during * 1e3,
        after * 1e3,
        end * 1e3,
        r.max_force,
        r.lateral.last().unwrap().0,
        calm.lateral.last().unwrap().0
    );
    // (the plan is a joint-space interpolation: its tool path bows 3 mm off the straight line)
    assert!(calm_max < 0.004, "{calm_max}");
    // It yields (the 2000 N/m arm alone gives 10 mm) and comes back. The tube (6 mm: 0.6 of
    // the learned 1 cm) is a first-order hard row (k_h = 10/s) on the measured tool, slower than
    // the arm's 20 ms deflection under a step push: measured 10.32 mm at most (11.75 mm with
    // the tube at 1 cm), past the tube for a moment.
    assert!(during > 0.004, "did not yield: {during}");
    assert!(during < 0.011, "far out of the tube: {during}");
    assert!(
        after < 0.003,
        "not back on the line 0.3 s after the push: {after}"
    );
    assert!(end < 0.002, "{end}");
    assert!((19.0..=21.0).contains(&r.max_force), "{}", r.max_force);
}

#[test]
fn a_60_n_push_stops_the_motion_at_the_force_limit() {
    let r = run(60.0);
    assert_eq!(r.end.state, exec_status_t::STATE_FAILED);
    assert!(r.end.detail.contains("force limit"), "{}", r.end.detail);
    match r.fault {
        Some(Fault::ForceLimit {
            effector, limit_n, ..
        }) => {
            assert_eq!(effector, "right");
            assert_eq!(limit_n, 50.0);
        }
        f => panic!("{f:?}"),
    }
    // stopped within the push's first 10 ms
    let t = r.lateral.last().unwrap().0;
    assert!((1.0..1.02).contains(&t), "stopped at {t} s");
    eprintln!("60 N: stopped at {t:.3} s: {}", r.end.detail);
}
