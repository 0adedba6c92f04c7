//! The collision part of a step's request (`PlanRequest.collision`): the scene's solids
//! ([`apprentice_scene::collision`]) at the perceived object poses (the file's for objects not
//! perceived), an object a hand holds attached to that hand's link (where it was, relative to the
//! link, when the gripper closed) instead of standing in the world, and the contacts the step
//! needs allowed for that step only:
//!
//! - the hand (the nearest link with geometry above the tool frame and every link below it, as
//!   the simulator's check counts it) against the objects the step's goals and the previous
//!   step's goals refer to (grasping, releasing, the hand that starts at the object it left);
//!   of a hinged object (a door) only its handles (`door/handle`), never its panel;
//! - a hand against a button (the push);
//! - a held object against the hand that holds it (not the other hand), against the table (it
//!   rests there when it is picked up or put down), against an object with a bore (the cylinder
//!   in its bore) and against the objects the step's goals refer to (a container it is dropped
//!   into). A held hinged object is not attached to the hand (it turns about its hinge): it
//!   stands in the world at its latest pose, its handle allowed to the hand holding it.
//!
//! Everything else (the other arm, the table, the door's panel, the container walls the hand
//! does not aim at) keeps the margin.

use apprentice_contract::{
    AllowedContact, CollisionObject, CollisionRequest, CollisionShape, Pose,
};
use apprentice_robot::{FrameId, Robot};
use apprentice_scene::collision::{handle_name, TABLE};
use apprentice_scene::{Scene, SceneSolid, Solid};
use nalgebra::Isometry3;
use std::collections::{BTreeMap, BTreeSet};

/// Collision avoidance in the sequencer's step requests.
#[derive(Debug, Clone)]
pub struct CollisionConfig {
    /// The scene whose solids the plans avoid.
    pub scene: Scene,
    /// Clearance every plan keeps from everything not allowed (m) [[`DEFAULT_MARGIN_M`]].
    pub margin_m: f64,
}

/// The sequencer's clearance, 5 mm: half the planner's default, because an arm a step does not
/// move is held where it is, and at the shipped scenes' nominal posture dual_arm's idle left
/// hand rests 9.6 mm from the pick-drop container's wall (with 10 mm every pick-drop plan was
/// infeasible by 0.4 mm at knot 1).
pub const DEFAULT_MARGIN_M: f64 = 0.005;

impl CollisionConfig {
    pub fn new(scene: Scene) -> CollisionConfig {
        CollisionConfig {
            scene,
            margin_m: DEFAULT_MARGIN_M,
        }
    }
}

/// An object held by a hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Held {
    pub object: String,
    /// The link it moves with (the hand's root link).
    pub link: String,
    /// The object's pose in that link's frame.
    pub link_from_object: Isometry3<f64>,
}

/// The hand links of the tool frame `tool`: the nearest frame at or above it with geometry, and
/// every link with geometry below that one; the root first.
pub fn hand_links(robot: &Robot, tool: &str) -> Vec<String> {
    let frames = robot.model.frames();
    let Some(tool) = robot.model.frame_id(tool) else {
        return Vec::new();
    };
    let has = |f: FrameId| !robot.collision.shapes_of(f).is_empty();
    let mut root = Some(tool);
    while let Some(f) = root {
        if has(f) {
            break;
        }
        root = frames[f.index()].parent;
    }
    let Some(root) = root else {
        return Vec::new();
    };
    let below = |l: FrameId| {
        let mut p = Some(l);
        while let Some(f) = p {
            if f == root {
                return true;
            }
            p = frames[f.index()].parent;
        }
        false
    };
    let mut out = vec![frames[root.index()].name.clone()];
    out.extend(
        robot
            .collision
            .links()
            .iter()
            .copied()
            .filter(|&l| l != root && below(l))
            .map(|l| frames[l.index()].name.clone()),
    );
    out
}

fn shape(s: &Solid) -> CollisionShape {
    match *s {
        Solid::Box { size } => CollisionShape::Box { size },
        Solid::Cylinder { radius, length } => CollisionShape::Cylinder { radius, length },
    }
}

/// Every solid of `object` (by object name) matches `object` and `object/*`.
fn patterns(object: &str) -> [String; 2] {
    [object.to_string(), format!("{object}/*")]
}

fn allow(out: &mut Vec<AllowedContact>, a: &str, b: &str) {
    allow_at(out, a, b, Vec::new());
}

fn allow_at(out: &mut Vec<AllowedContact>, a: &str, b: &str, knots: Vec<usize>) {
    if let Some(e) = out.iter_mut().find(|e| e.a == a && e.b == b) {
        // The whole segment already, or more knots.
        if !e.knots.is_empty() {
            if knots.is_empty() {
                e.knots.clear();
            } else {
                e.knots.extend(knots);
                e.knots.sort_unstable();
                e.knots.dedup();
            }
        }
        return;
    }
    out.push(AllowedContact {
        a: a.to_string(),
        b: b.to_string(),
        knots,
    });
}

/// Where a step's hand-object contact is allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactWhen {
    /// This step's goal is in the object's frame (a grasp, a release): the last
    /// [`CONTACT_KNOTS`] knots and the motion into them.
    Arriving,
    /// The previous step's goal was (the hand starts at the object): the first
    /// [`CONTACT_KNOTS`] knots after the start and the motion into them.
    Leaving,
}

/// How many knots at a step's end (or start) a hand may touch the object it arrives at (or
/// leaves): with the contact allowed for the whole step the fingers swept through the cylinder on
/// the approach (the simulator saw 2-3.5 mm, in 7 of 10 pick-drops), which it only allows near
/// the grasp region.
pub const CONTACT_KNOTS: usize = 2;

/// The collision request of a step of `num_knots` knots against the object poses `poses` (base
/// frame), with `held` per role; `contacts`: (tool frame, object, when) per effector of this step
/// and the previous one whose goal is in that object's frame.
pub fn step_collision(
    cfg: &CollisionConfig,
    robot: &Robot,
    poses: &BTreeMap<String, Pose>,
    held: &BTreeMap<String, Held>,
    contacts: &[(String, String, ContactWhen)],
    num_knots: usize,
) -> CollisionRequest {
    let scene = &cfg.scene;
    let hinged = |o: &str| scene.object(o).is_some_and(|c| c.hinge.is_some());
    // A hinged object (a door) turns about its hinge, not with the hand: it stays in the world
    // at its latest pose seen; the hand holding it may touch its handle.
    let held_objects: BTreeMap<&str, &Held> = held
        .values()
        .filter(|h| !hinged(&h.object))
        .map(|h| (h.object.as_str(), h))
        .collect();
    let isos: BTreeMap<String, Isometry3<f64>> =
        poses.iter().map(|(k, p)| (k.clone(), p.iso())).collect();
    let mut objects = Vec::new();
    let push = |objects: &mut Vec<CollisionObject>, s: &SceneSolid, pose, attached_to| {
        objects.push(CollisionObject {
            name: s.name.clone(),
            shape: shape(&s.solid),
            pose: Pose::from_iso(&pose),
            attached_to,
        })
    };
    for s in scene.collision_solids(&isos) {
        if !held_objects.contains_key(s.object.as_str()) {
            push(&mut objects, &s, s.object_from_solid, None);
        }
    }
    for h in held_objects.values() {
        if let Some(o) = scene.object(&h.object) {
            for s in scene.object_solids(o) {
                let pose = h.link_from_object * s.object_from_solid;
                push(&mut objects, &s, pose, Some(h.link.clone()));
            }
        }
    }
    let present = |pat: &str| {
        objects.iter().any(|o| match pat.strip_suffix('*') {
            Some(p) => o.name.starts_with(p),
            None => o.name == pat,
        })
    };
    let mut allowed = Vec::new();
    let goals: BTreeSet<&str> = contacts.iter().map(|(_, o, _)| o.as_str()).collect();
    let buttons: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| o.button.is_some())
        .map(|o| o.name.as_str())
        .collect();
    let bores: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| o.bore.is_some())
        .map(|o| o.name.as_str())
        .collect();
    let hand_of = |tool: &str| hand_links(robot, tool);
    let all_hands: Vec<String> = robot
        .end_effectors
        .iter()
        .filter_map(|e| robot.model.frames().get(e.frame.index()))
        .flat_map(|f| hand_of(&f.name))
        .collect();
    // What a hand may touch of an object: all of it, or of a hinged one its handles only (the
    // panel keeps the margin).
    let touchable = |object: &str| -> Vec<String> {
        match scene.object(object) {
            Some(o) if o.hinge.is_some() => o
                .grasps
                .iter()
                .enumerate()
                .map(|(i, g)| handle_name(object, &g.name, i))
                .collect(),
            _ => patterns(object).to_vec(),
        }
    };
    let add = |allowed: &mut Vec<AllowedContact>, links: &[String], object: &str| {
        for link in links {
            for p in touchable(object) {
                if present(&p) {
                    allow(allowed, link, &p);
                }
            }
        }
    };
    let last = num_knots.saturating_sub(1);
    for (tool, object, when) in contacts {
        let knots: Vec<usize> = match when {
            ContactWhen::Arriving => {
                (last.saturating_sub(CONTACT_KNOTS - 1).max(1)..=last).collect()
            }
            ContactWhen::Leaving => (1..=CONTACT_KNOTS.min(last)).collect(),
        };
        for link in hand_of(tool) {
            for p in touchable(object) {
                if present(&p) {
                    allow_at(&mut allowed, &link, &p, knots.clone());
                }
            }
        }
    }
    for b in &buttons {
        add(&mut allowed, &all_hands, b);
    }
    // A held object against the hand holding it (its root link, which it is attached to, is
    // never checked against it; its fingers close on it). The other hand keeps the margin.
    for h in held.values() {
        let links: Vec<String> = hand_of(&h.link)
            .into_iter()
            .filter(|l| *l != h.link || hinged(&h.object))
            .collect();
        add(&mut allowed, &links, &h.object);
    }
    for h in held_objects.values() {
        let others = goals
            .iter()
            .copied()
            .chain(bores.iter().copied())
            .chain([TABLE])
            .filter(|o| *o != h.object);
        for o in others {
            for q in patterns(o) {
                for p in patterns(&h.object) {
                    if present(&p) && present(&q) {
                        allow(&mut allowed, &p, &q);
                    }
                }
            }
        }
    }
    CollisionRequest {
        margin_m: cfg.margin_m,
        objects,
        allowed,
        ..Default::default()
    }
}
