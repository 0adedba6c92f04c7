//! Reactive execution (issue 15): an approved plan runs through `apprentice-control` instead of
//! being streamed open loop.
//!
//! At approval the plan becomes a controller task ([`task_for_plan`]):
//!
//! - the controller moves every own joint (not a finger, not shared with another effector's
//!   chain) of each end effector whose own joints the plan moves, and the shared joints (a
//!   torso) the plan moves; finger joints are streamed from the knots by time, as in stream
//!   mode; an effector that only shared joints move is a passenger (no task);
//! - per controlled effector: when its tool point travels (FK of the knots, more than 1 mm) a
//!   `[[path]]` through the knots' tool points and orientations, its progress on the trapezoid
//!   (top speed `speed_factor` x length / plan duration; progress weight = path weight);
//!   otherwise a `[[target]]` on the plan's pose at the plan time (held still, or turned in
//!   place);
//! - a `[posture]` task (weight [`ReactiveConfig::posture_weight`]) towards the plan's
//!   configuration at the longest path's progress, its rate along that progress as
//!   feed-forward: the redundancy (elbows, the torso) follows the plan;
//! - every learned move-in-line of the plan (a `move_in_line` row in the plan's report, by
//!   effector frame) is a hard `[[line_tube]]` from the tool's start to its end point (lateral
//!   tolerance and orientation tolerance from [`ReactiveConfig`], the KB's defaults), and makes the
//!   motion compliant across the line (`[[admittance]]`: the tool yields to the measured force
//!   in the two directions orthogonal to the line; along it nothing is pressed);
//! - the force limit is [`ReactiveConfig::force_limit_n`].
//!
//! A **PPCA plan** (issue 16: its report carries `ppca`, [`apprentice_contract::PpcaPlan`]: the
//! effector, the model, the target, optionally an axis lock) is not run through its knots: the
//! controller gets [`ppca_task`], the Table I task of `apprentice-control` with the model inside
//! its QP and its end pulled to the target (the orientation task replaced by the plan's axis
//! lock, no posture task), over the effector's chain only. Its knots are the controller's
//! predicted motion ([`ppca_plan`] builds such a plan: the same task on a perfectly tracking
//! robot), what the operator previews; the approval digest covers the report, so the model and
//! the target that run are the approved ones. A report that names `ppca` but does not read is
//! refused (never run as a path). DONE as for a path (the model's path at its end, the tool
//! within the tolerance of it).
//!
//! Per [`crate::Executor::tick`] the controller runs once on the measured joints and the
//! measured wrist wrench (`robot_state_t.force_torque`); its joint velocities are integrated
//! into the executor's own setpoint (never into the measured state, which carries the arm's
//! tracking error: integrating that would add the error to the command at every tick), which is
//! what is commanded. A tick whose computation took longer than [`ReactiveConfig::deadline_s`]
//! is not applied: the setpoint is held (zero velocity), the progress restored, the miss counted
//! and reported in the status. A measured force above the limit stops the motion
//! ([`crate::Fault::ForceLimit`], the setpoint held). The plan is DONE when every path is at its
//! end and every tool within [`ReactiveConfig::goal_tolerance_m`] /
//! [`ReactiveConfig::goal_tolerance_rad`] of its reference; FAILED when that takes longer than
//! twice the plan's duration plus the settle timeout.
//!
//! What the plan does not carry is not enforced: the planner's TSR and axis-lock constraints are
//! goal constraints at the last knot (their parameters are in the plan request, not in `plan_t`);
//! the controller converges to the last knot's pose, which satisfies them.

use apprentice_contract::{MoveInLine, PlanReport, Pose, Quat};
use apprentice_control::task::{
    AdmittanceConfig, AxisLockConfig, LimitsConfig, LineTubeConfig, PathConfig, PostureConfig,
    SolverConfig, TargetConfig,
};
use apprentice_control::{Controller, Outcome, SoftKind, Stop, TaskConfig, TickReport};
use apprentice_lcmtypes::apprentice::{
    control_hard_t, control_path_t, control_soft_t, control_tick_t, plan_t,
};
use apprentice_lcmtypes::bot_core::force_torque_t;
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

/// The reactive executor's parameters. Defaults in parentheses.
#[derive(Debug, Clone, PartialEq)]
pub struct ReactiveConfig {
    /// Nominal control rate, Hz (200). The bus loop runs at it; in lock step the harness steps
    /// the simulation at it.
    pub rate_hz: f64,
    /// A tick whose controller computation (wall clock) takes longer than this is not applied:
    /// the robot is held and the miss counted. None: no deadline (lock step, where wall time
    /// must not change the result). The service sets 1 / `rate_hz`.
    pub deadline_s: Option<f64>,
    /// A measured contact force above this, N, on any effector the plan moves, stops the motion (50).
    pub force_limit_n: f64,
    /// Lateral tolerance of a move-in-line's tube, m (0.006: 0.6 of the KB's learned default
    /// of 1 cm, so that a hand pressed against the tube is still inside the learned constraint:
    /// with the tube at the tolerance itself a hand riding it sat at 10.0 mm and the scripted
    /// operator's watch at the tolerance corrected it; at 0.8 one tray trial still needed a
    /// correction).
    pub line_tolerance_m: f64,
    /// Orientation tolerance of a move-in-line's tube, rad (0.03: 0.6 of the KB's 0.05); None:
    /// none.
    pub line_orientation_tolerance_rad: Option<f64>,
    /// Path and orientation task gains (1/s) and slack weights (5, 100).
    pub gain: f64,
    pub weight: f64,
    /// Compliance across a move-in-line, m/s per N, and its weight (0.002, 100).
    pub compliance_mps_per_n: f64,
    pub compliance_weight: f64,
    /// Path speed change per newton of force along the path, m/s per N (0.002): a force
    /// against the motion slows it, a larger one reverses it.
    pub force_gain_mps_per_n: f64,
    /// Top path speed = this x path length / plan duration (1.25), and the trapezoid's
    /// acceleration reaches it over `ramp_fraction` of the length (0.1).
    pub speed_factor: f64,
    pub ramp_fraction: f64,
    /// Arrived: every tool within this of its reference (0.002 m, 0.02 rad).
    pub goal_tolerance_m: f64,
    pub goal_tolerance_rad: f64,
    /// Every `log_every`-th tick is kept for the CONTROL_TICK log (10: 20 Hz at 200 Hz); 1 = all.
    pub log_every: u32,
    /// Weight of the joint-space posture task towards the plan's configuration at the
    /// progress (1: it decides what the paths leave free, the elbows and the torso).
    pub posture_weight: f64,
}

impl Default for ReactiveConfig {
    fn default() -> Self {
        ReactiveConfig {
            rate_hz: 200.0,
            deadline_s: None,
            force_limit_n: 50.0,
            line_tolerance_m: 0.006,
            line_orientation_tolerance_rad: Some(0.03),
            gain: 5.0,
            weight: 100.0,
            compliance_mps_per_n: 0.002,
            compliance_weight: 100.0,
            force_gain_mps_per_n: 0.002,
            speed_factor: 1.25,
            ramp_fraction: 0.1,
            goal_tolerance_m: 0.002,
            goal_tolerance_rad: 0.02,
            log_every: 10,
            posture_weight: 1.0,
        }
    }
}

impl ReactiveConfig {
    /// Range checks, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("reactive {name} must be > 0 and finite, got {v}"))
            }
        };
        pos("rate_hz", self.rate_hz)?;
        if let Some(d) = self.deadline_s {
            pos("deadline_s", d)?;
        }
        pos("force_limit_n", self.force_limit_n)?;
        pos("line_tolerance_m", self.line_tolerance_m)?;
        if let Some(o) = self.line_orientation_tolerance_rad {
            pos("line_orientation_tolerance_rad", o)?;
        }
        pos("gain", self.gain)?;
        pos("weight", self.weight)?;
        pos("compliance_mps_per_n", self.compliance_mps_per_n)?;
        pos("compliance_weight", self.compliance_weight)?;
        if !(self.force_gain_mps_per_n.is_finite() && self.force_gain_mps_per_n >= 0.0) {
            return Err(format!(
                "reactive force_gain_mps_per_n must be >= 0, got {}",
                self.force_gain_mps_per_n
            ));
        }
        pos("speed_factor", self.speed_factor)?;
        if !(self.ramp_fraction > 0.0 && self.ramp_fraction <= 0.5) {
            return Err(format!(
                "reactive ramp_fraction must be in (0, 0.5], got {}",
                self.ramp_fraction
            ));
        }
        pos("goal_tolerance_m", self.goal_tolerance_m)?;
        pos("goal_tolerance_rad", self.goal_tolerance_rad)?;
        pos("posture_weight", self.posture_weight)?;
        if self.log_every == 0 {
            return Err("reactive log_every must be >= 1".into());
        }
        Ok(())
    }
}

/// How one effector is driven.
#[derive(Debug, Clone)]
enum Drive {
    /// A path with the knots' orientations (`path`: its controller index; `cum[k]`: the arc
    /// length at knot k + 1).
    Path { path: usize, cum: Vec<f64> },
    /// Target `target` follows the plan's pose at the plan time.
    Timed { target: usize },
    /// A PPCA model's path (`[[ppca]]` 0) with its end pulled to the plan's `target`, given to
    /// the controller once: no per-tick reference.
    Ppca { target: [f64; 3] },
}

/// One reactive execution: the controller, the setpoint it integrates, counters.
pub(crate) struct ReactiveRun {
    pub(crate) ctl: Controller,
    /// (plan joint index, model dof) of the coordinates the controller moves.
    pub(crate) joints: Vec<usize>,
    /// Plan joints streamed by time (finger joints among the moving ones).
    pub(crate) streamed: Vec<usize>,
    /// The plan's knots as full configurations (the posture references).
    knots: Vec<Vec<f64>>,
    /// The commanded setpoint per entry of `joints` (None until the first running tick).
    pub(crate) setpoint: Option<Vec<f64>>,
    /// Per controller effector: its frame and how it is driven.
    drives: Vec<(apprentice_robot::FrameId, Drive)>,
    /// Per controller effector: true for the left hand's force_torque fields.
    left: Vec<bool>,
    pub(crate) last_tick: Option<i64>,
    pub(crate) ticks: u64,
    pub(crate) misses: u64,
    pub(crate) max_force_n: f64,
    pub(crate) last_solve_s: f64,
    pub(crate) max_solve_s: f64,
    /// The ticks kept for the CONTROL_TICK log since the last [`crate::Executor::take_tick_log`].
    pub(crate) log: Vec<TickRecord>,
}

/// One controller tick as it is logged (CONTROL_TICK, JSON).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TickRecord {
    pub utime: i64,
    pub plan_id: String,
    pub tick: u64,
    /// Held instead of applied (deadline missed).
    pub missed: bool,
    pub dt_s: f64,
    /// Measured coordinates the controller moves (names in `joints`), rad or m.
    pub joints: Vec<String>,
    pub q: Vec<f64>,
    /// Per effector (names in `effectors`): measured force, N, base frame.
    pub effectors: Vec<String>,
    pub force_n: Vec<[f64; 3]>,
    /// Per effector: measured torque, N m, base frame.
    pub torque_nm: Vec<[f64; 3]>,
    /// Per path: progress s, length, rate, reference speed, tangential force.
    pub paths: Vec<[f64; 5]>,
    /// Soft task functions: kind, index, error (m, rad or N), rotation part.
    pub soft: Vec<(String, usize, f64, f64)>,
    /// Hard rows active this tick: kind and constraint index (joint rows: model dof).
    pub active_hard: Vec<(String, usize)>,
    /// Commanded joint velocities (same order as `joints`).
    pub qdot: Vec<f64>,
    pub iterations: u32,
    pub solve_time_s: f64,
    /// The whole tick (FK, rows, solve), s.
    pub tick_time_s: f64,
}

impl TickRecord {
    /// The record as it is published on CONTROL_TICK.
    pub fn to_lcm(&self) -> control_tick_t {
        let n = |v: usize| i32::try_from(v).unwrap_or(i32::MAX);
        control_tick_t {
            utime: self.utime,
            plan_id: self.plan_id.clone(),
            tick: i64::try_from(self.tick).unwrap_or(i64::MAX),
            missed: self.missed,
            dt: self.dt_s,
            num_joints: n(self.joints.len()),
            joint_names: self.joints.clone(),
            q: self.q.clone(),
            qdot: self.qdot.clone(),
            num_effectors: n(self.effectors.len()),
            effectors: self.effectors.clone(),
            wrench: self
                .force_n
                .iter()
                .zip(&self.torque_nm)
                .map(|(f, t)| f.iter().chain(t).copied().collect())
                .collect(),
            num_paths: n(self.paths.len()),
            paths: self
                .paths
                .iter()
                .map(|p| control_path_t {
                    s: p[0],
                    length: p[1],
                    s_rate: p[2],
                    v_ref: p[3],
                    tangential_force: p[4],
                })
                .collect(),
            num_soft: n(self.soft.len()),
            soft: self
                .soft
                .iter()
                .map(|(kind, index, error, rotation)| control_soft_t {
                    kind: kind.clone(),
                    index: n(*index),
                    error: *error,
                    rotation: *rotation,
                })
                .collect(),
            num_active_hard: n(self.active_hard.len()),
            active_hard: self
                .active_hard
                .iter()
                .map(|(kind, index)| control_hard_t {
                    kind: kind.clone(),
                    index: n(*index),
                })
                .collect(),
            iterations: i32::try_from(self.iterations).unwrap_or(i32::MAX),
            solve_time_s: self.solve_time_s,
            tick_time_s: self.tick_time_s,
        }
    }
}

/// `log_every` for a CONTROL_TICK rate: `"all"` (every tick) or a rate in Hz (at most
/// `rate_hz`; the nearest whole divisor of the control rate).
pub fn log_every_for(spec: &str, rate_hz: f64) -> Result<u32, String> {
    if spec == "all" {
        return Ok(1);
    }
    let hz: f64 = spec
        .parse()
        .map_err(|_| format!("--log-ticks {spec}: 'all' or a rate in Hz (e.g. 20)"))?;
    if !(hz.is_finite() && hz > 0.0) {
        return Err(format!("--log-ticks {spec}: the rate must be > 0 Hz"));
    }
    let every = (rate_hz / hz).round().max(1.0);
    if every > f64::from(u32::MAX) {
        return Err(format!("--log-ticks {spec}: below one tick per 2^32"));
    }
    Ok(every as u32)
}

/// The full model configuration at each knot: the plan's joints over `base`.
fn knot_configs(plan: &plan_t, dof: &[usize], base: &[f64]) -> Vec<Vec<f64>> {
    plan.q
        .iter()
        .map(|k| {
            let mut q = base.to_vec();
            for (j, &d) in dof.iter().enumerate() {
                q[d] = k[j];
            }
            q
        })
        .collect()
}

/// Why a plan cannot run reactively.
fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The controller task for `plan` (checked: `dof` maps its joints, `moving` are the ones that
/// change), starting from the measured full configuration `measured`. Returns the task, the
/// controlled (plan joint, dof) pairs, the streamed plan joints and each effector's drive.
#[allow(clippy::type_complexity)]
fn task_for_plan(
    robot: &Robot,
    cfg: &ReactiveConfig,
    plan: &plan_t,
    dof: &[usize],
    moving: &[usize],
    measured: &[f64],
) -> Result<
    (
        TaskConfig,
        Vec<usize>,
        Vec<usize>,
        Vec<(String, apprentice_robot::FrameId, Drive)>,
        Vec<Vec<f64>>,
    ),
    String,
> {
    let fingers = robot.gripper_dofs();
    // Coordinates in the chains of two or more effectors (a torso) are controlled when the
    // plan moves them; an effector that only such joints move (the other hand while the torso
    // turns) is a passenger: no task of its own; the posture task keeps the torso on the plan.
    let chains: Vec<Vec<usize>> = robot
        .end_effectors
        .iter()
        .map(|e| robot.model.chain_dofs(e.frame))
        .collect();
    let shared = |d: usize| chains.iter().filter(|c| c.contains(&d)).count() > 1;
    let own = |d: usize| !fingers.contains(&d) && !shared(d);
    // Every own joint of each effector whose own joints the plan moves (not only the moving
    // ones: the controller needs the arm's whole freedom).
    let mut joints: Vec<usize> = Vec::new();
    for c in &chains {
        if moving.iter().any(|&j| own(dof[j]) && c.contains(&dof[j])) {
            joints.extend(c.iter().copied().filter(|&d| own(d)));
        }
    }
    let passengers: Vec<bool> = chains
        .iter()
        .map(|c| !c.iter().any(|d| joints.contains(d)))
        .collect();
    joints.extend(
        moving
            .iter()
            .map(|&j| dof[j])
            .filter(|&d| !fingers.contains(&d) && shared(d)),
    );
    joints.sort_unstable();
    joints.dedup();
    let streamed: Vec<usize> = moving
        .iter()
        .copied()
        .filter(|&j| fingers.contains(&dof[j]))
        .collect();
    if joints.is_empty() {
        return Err("the plan moves no joint the controller can drive".into());
    }
    let dofs = robot.model.dofs();
    let names: Vec<String> = joints.iter().map(|&d| dofs[d].name.clone()).collect();
    let knots = knot_configs(plan, dof, measured);
    let duration = plan.t.last().copied().unwrap_or(0.0) - plan.t[0];
    let report = plan_report(plan)?;
    if let Some(pp) = report.as_ref().and_then(|r| r.ppca.as_ref()) {
        let e = robot.end_effector(&pp.effector).ok_or_else(|| {
            format!(
                "ppca effector '{}' is not an end effector of {}",
                pp.effector, robot.name
            )
        })?;
        let chain = robot.model.chain_dofs(e.frame);
        if let Some(&d) = joints.iter().find(|d| !chain.contains(d)) {
            return Err(format!(
                "a ppca plan moves only its effector's chain: {} is not in {}'s",
                dofs[d].name, pp.effector
            ));
        }
        let joints: Vec<usize> = chain.iter().copied().filter(|&d| own(d)).collect();
        let names: Vec<String> = joints.iter().map(|&d| dofs[d].name.clone()).collect();
        let task = ppca_task(cfg, pp, names)?;
        let drives = vec![(e.name.clone(), e.frame, Drive::Ppca { target: pp.target })];
        return Ok((task, joints, streamed, drives, knots));
    }
    let frame_name = |f: apprentice_robot::FrameId| {
        robot
            .model
            .frames()
            .get(f.index())
            .map(|fr| fr.name.clone())
            .unwrap_or_default()
    };
    let mut task = TaskConfig {
        solver: SolverConfig::default(),
        limits: LimitsConfig {
            joints: names,
            force_limit_n: cfg.force_limit_n,
            ..LimitsConfig::default()
        },
        path: Vec::new(),
        orientation: Vec::new(),
        target: Vec::new(),
        admittance: Vec::new(),
        workspace: Vec::new(),
        tsr: Vec::new(),
        axis_lock: Vec::new(),
        line_tube: Vec::new(),
        ppca: Vec::new(),
        posture: Some(PostureConfig {
            gain: cfg.gain,
            weight: cfg.posture_weight,
            path: None,
        }),
    };
    let mut drives = Vec::new();
    let mut state = robot.model.new_state();
    for (ei, e) in robot.end_effectors.iter().enumerate() {
        if passengers[ei] {
            continue;
        }
        let mut pts: Vec<Vector3<f64>> = Vec::with_capacity(knots.len());
        let mut rot: Vec<UnitQuaternion<f64>> = Vec::with_capacity(knots.len());
        for q in &knots {
            robot.model.forward_kinematics(q, &mut state).map_err(err)?;
            let p = state.pose(e.frame).map_err(err)?;
            pts.push(p.translation);
            rot.push(p.quaternion());
        }
        let len: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if len > 1e-3 && duration > 0.0 {
            // Waypoints: the knots' tool points and orientations; a point repeating the last
            // one replaces its orientation (the hand turned there).
            let mut way: Vec<[f64; 3]> = vec![[pts[0].x, pts[0].y, pts[0].z]];
            let mut orient: Vec<Quat> = vec![Quat::from_unit(&rot[0])];
            for (p, r) in pts[1..].iter().zip(&rot[1..]) {
                let l = way[way.len() - 1];
                if (p - Vector3::from(l)).norm() > 1e-5 {
                    way.push([p.x, p.y, p.z]);
                    orient.push(Quat::from_unit(r));
                } else if let Some(o) = orient.last_mut() {
                    *o = Quat::from_unit(r);
                }
            }
            let vmax = (cfg.speed_factor * len / duration).clamp(1e-3, 1.0);
            task.path.push(PathConfig {
                effector: e.name.clone(),
                waypoints: way,
                gain: cfg.gain,
                weight: cfg.weight,
                progress_weight: cfg.weight,
                max_speed_mps: vmax,
                max_accel_mps2: vmax * vmax / (2.0 * cfg.ramp_fraction * len),
                start_speed_mps: 0.1 * vmax,
                force_gain_mps_per_n: cfg.force_gain_mps_per_n,
                orientations: orient,
                orientation_gain: cfg.gain,
                orientation_weight: cfg.weight,
            });
            // The learned move-in-line of this effector, if the plan had one.
            let fname = frame_name(e.frame);
            let line = report.as_ref().is_some_and(|r| {
                r.report.residuals.iter().any(|x| {
                    x.constraint == "move_in_line" && (x.frame == fname || x.effector == e.name)
                })
            });
            if line && (pts[pts.len() - 1] - pts[0]).norm() > 1e-3 {
                let (a, b) = (pts[0], pts[pts.len() - 1]);
                log::debug!(
                    "{}: tube of {} from {:.4?} to {:.4?}",
                    plan.plan_id,
                    e.name,
                    a.as_slice(),
                    b.as_slice()
                );
                task.line_tube.push(LineTubeConfig {
                    effector: e.name.clone(),
                    start: [a.x, a.y, a.z],
                    end: [b.x, b.y, b.z],
                    constraint: MoveInLine {
                        lateral_tolerance_m: cfg.line_tolerance_m,
                        orientation_tolerance_rad: cfg.line_orientation_tolerance_rad,
                    },
                });
                let u = (b - a).normalize();
                task.admittance.push(AdmittanceConfig {
                    effector: e.name.clone(),
                    directions: vec![[u.x, u.y, u.z]],
                    force_n: vec![0.0],
                    gain_mps_per_n: cfg.compliance_mps_per_n,
                    compliance_mps_per_n: cfg.compliance_mps_per_n,
                    // along the line the path decides: that row weighs almost nothing
                    weight: 1e-6,
                    compliance_weight: cfg.compliance_weight,
                });
            }
            drives.push((
                e.name.clone(),
                e.frame,
                Drive::Path {
                    path: task.path.len() - 1,
                    cum: pts
                        .windows(2)
                        .scan(0.0, |acc, w| {
                            *acc += (w[1] - w[0]).norm();
                            Some(*acc)
                        })
                        .collect(),
                },
            ));
        } else {
            task.target.push(TargetConfig {
                effector: e.name.clone(),
                gain: cfg.gain,
                weight: cfg.weight,
                orientation_weight: cfg.weight,
                max_speed_mps: 0.25,
            });
            drives.push((
                e.name.clone(),
                e.frame,
                Drive::Timed {
                    target: task.target.len() - 1,
                },
            ));
        }
    }
    if drives.is_empty() {
        return Err("the plan's joints move no end effector".into());
    }
    // The posture follows the longest path's progress.
    if let Some(p) = task.posture.as_mut() {
        p.path = (0..task.path.len()).max_by(|&a, &b| {
            let l = |i: usize| -> f64 {
                task.path[i]
                    .waypoints
                    .windows(2)
                    .map(|w| (Vector3::from(w[1]) - Vector3::from(w[0])).norm())
                    .sum()
            };
            l(a).total_cmp(&l(b))
        });
    }
    Ok((task, joints, streamed, drives, knots))
}

/// The plan's report: None when `report_json` is empty or not a [`PlanReport`] (a plan from a
/// peer that carries no report runs through its knots); an error when it names a `ppca` model
/// but does not read (a PPCA plan never silently runs as a path through its knots).
fn plan_report(plan: &plan_t) -> Result<Option<PlanReport>, String> {
    match serde_json::from_str::<PlanReport>(&plan.report_json) {
        Ok(r) => Ok(Some(r)),
        Err(e) => {
            let names_ppca = serde_json::from_str::<serde_json::Value>(&plan.report_json)
                .ok()
                .is_some_and(|v| v.get("ppca").is_some());
            if names_ppca {
                Err(format!("the plan's ppca report does not read: {e}"))
            } else {
                Ok(None)
            }
        }
    }
}

/// The controller task of a PPCA plan (issue 16): the Table I task file
/// (`apprentice_control::ppca::TABLE_I_TOML`: tool attached to `f(s, χ)`, progress on the
/// trapezoid, end to the target with τ = 0.125 s, χ to zero, orientation, joint and workspace
/// limits) on `pp.effector` with `pp.model`; the orientation task replaced by the hard axis lock
/// when the plan has one; the executor's force limit; the controller moves `joints` (names). No
/// posture task: the model's path and the limits decide. The target goes in with
/// [`ReactiveRun::new`].
pub fn ppca_task(
    cfg: &ReactiveConfig,
    pp: &apprentice_contract::PpcaPlan,
    joints: Vec<String>,
) -> Result<TaskConfig, String> {
    if pp.target.iter().any(|v| !v.is_finite()) {
        return Err(format!("ppca target {:?} is not finite", pp.target));
    }
    let mut task = apprentice_control::ppca::default_task(pp.model.clone())
        .map_err(|e| format!("ppca model {}: {e}", pp.model.name))?;
    for p in &mut task.ppca {
        p.effector = pp.effector.clone();
    }
    for o in &mut task.orientation {
        o.effector = pp.effector.clone();
    }
    for w in &mut task.workspace {
        w.effector = pp.effector.clone();
    }
    if let Some(lock) = &pp.axis_lock {
        task.orientation.clear();
        task.axis_lock.push(AxisLockConfig {
            effector: pp.effector.clone(),
            goal: Pose::default(),
            constraint: lock.clone(),
        });
    }
    task.limits.joints = joints;
    task.limits.force_limit_n = cfg.force_limit_n;
    Ok(task)
}

/// The coordinates a PPCA plan of the effector at `frame` moves: its chain without the
/// gripper's fingers (model indices).
pub fn ppca_joints(robot: &Robot, frame: apprentice_robot::FrameId) -> Vec<usize> {
    let fingers = robot.gripper_dofs();
    robot
        .model
        .chain_dofs(frame)
        .into_iter()
        .filter(|d| !fingers.contains(d))
        .collect()
}

/// A PPCA plan from the full configuration `start` (model coordinates): the controller's
/// predicted motion as knots, what the operator previews and approves. The same task as the
/// reactive mode runs ([`ppca_task`]) is ticked at `cfg.rate_hz` on a perfectly tracking robot
/// (no force) until the path's end (the tool within 1 mm of `f(1, χ)`), at most `max_s`
/// seconds; every `knot_dt_s` (and the last tick) is a knot. The report carries `pp` (so the
/// approval digest covers the model and the target).
pub fn ppca_plan(
    robot: &Robot,
    cfg: &ReactiveConfig,
    plan_id: &str,
    start: &[f64],
    pp: &apprentice_contract::PpcaPlan,
    knot_dt_s: f64,
    max_s: f64,
) -> Result<plan_t, String> {
    let e = robot
        .end_effector(&pp.effector)
        .ok_or_else(|| format!("ppca effector '{}' is not an end effector", pp.effector))?;
    if start.len() != robot.model.dof_count() {
        return Err(format!(
            "start has {} values, the robot {} coordinates",
            start.len(),
            robot.model.dof_count()
        ));
    }
    let joints = ppca_joints(robot, e.frame);
    let dofs = robot.model.dofs();
    let names: Vec<String> = joints.iter().map(|&d| dofs[d].name.clone()).collect();
    let mut ctl = Controller::new(robot, ppca_task(cfg, pp, names.clone())?).map_err(err)?;
    ctl.inputs.ppca_targets[0] = Some(pp.target);
    let dt = 1.0 / cfg.rate_hz;
    let every = (knot_dt_s / dt).round().max(1.0) as usize;
    let mut q = start.to_vec();
    let (lo, hi) = (robot.model.lower_limits(), robot.model.upper_limits());
    let pick = |q: &[f64]| joints.iter().map(|&d| q[d]).collect::<Vec<f64>>();
    let (mut t, mut qs) = (vec![0.0], vec![pick(&q)]);
    let ticks = (max_s / dt).ceil() as usize;
    let mut done = false;
    for k in 1..=ticks {
        match ctl.tick(&q, dt).map_err(err)? {
            Outcome::Move => {}
            Outcome::Stop(s) => return Err(format!("predicting the ppca motion: {s:?}")),
        }
        for &d in &joints {
            q[d] = (q[d] + ctl.report().qdot[d] * dt).clamp(lo[d], hi[d]);
        }
        done = ctl.paths_done(1e-3);
        if k % every == 0 || done {
            t.push(k as f64 * dt);
            qs.push(pick(&q));
        }
        if done {
            break;
        }
    }
    if !done {
        return Err(format!(
            "the predicted ppca motion did not reach the path's end within {max_s} s"
        ));
    }
    let report = PlanReport {
        status: apprentice_contract::Status::Solved,
        report: apprentice_contract::Report::default(),
        ppca: Some(pp.clone()),
    };
    Ok(plan_t {
        request_id: format!("ppca-{plan_id}"),
        status: plan_t::STATUS_SOLVED,
        plan_id: plan_id.to_string(),
        robot: robot.name.clone(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: qs.len() as i32,
        t,
        q: qs,
        report_json: serde_json::to_string(&report).map_err(err)?,
        ..Default::default()
    })
}

/// The left hand's force_torque fields serve effectors named `left*` / `l_*`; the right hand's
/// the others (as the simulator reports them).
fn is_left(name: &str) -> bool {
    name.starts_with("left") || name.starts_with("l_")
}

/// The force on effector `left` / right from a bot_core wrench (0 where the message has none).
pub(crate) fn hand_wrench(ft: &force_torque_t, left: bool) -> [f64; 6] {
    let (f, t) = if left {
        (&ft.l_hand_force, &ft.l_hand_torque)
    } else {
        (&ft.r_hand_force, &ft.r_hand_torque)
    };
    let g = |v: &Vec<f32>, i: usize| v.get(i).copied().unwrap_or(0.0) as f64;
    [g(f, 0), g(f, 1), g(f, 2), g(t, 0), g(t, 1), g(t, 2)]
}

impl ReactiveRun {
    pub(crate) fn new(
        robot: &Robot,
        cfg: &ReactiveConfig,
        plan: &plan_t,
        dof: &[usize],
        moving: &[usize],
        measured: &[f64],
    ) -> Result<ReactiveRun, String> {
        let (task, joints, streamed, drives, knots) =
            task_for_plan(robot, cfg, plan, dof, moving, measured)?;
        let mut ctl = Controller::new(robot, task).map_err(err)?;
        let mut out_drives = Vec::with_capacity(drives.len());
        for name in ctl.effectors() {
            let Some((_, f, d)) = drives.iter().find(|(n, _, _)| n == name) else {
                return Err(format!("controller effector {name} has no drive"));
            };
            out_drives.push((*f, d.clone()));
        }
        // A PPCA plan's target: the latent rows keep it once given.
        if let Some(target) = drives.iter().find_map(|(_, _, d)| match d {
            Drive::Ppca { target } => Some(*target),
            _ => None,
        }) {
            ctl.inputs.ppca_targets[0] = Some(target);
        }
        let left = ctl.effectors().iter().map(|n| is_left(n)).collect();
        Ok(ReactiveRun {
            ctl,
            joints,
            streamed,
            knots,
            setpoint: None,
            drives: out_drives,
            left,
            last_tick: None,
            ticks: 0,
            misses: 0,
            max_force_n: 0.0,
            last_solve_s: 0.0,
            max_solve_s: 0.0,
            log: Vec::new(),
        })
    }

    /// Sets the per-tick references: path orientations at the current progress, timed targets
    /// at the plan's pose at `q_tau` (the full configuration the plan has at this time).
    fn set_references(&mut self, robot: &Robot, q_tau: &[f64]) -> Result<(), String> {
        // Posture: the plan's configuration where the longest path's progress is (by arc
        // length between its knots), else at the plan time.
        let primary = self
            .drives
            .iter()
            .filter_map(|(_, d)| match d {
                Drive::Path { path, cum } => Some((*path, cum)),
                Drive::Timed { .. } | Drive::Ppca { .. } => None,
            })
            .max_by(|a, b| {
                let la = a.1.last().copied().unwrap_or(0.0);
                let lb = b.1.last().copied().unwrap_or(0.0);
                la.total_cmp(&lb)
            });
        let mut rate = vec![0.0; q_tau.len()];
        let posture = match primary {
            Some((path, cum)) => {
                let s = self.ctl.progress(path).unwrap_or(0.0);
                // knot k + 1 sits at cum[k]
                let k = cum
                    .partition_point(|&c| c < s)
                    .min(cum.len().saturating_sub(1));
                let (c0, c1) = (if k == 0 { 0.0 } else { cum[k - 1] }, cum[k]);
                let a = if c1 - c0 > 1e-12 {
                    ((s - c0) / (c1 - c0)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let (q0, q1) = (&self.knots[k], &self.knots[k + 1]);
                if c1 - c0 > 1e-12 {
                    for (r, (x, y)) in rate.iter_mut().zip(q0.iter().zip(q1)) {
                        *r = (y - x) / (c1 - c0);
                    }
                }
                q0.iter().zip(q1).map(|(x, y)| x + a * (y - x)).collect()
            }
            None => q_tau.to_vec(),
        };
        self.ctl.inputs.posture = Some(posture);
        self.ctl.inputs.posture_rate = Some(rate);
        let mut state = None;
        for (frame, d) in &self.drives {
            match d {
                Drive::Path { .. } | Drive::Ppca { .. } => {}
                Drive::Timed { target } => {
                    if state.is_none() {
                        let mut st = robot.model.new_state();
                        robot
                            .model
                            .forward_kinematics(q_tau, &mut st)
                            .map_err(err)?;
                        state = Some(st);
                    }
                    if let Some(st) = &state {
                        let p = st.pose(*frame).map_err(err)?;
                        self.ctl.inputs.targets[*target] =
                            Some(Pose::from_parts(p.translation, p.quaternion()));
                    }
                }
            }
        }
        Ok(())
    }

    /// Every path at its end and every tool within tolerance of its reference.
    pub(crate) fn arrived(&self, cfg: &ReactiveConfig) -> bool {
        let r = self.ctl.report();
        // (the position-based trapezoid approaches the end asymptotically: a tenth of the
        // position tolerance from it counts as there)
        let paths_end = r
            .paths
            .iter()
            .all(|p| p.length - p.s <= 0.1 * cfg.goal_tolerance_m);
        paths_end
            && r.soft.iter().all(|e| match e.kind {
                SoftKind::Path | SoftKind::Target => {
                    e.error <= cfg.goal_tolerance_m && e.rotation <= cfg.goal_tolerance_rad
                }
                _ => true,
            })
    }

    /// Smallest path progress fraction (1 without paths).
    pub(crate) fn progress(&self) -> f64 {
        self.ctl
            .report()
            .paths
            .iter()
            .map(|p| if p.length > 0.0 { p.s / p.length } else { 1.0 })
            .fold(1.0, f64::min)
    }
}

/// What one reactive tick decided.
pub(crate) enum TickResult {
    /// The setpoint to command (held on a miss).
    Command,
    /// The controller stopped (force limit) or failed: the plan aborts, the setpoint held.
    Stop(crate::Fault),
}

impl ReactiveRun {
    /// One control tick at `now`: measured `q` (full model), its wrench, the plan's full
    /// configuration at the plan time `q_tau`, the plan id (for faults and logs).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn tick(
        &mut self,
        robot: &Robot,
        cfg: &ReactiveConfig,
        plan_id: &str,
        now: i64,
        q: &[f64],
        ft: &force_torque_t,
        q_tau: &[f64],
    ) -> TickResult {
        let t_start = std::time::Instant::now();
        let dt = match self.last_tick {
            Some(t) if now > t => ((now - t) as f64 * 1e-6).min(0.1),
            // the same time twice (a second tick in one cycle): nothing to integrate
            Some(_) => return TickResult::Command,
            None => 1.0 / cfg.rate_hz,
        };
        self.last_tick = Some(now);
        if self.setpoint.is_none() {
            self.setpoint = Some(self.joints.iter().map(|&d| q[d]).collect());
        }
        for (k, &l) in self.left.iter().enumerate() {
            self.ctl.inputs.wrench[k] = hand_wrench(ft, l);
        }
        let fmax = self
            .ctl
            .inputs
            .wrench
            .iter()
            .map(|w| (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt())
            .fold(0.0, f64::max);
        self.max_force_n = self.max_force_n.max(fmax);
        if let Err(e) = self.set_references(robot, q_tau) {
            return TickResult::Stop(crate::Fault::Controller {
                plan: plan_id.to_string(),
                error: e,
            });
        }
        let before: Vec<f64> = (0..self.ctl.task().path.len())
            .map(|i| self.ctl.progress(i).unwrap_or(0.0))
            .collect();
        let out = self.ctl.tick(q, dt);
        let elapsed = t_start.elapsed().as_secs_f64();
        self.ticks += 1;
        let missed = cfg.deadline_s.is_some_and(|d| elapsed > d);
        let result = match out {
            Err(e) => TickResult::Stop(crate::Fault::Controller {
                plan: plan_id.to_string(),
                error: e.to_string(),
            }),
            Ok(Outcome::Stop(Stop::ForceLimit {
                effector,
                force_n,
                limit_n,
            })) => TickResult::Stop(crate::Fault::ForceLimit {
                plan: plan_id.to_string(),
                effector,
                force_n,
                limit_n,
            }),
            Ok(Outcome::Move) if missed => {
                self.misses += 1;
                for (i, s) in before.iter().enumerate() {
                    self.ctl.set_progress(i, *s);
                }
                TickResult::Command
            }
            Ok(Outcome::Move) => {
                let qdot = &self.ctl.report().qdot;
                let lo = robot.model.lower_limits();
                let hi = robot.model.upper_limits();
                if let Some(sp) = self.setpoint.as_mut() {
                    for (k, &d) in self.joints.iter().enumerate() {
                        sp[k] = (sp[k] + qdot[d] * dt).clamp(lo[d], hi[d]);
                    }
                }
                TickResult::Command
            }
        };
        self.last_solve_s = self.ctl.report().solve_time_s;
        self.max_solve_s = self.max_solve_s.max(self.last_solve_s);
        if missed || self.ticks % u64::from(cfg.log_every) == 1 || cfg.log_every == 1 {
            let rec = self.record(robot, plan_id, now, dt, q, missed, elapsed);
            self.log.push(rec);
            // (bounded: a caller that never takes the log loses the oldest)
            if self.log.len() > 10_000 {
                self.log.drain(..5_000);
            }
        }
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        robot: &Robot,
        plan_id: &str,
        now: i64,
        dt: f64,
        q: &[f64],
        missed: bool,
        tick_time_s: f64,
    ) -> TickRecord {
        let r: &TickReport = self.ctl.report();
        let dofs = robot.model.dofs();
        TickRecord {
            utime: now,
            plan_id: plan_id.to_string(),
            tick: self.ticks,
            missed,
            dt_s: dt,
            joints: self.joints.iter().map(|&d| dofs[d].name.clone()).collect(),
            q: self.joints.iter().map(|&d| q[d]).collect(),
            effectors: self.ctl.effectors().iter().map(|s| s.to_string()).collect(),
            force_n: self
                .ctl
                .inputs
                .wrench
                .iter()
                .map(|w| [w[0], w[1], w[2]])
                .collect(),
            torque_nm: self
                .ctl
                .inputs
                .wrench
                .iter()
                .map(|w| [w[3], w[4], w[5]])
                .collect(),
            paths: r
                .paths
                .iter()
                .map(|p| [p.s, p.length, p.s_rate, p.v_ref, p.tangential_force_n])
                .collect(),
            soft: r
                .soft
                .iter()
                .map(|e| (format!("{:?}", e.kind), e.index, e.error, e.rotation))
                .collect(),
            active_hard: r
                .active_hard
                .iter()
                .map(|(k, i)| (format!("{k:?}"), *i))
                .collect(),
            qdot: if missed {
                vec![0.0; self.joints.len()]
            } else {
                self.joints.iter().map(|&d| r.qdot[d]).collect()
            },
            iterations: r.iterations,
            solve_time_s: r.solve_time_s,
            tick_time_s,
        }
    }
}

/// Reactive counters over every plan this executor ran (the heartbeat and tests read them).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReactiveStats {
    /// Plans run reactively, controller ticks, ticks held for a missed deadline.
    pub plans: u64,
    pub ticks: u64,
    pub misses: u64,
    /// Plans stopped by the force limit.
    pub force_stops: u64,
    /// Largest measured force on a controlled effector, N.
    pub max_force_n: f64,
    /// Longest QP solve, s.
    pub max_solve_s: f64,
}

use crate::{status, Executor, Fault, Phase, Refusal};
use apprentice_lcmtypes::apprentice::{exec_status_t, joint_command_t};

impl Executor {
    /// The controller for an approved plan in reactive mode (None in stream mode).
    pub(crate) fn reactive_run(
        &self,
        plan: &plan_t,
        dof: &[usize],
        moving: &[usize],
    ) -> Result<Option<Box<ReactiveRun>>, Refusal> {
        let Some(rc) = &self.cfg.reactive else {
            return Ok(None);
        };
        let Some((_, m)) = &self.measured else {
            return Err(Refusal::NoRobotState);
        };
        // A plan that moves no arm joint (only fingers, or nothing: the robot is already there)
        // has nothing to control: it is streamed.
        let fingers = self.robot.gripper_dofs();
        if moving.iter().all(|&j| fingers.contains(&dof[j])) {
            return Ok(None);
        }
        ReactiveRun::new(&self.robot, rc, plan, dof, moving, m)
            .map(|r| Some(Box::new(r)))
            .map_err(|reason| Refusal::Reactive {
                plan: plan.plan_id.clone(),
                reason,
            })
    }

    /// Reactive counters over every plan run so far (the running one included).
    pub fn reactive_stats(&self) -> ReactiveStats {
        let mut s = self.reactive_stats;
        if let Some(r) = self.current.as_ref().and_then(|c| c.reactive.as_ref()) {
            s.ticks += r.ticks;
            s.misses += r.misses;
            s.max_force_n = s.max_force_n.max(r.max_force_n);
        }
        s
    }

    /// The control rate of the bus loop: the reactive rate, else the streaming command rate.
    pub fn command_hz(&self) -> f64 {
        self.cfg
            .reactive
            .as_ref()
            .map_or(crate::service::COMMAND_HZ, |r| r.rate_hz)
    }

    /// The controller ticks kept for the CONTROL_TICK log since the last call (every
    /// [`ReactiveConfig::log_every`]-th tick and every missed one).
    pub fn take_tick_log(&mut self) -> Vec<TickRecord> {
        let mut out = std::mem::take(&mut self.finished_tick_log);
        if let Some(r) = self.current.as_mut().and_then(|c| c.reactive.as_mut()) {
            out.append(&mut r.log);
        }
        out
    }

    /// [`Executor::tick`] for a plan run by the controller (past the start confirmation and the
    /// state-staleness check).
    pub(crate) fn tick_reactive(
        &mut self,
        now: i64,
        bounds: &[f64],
        fingers: &[usize],
    ) -> (Option<joint_command_t>, exec_status_t) {
        let (Some(rc), Some((_, m))) = (self.cfg.reactive.clone(), self.measured.clone()) else {
            return (None, self.last_status(now));
        };
        let settle = self.cfg.settle_timeout_s;
        let robot = self.robot.clone();
        let wrench = self.wrench.clone();
        let Some(c) = self.current.as_mut() else {
            return (None, self.last_status(now));
        };
        let p = &c.plan;
        let end = *p.t.last().unwrap_or(&0.0);
        let run_s = match c.phase {
            Phase::Paused { since } => (since - c.started - c.paused_us) as f64 * 1e-6,
            _ => (now - c.started - c.paused_us) as f64 * 1e-6,
        };
        let tau = run_s.clamp(0.0, end.max(0.0));
        // The plan's configuration at tau (its joints interpolated, the rest as measured).
        let k =
            p.t.partition_point(|&t| t <= tau)
                .saturating_sub(1)
                .min(p.t.len().saturating_sub(2));
        let q_plan: Vec<f64> = if p.t.len() < 2 {
            p.q[0].clone()
        } else {
            let a = ((tau - p.t[k]) / (p.t[k + 1] - p.t[k])).clamp(0.0, 1.0);
            p.q[k]
                .iter()
                .zip(&p.q[k + 1])
                .map(|(x, y)| x + a * (y - x))
                .collect()
        };
        let mut q_tau = m.clone();
        for (j, &d) in c.dof.iter().enumerate() {
            q_tau[d] = q_plan[j];
        }
        let plan_id = p.plan_id.clone();
        let paused = matches!(c.phase, Phase::Paused { .. });
        let Some(r) = c.reactive.as_mut() else {
            return (None, self.last_status(now));
        };
        if r.setpoint.is_none() && !paused {
            // Start from the controller's setpoint where the last commands say it is (an arm
            // with a tracking error is not where it was commanded: commanding the measured
            // state would add the error once more), else from the measured state.
            let lim = self.cfg.max_hold_offset;
            r.setpoint = Some(
                r.joints
                    .iter()
                    .map(|&d| match self.commanded[d] {
                        Some(cmd) if (cmd - m[d]).abs() <= lim => cmd,
                        _ => m[d],
                    })
                    .collect(),
            );
        }
        let result = if paused {
            // Held: no controller tick, the setpoint stays; no time passes for the controller.
            r.last_tick = Some(now);
            TickResult::Command
        } else {
            r.tick(&robot, &rc, &plan_id, now, &m, &wrench, &q_tau)
        };
        let Some(sp) = r.setpoint.clone() else {
            // (paused before the first tick: nothing commanded yet)
            let mut st = status(exec_status_t::STATE_PAUSED, &plan_id, "paused");
            st.utime = now;
            return (None, st);
        };
        let names: Vec<String> = r
            .joints
            .iter()
            .map(|&d| robot.model.dofs()[d].name.clone())
            .chain(r.streamed.iter().map(|&j| c.plan.joint_names[j].clone()))
            .collect();
        let positions: Vec<f64> = sp
            .iter()
            .copied()
            .chain(r.streamed.iter().map(|&j| q_plan[j] + c.offset[j]))
            .collect();
        let hold = joint_command_t {
            utime: now,
            plan_id: plan_id.clone(),
            num_joints: names.len() as i32,
            joint_names: names,
            positions,
            max_velocity: vec![0.0; sp.len() + r.streamed.len()],
            // (signed by the service loop when it has the session's command key)
            ..Default::default()
        };
        let err = r
            .joints
            .iter()
            .zip(&sp)
            .map(|(&d, s)| (m[d] - s).abs())
            .fold(0.0, f64::max);
        c.max_tracking = c.max_tracking.max(err);
        let over = r.joints.iter().zip(&sp).find_map(|(&d, s)| {
            let e = (m[d] - s).abs();
            (!fingers.contains(&d) && e > bounds[d]).then(|| (d, e, bounds[d]))
        });
        let arrived = !paused && r.arrived(&rc);
        let progress = r.progress();
        let (ticks, misses, max_force, solve) = (r.ticks, r.misses, r.max_force_n, r.last_solve_s);
        let nhard = r.ctl.report().active_hard.len();
        let nknots = c.plan.q.len();
        let max_tracking = c.max_tracking;
        if let TickResult::Stop(fault) = result {
            let force = matches!(fault, Fault::ForceLimit { .. });
            self.finish_reactive(force);
            self.abort(fault, now);
            self.pending_hold = Some(hold);
            return self.tick(now);
        }
        if let Some((j, error, bound)) = over {
            let fault = Fault::Tracking {
                plan: plan_id.clone(),
                joint: robot.model.dofs()[j].name.clone(),
                error,
                bound,
            };
            self.finish_reactive(false);
            self.abort(fault, now);
            return self.tick(now);
        }
        for (n, v) in hold.joint_names.iter().zip(&hold.positions) {
            if let Some(d) = self.robot.model.dof_index(n) {
                self.commanded[d] = Some(*v);
            }
        }
        let summary = format!(
            "reactive: tick {ticks}, {misses} deadline misses (held), {nhard} hard rows active, max force {max_force:.1} N, solve {:.0} us",
            solve * 1e6
        );
        let mut st = exec_status_t {
            utime: now,
            state: exec_status_t::STATE_EXECUTING,
            plan_id: plan_id.clone(),
            request_id: String::new(),
            detail: String::new(),
            progress,
            max_tracking_error: max_tracking,
            tracking_error: err,
            knot: ((progress * (nknots.saturating_sub(1)) as f64).round() as i32).max(0),
        };
        if paused {
            st.state = exec_status_t::STATE_PAUSED;
            st.detail = "paused".into();
        } else if arrived {
            st.state = exec_status_t::STATE_DONE;
            st.detail =
                format!("reached the path's end (max tracking error {max_tracking:.4}); {summary}");
        } else if run_s > 2.0 * end + settle {
            st.state = exec_status_t::STATE_FAILED;
            st.detail = format!(
                "did not reach the path's end within {:.1} s (progress {progress:.3}); {summary}",
                2.0 * end + settle
            );
        } else {
            st.detail = format!("executing, progress {progress:.3}; {summary}");
        }
        if st.state == exec_status_t::STATE_DONE || st.state == exec_status_t::STATE_FAILED {
            if log::log_enabled!(log::Level::Debug) {
                let lo = robot.model.lower_limits();
                let hi = robot.model.upper_limits();
                let dofs = robot.model.dofs();
                for (&d, s) in r.joints.iter().zip(&sp) {
                    if *s <= lo[d] + 1e-6 || *s >= hi[d] - 1e-6 {
                        log::debug!(
                            "{plan_id}: setpoint of {} at its limit {:.4} (measured {:.4})",
                            dofs[d].name,
                            s,
                            m[d]
                        );
                    }
                }
                for e in &r.ctl.report().soft {
                    log::debug!(
                        "{plan_id}: end {:?}[{}] residual {:.4} / {:.4} rad",
                        e.kind,
                        e.index,
                        e.error,
                        e.rotation
                    );
                }
            }
            self.finish_reactive(false);
            self.last = st.clone();
            self.current = None;
        }
        (Some(hold), st)
    }

    /// Folds the running plan's reactive counters into the totals (and its log into the
    /// pending log).
    pub(crate) fn finish_reactive(&mut self, force_stop: bool) {
        let Some(r) = self.current.as_mut().and_then(|c| c.reactive.as_mut()) else {
            return;
        };
        let s = &mut self.reactive_stats;
        s.plans += 1;
        s.ticks += r.ticks;
        s.misses += r.misses;
        s.force_stops += u64::from(force_stop);
        s.max_force_n = s.max_force_n.max(r.max_force_n);
        s.max_solve_s = s.max_solve_s.max(r.max_solve_s);
        self.finished_tick_log.append(&mut r.log);
        r.ticks = 0;
        r.misses = 0;
    }
}
