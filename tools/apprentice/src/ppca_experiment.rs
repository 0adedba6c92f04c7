//! `apprentice ppca experiment`: the generalisation experiment of the paper's Table II, in
//! process: iiwa14 in the simulator (lock step, 200 Hz, scene `ppca_insert`, contact model on)
//! carrying a peg, driven by the controller with the model inside its QP (the executor's
//! `reactive::ppca_task`: `[[ppca]]`, the Table I task file) to the hole as perceived (3 mm error); success measured on the executed
//! tip path; then, for every path that reached its cylinder, the insertion by force
//! ([`insertion_task`]: 100 N down the axis, compliant across, into the plate's chamfered blind
//! hole). `--kinematic` keeps the earlier version (the model's path bent alone).
//!
//! The cell, the demonstration generator, the targets and the success test are in
//! `apprentice_ppca::usecase` (shared with the run over the bus, `tests/ppca_bus.rs`).

use anyhow::Context;
use apprentice_control::ppca::PpcaReference;
use apprentice_control::{Controller, Outcome, TaskConfig};
use apprentice_lcmtypes::apprentice::joint_command_t;
pub use apprentice_ppca::usecase::*;
use apprentice_ppca::{Components, LearnConfig};
use apprentice_robot::nalgebra::{Isometry3, UnitQuaternion, Vector3};
use apprentice_robot::Robot;
use apprentice_sim::{Sim, SimConfig};

/// The model's path bent to `hole`, sampled at 400 points.
pub fn bent_path(
    model: &apprentice_contract::PpcaModel,
    hole: [f64; 2],
) -> anyhow::Result<Vec<P3>> {
    let mut r = PpcaReference::new(model.clone())?;
    let target = [hole[0], hole[1], TABLE_Z];
    for _ in 0..400 {
        r.step(Some(target), 0.005);
    }
    Ok((0..400)
        .map(|k| {
            let p = r.model.eval(k as f64 / 399.0, &r.chi);
            [p[0], p[1], p[2]]
        })
        .collect())
}

/// Control period of the closed loop (s) and the simulator's step (µs).
pub(crate) const DT: f64 = 0.005;
pub(crate) const DT_US: i64 = 5_000;

/// Insertion: desired force down the hole axis (N), the controller's force limit (N), the
/// depth of the tip below the plate's face that counts as inserted (m; the hole's floor is at
/// 40 mm, its chamfer 5 mm), and the time allowed (s).
pub const INSERT_FORCE_N: f64 = 100.0;
pub const INSERT_FORCE_LIMIT_N: f64 = 150.0;
pub const INSERT_DEPTH_M: f64 = 0.035;
pub const INSERT_SECONDS: f64 = 4.0;
/// Hole depth (the plate's floor below its face), metres.
pub const HOLE_DEPTH_M: f64 = 0.040;

/// The force task of the insertion (after the transfer reached the cylinder): 100 N down the
/// hole axis (admittance 1 mm/s per N of force error: 0.1 m/s free, a 0.5 s time constant
/// against the arm's and the floor's springs in series), compliant across it (2 mm/s per N), the
/// tool axis held down by the hard axis lock, half the joint speed, force limit 150 N.
pub fn insertion_task() -> anyhow::Result<TaskConfig> {
    let text = format!(
        "[limits]\nvelocity_scale = 0.5\nforce_limit_n = {INSERT_FORCE_LIMIT_N}\n\
         [[admittance]]\neffector = \"flange\"\ndirections = [[0.0, 0.0, -1.0]]\n\
         force_n = [{INSERT_FORCE_N}]\ngain_mps_per_n = 0.001\ncompliance_mps_per_n = 0.002\n"
    );
    let mut task = TaskConfig::from_toml_str(&text)?;
    task.axis_lock.push(axis_down());
    Ok(task)
}

/// The tool pointing down: the flange's z axis parallel to the base's -z within 0.02 rad (a hard
/// axis lock; the yaw free). Also `apprentice ppca plan --axis-down`'s.
pub(crate) fn axis_down() -> apprentice_control::task::AxisLockConfig {
    apprentice_control::task::AxisLockConfig {
        effector: "flange".into(),
        goal: apprentice_contract::Pose::default(),
        constraint: apprentice_contract::AxisLock {
            effector_axis: [0.0, 0.0, 1.0],
            frame_axis: [0.0, 0.0, -1.0],
            relation: apprentice_contract::AxisRelation::Parallel,
            tolerance_rad: 0.02,
        },
    }
}

/// iiwa14 in the simulator (scene `ppca_insert`: the plate with its hole and the peg), the
/// contact model on (`--contact on`'s defaults), the flange's z axis down at the start, the peg
/// in the tool.
pub struct Cell {
    pub(crate) robot: Robot,
    pub(crate) sim: Sim,
    /// The configuration every run starts from.
    pub(crate) q0: Vec<f64>,
}

pub(crate) fn command(robot: &Robot, q: &[f64]) -> joint_command_t {
    let dofs = robot.model.dofs();
    joint_command_t {
        num_joints: q.len() as i32,
        joint_names: dofs.iter().map(|d| d.name.clone()).collect(),
        positions: q.to_vec(),
        max_velocity: vec![0.0; q.len()],
        ..Default::default()
    }
}

fn gripper(close: bool) -> apprentice_lcmtypes::apprentice::gripper_command_t {
    apprentice_lcmtypes::apprentice::gripper_command_t {
        effector: "flange".into(),
        close,
        ..Default::default()
    }
}

/// What one insertion did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Insertion {
    /// The tip reached [`INSERT_DEPTH_M`] below the face with the wrist force never above the
    /// limit.
    pub succeeded: bool,
    /// Deepest tip below the plate's face, m.
    pub depth_m: f64,
    /// Largest wrist force magnitude, N.
    pub max_force_n: f64,
    /// Force up the hole axis at the end, N.
    pub final_force_n: f64,
    /// The tip's distance from the hole axis when the force task took over (the perception
    /// error and the transfer's), and at the end, m.
    pub start_offset_m: f64,
    pub final_offset_m: f64,
    /// Sim time from the switch to the force task until the tip reached the depth (or the
    /// whole phase), s.
    pub seconds: f64,
    /// The force limit stopped the controller.
    pub force_stop: bool,
}

/// One run: the executed tip path, and the insertion when the path entered the cylinder.
pub struct RunResult {
    pub tip: Vec<P3>,
    pub insertion: Option<Insertion>,
}

impl Cell {
    /// Drives the flange to `start` with its z axis down (a `[[target]]` task through the
    /// simulator), up to 10 s.
    pub fn new(start: [f64; 3]) -> anyhow::Result<Cell> {
        let robot = Robot::load("iiwa14")?;
        let scene = apprentice_sim::scene::load("ppca_insert")?;
        let mut sim = Sim::new(robot.clone(), scene, SimConfig::default())?;
        sim.set_contact(apprentice_sim::ContactConfig::default())?;
        let task = TaskConfig::from_toml_str(
            "[limits]\nvelocity_scale = 0.5\n[[target]]\neffector = \"flange\"\nmax_speed_mps = 0.2\n",
        )?;
        let mut ctl = Controller::new(&robot, task)?;
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let goal = Isometry3::from_parts(Vector3::from(start).into(), down);
        for _ in 0..2000 {
            ctl.inputs.targets[0] = Some(apprentice_contract::Pose::from_iso(&goal));
            let q = sim.q().to_vec();
            if let Outcome::Stop(s) = ctl.tick(&q, DT)? {
                anyhow::bail!("moving to the start: {s:?}");
            }
            let next: Vec<f64> = q
                .iter()
                .zip(&ctl.report().qdot)
                .map(|(a, v)| a + v * DT)
                .collect();
            sim.command_joints(&command(&robot, &next))?;
            sim.step(DT_US)?;
            let e = ctl.report().soft[0];
            if e.error < 2e-4 && e.rotation < 1e-3 {
                break;
            }
        }
        let p = sim
            .effector_pose("flange")
            .ok_or_else(|| anyhow::anyhow!("iiwa14 has no flange"))?;
        let miss = (p.translation.vector - Vector3::from(start)).norm();
        if miss > 1e-3 {
            anyhow::bail!("the tool did not reach the start ({miss} m off)");
        }
        let q0 = sim.q().to_vec();
        Ok(Cell { robot, sim, q0 })
    }

    fn flange(&self) -> anyhow::Result<Isometry3<f64>> {
        self.sim
            .effector_pose("flange")
            .ok_or_else(|| anyhow::anyhow!("iiwa14 has no flange"))
    }

    /// The peg's tip (its lower end) now.
    fn tip(&self) -> anyhow::Result<P3> {
        let peg = self
            .sim
            .object_pose("peg")
            .ok_or_else(|| anyhow::anyhow!("the scene has no peg"))?;
        let a = peg * apprentice_robot::nalgebra::Point3::new(0.0, 0.0, 0.05);
        let b = peg * apprentice_robot::nalgebra::Point3::new(0.0, 0.0, -0.05);
        let lo = if a.z < b.z { a } else { b };
        Ok([lo.x, lo.y, lo.z])
    }

    /// Back to the start configuration with the plate at `hole` (its face at table height) and
    /// the peg in the tool, the contact state cleared.
    fn prepare(&mut self, hole: [f64; 2]) -> anyhow::Result<()> {
        self.sim.command_gripper(&gripper(false))?;
        self.sim.step(DT_US)?;
        // The plate out of the way while the arm returns.
        self.sim
            .set_object_pose("plate", Isometry3::translation(0.0, 0.0, -2.0));
        self.sim.command_joints(&command(&self.robot, &self.q0))?;
        for _ in 0..400 {
            self.sim.step(DT_US)?;
            if self.sim.q() == self.q0.as_slice() {
                break;
            }
        }
        self.sim.reset(None, false, "ppca-run")?;
        self.sim.set_object_pose(
            "plate",
            Isometry3::translation(hole[0], hole[1], TABLE_Z - 0.025),
        );
        let peg = self.flange()? * Isometry3::translation(0.0, 0.0, 0.05);
        self.sim.set_object_pose("peg", peg);
        self.sim.command_gripper(&gripper(true))?;
        self.sim.step(DT_US)?;
        if self.sim.held_by("peg").is_empty() {
            anyhow::bail!("the tool did not take the peg");
        }
        Ok(())
    }

    /// One run: the plate's hole at `hole` (table height), the model's path end driven to
    /// `perceived` (the hole as the camera gives it), the tip on `f(s, χ)` (the flange on the
    /// shifted model) to the path's end (at most 20 s); then, when the tip path entered the
    /// cylinder above the hole through its top face, the insertion by force.
    pub fn run(
        &mut self,
        model: &apprentice_contract::PpcaModel,
        hole: [f64; 2],
        perceived: [f64; 2],
    ) -> anyhow::Result<RunResult> {
        self.prepare(hole)?;
        // The task the executor's reactive mode runs for a PPCA plan
        // (`apprentice_executor::reactive::ppca_task`, its default configuration): Table I, with
        // the tool's axis (not its whole orientation) held down: a hard axis lock leaves the yaw
        // free, which the sweep from the pick area (y = -0.4) to the rectangle needs (a fixed
        // yaw drives the wrist into its joint limit half-way).
        let pp = apprentice_contract::PpcaPlan {
            effector: "flange".into(),
            model: flange_model(model),
            target: [perceived[0], perceived[1], TABLE_Z + PEG_TIP],
            axis_lock: Some(axis_down().constraint),
        };
        let frame = self
            .robot
            .end_effector("flange")
            .context("iiwa14 has no flange")?
            .frame;
        let dofs = self.robot.model.dofs();
        let joints = apprentice_executor::reactive::ppca_joints(&self.robot, frame)
            .into_iter()
            .map(|d| dofs[d].name.clone())
            .collect();
        let task = apprentice_executor::reactive::ppca_task(
            &apprentice_executor::reactive::ReactiveConfig::default(),
            &pp,
            joints,
        )
        .map_err(anyhow::Error::msg)?;
        let mut ctl = Controller::new(&self.robot, task)?;
        ctl.inputs.ppca_targets[0] = Some(pp.target);
        // The controller's velocities are integrated into the commanded setpoint (as the
        // executor's reactive mode does), never into the measured (deflected) joints.
        let mut cmd = self.q0.clone();
        let mut tip = Vec::new();
        let wrench = |sim: &Sim| {
            let w = sim.wrench("flange").unwrap_or(apprentice_sim::Wrench {
                force: Vector3::zeros(),
                torque: Vector3::zeros(),
                contacts: 0,
                deflection: Vector3::zeros(),
            });
            [
                w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z,
            ]
        };
        for _ in 0..4000 {
            let q = self.sim.q().to_vec();
            ctl.inputs.wrench[0] = wrench(&self.sim);
            if let Outcome::Stop(s) = ctl.tick(&q, DT)? {
                anyhow::bail!("run stopped: {s:?}");
            }
            for (c, v) in cmd.iter_mut().zip(&ctl.report().qdot) {
                *c += v * DT;
            }
            self.sim.command_joints(&command(&self.robot, &cmd))?;
            self.sim.step(DT_US)?;
            tip.push(self.tip()?);
            if ctl.paths_done(1e-3) {
                break;
            }
        }
        if !enters_through_top(&tip, hole) {
            return Ok(RunResult {
                tip,
                insertion: None,
            });
        }
        let mut ctl = Controller::new(&self.robot, insertion_task()?)?;
        let mut ins = Insertion {
            succeeded: false,
            depth_m: 0.0,
            max_force_n: 0.0,
            final_force_n: 0.0,
            start_offset_m: {
                let t = self.tip()?;
                ((t[0] - hole[0]).powi(2) + (t[1] - hole[1]).powi(2)).sqrt()
            },
            final_offset_m: 0.0,
            seconds: INSERT_SECONDS,
            force_stop: false,
        };
        let ticks = (INSERT_SECONDS / DT).round() as usize;
        let mut reached = None;
        for k in 0..ticks {
            let q = self.sim.q().to_vec();
            let w = wrench(&self.sim);
            ctl.inputs.wrench[0] = w;
            ins.max_force_n = ins.max_force_n.max(Vector3::new(w[0], w[1], w[2]).norm());
            ins.final_force_n = w[2];
            if let Outcome::Stop(_) = ctl.tick(&q, DT)? {
                ins.force_stop = true;
                break;
            }
            for (c, v) in cmd.iter_mut().zip(&ctl.report().qdot) {
                *c += v * DT;
            }
            self.sim.command_joints(&command(&self.robot, &cmd))?;
            self.sim.step(DT_US)?;
            let t = self.tip()?;
            ins.depth_m = ins.depth_m.max(TABLE_Z - t[2]);
            ins.final_offset_m = ((t[0] - hole[0]).powi(2) + (t[1] - hole[1]).powi(2)).sqrt();
            if reached.is_none() && TABLE_Z - t[2] >= INSERT_DEPTH_M {
                reached = Some((k + 1) as f64 * DT);
            }
            // Done once inserted and pressing the floor with the desired force (within 5 %).
            if reached.is_some() && w[2] >= 0.95 * INSERT_FORCE_N {
                break;
            }
        }
        let w = wrench(&self.sim);
        ins.max_force_n = ins.max_force_n.max(Vector3::new(w[0], w[1], w[2]).norm());
        ins.final_force_n = w[2];
        if let Some(t) = reached {
            ins.seconds = t;
        }
        ins.succeeded =
            reached.is_some() && !ins.force_stop && ins.max_force_n <= INSERT_FORCE_LIMIT_N;
        tip.push(self.tip()?);
        Ok(RunResult {
            tip,
            insertion: Some(ins),
        })
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelResult {
    pub demos: usize,
    pub targets: usize,
    pub successes: usize,
    /// Closed loop only: paths that reached their cylinder and were inserted by force, and how
    /// many of those succeeded.
    pub insertions_attempted: usize,
    pub insertions_succeeded: usize,
    /// Each insertion (target index, result), closed loop only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub insertions: Vec<(usize, Insertion)>,
}

/// Models from the first N demonstrations of the seed's set, for each N in `counts`, on the
/// first `targets` of the 18 (all when None); closed loop through the simulator (with the
/// insertion) unless `kinematic`.
pub fn run(
    counts: &[usize],
    seed: u64,
    kinematic: bool,
    targets_used: Option<usize>,
) -> anyhow::Result<Vec<ModelResult>> {
    let max = counts.iter().copied().max().unwrap_or(0);
    let (mut tg, demos, _) = scenario(seed, max);
    if let Some(n) = targets_used {
        tg.truncate(n);
    }
    let mut cell = if kinematic {
        None
    } else {
        // Every run starts at the demonstrations' mean start (the tip's; the flange above it).
        let mut st = [0.0; 3];
        for d in &demos {
            for (c, v) in st.iter_mut().zip(&d[0]) {
                *c += v / demos.len() as f64;
            }
        }
        st[2] += PEG_TIP;
        Some(Cell::new(st)?)
    };
    counts
        .iter()
        .map(|&n| {
            let model = apprentice_ppca::learn(
                &format!("transfer-{n}"),
                &demos[..n],
                &LearnConfig {
                    components: Components::ExplainedVariance(0.99),
                    ..Default::default()
                },
            )?;
            let mut ok = 0;
            let mut insertions = Vec::new();
            for (k, t) in tg.iter().enumerate() {
                let path = match cell.as_mut() {
                    Some(c) => {
                        let r = c.run(&model, *t, perceived(seed, k, *t))?;
                        if let Some(i) = r.insertion {
                            insertions.push((k, i));
                        }
                        r.tip
                    }
                    None => bent_path(&model, *t)?,
                };
                if enters_through_top(&path, *t) {
                    ok += 1;
                }
            }
            Ok(ModelResult {
                demos: n,
                targets: tg.len(),
                successes: ok,
                insertions_attempted: insertions.len(),
                insertions_succeeded: insertions.iter().filter(|(_, i)| i.succeeded).count(),
                insertions,
            })
        })
        .collect()
}
