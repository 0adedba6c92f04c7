//! Collision-aware planning: a plan that must go around a box, a thin wall between two knots (tunnelling), and a contact the step allows. Every plan
//! is checked independently of the planner's own samples: 200 configurations per segment,
//! interpolated in joint space, against the robot's collision model.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::collision::{
    AllowedContact, CollisionObject, CollisionRequest, CollisionShape,
};
use apprentice_contract::constraints::Constraint;
use apprentice_contract::{Plan, PlanRequest, Pose, Status};
use apprentice_planner::{plan, NoClock};
use apprentice_robot::clearance::motion_clearance;
use apprentice_robot::collision::Primitive;
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::{Pose as RPose, Robot};

mod support;

/// The smallest distance of any link to any world object along the plan (200 configurations per
/// segment, the robot crate's independent check), and the pair.
fn clearance(robot: &Robot, q: &[Vec<f64>], objects: &[CollisionObject]) -> (f64, String) {
    motion_clearance(robot, q, objects, false, 200).unwrap()
}

fn boxed(
    name: &str,
    size: [f64; 3],
    at: Vector3<f64>,
    rot: UnitQuaternion<f64>,
) -> CollisionObject {
    CollisionObject {
        name: name.into(),
        shape: CollisionShape::Box { size },
        pose: Pose::from_parts(at, rot),
        attached_to: None,
    }
}

fn flange_path(robot: &Robot, q: &[Vec<f64>]) -> Vec<Vector3<f64>> {
    let m = &robot.model;
    let ee = m.frame_id("iiwa_link_ee").unwrap();
    let mut st = m.new_state();
    q.iter()
        .map(|qq| {
            m.forward_kinematics(qq, &mut st).unwrap();
            st.translation(ee).unwrap()
        })
        .collect()
}

fn solved(p: &Plan) -> bool {
    p.status.is_solved()
}

fn collision_entries(p: &Plan) -> usize {
    p.report
        .residuals
        .iter()
        .filter(|r| r.constraint == "collision")
        .count()
}

/// An 8-knot reach whose free plan passes through the middle of the path: with a box there the
/// plan goes around it (the planner's report and the dense check agree), and the unchanged
/// request without `collision` still gives the free plan, to the bit.
#[test]
fn a_plan_goes_around_a_box_in_its_path() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("pose_targets", 0);
    req.num_knots = 8;
    let free = plan(&r, &req, &NoClock).unwrap();
    assert!(solved(&free), "{:?}", free.status);
    assert_eq!(collision_entries(&free), 0);
    let path = flange_path(&r, &free.q);
    // A 6 cm cube on the free path, at the first knot where the start and the goal are clear of
    // it by 3 cm (the start cannot move).
    let ob = (2..6)
        .map(|k| {
            boxed(
                "box",
                [0.06, 0.06, 0.06],
                path[k],
                UnitQuaternion::identity(),
            )
        })
        .find(|ob| {
            let at =
                |q: &Vec<f64>| clearance(&r, &[q.clone(), q.clone()], std::slice::from_ref(ob)).0;
            at(&free.q[0]) > 0.03 && at(&free.q[7]) > 0.03
        })
        .expect("a knot away from both ends");
    let (d_free, pair) = clearance(&r, &free.q, std::slice::from_ref(&ob));
    assert!(
        d_free < -0.03,
        "the free plan must pass through the box: {d_free} {pair}"
    );
    let mut with = req.clone();
    with.collision = Some(CollisionRequest {
        self_collision: false,
        objects: vec![ob.clone()],
        ..Default::default()
    });
    let p = plan(&r, &with, &NoClock).unwrap();
    assert!(solved(&p), "{:?}", p.status);
    let (d, pair) = clearance(&r, &p.q, std::slice::from_ref(&ob));
    // The margin is 1 cm; between the planner's checks (1 cm of motion apart) a little of it may
    // be used up, never the contact.
    assert!(d > 0.005, "clearance {d} at {pair}");
    // The report names the nearby pairs in metres; all satisfied.
    let near: Vec<_> = p
        .report
        .residuals
        .iter()
        .filter(|e| e.constraint == "collision")
        .collect();
    assert!(!near.is_empty());
    assert!(near.iter().all(|e| e.satisfied && e.target_frame == "box"));
    assert!(near.iter().any(|e| e.frame.starts_with("iiwa_link_")));
    // Without the term the request is the old one: same plan.
    let again = plan(&r, &req, &NoClock).unwrap();
    assert_eq!(again.q, free.q);
}

/// A thin plate across the path between two knots: checked at the knots only
/// (`max_step_m = 0`) the plan "solves" with its knots either side of the plate and the motion
/// between them through it; with the between-knot checks it does not pass through.
#[test]
fn a_thin_wall_between_two_knots_is_not_tunnelled() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("pose_targets", 0);
    req.num_knots = 3;
    let free = plan(&r, &req, &NoClock).unwrap();
    assert!(solved(&free), "{:?}", free.status);
    let path = flange_path(&r, &free.q);
    // Across the first segment, normal along its flange motion.
    let dir = (path[1] - path[0]).normalize();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &dir).unwrap();
    let wall = boxed("wall", [0.25, 0.25, 0.004], (path[0] + path[1]) / 2.0, rot);
    let (d_free, _) = clearance(&r, &free.q, std::slice::from_ref(&wall));
    assert!(d_free < 0.0, "the free plan must cross the wall: {d_free}");
    let mut knots_only = req.clone();
    knots_only.collision = Some(CollisionRequest {
        self_collision: false,
        max_step_m: 0.0,
        objects: vec![wall.clone()],
        ..Default::default()
    });
    let p = plan(&r, &knots_only, &NoClock).unwrap();
    let (d_knots, pair) = clearance(&r, &p.q, std::slice::from_ref(&wall));
    assert!(
        solved(&p) && d_knots < 0.0,
        "knots only: {:?}, clearance {d_knots} ({pair})",
        p.status
    );
    let mut swept = knots_only.clone();
    swept.collision.as_mut().unwrap().max_step_m = 0.01;
    let p = plan(&r, &swept, &NoClock).unwrap();
    let (d, pair) = clearance(&r, &p.q, std::slice::from_ref(&wall));
    match &p.status {
        Status::Solved => assert!(d > 0.0, "solved through the wall: {d} at {pair}"),
        Status::Infeasible { violated } => {
            assert!(
                violated
                    .iter()
                    .any(|v| v.constraint == "collision" && v.target_frame == "wall"),
                "{violated:?}"
            );
        }
        other => panic!("{other:?}"),
    }
}

/// A peg at the goal the flange must touch: not allowed, the plan cannot reach it and says so,
/// naming the pair; allowed at the last knot only, it reaches it; allowed at the knot before
/// only, it still cannot.
#[test]
fn a_contact_the_step_needs_is_allowed_at_its_knot() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("pose_targets", 0);
    req.num_knots = 4;
    req.options.max_starts = 1;
    let Constraint::PoseTarget(t) = &req.effectors[0].constraints[0] else {
        panic!("pose target expected")
    };
    let goal = t.pose.iso();
    // A 3 cm ball 2 cm beyond the flange along its axis: the flange body overlaps it at the goal.
    let centre = goal.translation.vector + goal.rotation * Vector3::new(0.0, 0.0, -0.02);
    let peg = CollisionObject {
        name: "peg".into(),
        shape: CollisionShape::Sphere { radius: 0.03 },
        pose: Pose::from_parts(centre, UnitQuaternion::identity()),
        attached_to: None,
    };
    let with = |allowed: Vec<AllowedContact>| {
        let mut q = req.clone();
        q.collision = Some(CollisionRequest {
            self_collision: false,
            objects: vec![peg.clone()],
            allowed,
            ..Default::default()
        });
        plan(&r, &q, &NoClock).unwrap()
    };
    // Not allowed: the plan keeps its clearance and cannot reach the target; the report says
    // which, and names the peg beside the flange at the last knot.
    let refused = with(vec![]);
    let Status::Infeasible { violated } = &refused.status else {
        panic!("{:?}", refused.status)
    };
    assert!(
        violated.iter().any(|v| v.constraint == "pose_target"),
        "{violated:?}"
    );
    assert!(refused
        .report
        .residuals
        .iter()
        .any(|e| e.constraint == "collision"
            && e.target_frame == "peg"
            && e.knot == 3
            && e.frame.starts_with("iiwa_link_")));
    let allowed = with(vec![AllowedContact {
        a: "iiwa_link_*".into(),
        b: "peg".into(),
        knots: vec![3],
    }]);
    assert!(solved(&allowed), "{:?}", allowed.status);
    let wrong_knot = with(vec![AllowedContact {
        a: "iiwa_link_*".into(),
        b: "peg".into(),
        knots: vec![2],
    }]);
    assert!(!solved(&wrong_knot), "{:?}", wrong_knot.status);
}

#[test]
fn bad_collision_fields_are_named() {
    let r = Robot::load("iiwa14").unwrap();
    let base = support::request("pose_targets", 0);
    let err = |c: CollisionRequest| {
        let mut q: PlanRequest = base.clone();
        q.collision = Some(c);
        plan(&r, &q, &NoClock).unwrap_err().to_string()
    };
    let ob = boxed(
        "b",
        [0.1, 0.1, 0.1],
        Vector3::new(1.0, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    let e = err(CollisionRequest {
        margin_m: -0.1,
        ..Default::default()
    });
    assert!(e.contains("collision.margin_m"), "{e}");
    let e = err(CollisionRequest {
        objects: vec![CollisionObject {
            shape: CollisionShape::Sphere { radius: 0.0 },
            ..ob.clone()
        }],
        ..Default::default()
    });
    assert!(e.contains("collision.objects[0].shape"), "{e}");
    let e = err(CollisionRequest {
        objects: vec![ob.clone(), ob.clone()],
        ..Default::default()
    });
    assert!(e.contains("collision.objects[1].name"), "{e}");
    let e = err(CollisionRequest {
        objects: vec![CollisionObject {
            attached_to: Some("no_link".into()),
            ..ob.clone()
        }],
        ..Default::default()
    });
    assert!(e.contains("no_link"), "{e}");
    let e = err(CollisionRequest {
        objects: vec![ob.clone()],
        allowed: vec![AllowedContact {
            a: "iiwa_link_7".into(),
            b: "nothing".into(),
            knots: vec![],
        }],
        ..Default::default()
    });
    assert!(e.contains("collision.allowed[0].b"), "{e}");
    let e = err(CollisionRequest {
        objects: vec![ob],
        allowed: vec![AllowedContact {
            a: "iiwa_link_7".into(),
            b: "b".into(),
            knots: vec![5],
        }],
        ..Default::default()
    });
    assert!(e.contains("collision.allowed[0].knots"), "{e}");
}

/// The smallest distance between a link of the left arm and one of the right along the plan
/// (200 configurations per segment), and the pair.
fn cross_arm_clearance(robot: &Robot, q: &[Vec<f64>]) -> (f64, String) {
    let m = &robot.model;
    let name = |f: apprentice_robot::FrameId| m.frame(f).unwrap().name.clone();
    let lefts: Vec<_> = robot
        .collision
        .links()
        .iter()
        .copied()
        .filter(|&l| name(l).starts_with("left_"))
        .collect();
    let rights: Vec<_> = robot
        .collision
        .links()
        .iter()
        .copied()
        .filter(|&l| name(l).starts_with("right_"))
        .collect();
    let mut st = m.new_state();
    let mut best = (f64::INFINITY, String::new());
    for w in q.windows(2) {
        for i in 0..=200 {
            let s = i as f64 / 200.0;
            let qq: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + s * (b - a))
                .collect();
            m.forward_kinematics(&qq, &mut st).unwrap();
            for &a in &lefts {
                for &b in &rights {
                    if let Some(p) = robot.collision.link_proximity(&st, a, b, 1.0) {
                        if p.distance < best.0 {
                            best = (p.distance, format!("{} / {}", name(a), name(b)));
                        }
                    }
                }
            }
        }
    }
    best
}

/// Self-collision on the dual-arm robot: both hands sent to points 10 cm apart in front of the
/// torso (position only). Without the term the two open grippers (16 cm wide along their
/// closing axes) end inside each other; with it the plan keeps every cross-arm pair apart, so
/// the robot's allowed-collision list must leave those pairs checked.
#[test]
fn the_two_arms_plans_avoid_each_other() {
    let r = Robot::load("dual_arm").unwrap();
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
    let req: PlanRequest = serde_json::from_value(serde_json::json!({
        "robot": "dual_arm",
        "start": r.nominal,
        "effectors": [effector("left", 0.05), effector("right", -0.05)],
        "num_knots": 8,
    }))
    .unwrap();
    let free = plan(&r, &req, &NoClock).unwrap();
    assert!(solved(&free), "{:?}", free.status);
    let (d_free, pair_free) = cross_arm_clearance(&r, &free.q);
    assert!(
        d_free < 0.0,
        "the free plan must collide: {d_free} {pair_free}"
    );
    let mut with = req.clone();
    with.collision = Some(CollisionRequest::default());
    let p = plan(&r, &with, &NoClock).unwrap();
    assert!(solved(&p), "{:?}", p.status);
    let (d, pair) = cross_arm_clearance(&r, &p.q);
    println!("free plan: {d_free:.4} m at {pair_free}; with the term: {d:.4} m at {pair}");
    assert!(d > 0.005, "clearance {d} at {pair}");
    // The report names cross-arm pairs it kept apart.
    assert!(p.report.residuals.iter().any(|e| {
        let sides = [e.frame.split('_').next(), e.target_frame.split('_').next()];
        e.constraint == "collision"
            && e.satisfied
            && sides.contains(&Some("left"))
            && sides.contains(&Some("right"))
    }));
}

/// A 4 cm box `gap` from `link` at the configuration `q`: placed 0.3 m out from the link's
/// origin along `dir`, then moved along the witness normal until that link's distance is `gap`.
fn box_beside(
    robot: &Robot,
    q: &[f64],
    link: &str,
    dir: Vector3<f64>,
    gap: f64,
) -> CollisionObject {
    let m = &robot.model;
    let mut st = m.new_state();
    m.forward_kinematics(q, &mut st).unwrap();
    let l = m.frame_id(link).unwrap();
    let mut at = st.translation(l).unwrap() + 0.3 * dir;
    let (s, fix) = Primitive::Box {
        size: [0.04, 0.04, 0.04],
    }
    .parry_shape();
    for _ in 0..20 {
        let pose = RPose {
            rotation: apprentice_robot::nalgebra::Matrix3::identity(),
            translation: at,
        }
        .compose(&fix);
        let p = robot
            .collision
            .link_shape_proximity(&st, l, &s, &pose, 2.0, 1.0)
            .unwrap();
        if (p.distance - gap).abs() < 1e-7 {
            break;
        }
        at -= p.normal * (p.distance - gap);
    }
    boxed("box", [0.04, 0.04, 0.04], at, UnitQuaternion::identity())
}

/// "Do not get worse": a pair already closer than the margin at the start (knot 0, which no
/// plan can move) keeps the distance it starts at. A box 3 mm from the fixed base link made every
/// plan infeasible (1 cm margin, distance constant); now the plan solves and the report says the
/// pair started under the margin. A box 4 mm from link 3, which the plan moves: the dense check
/// never sees it closer than it started (less the between-check allowance).
#[test]
fn a_pair_starting_inside_the_margin_is_kept_no_closer() {
    let r = Robot::load("iiwa14").unwrap();
    let mut req = support::request("pose_targets", 0);
    req.num_knots = 6;
    for (link, gap) in [("iiwa_link_0", 0.003), ("iiwa_link_3", 0.004)] {
        // The first side where the box is nearest to that link.
        let still = [req.start.clone(), req.start.clone()];
        let ob = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
        ]
        .into_iter()
        .map(|dir| box_beside(&r, &req.start, link, dir, gap))
        .find(|ob| {
            let (d0, _) = clearance(&r, &still, std::slice::from_ref(ob));
            (d0 - gap).abs() < 1e-4
        })
        .expect("a side of the link with room for the box");
        let mut with = req.clone();
        with.collision = Some(CollisionRequest {
            self_collision: false,
            objects: vec![ob.clone()],
            ..Default::default()
        });
        let p = plan(&r, &with, &NoClock).unwrap();
        assert!(solved(&p), "{link}: {:?}", p.status);
        let (d, pair) = clearance(&r, &p.q, std::slice::from_ref(&ob));
        assert!(d > gap - 0.002, "{link}: {d} at {pair}, started at {gap}");
        assert!(
            p.report
                .residuals
                .iter()
                .any(|e| e.constraint == "collision"
                    && e.frame == link
                    && e.satisfied
                    && e.detail.contains("kept no closer")),
            "{link}: {:?}",
            p.report
                .residuals
                .iter()
                .filter(|e| e.constraint == "collision")
                .collect::<Vec<_>>()
        );
    }
}
