//! The controller: per tick, task functions and hard bounds at the measured `q`, one QP, joint
//! velocities out.

use apprentice_contract::pose::rpy;
use apprentice_contract::AxisRelation;
use apprentice_robot::nalgebra::{Isometry3, Matrix6xX, UnitQuaternion, Vector3};
use apprentice_robot::{FrameId, KinematicState, KinematicsError, Model, Robot};

use crate::geometry::{orthonormal_basis, rotation_error, trapezoid_speed, Polyline};
use crate::qp::{Qp, QpSnapshot};
use crate::task::{TaskConfig, TaskError};

/// Why a tick produced no command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error("kinematics: {0}")]
    Kinematics(#[from] KinematicsError),
    /// Bad tick input (wrong length, not finite, dt <= 0).
    #[error("tick input: {0}")]
    Input(String),
    /// The QP backend returned no usable solution (status named with Clarabel's names:
    /// `PrimalInfeasible`, `MaxIterations`, `NumericalError`, ...).
    #[error("QP not solved: {status}")]
    Solver { status: String },
    /// A row wrote outside the pattern recorded at the first tick (a bug, reported not hidden).
    #[error("internal: {0}")]
    Internal(String),
}

/// A tick that stops the motion instead of moving.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// The measured contact force on `effector` exceeded `limits.force_limit_n`.
    ForceLimit {
        effector: String,
        force_n: f64,
        limit_n: f64,
    },
}

/// What a tick decided: the velocities are in [`Controller::report`].
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Move,
    /// All velocities are zero; the executor must stop and report it.
    Stop(Stop),
}

/// Kinds of hard rows (for the report of active constraints).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HardKind {
    /// Joint position / velocity bound on coordinate `index` (a model dof index).
    Joint,
    /// Progress-rate bound of path `index`.
    Progress,
    Workspace,
    Tsr,
    AxisLock,
    /// The tube's orientation bound.
    TubeOrientation,
    /// The tube's lateral cone.
    Tube,
}

/// Kinds of soft task functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoftKind {
    /// Tool point to path point distance, m.
    Path,
    /// Orientation error, rad.
    Orientation,
    /// Target position error, m (orientation error in [`SoftError::rotation`]).
    Target,
    /// Force error along the admittance directions, N.
    Admittance,
    /// Joint-space distance to the posture reference (rad / m, norm over the active coordinates).
    Posture,
    /// A `[[ppca]]` path's end `f(1, χ)` to its target, m (0 before any target).
    PpcaTarget,
    /// A `[[ppca]]` model's latent variables, `|χ|` (dimensionless: prior N(0, I)).
    PpcaLatent,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftError {
    pub kind: SoftKind,
    /// Index of the constraint in its task-file table.
    pub index: usize,
    /// Norm of the task function (m, rad or N as the kind says).
    pub error: f64,
    /// Orientation part for targets and for paths with orientations, rad (0 otherwise).
    pub rotation: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathProgress {
    pub s: f64,
    pub length: f64,
    pub s_rate: f64,
    /// The profile's reference speed after the force modulation.
    pub v_ref: f64,
    /// Measured force along the path tangent, N.
    pub tangential_force_n: f64,
}

/// One tick's outputs and what was active.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickReport {
    /// Joint velocities, one per model coordinate (0 for the coordinates held).
    pub qdot: Vec<f64>,
    pub paths: Vec<PathProgress>,
    pub soft: Vec<SoftError>,
    /// Hard rows (kind, constraint index) whose multiplier is positive this tick.
    pub active_hard: Vec<(HardKind, usize)>,
    /// Clarabel's interior-point iterations, or the active-set backend's add and drop steps
    /// (its warm start's included).
    pub iterations: u32,
    /// Wall time of the QP solve alone (data update + the backend's solve), s.
    pub solve_time_s: f64,
    /// Clarabel solvers set up since the controller was made: 1 from the first tick on (one
    /// solver kept, its data updated in place), one more per tick whose rows left the recorded
    /// sparsity pattern. The active-set backend keeps one solver: 1.
    pub solver_setups: u32,
}

/// What the controller reads besides `q` each tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Inputs {
    /// Measured wrench `[fx, fy, fz, tx, ty, tz]` that the environment exerts on each effector
    /// ([`Controller::effectors`] order), base frame, N and N·m.
    pub wrench: Vec<[f64; 6]>,
    /// Latest perceived pose of each `[[target]]` (base frame); None keeps the previous one
    /// (before any, the tool's pose at the first tick).
    pub targets: Vec<Option<apprentice_contract::Pose>>,
    /// The `[posture]` reference, one value per model coordinate; None keeps the previous one
    /// (before any, the configuration at the first tick).
    pub posture: Option<Vec<f64>>,
    /// d(posture reference)/ds along `[posture] path`, per model coordinate (None keeps the
    /// previous; before any, zero).
    pub posture_rate: Option<Vec<f64>>,
    /// Target of each `[[ppca]]` path's end (base frame, m); None keeps the previous one
    /// (before any, no target: only the pull of `χ` to zero acts).
    pub ppca_targets: Vec<Option<[f64; 3]>>,
}

/// A `[[ppca]]` entry's model and latent state.
struct Latent {
    model: apprentice_contract::PpcaModel,
    chi: Vec<f64>,
    /// First QP column of its `χ̇`.
    col0: usize,
    /// Its path (index into the task's paths, after the `[[path]]` ones).
    path: usize,
    target: Option<Vector3<f64>>,
}

struct Eff {
    name: String,
    frame: FrameId,
    /// (QP column, model dof) of the active coordinates that move this frame.
    chain: Vec<(usize, usize)>,
}

#[derive(Clone, Copy)]
struct Tool {
    p: Vector3<f64>,
    r: apprentice_robot::nalgebra::Matrix3<f64>,
}

/// The constraint-based controller for one task on one robot.
pub struct Controller {
    model: Model,
    cfg: TaskConfig,
    active: Vec<usize>,
    vmax: Vec<f64>,
    effs: Vec<Eff>,
    /// Effector index of each constraint, per table.
    path_eff: Vec<usize>,
    orient_eff: Vec<usize>,
    target_eff: Vec<usize>,
    adm_eff: Vec<usize>,
    ws_eff: Vec<usize>,
    tsr_eff: Vec<usize>,
    axis_eff: Vec<usize>,
    tube_eff: Vec<usize>,
    lines: Vec<Polyline>,
    s: Vec<f64>,
    adm_basis: Vec<Vec<Vector3<f64>>>,
    /// Per tube: its unit direction and two lateral unit vectors.
    tube_basis: Vec<Vec<Vector3<f64>>>,
    orient_ref: Vec<Option<UnitQuaternion<f64>>>,
    target_ref: Vec<Option<Isometry3<f64>>>,
    tube_ref: Vec<Option<UnitQuaternion<f64>>>,
    posture_ref: Option<Vec<f64>>,
    posture_rate: Vec<f64>,
    state: KinematicState,
    jac: Vec<Matrix6xX<f64>>,
    tools: Vec<Tool>,
    qp: Qp,
    nq: usize,
    nchi: usize,
    /// Latent columns (all `[[ppca]]` models) after the progress ones.
    nlat: usize,
    latents: Vec<Latent>,
    /// Per path: the `latents` entry driving it.
    path_latent: Vec<Option<usize>>,
    hard_rows: Vec<(HardKind, usize)>,
    declared: bool,
    pub inputs: Inputs,
    report: TickReport,
}

fn find_effector(robot: &Robot, field: String, name: &str) -> Result<FrameId, TaskError> {
    robot
        .end_effector(name)
        .map(|e| e.frame)
        .ok_or(TaskError::Unknown {
            field,
            name: name.to_string(),
            robot: robot.name.clone(),
        })
}

impl Controller {
    /// A controller for `task` on `robot`; every name in the task is checked against the robot.
    pub fn new(robot: &Robot, task: TaskConfig) -> Result<Controller, ControlError> {
        task.validate()?;
        let mut task = task;
        let model = robot.model.clone();
        let n = model.dof_count();
        // Active coordinates.
        let mut active: Vec<usize> = Vec::new();
        if task.limits.joints.is_empty() {
            let grip = robot.gripper_dofs();
            active.extend((0..n).filter(|d| !grip.contains(d)));
        } else {
            for (i, name) in task.limits.joints.iter().enumerate() {
                if let Some(g) = robot.joint_group(name) {
                    active.extend(g.dofs.iter().copied());
                } else if let Some(d) = model.dof_index(name) {
                    active.push(d);
                } else {
                    return Err(TaskError::Unknown {
                        field: format!("limits.joints[{i}]"),
                        name: name.clone(),
                        robot: robot.name.clone(),
                    }
                    .into());
                }
            }
            active.sort_unstable();
            active.dedup();
        }
        let nq = active.len();
        // Each [[ppca]] becomes a path (its mean to start with) plus latent columns.
        let mut path_latent: Vec<Option<usize>> = vec![None; task.path.len()];
        let mut latents: Vec<Latent> = Vec::new();
        let mut nlat = 0;
        let npath = task.path.len();
        let extra: Vec<(Latent, crate::task::PathConfig)> = task
            .ppca
            .iter()
            .enumerate()
            .map(|(j, pc)| {
                let model = pc.model.clone().ok_or_else(|| TaskError::Invalid {
                    field: format!("ppca[{j}].model"),
                    detail: "not set (TaskConfig::set_ppca_model)".into(),
                })?;
                find_effector(robot, format!("ppca[{j}].effector"), &pc.effector)?;
                let pts = model.points();
                let waypoints: Vec<[f64; 3]> =
                    model.mean_points().map(|p| [p[0], p[1], p[2]]).collect();
                let orientations = if pc.orientations.len() == 2 {
                    let (a, b) = (pc.orientations[0].unit(), pc.orientations[1].unit());
                    (0..pts)
                        .map(|i| {
                            apprentice_contract::Quat::from_unit(
                                &a.slerp(&b, i as f64 / (pts - 1) as f64),
                            )
                        })
                        .collect()
                } else {
                    Vec::new()
                };
                let m = model.components();
                let lat = Latent {
                    chi: vec![0.0; m],
                    col0: 0,
                    path: npath + j,
                    target: None,
                    model,
                };
                let path = crate::task::PathConfig {
                    effector: pc.effector.clone(),
                    waypoints,
                    gain: pc.gain,
                    weight: pc.weight,
                    progress_weight: pc.progress_weight,
                    max_speed_mps: pc.max_speed_mps,
                    max_accel_mps2: pc.max_accel_mps2,
                    start_speed_mps: pc.start_speed_mps,
                    force_gain_mps_per_n: pc.force_gain_mps_per_n,
                    orientations,
                    orientation_gain: pc.orientation_gain,
                    orientation_weight: pc.orientation_weight,
                };
                Ok((lat, path))
            })
            .collect::<Result<_, TaskError>>()?;
        for (mut lat, path) in extra {
            lat.col0 = nlat;
            nlat += lat.chi.len();
            path_latent.push(Some(latents.len()));
            latents.push(lat);
            task.path.push(path);
        }
        let nchi = task.path.len();
        let vel = robot.velocity_limits();
        let vmax: Vec<f64> = active
            .iter()
            .map(|&d| {
                let v = vel.get(d).copied().unwrap_or(f64::INFINITY) * task.limits.velocity_scale;
                if v.is_finite() {
                    v
                } else {
                    10.0
                }
            })
            .collect();

        // Effectors used by the task, in first-use order.
        let mut effs: Vec<Eff> = Vec::new();
        let mut eff_index = |field: String, name: &str| -> Result<usize, TaskError> {
            if let Some(i) = effs.iter().position(|e| e.name == name) {
                return Ok(i);
            }
            let frame = find_effector(robot, field.clone(), name)?;
            let chain: Vec<(usize, usize)> = model
                .chain_dofs(frame)
                .into_iter()
                .filter_map(|d| active.iter().position(|&a| a == d).map(|c| (c, d)))
                .collect();
            if chain.is_empty() {
                return Err(TaskError::Invalid {
                    field,
                    detail: format!("effector `{name}` is moved by none of the active joints"),
                });
            }
            effs.push(Eff {
                name: name.to_string(),
                frame,
                chain,
            });
            Ok(effs.len() - 1)
        };
        let mut idx = |table: &str, names: Vec<&str>| -> Result<Vec<usize>, TaskError> {
            names
                .iter()
                .enumerate()
                .map(|(i, nm)| eff_index(format!("{table}[{i}].effector"), nm))
                .collect()
        };
        let path_eff = idx(
            "path",
            task.path.iter().map(|c| c.effector.as_str()).collect(),
        )?;
        let orient_eff = idx(
            "orientation",
            task.orientation
                .iter()
                .map(|c| c.effector.as_str())
                .collect(),
        )?;
        let target_eff = idx(
            "target",
            task.target.iter().map(|c| c.effector.as_str()).collect(),
        )?;
        let adm_eff = idx(
            "admittance",
            task.admittance
                .iter()
                .map(|c| c.effector.as_str())
                .collect(),
        )?;
        let ws_eff = idx(
            "workspace",
            task.workspace.iter().map(|c| c.effector.as_str()).collect(),
        )?;
        let tsr_eff = idx(
            "tsr",
            task.tsr.iter().map(|c| c.effector.as_str()).collect(),
        )?;
        let axis_eff = idx(
            "axis_lock",
            task.axis_lock.iter().map(|c| c.effector.as_str()).collect(),
        )?;
        let tube_eff = idx(
            "line_tube",
            task.line_tube.iter().map(|c| c.effector.as_str()).collect(),
        )?;

        // Soft rows and their slack weights, in fill order.
        let mut weights: Vec<f64> = Vec::new();
        for p in &task.path {
            weights.extend([p.weight; 3]);
            weights.push(p.progress_weight);
            if !p.orientations.is_empty() {
                weights.extend([p.orientation_weight; 3]);
            }
        }
        for o in &task.orientation {
            weights.extend([o.weight; 3]);
        }
        for t in &task.target {
            weights.extend([t.weight; 3]);
            if t.orientation_weight > 0.0 {
                weights.extend([t.orientation_weight; 3]);
            }
        }
        let mut adm_basis = Vec::new();
        for (i, a) in task.admittance.iter().enumerate() {
            let basis = orthonormal_basis(&a.directions).ok_or_else(|| TaskError::Invalid {
                field: format!("admittance[{i}].directions"),
                detail: "must be orthogonal".into(),
            })?;
            weights.extend(std::iter::repeat_n(a.weight, a.directions.len()));
            if a.compliance_weight > 0.0 {
                weights.extend(std::iter::repeat_n(
                    a.compliance_weight,
                    3 - a.directions.len(),
                ));
            }
            adm_basis.push(basis);
        }
        if let Some(p) = &task.posture {
            weights.extend(std::iter::repeat_n(p.weight, active.len()));
        }
        for (pc, lat) in task.ppca.iter().zip(&latents) {
            weights.extend(std::iter::repeat_n(pc.latent_weight, lat.chi.len()));
            weights.extend([pc.target_weight; 3]);
        }
        let neq = weights.len();

        // Hard rows, in fill order.
        let mut hard_rows: Vec<(HardKind, usize)> = Vec::new();
        for &d in &active {
            hard_rows.extend([(HardKind::Joint, d); 2]);
        }
        for i in 0..nchi {
            hard_rows.extend([(HardKind::Progress, i); 2]);
        }
        for i in 0..task.workspace.len() {
            hard_rows.extend([(HardKind::Workspace, i); 6]);
        }
        for (i, t) in task.tsr.iter().enumerate() {
            hard_rows.extend([(HardKind::Tsr, i); 6]);
            for b in &t.constraint.rpy_bounds_rad {
                if !b.is_free_angle() {
                    hard_rows.extend([(HardKind::Tsr, i); 2]);
                }
            }
        }
        for (i, a) in task.axis_lock.iter().enumerate() {
            let k = match a.constraint.relation {
                AxisRelation::Parallel => 1,
                AxisRelation::Perpendicular => 2,
            };
            hard_rows.extend(std::iter::repeat_n((HardKind::AxisLock, i), k));
        }
        for (i, t) in task.line_tube.iter().enumerate() {
            if t.constraint.orientation_tolerance_rad.is_some() {
                hard_rows.push((HardKind::TubeOrientation, i));
            }
        }
        let nin = hard_rows.len();
        let nsoc = task.line_tube.len();

        let nvar = nq + nchi + nlat + neq;
        let mut p_diag = Vec::with_capacity(nvar);
        p_diag.extend(std::iter::repeat_n(task.solver.joint_weight, nq));
        p_diag.extend(std::iter::repeat_n(task.solver.feature_weight, nchi));
        for (pc, lat) in task.ppca.iter().zip(&latents) {
            p_diag.extend(std::iter::repeat_n(pc.rate_weight, lat.chi.len()));
        }
        p_diag.extend(weights);
        let qp = Qp::new(
            nvar,
            neq,
            nin,
            nsoc,
            p_diag,
            task.solver.max_iter,
            task.solver.backend,
            task.solver.tube_facets as usize,
        )
        .map_err(|f| ControlError::Solver { status: f.status })?;

        let mut tube_basis = Vec::new();
        for (i, t) in task.line_tube.iter().enumerate() {
            let u = [0, 1, 2].map(|k| t.end[k] - t.start[k]);
            tube_basis.push(orthonormal_basis(&[u]).ok_or_else(|| TaskError::Invalid {
                field: format!("line_tube[{i}].end"),
                detail: "must differ from start".into(),
            })?);
        }
        let lines: Vec<Polyline> = task
            .path
            .iter()
            .map(|p| Polyline::new(&p.waypoints))
            .collect();
        let ne = effs.len();
        let state = model.new_state();
        Ok(Controller {
            jac: (0..ne).map(|_| Matrix6xX::zeros(n)).collect(),
            tools: vec![
                Tool {
                    p: Vector3::zeros(),
                    r: apprentice_robot::nalgebra::Matrix3::identity(),
                };
                ne
            ],
            inputs: Inputs {
                wrench: vec![[0.0; 6]; ne],
                targets: vec![None; task.target.len()],
                posture: None,
                posture_rate: None,
                ppca_targets: vec![None; latents.len()],
            },
            report: TickReport {
                qdot: vec![0.0; n],
                ..TickReport::default()
            },
            s: vec![0.0; nchi],
            orient_ref: task
                .orientation
                .iter()
                .map(|o| o.orientation.map(|q| q.unit()))
                .collect(),
            target_ref: vec![None; task.target.len()],
            tube_ref: vec![None; task.line_tube.len()],
            posture_ref: None,
            posture_rate: vec![0.0; n],
            model,
            active,
            vmax,
            effs,
            path_eff,
            orient_eff,
            target_eff,
            adm_eff,
            ws_eff,
            tsr_eff,
            axis_eff,
            tube_eff,
            lines,
            adm_basis,
            tube_basis,
            state,
            qp,
            nq,
            nchi,
            nlat,
            latents,
            path_latent,
            hard_rows,
            declared: false,
            cfg: task,
        })
    }

    /// Replaces path `i`'s waypoints (a path model re-evaluated per tick: [`crate::ppca`]); the
    /// progress keeps its fraction of the path's length.
    pub fn set_path_waypoints(
        &mut self,
        i: usize,
        waypoints: &[[f64; 3]],
    ) -> Result<(), ControlError> {
        if i >= self.lines.len() {
            return Err(ControlError::Input(format!("path {i} does not exist")));
        }
        if waypoints.len() < 2 || waypoints.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ControlError::Input(format!(
                "path {i}: new waypoints need >= 2 finite points"
            )));
        }
        let old = self.lines[i].length();
        let line = Polyline::new(waypoints);
        let frac = if old > 0.0 { self.s[i] / old } else { 0.0 };
        self.s[i] = (frac * line.length()).clamp(0.0, line.length());
        self.lines[i] = line;
        Ok(())
    }

    /// The latent variables `χ` of `[[ppca]]` entry `j`.
    pub fn ppca_latent(&self, j: usize) -> Option<&[f64]> {
        self.latents.get(j).map(|l| l.chi.as_slice())
    }

    /// Sets `χ` of `[[ppca]]` entry `j` (e.g. a posterior from a partial demonstration); the
    /// path is re-evaluated, the progress kept at its model parameter.
    pub fn set_ppca_latent(&mut self, j: usize, chi: &[f64]) -> Result<(), ControlError> {
        let Some(lat) = self.latents.get_mut(j) else {
            return Err(ControlError::Input(format!("ppca {j} does not exist")));
        };
        if chi.len() != lat.chi.len() || chi.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Input(format!(
                "ppca {j}: χ needs {} finite values, got {}",
                lat.chi.len(),
                chi.len()
            )));
        }
        lat.chi.copy_from_slice(chi);
        let (k, a) = self.lines[lat.path].segment_at(self.s[lat.path]);
        let line = Polyline::new(&latent_waypoints(&lat.model, &lat.chi));
        self.s[lat.path] = line.arc_at(k, a);
        self.lines[lat.path] = line;
        Ok(())
    }

    /// `[[ppca]]` entry `j`'s path now, `f(s_i, χ)` at the model's points.
    pub fn ppca_path(&self, j: usize) -> Option<Vec<[f64; 3]>> {
        self.latents
            .get(j)
            .map(|l| latent_waypoints(&l.model, &l.chi))
    }

    /// The path index (in [`TickReport::paths`], [`Controller::progress`]) of `[[ppca]]` `j`.
    pub fn ppca_path_index(&self, j: usize) -> Option<usize> {
        self.latents.get(j).map(|l| l.path)
    }

    /// Effector names in the order of [`Inputs::wrench`].
    pub fn effectors(&self) -> Vec<&str> {
        self.effs.iter().map(|e| e.name.as_str()).collect()
    }

    pub fn effector_index(&self, name: &str) -> Option<usize> {
        self.effs.iter().position(|e| e.name == name)
    }

    /// Model coordinates the controller moves.
    pub fn active_dofs(&self) -> &[usize] {
        &self.active
    }

    pub fn task(&self) -> &TaskConfig {
        &self.cfg
    }

    /// QP size: (variables, equality rows, inequality rows, second-order cones).
    pub fn qp_size(&self) -> (usize, usize, usize, usize) {
        (self.qp.n, self.qp.neq, self.qp.nin, self.qp.nsoc)
    }

    /// The last tick's outputs.
    pub fn report(&self) -> &TickReport {
        &self.report
    }

    /// The last tick's QP as dense matrices (for peers and replay).
    pub fn snapshot(&self) -> QpSnapshot {
        self.qp.snapshot()
    }

    /// Progress of path `i` (arc length, m).
    pub fn progress(&self, i: usize) -> Option<f64> {
        self.s.get(i).copied()
    }

    /// Sets the progress of path `i` (e.g. to resume a plan part-way).
    pub fn set_progress(&mut self, i: usize, s: f64) {
        if let (Some(v), Some(l)) = (self.s.get_mut(i), self.lines.get(i)) {
            *v = s.clamp(0.0, l.length());
        }
    }

    /// Every path's progress at its end (to 1 µm) and the tool within `tol` m of the path point.
    pub fn paths_done(&self, tol: f64) -> bool {
        self.report
            .paths
            .iter()
            .zip(&self.report.soft)
            .all(|(p, e)| p.length - p.s < 1e-6 && e.error <= tol)
            && !self.report.paths.is_empty()
    }

    /// One control tick at the measured `q` (full model coordinates); `dt` is the period (s)
    /// over which the feature variables are integrated.
    pub fn tick(&mut self, q: &[f64], dt: f64) -> Result<Outcome, ControlError> {
        let n = self.model.dof_count();
        if q.len() != n {
            return Err(ControlError::Input(format!(
                "q has {} values, the robot {n} coordinates",
                q.len()
            )));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::Input(format!("q[{i}] is not finite")));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Input(format!("dt = {dt} must be > 0")));
        }
        if self.inputs.wrench.len() != self.effs.len()
            || self.inputs.targets.len() != self.cfg.target.len()
            || self.inputs.ppca_targets.len() != self.latents.len()
        {
            return Err(ControlError::Input(
                "inputs resized: one wrench per effector, one entry per target and per ppca".into(),
            ));
        }
        for (j, t) in self.inputs.ppca_targets.iter_mut().enumerate() {
            if let Some(p) = t.take() {
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(ControlError::Input(format!(
                        "ppca target[{j}] is not finite"
                    )));
                }
                self.latents[j].target = Some(Vector3::from(p));
            }
        }
        // Force limit first: nothing moves above it.
        for (e, w) in self.effs.iter().zip(&self.inputs.wrench) {
            if w.iter().any(|v| !v.is_finite()) {
                return Err(ControlError::Input(format!(
                    "wrench of `{}` is not finite",
                    e.name
                )));
            }
            let f = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
            if f > self.cfg.limits.force_limit_n {
                self.report.qdot.fill(0.0);
                self.report.paths.iter_mut().for_each(|p| p.s_rate = 0.0);
                return Ok(Outcome::Stop(Stop::ForceLimit {
                    effector: e.name.clone(),
                    force_n: f,
                    limit_n: self.cfg.limits.force_limit_n,
                }));
            }
        }
        self.model.forward_kinematics(q, &mut self.state)?;
        for (k, e) in self.effs.iter().enumerate() {
            let pose = self.state.pose(e.frame)?;
            self.tools[k] = Tool {
                p: pose.translation,
                r: pose.rotation,
            };
            self.model
                .frame_jacobian(&self.state, e.frame, &mut self.jac[k])?;
        }
        // References taken at the first tick, targets updated from the inputs.
        for (i, r) in self.orient_ref.iter_mut().enumerate() {
            if r.is_none() {
                let t = &self.tools[self.orient_eff[i]];
                *r = Some(UnitQuaternion::from_matrix(&t.r));
            }
        }
        for (i, r) in self.tube_ref.iter_mut().enumerate() {
            if r.is_none() {
                let t = &self.tools[self.tube_eff[i]];
                *r = Some(UnitQuaternion::from_matrix(&t.r));
            }
        }
        for (i, r) in self.target_ref.iter_mut().enumerate() {
            if let Some(p) = self.inputs.targets[i] {
                if !p.is_finite() {
                    return Err(ControlError::Input(format!("target[{i}] is not finite")));
                }
                *r = Some(p.iso());
            } else if r.is_none() {
                let t = &self.tools[self.target_eff[i]];
                *r = Some(Isometry3::from_parts(
                    t.p.into(),
                    UnitQuaternion::from_matrix(&t.r),
                ));
            }
        }
        if self.cfg.posture.is_some() {
            match self.inputs.posture.take() {
                Some(p) if p.len() != n || p.iter().any(|v| !v.is_finite()) => {
                    return Err(ControlError::Input(format!(
                        "posture reference: {} values (the robot has {n} coordinates), all finite",
                        p.len()
                    )));
                }
                Some(p) => self.posture_ref = Some(p),
                None if self.posture_ref.is_none() => self.posture_ref = Some(q.to_vec()),
                None => {}
            }
            if let Some(r) = self.inputs.posture_rate.take() {
                if r.len() != n || r.iter().any(|v| !v.is_finite()) {
                    return Err(ControlError::Input(format!(
                        "posture rate: {} values (the robot has {n} coordinates), all finite",
                        r.len()
                    )));
                }
                self.posture_rate = r;
            }
        }
        let declare = !self.declared;
        self.fill(q, dt, declare)?;
        if declare {
            self.qp.freeze();
            self.declared = true;
        }
        let t0 = std::time::Instant::now();
        self.qp
            .solve()
            .map_err(|f| ControlError::Solver { status: f.status })?;
        self.report.solve_time_s = t0.elapsed().as_secs_f64();
        // Outputs.
        self.report.qdot.fill(0.0);
        for (c, &d) in self.active.iter().enumerate() {
            self.report.qdot[d] = self.qp.x[c];
        }
        for i in 0..self.nchi {
            let rate = self.qp.x[self.nq + i];
            self.report.paths[i].s_rate = rate;
            self.s[i] = (self.s[i] + rate * dt).clamp(0.0, self.lines[i].length());
        }
        // Latent variables: χ += χ̇ dt, the path re-evaluated as f(s_i, χ), the progress kept at
        // the same model parameter (segment and fraction along it).
        let lat0 = self.nq + self.nchi;
        for lat in &mut self.latents {
            for (c, x) in lat.chi.iter_mut().enumerate() {
                *x += self.qp.x[lat0 + lat.col0 + c] * dt;
            }
            let (k, a) = self.lines[lat.path].segment_at(self.s[lat.path]);
            let line = Polyline::new(&latent_waypoints(&lat.model, &lat.chi));
            self.s[lat.path] = line.arc_at(k, a);
            self.lines[lat.path] = line;
        }
        self.report.iterations = self.qp.iterations;
        self.report.solver_setups = self.qp.setups;
        self.report.active_hard.clear();
        for (k, h) in self.hard_rows.iter().enumerate() {
            if self.qp.z[self.qp.neq + k] > 1e-6 {
                self.report.active_hard.push(*h);
            }
        }
        let soc0 = self.qp.neq + self.qp.nin;
        for i in 0..self.qp.nsoc {
            if self.qp.z[soc0 + 3 * i] > 1e-6 {
                self.report.active_hard.push((HardKind::Tube, i));
            }
        }
        Ok(Outcome::Move)
    }

    /// Writes A and b for this tick (and records the pattern when `declare`).
    fn fill(&mut self, q: &[f64], dt: f64, declare: bool) -> Result<(), ControlError> {
        self.qp.clear();
        let mut w = Rows {
            qp: &mut self.qp,
            declare,
            bad: None,
            jac: &self.jac,
            effs: &self.effs,
            eq: 0,
            ineq: 0,
            soc: 0,
        };
        let nq = self.nq;
        let nchi = self.nchi;
        // Slack columns start after the latent ones.
        let s0 = nq + nchi + self.nlat;
        let lat0 = nq + nchi;
        let cfg = &self.cfg;
        let kh = cfg.limits.hard_gain;
        self.report.soft.clear();
        self.report.paths.clear();
        let zero = Vector3::zeros();

        // Soft: paths.
        for (i, p) in cfg.path.iter().enumerate() {
            let e = self.path_eff[i];
            let tool = self.tools[e];
            let line = &self.lines[i];
            let (pd, t) = line.at(self.s[i]);
            let err = tool.p - pd;
            let fcol = nq + i;
            // A PPCA path: the point moves with χ too, d/dt f = t ṡ + W(u) χ̇ at the model
            // parameter u of the progress.
            let wu = self.path_latent[i].map(|j| {
                let lat = &self.latents[j];
                let (k, a) = line.segment_at(self.s[i]);
                let u = (k as f64 + a) / (lat.model.points() - 1) as f64;
                (lat.col0, lat.model.basis_at(u))
            });
            for k in 0..3 {
                let r = w.eq_row();
                let u = axis(k);
                w.jrow(r, e, &u, &zero);
                w.set(r, fcol, -t[k]);
                if let Some((c0, wu)) = &wu {
                    for (c, v) in wu[k].iter().enumerate() {
                        w.set(r, lat0 + c0 + c, -v);
                    }
                }
                w.slack(r, s0);
                w.rhs(r, -p.gain * err[k]);
            }
            let f = Vector3::new(
                self.inputs.wrench[e][0],
                self.inputs.wrench[e][1],
                self.inputs.wrench[e][2],
            );
            let ft = f.dot(&t);
            let len = line.length();
            let vp = trapezoid_speed(
                self.s[i],
                len,
                p.start_speed_mps,
                p.max_speed_mps,
                p.max_accel_mps2,
            );
            let v_ref = (vp + p.force_gain_mps_per_n * ft).clamp(-p.max_speed_mps, vp);
            let r = w.eq_row();
            w.set(r, fcol, 1.0);
            w.slack(r, s0);
            w.rhs(r, v_ref);
            // Orientation along the path (optional): slerp of the waypoints' orientations at s,
            // the segment's rotation rate per metre as the feed-forward on ṡ.
            let mut rot_err = 0.0;
            if !p.orientations.is_empty() {
                let (k, a) = line.segment_at(self.s[i]);
                let (q0, q1) = (p.orientations[k].unit(), p.orientations[k + 1].unit());
                let rd = q0.slerp(&q1, a);
                let seg = line.segment_length(k);
                let w_s = if seg > 1e-9 {
                    (q1 * q0.inverse()).scaled_axis() / seg
                } else {
                    zero
                };
                let er = rotation_error(&tool.r, &rd);
                rot_err = er.norm();
                for k in 0..3 {
                    let r = w.eq_row();
                    w.jrow(r, e, &zero, &axis(k));
                    w.set(r, fcol, -w_s[k]);
                    w.slack(r, s0);
                    w.rhs(r, -p.orientation_gain * er[k]);
                }
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::Path,
                index: i,
                error: err.norm(),
                rotation: rot_err,
            });
            self.report.paths.push(PathProgress {
                s: self.s[i],
                length: len,
                s_rate: 0.0,
                v_ref,
                tangential_force_n: ft,
            });
        }
        // Soft: orientation.
        for (i, o) in cfg.orientation.iter().enumerate() {
            let e = self.orient_eff[i];
            let Some(rref) = self.orient_ref[i] else {
                return Err(ControlError::Internal("orientation reference unset".into()));
            };
            let err = rotation_error(&self.tools[e].r, &rref);
            for k in 0..3 {
                let r = w.eq_row();
                w.jrow(r, e, &zero, &axis(k));
                w.slack(r, s0);
                w.rhs(r, -o.gain * err[k]);
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::Orientation,
                index: i,
                error: err.norm(),
                rotation: err.norm(),
            });
        }
        // Soft: targets.
        for (i, t) in cfg.target.iter().enumerate() {
            let e = self.target_eff[i];
            let Some(tref) = self.target_ref[i] else {
                return Err(ControlError::Internal("target reference unset".into()));
            };
            let tool = self.tools[e];
            let ep = tool.p - tref.translation.vector;
            let cap = t.max_speed_mps / t.gain;
            let epc = if ep.norm() > cap {
                ep * (cap / ep.norm())
            } else {
                ep
            };
            for k in 0..3 {
                let r = w.eq_row();
                w.jrow(r, e, &axis(k), &zero);
                w.slack(r, s0);
                w.rhs(r, -t.gain * epc[k]);
            }
            let er = rotation_error(&tool.r, &tref.rotation);
            if t.orientation_weight > 0.0 {
                for k in 0..3 {
                    let r = w.eq_row();
                    w.jrow(r, e, &zero, &axis(k));
                    w.slack(r, s0);
                    w.rhs(r, -t.gain * er[k]);
                }
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::Target,
                index: i,
                error: ep.norm(),
                rotation: er.norm(),
            });
        }
        // Soft: admittance.
        for (i, a) in cfg.admittance.iter().enumerate() {
            let e = self.adm_eff[i];
            let f = Vector3::new(
                self.inputs.wrench[e][0],
                self.inputs.wrench[e][1],
                self.inputs.wrench[e][2],
            );
            let basis = &self.adm_basis[i];
            let nd = a.directions.len();
            let mut ferr2 = 0.0;
            for (k, d) in basis.iter().enumerate() {
                if k < nd {
                    let fe = a.force_n[k] + f.dot(d);
                    ferr2 += fe * fe;
                    let r = w.eq_row();
                    w.jrow(r, e, d, &zero);
                    w.slack(r, s0);
                    w.rhs(r, a.gain_mps_per_n * fe);
                } else if a.compliance_weight > 0.0 {
                    let r = w.eq_row();
                    w.jrow(r, e, d, &zero);
                    w.slack(r, s0);
                    w.rhs(r, a.compliance_mps_per_n * f.dot(d));
                }
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::Admittance,
                index: i,
                error: ferr2.sqrt(),
                rotation: 0.0,
            });
        }

        // Soft: posture.
        if let (Some(pc), Some(qr)) = (&cfg.posture, &self.posture_ref) {
            let mut e2 = 0.0;
            for (c, &d) in self.active.iter().enumerate() {
                let e = q[d] - qr[d];
                e2 += e * e;
                let r = w.eq_row();
                w.set(r, c, 1.0);
                if let Some(i) = pc.path {
                    w.set(r, nq + i, -self.posture_rate[d]);
                }
                w.slack(r, s0);
                w.rhs(r, -pc.gain * e);
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::Posture,
                index: 0,
                error: e2.sqrt(),
                rotation: 0.0,
            });
        }
        // Soft: PPCA latent variables pulled to zero, the path's end driven to the target.
        for (j, (pc, lat)) in cfg.ppca.iter().zip(&self.latents).enumerate() {
            for (c, x) in lat.chi.iter().enumerate() {
                let r = w.eq_row();
                w.set(r, lat0 + lat.col0 + c, 1.0);
                w.slack(r, s0);
                w.rhs(r, -pc.latent_gain * x);
            }
            let w1 = lat.model.basis_at(1.0);
            let end = lat.model.eval(1.0, &lat.chi);
            let mut e2 = 0.0;
            for (k, row) in w1.iter().enumerate() {
                let r = w.eq_row();
                let on = lat.target.is_some();
                for (c, v) in row.iter().enumerate() {
                    w.set(r, lat0 + lat.col0 + c, if on { *v } else { 0.0 });
                }
                w.slack(r, s0);
                if let Some(t) = lat.target {
                    let e = end[k] - t[k];
                    e2 += e * e;
                    w.rhs(r, -e / pc.time_constant_s);
                }
            }
            self.report.soft.push(SoftError {
                kind: SoftKind::PpcaTarget,
                index: j,
                error: e2.sqrt(),
                rotation: 0.0,
            });
            self.report.soft.push(SoftError {
                kind: SoftKind::PpcaLatent,
                index: j,
                error: lat.chi.iter().map(|x| x * x).sum::<f64>().sqrt(),
                rotation: 0.0,
            });
        }
        // Hard: joint position and velocity limits.
        let lo = self.model.lower_limits();
        let hi = self.model.upper_limits();
        let kp = cfg.limits.position_gain;
        for (c, &d) in self.active.iter().enumerate() {
            let up = self.vmax[c].min(kp * (hi[d] - q[d]));
            let down = self.vmax[c].min(kp * (q[d] - lo[d]));
            let r = w.in_row();
            w.set(r, c, 1.0);
            w.rhs(r, up);
            let r = w.in_row();
            w.set(r, c, -1.0);
            w.rhs(r, down);
        }
        // Hard: progress rates (the controller integrates s itself: s + ṡ dt stays in [0, L]).
        for (i, p) in cfg.path.iter().enumerate() {
            let len = self.lines[i].length();
            let r = w.in_row();
            w.set(r, nq + i, 1.0);
            w.rhs(r, p.max_speed_mps.min((len - self.s[i]) / dt));
            let r = w.in_row();
            w.set(r, nq + i, -1.0);
            w.rhs(r, p.max_speed_mps.min(self.s[i] / dt));
        }
        // Hard: workspace boxes.
        for (i, b) in cfg.workspace.iter().enumerate() {
            let e = self.ws_eff[i];
            let p = self.tools[e].p;
            for k in 0..3 {
                let u = axis(k);
                let r = w.in_row();
                w.jrow(r, e, &u, &zero);
                w.rhs(r, kh * (b.max[k] - p[k]));
                let r = w.in_row();
                w.jrow(r, e, &(-u), &zero);
                w.rhs(r, kh * (p[k] - b.min[k]));
            }
        }
        // Hard: TSR boxes.
        for (i, t) in cfg.tsr.iter().enumerate() {
            let e = self.tsr_eff[i];
            let tool = self.tools[e];
            let tsr = &t.constraint;
            let frame = t.goal.iso() * tsr.origin.iso();
            let off = tsr.ee_offset.iso();
            let rt = frame.rotation.to_rotation_matrix().into_inner();
            // The point `-R_offᵀ t_off` of the tool frame is the TSR's "w" origin.
            let c_local = -(off.rotation.inverse() * off.translation.vector);
            let rc = tool.r * c_local;
            let pc = tool.p + rc;
            let d = rt.transpose() * (pc - frame.translation.vector);
            for k in 0..3 {
                let u = rt.column(k).into_owned();
                let b = tsr.position_bounds_m[k];
                // u·v_c = u·v + (r_c × u)·ω
                let ang = rc.cross(&u);
                let r = w.in_row();
                w.jrow(r, e, &u, &ang);
                w.rhs(r, kh * (b.hi - d[k]));
                let r = w.in_row();
                w.jrow(r, e, &(-u), &(-ang));
                w.rhs(r, kh * (d[k] - b.lo));
            }
            let tool_q = UnitQuaternion::from_matrix(&tool.r);
            let rw = frame.rotation.inverse() * tool_q * off.rotation.inverse();
            let r0 = rpy(&rw);
            // d rpy / d ω (ω in TSR coordinates, left perturbation), central differences.
            let eps = 1e-6;
            let mut dmat = [[0.0; 3]; 3];
            for j in 0..3 {
                let mut dv = Vector3::zeros();
                dv[j] = eps;
                let rp = rpy(&(UnitQuaternion::from_scaled_axis(dv) * rw));
                let rm = rpy(&(UnitQuaternion::from_scaled_axis(-dv) * rw));
                for k in 0..3 {
                    dmat[k][j] = wrap(rp[k] - rm[k]) / (2.0 * eps);
                }
            }
            for k in 0..3 {
                let b = tsr.rpy_bounds_rad[k];
                if b.is_free_angle() {
                    continue;
                }
                let mut a = Vector3::zeros();
                for (j, dj) in dmat[k].iter().enumerate() {
                    a += rt.column(j).into_owned() * *dj;
                }
                let r = w.in_row();
                w.jrow(r, e, &zero, &a);
                w.rhs(r, kh * (b.hi - r0[k]));
                let r = w.in_row();
                w.jrow(r, e, &zero, &(-a));
                w.rhs(r, kh * (r0[k] - b.lo));
            }
        }
        // Hard: axis-lock cones.
        for (i, al) in cfg.axis_lock.iter().enumerate() {
            let e = self.axis_eff[i];
            let tool = self.tools[e];
            let lock = &al.constraint;
            let a = (tool.r * Vector3::from(lock.effector_axis)).normalize();
            let b = (al.goal.rotation() * Vector3::from(lock.frame_axis)).normalize();
            let c = a.dot(&b);
            let axb = a.cross(&b);
            match lock.relation {
                AxisRelation::Parallel => {
                    // a·b >= cos tol;  d(a·b)/dt = (a × b)·ω
                    let r = w.in_row();
                    w.jrow(r, e, &zero, &(-axb));
                    w.rhs(r, kh * (c - lock.tolerance_rad.cos()));
                }
                AxisRelation::Perpendicular => {
                    let s = lock.tolerance_rad.sin();
                    let r = w.in_row();
                    w.jrow(r, e, &zero, &axb);
                    w.rhs(r, kh * (s - c));
                    let r = w.in_row();
                    w.jrow(r, e, &zero, &(-axb));
                    w.rhs(r, kh * (s + c));
                }
            }
        }
        // Hard: tube orientation rows, then the tube cones.
        for (i, t) in cfg.line_tube.iter().enumerate() {
            let Some(tol) = t.constraint.orientation_tolerance_rad else {
                continue;
            };
            let e = self.tube_eff[i];
            let Some(rref) = self.tube_ref[i] else {
                return Err(ControlError::Internal("tube reference unset".into()));
            };
            let err = rotation_error(&self.tools[e].r, &rref);
            let th = err.norm();
            let nrm = if th > 1e-9 { err / th } else { zero };
            let r = w.in_row();
            w.jrow(r, e, &zero, &nrm);
            w.rhs(r, kh * (tol - th));
        }
        for (i, t) in cfg.line_tube.iter().enumerate() {
            let e = self.tube_eff[i];
            let a = Vector3::from(t.start);
            let basis = &self.tube_basis[i];
            let l = self.tools[e].p - a;
            let h = 1.0 / kh;
            // s = b - A x in SOC: (r, e1·l + h e1·v, e2·l + h e2·v)
            let r0 = w.soc_row();
            w.rhs(r0, t.constraint.lateral_tolerance_m);
            for ek in &basis[1..3] {
                let r = w.soc_row();
                w.jrow(r, e, &(-h * ek), &zero);
                w.rhs(r, ek.dot(&l));
            }
        }
        let (eq, ineq, soc) = (w.eq, w.ineq, w.soc);
        if let Some(bad) = w.bad {
            return Err(ControlError::Internal(bad));
        }
        if eq != self.qp.neq || ineq != self.qp.nin || soc != 3 * self.qp.nsoc {
            return Err(ControlError::Internal(format!(
                "row counts {eq}/{ineq}/{soc} differ from the layout {}/{}/{}",
                self.qp.neq,
                self.qp.nin,
                3 * self.qp.nsoc
            )));
        }
        Ok(())
    }
}

/// `f(s_i, χ)` at the model's points (the path the controller follows).
fn latent_waypoints(model: &apprentice_contract::PpcaModel, chi: &[f64]) -> Vec<[f64; 3]> {
    let n = model.points();
    (0..n)
        .map(|i| {
            let p = model.eval(i as f64 / (n - 1) as f64, chi);
            [p[0], p[1], p[2]]
        })
        .collect()
}

fn axis(k: usize) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    v[k] = 1.0;
    v
}

fn wrap(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI
}

/// Row writer for one tick's fill.
struct Rows<'a> {
    qp: &'a mut Qp,
    declare: bool,
    bad: Option<String>,
    jac: &'a [Matrix6xX<f64>],
    effs: &'a [Eff],
    eq: usize,
    ineq: usize,
    soc: usize,
}

impl Rows<'_> {
    fn eq_row(&mut self) -> usize {
        self.eq += 1;
        self.eq - 1
    }
    fn in_row(&mut self) -> usize {
        self.ineq += 1;
        self.qp.neq + self.ineq - 1
    }
    fn soc_row(&mut self) -> usize {
        self.soc += 1;
        self.qp.neq + self.qp.nin + self.soc - 1
    }
    fn set(&mut self, r: usize, c: usize, v: f64) {
        if r >= self.qp.rows() || c >= self.qp.n {
            self.bad = Some(format!("entry ({r}, {c}) outside the QP"));
            return;
        }
        if self.declare {
            self.qp.declare(r, c);
        } else if !self.qp.is_declared(r, c) {
            // A structure change: the solve sets Clarabel up again (counted).
            self.qp.widen(r, c);
        }
        let n = self.qp.n;
        self.qp.a[r * n + c] = v;
    }
    /// The slack of equality row `r` (column `slack0 + r`), coefficient 1.
    fn slack(&mut self, r: usize, slack0: usize) {
        self.set(r, slack0 + r, 1.0);
    }
    fn rhs(&mut self, r: usize, v: f64) {
        if let Some(b) = self.qp.b.get_mut(r) {
            *b = v;
        }
    }
    /// Row `r` over the effector's joints: `lin · J_v + ang · J_ω`.
    fn jrow(&mut self, r: usize, e: usize, lin: &Vector3<f64>, ang: &Vector3<f64>) {
        let (jac, effs) = (self.jac, self.effs);
        let j = &jac[e];
        for &(c, d) in &effs[e].chain {
            let col = j.column(d);
            let v = lin.x * col[0]
                + lin.y * col[1]
                + lin.z * col[2]
                + ang.x * col[3]
                + ang.y * col[4]
                + ang.z * col[5];
            self.set(r, c, v);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::task::Backend;

    const DT: f64 = 0.005;

    /// iiwa14: a 10 cm path down a line tube (second-order cone) with the orientation held, a
    /// workspace box and a compliant translation; a 20 N side push from tick 50 to 100 (into the
    /// tube wall).
    fn setup() -> (Robot, Vec<f64>, Controller) {
        setup_with("clarabel", Some(0.005), 0.3)
    }

    /// The scenario on `backend`, with a line tube of that half-width or none, and the
    /// workspace box `box_dx` m from the start along the push (+x; 0.3 m in the others).
    fn setup_with(backend: &str, tube: Option<f64>, box_dx: f64) -> (Robot, Vec<f64>, Controller) {
        let robot = Robot::load("iiwa14").unwrap();
        let q = robot.nominal.clone();
        let p = flange_at(&robot, &q);
        let v = |v: Vector3<f64>| format!("[{}, {}, {}]", v.x, v.y, v.z);
        let b = p + Vector3::new(0.0, 0.0, -0.1);
        let mut toml = format!(
            r#"
[solver]
backend = "{backend}"
[[path]]
effector = "flange"
waypoints = [{p}, {b}]
max_speed_mps = 0.08
max_accel_mps2 = 0.4
weight = 1.0
[[orientation]]
effector = "flange"
[[admittance]]
effector = "flange"
directions = []
force_n = []
gain_mps_per_n = 0.001
compliance_mps_per_n = 0.002
compliance_weight = 1.0
[[workspace]]
effector = "flange"
min = {lo}
max = {hi}
"#,
            p = v(p),
            b = v(b),
            lo = v(p - Vector3::new(0.3, 0.3, 0.3)),
            hi = v(p + Vector3::new(box_dx, 0.3, 0.3)),
        );
        if let Some(tol) = tube {
            toml += &format!(
                r#"
[[line_tube]]
effector = "flange"
start = {p}
end = {b}
[line_tube.constraint]
lateral_tolerance_m = {tol}
"#,
                p = v(p),
                b = v(b),
            );
        }
        let task = TaskConfig::from_toml_str(&toml).unwrap();
        let ctl = Controller::new(&robot, task).unwrap();
        (robot, q, ctl)
    }

    fn step(ctl: &mut Controller, q: &mut [f64], k: usize) {
        let push = if (50..100).contains(&k) { 20.0 } else { 0.0 };
        ctl.inputs.wrench[0] = [push, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(ctl.tick(q, DT).unwrap(), Outcome::Move);
        for (qi, v) in q.iter_mut().zip(&ctl.report().qdot) {
            *qi += v * DT;
        }
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_kept_solver_matches_a_fresh_one_on_every_tick() {
        let (_robot, mut q, mut ctl) = setup();
        assert_eq!(ctl.qp_size().3, 1, "the tube's cone is in the QP");
        let mut worst = 0.0f64;
        let mut active_tube = 0;
        for k in 0..300 {
            step(&mut ctl, &mut q, k);
            let kept = ctl.qp.x.clone();
            let (fresh, iters) = ctl.qp.solve_fresh().unwrap();
            worst = worst.max(max_diff(&kept, &fresh));
            assert_eq!(ctl.report().iterations, iters, "tick {k}: iterations");
            assert_eq!(ctl.report().solver_setups, 1, "tick {k}: one solver kept");
            active_tube += usize::from(ctl.report().active_hard.contains(&(HardKind::Tube, 0)));
        }
        assert!(worst <= 1e-9, "kept and fresh solutions {worst} apart");
        assert!(active_tube > 0, "the push never reached the tube wall");
        // The run did something: the path advanced.
        assert!(ctl.progress(0).unwrap() > 0.05);
    }

    #[test]
    fn a_row_leaving_the_pattern_sets_the_solver_up_again_and_is_counted() {
        let (_robot, mut q, mut ctl) = setup();
        let (_, _, mut twin) = setup();
        let mut q_twin = q.clone();
        for k in 0..20 {
            step(&mut ctl, &mut q, k);
            step(&mut twin, &mut q_twin, k);
        }
        assert_eq!(ctl.report().solver_setups, 1);
        // The first path row's first entry leaves the recorded pattern: the next fill writes
        // it again, a structure change.
        let c = ctl.qp.first_declared(0).unwrap();
        ctl.qp.forget(0, c);
        step(&mut ctl, &mut q, 20);
        step(&mut twin, &mut q_twin, 20);
        assert_eq!(ctl.report().solver_setups, 2, "one more setup");
        assert_eq!(twin.report().solver_setups, 1);
        assert!(ctl.qp.is_declared(0, c), "the pattern has the entry again");
        let d = max_diff(&ctl.report().qdot, &twin.report().qdot);
        assert!(d <= 1e-9, "rebuilt and kept solvers {d} apart");
        for k in 21..40 {
            step(&mut ctl, &mut q, k);
        }
        assert_eq!(
            ctl.report().solver_setups,
            2,
            "no setup while the pattern holds"
        );
    }

    /// Lateral distance of the flange from the scenario's line (through its start, along -z).
    fn lateral(robot: &Robot, q: &[f64], start: Vector3<f64>) -> f64 {
        let d = flange_at(robot, q) - start;
        (d.x * d.x + d.y * d.y).sqrt()
    }

    /// The flange's world position at `q`.
    fn flange_at(robot: &Robot, q: &[f64]) -> Vector3<f64> {
        let mut state = robot.model.new_state();
        robot.model.forward_kinematics(q, &mut state).unwrap();
        let f = robot.end_effector("flange").unwrap().frame;
        state.pose(f).unwrap().translation
    }

    /// The active-set backend, warm started, over 300 ticks of the scenario with the workspace
    /// box 2 mm from the start along the push (the push holds the tool on it for ~60 ticks): on
    /// every tick its solution is the cold-started solve's (to 1e-12) and Clarabel's (on the
    /// exported snapshot, afresh) to the bench's bar 5e-5 (measured 1.6e-5: Clarabel's 1e-8 gap
    /// on an objective of ~1e-5, see the random-QP test in `qp.rs`), and the warm start saves
    /// passes over the rows (the cold start scans once per inequality it adds).
    #[test]
    fn the_warm_started_active_set_matches_a_cold_start_and_clarabel_on_every_tick() {
        let (_robot, mut q, mut ctl) = setup_with("active_set", None, 0.002);
        let (mut cold_gap, mut clarabel_gap) = (0.0f64, 0.0f64);
        let (mut active, mut warm_scans, mut cold_scans) = (0, 0, 0);
        for k in 0..300 {
            step(&mut ctl, &mut q, k);
            let (cold, scans) = ctl.qp.solve_cold().unwrap();
            cold_gap = cold_gap.max(max_diff(&ctl.qp.x, &cold));
            warm_scans += ctl.qp.scans;
            cold_scans += scans;
            let clarabel = ctl.snapshot().solve(Backend::Clarabel).unwrap();
            clarabel_gap = clarabel_gap.max(max_diff(&ctl.qp.x, &clarabel));
            active += usize::from(
                ctl.report()
                    .active_hard
                    .iter()
                    .any(|h| h.0 == HardKind::Workspace),
            );
        }
        assert!(
            cold_gap <= 1e-12,
            "warm and cold solutions {cold_gap:e} apart"
        );
        // Every solve (warm and cold) on the slack-free reduced QP.
        assert_eq!(ctl.qp.dense_solves(), Some((600, 0)));
        assert!(
            clarabel_gap <= 5e-5,
            "active-set and Clarabel solutions {clarabel_gap:e} apart"
        );
        assert!(active >= 20, "the box was active on {active} ticks only");
        // Measured: warm 301 scans (one per tick, one tick two), cold 349 (one per inequality
        // added, and the final one).
        assert!(
            warm_scans <= 305 && warm_scans < cold_scans,
            "warm {warm_scans} scans, cold {cold_scans}"
        );
        assert!(ctl.progress(0).unwrap() > 0.05);
    }

    #[test]
    fn on_the_active_set_backend_the_tube_polygon_holds_the_tool() {
        // A 2 mm tube (the 20 N push takes the tool 3.7 mm off the line without one): on both
        // backends the tube holds the tool, the active-set backend's inscribed 16-gon (apothem
        // cos(π/16) = 0.981 of the radius) at most as far out as Clarabel's cone and not by more
        // than the polygon's shrink.
        let mut widest = Vec::new();
        for backend in ["active_set", "clarabel"] {
            let (robot, mut q, mut ctl) = setup_with(backend, Some(0.002), 0.3);
            let start = Vector3::from(ctl.task().line_tube[0].start);
            let mut worst = 0.0f64;
            let mut active = 0;
            for k in 0..300 {
                step(&mut ctl, &mut q, k);
                worst = worst.max(lateral(&robot, &q, start));
                active += usize::from(ctl.report().active_hard.contains(&(HardKind::Tube, 0)));
            }
            assert!(
                active >= 20,
                "{backend}: the tube was active on {active} ticks only"
            );
            assert!(
                worst < 0.002,
                "{backend}: the tool left the tube by {worst} m"
            );
            widest.push(worst);
        }
        let apothem = (std::f64::consts::PI / 16.0).cos();
        assert!(widest[0] <= widest[1] + 1e-7, "{widest:?}");
        assert!(widest[0] >= widest[1] * apothem - 1e-7, "{widest:?}");
    }
    #[test]
    fn an_infeasible_tick_is_the_same_error_on_both_backends() {
        // A workspace box 1 m beside the tool: reaching it within one tick's bound needs more
        // than the joints' velocity limits allow, so no q̇ satisfies the hard rows.
        let robot = Robot::load("iiwa14").unwrap();
        let q = robot.nominal.clone();
        let p = flange_at(&robot, &q);
        for backend in ["active_set", "clarabel"] {
            let toml = format!(
                "[solver]\nbackend = \"{backend}\"\n[[orientation]]\neffector = \"flange\"\n\
                 [[workspace]]\neffector = \"flange\"\nmin = [{}, {}, {}]\nmax = [{}, {}, {}]\n",
                p.x + 1.0,
                p.y - 0.1,
                p.z - 0.1,
                p.x + 1.2,
                p.y + 0.1,
                p.z + 0.1
            );
            let mut ctl =
                Controller::new(&robot, TaskConfig::from_toml_str(&toml).unwrap()).unwrap();
            match ctl.tick(&q, DT) {
                Err(ControlError::Solver { status }) => {
                    assert_eq!(status, "PrimalInfeasible", "{backend}")
                }
                other => panic!("{backend}: expected an infeasible solve, got {other:?}"),
            }
        }
    }
}
