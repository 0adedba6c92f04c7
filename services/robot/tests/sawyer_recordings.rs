//! Sawyer forward kinematics against the real CC-LfD recordings: the recorded `right_hand` pose
//! from the recorded joint angles (fixture and licence in tests/fixtures/).

// Tests may unwrap (STYLE.md #6); clippy only exempts #[test] functions, not their helpers.
#![allow(clippy::unwrap_used)]

use apprentice_robot::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use apprentice_robot::Robot;

struct Frame {
    demo: String,
    q: [f64; 7],
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
}

fn recordings() -> Vec<Frame> {
    let text = include_str!("fixtures/cclfd_sawyer.csv");
    text.lines()
        .skip(1)
        .map(|line| {
            let cols: Vec<&str> = line.split(',').collect();
            assert_eq!(cols.len(), 15, "{line}");
            let v: Vec<f64> = cols[1..].iter().map(|c| c.parse().unwrap()).collect();
            Frame {
                demo: cols[0].to_string(),
                q: v[0..7].try_into().unwrap(),
                position: Vector3::new(v[7], v[8], v[9]),
                orientation: UnitQuaternion::from_quaternion(Quaternion::new(
                    v[13], v[10], v[11], v[12],
                )),
            }
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn sawyer_right_hand_matches_recorded_poses() {
    let robot = Robot::load("sawyer").unwrap();
    let model = &robot.model;
    let hand = model.frame_id("right_hand").unwrap();
    let arm: Vec<usize> = (0..7)
        .map(|i| model.dof_index(&format!("right_j{i}")).unwrap())
        .collect();
    let frames = recordings();
    let demos: std::collections::BTreeSet<&str> = frames.iter().map(|f| f.demo.as_str()).collect();
    assert_eq!(demos.len(), 3);
    assert_eq!(frames.len(), 2296);

    let mut state = model.new_state();
    let mut q = robot.nominal.clone();
    let (mut pos_err, mut rot_err) = (Vec::new(), Vec::new());
    for f in &frames {
        for (i, &d) in arm.iter().enumerate() {
            q[d] = f.q[i];
        }
        model.forward_kinematics(&q, &mut state).unwrap();
        let pose = state.pose(hand).unwrap();
        pos_err.push((pose.translation - f.position).norm());
        let (a, b) = (pose.quaternion().into_inner(), f.orientation.into_inner());
        // q and -q are the same rotation: compare with the recorded sign.
        let a = if a.dot(&b) < 0.0 { -a } else { a };
        rot_err.push((a.coords - b.coords).amax());
    }
    let (med, max) = (
        median(pos_err.clone()),
        pos_err.iter().copied().fold(0.0, f64::max),
    );
    let rot_max = rot_err.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "right_hand over {} frames: position error median {:.2} mm, max {:.2} mm; quaternion component max {:.4}",
        frames.len(),
        med * 1e3,
        max * 1e3,
        rot_max
    );
    assert!(med <= 2e-3, "median position error {med} m");
    assert!(max <= 4e-3, "max position error {max} m");
    // The data's README: quaternion x, y, z, w differences below 0.01.
    assert!(rot_max <= 0.01, "max quaternion component error {rot_max}");
}
