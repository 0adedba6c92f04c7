//! The fixture the simulator's stepped tests share: a simulator of a shipped robot in a shipped
//! scene with the default configuration, stepped at 10 ms.
#![allow(dead_code, clippy::unwrap_used)]

use apprentice_lcmtypes::apprentice::gripper_command_t;
use apprentice_robot::Robot;
use apprentice_sim::{Sim, SimConfig};

pub const DT: i64 = 10_000; // 10 ms

pub fn sim(robot: &str, scene: &str) -> Sim {
    Sim::new(
        Robot::load(robot).unwrap(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig::default(),
    )
    .unwrap()
}

pub fn step_n(sim: &mut Sim, n: usize) {
    for _ in 0..n {
        sim.step(DT).unwrap();
    }
}

/// Opens or closes `effector`'s gripper and steps until it is (1 s).
pub fn gripper(sim: &mut Sim, effector: &str, close: bool) {
    sim.command_gripper(&gripper_command_t {
        utime: 0,
        plan_id: String::new(),
        effector: effector.into(),
        close,
        ..Default::default()
    })
    .unwrap();
    step_n(sim, 100);
    assert_eq!(sim.gripper_is_closed(effector), Some(close));
}
