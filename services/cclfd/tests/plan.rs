#![allow(clippy::unwrap_used, clippy::expect_used)]
//! A sampled sequence of the repaired pour as planner requests: the predicates mapped onto the
//! contract's catalogue, checked against the waypoints' own poses; unmappable ones refused by
//! name.

use std::path::Path;

use apprentice_cclfd::model::{learn, sample, Arm, LearnParams, Waypoint};
use apprentice_cclfd::plan::{plan_request, to_contract, PlanMapError, HEIGHT_MARGIN_M};
use apprentice_cclfd::Demonstration;
use apprentice_contract::cclfd::{Axis, CclfdModel, ConstraintDef, ConstraintKind, ItemDef};
use apprentice_contract::{Constraint, Pose};
use apprentice_robot::Robot;

fn pour() -> CclfdModel {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cup_pour_repair");
    let cfg = apprentice_cclfd::config::load(&data.join("config.json")).unwrap();
    let demos = Demonstration::load_dir(&data.join("raw")).unwrap();
    learn("pour", &cfg, &demos, &LearnParams::default()).unwrap()
}

fn pose_of(arm: &mut Arm<'_>, q: &[f64]) -> Pose {
    let p = arm.pose(q).unwrap().unwrap();
    Pose::from_parts(p.position, p.orientation)
}

#[test]
fn each_waypoint_becomes_a_request_with_its_predicates_as_catalogue_constraints() {
    let model = pour();
    let robot = Robot::load("sawyer").unwrap();
    let s = sample(&model, &robot, 1).unwrap();
    assert_eq!(s.waypoints.len(), 14);
    let start = robot.pose("cup_pour_start").unwrap().q.clone();
    let mut arm = Arm::new(&robot, &model.frame, &model.joints).unwrap();
    let mut held_upright = 0;
    for (i, w) in s.waypoints.iter().enumerate() {
        let prev = i.checked_sub(1).map(|p| &s.waypoints[p]);
        let r = plan_request(&model, &robot, &start, prev, w, i, 7).unwrap();
        assert_eq!(
            (r.robot.as_str(), r.task.as_str(), r.step),
            ("sawyer", "pour", i)
        );
        assert_eq!(r.start, start);
        assert_eq!(r.fixed_joints, ["head_pan"]);
        assert_eq!(r.options.seed, 7);
        let nominal = r.nominal.as_ref().unwrap();
        for (j, v) in model.joints.iter().zip(&w.q) {
            assert_eq!(nominal[robot.model.dof_index(j).unwrap()], *v);
        }
        let at = pose_of(&mut arm, &w.q);
        let e = &r.effectors[0];
        assert_eq!(e.ee_frame, "right_hand");
        assert_eq!(e.nominal_world, at);
        // A pose target at the waypoint, then one constraint per predicate, in id order.
        assert_eq!(e.constraints.len(), 1 + w.constraints.len());
        assert!(matches!(&e.constraints[0], Constraint::PoseTarget(t) if t.pose == at));
        for (c, id) in e.constraints[1..].iter().zip(&w.constraints) {
            let res = c.residual(&at);
            match (id, c) {
                // upright: the hand's x axis on the 2018 upright orientation's, 17 degrees; the
                // sampled waypoint holds the 20 degree predicate, so it is within 3 of the lock.
                (2, Constraint::AxisLock(l)) => {
                    assert_eq!(l.effector_axis, [1.0, 0.0, 0.0]);
                    let want = [0.015606, -0.020207, 0.999674];
                    for (a, b) in l.frame_axis.iter().zip(want) {
                        assert!((a - b).abs() < 1e-5, "{l:?}");
                    }
                    assert!((l.tolerance_rad.to_degrees() - 17.0).abs() < 1e-9);
                    assert!(l.deviation(&at) < 20f64.to_radians());
                    assert!(res.rotation_rad < 3f64.to_radians() + 1e-12);
                }
                // height: |z| >= 0.25 as the half-space z >= 0.26 (the waypoint is above).
                (1, Constraint::Tsr(t)) => {
                    assert!(at.translation().z >= 0.25);
                    assert!((t.position_bounds_m[2].lo - (0.25 + HEIGHT_MARGIN_M)).abs() < 1e-12);
                    assert!(res.position_m <= HEIGHT_MARGIN_M && res.rotation_rad == 0.0);
                }
                other => panic!("constraint {id} mapped to {other:?}"),
            }
        }
        // Constraints of both ends hold at every knot.
        let shared: Vec<u32> = prev
            .map(|p| {
                p.constraints
                    .iter()
                    .copied()
                    .filter(|c| w.constraints.contains(c))
                    .collect()
            })
            .unwrap_or_default();
        match r.knot_constraints.as_slice() {
            [] => assert!(shared.is_empty(), "step {i}"),
            [k] => {
                assert_eq!(k.constraints.len(), shared.len());
                assert!(k.knots.is_empty());
                if shared.contains(&2) {
                    held_upright += 1;
                }
            }
            more => panic!("{more:?}"),
        }
        assert!(r.duration_s.unwrap() >= 1.0);
    }
    assert!(held_upright >= 5, "{held_upright}");
}

#[test]
fn over_maps_to_a_box_on_the_item_and_perimeter_and_unknown_ids_are_refused_by_name() {
    let mut model = pour();
    let plate = [0.87, -0.33, -0.17];
    model.config.items.push(ItemDef {
        id: 5,
        class: "StaticItem".into(),
        name: Some("plate".into()),
        pose: Some(Pose::from_parts(
            plate.into(),
            nalgebra::UnitQuaternion::identity(),
        )),
        upright_pose: None,
        perimeter: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
    });
    model.config.constraints.push(ConstraintDef {
        id: 7,
        class: "OverUnderConstraint".into(),
        button: None,
        kind: ConstraintKind::OverUnder {
            above_item: 1,
            below_item: 5,
            threshold_distance: 0.1,
            axis: Axis::Z,
        },
    });
    model.config.constraints.push(ConstraintDef {
        id: 8,
        class: "PerimeterConstraint".into(),
        button: None,
        kind: ConstraintKind::Perimeter {
            perimeter_item: 5,
            traversing_item: 1,
            inside: true,
            axis: Axis::Z,
        },
    });
    let robot = Robot::load("sawyer").unwrap();
    let mut arm = Arm::new(&robot, &model.frame, &model.joints).unwrap();
    let q = robot.pose("cup_pour_start").unwrap().q[..7].to_vec();
    let at = arm.pose(&q).unwrap().unwrap();
    let Constraint::Tsr(t) = to_contract(&model, 1, 7, &at).unwrap() else {
        panic!()
    };
    assert_eq!(t.origin.translation(), nalgebra::Vector3::from(plate));
    let half = 0.1 / std::f64::consts::SQRT_2;
    assert!((t.position_bounds_m[0].hi - half).abs() < 1e-12);
    assert!((t.position_bounds_m[1].lo + half).abs() < 1e-12);
    assert_eq!(t.position_bounds_m[2].lo, 0.0);
    let over = Pose::from_parts(
        nalgebra::Vector3::new(0.9, -0.3, 0.1),
        nalgebra::UnitQuaternion::identity(),
    );
    let beside = Pose::from_parts(
        nalgebra::Vector3::new(0.9, -0.1, 0.1),
        nalgebra::UnitQuaternion::identity(),
    );
    assert_eq!(t.residual(&over).position_m, 0.0);
    assert!((t.residual(&beside).position_m - (0.23 - half)).abs() < 1e-9);

    let e = to_contract(&model, 1, 8, &at).unwrap_err();
    assert!(
        matches!(&e, PlanMapError::Unsupported { id: 8, class, .. } if class == "PerimeterConstraint"),
        "{e}"
    );
    assert!(e
        .to_string()
        .starts_with("constraint 8 (PerimeterConstraint) has no planner form"));
    let w = Waypoint {
        keyframe: 3,
        kind: apprentice_cclfd::KeyframeType::Regular,
        q,
        constraints: vec![9],
        log_likelihood: 0.0,
    };
    let start = robot.pose("cup_pour_start").unwrap().q.clone();
    let e = plan_request(&model, &robot, &start, None, &w, 0, 0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "waypoint of keyframe 3 names constraint 9, which the model's config does not define"
    );
    let e = plan_request(&model, &robot, &start[..3], None, &w, 0, 0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "start configuration has 3 coordinates, robot sawyer has 8"
    );
}
