//! Foxglove-ready channels: the bus's messages re-expressed, JSON-encoded, in Foxglove's
//! published schemas (`services/logger/foxglove/*.json`, vendored from the npm package
//! `@foxglove/schemas`, see ORIGIN.md there), so that a log opened in Foxglove shows the robot,
//! the scene, plans and camera images in its 3D and image panels, not only tables.
//!
//! | topic | schema | from |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `EST_ROBOT_STATE` + the robot model's FK: every link relative to its parent link (a tree rooted at the URDF's root link, the robot base); `CAMERA_POSE`: `camera` relative to the root |
//! | `/scene/objects` | `foxglove.SceneUpdate` | `OBJECT_POSES` (perceived): a box or cylinder per object sized from the scene attachment, its tags, a label; stale ones faded |
//! | `/scene/sim` | `foxglove.SceneUpdate` | `SIM_SCENE_STATE` (ground truth): the same shapes, end effectors (closed = red), button state, the success checks as text |
//! | `/plan` | `foxglove.SceneUpdate` | `PLAN`: the end-effector path of every effector the plan moves (line strip over the knots, FK of the model) and a ghost of the final configuration (links as translucent sticks) |
//! | `/camera/image` | `foxglove.RawImage` | `CAMERA_IMAGE` in GRAY, RGB, BGR, RGBA, BGRA, 16-bit gray |
//! | `/camera/image/compressed` | `foxglove.CompressedImage` | `CAMERA_IMAGE` in MJPEG |
//! | `/camera/calibration` | `foxglove.CameraCalibration` | with each image: intrinsics from `TAG_DETECTIONS` (else the scene's `[camera]`), pinhole without distortion |
//! | `/log` | `foxglove.Log` | `PLAN`, `PLAN_APPROVAL`, `EXEC_CONTROL`, `EXEC_STATUS` (changes of state or plan), `ERROR_REPLY` |
//!
//! Every timestamp is the message's log time. Transforms and images are throttled
//! ([`FoxgloveOptions`]); everything else is converted message for message. A message that
//! cannot be converted (a robot state naming no joint of the model, a plan for another robot)
//! is counted ([`Converter::errors`]) and its raw copy is logged as always.

use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_control_t, exec_status_t, object_poses_t, plan_approval_t, plan_t,
    sim_scene_state_t, tag_detections_t,
};
use apprentice_lcmtypes::bot_core::{image_t, pose_t, robot_state_t};
use apprentice_lcmtypes::channels;
use apprentice_robot::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use apprentice_robot::Robot;
use serde::Serialize;
use std::collections::BTreeMap;

/// One of Foxglove's schemas, as vendored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FoxgloveSchema {
    pub name: &'static str,
    /// The JSON Schema text (from `@foxglove/schemas`).
    pub data: &'static str,
}

macro_rules! schema {
    ($name:ident, $file:literal) => {
        pub const $name: FoxgloveSchema = FoxgloveSchema {
            name: concat!("foxglove.", $file),
            data: include_str!(concat!("../foxglove/", $file, ".json")),
        };
    };
}

schema!(FRAME_TRANSFORMS, "FrameTransforms");
schema!(SCENE_UPDATE, "SceneUpdate");
schema!(RAW_IMAGE, "RawImage");
schema!(COMPRESSED_IMAGE, "CompressedImage");
schema!(CAMERA_CALIBRATION, "CameraCalibration");
schema!(LOG, "Log");
/// Every schema the converter writes.
pub const SCHEMAS: [FoxgloveSchema; 6] = [
    FRAME_TRANSFORMS,
    SCENE_UPDATE,
    RAW_IMAGE,
    COMPRESSED_IMAGE,
    CAMERA_CALIBRATION,
    LOG,
];

pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_OBJECTS: &str = "/scene/objects";
pub const TOPIC_SIM: &str = "/scene/sim";
pub const TOPIC_PLAN: &str = "/plan";
pub const TOPIC_IMAGE: &str = "/camera/image";
pub const TOPIC_COMPRESSED: &str = "/camera/image/compressed";
pub const TOPIC_CALIBRATION: &str = "/camera/calibration";
pub const TOPIC_LOG: &str = "/log";
/// Frame id of the camera (its optical frame: x right, y down, z forward, as Foxglove's image
/// panels expect).
pub const CAMERA_FRAME: &str = "camera";
/// Channel metadata key naming the LCM channel a Foxglove channel is made from.
pub const META_FOXGLOVE_FROM: &str = "apprentice.foxglove_from";

/// How often the bulky channels are written.
#[derive(Debug, Clone, PartialEq)]
pub struct FoxgloveOptions {
    /// At least this long (log time) between two `/tf` messages from robot states (0 = every
    /// state).
    pub transforms_interval_ns: u64,
    /// At least this long between two images (0 = every image).
    pub image_interval_ns: u64,
}

impl Default for FoxgloveOptions {
    fn default() -> Self {
        // 20 Hz of transforms and 5 Hz of images: smooth in Foxglove's 3D panel, and the JSON
        // (base64) images stay a fraction of the raw stream (a 30 Hz 640x480 RGB camera is
        // 28 MB/s raw; all of it again as base64 JSON would more than double the log).
        FoxgloveOptions {
            transforms_interval_ns: 50_000_000,
            image_interval_ns: 200_000_000,
        }
    }
}

impl FoxgloveOptions {
    /// From rates in Hz (0 = every message), as the command lines take them.
    pub fn from_rates(tf_hz: f64, image_hz: f64) -> Result<FoxgloveOptions, String> {
        let ns = |what: &str, hz: f64| {
            if hz.is_finite() && hz >= 0.0 {
                Ok(if hz == 0.0 { 0 } else { (1e9 / hz) as u64 })
            } else {
                Err(format!(
                    "the {what} rate must be >= 0 Hz (0 = every message), not {hz}"
                ))
            }
        };
        Ok(FoxgloveOptions {
            transforms_interval_ns: ns("transform", tf_hz)?,
            image_interval_ns: ns("image", image_hz)?,
        })
    }
}

/// One Foxglove message to log.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    pub topic: &'static str,
    pub schema: FoxgloveSchema,
    /// JSON text.
    pub data: Vec<u8>,
    /// The LCM channel it was made from.
    pub from: String,
}

// ---- the messages, field for field as the schemas require ----

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Quat {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Pose {
    pub position: Vec3,
    pub orientation: Quat,
}

impl From<&Isometry3<f64>> for Pose {
    fn from(iso: &Isometry3<f64>) -> Pose {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Pose {
            position: Vec3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quat {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vec3,
    pub rotation: Quat,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vec3,
    pub color: Color,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vec3,
    pub bottom_scale: f64,
    pub top_scale: f64,
    pub color: Color,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vec3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TextPrimitive {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f64,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// A scene entity; the primitive kinds this product does not draw stay empty.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    pub lifetime: Time,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<serde_json::Value>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<CubePrimitive>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<serde_json::Value>,
    pub texts: Vec<TextPrimitive>,
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    fn new(t: Time, frame_id: &str, id: String) -> SceneEntity {
        SceneEntity {
            timestamp: t,
            frame_id: frame_id.to_string(),
            id,
            lifetime: Time { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: vec![],
            arrows: vec![],
            cubes: vec![],
            spheres: vec![],
            cylinders: vec![],
            lines: vec![],
            triangles: vec![],
            texts: vec![],
            models: vec![],
        }
    }

    fn meta(mut self, key: &str, value: impl Into<String>) -> SceneEntity {
        self.metadata.push(KeyValuePair {
            key: key.into(),
            value: value.into(),
        });
        self
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SceneUpdate {
    pub deletions: Vec<serde_json::Value>,
    pub entities: Vec<SceneEntity>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RawImage {
    pub timestamp: Time,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub encoding: String,
    pub step: u32,
    /// base64, as the JSON encoding of a `bytes` field.
    pub data: String,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CompressedImage {
    pub timestamp: Time,
    pub frame_id: String,
    pub data: String,
    pub format: String,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
#[allow(non_snake_case)]
pub struct CameraCalibration {
    pub timestamp: Time,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub D: Vec<f64>,
    pub K: [f64; 9],
    pub R: [f64; 9],
    pub P: [f64; 12],
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Log {
    pub timestamp: Time,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

const INFO: u8 = 2;
const WARNING: u8 = 3;
const ERROR: u8 = 4;

// ---- the scene attachment, read only for drawing ----

/// What the converter draws of one scene object: read from the scene TOML attached to the log
/// (`scene/<name>.toml`, the simulator's format). Only the drawing fields are read, tolerantly,
/// so that a log keeps drawing when the simulator's scene format grows (the simulator's own
/// parser is strict and lives in another service).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneShape {
    pub object_type: String,
    /// Box extents, or for cylinders diameter, diameter, height (m).
    pub size: [f64; 3],
    /// Centre of the visual body in the object frame.
    pub visual_offset: [f64; 3],
    /// Tag id, edge length and pose in the object frame.
    pub tags: Vec<(i64, f64, Isometry3<f64>)>,
}

/// The scene's shapes by object name and its `[camera]` intrinsics (fx, fy, cx, cy, w, h).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneView {
    pub shapes: BTreeMap<String, SceneShape>,
    pub camera: Option<[f64; 6]>,
}

fn f64s<const N: usize>(v: Option<&toml::Value>) -> Option<[f64; N]> {
    let a = v?.as_array()?;
    let mut out = [0.0; N];
    if a.len() != N {
        return None;
    }
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_float().or_else(|| x.as_integer().map(|i| i as f64))?;
    }
    Some(out)
}

fn num(v: Option<&toml::Value>) -> Option<f64> {
    let v = v?;
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// `{ translation = [..], rpy_deg = [..] }`, R = Rz(yaw) Ry(pitch) Rx(roll).
fn toml_pose(v: Option<&toml::Value>) -> Isometry3<f64> {
    let t = f64s::<3>(v.and_then(|p| p.get("translation"))).unwrap_or([0.0; 3]);
    let r = f64s::<3>(v.and_then(|p| p.get("rpy_deg"))).unwrap_or([0.0; 3]);
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_euler_angles(r[0].to_radians(), r[1].to_radians(), r[2].to_radians()),
    )
}

impl SceneView {
    /// Parse a scene TOML; fields it does not know are ignored, missing ones take defaults.
    pub fn from_toml(text: &str) -> Result<SceneView, toml::de::Error> {
        let v: toml::Value = toml::from_str(text)?;
        let tag_size = num(v.get("tag_size")).unwrap_or(0.04);
        let mut out = SceneView::default();
        if let Some(c) = v.get("camera") {
            if let (Some(fx), Some(fy), Some(cx), Some(cy), Some(w), Some(h)) = (
                num(c.get("fx")),
                num(c.get("fy")),
                num(c.get("cx")),
                num(c.get("cy")),
                num(c.get("width")),
                num(c.get("height")),
            ) {
                out.camera = Some([fx, fy, cx, cy, w, h]);
            }
        }
        for o in v
            .get("objects")
            .and_then(|o| o.as_array())
            .into_iter()
            .flatten()
        {
            let Some(name) = o.get("name").and_then(|n| n.as_str()) else {
                continue;
            };
            let tags = o
                .get("tags")
                .and_then(|t| t.as_array())
                .into_iter()
                .flatten()
                .map(|t| {
                    (
                        t.get("id").and_then(|i| i.as_integer()).unwrap_or(-1),
                        num(t.get("size")).unwrap_or(tag_size),
                        toml_pose(t.get("pose")),
                    )
                })
                .collect();
            out.shapes.insert(
                name.to_string(),
                SceneShape {
                    object_type: o
                        .get("type")
                        .and_then(|t| t.as_str())
                        .unwrap_or("box")
                        .to_string(),
                    size: f64s::<3>(o.get("size")).unwrap_or([0.05; 3]),
                    visual_offset: f64s::<3>(o.get("visual_offset")).unwrap_or([0.0; 3]),
                    tags,
                },
            );
        }
        Ok(out)
    }
}

// ---- the converter ----

/// A message before it is labelled with its source: topic, schema, JSON.
type Part = (&'static str, FoxgloveSchema, Vec<u8>);

/// Why one message could not be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error("{channel}: {reason}")]
    Message { channel: String, reason: String },
}

/// Turns LCM messages into Foxglove messages. Holds the robot model (for FK) and the scene's
/// shapes, and the little state the conversion needs (throttles, the executor's last state).
pub struct Converter {
    opts: FoxgloveOptions,
    robot: Option<Robot>,
    scene: SceneView,
    /// Root frame of the robot model (the robot base): the fixed frame of everything.
    root: String,
    last_tf_ns: Option<u64>,
    last_image_ns: Option<u64>,
    intrinsics: Option<[f64; 4]>,
    exec_last: Option<(i8, String)>,
    errors: u64,
    last_error: Option<ConvertError>,
}

impl std::fmt::Debug for Converter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Converter(robot {:?}, {} scene objects)",
            self.robot.as_ref().map(|r| &r.name),
            self.scene.shapes.len()
        )
    }
}

/// Frame id of the robot base when the log carries no robot model.
pub const DEFAULT_ROOT: &str = "base";

fn to_json<T: Serialize>(v: &T) -> Vec<u8> {
    // Straight to bytes (a base64 image is megabytes: no intermediate JSON tree), in the
    // project's convention, so that nothing is ever written as null.
    serde_json::to_vec(&apprentice_lcm::json::NonFinite(v)).unwrap_or_default()
}

fn vec3(v: &Vector3<f64>) -> Vec3 {
    Vec3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn iso_from(position: &[f64], wxyz: &[f64]) -> Option<Isometry3<f64>> {
    let (p, q) = (position.get(..3)?, wxyz.get(..4)?);
    if !p.iter().chain(q).all(|x| x.is_finite()) {
        return None;
    }
    let q = apprentice_robot::nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
    if q.norm() < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn type_color(object_type: &str) -> Color {
    match object_type {
        "cylinder" => rgba(0.85, 0.45, 0.1, 1.0),
        "container" => rgba(0.3, 0.5, 0.85, 0.5),
        "door" => rgba(0.6, 0.45, 0.3, 1.0),
        "button" => rgba(0.85, 0.1, 0.1, 1.0),
        "tray" => rgba(0.5, 0.7, 0.4, 1.0),
        _ => rgba(0.6, 0.6, 0.6, 1.0),
    }
}

impl Converter {
    /// `robot`: the model for transforms and plans (none: those channels are not written);
    /// `scene`: the shapes of the scene attachment (empty without one).
    pub fn new(opts: FoxgloveOptions, robot: Option<Robot>, scene: SceneView) -> Converter {
        let root = robot
            .as_ref()
            .and_then(|r| {
                r.model
                    .frames()
                    .iter()
                    .find(|f| f.parent.is_none())
                    .map(|f| f.name.clone())
            })
            .unwrap_or_else(|| DEFAULT_ROOT.to_string());
        Converter {
            opts,
            robot,
            scene,
            root,
            last_tf_ns: None,
            last_image_ns: None,
            intrinsics: None,
            exec_last: None,
            errors: 0,
            last_error: None,
        }
    }

    /// The fixed frame (the robot model's root link).
    pub fn root_frame(&self) -> &str {
        &self.root
    }

    /// Messages that could not be converted.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    pub fn last_error(&self) -> Option<&ConvertError> {
        self.last_error.as_ref()
    }

    /// The Foxglove messages `payload` on `channel` turns into (often none).
    pub fn convert(&mut self, channel: &str, payload: &[u8], log_time_ns: u64) -> Vec<Output> {
        match self.try_convert(channel, payload, log_time_ns) {
            Ok(out) => out,
            Err(reason) => {
                self.errors += 1;
                self.last_error = Some(ConvertError::Message {
                    channel: channel.to_string(),
                    reason,
                });
                vec![]
            }
        }
    }

    fn try_convert(
        &mut self,
        channel: &str,
        payload: &[u8],
        t: u64,
    ) -> Result<Vec<Output>, String> {
        // Dispatch on the channel and check the type: another team's type on a product channel
        // name is not ours to draw.
        fn decode<T: Message>(payload: &[u8]) -> Option<Result<T, String>> {
            let fp = u64::from_be_bytes(payload.get(..8)?.try_into().ok()?);
            (fp == T::FINGERPRINT).then(|| T::decode(payload).map_err(|e| e.to_string()))
        }
        let out = |topic, schema, data| Output {
            topic,
            schema,
            data,
            from: channel.to_string(),
        };
        let ts = Time::from_ns(t);
        macro_rules! msg {
            ($ty:ty) => {
                match decode::<$ty>(payload) {
                    Some(m) => m?,
                    None => return Ok(vec![]),
                }
            };
        }
        let r = if channel == channels::ROBOT_STATE.name() {
            let m = msg!(robot_state_t);
            if self
                .last_tf_ns
                .is_some_and(|l| t < l.saturating_add(self.opts.transforms_interval_ns))
            {
                return Ok(vec![]);
            }
            match self.transforms(&m, ts)? {
                Some(tf) => {
                    self.last_tf_ns = Some(t);
                    vec![out(TOPIC_TF, FRAME_TRANSFORMS, to_json(&tf))]
                }
                None => vec![],
            }
        } else if channel == channels::CAMERA_POSE.name() {
            let m = msg!(pose_t);
            let iso = iso_from(&m.pos, &m.orientation).ok_or("camera pose is not finite")?;
            let p = Pose::from(&iso);
            let tf = FrameTransforms {
                transforms: vec![FrameTransform {
                    timestamp: ts,
                    parent_frame_id: self.root.clone(),
                    child_frame_id: CAMERA_FRAME.into(),
                    translation: p.position,
                    rotation: p.orientation,
                }],
            };
            vec![out(TOPIC_TF, FRAME_TRANSFORMS, to_json(&tf))]
        } else if channel == channels::OBJECT_POSES.name() {
            let m = msg!(object_poses_t);
            vec![out(
                TOPIC_OBJECTS,
                SCENE_UPDATE,
                to_json(&self.objects(&m, ts)),
            )]
        } else if channel == channels::SIM_SCENE_STATE.name() {
            let m = msg!(sim_scene_state_t);
            vec![out(
                TOPIC_SIM,
                SCENE_UPDATE,
                to_json(&self.sim_scene(&m, ts)),
            )]
        } else if channel == channels::PLAN.name() {
            let m = msg!(plan_t);
            let mut v = vec![out(TOPIC_LOG, LOG, to_json(&plan_log(&m, ts)))];
            if let Some(s) = self.plan_scene(&m, ts)? {
                v.push(out(TOPIC_PLAN, SCENE_UPDATE, to_json(&s)));
            }
            v
        } else if channel == channels::TAG_DETECTIONS.name() {
            let m = msg!(tag_detections_t);
            if [m.fx, m.fy, m.cx, m.cy]
                .iter()
                .all(|x| x.is_finite() && *x > 0.0)
            {
                self.intrinsics = Some([m.fx, m.fy, m.cx, m.cy]);
            }
            vec![]
        } else if channel == channels::CAMERA_IMAGE.name() {
            let m = msg!(image_t);
            if self
                .last_image_ns
                .is_some_and(|l| t < l.saturating_add(self.opts.image_interval_ns))
            {
                return Ok(vec![]);
            }
            let v = self.image(&m, ts)?;
            self.last_image_ns = Some(t);
            v.into_iter()
                .map(|(topic, schema, data)| out(topic, schema, data))
                .collect()
        } else if channel == channels::PLAN_APPROVAL.name() {
            let m = msg!(plan_approval_t);
            let (verb, level) = if m.approve {
                ("approved", INFO)
            } else {
                ("rejected", WARNING)
            };
            let who = if m.operator_name.is_empty() {
                "the operator".to_string()
            } else {
                m.operator_name.clone()
            };
            vec![out(
                TOPIC_LOG,
                LOG,
                to_json(&log(
                    ts,
                    level,
                    format!("plan {} {verb} by {who}", m.plan_id),
                    "operator",
                    channel,
                )),
            )]
        } else if channel == channels::EXEC_CONTROL.name() {
            let m = msg!(exec_control_t);
            let (what, level) = match m.command {
                exec_control_t::STOP => ("stop", ERROR),
                exec_control_t::PAUSE => ("pause", WARNING),
                exec_control_t::RESUME => ("resume", INFO),
                exec_control_t::CLEAR_STOP => ("clear the stop", WARNING),
                _ => ("an unknown command", WARNING),
            };
            vec![out(
                TOPIC_LOG,
                LOG,
                to_json(&log(
                    ts,
                    level,
                    format!("operator asks the executor to {what}"),
                    "operator",
                    channel,
                )),
            )]
        } else if channel == channels::EXEC_STATUS.name() {
            let m = msg!(exec_status_t);
            let key = (m.state, m.plan_id.clone());
            if self.exec_last.as_ref() == Some(&key) {
                return Ok(vec![]);
            }
            self.exec_last = Some(key);
            let (state, level) = match m.state {
                exec_status_t::STATE_IDLE => ("idle", INFO),
                exec_status_t::STATE_EXECUTING => ("executing", INFO),
                exec_status_t::STATE_PAUSED => ("paused", WARNING),
                exec_status_t::STATE_STOPPED => ("stopped", ERROR),
                exec_status_t::STATE_DONE => ("done", INFO),
                exec_status_t::STATE_FAILED => ("failed", ERROR),
                exec_status_t::STATE_REFUSED => ("refused", WARNING),
                _ => ("in an unknown state", WARNING),
            };
            let plan = if m.plan_id.is_empty() {
                String::new()
            } else {
                format!(" plan {}", m.plan_id)
            };
            let detail = if m.detail.is_empty() {
                String::new()
            } else {
                format!(": {}", m.detail)
            };
            vec![out(
                TOPIC_LOG,
                LOG,
                to_json(&log(
                    ts,
                    level,
                    format!("executor {state}{plan}{detail}"),
                    "executor",
                    channel,
                )),
            )]
        } else if channel == channels::ERROR_REPLY.name() {
            let m = msg!(error_reply_t);
            let id = if m.request_id.is_empty() {
                String::new()
            } else {
                format!(" (request {})", m.request_id)
            };
            vec![out(
                TOPIC_LOG,
                LOG,
                to_json(&log(
                    ts,
                    ERROR,
                    format!("{} refused{id}: error {}: {}", m.service, m.code, m.message),
                    &m.service,
                    channel,
                )),
            )]
        } else {
            vec![]
        };
        Ok(r)
    }

    /// The model's configuration for joint names and values (others at the nominal posture).
    fn configuration(
        robot: &Robot,
        names: &[String],
        values: &[f64],
        base: Option<([f64; 3], [f64; 4])>,
    ) -> Result<Vec<f64>, String> {
        let mut q = robot.nominal.clone();
        let known = robot
            .model
            .set_named(&mut q, names, values)
            .map_err(|e| format!("joint '{}' is {}", e.name, e.value))?;
        if known == 0 && !names.is_empty() {
            return Err(format!(
                "no joint of robot {} is named (first: '{}')",
                robot.name, names[0]
            ));
        }
        if let Some((t, r)) = base {
            robot
                .model
                .set_floating_base(&mut q, t, r)
                .map_err(|e| format!("floating base '{}' is {}", e.name, e.value))?;
        }
        Ok(q)
    }

    /// World poses of every frame of the model at `q`.
    fn fk(robot: &Robot, q: &[f64]) -> Result<Vec<Isometry3<f64>>, String> {
        let mut st = robot.model.new_state();
        robot
            .model
            .forward_kinematics(q, &mut st)
            .map_err(|e| e.to_string())?;
        Ok(st.poses().map(|p| p.to_isometry()).collect())
    }

    fn transforms(&self, m: &robot_state_t, ts: Time) -> Result<Option<FrameTransforms>, String> {
        let Some(robot) = &self.robot else {
            return Ok(None);
        };
        if m.joint_name.len() != m.joint_position.len() {
            return Err(format!(
                "{} joint names but {} positions",
                m.joint_name.len(),
                m.joint_position.len()
            ));
        }
        let values: Vec<f64> = m.joint_position.iter().map(|v| f64::from(*v)).collect();
        let (t, r) = (&m.pose.translation, &m.pose.rotation);
        let q = Self::configuration(
            robot,
            &m.joint_name,
            &values,
            Some(([t.x, t.y, t.z], [r.w, r.x, r.y, r.z])),
        )?;
        let poses = Self::fk(robot, &q)?;
        let frames = robot.model.frames();
        let mut transforms = Vec::with_capacity(frames.len());
        for (f, pose) in frames.iter().zip(&poses) {
            let Some(parent) = f.parent else { continue };
            let rel = poses[parent.index()].inverse() * pose;
            let p = Pose::from(&rel);
            transforms.push(FrameTransform {
                timestamp: ts,
                parent_frame_id: frames[parent.index()].name.clone(),
                child_frame_id: f.name.clone(),
                translation: p.position,
                rotation: p.orientation,
            });
        }
        Ok(Some(FrameTransforms { transforms }))
    }

    /// An object's shapes (box or cylinder, its tags, a label) at `pose` in the root frame.
    fn object_entity(
        &self,
        ts: Time,
        id: String,
        name: &str,
        object_type: Option<&str>,
        pose: &Isometry3<f64>,
        faded: bool,
    ) -> SceneEntity {
        let mut e = SceneEntity::new(ts, &self.root, id).meta("name", name);
        let shape = self.scene.shapes.get(name);
        let ty = object_type
            .or(shape.map(|s| s.object_type.as_str()))
            .unwrap_or("box");
        let mut color = type_color(ty);
        if faded {
            color.a *= 0.35;
        }
        let size = shape.map_or([0.05; 3], |s| s.size);
        let off = shape.map_or([0.0; 3], |s| s.visual_offset);
        let body = pose * Isometry3::translation(off[0], off[1], off[2]);
        let extent = Vec3 {
            x: size[0],
            y: size[1],
            z: size[2],
        };
        if ty == "cylinder" {
            e.cylinders.push(CylinderPrimitive {
                pose: Pose::from(&body),
                size: extent,
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            });
        } else {
            e.cubes.push(CubePrimitive {
                pose: Pose::from(&body),
                size: extent,
                color,
            });
        }
        for (id, edge, at) in shape.map_or(&[][..], |s| &s.tags[..]) {
            let tag = pose * at;
            e.cubes.push(CubePrimitive {
                pose: Pose::from(&tag),
                size: Vec3 {
                    x: *edge,
                    y: *edge,
                    z: 0.002,
                },
                color: rgba(0.05, 0.05, 0.05, if faded { 0.35 } else { 1.0 }),
            });
            e.texts.push(TextPrimitive {
                pose: Pose::from(&tag),
                billboard: true,
                font_size: 0.02,
                scale_invariant: false,
                color: rgba(1.0, 1.0, 1.0, 1.0),
                text: format!("tag {id}"),
            });
        }
        let label = pose * Isometry3::translation(0.0, 0.0, size[2] / 2.0 + off[2] + 0.04);
        e.texts.push(TextPrimitive {
            pose: Pose::from(&label),
            billboard: true,
            font_size: 0.03,
            scale_invariant: false,
            color: rgba(1.0, 1.0, 1.0, 1.0),
            text: if faded {
                format!("{name} (stale)")
            } else {
                name.to_string()
            },
        });
        e
    }

    fn frame_of(&self, frame: &str) -> String {
        let known = self
            .robot
            .as_ref()
            .is_some_and(|r| r.model.frame_id(frame).is_some());
        if known {
            frame.to_string()
        } else {
            // "base" (perception's name for the robot base), "" and unknown names: the root.
            self.root.clone()
        }
    }

    fn objects(&self, m: &object_poses_t, ts: Time) -> SceneUpdate {
        let frame = self.frame_of(&m.frame);
        let mut entities = vec![];
        for o in &m.objects {
            let Some(pose) = iso_from(&o.position, &o.orientation) else {
                continue;
            };
            let mut e = self.object_entity(
                ts,
                format!("object/{}", o.name),
                &o.name,
                None,
                &pose,
                o.stale,
            );
            e.frame_id = frame.clone();
            let e = e
                .meta("stale", o.stale.to_string())
                .meta("low_margin", o.low_margin.to_string())
                .meta("tags", format!("{:?}", o.tag_ids))
                .meta("rms_px", format!("{:.3}", o.rms_px));
            entities.push(e);
        }
        SceneUpdate {
            deletions: vec![],
            entities,
        }
    }

    fn sim_scene(&self, m: &sim_scene_state_t, ts: Time) -> SceneUpdate {
        let mut entities = vec![];
        for o in &m.objects {
            let Some(pose) = iso_from(&o.position, &o.orientation) else {
                continue;
            };
            let mut e = self.object_entity(
                ts,
                format!("sim/{}", o.name),
                &o.name,
                Some(o.object_type.as_str()),
                &pose,
                false,
            );
            if let Some(b) = m.buttons.iter().find(|b| b.name == o.name) {
                if let Some(c) = e.cubes.first_mut() {
                    c.color = if b.pressed {
                        rgba(0.1, 0.85, 0.1, 1.0)
                    } else if b.was_pressed {
                        rgba(0.4, 0.7, 0.1, 1.0)
                    } else {
                        c.color
                    };
                }
            }
            if let Some(d) = m.doors.iter().find(|d| d.name == o.name) {
                e = e.meta("angle_rad", format!("{:.4}", d.angle_rad));
            }
            if !o.held_by.is_empty() {
                e = e.meta("held_by", o.held_by.clone());
            }
            entities.push(e);
        }
        let mut eff = SceneEntity::new(ts, &self.root, "sim/effectors".into());
        for f in &m.effectors {
            let Some(p) = f
                .position
                .get(..3)
                .filter(|p| p.iter().all(|x| x.is_finite()))
            else {
                continue;
            };
            let at = Isometry3::translation(p[0], p[1], p[2]);
            eff.spheres.push(CubePrimitive {
                pose: Pose::from(&at),
                size: Vec3 {
                    x: 0.03,
                    y: 0.03,
                    z: 0.03,
                },
                color: if f.closed {
                    rgba(0.9, 0.1, 0.1, 0.8)
                } else {
                    rgba(0.1, 0.6, 0.9, 0.8)
                },
            });
            eff.texts.push(TextPrimitive {
                pose: Pose::from(&(at * Isometry3::translation(0.0, 0.0, 0.04))),
                billboard: true,
                font_size: 0.025,
                scale_invariant: false,
                color: rgba(1.0, 1.0, 1.0, 1.0),
                text: format!(
                    "{}{} (tracking error {:.1} mm)",
                    f.name,
                    if f.holding.is_empty() {
                        String::new()
                    } else {
                        format!(" holding {}", f.holding)
                    },
                    f.tracking_error_m * 1000.0
                ),
            });
        }
        entities.push(eff);
        let mut checks = SceneEntity::new(ts, &self.root, "sim/checks".into());
        let text: Vec<String> = m
            .checks
            .iter()
            .map(|c| {
                format!(
                    "{} {}: {:.4} {} {:.4}",
                    if c.ok { "ok" } else { "FAILED" },
                    c.name,
                    c.value,
                    c.relation,
                    c.threshold
                )
            })
            .collect();
        checks.texts.push(TextPrimitive {
            pose: Pose::from(&Isometry3::translation(0.0, 0.0, 2.0)),
            billboard: true,
            font_size: 0.04,
            scale_invariant: false,
            color: if m.success {
                rgba(0.2, 0.9, 0.2, 1.0)
            } else {
                rgba(0.9, 0.9, 0.9, 1.0)
            },
            text: format!(
                "{} {}: {}\n{}",
                m.scene,
                m.task,
                if m.success {
                    "success"
                } else {
                    "not (yet) successful"
                },
                text.join("\n")
            ),
        });
        entities.push(checks);
        SceneUpdate {
            deletions: vec![],
            entities,
        }
    }

    fn plan_scene(&self, m: &plan_t, ts: Time) -> Result<Option<SceneUpdate>, String> {
        let Some(robot) = &self.robot else {
            return Ok(None);
        };
        if m.q.is_empty() {
            return Ok(None);
        }
        if !m.robot.is_empty() && m.robot != robot.name {
            return Err(format!(
                "plan {} is for robot {}, the log's robot is {}",
                m.plan_id, m.robot, robot.name
            ));
        }
        let mut knots = Vec::with_capacity(m.q.len());
        for row in &m.q {
            if row.len() != m.joint_names.len() {
                return Err(format!(
                    "plan {}: a knot has {} values for {} joints",
                    m.plan_id,
                    row.len(),
                    m.joint_names.len()
                ));
            }
            let q = Self::configuration(robot, &m.joint_names, row, None)?;
            knots.push(Self::fk(robot, &q)?);
        }
        let mut entities = vec![];
        for ee in &robot.end_effectors {
            let i = ee.frame.index();
            let points: Vec<Vec3> = knots
                .iter()
                .map(|k| vec3(&k[i].translation.vector))
                .collect();
            let first = knots[0][i].translation.vector;
            let moved = knots
                .iter()
                .map(|k| (k[i].translation.vector - first).norm())
                .fold(0.0, f64::max);
            let mut e = SceneEntity::new(ts, &self.root, format!("plan/path/{}", ee.name))
                .meta("plan_id", m.plan_id.clone())
                .meta("moved_m", format!("{moved:.4}"));
            if moved > 1e-4 {
                e.lines.push(LinePrimitive {
                    kind: 0,
                    pose: Pose::from(&Isometry3::identity()),
                    thickness: 0.006,
                    scale_invariant: false,
                    points: points.clone(),
                    color: rgba(1.0, 0.85, 0.1, 1.0),
                    colors: vec![],
                    indices: vec![],
                });
                for p in [points[0], points[points.len() - 1]] {
                    e.spheres.push(CubePrimitive {
                        pose: Pose {
                            position: p,
                            orientation: Quat {
                                x: 0.0,
                                y: 0.0,
                                z: 0.0,
                                w: 1.0,
                            },
                        },
                        size: Vec3 {
                            x: 0.015,
                            y: 0.015,
                            z: 0.015,
                        },
                        color: rgba(1.0, 0.85, 0.1, 1.0),
                    });
                }
            }
            entities.push(e);
        }
        // The ghost: every link of the final configuration as a stick from its parent's origin.
        let last = &knots[knots.len() - 1];
        let mut sticks = vec![];
        for (f, pose) in robot.model.frames().iter().zip(last) {
            if let Some(p) = f.parent {
                sticks.push(vec3(&last[p.index()].translation.vector));
                sticks.push(vec3(&pose.translation.vector));
            }
        }
        let mut ghost = SceneEntity::new(ts, &self.root, "plan/ghost".into())
            .meta("plan_id", m.plan_id.clone())
            .meta("knots", m.q.len().to_string());
        ghost.lines.push(LinePrimitive {
            kind: 2,
            pose: Pose::from(&Isometry3::identity()),
            thickness: 0.02,
            scale_invariant: false,
            points: sticks,
            color: rgba(0.6, 0.8, 1.0, 0.35),
            colors: vec![],
            indices: vec![],
        });
        entities.push(ghost);
        Ok(Some(SceneUpdate {
            deletions: vec![],
            entities,
        }))
    }

    fn image(&self, m: &image_t, ts: Time) -> Result<Vec<Part>, String> {
        use base64::Engine;
        let (w, h) = (
            u32::try_from(m.width).map_err(|_| format!("image width {}", m.width))?,
            u32::try_from(m.height).map_err(|_| format!("image height {}", m.height))?,
        );
        let b64 = || base64::engine::general_purpose::STANDARD.encode(&m.data);
        let mut out = vec![];
        let encoding = match m.pixelformat {
            image_t::PIXEL_FORMAT_GRAY => Some("mono8"),
            image_t::PIXEL_FORMAT_RGB => Some("rgb8"),
            image_t::PIXEL_FORMAT_BGR => Some("bgr8"),
            image_t::PIXEL_FORMAT_RGBA => Some("rgba8"),
            image_t::PIXEL_FORMAT_BGRA => Some("bgra8"),
            image_t::PIXEL_FORMAT_LE_GRAY16 => Some("mono16"),
            image_t::PIXEL_FORMAT_MJPEG => None,
            other => {
                return Err(format!(
                    "pixel format {other} has no Foxglove image encoding"
                ))
            }
        };
        match encoding {
            Some(encoding) => {
                let step = u32::try_from(m.row_stride)
                    .map_err(|_| format!("row stride {}", m.row_stride))?;
                if u64::from(step) * u64::from(h) > m.data.len() as u64 {
                    return Err(format!(
                        "{w}x{h} image with row stride {step} needs {} bytes, has {}",
                        u64::from(step) * u64::from(h),
                        m.data.len()
                    ));
                }
                out.push((
                    TOPIC_IMAGE,
                    RAW_IMAGE,
                    to_json(&RawImage {
                        timestamp: ts,
                        frame_id: CAMERA_FRAME.into(),
                        width: w,
                        height: h,
                        encoding: encoding.into(),
                        step,
                        data: b64(),
                    }),
                ));
            }
            None => out.push((
                TOPIC_COMPRESSED,
                COMPRESSED_IMAGE,
                to_json(&CompressedImage {
                    timestamp: ts,
                    frame_id: CAMERA_FRAME.into(),
                    data: b64(),
                    format: "jpeg".into(),
                }),
            )),
        }
        let k = self.intrinsics.or_else(|| {
            self.scene
                .camera
                .filter(|c| c[4] as u32 == w && c[5] as u32 == h)
                .map(|c| [c[0], c[1], c[2], c[3]])
        });
        if let Some([fx, fy, cx, cy]) = k {
            out.push((
                TOPIC_CALIBRATION,
                CAMERA_CALIBRATION,
                to_json(&CameraCalibration {
                    timestamp: ts,
                    frame_id: CAMERA_FRAME.into(),
                    width: w,
                    height: h,
                    distortion_model: "plumb_bob".into(),
                    D: vec![0.0; 5],
                    K: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                    R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    P: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
                }),
            ));
        }
        Ok(out)
    }
}

fn log(ts: Time, level: u8, message: String, name: &str, channel: &str) -> Log {
    Log {
        timestamp: ts,
        level,
        message,
        name: name.to_string(),
        file: channel.to_string(),
        line: 0,
    }
}

fn plan_log(m: &plan_t, ts: Time) -> Log {
    let (status, level) = match m.status {
        plan_t::STATUS_SOLVED => ("solved", INFO),
        plan_t::STATUS_INFEASIBLE => ("infeasible", WARNING),
        plan_t::STATUS_ITERATION_LIMIT => ("stopped at the iteration limit", WARNING),
        plan_t::STATUS_TIMEOUT => ("timed out", WARNING),
        _ => ("in an unknown status", WARNING),
    };
    log(
        ts,
        level,
        format!(
            "plan {} (request {}): {status}, {} knots over {:.2} s, largest residual {:.2e} m / {:.2e} rad, solved in {:.1} ms",
            m.plan_id,
            m.request_id,
            m.num_knots,
            m.t.last().copied().unwrap_or(0.0),
            m.max_position_m,
            m.max_rotation_rad,
            m.solve_time_us as f64 / 1000.0
        ),
        "planner",
        channels::PLAN.name(),
    )
}

// ---- adding the channels to an existing log ----

/// What [`add_to_log`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AddStats {
    /// LCM messages copied (with their JSON copies made again).
    pub messages: u64,
    /// Foxglove messages written.
    pub foxglove_messages: u64,
    /// LCM messages the converter could not use (their raw copies are kept), and why the last
    /// of them could not.
    pub not_converted: u64,
    pub last_reason: Option<String>,
    /// Messages of other encodings in the input (JSON copies and earlier Foxglove channels,
    /// which are made again) left out.
    pub left_out: u64,
    pub attachments: u64,
}

/// Why [`add_to_log`] failed.
#[derive(Debug, thiserror::Error)]
pub enum AddError {
    #[error(transparent)]
    Read(#[from] crate::reader::ReadError),
    #[error(transparent)]
    Write(#[from] crate::writer::WriteError),
    #[error("{} has no apprentice.session metadata: it was not written by apprentice-logger or log2mcap", path.display())]
    NotOurs { path: std::path::PathBuf },
    #[error("cannot move the finished MCAP {} to {}: {reason}", from.display(), to.display())]
    Rename {
        from: std::path::PathBuf,
        to: std::path::PathBuf,
        reason: String,
    },
}

/// Copy the log `input` to `output` with the Foxglove channels added: the session, its
/// attachments (robot and scene, which the conversion uses) and other metadata, every LCM
/// message with its times and sequence, the JSON copies made again. The input must read
/// completely; `output` appears only on success (written to a temporary file first).
pub fn add_to_log(
    input: &std::path::Path,
    output: &std::path::Path,
    catalog: std::sync::Arc<crate::schema::Catalog>,
    opts: &FoxgloveOptions,
) -> Result<AddStats, AddError> {
    use crate::reader::{Item, McapReader};
    use crate::session::{Attachment, Session};
    use crate::writer::{FileWriter, WriterOptions, SESSION_METADATA};
    let mut stats = AddStats::default();
    // Pass 1: session, attachments, other metadata (wherever they are in the file).
    let mut session_meta = None;
    let mut attachments = vec![];
    let mut other_meta = vec![];
    let mut r = McapReader::open(input)?;
    while let Some(item) = r.next_item()? {
        match item {
            Item::Metadata { name, metadata } if name == SESSION_METADATA => {
                session_meta.get_or_insert(metadata);
            }
            Item::Metadata { name, metadata } => other_meta.push((name, metadata)),
            Item::Attachment {
                name,
                media_type,
                data,
                ..
            } => attachments.push(Attachment {
                name,
                media_type,
                data,
            }),
            _ => {}
        }
    }
    let Some(meta) = session_meta else {
        return Err(AddError::NotOurs {
            path: input.to_path_buf(),
        });
    };
    stats.attachments = attachments.len() as u64;
    let session = Session::from_metadata(&meta, attachments);
    let tmp = crate::log2mcap::temp_path(output);
    let result = (|| -> Result<AddStats, AddError> {
        let wopts = WriterOptions {
            foxglove: Some(opts.clone()),
            ..WriterOptions::default()
        };
        let (mut w, _) = FileWriter::create(&tmp, catalog, &session, &wopts)?;
        for (name, m) in &other_meta {
            w.write_metadata(name, m)?;
        }
        let mut r = McapReader::open(input)?;
        while let Some(item) = r.next_item()? {
            if let Item::Message(m) = item {
                if m.channel.message_encoding == "lcm" {
                    w.write(&m.channel.topic, &m.data, m.log_time, Some(m.sequence))?;
                    stats.messages += 1;
                } else {
                    stats.left_out += 1;
                }
            }
        }
        stats.last_reason = w
            .foxglove()
            .and_then(|c| c.last_error())
            .map(|e| e.to_string());
        let fs = w.finish()?;
        stats.foxglove_messages = fs.foxglove_messages;
        stats.not_converted = fs.foxglove_errors;
        Ok(stats)
    })();
    match result {
        Ok(s) => {
            std::fs::rename(&tmp, output).map_err(|e| AddError::Rename {
                from: tmp.clone(),
                to: output.to_path_buf(),
                reason: e.to_string(),
            })?;
            Ok(s)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}
