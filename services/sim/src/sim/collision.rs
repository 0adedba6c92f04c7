//! The simulator's collision check (off unless [`Sim::set_collision_check`] turns it on): after
//! every step, every robot link with geometry and every held object against the scene's solids
//! ([`apprentice_scene::collision`]: the table, container and bore walls, boxes, at the objects'
//! poses now), and the robot's links against each other (its checked self-collision pairs). A
//! pair deeper in contact than [`PENETRATION_TOLERANCE_M`] is a collision; the first one (and
//! the deepest one since the reset) make the `collision` check, which then fails the trial:
//! `detail` names the pairs (`left_gripper_palm / container/wall+x (3.2 mm deep; deepest ...)`).
//!
//! Contacts the task needs are not collisions: an effector's hand (the nearest link with
//! geometry above its tool frame and every link below that one) against an object it holds or
//! whose grasp region its tool point is at (within the region's radius plus 2 cm; also when the
//! other hand already holds it, as in a two-hand grasp), and against
//! a button (the push); a hinged object's panel (`door/panel`) never, only its handle bar.
//! Objects not held are not checked against each other (they rest on the table, in a bore, on
//! a stand).

use super::{pose_to_iso, Sim};
use crate::error::SimError;
use apprentice_lcmtypes::apprentice::sim_check_t;
use apprentice_robot::collision::parry::shape::SharedShape;
use apprentice_robot::collision::{proximity, Primitive};
use apprentice_robot::{FrameId, Pose, Robot};
use apprentice_scene::collision::PANEL;
use apprentice_scene::{Scene, Solid};
use nalgebra::{Isometry3, Point3};
use std::collections::BTreeSet;

/// A contact deeper than this counts as a collision (m): resting contacts (an object lifted off
/// the table, a tray off its stand) touch at zero depth.
pub const PENETRATION_TOLERANCE_M: f64 = 0.002;
/// A hand at an object's grasp region (tool point within the region's radius plus this) may
/// touch the object (m).
const GRASP_REACH_M: f64 = 0.02;

/// One solid of a scene object, in parry's form.
#[derive(Clone)]
struct Part {
    name: String,
    /// Index into the scene's objects; `None` for the table.
    object: Option<usize>,
    shape: SharedShape,
    /// Parry shape in the object frame (the base frame for the table).
    object_from_shape: Isometry3<f64>,
    radius: f64,
}

/// A robot link's distance to its nearest scene solid ([`Sim::scene_clearances`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Clearance {
    /// The link's frame name.
    pub link: String,
    /// The nearest solid (`table`, `container/wall+x`, `door/panel`, ...).
    pub part: String,
    /// Signed distance, m: the gap, negative when the two overlap (the penetration depth).
    pub distance_m: f64,
}

/// The first collision since the reset and the deepest depth.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionEvent {
    pub a: String,
    pub b: String,
    /// Penetration depth, m (positive).
    pub depth_m: f64,
    pub utime: i64,
}

#[derive(Clone)]
pub(super) struct CollisionWatch {
    parts: Vec<Part>,
    /// Per end effector: its hand links.
    hands: Vec<BTreeSet<FrameId>>,
    pub(super) first: Option<CollisionEvent>,
    pub(super) deepest: Option<CollisionEvent>,
    pub(super) deepest_m: f64,
}

fn iso_to_pose(i: &Isometry3<f64>) -> Pose {
    Pose {
        rotation: i.rotation.to_rotation_matrix().into_inner(),
        translation: i.translation.vector,
    }
}

fn parts_of(scene: &Scene) -> Vec<Part> {
    let mut out = Vec::new();
    let mut add = |object: Option<usize>, s: apprentice_scene::SceneSolid| {
        let prim = match s.solid {
            Solid::Box { size } => Primitive::Box { size },
            Solid::Cylinder { radius, length } => Primitive::Cylinder { radius, length },
        };
        let (shape, fix) = prim.parry_shape();
        out.push(Part {
            name: s.name,
            object,
            shape,
            object_from_shape: s.object_from_solid * pose_to_iso(&fix),
            radius: prim.bounding_radius(),
        });
    };
    if let Some(t) = scene.table_solid() {
        add(None, t);
    }
    for (i, o) in scene.objects.iter().enumerate() {
        for s in scene.object_solids(o) {
            add(Some(i), s);
        }
    }
    out
}

/// The hand links of the end effector at `tool`: the nearest ancestor of the tool frame (or the
/// frame itself) with geometry, and every link with geometry below it.
fn hand_links(robot: &Robot, tool: FrameId) -> BTreeSet<FrameId> {
    let frames = robot.model.frames();
    let has = |f: FrameId| !robot.collision.shapes_of(f).is_empty();
    let mut root = Some(tool);
    while let Some(f) = root {
        if has(f) {
            break;
        }
        root = frames[f.index()].parent;
    }
    let Some(root) = root else {
        return BTreeSet::new();
    };
    robot
        .collision
        .links()
        .iter()
        .copied()
        .filter(|&l| {
            let mut p = Some(l);
            while let Some(f) = p {
                if f == root {
                    return true;
                }
                p = frames[f.index()].parent;
            }
            false
        })
        .collect()
}

impl CollisionWatch {
    pub(super) fn new(robot: &Robot, scene: &Scene) -> CollisionWatch {
        CollisionWatch {
            parts: parts_of(scene),
            hands: robot
                .end_effectors
                .iter()
                .map(|e| hand_links(robot, e.frame))
                .collect(),
            first: None,
            deepest: None,
            deepest_m: 0.0,
        }
    }

    pub(super) fn reset(&mut self) {
        self.first = None;
        self.deepest = None;
        self.deepest_m = 0.0;
    }
}

impl Sim {
    /// Turn the collision check on or off (off by default); the record starts empty.
    pub fn set_collision_check(&mut self, on: bool) {
        self.collision = on.then(|| Box::new(CollisionWatch::new(&self.robot, &self.scene)));
    }

    /// Every robot link with geometry and its nearest scene solid at the joint positions now
    /// (the arm as it is, calibration error included), when nearer than `max_distance_m`; no
    /// contact is exempt (the check's allowed contacts are not applied), sorted nearest first.
    /// A measurement, e.g. of how far a standing robot's start posture clears the table; it
    /// needs no collision check turned on.
    pub fn scene_clearances(&self, max_distance_m: f64) -> Result<Vec<Clearance>, SimError> {
        let model = self.true_model.as_ref().unwrap_or(&self.robot.model);
        let mut fk = model.new_state();
        model
            .forward_kinematics(&self.q, &mut fk)
            .map_err(|e| super::robot_err(&self.robot, e))?;
        let cm = &self.robot.collision;
        let parts = parts_of(&self.scene);
        let world: Vec<Pose> = parts
            .iter()
            .map(|p| {
                let base_from_object = p
                    .object
                    .map_or(Isometry3::identity(), |i| self.objects[i].pose);
                iso_to_pose(&(base_from_object * p.object_from_shape))
            })
            .collect();
        let frames = self.robot.model.frames();
        let mut out: Vec<Clearance> = cm
            .links()
            .iter()
            .filter_map(|&l| {
                parts
                    .iter()
                    .zip(&world)
                    .filter_map(|(part, pose)| {
                        cm.link_shape_proximity(
                            &fk,
                            l,
                            &part.shape,
                            pose,
                            part.radius,
                            max_distance_m,
                        )
                        .map(|p| (part, p.distance))
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(part, d)| Clearance {
                        link: frames[l.index()].name.clone(),
                        part: part.name.clone(),
                        distance_m: d,
                    })
            })
            .collect();
        out.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
        Ok(out)
    }

    /// The first collision since the reset, when the check is on and one happened.
    pub fn first_collision(&self) -> Option<&CollisionEvent> {
        self.collision.as_ref().and_then(|w| w.first.as_ref())
    }

    /// The deepest collision since the reset.
    pub fn deepest_collision(&self) -> Option<&CollisionEvent> {
        self.collision.as_ref().and_then(|w| w.deepest.as_ref())
    }

    /// Whether effector `e`'s hand may touch solid `part` of object `i` now: it holds it, its
    /// tool point is at one of the object's grasp regions, or the object is a button. A hinged
    /// object's panel is never touched: its hand closes on the handle.
    fn hand_may_touch(&self, e: usize, i: usize, part: &str) -> bool {
        let cfg = &self.scene.objects[i];
        let obj = &self.objects[i];
        if cfg.hinge.is_some() && part == format!("{}/{PANEL}", cfg.name) {
            return false;
        }
        if cfg.button.is_some() || obj.holders.iter().any(|h| h.effector == e) {
            return true;
        }
        let tcp = self.effectors[e].tcp.translation.vector;
        let local = obj.pose.inverse() * Point3::from(tcp);
        cfg.grasps
            .iter()
            .any(|g| g.distance(&local.coords) <= g.radius + GRASP_REACH_M)
    }

    /// Check the state after a step (a no-op with the check off).
    pub(super) fn update_collisions(&mut self) {
        let Some(watch) = self.collision.take() else {
            return;
        };
        let mut watch = watch;
        let tol = PENETRATION_TOLERANCE_M;
        let cm = &self.robot.collision;
        let name = |f: FrameId| self.robot.model.frames()[f.index()].name.clone();
        let mut hits: Vec<(String, String, f64)> = Vec::new();
        let world: Vec<(usize, Pose)> = watch
            .parts
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let base_from_object = p
                    .object
                    .map_or(Isometry3::identity(), |i| self.objects[i].pose);
                (k, iso_to_pose(&(base_from_object * p.object_from_shape)))
            })
            .collect();
        // Links against the scene.
        for &l in cm.links() {
            for (k, pose) in &world {
                let part = &watch.parts[*k];
                if let Some(i) = part.object {
                    let allowed = watch
                        .hands
                        .iter()
                        .enumerate()
                        .any(|(e, h)| h.contains(&l) && self.hand_may_touch(e, i, &part.name));
                    if allowed {
                        continue;
                    }
                }
                if let Some(p) =
                    cm.link_shape_proximity(&self.fk, l, &part.shape, pose, part.radius, 0.0)
                {
                    if p.distance < -tol {
                        hits.push((name(l), part.name.clone(), -p.distance));
                    }
                }
            }
        }
        // Held objects against the other objects' solids and the links not holding them.
        for (i, obj) in self.objects.iter().enumerate() {
            if obj.holders.is_empty() || self.scene.objects[i].hinge.is_some() {
                continue;
            }
            for (ka, pa) in world
                .iter()
                .filter(|(k, _)| watch.parts[*k].object == Some(i))
            {
                let a = &watch.parts[*ka];
                for (kb, pb) in &world {
                    let b = &watch.parts[*kb];
                    if b.object == Some(i) {
                        continue;
                    }
                    if (pa.translation - pb.translation).norm() > a.radius + b.radius {
                        continue;
                    }
                    if let Some(p) = proximity(&a.shape, pa, &b.shape, pb, 0.0) {
                        if p.distance < -tol {
                            hits.push((a.name.clone(), b.name.clone(), -p.distance));
                        }
                    }
                }
                for &l in cm.links() {
                    // The hands holding it, and a hand at one of its grasp regions (the second
                    // hand of a two-hand grasp closing a step after the first).
                    let holding = watch
                        .hands
                        .iter()
                        .enumerate()
                        .any(|(e, h)| h.contains(&l) && self.hand_may_touch(e, i, &a.name));
                    if holding {
                        continue;
                    }
                    if let Some(p) =
                        cm.link_shape_proximity(&self.fk, l, &a.shape, pa, a.radius, 0.0)
                    {
                        if p.distance < -tol {
                            hits.push((name(l), a.name.clone(), -p.distance));
                        }
                    }
                }
            }
        }
        // Self-collision.
        for (a, b, p) in cm.self_contacts(&self.fk, -tol) {
            hits.push((name(a), name(b), -p.distance));
        }
        for (a, b, depth) in hits {
            let event = CollisionEvent {
                a,
                b,
                depth_m: depth,
                utime: self.utime,
            };
            if depth > watch.deepest_m {
                watch.deepest_m = depth;
                watch.deepest = Some(event.clone());
            }
            if watch.first.is_none() {
                watch.first = Some(event);
            }
        }
        self.collision = Some(watch);
    }

    /// The `collision` check (with the check on): the deepest penetration since the reset
    /// (0 without contact) at most [`PENETRATION_TOLERANCE_M`]; `detail` the first pair, its
    /// depth then, and the deepest pair (`a / b (3.2 mm deep; deepest c / d, 55.5 mm)`).
    pub(super) fn collision_checks(&self) -> Vec<sim_check_t> {
        let Some(w) = &self.collision else {
            return Vec::new();
        };
        let detail = match (&w.first, &w.deepest) {
            (Some(e), Some(d)) => format!(
                "{} / {} ({:.1} mm deep; deepest {} / {}, {:.1} mm)",
                e.a,
                e.b,
                e.depth_m * 1e3,
                d.a,
                d.b,
                d.depth_m * 1e3
            ),
            _ => String::new(),
        };
        vec![super::checks::check(
            "collision",
            w.deepest_m,
            super::checks::Relation::AtMost,
            PENETRATION_TOLERANCE_M,
            &detail,
        )]
    }
}
