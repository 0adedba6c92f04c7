//! Teach mode: recording a keyframe demonstration from the page, as the C-LEARN operator did in
//! Director. The operator moves a hand (a teach move: a short plan from the measured state to
//! the hand moved by a displacement and a rotation, previewed and approved like any plan, run by
//! the executor), marks keyframes (every end effector's pose in the canonical hand frame with the
//! gripper state the operator gives, and every perceived object's pose), names the object, its
//! type and the mode (or the task), and sends the demonstration to the KB (`KB_DEMO`, the same
//! message `apprentice kb remote submit` sends).
//!
//! The grippers are actuated as the sequencer does it: a GRIPPER_REQUEST to the executor, the only
//! sender of GRIPPER_COMMAND, which refuses while stopped or paused. The Open / Close buttons ask
//! for one directly; a keyframe marked with a gripper state the hand is not in asks for that
//! state right after the keyframe is recorded (the keyframe is the pose where the grip happens,
//! as a demonstration's keyframes are). The state a hand is in is the last GRIPPER_COMMAND the
//! executor forwarded for it (open until one is seen: the simulator and the robot start open).
//!
//! The keyframes are kept here, in the console, until they are sent or cleared: a page that
//! reloads finds them again (`TEACH` envelope).
use apprentice_contract::{
    Balance, DemoLabel, Demonstration, EffectorMap, EffectorRequest, EffectorState, Gripper,
    Keyframe, ObjectState, PlanRequest, Pose, Quat, SolverOptions,
};
use apprentice_lcmtypes::apprentice::{gripper_command_t, object_poses_t};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// Largest teach move, m per axis.
pub const MAX_MOVE_M: f64 = 0.25;
/// Largest teach turn, rad (the norm of the rotation vector).
pub const MAX_TURN_RAD: f64 = 1.0;
/// Tool speed of a teach move (m/s) and its shortest duration (s), as the sequencer's nudges.
pub const TOOL_SPEED_MPS: f64 = 0.15;
pub const MIN_DURATION_S: f64 = 1.5;
/// Most keyframes one demonstration may have (the KB refuses larger learns anyway).
pub const MAX_KEYFRAMES: usize = 64;
/// Gripper requests kept for the page (it matches the executor's refusals by request id).
pub const KEPT_GRIP_REQUESTS: usize = 8;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TeachError {
    #[error("no robot state received yet on EST_ROBOT_STATE")]
    NoRobotState,
    #[error("no object poses received yet on OBJECT_POSES (is perception running?)")]
    NoObjects,
    #[error("robot state: {0}")]
    BadState(String),
    #[error("no end effector named {0:?} (this robot has {1})")]
    UnknownEffector(String, String),
    #[error("move: {0}")]
    BadMove(String),
    #[error("no keyframes marked yet")]
    NoKeyframes,
    #[error("at most {MAX_KEYFRAMES} keyframes per demonstration")]
    TooManyKeyframes,
    #[error("gripper of {role:?}: {value:?} is neither open nor closed")]
    BadGripper { role: String, value: String },
    #[error("demonstration: {0}")]
    BadDemo(String),
}

/// What the page names when it sends the demo: an entry demo (object, type, mode, the effectors
/// that take part) or a task demo (the task's name); the object types of the scene's objects
/// (default: the instance name) and symmetry axes.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoSpec {
    pub id: String,
    #[serde(default)]
    pub label: Option<DemoLabel>,
    #[serde(default)]
    pub task: Option<String>,
    /// The roles a task demo keeps (default every role; an entry demo keeps its label's).
    #[serde(default)]
    pub roles: Option<Vec<String>>,
    /// Per perceived object: its type and symmetry axis (object frame).
    #[serde(default)]
    pub objects: BTreeMap<String, ObjectInfo>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObjectInfo {
    pub object_type: String,
    #[serde(default)]
    pub symmetry_axis: Option<[f64; 3]>,
}

/// A marked keyframe before the object types are named.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Marked {
    pub utime: i64,
    pub effectors: BTreeMap<String, EffectorState>,
    pub objects: BTreeMap<String, Pose>,
}

/// A gripper request the console sent (GRIPPER_REQUEST).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GripRequest {
    pub request_id: String,
    pub role: String,
    /// The end effector's name in the robot config (what the executor and the driver read).
    pub effector: String,
    pub close: bool,
}

/// The teach session of one console.
pub struct Teacher {
    robot: Robot,
    map: EffectorMap,
    state: Option<robot_state_t>,
    objects: Option<object_poses_t>,
    keyframes: Vec<Marked>,
    /// Per role: the state of the last GRIPPER_COMMAND the executor forwarded.
    grippers: BTreeMap<String, Gripper>,
    requests: VecDeque<GripRequest>,
}

impl Teacher {
    pub fn new(robot: Robot) -> Teacher {
        let map = apprentice_robot::effector_map(&robot);
        Teacher {
            robot,
            map,
            state: None,
            objects: None,
            keyframes: Vec::new(),
            grippers: BTreeMap::new(),
            requests: VecDeque::new(),
        }
    }

    /// A GRIPPER_COMMAND on the bus (the executor forwarded a request, the console's or the
    /// sequencer's): the hand is in that state from now on. Another robot's effector is ignored.
    pub fn on_gripper_command(&mut self, c: &gripper_command_t) {
        if let Ok((_, role)) = self.gripper_target(&c.effector) {
            let g = if c.close {
                Gripper::Closed
            } else {
                Gripper::Open
            };
            self.grippers.insert(role, g);
        }
    }

    /// Every role's gripper as the executor last commanded it (open until a command is seen).
    pub fn grippers(&self) -> BTreeMap<String, Gripper> {
        self.map
            .effectors
            .keys()
            .map(|r| {
                (
                    r.clone(),
                    self.grippers.get(r).copied().unwrap_or(Gripper::Open),
                )
            })
            .collect()
    }

    /// The gripper requests sent, oldest first (at most [`KEPT_GRIP_REQUESTS`]).
    pub fn grip_requests(&self) -> impl Iterator<Item = &GripRequest> {
        self.requests.iter()
    }

    /// The end effector a gripper request names (its name in the robot config) and its role,
    /// for a role or an end-effector name.
    pub fn gripper_target(&self, name: &str) -> Result<(String, String), TeachError> {
        let (effector, frame) = self.effector(name)?;
        let role = self
            .map
            .effectors
            .iter()
            .find(|(_, b)| b.frame == frame)
            .map(|(r, _)| r.clone())
            .ok_or_else(|| {
                TeachError::UnknownEffector(
                    name.into(),
                    self.roles().into_keys().collect::<Vec<_>>().join(", "),
                )
            })?;
        Ok((effector, role))
    }

    /// Remember a gripper request sent with `request_id`.
    pub fn sent_grip(&mut self, request_id: &str, role: &str, effector: &str, close: bool) {
        self.requests.push_back(GripRequest {
            request_id: request_id.into(),
            role: role.into(),
            effector: effector.into(),
            close,
        });
        while self.requests.len() > KEPT_GRIP_REQUESTS {
            self.requests.pop_front();
        }
    }

    /// The grips a keyframe marked with `grippers` asks for: (role, end effector, close) for every
    /// role whose given state is not the state it is in. Call after [`Self::mark`] accepted them.
    pub fn grip_changes(&self, grippers: &BTreeMap<String, String>) -> Vec<(String, String, bool)> {
        let now = self.grippers();
        grippers
            .iter()
            .filter_map(|(role, v)| {
                let want = if v == "closed" {
                    Gripper::Closed
                } else {
                    Gripper::Open
                };
                if now.get(role) == Some(&want) {
                    return None;
                }
                let (effector, role) = self.gripper_target(role).ok()?;
                Some((role, effector, want == Gripper::Closed))
            })
            .collect()
    }

    pub fn on_state(&mut self, s: robot_state_t) {
        self.state = Some(s);
    }

    pub fn on_objects(&mut self, o: object_poses_t) {
        self.objects = Some(o);
    }

    pub fn keyframes(&self) -> &[Marked] {
        &self.keyframes
    }

    /// The roles (`left`, `right`) and the end-effector frame playing each.
    pub fn roles(&self) -> BTreeMap<String, String> {
        self.map
            .effectors
            .iter()
            .map(|(r, b)| (r.clone(), b.frame.clone()))
            .collect()
    }

    /// The measured configuration (model order, clamped to the limits: the state is f32 on the
    /// wire) and the FK of every frame.
    fn measured(&self) -> Result<(Vec<f64>, apprentice_robot::KinematicState), TeachError> {
        let s = self.state.as_ref().ok_or(TeachError::NoRobotState)?;
        let m = &self.robot.model;
        let mut q = self.robot.nominal.clone();
        m.set_named(&mut q, &s.joint_name, &s.joint_position)
            .map_err(|e| TeachError::BadState(format!("joint {} is {}", e.name, e.value)))?;
        let (t, r) = (&s.pose.translation, &s.pose.rotation);
        if m.floating_base().is_some() {
            Quat {
                w: r.w,
                x: r.x,
                y: r.y,
                z: r.z,
            }
            .checked()
            .map_err(|e| TeachError::BadState(format!("base rotation: {e}")))?;
        }
        m.set_floating_base(&mut q, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
            .map_err(|e| TeachError::BadState(format!("base {} is {}", e.name, e.value)))?;
        for (v, (lo, hi)) in q
            .iter_mut()
            .zip(m.lower_limits().iter().zip(m.upper_limits()))
        {
            *v = v.clamp(*lo, *hi);
        }
        let mut fk = m.new_state();
        m.forward_kinematics(&q, &mut fk)
            .map_err(|e| TeachError::BadState(e.to_string()))?;
        Ok((q, fk))
    }

    fn frame_pose(
        &self,
        fk: &apprentice_robot::KinematicState,
        frame: &str,
    ) -> Result<Pose, TeachError> {
        let id = self
            .robot
            .model
            .frame_id(frame)
            .ok_or_else(|| TeachError::BadState(format!("no frame {frame}")))?;
        let iso = fk
            .pose(id)
            .map_err(|e| TeachError::BadState(e.to_string()))?
            .to_isometry();
        Ok(Pose::from_parts(iso.translation.vector, iso.rotation))
    }

    /// The end effector `name` (its name in the robot TOML, or a role) and its tool frame.
    fn effector(&self, name: &str) -> Result<(String, String), TeachError> {
        let all = || {
            self.robot
                .end_effectors
                .iter()
                .map(|e| e.name.clone())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let e = self
            .robot
            .end_effectors
            .iter()
            .find(|e| e.name == name)
            .or_else(|| {
                self.map
                    .effectors
                    .get(name)
                    .and_then(|b| self.robot.end_effector_at(&b.frame))
            })
            .ok_or_else(|| TeachError::UnknownEffector(name.into(), all()))?;
        let frame = self
            .robot
            .model
            .frames()
            .get(e.frame.index())
            .map(|f| f.name.clone())
            .ok_or_else(|| TeachError::UnknownEffector(name.into(), all()))?;
        Ok((e.name.clone(), frame))
    }

    /// A teach move: effector `name` moved by `displacement` (m) and turned by the rotation
    /// vector `rotation` (rad, about its tool point), both in the base frame or in the hand's tool
    /// frame as it stands, from the measured state; every other joint group held (the other arms,
    /// the grippers, a torso), or with `shared` the joints the hand's chain shares with the others
    /// free too (a torso: the other hands turn with it, their arms still held), which a reach
    /// across the body needs. The planner's answer is previewed and approved like any plan.
    pub fn move_request(
        &self,
        name: &str,
        displacement: [f64; 3],
        rotation: [f64; 3],
        tool_frame: bool,
        shared: bool,
    ) -> Result<PlanRequest, TeachError> {
        if let Some(d) = displacement
            .iter()
            .find(|d| !d.is_finite() || d.abs() > MAX_MOVE_M)
        {
            return Err(TeachError::BadMove(format!(
                "displacement {d} m: each axis finite and at most {MAX_MOVE_M} m"
            )));
        }
        let w = Vector3::from(rotation);
        if !w.iter().all(|v| v.is_finite()) || w.norm() > MAX_TURN_RAD {
            return Err(TeachError::BadMove(format!(
                "rotation {rotation:?} rad: finite and at most {MAX_TURN_RAD} rad in all"
            )));
        }
        let (effector, frame) = self.effector(name)?;
        let (q, fk) = self.measured()?;
        let here = self.frame_pose(&fk, &frame)?;
        let r = here.rotation();
        let (d, w) = if tool_frame {
            (r * Vector3::from(displacement), r * w)
        } else {
            (Vector3::from(displacement), w)
        };
        let goal = Pose::from_parts(
            here.translation() + d,
            UnitQuaternion::from_scaled_axis(w) * r,
        );
        let robot = &self.robot;
        let own = robot
            .end_effectors
            .iter()
            .find(|e| e.name == effector)
            .and_then(|e| e.group.clone());
        let balancing = !robot.support_contacts.is_empty();
        let floating = robot.model.floating_base();
        let chain: Vec<usize> = if shared {
            robot
                .model
                .frame_id(&frame)
                .map(|f| robot.model.chain_dofs(f))
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        let fixed_groups = if balancing {
            Vec::new()
        } else {
            robot
                .joint_groups
                .iter()
                .filter(|g| Some(&g.name) != own.as_ref())
                .filter(|g| {
                    !g.dofs
                        .iter()
                        .any(|d| floating.is_some_and(|f| f.contains(d)))
                })
                .filter(|g| !(shared && g.dofs.iter().all(|d| chain.contains(d))))
                .map(|g| g.name.clone())
                .collect()
        };
        let duration = (d.norm() / TOOL_SPEED_MPS).max(MIN_DURATION_S);
        Ok(PlanRequest {
            robot: robot.name.clone(),
            task: "teach".into(),
            step: self.keyframes.len(),
            start: q,
            effectors: vec![EffectorRequest::to_world_pose(&frame, goal, Gripper::Open)],
            knot_constraints: Vec::new(),
            circles: Vec::new(),
            num_knots: if balancing { 16 } else { 8 },
            duration_s: Some(duration),
            fixed_joints: Vec::new(),
            fixed_groups,
            balance: balancing.then(|| Balance {
                margin_m: 0.02,
                contacts: Vec::new(),
            }),
            nominal: None,
            weights: Default::default(),
            options: SolverOptions {
                time_budget_s: 5.0,
                ..Default::default()
            },
            collision: None,
        })
    }

    /// Mark a keyframe at `utime`: every role's hand pose (canonical hand frame: z approach, y
    /// finger opening) with the gripper state `grippers` gives it (default open), and every
    /// perceived object's pose.
    pub fn mark(
        &mut self,
        utime: i64,
        grippers: &BTreeMap<String, String>,
    ) -> Result<&Marked, TeachError> {
        if self.keyframes.len() >= MAX_KEYFRAMES {
            return Err(TeachError::TooManyKeyframes);
        }
        let (_, fk) = self.measured()?;
        let objects = self.objects.as_ref().ok_or(TeachError::NoObjects)?;
        let mut effectors = BTreeMap::new();
        for (role, b) in &self.map.effectors {
            let ee = self.frame_pose(&fk, &b.frame)?;
            // ee = hand * hand_to_ee
            let hand = ee.compose(&b.hand_to_ee.inverse());
            let gripper = match grippers.get(role).map(String::as_str) {
                None | Some("open") => Gripper::Open,
                Some("closed") => Gripper::Closed,
                Some(v) => {
                    return Err(TeachError::BadGripper {
                        role: role.clone(),
                        value: v.into(),
                    })
                }
            };
            effectors.insert(
                role.clone(),
                EffectorState {
                    pose: hand,
                    gripper,
                },
            );
        }
        if let Some(r) = grippers
            .keys()
            .find(|r| !self.map.effectors.contains_key(*r))
        {
            return Err(TeachError::BadGripper {
                role: r.clone(),
                value: "(no such role)".into(),
            });
        }
        let mut objs = BTreeMap::new();
        for o in &objects.objects {
            if o.position.len() != 3 || o.orientation.len() != 4 {
                return Err(TeachError::BadState(format!(
                    "object {}: {} position and {} orientation values",
                    o.name,
                    o.position.len(),
                    o.orientation.len()
                )));
            }
            let q = Quat {
                w: o.orientation[0],
                x: o.orientation[1],
                y: o.orientation[2],
                z: o.orientation[3],
            }
            .checked()
            .map_err(|e| TeachError::BadState(format!("object {}: {e}", o.name)))?;
            objs.insert(
                o.name.clone(),
                Pose::from_parts(
                    Vector3::new(o.position[0], o.position[1], o.position[2]),
                    q.unit(),
                ),
            );
        }
        self.keyframes.push(Marked {
            utime,
            effectors,
            objects: objs,
        });
        self.keyframes.last().ok_or(TeachError::NoKeyframes)
    }

    /// Forget the last keyframe; false when there was none.
    pub fn undo(&mut self) -> bool {
        self.keyframes.pop().is_some()
    }

    pub fn clear(&mut self) {
        self.keyframes.clear();
    }

    /// The demonstration of the marked keyframes as `spec` names it, checked as the KB will
    /// check it (`Demonstration::from_json`). A labelled demo keeps only its roles' effectors.
    pub fn demonstration(&self, spec: &DemoSpec) -> Result<Demonstration, TeachError> {
        if self.keyframes.is_empty() {
            return Err(TeachError::NoKeyframes);
        }
        if spec.label.is_some() == spec.task.is_some() {
            return Err(TeachError::BadDemo(
                "name either an entry (object, type, mode) or a task, not both".into(),
            ));
        }
        if spec.label.is_some() && spec.roles.is_some() {
            return Err(TeachError::BadDemo(
                "an entry demo names its roles in its label".into(),
            ));
        }
        let kept = spec
            .label
            .as_ref()
            .map(|l| &l.roles)
            .or(spec.roles.as_ref());
        if let Some(r) = kept.and_then(|k| k.iter().find(|r| !self.map.effectors.contains_key(*r)))
        {
            return Err(TeachError::BadDemo(format!(
                "no role {r:?} (this robot has {})",
                self.roles().into_keys().collect::<Vec<_>>().join(", ")
            )));
        }
        let keyframes = self
            .keyframes
            .iter()
            .map(|k| Keyframe {
                utime: k.utime,
                effectors: k
                    .effectors
                    .iter()
                    .filter(|(r, _)| kept.is_none_or(|k| k.contains(r)))
                    .map(|(r, e)| (r.clone(), e.clone()))
                    .collect(),
                objects: k
                    .objects
                    .iter()
                    .map(|(name, pose)| {
                        let info = spec.objects.get(name);
                        (
                            name.clone(),
                            ObjectState {
                                object_type: info
                                    .map_or_else(|| name.clone(), |i| i.object_type.clone()),
                                pose: *pose,
                                symmetry_axis: info.and_then(|i| i.symmetry_axis),
                            },
                        )
                    })
                    .collect(),
            })
            .collect();
        let demo = Demonstration {
            id: spec.id.clone(),
            label: spec.label.clone(),
            task: spec.task.clone(),
            keyframes,
        };
        // the KB's own reading of it: ids, labels, objects, roles, unit quaternions
        let json = demo
            .to_json()
            .map_err(|e| TeachError::BadDemo(e.to_string()))?;
        Demonstration::from_json(&json).map_err(|e| TeachError::BadDemo(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_contract::Constraint;
    use apprentice_lcmtypes::apprentice::object_pose_t;

    fn state(robot: &Robot, q: &[f64]) -> robot_state_t {
        let names: Vec<String> = robot.model.dofs().iter().map(|d| d.name.clone()).collect();
        robot_state_t {
            utime: 1,
            num_joints: names.len() as i16,
            joint_position: q.iter().map(|v| *v as f32).collect(),
            joint_velocity: vec![0.0; names.len()],
            joint_effort: vec![0.0; names.len()],
            joint_name: names,
            pose: apprentice_lcmtypes::bot_core::position_3d_t {
                rotation: apprentice_lcmtypes::bot_core::quaternion_t {
                    w: 1.0,
                    ..Default::default()
                },
                ..Default::default()
            },
            ..Default::default()
        }
    }

    fn objects() -> object_poses_t {
        object_poses_t {
            utime: 1,
            frame: "base".into(),
            nobjects: 1,
            objects: vec![object_pose_t {
                name: "cylinder".into(),
                position: vec![0.62, -0.15, 0.86],
                orientation: vec![1.0, 0.0, 0.0, 0.0],
                camera_position: vec![0.0; 3],
                camera_orientation: vec![1.0, 0.0, 0.0, 0.0],
                ..Default::default()
            }],
            ..Default::default()
        }
    }

    #[test]
    fn a_keyframe_records_each_hand_in_the_canonical_frame_and_the_objects() {
        let robot = Robot::load("dual_arm").unwrap();
        let q = robot.nominal.clone();
        let mut t = Teacher::new(robot.clone());
        assert_eq!(
            t.mark(1, &BTreeMap::new()).unwrap_err(),
            TeachError::NoRobotState
        );
        t.on_state(state(&robot, &q));
        assert_eq!(
            t.mark(1, &BTreeMap::new()).unwrap_err(),
            TeachError::NoObjects
        );
        t.on_objects(objects());
        let g = BTreeMap::from([("right".to_string(), "closed".to_string())]);
        let k = t.mark(7, &g).unwrap().clone();
        assert_eq!(k.effectors["right"].gripper, Gripper::Closed);
        assert_eq!(k.effectors["left"].gripper, Gripper::Open);
        // the hand frame's z is the effector's approach axis, its y the closing axis
        let mut fk = robot.model.new_state();
        robot.model.forward_kinematics(&q, &mut fk).unwrap();
        for e in robot.end_effectors.iter() {
            let role = ["left", "right"]
                .into_iter()
                .find(|r| e.name.starts_with(r))
                .unwrap();
            let iso = fk.pose(e.frame).unwrap().to_isometry();
            let hand = &k.effectors[role].pose;
            // (f32 on the wire)
            assert!((hand.translation() - iso.translation.vector).norm() < 1e-5);
            let z = hand.rotation() * Vector3::z();
            let y = hand.rotation() * Vector3::y();
            assert!((z - iso.rotation * e.approach_axis).norm() < 1e-4, "{role}");
            assert!((y - iso.rotation * e.closing_axis).norm() < 1e-4, "{role}");
        }
        assert!(
            (k.objects["cylinder"].translation() - Vector3::new(0.62, -0.15, 0.86)).norm() < 1e-12
        );
        let bad = BTreeMap::from([("right".to_string(), "ajar".to_string())]);
        assert!(matches!(
            t.mark(8, &bad),
            Err(TeachError::BadGripper { .. })
        ));
        assert_eq!(t.keyframes().len(), 1);
    }

    #[test]
    fn the_demonstration_is_what_the_kb_reads_and_a_label_keeps_its_roles() {
        let robot = Robot::load("dual_arm").unwrap();
        let mut t = Teacher::new(robot.clone());
        let spec = DemoSpec {
            id: "cylinder__side-grasp__console".into(),
            label: Some(DemoLabel {
                object_type: "cylinder".into(),
                mode: "side-grasp".into(),
                object: "cylinder".into(),
                roles: vec!["right".into()],
            }),
            task: None,
            roles: None,
            objects: BTreeMap::from([(
                "cylinder".to_string(),
                ObjectInfo {
                    object_type: "cylinder".into(),
                    symmetry_axis: Some([0.0, 0.0, 1.0]),
                },
            )]),
        };
        assert_eq!(t.demonstration(&spec).unwrap_err(), TeachError::NoKeyframes);
        t.on_state(state(&robot, &robot.nominal));
        t.on_objects(objects());
        t.mark(1, &BTreeMap::new()).unwrap();
        t.mark(2, &BTreeMap::from([("right".into(), "closed".into())]))
            .unwrap();
        let d = t.demonstration(&spec).unwrap();
        assert_eq!(d.keyframes.len(), 2);
        assert_eq!(
            d.keyframes[1].effectors.keys().collect::<Vec<_>>(),
            vec!["right"]
        );
        assert_eq!(d.keyframes[1].effectors["right"].gripper, Gripper::Closed);
        assert_eq!(
            d.keyframes[0].objects["cylinder"].symmetry_axis,
            Some([0.0, 0.0, 1.0])
        );
        // a label naming an object not perceived: the KB's own check refuses it
        let mut wrong = spec.clone();
        wrong.label.as_mut().unwrap().object = "mug".into();
        assert!(
            matches!(t.demonstration(&wrong), Err(TeachError::BadDemo(m)) if m.contains("mug"))
        );
        let mut both = spec.clone();
        both.task = Some("t".into());
        assert!(matches!(
            t.demonstration(&both),
            Err(TeachError::BadDemo(_))
        ));
        // a task demo keeps both hands
        let task = DemoSpec {
            label: None,
            task: Some("pick".into()),
            ..spec
        };
        assert_eq!(
            t.demonstration(&task).unwrap().keyframes[0].effectors.len(),
            2
        );
        // ... unless it names its roles
        let one = DemoSpec {
            roles: Some(vec!["right".into()]),
            ..task.clone()
        };
        let d = t.demonstration(&one).unwrap();
        assert_eq!(
            d.keyframes[1].effectors.keys().collect::<Vec<_>>(),
            vec!["right"]
        );
        assert_eq!(d.task.as_deref(), Some("pick"));
        let nose = DemoSpec {
            roles: Some(vec!["nose".into()]),
            ..task
        };
        assert!(
            matches!(t.demonstration(&nose), Err(TeachError::BadDemo(m)) if m.contains("\"nose\""))
        );
        assert!(t.undo());
        assert_eq!(t.keyframes().len(), 1);
    }

    #[test]
    fn a_teach_move_asks_for_the_hand_moved_and_holds_the_other_arm() {
        let robot = Robot::load("dual_arm").unwrap();
        let mut t = Teacher::new(robot.clone());
        assert_eq!(
            t.move_request("right", [0.0, 0.0, 0.02], [0.0; 3], false, false)
                .unwrap_err(),
            TeachError::NoRobotState
        );
        t.on_state(state(&robot, &robot.nominal));
        let r = t
            .move_request("right", [0.0, 0.0, 0.1], [0.0, 0.0, 0.3], false, false)
            .unwrap();
        let e = &r.effectors[0];
        let mut fk = robot.model.new_state();
        robot
            .model
            .forward_kinematics(&robot.nominal, &mut fk)
            .unwrap();
        let here = t.frame_pose(&fk, &e.ee_frame).unwrap();
        let Constraint::PoseTarget(p) = &e.constraints[0] else {
            panic!("{:?}", e.constraints)
        };
        let dz = p.pose.translation() - here.translation();
        assert!((dz - Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-5, "{dz}");
        assert!((p.pose.rotation().angle_to(&here.rotation()) - 0.3).abs() < 1e-5);
        assert_eq!(
            r.fixed_groups,
            ["left_arm", "left_gripper", "right_gripper", "torso"]
        );
        // the torso free too: it is on the right hand's chain; the left arm and the grippers
        // are not
        let with_torso = t
            .move_request("right", [0.0, 0.0, 0.1], [0.0; 3], false, true)
            .unwrap();
        assert_eq!(
            with_torso.fixed_groups,
            ["left_arm", "left_gripper", "right_gripper"]
        );
        assert!((r.duration_s.unwrap() - (0.1 / TOOL_SPEED_MPS).max(MIN_DURATION_S)).abs() < 1e-9);
        // the request the planner reads
        let json = serde_json::to_string(&r).unwrap();
        let back: PlanRequest = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
        assert!(matches!(
            t.move_request("right", [0.3, 0.0, 0.0], [0.0; 3], false, false),
            Err(TeachError::BadMove(_))
        ));
        assert!(matches!(
            t.move_request("right", [0.0; 3], [0.0, 1.2, 0.0], true, false),
            Err(TeachError::BadMove(_))
        ));
        assert!(matches!(
            t.move_request("nose", [0.0; 3], [0.0; 3], true, false),
            Err(TeachError::UnknownEffector(..))
        ));
    }
}
