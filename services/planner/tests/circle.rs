#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `PlanRequest.circles`: a hand turning a door about its hinge. The flange goes 40 degrees
//! round a vertical axis 35 cm from it; the plan without the circle cuts the corner (7.4 mm off
//! the circle at its worst knot: a hand holding a door handle pulls on it), with it every knot
//! stays on the circle within its 1 mm.

use apprentice_contract::constraints::{Constraint, PoseTarget};
use apprentice_contract::{CircleConstraint, PlanRequest, Pose};
use apprentice_planner::{plan, NoClock};
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

mod support;

use support::{flange, FLANGE};

/// The flange turned by `angle` about the vertical axis through `centre`, from `start`; and the
/// circle it starts on (1 mm).
fn turn(
    r: &Robot,
    start: &[f64],
    centre: Vector3<f64>,
    angle: f64,
) -> (PlanRequest, CircleConstraint) {
    let p0 = flange(r, start);
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    let goal = Pose::from_parts(
        centre + rot * (p0.translation() - centre),
        rot * p0.rotation(),
    );
    let mut req = support::request("pose_targets", 1);
    req.start = start.to_vec();
    req.effectors[0].constraints = vec![Constraint::PoseTarget(PoseTarget {
        pose: goal,
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: Some(0.02),
    })];
    req.effectors[0].nominal_world = goal;
    req.num_knots = 8;
    let circle = CircleConstraint::through(
        "hinge:door",
        FLANGE,
        [centre.x, centre.y, centre.z],
        [0.0, 0.0, 1.0],
        &p0.translation(),
        1e-3,
    );
    (req, circle)
}

/// Largest distance of a knot's flange from the circle (m).
fn off_circle(r: &Robot, c: &CircleConstraint, q: &[Vec<f64>]) -> f64 {
    q.iter()
        .map(|k| {
            let (dr, dh) = c.offsets(&flange(r, k).translation());
            dr.hypot(dh)
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_held_door_handle_stays_on_its_circle() {
    let r = Robot::load("iiwa14").unwrap();
    let start = [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0];
    let p0 = flange(&r, &start).translation();
    let centre = p0 - Vector3::new(0.35, 0.0, 0.0);
    let (mut req, circle) = turn(&r, &start, centre, 40f64.to_radians());
    assert!((circle.radius_m - 0.35).abs() < 1e-9 && circle.height_m.abs() < 1e-9);

    let free = plan(&r, &req, &NoClock).unwrap();
    assert!(free.status.is_solved(), "{:?}", free.status);
    let free_off = off_circle(&r, &circle, &free.q);
    assert!(
        free_off > 0.005,
        "without the circle the flange is {free_off:.4} m off it"
    );

    req.circles = vec![circle.clone()];
    let held = plan(&r, &req, &NoClock).unwrap();
    assert!(held.status.is_solved(), "{:?}", held.status);
    let held_off = off_circle(&r, &circle, &held.q);
    assert!(
        held_off <= 1e-3 + 1e-6,
        "with the circle the flange is {held_off:.5} m off it (free: {free_off:.4})"
    );
    // the goal is still reached, and the report has the circle at every optimised knot
    let end = flange(&r, held.q.last().unwrap());
    let want = match &req.effectors[0].constraints[0] {
        Constraint::PoseTarget(p) => p.pose.translation(),
        _ => unreachable!(),
    };
    assert!((end.translation() - want).norm() <= 5e-4 + 1e-6);
    let rows: Vec<_> = held
        .report
        .residuals
        .iter()
        .filter(|e| e.constraint == "circle")
        .collect();
    assert_eq!(rows.len(), 7);
    assert!(rows
        .iter()
        .all(|e| e.satisfied && e.target_frame == "hinge:door" && e.frame == FLANGE));
}
