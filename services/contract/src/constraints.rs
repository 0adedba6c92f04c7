//! The C-LEARN constraint catalogue: what a learned keyframe asks of an end effector.
//!
//! Every constraint on an end effector is expressed in a *goal frame* ([`GoalFrame`]): a frame
//! reference (an object, the previous keyframe, or a fixed world pose once resolved) optionally rotated
//! by a free angle `θ` about a symmetry axis. With `F(θ) = resolve(frame) · Rot(free_axis, θ)` and the
//! end-effector pose `E` in the world, each constraint bounds `F(θ)⁻¹ · E`. All constraints of one
//! effector goal share the same `θ`, which the planner may choose freely (any value is a valid grasp of
//! a symmetric object).
//!
//! The types are plain serde structs so the planner can consume them directly; each constraint has a
//! `residual` that reports, in metres and radians, by how much a pose violates it (0 when satisfied).

use nalgebra::{Isometry3, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::pose::{angle_between, axis_angle, from_rpy, rpy, Pose};

/// An end-effector role ("left", "right", or "hand" for role-agnostic single-effector KB entries).
/// Mapped to a robot's end-effector frame only when a request is made ([`crate::clearn::EffectorMap`]).
pub type Role = String;

/// Where a goal frame is anchored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FrameRef {
    /// The world frame.
    World,
    /// A fixed frame at a world pose: what a resolved planner request carries.
    Fixed { pose: Pose },
    /// The object a KB entry was learned for; bound to a scene object when the entry is used.
    EntryObject,
    /// A scene object by instance name, resolved from its current perceived pose.
    Object { name: String },
    /// The pose reached by effector `role` at the previous keyframe of the task.
    PreviousKeyframe { role: Role },
}

/// A frame reference plus an optional free rotation axis (in that frame, through its origin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GoalFrame {
    pub frame: FrameRef,
    /// Symmetry axis of the object: the goal frame may be rotated by any angle about it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free_axis: Option<[f64; 3]>,
}

impl GoalFrame {
    /// `F(θ)` given the resolved pose of `frame`.
    pub fn at(&self, frame_pose: &Pose, theta: f64) -> Pose {
        match &self.free_axis {
            Some(axis) => {
                frame_pose.compose(&Pose::from_parts(Vector3::zeros(), axis_angle(axis, theta)))
            }
            None => *frame_pose,
        }
    }
}

/// A closed interval `[lo, hi]`, serialised as a two-element array.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl JsonSchema for Interval {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Interval".into()
    }
    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let mut s = <[f64; 2]>::json_schema(generator);
        s.insert(
            "description".into(),
            "A closed interval [lo, hi] (metres or radians as the field says).".into(),
        );
        s
    }
}

impl From<[f64; 2]> for Interval {
    fn from(v: [f64; 2]) -> Self {
        Interval { lo: v[0], hi: v[1] }
    }
}

impl From<Interval> for [f64; 2] {
    fn from(i: Interval) -> Self {
        [i.lo, i.hi]
    }
}

impl Interval {
    pub const FREE_ANGLE: Interval = Interval {
        lo: -std::f64::consts::PI,
        hi: std::f64::consts::PI,
    };

    pub fn symmetric(half: f64) -> Interval {
        Interval {
            lo: -half,
            hi: half,
        }
    }

    /// How far `v` lies outside the interval (0 inside).
    pub fn excess(&self, v: f64) -> f64 {
        if v < self.lo {
            self.lo - v
        } else if v > self.hi {
            v - self.hi
        } else {
            0.0
        }
    }

    pub fn contains(&self, other: &Interval) -> bool {
        self.lo <= other.lo && self.hi >= other.hi
    }

    pub fn is_free_angle(&self) -> bool {
        self.lo <= -std::f64::consts::PI + 1e-9 && self.hi >= std::f64::consts::PI - 1e-9
    }
}

/// Violation of a constraint by a pose: 0 in both fields when satisfied.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Residual {
    pub position_m: f64,
    pub rotation_rad: f64,
}

impl Residual {
    pub fn is_satisfied(&self, eps: f64) -> bool {
        self.position_m <= eps && self.rotation_rad <= eps
    }
}

/// Task Space Region (Berenson et al.): `E_f = origin · Trans(d) · RPY(r) · ee_offset` with `d` in
/// `position_bounds_m` and `r` in `rpy_bounds_rad` (extrinsic roll about x, pitch about y, yaw about z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Tsr {
    /// `T_f^w`: the TSR frame in the goal frame.
    pub origin: Pose,
    /// `T_w^e`: the end-effector offset in the TSR frame.
    pub ee_offset: Pose,
    pub position_bounds_m: [Interval; 3],
    pub rpy_bounds_rad: [Interval; 3],
}

impl Tsr {
    /// Violation by the end-effector pose `ee` expressed in the goal frame.
    pub fn residual(&self, ee: &Pose) -> Residual {
        let tw: Isometry3<f64> =
            self.origin.iso().inverse() * ee.iso() * self.ee_offset.iso().inverse();
        let d = tw.translation.vector;
        let r = rpy(&tw.rotation);
        let mut pos2 = 0.0;
        let mut rot2 = 0.0;
        for i in 0..3 {
            pos2 += self.position_bounds_m[i].excess(d[i]).powi(2);
            if !self.rpy_bounds_rad[i].is_free_angle() {
                rot2 += self.rpy_bounds_rad[i].excess(r[i]).powi(2);
            }
        }
        Residual {
            position_m: pos2.sqrt(),
            rotation_rad: rot2.sqrt(),
        }
    }

    /// The pose at the centre of the bounds, in the goal frame.
    pub fn nominal(&self) -> Pose {
        let mid = |i: &Interval| {
            if i.is_free_angle() {
                0.0
            } else {
                0.5 * (i.lo + i.hi)
            }
        };
        let d = Vector3::new(
            mid(&self.position_bounds_m[0]),
            mid(&self.position_bounds_m[1]),
            mid(&self.position_bounds_m[2]),
        );
        let r = from_rpy([
            mid(&self.rpy_bounds_rad[0]),
            mid(&self.rpy_bounds_rad[1]),
            mid(&self.rpy_bounds_rad[2]),
        ]);
        self.origin
            .compose(&Pose::from_parts(d, r))
            .compose(&self.ee_offset)
    }
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum AxisRelation {
    Parallel,
    Perpendicular,
}

/// CAD posture constraint: `effector_axis` (in the end-effector frame) is parallel (same direction) or
/// perpendicular to `frame_axis` (in the goal frame), within `tolerance_rad`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AxisLock {
    pub effector_axis: [f64; 3],
    pub frame_axis: [f64; 3],
    pub relation: AxisRelation,
    pub tolerance_rad: f64,
}

impl AxisLock {
    /// Angular deviation from the ideal relation for `ee` in the goal frame (ignores the tolerance).
    pub fn deviation(&self, ee: &Pose) -> f64 {
        let a = ee.rotation() * Vector3::from(self.effector_axis);
        let b = Vector3::from(self.frame_axis);
        let ang = angle_between(&a, &b);
        match self.relation {
            AxisRelation::Parallel => ang,
            AxisRelation::Perpendicular => (ang - std::f64::consts::FRAC_PI_2).abs(),
        }
    }

    pub fn residual(&self, ee: &Pose) -> Residual {
        Residual {
            position_m: 0.0,
            rotation_rad: (self.deviation(ee) - self.tolerance_rad).max(0.0),
        }
    }

    /// Identity of the lock ignoring its tolerance: signed axis indices when both are basis vectors.
    pub fn key(&self) -> (AxisRelation, [i8; 3], [i8; 3]) {
        let q = |v: &[f64; 3]| v.map(|c| c.round().clamp(-1.0, 1.0) as i8);
        (self.relation, q(&self.effector_axis), q(&self.frame_axis))
    }
}

/// A pose target in the goal frame. `orientation_tolerance_rad = None` leaves the orientation free
/// (it may still be restricted by axis locks of the same goal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseTarget {
    pub pose: Pose,
    pub position_tolerance_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_tolerance_rad: Option<f64>,
}

impl PoseTarget {
    pub fn residual(&self, ee: &Pose) -> Residual {
        let dp = (ee.translation() - self.pose.translation()).norm();
        let rot = match self.orientation_tolerance_rad {
            Some(tol) => (ee.rotation().angle_to(&self.pose.rotation()) - tol).max(0.0),
            None => 0.0,
        };
        Residual {
            position_m: (dp - self.position_tolerance_m).max(0.0),
            rotation_rad: rot,
        }
    }
}

/// A keyframe constraint on one end effector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Constraint {
    Tsr(Tsr),
    AxisLock(AxisLock),
    PoseTarget(PoseTarget),
}

impl Constraint {
    /// Violation by `ee` expressed in the goal frame.
    pub fn residual(&self, ee: &Pose) -> Residual {
        match self {
            Constraint::Tsr(t) => t.residual(ee),
            Constraint::AxisLock(a) => a.residual(ee),
            Constraint::PoseTarget(p) => p.residual(ee),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Constraint::Tsr(_) => "tsr",
            Constraint::AxisLock(_) => "axis_lock",
            Constraint::PoseTarget(_) => "pose_target",
        }
    }
}

/// Path constraint on a segment: every knot's end-effector origin lies within `lateral_tolerance_m`
/// of the straight line from the segment's start pose to its goal; with `orientation_tolerance_rad`
/// set, the orientation stays within that angle of the start orientation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MoveInLine {
    pub lateral_tolerance_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_tolerance_rad: Option<f64>,
}

impl MoveInLine {
    /// The point of the segment from `start` to `end` closest to `p` (all in one frame).
    pub fn closest_point(start: &Pose, end: &Pose, p: &Vector3<f64>) -> Vector3<f64> {
        let a = start.translation();
        let ab = end.translation() - a;
        let t = if ab.norm_squared() > 1e-18 {
            ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        a + ab * t
    }

    /// Violation by a knot pose, given the start and end poses of the line (all in one frame).
    pub fn residual(&self, start: &Pose, end: &Pose, knot: &Pose) -> Residual {
        let p = knot.translation();
        let lateral = (p - Self::closest_point(start, end, &p)).norm();
        let rot = match self.orientation_tolerance_rad {
            Some(tol) => (knot.rotation().angle_to(&start.rotation()) - tol).max(0.0),
            None => 0.0,
        };
        Residual {
            position_m: (lateral - self.lateral_tolerance_m).max(0.0),
            rotation_rad: rot,
        }
    }
}

/// Gripper command/state at a keyframe.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Gripper {
    Open,
    Closed,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::basis;

    #[test]
    fn tsr_residual_measures_excess() {
        let tsr = Tsr {
            origin: Pose::IDENTITY,
            ee_offset: Pose::IDENTITY,
            position_bounds_m: [
                Interval::symmetric(0.01),
                Interval::symmetric(0.0),
                Interval::symmetric(0.05),
            ],
            rpy_bounds_rad: [
                Interval::FREE_ANGLE,
                Interval::symmetric(0.1),
                Interval::symmetric(0.1),
            ],
        };
        let inside = Pose::from_parts(
            Vector3::new(0.005, 0.0, -0.04),
            axis_angle(&basis(0, 1.0), 2.0),
        );
        assert_eq!(tsr.residual(&inside), Residual::default());
        let outside = Pose::from_parts(
            Vector3::new(0.0, 0.03, 0.0),
            axis_angle(&basis(2, 1.0), 0.3),
        );
        let r = tsr.residual(&outside);
        assert!((r.position_m - 0.03).abs() < 1e-12);
        assert!((r.rotation_rad - 0.2).abs() < 1e-9);
    }

    #[test]
    fn axis_lock_deviation_parallel_and_perpendicular() {
        let ee = Pose::from_parts(Vector3::zeros(), axis_angle(&basis(1, 1.0), 0.1));
        let par = AxisLock {
            effector_axis: basis(2, 1.0),
            frame_axis: basis(2, 1.0),
            relation: AxisRelation::Parallel,
            tolerance_rad: 0.05,
        };
        assert!((par.deviation(&ee) - 0.1).abs() < 1e-12);
        assert!((par.residual(&ee).rotation_rad - 0.05).abs() < 1e-12);
        let perp = AxisLock {
            frame_axis: basis(0, 1.0),
            relation: AxisRelation::Perpendicular,
            ..par
        };
        assert!((perp.deviation(&ee) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn move_in_line_lateral_distance() {
        let start = Pose::IDENTITY;
        let end = Pose::from_parts(
            Vector3::new(0.0, 0.0, 0.2),
            nalgebra::UnitQuaternion::identity(),
        );
        let knot = Pose::from_parts(
            Vector3::new(0.03, 0.0, 0.1),
            axis_angle(&basis(0, 1.0), 0.2),
        );
        let line = MoveInLine {
            lateral_tolerance_m: 0.01,
            orientation_tolerance_rad: Some(0.05),
        };
        let r = line.residual(&start, &end, &knot);
        assert!((r.position_m - 0.02).abs() < 1e-12);
        assert!((r.rotation_rad - 0.15).abs() < 1e-12);
    }

    #[test]
    fn constraint_json_is_tagged() {
        let c = Constraint::PoseTarget(PoseTarget {
            pose: Pose::IDENTITY,
            position_tolerance_m: 0.005,
            orientation_tolerance_rad: None,
        });
        let s = serde_json::to_string(&c).unwrap();
        assert!(s.starts_with(r#"{"type":"pose_target""#), "{s}");
        let back: Constraint = serde_json::from_str(&s).unwrap();
        assert_eq!(back, c);
    }
}
