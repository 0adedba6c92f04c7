//! Reachable iiwa14 requests the planner's tests start from, read from
//! `tests/data/iiwa14_requests.json`: the first problem of a seed's stream of
//! `apprentice_experiments::problem_sets` (`pose_targets`: the flange to the pose of a random
//! configuration, 2 knots; `axis_targets`: a position and two axis relations). The problem sets
//! live above the services; apprentice-experiments' test `planner_fixture` checks that this file
//! is still what they generate. Also the flange's pose by forward kinematics, which several
//! tests check plans against. (Each test binary uses a part of this module.)
#![allow(dead_code)]

use apprentice_contract::{PlanRequest, Pose};
use apprentice_robot::Robot;

/// The iiwa14's flange frame.
pub const FLANGE: &str = "iiwa_link_ee";

/// The iiwa14 flange's pose at `q`.
pub fn flange(r: &Robot, q: &[f64]) -> Pose {
    let m = &r.model;
    let mut st = m.new_state();
    m.forward_kinematics(q, &mut st).unwrap();
    let f = m.frame_id(FLANGE).unwrap();
    Pose::from_iso(&st.pose(f).unwrap().to_isometry())
}

/// The first request of `set` (`pose_targets` or `axis_targets`) drawn with `seed`.
pub fn request(set: &str, seed: u64) -> PlanRequest {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/iiwa14_requests.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let all: serde_json::Value = serde_json::from_str(&text).expect("fixture JSON");
    let one = all[set][seed.to_string()].clone();
    assert!(!one.is_null(), "{path} has no {set} seed {seed}");
    serde_json::from_value(one).expect("a plan request")
}
