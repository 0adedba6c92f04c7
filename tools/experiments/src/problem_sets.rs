//! The benchmark and test problem sets, generated from a seed: reachable targets come from forward
//! kinematics of random configurations, so every problem has a solution.
//!
//! - [`pose_targets`]: full pose (position + orientation) IK of the iiwa14 flange, 2 knots.
//! - [`axis_targets`]: position + flange x axis parallel to a world axis + flange z axis
//!   perpendicular to another, 2 knots.
//! - [`line_segments`]: 8-knot, 2 s straight-line segments at constant orientation, velocity
//!   limits on, goal pose at the last knot.
//! - [`atlas_hand_targets`]: Atlas right-hand position, both feet fixed, centre of mass in the
//!   support polygon shrunk by 2 cm, 2 knots.
//! - [`unreachable_targets`]: iiwa14 pose targets out of reach (every one infeasible), 2 knots.
//! - [`obstacle_reaches`]: iiwa14 pose targets, 8 knots, past a 6 cm cube on the path of the
//!   plan without the term, with the collision term (1 cm margin, self collision on).

use apprentice_contract::collision::{CollisionObject, CollisionRequest, CollisionShape};
use apprentice_contract::constraints::{
    AxisLock, AxisRelation, Constraint, FrameRef, GoalFrame, Gripper, MoveInLine, PoseTarget,
};
use apprentice_contract::request::{EffectorRequest, LineRequest};
use apprentice_contract::Pose;
use apprentice_robot::clearance::clearance_at;
pub use apprentice_robot::clearance::motion_clearance;
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::{FrameId, Robot};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use apprentice_contract::{Balance, PlanRequest, SolverOptions, Weights};
use apprentice_planner::PlanError;
use rand::SeedableRng;

pub const POSITION_TOL_M: f64 = 5e-4;
pub const ANGLE_TOL_RAD: f64 = 5e-3;

fn pose_of(robot: &Robot, frame: &str, q: &[f64]) -> Result<Pose, PlanError> {
    let m = &robot.model;
    let id = m.frame_id(frame).ok_or_else(|| PlanError::UnknownFrame {
        frame: frame.into(),
    })?;
    let mut st = m.new_state();
    m.forward_kinematics(q, &mut st)?;
    Ok(Pose::from_iso(&st.pose(id)?.to_isometry()))
}

/// A configuration uniformly inside the middle 80% of every finite joint range (others: start).
pub fn random_config(robot: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let m = &robot.model;
    (0..m.dof_count())
        .map(|j| {
            let (lo, hi) = (m.lower_limits()[j], m.upper_limits()[j]);
            if lo.is_finite() && hi.is_finite() {
                let pad = 0.1 * (hi - lo);
                rng.gen_range(lo + pad..=hi - pad)
            } else {
                robot.nominal[j]
            }
        })
        .collect()
}

fn effector(
    role: &str,
    frame: &str,
    constraints: Vec<Constraint>,
    nominal: Pose,
) -> EffectorRequest {
    EffectorRequest {
        role: role.into(),
        ee_frame: frame.into(),
        goal: GoalFrame {
            frame: FrameRef::World,
            free_axis: None,
        },
        constraints,
        nominal_world: nominal,
        gripper: Gripper::Open,
        hold: false,
        line: None,
    }
}

/// A two-knot request from the nominal posture: the flange to `target` (pose IK) within the
/// sets' tolerances.
fn flange_pose_request(robot: &Robot, target: Pose) -> PlanRequest {
    let mut r = base_request(robot, robot.nominal.clone(), 2);
    r.effectors.push(effector(
        "flange",
        FLANGE,
        vec![Constraint::PoseTarget(PoseTarget {
            pose: target,
            position_tolerance_m: POSITION_TOL_M,
            orientation_tolerance_rad: Some(ANGLE_TOL_RAD),
        })],
        target,
    ));
    r
}

fn base_request(robot: &Robot, start: Vec<f64>, knots: usize) -> PlanRequest {
    PlanRequest {
        robot: robot.name.clone(),
        task: String::new(),
        step: 0,
        start,
        effectors: Vec::new(),
        knot_constraints: Vec::new(),
        circles: Vec::new(),
        num_knots: knots,
        duration_s: None,
        fixed_joints: Vec::new(),
        fixed_groups: Vec::new(),
        balance: None,
        nominal: None,
        // Eq. 1 exactly, as the Drake peer of the planner bench states it.
        weights: Weights {
            goal_position: 0.0,
            goal_axis: 0.0,
            goal_orientation: 0.0,
            ..Weights::default()
        },
        options: SolverOptions::default(),
        collision: None,
    }
}

const FLANGE: &str = "iiwa_link_ee";

pub fn pose_targets(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let mut out = Vec::new();
    for _ in 0..count {
        let q = random_config(robot, rng);
        let target = pose_of(robot, FLANGE, &q)?;
        out.push(flange_pose_request(robot, target));
    }
    Ok(out)
}

pub fn axis_targets(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let mut out = Vec::new();
    for _ in 0..count {
        let q = random_config(robot, rng);
        let target = pose_of(robot, FLANGE, &q)?;
        let rot = target.rotation();
        let x = rot * Vector3::x();
        // A world axis perpendicular to the flange z axis: a random direction in the x-y plane
        // of the flange.
        let a = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let w = rot * Vector3::new(a.cos(), a.sin(), 0.0);
        let mut r = base_request(robot, robot.nominal.clone(), 2);
        r.effectors.push(effector(
            "flange",
            FLANGE,
            vec![
                Constraint::PoseTarget(PoseTarget {
                    pose: target,
                    position_tolerance_m: POSITION_TOL_M,
                    orientation_tolerance_rad: None,
                }),
                Constraint::AxisLock(AxisLock {
                    effector_axis: [1.0, 0.0, 0.0],
                    frame_axis: [x.x, x.y, x.z],
                    relation: AxisRelation::Parallel,
                    tolerance_rad: ANGLE_TOL_RAD,
                }),
                Constraint::AxisLock(AxisLock {
                    effector_axis: [0.0, 0.0, 1.0],
                    frame_axis: [w.x, w.y, w.z],
                    relation: AxisRelation::Perpendicular,
                    tolerance_rad: ANGLE_TOL_RAD,
                }),
            ],
            target,
        ));
        out.push(r);
    }
    Ok(out)
}

/// Follows the straight line from the flange pose at `qa` along `dir` for `len` metres at constant
/// orientation by damped resolved-rate steps; the end configuration, or None when a joint limit
/// (with a 5% margin) is in the way. The path is the witness that the segment is feasible.
fn line_witness(
    robot: &Robot,
    qa: &[f64],
    dir: &Vector3<f64>,
    len: f64,
) -> Result<Option<Vec<f64>>, PlanError> {
    use apprentice_robot::nalgebra::{Matrix6, Matrix6xX, Vector6};
    let m = &robot.model;
    let id = m.frame_id(FLANGE).ok_or_else(|| PlanError::UnknownFrame {
        frame: FLANGE.into(),
    })?;
    let mut st = m.new_state();
    let mut jac = Matrix6xX::zeros(m.dof_count());
    m.forward_kinematics(qa, &mut st)?;
    let start = st.pose(id)?.to_isometry();
    let mut q = qa.to_vec();
    let steps = 60;
    for s in 1..=steps + 20 {
        let along = len * (s.min(steps) as f64) / steps as f64;
        m.forward_kinematics(&q, &mut st)?;
        m.frame_jacobian(&st, id, &mut jac)?;
        let now = st.pose(id)?.to_isometry();
        let dp = start.translation.vector + dir * along - now.translation.vector;
        let dr = (start.rotation * now.rotation.inverse()).scaled_axis();
        let twist = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        let jjt: Matrix6<f64> = &jac * jac.transpose() + Matrix6::identity() * 1e-6;
        let Some(inv) = jjt.try_inverse() else {
            return Ok(None);
        };
        let dq = jac.transpose() * (inv * twist);
        for (j, v) in q.iter_mut().enumerate() {
            *v += dq[j];
            let (lo, hi) = (m.lower_limits()[j], m.upper_limits()[j]);
            let pad = 0.05 * (hi - lo);
            if *v < lo + pad || *v > hi - pad {
                return Ok(None);
            }
        }
    }
    Ok(Some(q))
}

pub fn line_segments(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let mut out = Vec::new();
    while out.len() < count {
        let qa = random_config(robot, rng);
        let a = pose_of(robot, FLANGE, &qa)?;
        let dir = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        if dir.norm() < 0.1 {
            continue;
        }
        let dir = dir.normalize();
        let len = rng.gen_range(0.1..0.2);
        let Some(qb) = line_witness(robot, &qa, &dir, len)? else {
            continue;
        };
        // The witness must keep within the velocity limits over 2 s.
        let vel_ok = qa
            .iter()
            .zip(&qb)
            .enumerate()
            .all(|(j, (x, y))| (y - x).abs() / 2.0 < 0.5 * robot.velocity_limits()[j]);
        if !vel_ok {
            continue;
        }
        let end = Pose::from_parts(a.translation() + dir * len, a.rotation());
        let mut r = base_request(robot, qa, 8);
        r.duration_s = Some(2.0);
        let mut e = effector(
            "flange",
            FLANGE,
            vec![Constraint::PoseTarget(PoseTarget {
                pose: end,
                position_tolerance_m: POSITION_TOL_M,
                orientation_tolerance_rad: Some(ANGLE_TOL_RAD),
            })],
            end,
        );
        e.line = Some(LineRequest {
            start: a,
            end,
            constraint: MoveInLine {
                lateral_tolerance_m: POSITION_TOL_M,
                orientation_tolerance_rad: Some(ANGLE_TOL_RAD),
            },
        });
        r.effectors.push(e);
        out.push(r);
    }
    Ok(out)
}

/// Pose targets of the iiwa14 flange out of its reach: 1.4-2.5 m from the shoulder (the arm reaches
/// about 0.82 m from it), in a random direction and orientation. Every one is infeasible; the
/// bench times how fast each solver says so.
pub fn unreachable_targets(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let shoulder = Vector3::new(0.0, 0.0, 0.36);
    let mut out = Vec::new();
    while out.len() < count {
        let dir = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        if dir.norm() < 0.1 || dir.norm() > 1.0 {
            continue;
        }
        let p = shoulder + dir.normalize() * rng.gen_range(1.4..2.5);
        let rot = random_config(robot, rng);
        let target = Pose::from_parts(p, pose_of(robot, FLANGE, &rot)?.rotation());
        out.push(flange_pose_request(robot, target));
    }
    Ok(out)
}

pub const ATLAS_HAND: &str = "r_hand_mount";

pub fn atlas_hand_targets(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let mut out = Vec::new();
    let here = pose_of(robot, ATLAS_HAND, &robot.nominal)?;
    for _ in 0..count {
        let d = Vector3::new(
            rng.gen_range(0.1..0.3),
            rng.gen_range(-0.2..0.1),
            rng.gen_range(0.0..0.3),
        );
        let target = Pose::from_parts(here.translation() + d, UnitQuaternion::identity());
        let mut r = base_request(robot, robot.nominal.clone(), 2);
        r.balance = Some(Balance {
            margin_m: 0.02,
            contacts: Vec::new(),
        });
        r.effectors.push(effector(
            "right_hand",
            ATLAS_HAND,
            vec![Constraint::PoseTarget(PoseTarget {
                pose: target,
                position_tolerance_m: POSITION_TOL_M,
                orientation_tolerance_rad: None,
            })],
            target,
        ));
        out.push(r);
    }
    Ok(out)
}

/// Edge of the cube in [`obstacle_reaches`] (m).
pub const OBSTACLE_EDGE_M: f64 = 0.06;
/// Clearance the start and goal configurations keep from the cube (m).
const OBSTACLE_CLEAR_M: f64 = 0.03;
/// The collision margin the obstacle set asks for (m).
pub const OBSTACLE_MARGIN_M: f64 = 0.01;

/// Pose reaches of the iiwa14 flange past a box: 8 knots from the nominal posture to a full pose
/// target (the sets' tolerances) with a [`OBSTACLE_EDGE_M`] cube centred where the planner's own
/// plan without the term puts the flange at knot 4 (or 3, 5, 2, 6: the first where the start and
/// the free plan's goal configuration are 3 cm clear of it; targets with none, or whose free plan
/// does not solve, are drawn again). The collision term asks for a [`OBSTACLE_MARGIN_M`] margin
/// with self collision on (the robot's checked pairs). So the plan without the term runs through
/// the cube in every problem, and a plan with it has to go around.
pub fn obstacle_reaches(
    robot: &Robot,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PlanRequest>, PlanError> {
    let m = &robot.model;
    let ee = m.frame_id(FLANGE).ok_or_else(|| PlanError::UnknownFrame {
        frame: FLANGE.into(),
    })?;
    let mut st = m.new_state();
    let mut out = Vec::new();
    while out.len() < count {
        let q = random_config(robot, rng);
        let target = pose_of(robot, FLANGE, &q)?;
        let q0 = &robot.nominal;
        let mut r = flange_pose_request(robot, target);
        r.num_knots = 8;
        // The plan without the term: the cube goes where its flange passes, so every problem
        // is one the term has to change.
        let free = apprentice_planner::plan(robot, &r, &std::time::Instant::now())?;
        if !free.status.is_solved() {
            continue;
        }
        let mut found = None;
        for k in [4, 3, 5, 2, 6] {
            m.forward_kinematics(&free.q[k], &mut st)?;
            let cube = CollisionObject {
                name: "box".into(),
                shape: CollisionShape::Box {
                    size: [OBSTACLE_EDGE_M; 3],
                },
                pose: Pose::from_parts(st.translation(ee)?, UnitQuaternion::identity()),
                attached_to: None,
            };
            let one = std::slice::from_ref(&cube);
            if clearance_at(robot, &mut st, q0, one, false)?.0 > OBSTACLE_CLEAR_M
                && clearance_at(robot, &mut st, &free.q[7], one, false)?.0 > OBSTACLE_CLEAR_M
            {
                found = Some(cube);
                break;
            }
        }
        let Some(cube) = found else { continue };
        r.collision = Some(CollisionRequest {
            margin_m: OBSTACLE_MARGIN_M,
            self_collision: true,
            objects: vec![cube],
            ..Default::default()
        });
        out.push(r);
    }
    Ok(out)
}

/// A robot's collision geometry as JSON, for a peer that builds the same model: every shape
/// (`link`, `shape` as in a plan request, `origin` in the link's frame) and the pairs of links
/// its self-collision check covers (`checked_pairs`; every other pair is allowed).
pub fn collision_geometry_json(robot: &Robot) -> serde_json::Value {
    let m = &robot.model;
    let name = |f: FrameId| m.frame(f).map_or("?", |f| f.name.as_str()).to_string();
    let shapes: Vec<_> = robot
        .collision
        .shapes()
        .iter()
        .map(|s| {
            serde_json::json!({
                "link": name(s.frame),
                "shape": CollisionShape::from(&s.primitive),
                "origin": Pose::from_iso(&s.origin.to_isometry()),
            })
        })
        .collect();
    let pairs: Vec<_> = robot
        .collision
        .checked_pairs()
        .into_iter()
        .map(|(a, b)| [name(a), name(b)])
        .collect();
    serde_json::json!({ "shapes": shapes, "checked_pairs": pairs })
}

/// A legged robot's balance constraint at `q` as JSON, for a peer that builds the same problem:
/// the coordinates' names in `q`'s order (`dof_names`), the support contacts' frames (`soles`,
/// held at their poses at `q`) and the support polygon's halfplanes `n·c_xy <= b` shrunk by
/// `margin_m` (`halfplanes`: `[nx, ny, b]`), as the planner builds them for a request whose
/// `balance.contacts` is empty (all of the robot's support contacts).
pub fn balance_json(
    robot: &Robot,
    q: &[f64],
    margin_m: f64,
) -> Result<serde_json::Value, PlanError> {
    let m = &robot.model;
    let mut st = m.new_state();
    m.forward_kinematics(q, &mut st)?;
    let pts = robot.support_points(&robot.support_contacts, &st)?;
    let poly = apprentice_robot::support::SupportPolygon::new(&pts, margin_m).ok_or_else(|| {
        PlanError::NoSupport {
            robot: robot.name.clone(),
        }
    })?;
    let name = |f: FrameId| m.frame(f).map_or("?", |f| f.name.as_str()).to_string();
    Ok(serde_json::json!({
        "dof_names": m.dofs().iter().map(|d| d.name.clone()).collect::<Vec<_>>(),
        "soles": robot.support_contacts.iter().map(|c| name(c.frame)).collect::<Vec<_>>(),
        "halfplanes": poly.halfplanes.iter().map(|(n, b)| [n.x, n.y, *b]).collect::<Vec<_>>(),
    }))
}

/// The RNG the problem sets are drawn with, from a seed.
pub fn seeded_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
