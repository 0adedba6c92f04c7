//! A robot: its kinematic [`Model`] and the validated, resolved TOML configuration.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::collision::CollisionModel;
use crate::config::RobotConfig;
use crate::error::{ConfigError, RobotError};
use crate::model::{FrameId, Model};

pub use crate::search::resolve_robot;

/// An end effector, resolved against the model.
#[derive(Debug, Clone, PartialEq)]
pub struct EndEffector {
    pub name: String,
    pub frame: FrameId,
    /// Unit approach axis in tool-frame coordinates.
    pub approach_axis: Vector3<f64>,
    /// Unit closing axis in tool-frame coordinates, orthogonal to the approach axis.
    pub closing_axis: Vector3<f64>,
    /// Indices into `q` of the gripper coordinates.
    pub gripper_dofs: Vec<usize>,
    /// The joint group moving it, if the TOML names one.
    pub group: Option<String>,
}

/// A named list of coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct JointGroup {
    pub name: String,
    /// Indices into `q`, in the order the TOML lists them.
    pub dofs: Vec<usize>,
}

/// A named full configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedPose {
    pub name: String,
    pub q: Vec<f64>,
}

/// A support contact (a foot): frame and convex sole polygon in that frame's x-y plane.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportContact {
    pub name: String,
    pub frame: FrameId,
    /// Counter-clockwise vertices `[x, y]` in frame coordinates (z = 0).
    pub polygon: Vec<[f64; 2]>,
}

/// A loaded robot: URDF model plus validated TOML configuration.
#[derive(Debug, Clone)]
pub struct Robot {
    pub name: String,
    pub description: String,
    /// Where the TOML and URDF were read from (`<inline>` for [`Robot::from_strs`]).
    pub config_path: PathBuf,
    pub urdf_path: PathBuf,
    /// The URDF text, e.g. for attaching to logs.
    pub urdf: String,
    pub model: Model,
    pub config: RobotConfig,
    pub end_effectors: Vec<EndEffector>,
    pub joint_groups: Vec<JointGroup>,
    /// Nominal posture, a full `q`.
    pub nominal: Vec<f64>,
    pub poses: Vec<NamedPose>,
    pub camera_mount: Option<FrameId>,
    pub support_contacts: Vec<SupportContact>,
    /// Collision geometry (URDF primitives and `[[collision.shapes]]`) and the allowed pairs.
    pub collision: CollisionModel,
}

impl Robot {
    /// Loads `--robot <spec>`: a name under the robot directories or a path (see
    /// [`resolve_robot`]).
    pub fn load(spec: &str) -> Result<Robot, RobotError> {
        let path = resolve_robot(spec)?;
        Robot::from_config_file(&path)
    }

    /// Loads a robot TOML file and the URDF it names.
    pub fn from_config_file(path: &Path) -> Result<Robot, RobotError> {
        let cfg_err = |source| RobotError::Config {
            path: path.to_path_buf(),
            source,
        };
        let text = std::fs::read_to_string(path).map_err(|source| {
            cfg_err(ConfigError::Io {
                path: path.to_path_buf(),
                source,
            })
        })?;
        let config = RobotConfig::from_toml_str(&text).map_err(cfg_err)?;
        let urdf_name = config
            .urdf
            .clone()
            .unwrap_or_else(|| format!("{}.urdf", config.name));
        let urdf_path = path.parent().unwrap_or(Path::new(".")).join(urdf_name);
        let urdf = std::fs::read_to_string(&urdf_path).map_err(|source| RobotError::Model {
            path: urdf_path.clone(),
            source: crate::ModelError::Io {
                path: urdf_path.clone(),
                source,
            },
        })?;
        Robot::build(config, urdf, path.to_path_buf(), urdf_path)
    }

    /// Builds a robot from TOML and URDF text (tests, tools).
    pub fn from_strs(toml_text: &str, urdf: &str) -> Result<Robot, RobotError> {
        let inline = PathBuf::from("<inline>");
        let config =
            RobotConfig::from_toml_str(toml_text).map_err(|source| RobotError::Config {
                path: inline.clone(),
                source,
            })?;
        Robot::build(config, urdf.to_string(), inline.clone(), inline)
    }

    fn build(
        config: RobotConfig,
        urdf: String,
        config_path: PathBuf,
        urdf_path: PathBuf,
    ) -> Result<Robot, RobotError> {
        let model_err = |source| RobotError::Model {
            path: urdf_path.clone(),
            source,
        };
        let parsed = urdf_rs::read_from_string(&urdf).map_err(|e| {
            model_err(crate::ModelError::Parse {
                message: e.to_string(),
            })
        })?;
        let mut model = Model::from_urdf(&parsed, config.floating_base).map_err(model_err)?;
        let resolved = resolve(&config, &mut model).map_err(|source| RobotError::Config {
            path: config_path.clone(),
            source,
        })?;
        let collision =
            CollisionModel::build(&parsed, &model, &config.collision).map_err(|source| {
                RobotError::Config {
                    path: config_path.clone(),
                    source,
                }
            })?;
        Ok(Robot {
            name: config.name.clone(),
            description: config.description.clone(),
            config_path,
            urdf_path,
            urdf,
            model,
            end_effectors: resolved.end_effectors,
            joint_groups: resolved.joint_groups,
            nominal: resolved.nominal,
            poses: resolved.poses,
            camera_mount: resolved.camera_mount,
            support_contacts: resolved.support_contacts,
            collision,
            config,
        })
    }

    /// The end effector called `name`.
    pub fn end_effector(&self, name: &str) -> Option<&EndEffector> {
        self.end_effectors.iter().find(|e| e.name == name)
    }

    /// The end effector whose tool frame is the frame (URDF link) called `frame`.
    pub fn end_effector_at(&self, frame: &str) -> Option<&EndEffector> {
        self.end_effectors.iter().find(|e| {
            self.model
                .frames()
                .get(e.frame.index())
                .is_some_and(|f| f.name == frame)
        })
    }

    /// The joint group called `name`.
    /// Every end effector's gripper (finger) coordinates, in end-effector order.
    pub fn gripper_dofs(&self) -> Vec<usize> {
        self.end_effectors
            .iter()
            .flat_map(|e| e.gripper_dofs.iter().copied())
            .collect()
    }

    pub fn joint_group(&self, name: &str) -> Option<&JointGroup> {
        self.joint_groups.iter().find(|g| g.name == name)
    }

    /// The named pose called `name`.
    pub fn pose(&self, name: &str) -> Option<&NamedPose> {
        self.poses.iter().find(|p| p.name == name)
    }

    /// Velocity limits in `q` order: the TOML's where given, else the URDF's.
    pub fn velocity_limits(&self) -> &[f64] {
        self.model.velocity_limits()
    }
}

struct Resolved {
    end_effectors: Vec<EndEffector>,
    joint_groups: Vec<JointGroup>,
    nominal: Vec<f64>,
    poses: Vec<NamedPose>,
    camera_mount: Option<FrameId>,
    support_contacts: Vec<SupportContact>,
}

fn frame(model: &Model, key: String, link: &str) -> Result<FrameId, ConfigError> {
    model
        .frame_id(link)
        .ok_or_else(|| ConfigError::UnknownLink {
            key,
            link: link.to_string(),
        })
}

fn dof(model: &Model, key: String, joint: &str) -> Result<usize, ConfigError> {
    model
        .dof_index(joint)
        .ok_or_else(|| ConfigError::UnknownJoint {
            key,
            joint: joint.to_string(),
        })
}

fn invalid(key: String, detail: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key,
        detail: detail.into(),
    }
}

fn unit(key: String, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
    let v = Vector3::from(v);
    let n = v.norm();
    if !n.is_finite() || n <= 1e-9 {
        return Err(invalid(key, "axis must be a non-zero finite vector"));
    }
    Ok(v / n)
}

/// Fills `q` from a coordinate -> value table; values must be within limits.
fn posture(
    model: &Model,
    prefix: &str,
    table: &std::collections::BTreeMap<String, f64>,
    q: &mut [f64],
) -> Result<(), ConfigError> {
    for (joint, &value) in table {
        let key = format!("{prefix}.{joint}");
        let d = dof(model, key.clone(), joint)?;
        let (lo, hi) = (model.lower_limits()[d], model.upper_limits()[d]);
        if !value.is_finite() || value < lo || value > hi {
            return Err(invalid(
                key,
                format!("{value} is outside the joint limits [{lo}, {hi}]"),
            ));
        }
        q[d] = value;
    }
    Ok(())
}

fn resolve(config: &RobotConfig, model: &mut Model) -> Result<Resolved, ConfigError> {
    for (joint, &limit) in &config.velocity_limits {
        let key = format!("velocity_limits.{joint}");
        let d = dof(model, key.clone(), joint)?;
        if limit.is_nan() || limit <= 0.0 {
            return Err(invalid(key, "velocity limit must be positive"));
        }
        model.set_velocity_limit(d, limit);
    }
    let model: &Model = model;

    let mut joint_groups = Vec::new();
    for (name, joints) in &config.joint_groups {
        let key = format!("joint_groups.{name}");
        let mut dofs = Vec::with_capacity(joints.len());
        for j in joints {
            let d = dof(model, key.clone(), j)?;
            if dofs.contains(&d) {
                return Err(invalid(key, format!("joint `{j}` is listed twice")));
            }
            dofs.push(d);
        }
        joint_groups.push(JointGroup {
            name: name.clone(),
            dofs,
        });
    }

    let mut end_effectors = Vec::new();
    for (name, ee) in &config.end_effectors {
        let key = |field: &str| format!("end_effectors.{name}.{field}");
        let frame_id = frame(model, key("frame"), &ee.frame)?;
        let approach = unit(key("approach_axis"), ee.approach_axis)?;
        let closing = unit(key("closing_axis"), ee.closing_axis)?;
        if approach.dot(&closing).abs() > 1e-6 {
            return Err(invalid(
                key("closing_axis"),
                "closing axis must be orthogonal to the approach axis",
            ));
        }
        let gripper_dofs = ee
            .gripper_joints
            .iter()
            .map(|j| dof(model, key("gripper_joints"), j))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(g) = &ee.group {
            if !config.joint_groups.contains_key(g) {
                return Err(invalid(key("group"), format!("no joint group `{g}`")));
            }
        }
        end_effectors.push(EndEffector {
            name: name.clone(),
            frame: frame_id,
            approach_axis: approach,
            closing_axis: closing,
            gripper_dofs,
            group: ee.group.clone(),
        });
    }

    let mut nominal = model.zero_configuration();
    posture(model, "nominal", &config.nominal, &mut nominal)?;
    let mut poses = Vec::new();
    for (name, table) in &config.poses {
        let mut q = nominal.clone();
        posture(model, &format!("poses.{name}"), table, &mut q)?;
        poses.push(NamedPose {
            name: name.clone(),
            q,
        });
    }

    let camera_mount = config
        .camera_mount
        .as_deref()
        .map(|link| frame(model, "camera_mount".into(), link))
        .transpose()?;

    let mut support_contacts = Vec::new();
    for (name, sc) in &config.support_contacts {
        let key = |field: &str| format!("support_contacts.{name}.{field}");
        let frame_id = frame(model, key("frame"), &sc.frame)?;
        check_polygon(key("polygon"), &sc.polygon)?;
        support_contacts.push(SupportContact {
            name: name.clone(),
            frame: frame_id,
            polygon: sc.polygon.clone(),
        });
    }

    Ok(Resolved {
        end_effectors,
        joint_groups,
        nominal,
        poses,
        camera_mount,
        support_contacts,
    })
}

/// At least 3 finite vertices forming a strictly convex, counter-clockwise polygon.
fn check_polygon(key: String, poly: &[[f64; 2]]) -> Result<(), ConfigError> {
    if poly.len() < 3 {
        return Err(invalid(key, "a support polygon needs at least 3 vertices"));
    }
    if poly.iter().flatten().any(|x| !x.is_finite()) {
        return Err(invalid(key, "vertices must be finite"));
    }
    let n = poly.len();
    for i in 0..n {
        let [ax, ay] = poly[i];
        let [bx, by] = poly[(i + 1) % n];
        let [cx, cy] = poly[(i + 2) % n];
        let cross = (bx - ax) * (cy - by) - (by - ay) * (cx - bx);
        if cross.is_nan() || cross <= 1e-12 {
            return Err(invalid(
                key,
                format!(
                    "vertices must be convex and counter-clockwise (turn at vertex {})",
                    (i + 1) % n
                ),
            ));
        }
    }
    Ok(())
}
