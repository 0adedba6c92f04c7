//! Contact and wrench model (off unless `--contact` / [`crate::Sim::set_contact`] turns it on),
//! and the scripted external push on a tool (`--push` / [`crate::Sim::add_push`]).
//!
//! # Model
//!
//! Quasi-static, solved once per step and per end effector, translational only:
//!
//! - The **arm is a Cartesian impedance** around where it would be without contact: the tool
//!   point the setpoint (plus the tracking error) gives, `p0`. A deflection `x` of the tool
//!   point from `p0` costs the force `K x + D (x - x_prev) / dt` (`[arm]` stiffness `K`,
//!   damping `D`; `x_prev` the previous step's deflection), so a free arm returns to `p0` with
//!   time constant `D / K`.
//! - Every **contact** `i` is a spring-damper along its normal `n_i` in series with the arm: it
//!   pushes with `f_i = k_i d_i + c_i (d_i - d_i,prev) / dt` while that is positive (no
//!   adhesion), `d_i` the penetration depth, `k_i`, `c_i` its kind's stiffness and damping.
//! - Per step the deflection solves `K x + D (x - x_prev)/dt = F_push + sum_i n_i f_i(x)`: a
//!   3x3 linear system per active set, with the contacts' depths linearised at the current
//!   iterate (planes are exact), iterated until the active set and `x` settle
//!   ([`solve_deflection`]). Pressing the setpoint `s` into a single contact gives
//!   `f = s K k / (K + k)` (springs in series).
//! - The sim then moves the arm's joints by `J+ x` (damped least squares on the end effector's
//!   joint group, like the tracking error), so the joint state shows the deflection; a held
//!   object follows the deflected hand.
//! - Rotation is not deflected: torques are reported but the tool keeps its orientation.
//!
//! # Contacts (kinds and their points)
//!
//! - `table`: the plane `z = table_z` of the scene over the `[table]` `x`, `y` extent (base
//!   frame), normal +z, against the tool point and the 8 corners of a held object's box; only
//!   within `max_depth_m` of the surface (a point far below is under the table, not in it).
//! - `bore_wall`: a held object's axis (object z through its box centre, radius the object's
//!   check radius) inside a `bore` or a `container` of another object: at the two ends of the
//!   axis segment clipped to the hole's height, depth `r + radius - hole radius` when the axis
//!   point is within the hole, normal towards the hole axis.
//! - `hole_edge`: the top face around a bore's mouth or a container's rim (`top_z` / `rim_z`,
//!   within the object's box footprint, outside the hole): the lower end of a held object's
//!   axis whose disk overlaps the face, and the tool point; normal the object's +z, within
//!   `max_depth_m`. Where both a wall and the edge would act on the same end, the one with the
//!   smaller depth does (a peg landing off-axis stands on the edge; one inside the bore presses
//!   the wall). A container's floor is a `hole_edge` plane too.
//! - `door`: the box of every hinged object the end effector does not hold, against the tool
//!   point and a held object's box corners: depth to the nearest face, normal that face's.
//!
//! An object held by two hands has no contacts (its wrench would have to be split).
//!
//! # Wrench
//!
//! The force the environment applies on the tool (contacts plus the push), **in the base
//! frame**, and the torque of the contact forces **about the tool point**, base frame too. The
//! sim reports it per end effector in `robot_state_t.force_torque`: `l_hand_*` for an end
//! effector whose name starts with `left` or `l_`, `r_hand_*` for `right` / `r_` and for the
//! only end effector of a one-armed robot (iiwa14 `flange`, sawyer). Feet fields stay 0.

use crate::error::SimError;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::Path;

/// Stiffness and damping of one contact kind.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spring {
    /// N/m, > 0.
    pub stiffness_n_per_m: f64,
    /// N s/m, >= 0.
    #[serde(default)]
    pub damping_ns_per_m: f64,
}

/// The table: spring plus its extent in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableContact {
    pub stiffness_n_per_m: f64,
    #[serde(default)]
    pub damping_ns_per_m: f64,
    /// `[min, max]` metres, base frame.
    pub x: [f64; 2],
    pub y: [f64; 2],
}

/// The contact model's parameters (`--contact on` takes [`ContactConfig::default`], `--contact
/// FILE` reads a TOML file with these keys; every key is required in a file).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Arm impedance around its setpoint (translational, per end effector).
    pub arm: Spring,
    pub table: TableContact,
    pub bore_wall: Spring,
    pub hole_edge: Spring,
    pub door: Spring,
    /// Deepest penetration that counts as a table / edge contact (beyond it the point is taken
    /// to be under or beside the surface), metres.
    pub max_depth_m: f64,
}

impl Default for ContactConfig {
    /// Arm 2000 N/m and 40 N s/m (a stiff Cartesian impedance controller: 20 ms time
    /// constant); wood table, steel bore wall and edge 50 kN/m, 200 N s/m; a door panel on its
    /// hinge 20 kN/m, 100 N s/m; points up to 2 cm deep.
    fn default() -> Self {
        let hard = Spring {
            stiffness_n_per_m: 50_000.0,
            damping_ns_per_m: 200.0,
        };
        ContactConfig {
            arm: Spring {
                stiffness_n_per_m: 2000.0,
                damping_ns_per_m: 40.0,
            },
            table: TableContact {
                stiffness_n_per_m: 50_000.0,
                damping_ns_per_m: 200.0,
                x: [0.35, 1.2],
                y: [-0.8, 0.8],
            },
            bore_wall: hard,
            hole_edge: hard,
            door: Spring {
                stiffness_n_per_m: 20_000.0,
                damping_ns_per_m: 100.0,
            },
            max_depth_m: 0.02,
        }
    }
}

fn bad(field: &'static str, value: f64, reason: &'static str) -> SimError {
    SimError::Contact {
        field: field.to_string(),
        value,
        reason,
    }
}

fn check_spring(
    s: &Spring,
    stiffness: &'static str,
    damping: &'static str,
) -> Result<(), SimError> {
    if !(s.stiffness_n_per_m.is_finite() && s.stiffness_n_per_m > 0.0) {
        return Err(bad(
            stiffness,
            s.stiffness_n_per_m,
            "must be finite and > 0",
        ));
    }
    if !(s.damping_ns_per_m.is_finite() && s.damping_ns_per_m >= 0.0) {
        return Err(bad(damping, s.damping_ns_per_m, "must be finite and >= 0"));
    }
    Ok(())
}

impl ContactConfig {
    /// Every stiffness finite and > 0, every damping finite and >= 0, the table's extent
    /// ordered, `max_depth_m` > 0.
    pub fn validate(&self) -> Result<(), SimError> {
        check_spring(&self.arm, "arm.stiffness_n_per_m", "arm.damping_ns_per_m")?;
        check_spring(
            &self.table.spring(),
            "table.stiffness_n_per_m",
            "table.damping_ns_per_m",
        )?;
        check_spring(
            &self.bore_wall,
            "bore_wall.stiffness_n_per_m",
            "bore_wall.damping_ns_per_m",
        )?;
        check_spring(
            &self.hole_edge,
            "hole_edge.stiffness_n_per_m",
            "hole_edge.damping_ns_per_m",
        )?;
        check_spring(
            &self.door,
            "door.stiffness_n_per_m",
            "door.damping_ns_per_m",
        )?;
        for (field, r) in [("table.x", self.table.x), ("table.y", self.table.y)] {
            if !(r[0].is_finite() && r[1].is_finite()) {
                return Err(bad(field, f64::NAN, "must be finite"));
            }
            if r[0] >= r[1] {
                return Err(bad(field, r[0], "min must be < max"));
            }
        }
        if !(self.max_depth_m.is_finite() && self.max_depth_m > 0.0) {
            return Err(bad(
                "max_depth_m",
                self.max_depth_m,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    /// A contact TOML file's text, parsed and validated; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<ContactConfig, SimError> {
        let cfg: ContactConfig = toml::from_str(text).map_err(|e| SimError::ContactFile {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// `none` (off: `None`), `on` (the defaults) or the path of a contact TOML file.
    pub fn parse_spec(spec: &str) -> Result<Option<ContactConfig>, SimError> {
        match spec {
            "" | "none" => Ok(None),
            "on" => Ok(Some(ContactConfig::default())),
            path => {
                let text = std::fs::read_to_string(Path::new(path)).map_err(|e| {
                    SimError::ContactFile {
                        path: path.to_string(),
                        message: e.to_string(),
                    }
                })?;
                ContactConfig::from_toml_str(&text, path).map(Some)
            }
        }
    }
}

impl TableContact {
    pub fn spring(&self) -> Spring {
        Spring {
            stiffness_n_per_m: self.stiffness_n_per_m,
            damping_ns_per_m: self.damping_ns_per_m,
        }
    }
}

/// A scripted external force on one end effector's tool point (a "hand" pushing it).
#[derive(Debug, Clone, PartialEq)]
pub struct Push {
    pub effector: String,
    /// N, base frame.
    pub force: Vector3<f64>,
    /// Seconds of sim time after the last reset (or the start) when it begins.
    pub start_s: f64,
    pub duration_s: f64,
}

impl Push {
    /// `EFFECTOR:FX,FY,FZ:START_S:DURATION_S`, e.g. `right:0,20,0:1.0:0.5` (20 N along +y from
    /// 1 s after the reset for 0.5 s).
    pub fn parse(spec: &str) -> Result<Push, SimError> {
        let err = |reason| SimError::PushSpec {
            spec: spec.to_string(),
            reason,
        };
        let parts: Vec<&str> = spec.split(':').collect();
        if parts.len() != 4 {
            return Err(err("expected 4 ':'-separated fields"));
        }
        if parts[0].is_empty() {
            return Err(err("empty EFFECTOR"));
        }
        let num = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        let f: Vec<f64> = parts[1]
            .split(',')
            .map(|s| num(s).ok_or_else(|| err("FX,FY,FZ must be 3 finite numbers")))
            .collect::<Result<_, _>>()?;
        if f.len() != 3 {
            return Err(err("FX,FY,FZ must be 3 finite numbers"));
        }
        let start_s = num(parts[2])
            .filter(|v| *v >= 0.0)
            .ok_or_else(|| err("START_S must be a number >= 0"))?;
        let duration_s = num(parts[3])
            .filter(|v| *v > 0.0)
            .ok_or_else(|| err("DURATION_S must be a number > 0"))?;
        Ok(Push {
            effector: parts[0].to_string(),
            force: Vector3::new(f[0], f[1], f[2]),
            start_s,
            duration_s,
        })
    }

    /// Whether the push acts at `t` seconds after the reset.
    pub fn active_at(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

/// Which contact kind a [`ContactPoint`] is (selects its spring).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ContactKind {
    Table,
    BoreWall,
    HoleEdge,
    Door,
}

impl ContactConfig {
    pub fn spring(&self, kind: ContactKind) -> Spring {
        match kind {
            ContactKind::Table => self.table.spring(),
            ContactKind::BoreWall => self.bore_wall,
            ContactKind::HoleEdge => self.hole_edge,
            ContactKind::Door => self.door,
        }
    }
}

/// One contact at the current deflection: identity (to find its previous depth), where it
/// touches, how deep and along which unit normal (the direction it pushes the tool).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    pub kind: ContactKind,
    /// (object index or `usize::MAX` for the table, point index).
    pub key: (usize, usize),
    pub point: Vector3<f64>,
    pub depth: f64,
    pub normal: Vector3<f64>,
}

/// A contact that pushes in the solution, with its force magnitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveContact {
    pub contact: ContactPoint,
    pub force_n: f64,
}

/// The solved step of one end effector.
#[derive(Debug, Clone, PartialEq)]
pub struct Deflection {
    /// Tool point displacement from where the setpoint puts it, base frame, metres.
    pub x: Vector3<f64>,
    pub active: Vec<ActiveContact>,
    /// Sum of the contact forces (without the push), base frame, N.
    pub contact_force: Vector3<f64>,
}

/// Newton iterations on the active set at most (the piecewise-linear problems here settle in
/// 2-4).
pub const MAX_ITERATIONS: usize = 50;

/// Solve one end effector's deflection (see the module docs). `contacts(x)` lists the contacts
/// with the tool deflected by `x`; `prev_depth(kind, key)` is a contact's depth at the last
/// step (`None`: it is new, taken as 0); `dt` seconds (0: no damping).
pub fn solve_deflection(
    cfg: &ContactConfig,
    push: Vector3<f64>,
    x_prev: Vector3<f64>,
    dt: f64,
    contacts: &mut dyn FnMut(&Vector3<f64>) -> Vec<ContactPoint>,
    prev_depth: &dyn Fn(&ContactPoint) -> Option<f64>,
) -> Deflection {
    let inv_dt = if dt > 0.0 { 1.0 / dt } else { 0.0 };
    let k_arm = cfg.arm.stiffness_n_per_m;
    let d_arm = cfg.arm.damping_ns_per_m * inv_dt;
    let mut x = x_prev;
    let mut last_active: Vec<(ContactKind, (usize, usize))> = Vec::new();
    for _ in 0..MAX_ITERATIONS {
        let cs = contacts(&x);
        let mut a = Matrix3::identity() * (k_arm + d_arm);
        let mut b = push + x_prev * d_arm;
        let mut active = Vec::new();
        for c in &cs {
            let s = cfg.spring(c.kind);
            let kd = s.stiffness_n_per_m + s.damping_ns_per_m * inv_dt;
            let dp = prev_depth(c).unwrap_or(0.0);
            let f = kd * c.depth - s.damping_ns_per_m * inv_dt * dp;
            if c.depth > 0.0 && f > 0.0 {
                // depth(x') = depth - n . (x' - x) = g - n . x'
                let g = c.depth + c.normal.dot(&x);
                a += c.normal * c.normal.transpose() * kd;
                b += c.normal * (kd * g - s.damping_ns_per_m * inv_dt * dp);
                active.push((c.kind, c.key));
            }
        }
        let Some(inv) = a.try_inverse() else { break };
        let next = inv * b;
        let settled = (next - x).norm() < 1e-12 && active == last_active;
        x = next;
        last_active = active;
        if settled {
            break;
        }
    }
    // Forces at the solution.
    let mut out = Vec::new();
    let mut total = Vector3::zeros();
    for c in contacts(&x) {
        let s = cfg.spring(c.kind);
        let dp = prev_depth(&c).unwrap_or(0.0);
        let f = s.stiffness_n_per_m * c.depth + s.damping_ns_per_m * inv_dt * (c.depth - dp);
        if c.depth > 0.0 && f > 0.0 {
            total += c.normal * f;
            out.push(ActiveContact {
                contact: c,
                force_n: f,
            });
        }
    }
    Deflection {
        x,
        active: out,
        contact_force: total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(x: &Vector3<f64>, p0: f64, n: Vector3<f64>, key: usize) -> ContactPoint {
        // a plane through p0 * n with normal n, the tool point at the origin + x
        ContactPoint {
            kind: ContactKind::Table,
            key: (usize::MAX, key),
            point: *x,
            depth: p0 - n.dot(x),
            normal: n,
        }
    }

    #[test]
    fn series_springs_and_two_walls() {
        let cfg = ContactConfig::default();
        // Setpoint 1 cm into a floor: static force = 0.01 K k / (K + k).
        let d = solve_deflection(
            &cfg,
            Vector3::zeros(),
            Vector3::zeros(),
            0.0,
            &mut |x| vec![plane(x, 0.01, Vector3::z(), 0)],
            &|_| None,
        );
        let (k, kt) = (2000.0, 50_000.0);
        let want = 0.01 * k * kt / (k + kt);
        assert!((d.contact_force.z - want).abs() < 1e-9, "{d:?}");
        assert!((d.x.z * k - want).abs() < 1e-9);
        assert_eq!(d.active.len(), 1);
        // Not touching: no force, no deflection.
        let d = solve_deflection(
            &cfg,
            Vector3::zeros(),
            Vector3::zeros(),
            0.01,
            &mut |x| vec![plane(x, -0.001, Vector3::z(), 0)],
            &|_| None,
        );
        assert_eq!(d.x, Vector3::zeros());
        assert!(d.active.is_empty());
        // A push into a floor from above: the floor takes most of it.
        let d = solve_deflection(
            &cfg,
            Vector3::new(10.0, 0.0, -20.0),
            Vector3::zeros(),
            0.0,
            &mut |x| vec![plane(x, 0.0, Vector3::z(), 0)],
            &|_| None,
        );
        assert!((d.x.x - 10.0 / k).abs() < 1e-12);
        assert!((d.contact_force.z - 20.0 * kt / (k + kt)).abs() < 1e-9);
        // A push pulling away from the floor: contact released (no adhesion).
        let d = solve_deflection(
            &cfg,
            Vector3::new(0.0, 0.0, 20.0),
            Vector3::zeros(),
            0.0,
            &mut |x| vec![plane(x, 0.001, Vector3::z(), 0)],
            &|_| None,
        );
        assert!(d.active.is_empty());
        assert!((d.x.z - 0.01).abs() < 1e-12);
    }

    #[test]
    fn damping_is_first_order_and_settles_to_the_static_value() {
        let cfg = ContactConfig::default();
        let dt = 0.01;
        let f = Vector3::new(0.0, 20.0, 0.0);
        let mut x = Vector3::zeros();
        let tau = cfg.arm.damping_ns_per_m / cfg.arm.stiffness_n_per_m;
        // implicit Euler of D x' + K x = F: x_n = F/K (1 - (1 + dt/tau)^-n)
        for n in 1..=50 {
            x = solve_deflection(&cfg, f, x, dt, &mut |_| Vec::new(), &|_| None).x;
            let want = 20.0 / 2000.0 * (1.0 - (1.0 + dt / tau).powi(-n));
            assert!((x.y - want).abs() < 1e-12, "step {n}: {} vs {want}", x.y);
        }
        assert!((x.y - 0.01).abs() < 1e-9);
    }

    #[test]
    fn configs_parse_and_validate_by_field() {
        let d = ContactConfig::default();
        d.validate().unwrap();
        let text = r#"
max_depth_m = 0.02
arm = { stiffness_n_per_m = 1000.0, damping_ns_per_m = 10.0 }
table = { stiffness_n_per_m = 30000.0, x = [0.3, 1.0], y = [-0.5, 0.5] }
bore_wall = { stiffness_n_per_m = 40000.0 }
hole_edge = { stiffness_n_per_m = 40000.0 }
door = { stiffness_n_per_m = 10000.0, damping_ns_per_m = 5.0 }
"#;
        let c = ContactConfig::from_toml_str(text, "c.toml").unwrap();
        assert_eq!(c.arm.stiffness_n_per_m, 1000.0);
        assert_eq!(c.table.damping_ns_per_m, 0.0);
        assert_eq!(c.table.x, [0.3, 1.0]);
        let e = ContactConfig::from_toml_str(&text.replace("door =", "dor ="), "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.toml") && e.contains("dor"), "{e}");
        for (from, to, field) in [
            ("1000.0, damping", "-1.0, damping", "arm.stiffness_n_per_m"),
            ("5.0 }", "-5.0 }", "door.damping_ns_per_m"),
            ("[0.3, 1.0]", "[1.0, 0.3]", "table.x"),
            ("max_depth_m = 0.02", "max_depth_m = 0.0", "max_depth_m"),
        ] {
            match ContactConfig::from_toml_str(&text.replace(from, to), "c.toml") {
                Err(SimError::Contact { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{from} -> {to}: {other:?}"),
            }
        }
        assert_eq!(ContactConfig::parse_spec("none").unwrap(), None);
        assert_eq!(ContactConfig::parse_spec("on").unwrap(), Some(d));
        assert!(matches!(
            ContactConfig::parse_spec("/no/such/contact.toml"),
            Err(SimError::ContactFile { .. })
        ));
    }

    #[test]
    fn push_specs() {
        let p = Push::parse("right:0,20,0:1.5:0.5").unwrap();
        assert_eq!(p.effector, "right");
        assert_eq!(p.force, Vector3::new(0.0, 20.0, 0.0));
        assert!(!p.active_at(1.49) && p.active_at(1.5) && p.active_at(1.99) && !p.active_at(2.0));
        for bad in [
            "right",
            ":0,0,1:0:1",
            "right:0,1:0:1",
            "right:0,1,x:0:1",
            "right:0,0,1:-1:1",
            "right:0,0,1:0:0",
            "right:0,0,1:0:1:2",
            "right:0,0,inf:0:1",
        ] {
            assert!(
                matches!(Push::parse(bad), Err(SimError::PushSpec { .. })),
                "{bad}"
            );
        }
    }
}
