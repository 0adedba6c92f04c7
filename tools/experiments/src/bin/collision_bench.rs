//! `cargo run --release -p apprentice-experiments --bin collision-bench`: the collision term's
//! distance queries alone, per knot (one configuration): dual_arm in the pick-drop scene (its
//! solids from `apprentice_scene::collision`), 2000 seeded configurations in the joint limits,
//! forward kinematics alone against forward kinematics plus every query the planner's term makes
//! at a knot (the robot's checked self-collision pairs and every link against every solid, within
//! margin + check distance, 0.06 m); and whole plans with and without the term (the two-arm
//! problem of the planner's tests), median and p90 of each.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::collision::CollisionRequest;
use apprentice_contract::{PlanRequest, Pose};
use apprentice_planner::plan;
use apprentice_robot::collision::Primitive;
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::{Pose as RPose, Robot};
use apprentice_scene::Solid;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::time::Instant;

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    let at = |p: f64| t[((t.len() as f64 - 1.0) * p).round() as usize];
    (at(0.5), at(0.9))
}

fn two_arm_request(r: &Robot) -> PlanRequest {
    let m = &r.model;
    let mut st = m.new_state();
    m.forward_kinematics(&r.nominal, &mut st).unwrap();
    let effector = |side: &str, y: f64| {
        let tcp = m.frame_id(&format!("{side}_gripper_tcp")).unwrap();
        let now = st.pose(tcp).unwrap();
        let goal = Pose::from_parts(
            Vector3::new(0.6, y, 0.95),
            UnitQuaternion::from_matrix(&now.rotation),
        );
        serde_json::json!({
            "role": side,
            "ee_frame": format!("{side}_gripper_tcp"),
            "goal": {"frame": {"kind": "world"}},
            "constraints": [{"type": "pose_target", "pose": goal, "position_tolerance_m": 0.005}],
            "nominal_world": goal,
            "gripper": "open",
            "hold": false,
        })
    };
    serde_json::from_value(serde_json::json!({
        "robot": "dual_arm",
        "start": r.nominal,
        "effectors": [effector("left", 0.05), effector("right", -0.05)],
        "num_knots": 8,
    }))
    .unwrap()
}

fn main() {
    let r = Robot::load("dual_arm").unwrap();
    let m = &r.model;
    let scene = apprentice_sim::scene::load("pick_drop").unwrap();
    let solids: Vec<_> = scene
        .collision_solids(&BTreeMap::new())
        .into_iter()
        .map(|s| {
            let prim = match s.solid {
                Solid::Box { size } => Primitive::Box { size },
                Solid::Cylinder { radius, length } => Primitive::Cylinder { radius, length },
            };
            let (shape, fix) = prim.parry_shape();
            let iso = s.object_from_solid;
            let pose = RPose {
                rotation: iso.rotation.to_rotation_matrix().into_inner(),
                translation: iso.translation.vector,
            }
            .compose(&fix);
            (shape, pose, prim.bounding_radius())
        })
        .collect();
    let pairs = r.collision.checked_pairs();
    let links = r.collision.links().to_vec();
    let reach = 0.06;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
    let configs: Vec<Vec<f64>> = (0..2000)
        .map(|_| {
            (0..m.dof_count())
                .map(|d| {
                    let (lo, hi) = (m.lower_limits()[d], m.upper_limits()[d]);
                    if hi > lo {
                        rng.gen_range(lo..=hi)
                    } else {
                        lo
                    }
                })
                .collect()
        })
        .collect();
    let mut st = m.new_state();
    let (mut fk_t, mut all_t) = (Vec::new(), Vec::new());
    let mut near = 0usize;
    for round in 0..2 {
        for q in &configs {
            let t0 = Instant::now();
            m.forward_kinematics(q, &mut st).unwrap();
            let fk = t0.elapsed().as_secs_f64() * 1e6;
            let t0 = Instant::now();
            m.forward_kinematics(q, &mut st).unwrap();
            let mut n = 0;
            for &(a, b) in &pairs {
                n += usize::from(r.collision.link_proximity(&st, a, b, reach).is_some());
            }
            for &l in &links {
                for (s, p, rad) in &solids {
                    n += usize::from(
                        r.collision
                            .link_shape_proximity(&st, l, s, p, *rad, reach)
                            .is_some(),
                    );
                }
            }
            let all = t0.elapsed().as_secs_f64() * 1e6;
            // The first round warms the caches.
            if round == 1 {
                fk_t.push(fk);
                all_t.push(all);
                near += n;
            }
        }
    }
    let (fk_m, fk_p) = stats(fk_t);
    let (all_m, all_p) = stats(all_t);
    println!(
        "dual_arm in pick_drop: {} checked self pairs, {} links x {} solids; {} configurations",
        pairs.len(),
        links.len(),
        solids.len(),
        configs.len()
    );
    println!("| per knot | median us | p90 us |\n|---|---:|---:|");
    println!("| forward kinematics alone | {fk_m:.1} | {fk_p:.1} |");
    println!("| FK + every distance query of the term | {all_m:.1} | {all_p:.1} |");
    println!(
        "queries alone: {:.1} us median ({:.1}x FK); pairs within {reach} m per knot: {:.2} on average",
        all_m - fk_m,
        (all_m - fk_m) / fk_m,
        near as f64 / configs.len() as f64
    );
    let mut req = two_arm_request(&r);
    // Wall-clock budgets would turn a loaded machine's slow plans into timeouts.
    req.options.time_budget_s = 120.0;
    let mut with = req.clone();
    with.collision = Some(CollisionRequest::default());
    let _ = plan(&r, &req, &Instant::now());
    let (mut free_t, mut coll_t) = (Vec::new(), Vec::new());
    let mut qps = 0;
    for _ in 0..10 {
        let t0 = Instant::now();
        let p = plan(&r, &req, &t0).unwrap();
        free_t.push(t0.elapsed().as_secs_f64() * 1e3);
        assert!(p.status.is_solved());
        let t0 = Instant::now();
        let p = plan(&r, &with, &t0).unwrap();
        coll_t.push(t0.elapsed().as_secs_f64() * 1e3);
        assert!(p.status.is_solved(), "{:?}", p.status);
        qps = p.report.qp_solves;
    }
    let (fm, fp) = stats(free_t);
    let (cm, cp) = stats(coll_t);
    println!("| two-arm plan (8 knots) | median ms | p90 ms |\n|---|---:|---:|");
    println!("| without the collision term | {fm:.1} | {fp:.1} |");
    println!("| with it (self-collision, margin 1 cm, between-knot checks) | {cm:.1} | {cp:.1} |");
    println!(
        "ratio with / without: {:.2}; {qps} QPs with the term",
        cm / fm
    );
}
