//! Where the dual-arm robot's idle arm starts in pick-drop: the scene's `start_pose.dual_arm =
//! "left_arm_raised"` lifts the left hand out of the container's way. At the nominal posture its
//! fingers were 14.3 mm above the container's wall, within the simulator's 2 cm tracking field,
//! and dipped into the walls in 7 of 10 shared trials with the collision check on.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_robot::Robot;
use apprentice_sim::{Clearance, Sim, SimConfig};

/// The dual-arm robot at the start of `scene`.
fn start(scene: apprentice_sim::Scene) -> Sim {
    Sim::new(
        Robot::load("dual_arm").unwrap(),
        scene,
        SimConfig::default(),
    )
    .unwrap()
}

fn nearest_left(sim: &Sim) -> Clearance {
    sim.scene_clearances(1.0)
        .unwrap()
        .into_iter()
        .find(|c| c.link.starts_with("left_"))
        .expect("a left link within 1 m of a solid")
}

#[test]
fn the_idle_left_hand_starts_clear_of_the_container_in_pick_drop() {
    let scene = apprentice_sim::scene::load("pick_drop").unwrap();
    assert_eq!(scene.start_pose["dual_arm"], "left_arm_raised");
    let s = start(scene);
    let c = nearest_left(&s);
    assert!(
        c.link == "left_gripper_right_finger" && c.part == "container/wall+x",
        "{c:?}"
    );
    assert!((c.distance_m - 0.0561).abs() < 5e-4, "{c:?}");
    // The obstacle variant extends the scene and starts the same way.
    let s = start(apprentice_sim::scene::load("pick_drop_obstacle").unwrap());
    assert!(nearest_left(&s).distance_m > 0.05);
}

#[test]
fn at_the_nominal_posture_the_left_fingers_hang_over_the_container_wall() {
    // The regression this guards against.
    let mut scene = apprentice_sim::scene::load("pick_drop").unwrap();
    scene.start_pose.remove("dual_arm");
    let s = start(scene);
    let c = nearest_left(&s);
    assert!(
        c.link == "left_gripper_left_finger" && c.part == "container/wall+y",
        "{c:?}"
    );
    assert!((c.distance_m - 0.0143).abs() < 5e-4, "{c:?}");
}
