//! The TOML task file: which constraints the controller runs, with their weights, gains and
//! limits. Every table refuses unknown keys; a value out of range is an error naming the dotted
//! field (`path[0].max_speed_mps: must be > 0, got -1`), like the robot configs.

use std::path::Path;

use apprentice_contract::{AxisLock, MoveInLine, Pose, PpcaModel, Quat, Tsr};
use serde::Deserialize;

/// A task file that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    #[error("cannot read task file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// TOML syntax, a wrong type or an unknown key (the message names it).
    #[error("task file: {message}")]
    Toml { message: String },
    /// A value outside what the field allows.
    #[error("`{field}`: {detail}")]
    Invalid { field: String, detail: String },
    /// An effector or joint group that the robot does not have.
    #[error("`{field}` refers to `{name}`, which robot `{robot}` does not have")]
    Unknown {
        field: String,
        name: String,
        robot: String,
    },
}

fn invalid(field: impl Into<String>, detail: impl Into<String>) -> TaskError {
    TaskError::Invalid {
        field: field.into(),
        detail: detail.into(),
    }
}

/// The whole task file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    #[serde(default)]
    pub solver: SolverConfig,
    #[serde(default)]
    pub limits: LimitsConfig,
    #[serde(default)]
    pub path: Vec<PathConfig>,
    #[serde(default)]
    pub orientation: Vec<OrientationConfig>,
    #[serde(default)]
    pub target: Vec<TargetConfig>,
    #[serde(default)]
    pub admittance: Vec<AdmittanceConfig>,
    #[serde(default)]
    pub workspace: Vec<WorkspaceConfig>,
    #[serde(default)]
    pub tsr: Vec<TsrConfig>,
    #[serde(default)]
    pub axis_lock: Vec<AxisLockConfig>,
    #[serde(default)]
    pub line_tube: Vec<LineTubeConfig>,
    /// Optional joint-space posture task (redundancy resolution): every active coordinate
    /// towards a reference configuration given per tick ([`crate::Inputs::posture`]).
    #[serde(default)]
    pub posture: Option<PostureConfig>,
    /// PPCA path models driven inside the QP ([`crate::ppca`]): each adds a path (after the
    /// `[[path]]` ones, in the report too) and its latent variables `χ` as feature variables.
    #[serde(default)]
    pub ppca: Vec<PpcaConfig>,
}

/// `[[ppca]]`: the tool point attached to `f(s, χ) = W(s) χ + b(s)` of a learned model, its
/// latent variables `χ` feature variables of the QP pulled to zero, the path's end driven to a
/// target given per tick ([`crate::Inputs::ppca_targets`]) with a first-order time constant,
/// the progress along the path with the `[[path]]` trapezoid and force-driven hold / reverse.
/// The model is not in the file: [`TaskConfig::set_ppca_model`] (from the KB or a JSON file).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PpcaConfig {
    pub effector: String,
    /// The learned model (3-D tool positions); set in code, never read from the TOML.
    #[serde(skip)]
    pub model: Option<PpcaModel>,
    /// Tool attachment `p - f(s, χ)`: gain (1/s) and slack weight of its three rows.
    #[serde(default = "default_gain")]
    pub gain: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// The progress row `ṡ = v_ref` (as `[[path]]`).
    #[serde(default = "default_progress_weight")]
    pub progress_weight: f64,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    #[serde(default = "default_start_speed")]
    pub start_speed_mps: f64,
    #[serde(default)]
    pub force_gain_mps_per_n: f64,
    /// Orientation along the path: empty (free), or two orientations, at `s = 0` and `s = 1`,
    /// slerped over the model's points (each point gets its own, as `[[path]] orientations`).
    #[serde(default)]
    pub orientations: Vec<Quat>,
    #[serde(default = "default_gain")]
    pub orientation_gain: f64,
    #[serde(default = "default_weight")]
    pub orientation_weight: f64,
    /// τ of the end-to-target rows `W(1) χ̇ = -(f(1, χ) - target) / τ`, s (paper: 0.125).
    #[serde(default = "default_time_constant")]
    pub time_constant_s: f64,
    #[serde(default = "default_target_weight")]
    pub target_weight: f64,
    /// `χ̇ = -k_χ χ`: gain (1/s) and weight (small: among the `χ` that reach the target the
    /// smallest, without biasing the end).
    #[serde(default = "default_latent_gain")]
    pub latent_gain: f64,
    #[serde(default = "default_latent_weight")]
    pub latent_weight: f64,
    /// Regularisation `½ w |χ̇|²` of the latent columns (far below `latent_weight`, so that
    /// `χ` relaxes at `k_χ`; `[solver] feature_weight` is the progress columns').
    #[serde(default = "default_rate_weight")]
    pub rate_weight: f64,
}

/// `[posture]`: `q̇ + σ = -k (q - q_ref)` per active coordinate, with a (usually small) weight:
/// it decides what the other task functions leave free (an arm's elbow, a torso).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PostureConfig {
    #[serde(default = "default_gain")]
    pub gain: f64,
    /// Slack weight per coordinate row (default 1).
    #[serde(default = "default_progress_weight")]
    pub weight: f64,
    /// The `[[path]]` whose progress the reference follows: its rate along that progress
    /// ([`crate::Inputs::posture_rate`], per metre) is the rows' feed-forward on `ṡ`, so that
    /// moving along the path costs the posture nothing.
    #[serde(default)]
    pub path: Option<usize>,
}

/// `[solver] backend`: which solver the per-tick QP goes to.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The dense dual active-set solver (Goldfarb-Idnani, `apprentice-qp`); line tubes as an
    /// inscribed polygon of `tube_facets` sides.
    #[default]
    ActiveSet,
    /// Clarabel (interior point), line tubes as second-order cones.
    Clarabel,
}

/// `[solver]`: the QP's backend, its regularisation and the backends' limits.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SolverConfig {
    /// `"active_set"` (default) or `"clarabel"`.
    pub backend: Backend,
    /// Sides of the polygon inscribed in a line tube's disc on the active-set backend, in
    /// [4, 256]: the tube's half-width is then `r cos(π / N)` in the worst direction (16: 0.981 r).
    pub tube_facets: u32,
    /// Weight of `½ q̇ᵀ q̇` (keeps the redundancy at rest), > 0.
    pub joint_weight: f64,
    /// Weight of `½ χ̇ᵀ χ̇` for the feature variables, > 0.
    pub feature_weight: f64,
    /// Clarabel's iteration cap per tick, >= 1.
    pub max_iter: u32,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            backend: Backend::ActiveSet,
            tube_facets: 16,
            joint_weight: 1e-3,
            feature_weight: 1e-3,
            max_iter: 50,
        }
    }
}

/// `[limits]`: joint limits, the hard-constraint gain and the force limit.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Joint groups or coordinates the controller moves (others are held). Empty: every
    /// coordinate that is not a gripper joint.
    pub joints: Vec<String>,
    /// Fraction of the robot's joint velocity limits used, in (0, 1].
    pub velocity_scale: f64,
    /// `q̇ <= k (q_max - q)`: how fast a joint may approach its position limit, 1/s, > 0.
    pub position_gain: f64,
    /// Gain of every hard inequality `ė <= k (bound - e)` (workspace, TSR, axis lock, tube), 1/s.
    pub hard_gain: f64,
    /// A measured contact force above this (newtons, on any effector) stops the motion.
    pub force_limit_n: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            joints: Vec::new(),
            velocity_scale: 1.0,
            position_gain: 5.0,
            hard_gain: 10.0,
            force_limit_n: 50.0,
        }
    }
}

/// `[[path]]`: the tool point follows a polyline; the progress `s` (arc length) is a feature
/// variable whose speed follows a trapezoidal profile, reduced or reversed by the force along
/// the path.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PathConfig {
    pub effector: String,
    /// At least two points, base frame, metres.
    pub waypoints: Vec<[f64; 3]>,
    /// Task gain `k` of `ė = -k e` for the tool point, 1/s.
    #[serde(default = "default_gain")]
    pub gain: f64,
    /// Slack weight of the three position rows.
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Slack weight of the progress row `ṡ = v_ref`.
    #[serde(default = "default_progress_weight")]
    pub progress_weight: f64,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    /// Speed at s = 0 (a position-based profile needs one to start), m/s.
    #[serde(default = "default_start_speed")]
    pub start_speed_mps: f64,
    /// `v_ref = v_profile + force_gain · f_t` (f_t: measured force along the path, N); a force
    /// against the motion slows it down and, larger, reverses it. m/s per N, >= 0.
    #[serde(default)]
    pub force_gain_mps_per_n: f64,
    /// Optional tool orientation at each waypoint (base frame; empty: the orientation is free).
    /// Between waypoints it is the slerp at the progress; its rows carry the path's rotation
    /// rate as feed-forward: `J_ω q̇ - ω_s ṡ + σ = -k_o log(R R_d(s)ᵀ)`.
    #[serde(default)]
    pub orientations: Vec<Quat>,
    /// Gain and slack weight of the orientation rows (defaults 5 and 100).
    #[serde(default = "default_gain")]
    pub orientation_gain: f64,
    #[serde(default = "default_weight")]
    pub orientation_weight: f64,
}

/// `[[orientation]]`: the tool keeps a fixed orientation.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OrientationConfig {
    pub effector: String,
    /// Base-frame orientation; none: the orientation at the first tick.
    #[serde(default)]
    pub orientation: Option<Quat>,
    #[serde(default = "default_gain")]
    pub gain: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
}

/// `[[target]]`: the tool goes to a pose given per tick (from perception).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetConfig {
    pub effector: String,
    #[serde(default = "default_gain")]
    pub gain: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Slack weight of the three orientation rows (0 leaves the orientation free).
    #[serde(default = "default_weight")]
    pub orientation_weight: f64,
    /// Tool speed cap towards the target (the error is clipped to `max_speed / gain`), m/s.
    #[serde(default = "default_target_speed")]
    pub max_speed_mps: f64,
}

/// `[[admittance]]`: along `directions` the tool presses with `force_n` (velocity `gain ·
/// (f_desired + f_measured·d)`); along the rest of the translation it yields to the measured force
/// (velocity `compliance · f_measured`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdmittanceConfig {
    pub effector: String,
    /// Zero to three base-frame directions (normalised; must be independent).
    pub directions: Vec<[f64; 3]>,
    /// Desired force the tool exerts along each direction, N.
    pub force_n: Vec<f64>,
    /// m/s per N along the force directions, > 0.
    pub gain_mps_per_n: f64,
    /// m/s per N in the other translational directions, >= 0.
    #[serde(default)]
    pub compliance_mps_per_n: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Weight of the compliant rows (0: no rows for them).
    #[serde(default = "default_compliance_weight")]
    pub compliance_weight: f64,
}

/// `[[workspace]]`: the tool point stays in a base-frame box (hard).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceConfig {
    pub effector: String,
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// `[[tsr]]`: a learned TSR as a hard constraint: the tool stays inside its box. `goal` is the
/// resolved goal frame (base frame); `constraint` the contract's [`Tsr`] in it.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TsrConfig {
    pub effector: String,
    #[serde(default)]
    pub goal: Pose,
    pub constraint: Tsr,
}

/// `[[axis_lock]]`: a learned CAD axis lock as a hard cone.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisLockConfig {
    pub effector: String,
    #[serde(default)]
    pub goal: Pose,
    pub constraint: AxisLock,
}

/// `[[line_tube]]`: the learned move-in-line as a hard tube (a second-order cone) around the
/// segment `start`..`end`, with the orientation within the tolerance of the first tick's.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LineTubeConfig {
    pub effector: String,
    pub start: [f64; 3],
    pub end: [f64; 3],
    pub constraint: MoveInLine,
}

fn default_gain() -> f64 {
    5.0
}
fn default_weight() -> f64 {
    100.0
}
fn default_progress_weight() -> f64 {
    1.0
}
fn default_start_speed() -> f64 {
    0.01
}
fn default_target_speed() -> f64 {
    0.25
}
fn default_compliance_weight() -> f64 {
    10.0
}
fn default_time_constant() -> f64 {
    0.125
}
fn default_target_weight() -> f64 {
    100.0
}
fn default_latent_gain() -> f64 {
    1.0
}
fn default_latent_weight() -> f64 {
    1e-4
}
fn default_rate_weight() -> f64 {
    1e-8
}

fn positive(field: &str, v: f64) -> Result<(), TaskError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be > 0 and finite, got {v}")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), TaskError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be >= 0 and finite, got {v}")))
    }
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<(), TaskError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite, got {v:?}")))
    }
}

fn unit3(field: &str, v: &[f64; 3]) -> Result<(), TaskError> {
    finite3(field, v)?;
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n < 1e-9 {
        return Err(invalid(field, "must be a non-zero direction"));
    }
    Ok(())
}

impl TaskConfig {
    pub fn from_toml_str(text: &str) -> Result<TaskConfig, TaskError> {
        let cfg: TaskConfig = toml::from_str(text).map_err(|e| TaskError::Toml {
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Sets the model of `[[ppca]]` entry `i` (checked: a valid model of 3-D points).
    pub fn set_ppca_model(&mut self, i: usize, model: PpcaModel) -> Result<(), TaskError> {
        let n = self.ppca.len();
        let Some(p) = self.ppca.get_mut(i) else {
            return Err(invalid(
                format!("ppca[{i}]"),
                format!("does not exist ({n} entries)"),
            ));
        };
        check_ppca_model(i, &model)?;
        p.model = Some(model);
        Ok(())
    }

    pub fn from_file(path: &Path) -> Result<TaskConfig, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Range checks that do not need the robot (the robot's names are checked by
    /// [`crate::Controller::new`]).
    pub fn validate(&self) -> Result<(), TaskError> {
        let s = &self.solver;
        positive("solver.joint_weight", s.joint_weight)?;
        positive("solver.feature_weight", s.feature_weight)?;
        if s.max_iter == 0 {
            return Err(invalid("solver.max_iter", "must be >= 1"));
        }
        if !(4..=256).contains(&s.tube_facets) {
            return Err(invalid(
                "solver.tube_facets",
                format!("must be in [4, 256], got {}", s.tube_facets),
            ));
        }
        let l = &self.limits;
        if !(l.velocity_scale > 0.0 && l.velocity_scale <= 1.0) {
            return Err(invalid(
                "limits.velocity_scale",
                format!("must be in (0, 1], got {}", l.velocity_scale),
            ));
        }
        positive("limits.position_gain", l.position_gain)?;
        positive("limits.hard_gain", l.hard_gain)?;
        positive("limits.force_limit_n", l.force_limit_n)?;
        for (i, p) in self.path.iter().enumerate() {
            let f = |k: &str| format!("path[{i}].{k}");
            if p.waypoints.len() < 2 {
                return Err(invalid(f("waypoints"), "needs at least 2 points"));
            }
            for (j, w) in p.waypoints.iter().enumerate() {
                finite3(&format!("path[{i}].waypoints[{j}]"), w)?;
            }
            let len: f64 = p
                .waypoints
                .windows(2)
                .map(|w| {
                    ((w[1][0] - w[0][0]).powi(2)
                        + (w[1][1] - w[0][1]).powi(2)
                        + (w[1][2] - w[0][2]).powi(2))
                    .sqrt()
                })
                .sum();
            if len < 1e-6 {
                return Err(invalid(f("waypoints"), "path length is zero"));
            }
            positive(&f("gain"), p.gain)?;
            positive(&f("weight"), p.weight)?;
            positive(&f("progress_weight"), p.progress_weight)?;
            positive(&f("max_speed_mps"), p.max_speed_mps)?;
            positive(&f("max_accel_mps2"), p.max_accel_mps2)?;
            positive(&f("start_speed_mps"), p.start_speed_mps)?;
            if p.start_speed_mps > p.max_speed_mps {
                return Err(invalid(
                    f("start_speed_mps"),
                    format!("must be <= max_speed_mps ({})", p.max_speed_mps),
                ));
            }
            non_negative(&f("force_gain_mps_per_n"), p.force_gain_mps_per_n)?;
            if !p.orientations.is_empty() {
                if p.orientations.len() != p.waypoints.len() {
                    return Err(invalid(
                        f("orientations"),
                        format!(
                            "needs one orientation per waypoint ({} waypoints, {} orientations)",
                            p.waypoints.len(),
                            p.orientations.len()
                        ),
                    ));
                }
                for (j, q) in p.orientations.iter().enumerate() {
                    q.checked()
                        .map_err(|e| invalid(format!("path[{i}].orientations[{j}]"), e))?;
                }
                positive(&f("orientation_gain"), p.orientation_gain)?;
                positive(&f("orientation_weight"), p.orientation_weight)?;
            }
        }
        for (i, o) in self.orientation.iter().enumerate() {
            positive(&format!("orientation[{i}].gain"), o.gain)?;
            positive(&format!("orientation[{i}].weight"), o.weight)?;
        }
        for (i, t) in self.target.iter().enumerate() {
            positive(&format!("target[{i}].gain"), t.gain)?;
            positive(&format!("target[{i}].weight"), t.weight)?;
            non_negative(
                &format!("target[{i}].orientation_weight"),
                t.orientation_weight,
            )?;
            positive(&format!("target[{i}].max_speed_mps"), t.max_speed_mps)?;
        }
        for (i, a) in self.admittance.iter().enumerate() {
            let f = |k: &str| format!("admittance[{i}].{k}");
            if a.directions.len() > 3 {
                return Err(invalid(f("directions"), "at most 3 directions"));
            }
            if a.force_n.len() != a.directions.len() {
                return Err(invalid(
                    f("force_n"),
                    format!(
                        "needs one force per direction ({} directions, {} forces)",
                        a.directions.len(),
                        a.force_n.len()
                    ),
                ));
            }
            for (j, d) in a.directions.iter().enumerate() {
                unit3(&format!("admittance[{i}].directions[{j}]"), d)?;
            }
            for (j, v) in a.force_n.iter().enumerate() {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("admittance[{i}].force_n[{j}]"),
                        "must be finite",
                    ));
                }
            }
            if crate::geometry::orthonormal_basis(&a.directions).is_none() {
                return Err(invalid(f("directions"), "must be linearly independent"));
            }
            positive(&f("gain_mps_per_n"), a.gain_mps_per_n)?;
            non_negative(&f("compliance_mps_per_n"), a.compliance_mps_per_n)?;
            positive(&f("weight"), a.weight)?;
            non_negative(&f("compliance_weight"), a.compliance_weight)?;
        }
        for (i, w) in self.workspace.iter().enumerate() {
            finite3(&format!("workspace[{i}].min"), &w.min)?;
            finite3(&format!("workspace[{i}].max"), &w.max)?;
            for k in 0..3 {
                if w.min[k] >= w.max[k] {
                    return Err(invalid(
                        format!("workspace[{i}].max"),
                        format!(
                            "max[{k}] = {} must exceed min[{k}] = {}",
                            w.max[k], w.min[k]
                        ),
                    ));
                }
            }
        }
        for (i, t) in self.tsr.iter().enumerate() {
            for k in 0..3 {
                let b = t.constraint.position_bounds_m[k];
                if !(b.lo.is_finite() && b.hi.is_finite() && b.lo <= b.hi) {
                    return Err(invalid(
                        format!("tsr[{i}].constraint.position_bounds_m[{k}]"),
                        format!("needs finite lo <= hi, got [{}, {}]", b.lo, b.hi),
                    ));
                }
                let r = t.constraint.rpy_bounds_rad[k];
                if !(r.lo.is_finite() && r.hi.is_finite() && r.lo <= r.hi) {
                    return Err(invalid(
                        format!("tsr[{i}].constraint.rpy_bounds_rad[{k}]"),
                        format!("needs finite lo <= hi, got [{}, {}]", r.lo, r.hi),
                    ));
                }
            }
        }
        for (i, a) in self.axis_lock.iter().enumerate() {
            unit3(
                &format!("axis_lock[{i}].constraint.effector_axis"),
                &a.constraint.effector_axis,
            )?;
            unit3(
                &format!("axis_lock[{i}].constraint.frame_axis"),
                &a.constraint.frame_axis,
            )?;
            let t = a.constraint.tolerance_rad;
            if !(t.is_finite() && t > 0.0 && t < std::f64::consts::FRAC_PI_2) {
                return Err(invalid(
                    format!("axis_lock[{i}].constraint.tolerance_rad"),
                    format!("must be in (0, pi/2), got {t}"),
                ));
            }
        }
        if let Some(p) = &self.posture {
            positive("posture.gain", p.gain)?;
            positive("posture.weight", p.weight)?;
            if let Some(i) = p.path {
                if i >= self.path.len() {
                    return Err(invalid(
                        "posture.path",
                        format!("path {i} does not exist ({} paths)", self.path.len()),
                    ));
                }
            }
        }
        for (i, p) in self.ppca.iter().enumerate() {
            let f = |k: &str| format!("ppca[{i}].{k}");
            positive(&f("gain"), p.gain)?;
            positive(&f("weight"), p.weight)?;
            positive(&f("progress_weight"), p.progress_weight)?;
            positive(&f("max_speed_mps"), p.max_speed_mps)?;
            positive(&f("max_accel_mps2"), p.max_accel_mps2)?;
            positive(&f("start_speed_mps"), p.start_speed_mps)?;
            if p.start_speed_mps > p.max_speed_mps {
                return Err(invalid(
                    f("start_speed_mps"),
                    format!("must be <= max_speed_mps ({})", p.max_speed_mps),
                ));
            }
            non_negative(&f("force_gain_mps_per_n"), p.force_gain_mps_per_n)?;
            if !(p.orientations.is_empty() || p.orientations.len() == 2) {
                return Err(invalid(
                    f("orientations"),
                    format!(
                        "needs none or two (at s = 0 and s = 1), got {}",
                        p.orientations.len()
                    ),
                ));
            }
            for (j, q) in p.orientations.iter().enumerate() {
                q.checked()
                    .map_err(|e| invalid(format!("ppca[{i}].orientations[{j}]"), e))?;
            }
            positive(&f("orientation_gain"), p.orientation_gain)?;
            positive(&f("orientation_weight"), p.orientation_weight)?;
            positive(&f("time_constant_s"), p.time_constant_s)?;
            positive(&f("target_weight"), p.target_weight)?;
            positive(&f("latent_gain"), p.latent_gain)?;
            positive(&f("latent_weight"), p.latent_weight)?;
            positive(&f("rate_weight"), p.rate_weight)?;
            if let Some(m) = &p.model {
                check_ppca_model(i, m)?;
            }
        }
        for (i, t) in self.line_tube.iter().enumerate() {
            finite3(&format!("line_tube[{i}].start"), &t.start)?;
            finite3(&format!("line_tube[{i}].end"), &t.end)?;
            let d: f64 = (0..3).map(|k| (t.end[k] - t.start[k]).powi(2)).sum();
            if d.sqrt() < 1e-6 {
                return Err(invalid(
                    format!("line_tube[{i}].end"),
                    "must differ from start",
                ));
            }
            positive(
                &format!("line_tube[{i}].constraint.lateral_tolerance_m"),
                t.constraint.lateral_tolerance_m,
            )?;
            if let Some(o) = t.constraint.orientation_tolerance_rad {
                positive(
                    &format!("line_tube[{i}].constraint.orientation_tolerance_rad"),
                    o,
                )?;
            }
        }
        Ok(())
    }
}

fn check_ppca_model(i: usize, m: &PpcaModel) -> Result<(), TaskError> {
    let field = format!("ppca[{i}].model");
    m.validate()
        .map_err(|e| invalid(field.clone(), format!("model `{}`: {e}", m.name)))?;
    if m.dim() != 3 {
        return Err(invalid(
            field,
            format!(
                "model `{}` has dim {} (tool positions need 3)",
                m.name,
                m.dim()
            ),
        ));
    }
    let len: f64 = m
        .mean()
        .windows(6)
        .step_by(3)
        .map(|w| {
            (0..3)
                .map(|k| (w[3 + k] - w[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    if len < 1e-6 {
        return Err(invalid(
            field,
            format!("model `{}`: mean path length is zero", m.name),
        ));
    }
    Ok(())
}
