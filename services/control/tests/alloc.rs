//! The structure is fixed after the first tick: later ticks allocate nothing in our code and
//! only what Clarabel's `solve` allocates internally (counted here with a counting allocator).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use apprentice_control::{Controller, TaskConfig};
use apprentice_robot::Robot;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ticks_after_the_first_allocate_a_bounded_amount() {
    let robot = Robot::load("dual_arm").unwrap();
    let toml = r#"
[limits]
joints = ["left_arm", "right_arm"]
[[path]]
effector = "left"
waypoints = [[0.6, 0.25, 0.95], [0.6, 0.3, 0.9]]
max_speed_mps = 0.05
max_accel_mps2 = 0.5
[[orientation]]
effector = "left"
[[target]]
effector = "right"
[[workspace]]
effector = "right"
min = [-2.0, -2.0, -2.0]
max = [2.0, 2.0, 2.0]
[[line_tube]]
effector = "right"
start = [0.0, 0.0, 0.0]
end = [1.0, 0.0, 0.0]
[line_tube.constraint]
lateral_tolerance_m = 5.0
"#;
    let mut ctl = Controller::new(&robot, TaskConfig::from_toml_str(toml).unwrap()).unwrap();
    let mut q = robot.nominal.clone();
    let first = ALLOCS.load(Ordering::Relaxed);
    ctl.tick(&q, 0.005).unwrap();
    let setup = ALLOCS.load(Ordering::Relaxed) - first;
    let mut per_tick = Vec::new();
    for _ in 0..20 {
        let before = ALLOCS.load(Ordering::Relaxed);
        ctl.tick(&q, 0.005).unwrap();
        per_tick.push(ALLOCS.load(Ordering::Relaxed) - before);
        for (qi, v) in q.iter_mut().zip(&ctl.report().qdot) {
            *qi += v * 0.005;
        }
    }
    let worst = per_tick.iter().copied().max().unwrap();
    eprintln!("first tick {setup} allocations, later ticks {per_tick:?}");
    assert!(setup > worst, "the first tick builds the solver");
    assert!(
        worst <= ALLOWED,
        "a tick allocated {worst} times: {per_tick:?}"
    );
}

/// Measured on dual_arm (14 joints, path + orientation + target + workspace + tube): 137
/// allocations in the first tick, 1-2 in each later one (inside Clarabel's solve).
const ALLOWED: usize = 4;
