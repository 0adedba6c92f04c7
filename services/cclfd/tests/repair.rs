#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The repair experiment's simulator checks, and a short run on the copied recordings (broken and
//! constrained; the 28 good demonstrations are not copied: `apprentice cclfd repair --data` runs
//! the full table from the shared recordings).

use std::path::{Path, PathBuf};

use apprentice_cclfd::model::{learn, LearnParams};
use apprentice_cclfd::predicate::PoseState;
use apprentice_cclfd::repair::{run_trials, Scene, Task};
use apprentice_cclfd::Demonstration;
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

fn data(task: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(task)
}

fn setup(task: &str, t: Task) -> (apprentice_cclfd::TaskConfig, Vec<Demonstration>, Scene) {
    let cfg = apprentice_cclfd::config::load(&data(task).join("config.json")).unwrap();
    let demos = Demonstration::load_dir(&data(task).join("raw")).unwrap();
    let constrained = demos
        .iter()
        .find(|d| d.name.starts_with("constrained"))
        .unwrap();
    let scene = Scene::from_constrained(t, &cfg, constrained).unwrap();
    (cfg, demos, scene)
}

#[test]
fn the_scene_comes_from_the_constrained_demonstration() {
    let (_, _, pour) = setup("cup_pour_repair", Task::Pour);
    // Where the upright constraint is released: over the plate, 0.6 m from the start.
    assert!(
        (pour.target.x - 0.87).abs() < 0.02 && (pour.target.y + 0.33).abs() < 0.02,
        "{:?}",
        pour.target
    );
    assert_eq!(pour.safe_height, 0.25);
    let (_, _, place) = setup("place_atop_repair", Task::Place);
    assert!((place.target.y - 0.28).abs() < 0.01, "{:?}", place.target);
    let [x0, x1, y0, y1] = place.obstacle.unwrap();
    assert!(x0 < 0.75 && x1 > 0.94 && (y0 - 0.058).abs() < 0.001 && (y1 - 0.285).abs() < 0.001);
}

#[test]
fn pour_paths_are_judged_on_the_tilt_before_the_plate() {
    let (_, _, scene) = setup("cup_pour_repair", Task::Pour);
    let (up, _, _) = scene.upright;
    let tipped = up * UnitQuaternion::from_euler_angles(0.0, 60f64.to_radians(), 0.0);
    let at = |x: f64, y: f64, q: UnitQuaternion<f64>| PoseState {
        position: Vector3::new(x, y, 0.3),
        orientation: q,
    };
    let good = [
        at(0.87, 0.35, up),
        at(0.87, 0.0, up),
        at(0.87, -0.33, up),
        at(0.87, -0.33, tipped),
    ];
    assert_eq!(scene.judge(&good), Ok(()));
    let early = [
        at(0.87, 0.35, up),
        at(0.87, 0.3, tipped),
        at(0.87, -0.33, tipped),
    ];
    let e = scene.judge(&early).unwrap_err();
    assert!(
        e.starts_with("cup tipped 60 deg at (0.87, 0.30, 0.30), 0.6"),
        "{e}"
    );
    let never = [at(0.87, 0.35, up), at(0.87, -0.33, up)];
    assert!(scene
        .judge(&never)
        .unwrap_err()
        .starts_with("did not pour over the plate"));
}

#[test]
fn place_paths_are_judged_on_the_hidden_obstacle_and_the_goal() {
    let (_, _, scene) = setup("place_atop_repair", Task::Place);
    let t = scene.target;
    let at = |x: f64, y: f64, z: f64| PoseState {
        position: Vector3::new(x, y, z),
        orientation: UnitQuaternion::identity(),
    };
    let high = [
        at(0.75, 0.0, -0.12),
        at(0.75, 0.0, 0.3),
        at(0.85, 0.15, 0.3),
        at(t.x, t.y, t.z),
    ];
    assert_eq!(scene.judge(&high), Ok(()));
    let low = [at(0.75, 0.0, -0.12), at(0.85, 0.15, 0.1), at(t.x, t.y, t.z)];
    let e = scene.judge(&low).unwrap_err();
    assert!(
        e.starts_with("hit the hidden obstacle: z 0.100 m below the safe height 0.235 m"),
        "{e}"
    );
    let short = [at(0.75, 0.0, 0.3)];
    assert!(scene
        .judge(&short)
        .unwrap_err()
        .starts_with("did not reach the placement zone"));
}

#[test]
fn a_short_repair_run_fails_the_broken_skills_and_passes_the_constrained_ones() {
    let robot = Robot::load("sawyer").unwrap();
    for (task, t) in [
        ("cup_pour_repair", Task::Pour),
        ("place_atop_repair", Task::Place),
    ] {
        let (cfg, demos, scene) = setup(task, t);
        let poor: Vec<Demonstration> = demos
            .iter()
            .filter(|d| d.name.starts_with("poor"))
            .cloned()
            .collect();
        let broken = learn("broken", &cfg, &poor, &LearnParams::default()).unwrap();
        let repaired = learn("constrained", &cfg, &demos, &LearnParams::default()).unwrap();
        let b = run_trials("broken", &broken, &robot, &scene, 3, 0).unwrap();
        let c = run_trials("constrained", &repaired, &robot, &scene, 3, 0).unwrap();
        eprintln!(
            "{task}: broken {}/3 {:?}; constrained {}/3 {:?}",
            b.successes,
            b.failures.first(),
            c.successes,
            c.failures.first()
        );
        assert_eq!(b.successes, 0, "{task}");
        assert_eq!(c.successes, 3, "{task}: {:?}", c.failures);
    }
}
