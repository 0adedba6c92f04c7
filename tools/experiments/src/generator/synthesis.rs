//! Synthetic teleoperation-like keyframe demonstrations of the paper's four tasks, drawn from
//! the specs of [`super::specs`].
//!
//! Noise model (GUI teleoperation): directions the task leaves free are sampled uniformly over a
//! region of a few cm (the "true region" recorded in the ground truth); constrained directions get
//! Gaussian noise of `tight_position_m` (2 mm) and `tight_rotation_rad` (1.5°); a rotation the task
//! leaves free is either a full spin about one hand axis (a symmetric grasp/push) or `loose_rotation_rad`
//! (20°) about every axis; symmetric objects are approached from any side (within ±0.7 rad of facing
//! the robot); object poses are randomised; reaching demos occasionally gain an extra intermediate
//! keyframe or lose one (`extra_keyframe_prob`, `missing_keyframe_prob`).

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::specs::{
    entry_specs, hand_rotation, EffectorSpec, EntrySpec, PaperTask, RotationSpec, TaskTruth, Z,
};
use crate::ExperimentError;
use apprentice_contract::constraints::{Gripper, Role};
use apprentice_contract::demo::{DemoLabel, Demonstration, EffectorState, Keyframe, ObjectState};
use apprentice_contract::pose::{axis_angle, basis, Pose};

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
        "door" => ([0.85, 0.60, 1.0], std::f64::consts::PI, None),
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

fn eff_spec<'a>(
    specs: &'a [EntrySpec],
    key: &str,
    k: usize,
    slot: usize,
) -> Result<&'a EffectorSpec, ExperimentError> {
    specs
        .iter()
        .find(|s| s.key() == key)
        .and_then(|s| s.keyframes.get(k))
        .and_then(|v| v.get(slot))
        .ok_or_else(|| ExperimentError::UnknownSpec {
            entry: key.to_string(),
            keyframe: k,
            slot,
        })
}

/// One demonstration of `task`.
pub fn generate_task_demo<R: Rng>(
    task: PaperTask,
    index: usize,
    noise: &NoiseModel,
    rng: &mut R,
    utime0: i64,
) -> Result<Demonstration, ExperimentError> {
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
                    Vector3::new(-0.15, 0.30, -0.05),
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
            // pull the door open about its hinge (the door frame's -z axis through its origin:
            // hinged on its left, it opens towards the robot turning clockwise seen from above)
            for angle in [-0.6, -1.2] {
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

/// Everything `apprentice demos generate` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub seed: u64,
    pub noise: NoiseModel,
    pub entries: Vec<EntrySpec>,
    pub tasks: Vec<TaskTruth>,
}

/// Output of [`generate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    /// Reaching demos of all six entries, `(object_type/mode, demos)`.
    pub entry_demos: Vec<(String, Vec<Demonstration>)>,
    pub task_demos: Vec<Demonstration>,
    pub truth: GroundTruth,
}

impl Generated {
    /// Writes the `apprentice demos generate` layout under `out`: `kb/<object>__<mode>/<id>.json`
    /// per reaching demo, `tasks/<id>.json` per task demo and `ground_truth.json` (pretty JSON,
    /// one file each, newline-terminated).
    pub fn write(&self, out: &Path) -> Result<(), ExperimentError> {
        for (key, demos) in &self.entry_demos {
            let dir = out.join("kb").join(key.replace('/', "__"));
            for d in demos {
                write_json(&dir.join(format!("{}.json", d.id)), d)?;
            }
        }
        for d in &self.task_demos {
            write_json(&out.join("tasks").join(format!("{}.json", d.id)), d)?;
        }
        write_json(&out.join("ground_truth.json"), &self.truth)
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ExperimentError> {
    let io = |e: std::io::Error| ExperimentError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|e| ExperimentError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    std::fs::write(path, text + "\n").map_err(io)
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
) -> Result<Generated, ExperimentError> {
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
