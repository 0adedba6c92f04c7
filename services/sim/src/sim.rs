//! The simulation itself, stepped by its caller: no bus, no threads, no ambient time or
//! randomness (both come in through [`SimConfig`] and [`Sim::step`]).
//!
//! Model, per step of `dt`:
//! 1. every coordinate's controller setpoint moves towards its target at no more than its speed
//!    cap (the joint's velocity limit, or the command's smaller `max_velocity`);
//! 2. the arm reaches the setpoint with the workspace-dependent tracking error: for each end
//!    effector with a joint group, `dq = J+ e(p)` (damped least squares on that group), `p` the
//!    setpoint's tool position, `e` the [`TrackingField`]; the robot state reports the result;
//! 3. grippers: a gripper is closed when its fingers are less than half open (or its virtual
//!    gripper is closed, for an end effector without finger joints). When one becomes closed
//!    with its tool point within a grasp region, it holds that object; when it opens, it lets go;
//! 4. held objects: a free object follows its hand rigidly (with two hands: the mean pose, turned
//!    so the grasp points stay on the line between the hands, so uneven hands tilt it); a hinged
//!    object turns about its hinge with the hand (clamped to `0..max_angle`); a fixed object stays;
//!    a hinged or fixed object slips out of the hand when the hand moves more than
//!    `2 radius + 2 cm` from the grasp point; a released free object drops straight down onto a
//!    container's floor (when above its opening) or the table (`table_z`), or stays;
//! 5. buttons: pressed while a tool point is in the press region (and a blocking door is open);
//! 6. the success checks' running maxima (wall clearance while extracting, tray tilt) update
//!    (the checks of each task are in the `checks` submodule).
//!
//! Optional models, all off by default (then none of the above changes): contacts and pushes
//! ([`crate::contact`]; solved right after step 2 by the `wrench` submodule, which deflects the
//! arm and keeps the wrench for `robot_state_t.force_torque`), and the calibration error
//! ([`crate::calibration`]: step 2's forward kinematics use the true arm, not the URDF), and the
//! collision check (the `collision` submodule, [`Sim::set_collision_check`]: links and held
//! objects against the scene's solids and each other; a collision fails the trial).

mod checks;
mod collision;
mod place;
mod pour;
mod wrench;

pub use collision::{Clearance, CollisionEvent, PENETRATION_TOLERANCE_M};
pub use wrench::Wrench;

use crate::calibration::{self, CalibrationModel};
use crate::error::{CommandError, SimError};
use crate::scene::Body;
use crate::tracking::{TrackingField, TrackingModel};
use apprentice_lcmtypes::apprentice::{
    gripper_command_t, joint_command_t, sim_button_t, sim_door_t, sim_effector_t, sim_object_t,
    sim_scene_state_t,
};
use apprentice_lcmtypes::bot_core::{
    position_3d_t, quaternion_t, robot_state_t, twist_t, vector_3d_t,
};
use apprentice_robot::nalgebra::{DMatrix, DVector, Matrix6xX};
use apprentice_robot::support::SupportPolygon;
use apprentice_robot::{FrameId, KinematicState, Model, Robot};
use apprentice_scene::{RenderObject, Scene};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Speed cap for coordinates without a velocity limit (floating base), rad/s or m/s.
pub const UNLIMITED_VELOCITY_CAP: f64 = 1.0;
/// Damping of the tracking-error least squares, metres.
const DLS_DAMPING: f64 = 0.01;

/// Inputs of a simulation besides the robot and the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub tracking: TrackingModel,
    /// Seeds the tracking field, randomised resets' default and the render noise.
    pub seed: u64,
    /// Simulation time at start, microseconds.
    pub start_utime: i64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            tracking: TrackingModel::None,
            seed: 0,
            start_utime: 0,
        }
    }
}

#[derive(Debug, Clone)]
struct Effector {
    name: String,
    frame: FrameId,
    gripper_dofs: Vec<usize>,
    /// Per gripper coordinate: (closed value, open value).
    gripper_range: Vec<(f64, f64)>,
    group_dofs: Vec<usize>,
    virtual_closed: bool,
    closed: bool,
    field: TrackingField,
    tcp: Isometry3<f64>,
    tracking_error_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct Holder {
    effector: usize,
    /// `hand_from_object` at the grasp.
    hand_from_object: Isometry3<f64>,
    /// Index of the grasp region.
    region: usize,
    /// Hinged objects: (door angle, hand angle about the hinge) at the grasp.
    hinge_ref: (f64, f64),
}

#[derive(Debug, Clone)]
struct Object {
    /// Box, start pose and check radius, from the scene.
    body: Body,
    /// `base_from_object` now.
    pose: Isometry3<f64>,
    /// At the last reset (a hinged object's closed pose).
    initial: Isometry3<f64>,
    holders: Vec<Holder>,
    angle: f64,
    pressed: bool,
    was_pressed: bool,
}

impl Object {
    /// At the body's start pose, closed, held by nobody.
    fn at_start(body: Body) -> Object {
        Object {
            body,
            pose: body.start,
            initial: body.start,
            holders: Vec::new(),
            angle: 0.0,
            pressed: false,
            was_pressed: false,
        }
    }
}

/// A legged robot's support at its last reset: the polygon under its feet and the feet's poses.
#[derive(Debug, Clone)]
struct Support {
    polygon: SupportPolygon,
    feet: Vec<(FrameId, Isometry3<f64>)>,
}

/// A kinematic simulation of one robot in one scene.
pub struct Sim {
    robot: Robot,
    scene: Scene,
    cfg: SimConfig,
    utime: i64,
    step: i64,
    setpoint: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    target: Vec<f64>,
    cap: Vec<f64>,
    limit: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    fk: KinematicState,
    jac: Matrix6xX<f64>,
    effectors: Vec<Effector>,
    objects: Vec<Object>,
    acc: checks::Accumulators,
    floating: Option<[usize; 6]>,
    /// The nominal posture where the scene has the robot stand (`Scene::stand`).
    home: Vec<f64>,
    support: Option<Support>,
    /// Coordinates published as joints (all but the floating base's).
    joint_dofs: Vec<usize>,
    last_reset_id: String,
    /// Contacts and pushes (`None`: off).
    compliance: Option<wrench::Compliance>,
    /// The true arm under a calibration error (`None`: the URDF).
    true_model: Option<Model>,
    calibration: CalibrationModel,
    /// Sim time of the last reset (the start until then), microseconds.
    reset_utime: i64,
    /// The collision check (`None`: off; see the `collision` submodule).
    collision: Option<Box<collision::CollisionWatch>>,
}

fn robot_err(robot: &Robot, e: impl std::fmt::Display) -> SimError {
    SimError::Robot {
        robot: robot.name.clone(),
        message: e.to_string(),
    }
}

fn pose_to_iso(p: &apprentice_robot::Pose) -> Isometry3<f64> {
    let iso = p.to_isometry();
    Isometry3::from_parts(Translation3::from(iso.translation.vector), iso.rotation)
}

fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a % t;
    if x > std::f64::consts::PI {
        x -= t;
    } else if x < -std::f64::consts::PI {
        x += t;
    }
    x
}

/// The robot's nominal posture (or the named pose the scene starts it in) with its floating base
/// moved to where `scene` has it stand.
fn standing(robot: &Robot, scene: &Scene) -> Result<Vec<f64>, SimError> {
    let mut q = match scene.start_pose.get(&robot.name) {
        Some(name) => robot
            .pose(name)
            .ok_or_else(|| {
                robot_err(
                    robot,
                    format!("scene start_pose '{name}' is not one of the robot's named poses"),
                )
            })?
            .q
            .clone(),
        None => robot.nominal.clone(),
    };
    if let (Some(f), Some(p)) = (robot.model.floating_base(), scene.stand.get(&robot.name)) {
        let yaw = p.rpy_deg[2].to_radians();
        let (c, s) = (yaw.cos(), yaw.sin());
        let (x, y) = (q[f[0]], q[f[1]]);
        q[f[0]] = c * x - s * y + p.translation[0];
        q[f[1]] = s * x + c * y + p.translation[1];
        q[f[2]] += p.translation[2];
        q[f[5]] += yaw;
    }
    Ok(q)
}

impl Sim {
    /// A simulation of `robot` in `scene` (validated here; every object needs a size and a pose).
    pub fn new(robot: Robot, scene: Scene, cfg: SimConfig) -> Result<Sim, SimError> {
        scene.validate()?;
        let model = &robot.model;
        let n = model.dof_count();
        let limit: Vec<f64> = robot
            .velocity_limits()
            .iter()
            .map(|v| {
                if v.is_finite() && *v > 0.0 {
                    *v
                } else {
                    UNLIMITED_VELOCITY_CAP
                }
            })
            .collect();
        let floating = model.floating_base();
        let joint_dofs = (0..n)
            .filter(|i| floating.is_none_or(|f| !f.contains(i)))
            .collect();
        let effectors = robot
            .end_effectors
            .iter()
            .enumerate()
            .map(|(k, e)| Effector {
                name: e.name.clone(),
                frame: e.frame,
                gripper_dofs: e.gripper_dofs.clone(),
                gripper_range: e
                    .gripper_dofs
                    .iter()
                    .map(|&d| {
                        let (lo, hi) = (model.lower_limits()[d], model.upper_limits()[d]);
                        let open = robot.nominal[d];
                        let open = if (open - lo).abs() < 1e-9 { hi } else { open };
                        (lo, open)
                    })
                    .collect(),
                group_dofs: e
                    .group
                    .as_ref()
                    .and_then(|g| robot.joint_group(g))
                    .map(|g| g.dofs.clone())
                    .unwrap_or_default(),
                virtual_closed: false,
                closed: false,
                field: TrackingField::new(cfg.tracking, cfg.seed, k as u64),
                tcp: Isometry3::identity(),
                tracking_error_m: 0.0,
            })
            .collect();
        let objects = scene
            .objects
            .iter()
            .map(|o| Body::of(o).map(Object::at_start))
            .collect::<Result<Vec<_>, _>>()?;
        let home = standing(&robot, &scene)?;
        let mut sim = Sim {
            fk: model.new_state(),
            jac: Matrix6xX::zeros(n),
            setpoint: home.clone(),
            q: home.clone(),
            qd: vec![0.0; n],
            target: home.clone(),
            home,
            support: None,
            cap: limit.clone(),
            lower: model.lower_limits().to_vec(),
            upper: model.upper_limits().to_vec(),
            limit,
            effectors,
            objects,
            acc: checks::Accumulators::default(),
            floating,
            joint_dofs,
            utime: cfg.start_utime,
            step: 0,
            last_reset_id: String::new(),
            compliance: None,
            true_model: None,
            calibration: CalibrationModel::None,
            reset_utime: cfg.start_utime,
            collision: None,
            robot,
            scene,
            cfg,
        };
        sim.update_robot(0.0)?;
        sim.support = sim.support_now()?;
        for e in 0..sim.effectors.len() {
            sim.effectors[e].closed = sim.gripper_closed(e);
        }
        Ok(sim)
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// Simulation time, microseconds.
    pub fn utime(&self) -> i64 {
        self.utime
    }
    pub fn step_count(&self) -> i64 {
        self.step
    }
    /// Full configuration as the robot is (with tracking error).
    pub fn q(&self) -> &[f64] {
        &self.q
    }
    /// The controller's setpoint (no tracking error).
    pub fn setpoint(&self) -> &[f64] {
        &self.setpoint
    }
    pub fn target(&self) -> &[f64] {
        &self.target
    }

    /// Tool pose of an end effector in the base frame, as the robot is.
    pub fn effector_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        self.effectors
            .iter()
            .find(|e| e.name == name)
            .map(|e| e.tcp)
    }

    pub fn gripper_is_closed(&self, name: &str) -> Option<bool> {
        self.effectors
            .iter()
            .find(|e| e.name == name)
            .map(|e| e.closed)
    }

    fn object_index(&self, name: &str) -> Option<usize> {
        self.scene.objects.iter().position(|o| o.name == name)
    }

    /// Ground-truth pose of an object.
    pub fn object_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        self.object_index(name).map(|i| self.objects[i].pose)
    }

    /// End effectors holding an object.
    pub fn held_by(&self, name: &str) -> Vec<String> {
        self.object_index(name)
            .map(|i| {
                self.objects[i]
                    .holders
                    .iter()
                    .map(|h| self.effectors[h.effector].name.clone())
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Hinge angle of an object (radians), `None` if it has no hinge.
    pub fn door_angle(&self, name: &str) -> Option<f64> {
        let i = self.object_index(name)?;
        self.scene.objects[i].hinge.map(|_| self.objects[i].angle)
    }

    /// (pressed now, pressed since the last reset) of a button object.
    pub fn button(&self, name: &str) -> Option<(bool, bool)> {
        let i = self.object_index(name)?;
        self.scene.objects[i]
            .button
            .as_ref()
            .map(|_| (self.objects[i].pressed, self.objects[i].was_pressed))
    }

    /// Place an object (tests, scripted set-ups). Hinged objects: sets the closed pose.
    pub fn set_object_pose(&mut self, name: &str, pose: Isometry3<f64>) -> bool {
        match self.object_index(name) {
            Some(i) => {
                self.objects[i].pose = pose;
                self.objects[i].initial = pose;
                self.objects[i].angle = 0.0;
                true
            }
            None => false,
        }
    }

    /// Turn a hinged object to `angle` (radians, clamped to its range); false if it has no hinge.
    pub fn set_door_angle(&mut self, name: &str, angle: f64) -> bool {
        let Some(i) = self.object_index(name) else {
            return false;
        };
        let Some(h) = self.scene.objects[i].hinge else {
            return false;
        };
        let a = angle.clamp(0.0, h.max_angle_deg.to_radians());
        self.objects[i].angle = a;
        self.objects[i].pose = self.hinge_pose(i, a);
        true
    }

    /// Mutable scene (tests and scripted set-ups: e.g. move a grasp region); takes effect at once,
    /// except for the objects' sizes, poses and radii, which are read when the simulation is made.
    pub fn scene_mut(&mut self) -> &mut Scene {
        &mut self.scene
    }

    /// Simulate the arm with a kinematic calibration error ([`crate::calibration`], offsets
    /// drawn from the config's seed); [`CalibrationModel::None`] restores the URDF. The robot is
    /// re-evaluated at once (and a legged robot's support taken again).
    pub fn set_calibration(&mut self, model: CalibrationModel) -> Result<(), SimError> {
        self.true_model = calibration::true_model(&self.robot, model, self.cfg.seed)?;
        self.calibration = model;
        self.update_robot(0.0)?;
        self.support = self.support_now()?;
        Ok(())
    }

    pub fn calibration(&self) -> CalibrationModel {
        self.calibration
    }

    /// Set joint targets. Every named coordinate must exist, be named once, its position be
    /// finite and its `max_velocity` finite and >= 0 (0 = the joint's limit); nothing is applied
    /// otherwise. Targets are clamped to the joint limits. An empty command changes nothing.
    pub fn command_joints(&mut self, cmd: &joint_command_t) -> Result<(), CommandError> {
        let n = cmd.num_joints;
        for (field, got) in [
            ("joint_names", cmd.joint_names.len()),
            ("positions", cmd.positions.len()),
            ("max_velocity", cmd.max_velocity.len()),
        ] {
            if got as i64 != n as i64 {
                return Err(CommandError::Lengths {
                    field,
                    got,
                    num_joints: n,
                });
            }
        }
        let mut idx = Vec::with_capacity(cmd.joint_names.len());
        for (k, name) in cmd.joint_names.iter().enumerate() {
            let i = self
                .robot
                .model
                .dof_index(name)
                .ok_or_else(|| CommandError::UnknownJoint { name: name.clone() })?;
            if !cmd.positions[k].is_finite() {
                return Err(CommandError::NotFinite {
                    name: name.clone(),
                    field: "positions",
                });
            }
            if !cmd.max_velocity[k].is_finite() {
                return Err(CommandError::NotFinite {
                    name: name.clone(),
                    field: "max_velocity",
                });
            }
            if cmd.max_velocity[k] < 0.0 {
                return Err(CommandError::NegativeVelocity {
                    name: name.clone(),
                    value: cmd.max_velocity[k],
                });
            }
            if let Some(first) = idx.iter().position(|&j| j == i) {
                return Err(CommandError::DuplicateJoint {
                    name: name.clone(),
                    first,
                    second: k,
                });
            }
            idx.push(i);
        }
        for (k, &i) in idx.iter().enumerate() {
            self.target[i] = cmd.positions[k].clamp(self.lower[i], self.upper[i]);
            let v = cmd.max_velocity[k];
            self.cap[i] = if v > 0.0 {
                v.min(self.limit[i])
            } else {
                self.limit[i]
            };
        }
        Ok(())
    }

    /// Open or close a gripper.
    pub fn command_gripper(&mut self, cmd: &gripper_command_t) -> Result<(), CommandError> {
        let e = self
            .effectors
            .iter()
            .position(|e| e.name == cmd.effector)
            .ok_or_else(|| CommandError::UnknownEffector {
                name: cmd.effector.clone(),
                known: self.effectors.iter().map(|e| e.name.clone()).collect(),
            })?;
        let eff = &mut self.effectors[e];
        eff.virtual_closed = cmd.close;
        for (k, &d) in eff.gripper_dofs.iter().enumerate() {
            let (closed, open) = eff.gripper_range[k];
            self.target[d] = if cmd.close { closed } else { open };
            self.cap[d] = self.limit[d];
        }
        Ok(())
    }

    fn gripper_closed(&self, e: usize) -> bool {
        let eff = &self.effectors[e];
        if eff.gripper_dofs.is_empty() {
            return eff.virtual_closed;
        }
        let mut frac = 0.0;
        for (k, &d) in eff.gripper_dofs.iter().enumerate() {
            let (closed, open) = eff.gripper_range[k];
            let span = open - closed;
            frac += if span.abs() > 1e-12 {
                (self.q[d] - closed) / span
            } else {
                0.0
            };
        }
        frac / (eff.gripper_dofs.len() as f64) < 0.5
    }

    /// Setpoint -> actual q (tracking error) -> tool poses. `dt` in seconds (0: no velocity).
    fn update_robot(&mut self, dt: f64) -> Result<(), SimError> {
        let model = &self.robot.model;
        let mut q = self.setpoint.clone();
        let any_field = self.effectors.iter().any(|e| !e.field.is_zero());
        if any_field {
            model
                .forward_kinematics(&self.setpoint, &mut self.fk)
                .map_err(|e| robot_err(&self.robot, e))?;
            for eff in &self.effectors {
                if eff.field.is_zero() || eff.group_dofs.is_empty() {
                    continue;
                }
                let p = self
                    .fk
                    .translation(eff.frame)
                    .map_err(|e| robot_err(&self.robot, e))?;
                let err = eff.field.error_at(&p);
                model
                    .frame_jacobian(&self.fk, eff.frame, &mut self.jac)
                    .map_err(|e| robot_err(&self.robot, e))?;
                let m = eff.group_dofs.len();
                let jp = DMatrix::from_fn(3, m, |r, c| self.jac[(r, eff.group_dofs[c])]);
                let a = &jp * jp.transpose() + DMatrix::identity(3, 3) * DLS_DAMPING.powi(2);
                if let Some(inv) = a.try_inverse() {
                    let dq: DVector<f64> =
                        jp.transpose() * (inv * DVector::from_column_slice(err.as_slice()));
                    for (c, &d) in eff.group_dofs.iter().enumerate() {
                        q[d] += dq[c];
                    }
                }
            }
        }
        for ((v, lo), hi) in q.iter_mut().zip(&self.lower).zip(&self.upper) {
            *v = v.clamp(*lo, *hi);
        }
        // Tool positions the setpoint would give (for the reported tracking error).
        let mut ideal = Vec::with_capacity(self.effectors.len());
        if any_field {
            for eff in &self.effectors {
                ideal.push(
                    self.fk
                        .translation(eff.frame)
                        .map_err(|e| robot_err(&self.robot, e))?,
                );
            }
        }
        // The arm as it is: the URDF, or the true arm under a calibration error.
        self.true_model
            .as_ref()
            .unwrap_or(model)
            .forward_kinematics(&q, &mut self.fk)
            .map_err(|e| robot_err(&self.robot, e))?;
        for (k, eff) in self.effectors.iter_mut().enumerate() {
            let pose = self.fk.pose(eff.frame).map_err(|e| SimError::Robot {
                robot: self.robot.name.clone(),
                message: e.to_string(),
            })?;
            eff.tcp = pose_to_iso(&pose);
            eff.tracking_error_m = ideal
                .get(k)
                .map_or(0.0, |p| (eff.tcp.translation.vector - p).norm());
        }
        for ((qd, new), old) in self.qd.iter_mut().zip(&q).zip(&self.q) {
            *qd = if dt > 0.0 { (new - old) / dt } else { 0.0 };
        }
        self.q = q;
        Ok(())
    }

    /// Advance by `dt_us` microseconds of simulation time.
    pub fn step(&mut self, dt_us: i64) -> Result<(), SimError> {
        let dt = dt_us.max(0) as f64 * 1e-6;
        for i in 0..self.setpoint.len() {
            let d = (self.target[i] - self.setpoint[i]).clamp(-self.cap[i] * dt, self.cap[i] * dt);
            self.setpoint[i] += d;
        }
        self.update_robot(dt)?;
        let since_reset = (self.utime + dt_us.max(0) - self.reset_utime) as f64 * 1e-6;
        self.apply_compliance(dt, since_reset)?;
        self.update_grippers();
        self.update_objects();
        self.update_buttons();
        self.update_accumulators();
        self.update_collisions();
        self.utime += dt_us.max(0);
        self.step += 1;
        Ok(())
    }

    fn update_grippers(&mut self) {
        for e in 0..self.effectors.len() {
            let now = self.gripper_closed(e);
            let was = self.effectors[e].closed;
            self.effectors[e].closed = now;
            if now && !was {
                self.try_grasp(e);
            } else if !now && was {
                self.release(e);
            }
        }
    }

    fn try_grasp(&mut self, e: usize) {
        let tcp = self.effectors[e].tcp;
        let mut best: Option<(usize, usize, f64)> = None;
        for (i, (cfg, obj)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            let local = obj.pose.inverse() * Point3::from(tcp.translation.vector);
            for (r, g) in cfg.grasps.iter().enumerate() {
                let d = g.distance(&local.coords);
                if d <= g.radius && best.is_none_or(|b| d < b.2) {
                    best = Some((i, r, d));
                }
            }
        }
        let Some((i, region, _)) = best else { return };
        let hinge_ref = (
            self.objects[i].angle,
            self.hand_angle(i, &tcp.translation.vector),
        );
        let obj = &mut self.objects[i];
        obj.holders.push(Holder {
            effector: e,
            hand_from_object: tcp.inverse() * obj.pose,
            region,
            hinge_ref,
        });
    }

    fn release(&mut self, e: usize) {
        for i in 0..self.objects.len() {
            let before = self.objects[i].holders.len();
            self.objects[i].holders.retain(|h| h.effector != e);
            if before != self.objects[i].holders.len() && self.objects[i].holders.is_empty() {
                self.drop_object(i);
            }
        }
    }

    /// A free object nobody holds falls onto what is below it: the table (`table_z`), a
    /// container's floor (when over its opening) or the top of a fixed box under its origin (a
    /// stand).
    fn drop_object(&mut self, i: usize) {
        let cfg = &self.scene.objects[i];
        if cfg.fixed || cfg.hinge.is_some() {
            return;
        }
        let pose = self.objects[i].pose;
        let bottom = self.objects[i].body.bottom_below_origin(&pose);
        let p = pose.translation.vector;
        let mut support: Option<f64> = self.scene.table_z;
        for (j, (c, o)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            let Some(cont) = c.container else { continue };
            if j == i {
                continue;
            }
            let local = o.pose.inverse() * Point3::from(p);
            let radial = (local.x * local.x + local.y * local.y).sqrt();
            let floor = (o.pose * Point3::new(0.0, 0.0, cont.floor_z)).z;
            if radial <= cont.inner_radius && p.z - bottom >= floor - 1e-6 {
                support = Some(support.map_or(floor, |s: f64| s.max(floor)));
            }
        }
        // A fixed box (a stand) under the object's origin holds it up at its top.
        for (j, (c, o)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            if j == i || !c.fixed || c.container.is_some() || c.bore.is_some() {
                continue;
            }
            if c.hinge.is_some() || c.button.is_some() {
                continue;
            }
            let local = o.body.object_from_visual.inverse() * (o.pose.inverse() * Point3::from(p));
            let over = (0..2).all(|k| local[k].abs() <= o.body.size[k] / 2.0);
            let top = o.pose.translation.vector.z + o.body.top_above_origin(&o.pose);
            if over && p.z - bottom >= top - 1e-6 {
                support = Some(support.map_or(top, |s: f64| s.max(top)));
            }
        }
        if let Some(s) = support {
            if p.z - bottom > s {
                self.objects[i].pose.translation.vector.z = s + bottom;
            }
        }
    }

    /// Angle of a point about object `i`'s hinge axis (0 for objects without a hinge).
    fn hand_angle(&self, i: usize, p: &Vector3<f64>) -> f64 {
        let Some(h) = self.scene.objects[i].hinge else {
            return 0.0;
        };
        let init = self.objects[i].initial;
        let origin = (init * Point3::from(h.point)).coords;
        let axis = init.rotation * Vector3::from(h.axis).normalize();
        // a fixed reference direction perpendicular to the axis
        let seed = if axis.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let r0 = (seed - axis * axis.dot(&seed)).normalize();
        let v = p - origin;
        let v = v - axis * axis.dot(&v);
        axis.dot(&r0.cross(&v)).atan2(r0.dot(&v))
    }

    fn hinge_pose(&self, i: usize, angle: f64) -> Isometry3<f64> {
        let init = self.objects[i].initial;
        let Some(h) = self.scene.objects[i].hinge else {
            return init;
        };
        let origin = (init * Point3::from(h.point)).coords;
        let axis = Unit::new_normalize(init.rotation * Vector3::from(h.axis));
        let rot = UnitQuaternion::from_axis_angle(&axis, angle);
        Isometry3::from_parts(Translation3::from(origin), rot)
            * Isometry3::from_parts(Translation3::from(-origin), UnitQuaternion::identity())
            * init
    }

    fn update_objects(&mut self) {
        for i in 0..self.objects.len() {
            if self.objects[i].holders.is_empty() {
                continue;
            }
            let cfg = &self.scene.objects[i];
            if let Some(h) = cfg.hinge {
                let holder = self.objects[i].holders[0];
                let tcp = self.effectors[holder.effector].tcp.translation.vector;
                let now = self.hand_angle(i, &tcp);
                let angle = (holder.hinge_ref.0 + wrap_pi(now - holder.hinge_ref.1))
                    .clamp(0.0, h.max_angle_deg.to_radians());
                self.objects[i].angle = angle;
                self.objects[i].pose = self.hinge_pose(i, angle);
                self.slip(i);
            } else if cfg.fixed {
                self.slip(i);
            } else {
                let hs = &self.objects[i].holders;
                let implied: Vec<Isometry3<f64>> = hs
                    .iter()
                    .map(|h| self.effectors[h.effector].tcp * h.hand_from_object)
                    .collect();
                let pose = if implied.len() >= 2 {
                    let (a, b) = (implied[0], implied[1]);
                    let rot = a.rotation.slerp(&b.rotation, 0.5);
                    // grasp points in the object frame, and the hands now
                    let ga = hs[0].hand_from_object.inverse().translation.vector;
                    let gb = hs[1].hand_from_object.inverse().translation.vector;
                    let ta = self.effectors[hs[0].effector].tcp.translation.vector;
                    let tb = self.effectors[hs[1].effector].tcp.translation.vector;
                    let turn = UnitQuaternion::rotation_between(&(rot * (gb - ga)), &(tb - ta))
                        .unwrap_or_else(UnitQuaternion::identity);
                    let rot = turn * rot;
                    let centre = (ta + tb) / 2.0 - rot * ((ga + gb) / 2.0);
                    Isometry3::from_parts(Translation3::from(centre), rot)
                } else {
                    implied[0]
                };
                self.objects[i].pose = pose;
            }
        }
    }

    /// Hands that moved too far from a hinged or fixed object's grasp region let go.
    fn slip(&mut self, i: usize) {
        let cfg = &self.scene.objects[i];
        let pose = self.objects[i].pose;
        let effectors = &self.effectors;
        let angle_deg = self.objects[i].angle.to_degrees();
        self.objects[i].holders.retain(|h| {
            let Some(g) = cfg.grasps.get(h.region) else {
                return false;
            };
            let local = pose.inverse() * Point3::from(effectors[h.effector].tcp.translation.vector);
            let d = g.distance(&local.coords);
            let keep = d <= 2.0 * g.radius + 0.02;
            if !keep {
                log::info!(
                    "{} slipped out of {} ({:.3} m from its {} region; hinge at {angle_deg:.1} deg)",
                    cfg.name,
                    effectors[h.effector].name,
                    d,
                    g.name
                );
            }
            keep
        });
    }

    fn update_buttons(&mut self) {
        for i in 0..self.objects.len() {
            let Some(b) = self.scene.objects[i].button.clone() else {
                continue;
            };
            let blocked = b.blocked_by.as_ref().is_some_and(|d| {
                self.object_index(d)
                    .is_some_and(|j| self.objects[j].angle < b.unblocked_angle_deg.to_radians())
            });
            let inv = self.objects[i].pose.inverse();
            let pressed = !blocked
                && self.effectors.iter().any(|e| {
                    let p = inv * Point3::from(e.tcp.translation.vector);
                    p.x <= b.press_x && p.x >= -0.05 && (p.y * p.y + p.z * p.z).sqrt() <= b.radius
                });
            self.objects[i].pressed = pressed;
            self.objects[i].was_pressed |= pressed;
        }
    }

    /// The support polygon and foot poses at the current configuration (robots with support
    /// contacts only).
    fn support_now(&self) -> Result<Option<Support>, SimError> {
        if self.robot.support_contacts.is_empty() {
            return Ok(None);
        }
        let err = |e: apprentice_robot::KinematicsError| robot_err(&self.robot, e);
        let pts = self
            .robot
            .support_points(&self.robot.support_contacts, &self.fk)
            .map_err(err)?;
        let Some(polygon) = SupportPolygon::new(&pts, 0.0) else {
            return Err(SimError::Robot {
                robot: self.robot.name.clone(),
                message: "support contacts span no polygon".into(),
            });
        };
        let mut feet = Vec::new();
        for c in &self.robot.support_contacts {
            feet.push((c.frame, pose_to_iso(&self.fk.pose(c.frame).map_err(err)?)));
        }
        Ok(Some(Support { polygon, feet }))
    }

    /// Restore the initial scene (optionally randomised by the scene's groups with `seed`) and
    /// clear the checks' running values. With `reset_robot`, the robot goes back to its nominal
    /// posture (setpoint and target) with grippers open.
    pub fn reset(
        &mut self,
        randomize: Option<u64>,
        reset_robot: bool,
        request_id: &str,
    ) -> Result<(), SimError> {
        for o in self.objects.iter_mut() {
            *o = Object::at_start(o.body);
        }
        if let Some(seed) = randomize {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for g in &self.scene.randomize {
                let dx = rng.gen_range(-g.position_m..=g.position_m);
                let dy = rng.gen_range(-g.position_m..=g.position_m);
                let yaw = rng.gen_range(-g.yaw_deg..=g.yaw_deg).to_radians();
                let Some(first) = g.objects.first().and_then(|n| self.object_index(n)) else {
                    continue;
                };
                let c = self.objects[first].body.start.translation.vector;
                let about = Isometry3::from_parts(
                    Translation3::new(c.x + dx, c.y + dy, c.z),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                ) * Isometry3::translation(-c.x, -c.y, -c.z);
                for n in &g.objects {
                    if let Some(i) = self.object_index(n) {
                        let p = about * self.objects[i].pose;
                        self.objects[i].pose = p;
                        self.objects[i].initial = p;
                    }
                }
            }
        }
        if reset_robot {
            self.setpoint = self.home.clone();
            self.target = self.home.clone();
            self.cap = self.limit.clone();
            for e in &mut self.effectors {
                e.virtual_closed = false;
            }
            self.update_robot(0.0)?;
            self.support = self.support_now()?;
            for v in &mut self.qd {
                *v = 0.0;
            }
            for e in 0..self.effectors.len() {
                self.effectors[e].closed = self.gripper_closed(e);
            }
        } else {
            // Hands closed on an object at the reset keep holding nothing.
            for e in 0..self.effectors.len() {
                self.effectors[e].closed = self.gripper_closed(e);
            }
        }
        self.acc = checks::Accumulators::default();
        self.last_reset_id = request_id.to_string();
        self.reset_utime = self.utime;
        if let Some(c) = &mut self.compliance {
            c.reset();
        }
        if let Some(c) = &mut self.collision {
            c.reset();
        }
        Ok(())
    }

    /// bot_core robot state: every coordinate but the floating base's as a joint (model order);
    /// the floating base as `pose` (identity for a fixed base).
    pub fn robot_state(&self) -> robot_state_t {
        let mut pose = position_3d_t {
            translation: vector_3d_t::default(),
            rotation: quaternion_t {
                w: 1.0,
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
        };
        let mut twist = twist_t::default();
        if let Some(f) = self.floating {
            let q = &self.q;
            pose.translation = vector_3d_t {
                x: q[f[0]],
                y: q[f[1]],
                z: q[f[2]],
            };
            let r = UnitQuaternion::from_euler_angles(q[f[3]], q[f[4]], q[f[5]]);
            pose.rotation = quaternion_t {
                w: r.w,
                x: r.i,
                y: r.j,
                z: r.k,
            };
            twist.linear_velocity = vector_3d_t {
                x: self.qd[f[0]],
                y: self.qd[f[1]],
                z: self.qd[f[2]],
            };
        }
        let dofs = self.robot.model.dofs();
        robot_state_t {
            utime: self.utime,
            pose,
            twist,
            num_joints: self.joint_dofs.len() as i16,
            joint_name: self
                .joint_dofs
                .iter()
                .map(|&i| dofs[i].name.clone())
                .collect(),
            joint_position: self.joint_dofs.iter().map(|&i| self.q[i] as f32).collect(),
            joint_velocity: self.joint_dofs.iter().map(|&i| self.qd[i] as f32).collect(),
            joint_effort: vec![0.0; self.joint_dofs.len()],
            force_torque: self.force_torque(),
        }
    }

    /// The scene's ground truth and checks.
    pub fn scene_state(&self) -> sim_scene_state_t {
        let quat = |q: &UnitQuaternion<f64>| vec![q.w, q.i, q.j, q.k];
        let objects: Vec<sim_object_t> = self
            .scene
            .objects
            .iter()
            .zip(&self.objects)
            .map(|(c, o)| sim_object_t {
                name: c.name.clone(),
                object_type: c.object_type().to_string(),
                position: o.pose.translation.vector.iter().copied().collect(),
                orientation: quat(&o.pose.rotation),
                held_by: o
                    .holders
                    .iter()
                    .map(|h| self.effectors[h.effector].name.clone())
                    .collect::<Vec<_>>()
                    .join(","),
            })
            .collect();
        let effectors: Vec<sim_effector_t> = self
            .effectors
            .iter()
            .enumerate()
            .map(|(k, e)| sim_effector_t {
                name: e.name.clone(),
                closed: e.closed,
                holding: self
                    .scene
                    .objects
                    .iter()
                    .zip(&self.objects)
                    .filter(|(_, o)| o.holders.iter().any(|h| h.effector == k))
                    .map(|(c, _)| c.name.clone())
                    .collect::<Vec<_>>()
                    .join(","),
                position: e.tcp.translation.vector.iter().copied().collect(),
                tracking_error_m: e.tracking_error_m,
            })
            .collect();
        let doors: Vec<sim_door_t> = self
            .scene
            .objects
            .iter()
            .zip(&self.objects)
            .filter(|(c, _)| c.hinge.is_some())
            .map(|(c, o)| sim_door_t {
                name: c.name.clone(),
                angle_rad: o.angle,
            })
            .collect();
        let buttons: Vec<sim_button_t> = self
            .scene
            .objects
            .iter()
            .zip(&self.objects)
            .filter(|(c, _)| c.button.is_some())
            .map(|(c, o)| sim_button_t {
                name: c.name.clone(),
                pressed: o.pressed,
                was_pressed: o.was_pressed,
            })
            .collect();
        let checks = self.checks();
        sim_scene_state_t {
            utime: self.utime,
            scene: self.scene.name.clone(),
            task: self
                .scene
                .task
                .map(|t| t.name().to_string())
                .unwrap_or_default(),
            last_reset_id: self.last_reset_id.clone(),
            nobjects: objects.len() as i32,
            objects,
            neffectors: effectors.len() as i32,
            effectors,
            ndoors: doors.len() as i32,
            doors,
            nbuttons: buttons.len() as i32,
            buttons,
            success: !checks.is_empty() && checks.iter().all(|c| c.ok),
            nchecks: checks.len() as i32,
            checks,
        }
    }

    /// Camera pose in the base frame: the robot's camera mount by FK when the scene says so and
    /// the robot has one, else the scene's fixed mount.
    pub fn camera_pose(&self) -> Isometry3<f64> {
        if self.scene.camera_on_robot {
            if let Some(f) = self.robot.camera_mount {
                if let Ok(p) = self.fk.pose(f) {
                    return pose_to_iso(&p);
                }
            }
        }
        self.scene.camera.mount.isometry()
    }

    /// Whether the camera follows the robot (perception then needs `--robot`).
    pub fn camera_on_robot(&self) -> bool {
        self.scene.camera_on_robot && self.robot.camera_mount.is_some()
    }

    /// Render boxes of every object for the current camera pose.
    pub fn render_objects(&self) -> Vec<RenderObject> {
        let camera_from_base = self.camera_pose().inverse();
        self.scene
            .objects
            .iter()
            .zip(&self.objects)
            .filter_map(|(c, o)| self.scene.render_object(c, &(camera_from_base * o.pose)))
            .collect()
    }
}
