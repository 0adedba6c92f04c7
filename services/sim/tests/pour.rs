//! The CC-LfD scenes on the Sawyer (`scenes/cclfd_pour.toml`, task `pour`; `cclfd_place.toml`,
//! task `place`): the cup's attitude and the obstacle are checked along the executed motion, not
//! only at its end. Motions are the joint
//! configurations of the 2018 recordings (services/cclfd/tests/data, MIT).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcmtypes::apprentice::joint_command_t;
use apprentice_robot::Robot;
use apprentice_sim::{Sim, SimConfig};
use std::path::Path;

const JOINTS: [&str; 7] = [
    "right_j0", "right_j1", "right_j2", "right_j3", "right_j4", "right_j5", "right_j6",
];

fn sim() -> Sim {
    sim_in("cclfd_pour")
}

fn sim_in(scene: &str) -> Sim {
    Sim::new(
        Robot::load("sawyer").unwrap(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig::default(),
    )
    .unwrap()
}

/// The recorded joint configurations of one demonstration of the repaired pour.
fn demo(name: &str) -> Vec<Vec<f64>> {
    demo_of("cup_pour_repair", name)
}

fn demo_of(task: &str, name: &str) -> Vec<Vec<f64>> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cclfd/tests/data")
        .join(task)
        .join("raw")
        .join(format!("{name}.json"));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|o| {
            o["robot"]["joints"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// Drive the arm to `q` (clamped to the limits by the simulator) and let it arrive (10 ms steps).
fn go(sim: &mut Sim, q: &[f64]) {
    sim.command_joints(&joint_command_t {
        utime: 0,
        plan_id: "test".into(),
        num_joints: 7,
        joint_names: JOINTS.iter().map(|s| s.to_string()).collect(),
        positions: q.to_vec(),
        max_velocity: vec![1.0; 7],
        ..Default::default()
    })
    .unwrap();
    for _ in 0..2000 {
        sim.step(10_000).unwrap();
        if sim
            .setpoint()
            .iter()
            .zip(sim.target())
            .all(|(a, b)| (a - b).abs() < 1e-9)
        {
            return;
        }
    }
    panic!("did not arrive");
}

fn checks(sim: &Sim) -> Vec<(String, bool, f64)> {
    sim.checks()
        .into_iter()
        .map(|c| (c.name, c.ok, c.value))
        .collect()
}

#[test]
fn the_constrained_demonstration_pours_and_a_poor_one_tips_the_cup_on_the_way() {
    let mut s = sim();
    // At the start (the poor demonstration 1's first frame): upright, far from the plate.
    let c = checks(&s);
    let names: Vec<&str> = c.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "cup_max_tilt_away_from_plate_deg",
            "plate_distance_m",
            "cup_tilt_deg"
        ]
    );
    assert!(c[0].1 && c[0].2 < 5.0, "{c:?}");
    assert!(!c[1].1 && c[1].2 > 0.6, "{c:?}");
    assert!(!c[2].1 && c[2].2 > 3.0 && c[2].2 < 5.0, "{c:?}");
    assert!(!s.scene_state().success);

    // The operator's constrained demonstration, every 10th frame: upright until over the
    // plate, then tipped there.
    let d = demo("constrained_demonstration");
    for q in d.iter().step_by(10).chain(d.last()) {
        go(&mut s, q);
    }
    let c = checks(&s);
    assert!(c.iter().all(|c| c.1), "{c:?}");
    assert!(c[0].2 < 20.0 && c[1].2 < 0.10 && c[2].2 > 100.0, "{c:?}");
    assert!(s.scene_state().success);

    // A poor demonstration tips the cup well before the plate: its end alone would pass.
    s.reset(None, true, "r1").unwrap();
    assert!(checks(&s)[0].2 < 5.0);
    let d = demo("poor_raw_demonstration1");
    for q in d.iter().step_by(10).chain(d.last()) {
        go(&mut s, q);
    }
    let c = checks(&s);
    assert!(!c[0].1 && c[0].2 > 40.0, "{c:?}");
    assert!(c[1].1 && c[2].1, "{c:?}");
    assert!(!s.scene_state().success);
}

#[test]
fn the_constrained_placement_stays_out_of_the_obstacle_and_poor_ones_enter_it() {
    let mut s = sim_in("cclfd_place");
    let c = checks(&s);
    let names: Vec<&str> = c.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "max_obstacle_depth_m",
            "zone_distance_m",
            "zone_height_error_m"
        ]
    );
    assert!(c[0].1 && !c[1].1, "{c:?}");
    let d = demo_of("place_atop_repair", "constrained_repair");
    for q in d.iter().step_by(10).chain(d.last()) {
        go(&mut s, q);
    }
    let c = checks(&s);
    assert!(c.iter().all(|c| c.1), "{c:?}");
    assert!(s.scene_state().success);
    // Each poor demonstration ends in the zone but passes through the obstacle on the way
    // (0.11, 0.07 and 0.23 m deep).
    for poor in [
        "poor_demonstration0",
        "poor_demonstration1",
        "poor_demonstration2",
    ] {
        s.reset(None, true, "r").unwrap();
        let d = demo_of("place_atop_repair", poor);
        for q in d.iter().step_by(10).chain(d.last()) {
            go(&mut s, q);
        }
        let c = checks(&s);
        assert!(
            !c[0].1 && c[0].2 > 0.05 && c[1].1 && c[2].1,
            "{poor}: {c:?}"
        );
        assert!(!s.scene_state().success);
    }
}
