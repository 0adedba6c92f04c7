//! Synthetic teleoperation-like keyframe demonstrations for the paper's four tasks, with ground truth.
//!
//! Noise model (GUI teleoperation): directions the task leaves free are sampled uniformly over a
//! region of a few cm (the "true region" recorded in the ground truth); constrained directions get
//! Gaussian noise of `tight_position_m` (2 mm) and `tight_rotation_rad` (1.5°); a rotation the task
//! leaves free is either a full spin about one hand axis (a symmetric grasp/push) or `loose_rotation_rad`
//! (20°) about every axis; symmetric objects are approached from any side (within ±0.7 rad of facing
//! the robot); object poses are randomised; reaching demos occasionally gain an extra intermediate
//! keyframe or lose one (`extra_keyframe_prob`, `missing_keyframe_prob`).
//!
//! Hand frame convention: z = approach (out of the palm), y = finger opening, x = z × y's complement.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::KbError;
use apprentice_contract::clearn::{KbEntry, TaskModel};
use apprentice_contract::constraints::{AxisRelation, Constraint, Gripper, Interval, Role};
use apprentice_contract::demo::{DemoLabel, Demonstration, EffectorState, Keyframe, ObjectState};
use apprentice_contract::pose::{axis_angle, basis, Pose};

/// The paper's four tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PaperTask {
    /// (1) pick a cylinder (side grasp) and drop it in a container.
    PickDrop,
    /// (2) dual-arm: hold a box handle with the left hand, extract a cylinder coaxially with the right.
    Extract,
    /// (3) open a door with the left hand, push a button inside with the right.
    DoorButton,
    /// (4) lift a tray with both hands keeping it level.
    Tray,
}

impl PaperTask {
    pub const ALL: [PaperTask; 4] = [
        PaperTask::PickDrop,
        PaperTask::Extract,
        PaperTask::DoorButton,
        PaperTask::Tray,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PaperTask::PickDrop => "pick-drop",
            PaperTask::Extract => "extract",
            PaperTask::DoorButton => "door-button",
            PaperTask::Tray => "tray",
        }
    }

    pub fn parse(s: &str) -> Result<PaperTask, KbError> {
        PaperTask::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| KbError::UnknownTask {
                name: s.to_string(),
                expected: PaperTask::ALL.map(PaperTask::name).join(", "),
            })
    }

    /// KB entries (`object_type/mode`) its task demo should match, in keyframe order.
    pub fn entries(self) -> Vec<&'static str> {
        match self {
            PaperTask::PickDrop => vec!["cylinder/side-grasp"],
            PaperTask::Extract => vec!["box/handle-grasp", "cylinder/top-grasp"],
            PaperTask::DoorButton => vec!["door/handle-grasp", "button/push"],
            PaperTask::Tray => vec!["tray/two-hand-grasp"],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseModel {
    /// σ of constrained position directions [0.002 m].
    pub tight_position_m: f64,
    /// σ of constrained rotations, per axis [0.026 rad = 1.5°].
    pub tight_rotation_rad: f64,
    /// σ of loosely demonstrated rotations, per axis [0.35 rad = 20°].
    pub loose_rotation_rad: f64,
    /// Object placement: uniform ± this in x and y [0.06 m].
    pub object_position_m: f64,
    /// Object yaw: uniform ± this about the nominal (non-symmetric objects) [0.25 rad].
    pub object_yaw_rad: f64,
    /// Probability that a reaching demo gains an extra intermediate keyframe [0.1].
    pub extra_keyframe_prob: f64,
    /// Probability that a reaching demo loses a non-final keyframe [0.1].
    pub missing_keyframe_prob: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            tight_position_m: 0.002,
            tight_rotation_rad: 0.026,
            loose_rotation_rad: 0.35,
            object_position_m: 0.06,
            object_yaw_rad: 0.25,
            extra_keyframe_prob: 0.1,
            missing_keyframe_prob: 0.1,
        }
    }
}

/// How the hand's orientation varies at a keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationSpec {
    /// Fully constrained.
    Tight,
    /// Free spin about this hand axis (0 = x, 1 = y, 2 = z), the rest constrained.
    Spin(usize),
    /// Loosely demonstrated about every axis: no CAD lock.
    Loose,
}

/// One effector at one keyframe of an entry, in the canonical object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectorSpec {
    pub position: [f64; 3],
    /// Uniform half-widths of the free position directions (0 = constrained).
    pub free_position_m: [f64; 3],
    /// Hand z (approach) and hand x in the object frame (signed basis vectors).
    pub hand_z: [f64; 3],
    pub hand_x: [f64; 3],
    pub rotation: RotationSpec,
    pub gripper: Gripper,
}

impl EffectorSpec {
    pub fn rotation0(&self) -> UnitQuaternion<f64> {
        hand_rotation(Vector3::from(self.hand_z), Vector3::from(self.hand_x))
    }

    /// Ground-truth CAD locks (minimal form: hand z then hand x).
    pub fn locks(&self) -> Vec<(AxisRelation, [i8; 3], [i8; 3])> {
        let q = |v: &[f64; 3]| v.map(|c| c.round() as i8);
        match self.rotation {
            RotationSpec::Tight => vec![
                (AxisRelation::Parallel, [0, 0, 1], q(&self.hand_z)),
                (AxisRelation::Parallel, [1, 0, 0], q(&self.hand_x)),
            ],
            RotationSpec::Spin(a) => {
                let r = self.rotation0() * Vector3::from(basis(a, 1.0));
                vec![(
                    AxisRelation::Parallel,
                    q(&basis(a, 1.0)),
                    q(&[r.x, r.y, r.z]),
                )]
            }
            RotationSpec::Loose => Vec::new(),
        }
    }

    /// The true position region in the canonical object frame.
    pub fn region(&self) -> [Interval; 3] {
        [0, 1, 2].map(|i| Interval {
            lo: self.position[i] - self.free_position_m[i],
            hi: self.position[i] + self.free_position_m[i],
        })
    }
}

/// Ground truth and generating spec of one (object type, mode) entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntrySpec {
    pub object_type: String,
    pub mode: String,
    pub roles: Vec<Role>,
    pub symmetry_axis: Option<[f64; 3]>,
    /// `keyframes[k][slot]`.
    pub keyframes: Vec<Vec<EffectorSpec>>,
}

impl EntrySpec {
    pub fn key(&self) -> String {
        format!("{}/{}", self.object_type, self.mode)
    }

    /// Ground truth: move-in-line into keyframe k for slot s iff both k-1 and k carry CAD locks.
    pub fn line_truth(&self, k: usize, slot: usize) -> bool {
        let has = |k: usize| {
            self.keyframes
                .get(k)
                .and_then(|v| v.get(slot))
                .is_some_and(|e| !e.locks().is_empty())
        };
        k > 0 && has(k - 1) && has(k)
    }
}

fn hand_rotation(z: Vector3<f64>, x: Vector3<f64>) -> UnitQuaternion<f64> {
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn eff(
    position: [f64; 3],
    free: [f64; 3],
    hand_z: [f64; 3],
    hand_x: [f64; 3],
    rotation: RotationSpec,
    gripper: Gripper,
) -> EffectorSpec {
    EffectorSpec {
        position,
        free_position_m: free,
        hand_z,
        hand_x,
        rotation,
        gripper,
    }
}

const Z: [f64; 3] = [0.0, 0.0, 1.0];
const NZ: [f64; 3] = [0.0, 0.0, -1.0];
const X: [f64; 3] = [1.0, 0.0, 0.0];
const NX: [f64; 3] = [-1.0, 0.0, 0.0];
const Y: [f64; 3] = [0.0, 1.0, 0.0];
const NY: [f64; 3] = [0.0, -1.0, 0.0];
const F: f64 = 0.03;

/// The six KB entries the four tasks use.
pub fn entry_specs() -> Vec<EntrySpec> {
    use Gripper::{Closed, Open};
    use RotationSpec::{Loose, Spin, Tight};
    let r = |s: &str| vec![s.to_string()];
    vec![
        EntrySpec {
            object_type: "cylinder".into(),
            mode: "side-grasp".into(),
            roles: r("right"),
            symmetry_axis: Some(Z),
            keyframes: vec![
                vec![eff([0.10, 0.0, 0.0], [F, 0.0, F], NX, Z, Tight, Open)],
                vec![eff([0.0, 0.0, 0.0], [0.0, 0.0, F], NX, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "cylinder".into(),
            mode: "top-grasp".into(),
            roles: r("right"),
            symmetry_axis: Some(Z),
            keyframes: vec![
                vec![eff([0.0, 0.0, 0.17], [0.0, 0.0, F], NZ, X, Spin(2), Open)],
                vec![eff([0.0, 0.0, 0.05], [0.0; 3], NZ, X, Spin(2), Closed)],
            ],
        },
        EntrySpec {
            object_type: "box".into(),
            mode: "handle-grasp".into(),
            roles: r("left"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.0, -0.23, 0.05], [F, F, 0.0], Y, Z, Tight, Open)],
                vec![eff([0.0, -0.12, 0.05], [F, 0.0, 0.0], Y, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "door".into(),
            mode: "handle-grasp".into(),
            roles: r("left"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.16, -0.35, 0.0], [F, F, F], NX, Z, Loose, Open)],
                vec![eff([0.04, -0.35, 0.0], [0.0, 0.0, F], NX, Z, Tight, Closed)],
            ],
        },
        EntrySpec {
            object_type: "button".into(),
            mode: "push".into(),
            roles: r("right"),
            symmetry_axis: None,
            keyframes: vec![
                vec![eff([0.09, 0.0, 0.0], [F, 0.0, 0.0], NX, Z, Spin(2), Open)],
                vec![eff([0.005, 0.0, 0.0], [0.0; 3], NX, Z, Spin(2), Open)],
            ],
        },
        EntrySpec {
            object_type: "tray".into(),
            mode: "two-hand-grasp".into(),
            roles: vec!["left".into(), "right".into()],
            symmetry_axis: None,
            keyframes: vec![
                vec![
                    eff([0.0, 0.31, 0.0], [F, F, 0.0], NY, Z, Tight, Open),
                    eff([0.0, -0.31, 0.0], [F, F, 0.0], Y, Z, Tight, Open),
                ],
                vec![
                    eff([0.0, 0.20, 0.0], [F, 0.0, 0.0], NY, Z, Tight, Closed),
                    eff([0.0, -0.20, 0.0], [F, 0.0, 0.0], Y, Z, Tight, Closed),
                ],
            ],
        },
    ]
}

fn gauss<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    // Box-Muller
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn small_rotation<R: Rng>(rng: &mut R, sigma: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(
        gauss(rng, sigma),
        gauss(rng, sigma),
        gauss(rng, sigma),
    ))
}

/// A relative pose (canonical object frame) drawn from `spec`.
pub fn sample_effector<R: Rng>(spec: &EffectorSpec, noise: &NoiseModel, rng: &mut R) -> Pose {
    let mut p = Vector3::from(spec.position);
    for i in 0..3 {
        let f = spec.free_position_m[i];
        p[i] +=
            if f > 0.0 { rng.gen_range(-f..=f) } else { 0.0 } + gauss(rng, noise.tight_position_m);
    }
    let r0 = spec.rotation0();
    let r = match spec.rotation {
        RotationSpec::Tight => r0 * small_rotation(rng, noise.tight_rotation_rad),
        RotationSpec::Spin(a) => {
            let spin = axis_angle(
                &basis(a, 1.0),
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            r0 * spin * small_rotation(rng, noise.tight_rotation_rad)
        }
        RotationSpec::Loose => r0 * small_rotation(rng, noise.loose_rotation_rad),
    };
    Pose::from_parts(p, r)
}

fn yaw_pose(p: [f64; 3], yaw: f64) -> Pose {
    Pose::from_parts(Vector3::from(p), axis_angle(&Z, yaw))
}

/// A world pose for an object of `ty` near its nominal place, randomised.
fn place_object<R: Rng>(ty: &str, noise: &NoiseModel, rng: &mut R) -> ObjectState {
    let (nominal, yaw0, sym) = match ty {
        "cylinder" => ([0.62, -0.15, 0.86], 0.0, Some(Z)),
        "container" => ([0.60, 0.25, 0.80], 0.0, Some(Z)),
        "box" => ([0.65, 0.05, 0.85], std::f64::consts::PI, None),
        "door" => ([0.85, 0.05, 1.0], std::f64::consts::PI, None),
        "button" => ([0.80, -0.20, 1.05], std::f64::consts::PI, None),
        _ => ([0.60, 0.0, 0.85], 0.0, None), // tray
    };
    let d = noise.object_position_m;
    let pos = [
        nominal[0] + rng.gen_range(-d..=d),
        nominal[1] + rng.gen_range(-d..=d),
        nominal[2],
    ];
    let yaw = if sym.is_some() {
        rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)
    } else {
        yaw0 + rng.gen_range(-noise.object_yaw_rad..=noise.object_yaw_rad)
    };
    ObjectState {
        object_type: ty.to_string(),
        pose: yaw_pose(pos, yaw),
        symmetry_axis: sym,
    }
}

/// The canonical frame a demonstrator uses for `obj`: for a symmetric object, rotated about its axis so
/// that canonical +x points roughly toward the robot.
fn demo_frame<R: Rng>(obj: &ObjectState, rng: &mut R) -> Pose {
    if obj.symmetry_axis.is_some() {
        let psi = std::f64::consts::PI + rng.gen_range(-0.7..0.7);
        Pose::from_parts(obj.pose.translation(), axis_angle(&Z, psi))
    } else {
        obj.pose
    }
}

fn rest(role: &str) -> EffectorState {
    let y = if role == "left" { 0.3 } else { -0.3 };
    EffectorState {
        pose: Pose::from_parts(
            Vector3::new(0.3, y, 1.0),
            hand_rotation(Vector3::x(), Vector3::z()),
        ),
        gripper: Gripper::Open,
    }
}

fn interpolate(a: &Pose, b: &Pose) -> Pose {
    let p = (a.translation() + b.translation()) * 0.5;
    Pose::from_parts(p, a.rotation().slerp(&b.rotation(), 0.5))
}

/// `n` reaching demos for `spec`, keyframes `utime0 + 2 s · index`.
pub fn generate_entry_demos<R: Rng>(
    spec: &EntrySpec,
    n: usize,
    noise: &NoiseModel,
    rng: &mut R,
    utime0: i64,
) -> Vec<Demonstration> {
    let mut out = Vec::with_capacity(n);
    for d in 0..n {
        let obj = place_object(&spec.object_type, noise, rng);
        let frame = demo_frame(&obj, rng);
        let mut kfs: Vec<BTreeMap<Role, EffectorState>> = spec
            .keyframes
            .iter()
            .map(|slots| {
                spec.roles
                    .iter()
                    .zip(slots)
                    .map(|(role, es)| {
                        let rel = sample_effector(es, noise, rng);
                        (
                            role.clone(),
                            EffectorState {
                                pose: frame.compose(&rel),
                                gripper: es.gripper,
                            },
                        )
                    })
                    .collect()
            })
            .collect();
        if kfs.len() >= 2 && rng.gen::<f64>() < noise.extra_keyframe_prob {
            let j = rng.gen_range(0..kfs.len() - 1);
            let mid: BTreeMap<Role, EffectorState> = kfs[j]
                .iter()
                .filter_map(|(r, a)| {
                    kfs[j + 1].get(r).map(|b| {
                        (
                            r.clone(),
                            EffectorState {
                                pose: interpolate(&a.pose, &b.pose),
                                gripper: a.gripper,
                            },
                        )
                    })
                })
                .collect();
            kfs.insert(j + 1, mid);
        } else if kfs.len() >= 2 && rng.gen::<f64>() < noise.missing_keyframe_prob {
            let j = rng.gen_range(0..kfs.len() - 1);
            kfs.remove(j);
        }
        let mut objects = BTreeMap::new();
        objects.insert(spec.object_type.clone(), obj);
        let keyframes = kfs
            .into_iter()
            .enumerate()
            .map(|(i, effectors)| Keyframe {
                utime: utime0 + 2_000_000 * i as i64,
                effectors,
                objects: objects.clone(),
            })
            .collect();
        out.push(Demonstration {
            id: format!("{}__{}__{d:03}", spec.object_type, spec.mode),
            label: Some(DemoLabel {
                object_type: spec.object_type.clone(),
                mode: spec.mode.clone(),
                object: spec.object_type.clone(),
                roles: spec.roles.clone(),
            }),
            task: None,
            keyframes,
        });
    }
    out
}

/// Records keyframes of a task demo; held objects move with the hand.
struct Recorder {
    hands: BTreeMap<Role, EffectorState>,
    objects: BTreeMap<String, ObjectState>,
    held: BTreeMap<Role, (String, Pose)>,
    keyframes: Vec<Keyframe>,
    utime: i64,
}

impl Recorder {
    fn new(roles: &[&str], objects: BTreeMap<String, ObjectState>, utime: i64) -> Recorder {
        let hands = roles.iter().map(|r| (r.to_string(), rest(r))).collect();
        let mut rec = Recorder {
            hands,
            objects,
            held: BTreeMap::new(),
            keyframes: Vec::new(),
            utime,
        };
        rec.snap();
        rec
    }

    fn snap(&mut self) {
        self.keyframes.push(Keyframe {
            utime: self.utime,
            effectors: self.hands.clone(),
            objects: self.objects.clone(),
        });
        self.utime += 2_000_000;
    }

    fn set(&mut self, role: &str, pose: Pose, gripper: Gripper) {
        let was_closed = self
            .hands
            .get(role)
            .is_some_and(|h| h.gripper == Gripper::Closed);
        self.hands
            .insert(role.to_string(), EffectorState { pose, gripper });
        if let Some((name, off)) = self.held.get(role) {
            if let Some(o) = self.objects.get_mut(name) {
                o.pose = pose.compose(off);
            }
        }
        if gripper == Gripper::Closed && !was_closed {
            // grasp the nearest object within 5 cm of the hand
            let near = self
                .objects
                .iter()
                .map(|(n, o)| {
                    (
                        n.clone(),
                        (o.pose.translation() - pose.translation()).norm(),
                        o.pose,
                    )
                })
                .filter(|(_, d, _)| *d < 0.05)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((name, _, opose)) = near {
                self.held
                    .insert(role.to_string(), (name, pose.relative(&opose)));
            }
        }
    }

    fn release(&mut self, role: &str) -> Option<String> {
        if let Some(h) = self.hands.get_mut(role) {
            h.gripper = Gripper::Open;
        }
        self.held.remove(role).map(|(n, _)| n)
    }

    fn pose(&self, role: &str) -> Pose {
        self.hands.get(role).map_or(Pose::IDENTITY, |h| h.pose)
    }

    /// Moves `role` by a world displacement keeping (nearly) its orientation.
    fn translate<R: Rng>(&mut self, role: &str, d: Vector3<f64>, noise: &NoiseModel, rng: &mut R) {
        let p = self.pose(role);
        let jitter = Vector3::new(
            gauss(rng, noise.tight_position_m),
            gauss(rng, noise.tight_position_m),
            0.0,
        );
        let r = p.rotation() * small_rotation(rng, noise.tight_rotation_rad * 0.5);
        let g = self.hands.get(role).map_or(Gripper::Open, |h| h.gripper);
        self.set(role, Pose::from_parts(p.translation() + d + jitter, r), g);
    }

    fn reach<R: Rng>(
        &mut self,
        role: &str,
        frame: &Pose,
        spec: &EffectorSpec,
        noise: &NoiseModel,
        rng: &mut R,
    ) {
        let rel = sample_effector(spec, noise, rng);
        self.set(role, frame.compose(&rel), spec.gripper);
    }
}

fn spec_of<'a>(specs: &'a [EntrySpec], key: &str) -> Option<&'a EntrySpec> {
    specs.iter().find(|s| s.key() == key)
}

fn eff_spec<'a>(
    specs: &'a [EntrySpec],
    key: &str,
    k: usize,
    slot: usize,
) -> Result<&'a EffectorSpec, KbError> {
    spec_of(specs, key)
        .and_then(|s| s.keyframes.get(k))
        .and_then(|v| v.get(slot))
        .ok_or_else(|| KbError::UnknownTask {
            name: key.to_string(),
            expected: "a known entry".into(),
        })
}

/// One demonstration of `task`.
pub fn generate_task_demo<R: Rng>(
    task: PaperTask,
    index: usize,
    noise: &NoiseModel,
    rng: &mut R,
    utime0: i64,
) -> Result<Demonstration, KbError> {
    let specs = entry_specs();
    let mut objects = BTreeMap::new();
    let rec = match task {
        PaperTask::PickDrop => {
            let cyl = place_object("cylinder", noise, rng);
            let cont = place_object("container", noise, rng);
            let frame = demo_frame(&cyl, rng);
            let cont_pos = cont.pose.translation();
            objects.insert("cylinder".to_string(), cyl);
            objects.insert("container".to_string(), cont);
            let mut rec = Recorder::new(&["right"], objects, utime0);
            for k in 0..2 {
                rec.reach(
                    "right",
                    &frame,
                    eff_spec(&specs, "cylinder/side-grasp", k, 0)?,
                    noise,
                    rng,
                );
                rec.snap();
            }
            let lift = 0.15 + rng.gen_range(-0.03..0.03);
            rec.translate("right", Vector3::new(0.0, 0.0, lift), noise, rng);
            rec.snap();
            let here = rec.pose("right").translation();
            let over = Vector3::new(
                cont_pos.x,
                cont_pos.y,
                here.z + 0.08 + rng.gen_range(-0.02..0.02),
            );
            rec.translate("right", over - here, noise, rng);
            rec.snap();
            let released = rec.release("right");
            rec.snap();
            if let Some(name) = released {
                if let Some(o) = rec.objects.get_mut(&name) {
                    o.pose = Pose::from_parts(
                        cont_pos + Vector3::new(0.0, 0.0, 0.07),
                        o.pose.rotation(),
                    );
                }
            }
            rec
        }
        PaperTask::Extract => {
            let bx = place_object("box", noise, rng);
            let cyl_pose = bx.pose.compose(&Pose::from_parts(
                Vector3::new(0.0, 0.0, 0.02),
                axis_angle(
                    &Z,
                    rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
                ),
            ));
            let cyl = ObjectState {
                object_type: "cylinder".into(),
                pose: cyl_pose,
                symmetry_axis: Some(Z),
            };
            let cyl_frame = demo_frame(&cyl, rng);
            let box_frame = bx.pose;
            objects.insert("box".to_string(), bx);
            objects.insert("cylinder".to_string(), cyl);
            let mut rec = Recorder::new(&["left", "right"], objects, utime0);
            for k in 0..2 {
                rec.reach(
                    "left",
                    &box_frame,
                    eff_spec(&specs, "box/handle-grasp", k, 0)?,
                    noise,
                    rng,
                );
                rec.snap();
            }
            for k in 0..2 {
                rec.reach(
                    "right",
                    &cyl_frame,
                    eff_spec(&specs, "cylinder/top-grasp", k, 0)?,
                    noise,
                    rng,
                );
                rec.snap();
            }
            let up = 0.20 + rng.gen_range(-0.02..0.02);
            rec.translate("right", Vector3::new(0.0, 0.0, up), noise, rng);
            rec.snap();
            rec
        }
        PaperTask::DoorButton => {
            let door = place_object("door", noise, rng);
            let door_frame = door.pose;
            let button = ObjectState {
                object_type: "button".into(),
                pose: door_frame.compose(&Pose::from_parts(
                    Vector3::new(-0.15, -0.15, -0.05),
                    UnitQuaternion::identity(),
                )),
                symmetry_axis: None,
            };
            let button_frame = button.pose;
            objects.insert("door".to_string(), door);
            objects.insert("button".to_string(), button);
            let mut rec = Recorder::new(&["left", "right"], objects, utime0);
            for k in 0..2 {
                rec.reach(
                    "left",
                    &door_frame,
                    eff_spec(&specs, "door/handle-grasp", k, 0)?,
                    noise,
                    rng,
                );
                rec.snap();
            }
            // pull the door open about its hinge (the door frame's z axis through its origin)
            for angle in [0.6, 1.2] {
                let step = angle * 0.5 + rng.gen_range(-0.05..0.05);
                let hinge = Pose::from_parts(
                    rec.objects
                        .get("door")
                        .map_or(Vector3::zeros(), |d| d.pose.translation()),
                    UnitQuaternion::identity(),
                );
                let rot = Pose::from_parts(Vector3::zeros(), axis_angle(&Z, step));
                let about = hinge.compose(&rot).compose(&hinge.inverse());
                let hand = about.compose(&rec.pose("left"));
                rec.set("left", hand, Gripper::Closed);
                rec.snap();
            }
            for k in 0..2 {
                rec.reach(
                    "right",
                    &button_frame,
                    eff_spec(&specs, "button/push", k, 0)?,
                    noise,
                    rng,
                );
                rec.snap();
            }
            rec
        }
        PaperTask::Tray => {
            let tray = place_object("tray", noise, rng);
            let frame = tray.pose;
            objects.insert("tray".to_string(), tray);
            let mut rec = Recorder::new(&["left", "right"], objects, utime0);
            for k in 0..2 {
                for (slot, role) in ["left", "right"].into_iter().enumerate() {
                    rec.reach(
                        role,
                        &frame,
                        eff_spec(&specs, "tray/two-hand-grasp", k, slot)?,
                        noise,
                        rng,
                    );
                }
                rec.snap();
            }
            let up = Vector3::new(0.0, 0.0, 0.15 + rng.gen_range(-0.03..0.03));
            rec.translate("left", up, noise, rng);
            rec.translate("right", up, noise, rng);
            rec.snap();
            rec
        }
    };
    Ok(Demonstration {
        id: format!("{}__{index:03}", task.name()),
        label: None,
        task: Some(task.name().to_string()),
        keyframes: rec.keyframes,
    })
}

/// Expected match of a task demo window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchTruth {
    pub entry: String,
    pub roles: Vec<Role>,
    pub first_keyframe: usize,
    pub last_keyframe: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskTruth {
    pub task: String,
    pub matches: Vec<MatchTruth>,
    /// (demo keyframe, role) of every segment that must be a move-in-line.
    pub move_in_line: Vec<(usize, Role)>,
}

impl PaperTask {
    pub fn truth(self) -> TaskTruth {
        let m = |entry: &str, roles: &[&str], first: usize| MatchTruth {
            entry: entry.into(),
            roles: roles.iter().map(|r| r.to_string()).collect(),
            first_keyframe: first,
            last_keyframe: first + 1,
        };
        let l = |k: usize, r: &str| (k, r.to_string());
        let (matches, move_in_line) = match self {
            PaperTask::PickDrop => (
                vec![m("cylinder/side-grasp", &["right"], 1)],
                vec![l(2, "right"), l(3, "right")],
            ),
            PaperTask::Extract => (
                vec![
                    m("box/handle-grasp", &["left"], 1),
                    m("cylinder/top-grasp", &["right"], 3),
                ],
                vec![l(2, "left"), l(4, "right"), l(5, "right")],
            ),
            PaperTask::DoorButton => (
                vec![
                    m("door/handle-grasp", &["left"], 1),
                    m("button/push", &["right"], 5),
                ],
                vec![l(6, "right")],
            ),
            PaperTask::Tray => (
                vec![m("tray/two-hand-grasp", &["left", "right"], 1)],
                vec![l(2, "left"), l(2, "right"), l(3, "left"), l(3, "right")],
            ),
        };
        TaskTruth {
            task: self.name().into(),
            matches,
            move_in_line,
        }
    }
}

/// Everything `apprentice demos generate` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub seed: u64,
    pub noise: NoiseModel,
    pub entries: Vec<EntrySpec>,
    pub tasks: Vec<TaskTruth>,
}

/// Per-keyframe comparison of a learned entry with its spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntryScore {
    pub entry: String,
    pub keyframe_count_ok: bool,
    /// Effector-keyframes whose learned CAD lock set equals the truth / total.
    pub locks_ok: usize,
    /// Effector-keyframes with the right TSR-vs-pose-target decision.
    pub tsr_decision_ok: usize,
    /// Position dimensions (3 per effector-keyframe) whose learned bounds contain the true interval.
    pub region_dims_contained: usize,
    pub region_dims_total: usize,
    /// Sum over free dimensions of learned width / true width, and their count.
    pub free_width_ratio_sum: f64,
    pub free_dims: usize,
    /// Move-in-line decisions that match the truth.
    pub line_ok: usize,
    pub total: usize,
    pub problems: Vec<String>,
}

impl EntryScore {
    /// Structure right: keyframe count, every CAD lock set, TSR-vs-pose decision and move-in-line.
    pub fn structure_ok(&self) -> bool {
        self.keyframe_count_ok
            && self.locks_ok == self.total
            && self.tsr_decision_ok == self.total
            && self.line_ok == self.total
    }
}

/// Position constraint's box (absolute, goal frame) of a learned effector.
fn learned_box(c: &[Constraint]) -> Option<[Interval; 3]> {
    c.iter().find_map(|c| match c {
        Constraint::Tsr(t) => {
            let o = t.origin.translation();
            Some([0, 1, 2].map(|i| Interval {
                lo: o[i] + t.position_bounds_m[i].lo,
                hi: o[i] + t.position_bounds_m[i].hi,
            }))
        }
        Constraint::PoseTarget(p) => {
            let o = p.pose.translation();
            let r = p.position_tolerance_m;
            Some([0, 1, 2].map(|i| Interval {
                lo: o[i] - r,
                hi: o[i] + r,
            }))
        }
        Constraint::AxisLock(_) => None,
    })
}

pub fn score_entry(entry: &KbEntry, spec: &EntrySpec) -> EntryScore {
    let mut s = EntryScore {
        entry: spec.key(),
        keyframe_count_ok: entry.keyframes.len() == spec.keyframes.len(),
        locks_ok: 0,
        tsr_decision_ok: 0,
        region_dims_contained: 0,
        region_dims_total: 0,
        free_width_ratio_sum: 0.0,
        free_dims: 0,
        line_ok: 0,
        total: spec.keyframes.iter().map(Vec::len).sum(),
        problems: Vec::new(),
    };
    for (k, slots) in spec.keyframes.iter().enumerate() {
        for (slot, es) in slots.iter().enumerate() {
            let Some(le) = entry.keyframes.get(k).and_then(|kf| kf.effectors.get(slot)) else {
                s.problems
                    .push(format!("keyframe {k} slot {slot}: missing"));
                continue;
            };
            let mut want = es.locks();
            want.sort();
            let mut got: Vec<_> = le
                .constraints
                .iter()
                .filter_map(|c| {
                    if let Constraint::AxisLock(a) = c {
                        Some(a.key())
                    } else {
                        None
                    }
                })
                .collect();
            got.sort();
            if want == got {
                s.locks_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: locks {got:?}, truth {want:?}"
                ));
            }
            let want_tsr = es.free_position_m.iter().any(|f| *f > 0.0);
            let got_tsr = le
                .constraints
                .iter()
                .any(|c| matches!(c, Constraint::Tsr(_)));
            if want_tsr == got_tsr {
                s.tsr_decision_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: tsr {got_tsr}, truth {want_tsr}"
                ));
            }
            let truth = es.region();
            s.region_dims_total += 3;
            if let Some(b) = learned_box(&le.constraints) {
                for i in 0..3 {
                    if b[i].contains(&truth[i]) {
                        s.region_dims_contained += 1;
                    } else {
                        s.problems.push(format!(
                            "keyframe {k} slot {slot} axis {i}: [{:.3}, {:.3}] misses truth [{:.3}, {:.3}]",
                            b[i].lo, b[i].hi, truth[i].lo, truth[i].hi
                        ));
                    }
                    if es.free_position_m[i] > 0.0 {
                        s.free_dims += 1;
                        s.free_width_ratio_sum += (b[i].hi - b[i].lo) / (truth[i].hi - truth[i].lo);
                    }
                }
            }
            let want_line = spec.line_truth(k, slot);
            if want_line == le.move_in_line.is_some() {
                s.line_ok += 1;
            } else {
                s.problems.push(format!(
                    "keyframe {k} slot {slot}: move-in-line {}, truth {want_line}",
                    !want_line
                ));
            }
        }
    }
    s
}

/// Comparison of a learned task model with its truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskScore {
    pub task: String,
    pub matches_ok: bool,
    pub lines_ok: bool,
    pub problems: Vec<String>,
}

pub fn score_task(model: &TaskModel, truth: &TaskTruth) -> TaskScore {
    let got: Vec<MatchTruth> = model
        .matches
        .iter()
        .map(|m| MatchTruth {
            entry: m.entry.clone(),
            roles: m.roles.clone(),
            first_keyframe: m.first_keyframe,
            last_keyframe: m.last_keyframe,
        })
        .collect();
    let mut lines = model.move_in_line_steps();
    lines.sort();
    let mut want_lines = truth.move_in_line.clone();
    want_lines.sort();
    let mut problems = Vec::new();
    if got != truth.matches {
        problems.push(format!("matches {got:?}, truth {:?}", truth.matches));
    }
    if lines != want_lines {
        problems.push(format!("move-in-line {lines:?}, truth {want_lines:?}"));
    }
    TaskScore {
        task: truth.task.clone(),
        matches_ok: got == truth.matches,
        lines_ok: lines == want_lines,
        problems,
    }
}

/// Output of [`generate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    /// Reaching demos of all six entries, `(object_type/mode, demos)`.
    pub entry_demos: Vec<(String, Vec<Demonstration>)>,
    pub task_demos: Vec<Demonstration>,
    pub truth: GroundTruth,
}

/// `n` reaching demos for each of the six KB entries and `task_demos` demos of each task in `tasks`,
/// all drawn from one ChaCha8 stream seeded with `seed`; keyframe times start at `utime0`.
pub fn generate(
    tasks: &[PaperTask],
    n: usize,
    task_demos: usize,
    seed: u64,
    noise: &NoiseModel,
    utime0: i64,
) -> Result<Generated, KbError> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let specs = entry_specs();
    let entry_demos = specs
        .iter()
        .map(|s| (s.key(), generate_entry_demos(s, n, noise, &mut rng, utime0)))
        .collect();
    let mut demos = Vec::new();
    for &t in tasks {
        for i in 0..task_demos {
            demos.push(generate_task_demo(t, i, noise, &mut rng, utime0)?);
        }
    }
    Ok(Generated {
        entry_demos,
        task_demos: demos,
        truth: GroundTruth {
            seed,
            noise: noise.clone(),
            entries: specs,
            tasks: tasks.iter().map(|t| t.truth()).collect(),
        },
    })
}
