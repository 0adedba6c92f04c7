//! An independent clearance check of a motion: the smallest signed distance between the robot's
//! links and the world objects of a collision request (the contract's `CollisionObject`), and
//! between the robot's checked self pairs, at a configuration or along a joint-space
//! interpolation of knots. It uses the robot's collision model only, not the planner's term
//! (whose between-knot checks may differ or be absent), so a plan from any solver can be judged
//! by it (the planner's tests, the bench's dense check of Drake's and our motions).

use apprentice_contract::collision::{CollisionObject, CollisionShape};

use crate::collision::Primitive;
use crate::{FrameId, KinematicState, KinematicsError, Pose, Robot};

impl From<&CollisionShape> for Primitive {
    /// The robot crate's primitive for a request's shape (the same solid).
    fn from(s: &CollisionShape) -> Primitive {
        match *s {
            CollisionShape::Box { size } => Primitive::Box { size },
            CollisionShape::Cylinder { radius, length } => Primitive::Cylinder { radius, length },
            CollisionShape::Capsule { radius, length } => Primitive::Capsule { radius, length },
            CollisionShape::Sphere { radius } => Primitive::Sphere { radius },
        }
    }
}

impl From<&Primitive> for CollisionShape {
    fn from(p: &Primitive) -> CollisionShape {
        match *p {
            Primitive::Box { size } => CollisionShape::Box { size },
            Primitive::Cylinder { radius, length } => CollisionShape::Cylinder { radius, length },
            Primitive::Capsule { radius, length } => CollisionShape::Capsule { radius, length },
            Primitive::Sphere { radius } => CollisionShape::Sphere { radius },
        }
    }
}

/// The smallest signed distance (m) at configuration `q` between any link of `robot` and any
/// world object of `objects` (those not attached to a link), and with `self_pairs` between the
/// robot's checked pairs, with the pair's names (`link / object`); distances beyond 1 m are not
/// looked for (infinity and an empty name when nothing is within 1 m).
pub fn clearance_at(
    robot: &Robot,
    st: &mut KinematicState,
    q: &[f64],
    objects: &[CollisionObject],
    self_pairs: bool,
) -> Result<(f64, String), KinematicsError> {
    let m = &robot.model;
    m.forward_kinematics(q, st)?;
    let name = |f: FrameId| m.frame(f).map_or("?", |f| f.name.as_str()).to_string();
    let mut best = (f64::INFINITY, String::new());
    for o in objects.iter().filter(|o| o.attached_to.is_none()) {
        let prim = Primitive::from(&o.shape);
        let (s, fix) = prim.parry_shape();
        let iso = o.pose.iso();
        let pose = Pose {
            rotation: iso.rotation.to_rotation_matrix().into_inner(),
            translation: iso.translation.vector,
        }
        .compose(&fix);
        for &l in robot.collision.links() {
            if let Some(p) =
                robot
                    .collision
                    .link_shape_proximity(st, l, &s, &pose, prim.bounding_radius(), 1.0)
            {
                if p.distance < best.0 {
                    best = (p.distance, format!("{} / {}", name(l), o.name));
                }
            }
        }
    }
    if self_pairs {
        for (a, b) in robot.collision.checked_pairs() {
            if let Some(p) = robot.collision.link_proximity(st, a, b, 1.0) {
                if p.distance < best.0 {
                    best = (p.distance, format!("{} / {}", name(a), name(b)));
                }
            }
        }
    }
    Ok(best)
}

/// The smallest [`clearance_at`] along the motion through the knots `q`, each segment
/// interpolated linearly in joint space at `per_segment` steps.
pub fn motion_clearance(
    robot: &Robot,
    q: &[Vec<f64>],
    objects: &[CollisionObject],
    self_pairs: bool,
    per_segment: usize,
) -> Result<(f64, String), KinematicsError> {
    let mut st = robot.model.new_state();
    let mut best = (f64::INFINITY, String::new());
    for (k, w) in q.windows(2).enumerate() {
        for i in usize::from(k > 0)..=per_segment {
            let s = i as f64 / per_segment as f64;
            let qq: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + s * (b - a))
                .collect();
            let c = clearance_at(robot, &mut st, &qq, objects, self_pairs)?;
            if c.0 < best.0 {
                best = c;
            }
        }
    }
    Ok(best)
}
