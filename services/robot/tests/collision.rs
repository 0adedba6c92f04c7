//! Collision geometry: the shipped robots' shapes, parry's signed distances through our poses
//! (URDF cylinders along z), `[collision]` validation, the sampling setup assistant and the
//! generated TOML block.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_robot::collision::{
    allowed_by_sampling, proximity, search_contact, write_setup_block, AllowedReason, ShapeSource,
    SETUP_BEGIN, SETUP_END,
};
use apprentice_robot::nalgebra::{Matrix3, Vector3};
use apprentice_robot::{
    CollisionModel, ConfigError, Pose, Primitive, Robot, RobotError, ShapeConfig,
};

fn at(x: f64, y: f64, z: f64) -> Pose {
    Pose {
        rotation: Matrix3::identity(),
        translation: Vector3::new(x, y, z),
    }
}

#[test]
fn every_shipped_robot_has_collision_geometry() {
    // (robot, shapes, of which from the TOML)
    for (name, shapes, toml) in [
        ("iiwa14", 11, 8),
        ("dual_arm", 30, 16),
        ("sawyer", 17, 0),
        ("atlas", 19, 19),
    ] {
        let r = Robot::load(name).unwrap();
        let cm = &r.collision;
        assert_eq!(cm.shapes().len(), shapes, "{name}");
        let from_toml = cm
            .shapes()
            .iter()
            .filter(|s| s.source == ShapeSource::Toml)
            .count();
        assert_eq!(from_toml, toml, "{name}");
        // The generated allowed list leaves pairs to check.
        assert!(!cm.checked_pairs().is_empty(), "{name}");
    }
    // Every moving link of the iiwa carries geometry now (links 6 and 7 from the TOML).
    let r = Robot::load("iiwa14").unwrap();
    for l in 0..=7 {
        let f = r.model.frame_id(&format!("iiwa_link_{l}")).unwrap();
        assert!(!r.collision.shapes_of(f).is_empty(), "iiwa_link_{l}");
    }
}

#[test]
fn signed_distance_and_witness_points_of_two_boxes() {
    let (b, _) = Primitive::Box {
        size: [0.2, 0.2, 0.2],
    }
    .parry_shape();
    let p = proximity(&b, &at(0.0, 0.0, 0.0), &b, &at(0.5, 0.0, 0.0), 1.0).unwrap();
    assert!((p.distance - 0.3).abs() < 1e-9, "{p:?}");
    assert!((p.point_a.x - 0.1).abs() < 1e-9 && (p.point_b.x - 0.4).abs() < 1e-9);
    assert!((p.normal - Vector3::x()).norm() < 1e-9);
    // Penetrating by 5 cm: negative distance.
    let p = proximity(&b, &at(0.0, 0.0, 0.0), &b, &at(0.15, 0.0, 0.0), 1.0).unwrap();
    assert!((p.distance + 0.05).abs() < 1e-9, "{p:?}");
    // Beyond the query distance: none.
    assert!(proximity(&b, &at(0.0, 0.0, 0.0), &b, &at(0.5, 0.0, 0.0), 0.2).is_none());
}

#[test]
fn cylinders_run_along_z_as_in_urdf() {
    let cyl = Primitive::Cylinder {
        radius: 0.1,
        length: 0.4,
    };
    let (c, fix) = cyl.parry_shape();
    let (ball, _) = Primitive::Sphere { radius: 0.05 }.parry_shape();
    let above = proximity(&c, &fix, &ball, &at(0.0, 0.0, 0.5), 1.0).unwrap();
    assert!((above.distance - 0.25).abs() < 1e-6, "{above:?}");
    let beside = proximity(&c, &fix, &ball, &at(0.5, 0.0, 0.0), 1.0).unwrap();
    assert!((beside.distance - 0.35).abs() < 1e-6, "{beside:?}");
    let capsule = Primitive::Capsule {
        radius: 0.1,
        length: 0.4,
    };
    let (c, fix) = capsule.parry_shape();
    let above = proximity(&c, &fix, &ball, &at(0.0, 0.0, 0.5), 1.0).unwrap();
    assert!((above.distance - 0.15).abs() < 1e-6, "{above:?}");
}

#[test]
fn self_contacts_are_found_and_allowed_pairs_skipped() {
    let r = Robot::load("iiwa14").unwrap();
    let m = &r.model;
    let mut st = m.new_state();
    // Nominal posture: the overlapping shells of neighbours are allowed, nothing is reported.
    m.forward_kinematics(&r.nominal, &mut st).unwrap();
    assert_eq!(r.collision.self_contacts(&st, 0.0), vec![]);
    // Within 80 cm: the checked pairs only (the base against the forearm and flange), each with
    // a positive distance.
    let near = r.collision.self_contacts(&st, 0.8);
    assert!(!near.is_empty());
    for (a, b, p) in &near {
        assert!(r.collision.allowed(*a, *b).is_none());
        assert!(p.distance > 0.0 && p.distance < 0.8, "{p:?}");
    }
}

#[test]
fn sampling_finds_adjacent_always_and_never_pairs_deterministically() {
    let r = Robot::load("iiwa14").unwrap();
    let a = allowed_by_sampling(&r.model, &r.collision, &r.nominal, 2000, 7);
    let b = allowed_by_sampling(&r.model, &r.collision, &r.nominal, 2000, 7);
    assert_eq!(a, b);
    assert_eq!(a.samples, 2000);
    // 8 links with geometry: 28 pairs.
    assert_eq!(a.pairs, 28);
    let reason = |x: &str, y: &str| {
        a.allowed
            .iter()
            .find(|p| (p.a == x && p.b == y) || (p.a == y && p.b == x))
            .map(|p| p.reason)
    };
    for l in 0..7 {
        assert_eq!(
            reason(&format!("iiwa_link_{l}"), &format!("iiwa_link_{}", l + 1)),
            Some(AllowedReason::Adjacent),
            "link {l}"
        );
    }
    // The flange can fold back onto the base: in contact in some samples, so it stays checked.
    assert_eq!(reason("iiwa_link_0", "iiwa_link_7"), None);
    // The flange's TOML cylinder overlaps link 5's shell at the nominal posture.
    assert_eq!(
        reason("iiwa_link_5", "iiwa_link_7"),
        Some(AllowedReason::Default)
    );
    // Counts: an always pair was in contact in all samples, a never pair in none.
    for p in &a.allowed {
        match p.reason {
            AllowedReason::Always => assert_eq!(p.contacts, 2000),
            AllowedReason::Never => assert_eq!(p.contacts, 0),
            _ => {}
        }
    }
}

/// Cross-arm pairs of the dual-arm robot: uniform sampling alone lists (almost) all of them
/// `never`; the contact search brings the ones that can touch into contact, so they stay checked.
#[test]
fn dual_arm_cross_arm_pairs_that_can_touch_stay_checked() {
    let r = Robot::load("dual_arm").unwrap();
    let name = |f: apprentice_robot::FrameId| r.model.frames()[f.index()].name.clone();
    let cross = |a: &str, b: &str| {
        (a.starts_with("left_") && b.starts_with("right_"))
            || (a.starts_with("right_") && b.starts_with("left_"))
    };
    let report = allowed_by_sampling(&r.model, &r.collision, &r.nominal, 300, 3);
    let never_cross: Vec<&_> = report
        .allowed
        .iter()
        .filter(|p| p.reason == AllowedReason::Never && cross(&p.a, &p.b))
        .collect();
    let searched_cross = report
        .found_by_search
        .iter()
        .filter(|(a, b)| cross(a, b))
        .count();
    // 11 x 11 links with geometry on the two arms.
    assert!(searched_cross >= 40, "{searched_cross} found by the search");
    println!(
        "cross-arm pairs: {searched_cross} brought into contact by the search, {} never",
        never_cross.len()
    );
    for (a, b) in [
        ("left_gripper_palm", "right_gripper_palm"),
        ("left_iiwa_link_7", "right_iiwa_link_7"),
        ("left_iiwa_link_5", "right_iiwa_link_6"),
    ] {
        assert!(
            report
                .found_by_search
                .iter()
                .any(|(x, y)| (x == a && y == b) || (x == b && y == a)),
            "{a} / {b}"
        );
    }
    // The two arm bases are bolted to the torso 0.44 m apart: never in contact.
    let bases = report
        .allowed
        .iter()
        .find(|p| {
            (p.a == "left_iiwa_link_0" && p.b == "right_iiwa_link_0")
                || (p.a == "right_iiwa_link_0" && p.b == "left_iiwa_link_0")
        })
        .map(|p| p.reason);
    assert_eq!(bases, Some(AllowedReason::Never));

    // The shipped list (generated with the search) checks the cross-arm pairs that can touch, and
    // the search's configuration is a real contact.
    let checked: Vec<_> = r
        .collision
        .checked_pairs()
        .into_iter()
        .filter(|&(a, b)| cross(&name(a), &name(b)))
        .collect();
    assert!(
        checked.len() >= 40,
        "{} cross-arm pairs checked",
        checked.len()
    );
    let palm = |side: &str| r.model.frame_id(&format!("{side}_gripper_palm")).unwrap();
    let (a, b) = (palm("left"), palm("right"));
    assert!(checked.contains(&(a.min(b), a.max(b))));
    let frozen = Default::default();
    let q = search_contact(&r.model, &r.collision, a, b, &r.nominal, &frozen).unwrap();
    assert!(r.model.within_limits(&q, 1e-12));
    let mut st = r.model.new_state();
    r.model.forward_kinematics(&q, &mut st).unwrap();
    let p = r.collision.link_proximity(&st, a, b, 0.0).unwrap();
    assert!(p.distance < 0.0, "{p:?}");
}

#[test]
fn the_setup_block_is_replaced_and_the_rest_kept() {
    let r = Robot::load("iiwa14").unwrap();
    let report = allowed_by_sampling(&r.model, &r.collision, &r.nominal, 50, 1);
    let original = "name = \"x\" # a comment\n\n[nominal]\nj = 1.0\n";
    let once = write_setup_block(original, &report).unwrap();
    assert!(once.starts_with(original));
    assert!(once.contains(SETUP_BEGIN) && once.contains(SETUP_END));
    let entries = once.matches("[[collision.allowed]]").count();
    assert_eq!(entries, report.allowed.len());
    // Idempotent, and text after the block survives a rerun.
    let with_tail = format!("{once}\n# tail\n");
    let twice = write_setup_block(&with_tail, &report).unwrap();
    assert_eq!(twice, with_tail);
    // A stray entry outside the block is refused, the input untouched.
    let stray =
        format!("{original}[[collision.allowed]]\na = \"p\"\nb = \"q\"\nreason = \"user\"\n");
    assert!(matches!(
        write_setup_block(&stray, &report),
        Err(ConfigError::Invalid { .. })
    ));
    // Half a block is refused too.
    let half = format!("{original}{SETUP_BEGIN}\n");
    assert!(write_setup_block(&half, &report).is_err());
}

const URDF: &str = r#"<robot name="two">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="upper"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision></link>
  <link name="bare"/>
  <link name="meshy"><collision><geometry><mesh filename="x.stl"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <joint name="j2" type="fixed"><parent link="upper"/><child link="bare"/></joint>
  <joint name="j3" type="fixed"><parent link="upper"/><child link="meshy"/></joint>
</robot>"#;

const MESHY: &str = "[[collision.shapes]]\nlink = \"meshy\"\nkind = \"sphere\"\nsize = [0.05]\n";

fn config_error(extra: &str) -> (String, String) {
    let toml = format!("name = \"two\"\n{extra}");
    match Robot::from_strs(&toml, URDF) {
        Err(RobotError::Config { source, .. }) => match source {
            ConfigError::Invalid { key, detail } => (key, detail),
            ConfigError::UnknownLink { key, link } => (key, link),
            ConfigError::Toml { message } => ("toml".into(), message),
            other => panic!("{other:?}"),
        },
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn collision_config_errors_name_the_key() {
    // A link with only a mesh needs primitives.
    let (key, detail) = config_error("");
    assert_eq!(key, "collision.shapes");
    assert!(detail.contains("meshy"), "{detail}");
    // With them it loads: box, cylinder, sphere.
    let r = Robot::from_strs(&format!("name = \"two\"\n{MESHY}"), URDF).unwrap();
    assert_eq!(r.collision.shapes().len(), 3);
    let cases = [
        ("[[collision.shapes]]\nlink = \"nope\"\nkind = \"box\"\nsize = [1, 1, 1]\n", "collision.shapes[1].link"),
        ("[[collision.shapes]]\nlink = \"bare\"\nkind = \"cone\"\nsize = [1]\n", "collision.shapes[1].kind"),
        ("[[collision.shapes]]\nlink = \"bare\"\nkind = \"box\"\nsize = [1, 1]\n", "collision.shapes[1].size"),
        ("[[collision.shapes]]\nlink = \"bare\"\nkind = \"sphere\"\nsize = [-0.1]\n", "collision.shapes[1].size"),
        ("[[collision.allowed]]\na = \"base\"\nb = \"nope\"\nreason = \"user\"\n", "collision.allowed[0].b"),
        ("[[collision.allowed]]\na = \"base\"\nb = \"bare\"\nreason = \"user\"\n", "collision.allowed[0].b"),
        ("[[collision.allowed]]\na = \"base\"\nb = \"base\"\nreason = \"user\"\n", "collision.allowed[0].b"),
        ("[[collision.allowed]]\na = \"base\"\nb = \"upper\"\nreason = \"maybe\"\n", "collision.allowed[0].reason"),
        ("[[collision.allowed]]\na = \"base\"\nb = \"upper\"\nreason = \"user\"\n[[collision.allowed]]\na = \"upper\"\nb = \"base\"\nreason = \"user\"\n", "collision.allowed[1].b"),
    ];
    for (extra, want) in cases {
        let (key, detail) = config_error(&format!("{MESHY}{extra}"));
        assert_eq!(key, want, "{extra}: {detail}");
    }
    // `replace_urdf`: the link's URDF cylinder is dropped for its TOML sphere; a link it names must
    // exist and have TOML shapes.
    let upper = "[[collision.shapes]]\nlink = \"upper\"\nkind = \"sphere\"\nsize = [0.02]\n";
    let r = Robot::from_strs(
        &format!("name = \"two\"\n[collision]\nreplace_urdf = [\"upper\"]\n{MESHY}{upper}"),
        URDF,
    )
    .unwrap();
    let f = r.model.frame_id("upper").unwrap();
    let on_upper = r.collision.shapes_of(f);
    assert_eq!(r.collision.shapes().len(), 3);
    assert_eq!(on_upper.len(), 1);
    assert_eq!(
        r.collision.shapes()[on_upper[0]].primitive,
        Primitive::Sphere { radius: 0.02 }
    );
    let (key, link) = config_error(&format!("[collision]\nreplace_urdf = [\"nope\"]\n{MESHY}"));
    assert_eq!(
        (key.as_str(), link.as_str()),
        ("collision.replace_urdf[0]", "nope")
    );
    let (key, detail) = config_error(&format!("[collision]\nreplace_urdf = [\"upper\"]\n{MESHY}"));
    assert_eq!(key, "collision.replace_urdf[0]");
    assert!(detail.contains("no [[collision.shapes]]"), "{detail}");
    // Unknown keys are TOML errors naming the key.
    let (key, detail) = config_error(&format!("{MESHY}[collision]\nmargin = 1\n"));
    assert_eq!(key, "toml");
    assert!(detail.contains("margin"), "{detail}");
    // A valid allowed pair takes effect.
    let r = Robot::from_strs(
        &format!("name = \"two\"\n{MESHY}[[collision.allowed]]\na = \"upper\"\nb = \"base\"\nreason = \"adjacent\"\n"),
        URDF,
    )
    .unwrap();
    let f = |n: &str| r.model.frame_id(n).unwrap();
    assert_eq!(
        r.collision.allowed(f("base"), f("upper")),
        Some(AllowedReason::Adjacent)
    );
    assert_eq!(
        r.collision.checked_pairs(),
        vec![(f("base"), f("meshy")), (f("upper"), f("meshy"))]
    );
}

/// dual_arm's iiwa links 0, 3 and 4 use `[[collision.shapes]]` fitted to the iiwa14 meshes
/// (`replace_urdf`) instead of the upstream URDF's enveloping cylinders. At the last knot of the
/// pick-drop step-3 plan that could not reach its target (trial 2, seed 0, with the term: the
/// right arm's link 0 / link 3 held at the 5 mm margin, the hand 21.4 mm short), the URDF's
/// cylinders are 5.0 mm apart; the fitted shapes leave more room.
#[test]
fn dual_arm_fitted_iiwa_shapes_free_the_pick_drop_blocking_pair() {
    let r = Robot::load("dual_arm").unwrap();
    #[rustfmt::skip]
    let q = [
        0.4921, -0.635, 1.875, -2.066, 1.469, 1.094, -0.482, 1.629, 0.04, 0.04,
        0.4843, 2.0675, -1.2016, -2.0944, 1.1262, -1.7242, -3.0543, 0.0008, 0.0008,
    ];
    let mut st = r.model.new_state();
    r.model.forward_kinematics(&q, &mut st).unwrap();
    let f = |n: &str| r.model.frame_id(n).unwrap();
    let (a, b) = (f("right_iiwa_link_0"), f("right_iiwa_link_3"));
    let fitted = r.collision.link_proximity(&st, a, b, 1.0).unwrap().distance;
    // The same robot with the URDF's primitives on the replaced links.
    let urdf = urdf_rs::read_from_string(&r.urdf).unwrap();
    let mut cfg = r.config.collision.clone();
    let replaced = std::mem::take(&mut cfg.replace_urdf);
    cfg.shapes.retain(|s| !replaced.contains(&s.link));
    let upstream = CollisionModel::build(&urdf, &r.model, &cfg).unwrap();
    let before = upstream.link_proximity(&st, a, b, 1.0).unwrap().distance;
    println!("right link 0 / link 3: URDF cylinders {before:.4} m, fitted {fitted:.4} m");
    assert!((before - 0.0050).abs() < 2e-4, "{before}");
    assert!((fitted - 0.0520).abs() < 2e-4, "{fitted}");
}

/// The pick-drop drop (step 4) plans that miss their target hold the right forearm (link 5) at the
/// margin against the torso with joint 5 at its limit (trial 8, last knot of the first request).
#[test]
fn dual_arm_pick_drop_drop_knot_torso_pair() {
    let r = Robot::load("dual_arm").unwrap();
    #[rustfmt::skip]
    let q = [
        -0.7327, -0.6406, 1.8735, -2.0662, 1.4661, 1.0947, -0.4822, 1.6292, 0.04, 0.04,
        -0.3397, 1.8043, -0.0665, -1.7366, 2.9652, 0.4077, -1.7327, 0.0, 0.0,
    ];
    let mut st = r.model.new_state();
    r.model.forward_kinematics(&q, &mut st).unwrap();
    let f = |n: &str| r.model.frame_id(n).unwrap();
    let d = |a: &str, b: &str| {
        r.collision
            .link_proximity(&st, f(a), f(b), 1.0)
            .unwrap()
            .distance
    };
    let urdf = urdf_rs::read_from_string(&r.urdf).unwrap();
    let mut cfg = r.config.collision.clone();
    let replaced = std::mem::take(&mut cfg.replace_urdf);
    cfg.shapes.retain(|s| !replaced.contains(&s.link));
    let upstream = CollisionModel::build(&urdf, &r.model, &cfg).unwrap();
    let du = |a: &str, b: &str| {
        upstream
            .link_proximity(&st, f(a), f(b), 1.0)
            .unwrap()
            .distance
    };
    // Link 5 keeps the URDF's cylinder, which at this knot is on the torso's side already no
    // larger than the mesh's bounds allow (a shape fitted to them, a 0.136 m tube plus the bounding
    // box of its +y half, came 2.6 mm inside the torso here); the fitted links 0, 3, 4 and 6 are
    // not involved. So the drop is held by the torso box (this project's design) with joint 5 at
    // its limit, not by the iiwa primitives.
    for (a, b, want) in [
        ("torso", "right_iiwa_link_5", 0.0050),
        ("torso", "right_iiwa_link_6", 0.0090),
        ("torso", "right_gripper_palm", 0.0005),
    ] {
        println!(
            "{a} / {b}: upstream {:.4} m, shipped {:.4} m",
            du(a, b),
            d(a, b)
        );
        assert!((d(a, b) - want).abs() < 2e-4, "{a} / {b}: {}", d(a, b));
        assert!((du(a, b) - d(a, b)).abs() < 1e-9, "{a} / {b}");
    }
    let j5 = r
        .model
        .dofs()
        .iter()
        .position(|x| x.name == "right_iiwa_joint_5")
        .unwrap();
    assert!(r.model.dofs()[j5].upper - q[j5] < 2e-3);
}

/// The tray's two-hand grasp (step 1) plans end with the wrists and flanges at the margin against
/// the table slab (trial 2, the last knot of the first request): the slab is the tray scene's
/// `table_z` 0.84, the stand's top, over apprentice_scene's table extent (x 0.35..1.2, y
/// -0.8..0.8, 0.05 thick). The fitted shapes move these distances by 2.5-3.3 mm either way (the
/// wrist capsule slimmer, the flange cylinder and link 4's cap box larger) against a 28-36 mm
/// miss: the grasp 1 cm above the slab is the layout, not the shapes.
#[test]
#[allow(clippy::approx_constant)] // the old TOML's 1.5708, as shipped
fn dual_arm_tray_grasp_knot_wrists_against_the_table() {
    let r = Robot::load("dual_arm").unwrap();
    #[rustfmt::skip]
    let q = [
        -0.0233, -0.2385, 1.5426, -1.5587, 1.5093, -1.588, -1.4594, 2.8393, 0.04, 0.0101,
        -0.5321, 1.2073, 0.2177, -1.0452, 2.7356, -0.987, -1.7815, 0.04, 0.0297,
    ];
    let mut st = r.model.new_state();
    r.model.forward_kinematics(&q, &mut st).unwrap();
    let (slab, fix) = Primitive::Box {
        size: [0.85, 1.6, 0.05],
    }
    .parry_shape();
    let pose = at(0.775, 0.0, 0.84 - 0.025).compose(&fix);
    // The previous shapes: the URDF's cylinders on links 0, 3 and 4, the old wrist capsule and
    // flange cylinder.
    let urdf = urdf_rs::read_from_string(&r.urdf).unwrap();
    let mut cfg = r.config.collision.clone();
    let replaced = std::mem::take(&mut cfg.replace_urdf);
    cfg.shapes.retain(|s| {
        !replaced.contains(&s.link) && !s.link.ends_with("link_6") && !s.link.ends_with("link_7")
    });
    for side in ["left", "right"] {
        cfg.shapes.push(ShapeConfig {
            link: format!("{side}_iiwa_link_6"),
            kind: "capsule".into(),
            size: vec![0.07, 0.06],
            xyz: [0.0, 0.02, 0.0],
            rpy: [1.5708, 0.0, 0.0],
        });
        cfg.shapes.push(ShapeConfig {
            link: format!("{side}_iiwa_link_7"),
            kind: "cylinder".into(),
            size: vec![0.05, 0.04],
            xyz: [0.0, 0.0, 0.02],
            rpy: [0.0; 3],
        });
    }
    let before = CollisionModel::build(&urdf, &r.model, &cfg).unwrap();
    let f = |n: &str| r.model.frame_id(n).unwrap();
    let d = |cm: &CollisionModel, l: &str| {
        cm.link_shape_proximity(&st, f(l), &slab, &pose, 2.0, 1.0)
            .unwrap()
            .distance
    };
    for (l, want_before, want_after) in [
        ("right_iiwa_link_6", -0.0058, -0.0028),
        ("right_iiwa_link_7", 0.0075, 0.0050),
        ("left_iiwa_link_5", 0.0049, 0.0049),
        ("left_iiwa_link_6", 0.0017, 0.0050),
        ("right_iiwa_link_4", 0.0078, 0.0050),
    ] {
        println!(
            "{l} / table: before {:.4} m, after {:.4} m",
            d(&before, l),
            d(&r.collision, l)
        );
        assert!(
            (d(&before, l) - want_before).abs() < 2e-4,
            "{l}: {}",
            d(&before, l)
        );
        assert!(
            (d(&r.collision, l) - want_after).abs() < 2e-4,
            "{l}: {}",
            d(&r.collision, l)
        );
    }
}
