//! Where atlas stands in the shipped scenes: its start posture (the scene's `[stand.atlas]` and
//! `start_pose.atlas`) clears every solid of the scene, so that a trial with the collision check
//! does not fail before anything moves (at the old 0.3 m stand of the table scenes with the
//! nominal posture the forearms started 113.5 mm inside the table, the thighs 80.4 mm and the
//! pelvis 15.7 mm: every trial failed on its first step). The margins are the measured ones.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_robot::Robot;
use apprentice_sim::{Clearance, Sim, SimConfig};

fn start(scene: &str) -> Sim {
    Sim::new(
        Robot::load("atlas").unwrap(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig::default(),
    )
    .unwrap()
}

fn nearest(sim: &Sim) -> Clearance {
    sim.scene_clearances(1.0)
        .unwrap()
        .into_iter()
        .next()
        .expect("a solid within 1 m")
}

/// Every scene file that places atlas, its nearest link and solid at the start, and the
/// clearance measured there (m, +-0.5 mm).
const STARTS: [(&str, &str, &str, f64); 8] = [
    ("pick_drop", "l_uleg", "table", 0.0316),
    ("pick_drop_obstacle", "l_uleg", "table", 0.0316),
    ("extract", "l_uleg", "table", 0.0316),
    ("extract_obstacle", "l_uleg", "table", 0.0316),
    ("tray", "l_uleg", "table", 0.0316),
    ("tray_obstacle", "l_uleg", "table", 0.0316),
    ("door_button", "l_hand", "door/panel", 0.252),
    ("door_button_obstacle", "l_hand", "door/panel", 0.252),
];

#[test]
fn atlas_starts_clear_of_every_solid_in_each_shipped_scene() {
    for (scene, link, part, margin) in STARTS {
        let s = start(scene);
        let c = nearest(&s);
        // The thighs are symmetric: either may come first.
        let same_link = c.link == link || c.link == link.replacen("l_", "r_", 1);
        assert!(same_link && c.part == part, "{scene}: {c:?}");
        assert!(
            (c.distance_m - margin).abs() < 5e-4,
            "{scene}: {c:?}, measured {margin} m"
        );
        // Clear of the table by more than the planner's margin and the check's tolerance.
        assert!(c.distance_m > 0.02, "{scene}: {c:?}");
    }
}

#[test]
fn the_table_scenes_stand_atlas_back_with_its_forearms_over_the_table() {
    for scene in ["pick_drop", "extract", "tray"] {
        let s = start(scene);
        assert_eq!(s.scene().stand["atlas"].translation, [0.15, 0.0, 0.0]);
        let over = s.robot().pose("over_table").unwrap().q.clone();
        let f = s.robot().model.floating_base().unwrap();
        for (i, (q, p)) in s.q().iter().zip(&over).enumerate() {
            let expect = if i == f[0] { p + 0.15 } else { *p };
            assert!((q - expect).abs() < 1e-12, "{scene}: coordinate {i}");
        }
        // The arms: every arm link at least 150 mm from every solid (156 mm in pick-drop).
        let arm = |l: &str| {
            ["clav", "scap", "uarm", "larm", "hand"]
                .iter()
                .any(|a| l.ends_with(a))
        };
        for c in s.scene_clearances(0.15).unwrap() {
            assert!(!arm(&c.link), "{scene}: {c:?}");
        }
        // Both hand mounts over the table top, outside the objects' y range.
        for (hand, y) in [("left_hand", 0.489), ("right_hand", -0.489)] {
            let p = s.effector_pose(hand).unwrap().translation.vector;
            assert!(
                (p.y - y).abs() < 1e-3 && (p.z - 1.104).abs() < 1e-3,
                "{scene} {hand} {p}"
            );
        }
    }
}

#[test]
fn the_old_stand_starts_inside_the_table() {
    // The regression this guards against: the nominal posture 0.3 m in front of the dual-arm
    // base, as the table scenes had it.
    let mut scene = apprentice_sim::scene::load("pick_drop").unwrap();
    scene.stand.get_mut("atlas").unwrap().translation = [0.3, 0.0, 0.0];
    scene.start_pose.clear();
    let s = Sim::new(Robot::load("atlas").unwrap(), scene, SimConfig::default()).unwrap();
    let c = s.scene_clearances(0.0).unwrap();
    let depth = |link: &str| {
        -c.iter()
            .find(|c| c.link == link && c.part == "table")
            .unwrap_or_else(|| panic!("{link} in the table: {c:?}"))
            .distance_m
    };
    assert!((depth("l_larm") - 0.1135).abs() < 5e-4, "{c:?}");
    assert!((depth("r_uleg") - 0.0804).abs() < 5e-4, "{c:?}");
    assert!((depth("pelvis") - 0.0157).abs() < 5e-4, "{c:?}");
}
