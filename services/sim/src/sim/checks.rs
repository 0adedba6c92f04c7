//! The physical success checks, per [`Task`], and the running values they keep since a reset
//! (wall clearance while extracting, tray tilt, a legged robot's balance). Thresholds come from
//! the scene's `[checks]`.

use super::{pose_to_iso, Sim};
use apprentice_lcmtypes::apprentice::sim_check_t;
use apprentice_scene::Task;
use nalgebra::{Isometry3, Point3, Vector2, Vector3};

/// Running values of the success checks since the last reset.
#[derive(Debug, Clone, Default)]
pub(super) struct Accumulators {
    max_wall_offset_m: f64,
    max_tray_tilt_rad: f64,
    /// Legged robots: centre of mass outside the support polygon (m), foot drift (m).
    max_com_outside_m: f64,
    max_foot_drift_m: f64,
    /// Pour: the cup's largest tilt from upright (deg) while the tool was not over the plate.
    pub(super) max_tilt_away_deg: f64,
    /// Place: the tool point's deepest entry below the obstacle's top inside its box (m).
    pub(super) max_obstacle_depth_m: f64,
}

/// How a check's value must compare with its threshold (`sim_check_t.relation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Relation {
    AtMost,
    Greater,
    AtLeast,
    Equal,
}

impl Relation {
    fn holds(self, value: f64, threshold: f64) -> bool {
        match self {
            Relation::AtMost => value <= threshold,
            Relation::Greater => value > threshold,
            Relation::AtLeast => value >= threshold,
            Relation::Equal => (value - threshold).abs() < 1e-12,
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Relation::AtMost => "<=",
            Relation::Greater => ">",
            Relation::AtLeast => ">=",
            Relation::Equal => "==",
        }
    }
}

pub(super) fn check(
    name: &str,
    value: f64,
    rel: Relation,
    threshold: f64,
    detail: &str,
) -> sim_check_t {
    sim_check_t {
        name: name.to_string(),
        ok: rel.holds(value, threshold),
        value,
        threshold,
        relation: rel.symbol().to_string(),
        detail: detail.to_string(),
    }
}

/// The cylinder's axis end points in the box frame (lower, upper), the cylinder's radius, and
/// the bore's radius and mouth height.
struct CylinderInBore {
    lower: Point3<f64>,
    upper: Point3<f64>,
    cylinder_radius: f64,
    bore_radius: f64,
    mouth_z: f64,
}

/// Angle between an object's z axis and the base z axis.
fn tilt(pose: &Isometry3<f64>) -> f64 {
    let z = pose.rotation * Vector3::z();
    z.z.clamp(-1.0, 1.0).acos()
}

impl Sim {
    /// The task's physical success checks, now; plus the balance checks of a robot with support
    /// contacts.
    pub fn checks(&self) -> Vec<sim_check_t> {
        let mut out = match self.scene.task {
            Some(Task::PickDrop) => self.pick_drop_checks(),
            Some(Task::Extract) => self.extract_checks(),
            Some(Task::DoorButton) => self.door_button_checks(),
            Some(Task::Tray) => self.tray_checks(),
            Some(Task::Pour) => self.pour_checks(),
            Some(Task::Place) => self.place_checks(),
            None => Vec::new(),
        };
        if self.support.is_some() {
            out.extend(self.balance_checks());
        }
        out.extend(self.collision_checks());
        out
    }

    /// Update the running values after a step.
    pub(super) fn update_accumulators(&mut self) {
        if let Some(sup) = &self.support {
            if let Ok(c) = self.robot.model.center_of_mass(&self.fk) {
                let out = sup.polygon.excess(&Vector2::new(c.x, c.y));
                self.acc.max_com_outside_m = self.acc.max_com_outside_m.max(out);
            }
            for (f, home) in &sup.feet {
                if let Ok(p) = self.fk.pose(*f) {
                    let d = (pose_to_iso(&p).translation.vector - home.translation.vector).norm();
                    self.acc.max_foot_drift_m = self.acc.max_foot_drift_m.max(d);
                }
            }
        }
        match self.scene.task {
            Some(Task::Extract) => {
                if let Some(off) = self.wall_offset() {
                    self.acc.max_wall_offset_m = self.acc.max_wall_offset_m.max(off);
                }
            }
            Some(Task::Tray) => {
                if let Some(t) = self.first_of_type("tray") {
                    if self.lift(t) > 0.01 {
                        self.acc.max_tray_tilt_rad =
                            self.acc.max_tray_tilt_rad.max(tilt(&self.objects[t].pose));
                    }
                }
            }
            Some(Task::Pour) => self.update_pour(),
            Some(Task::Place) => self.update_place(),
            Some(Task::PickDrop | Task::DoorButton) | None => {}
        }
    }

    pub(super) fn first_of_type(&self, ty: &str) -> Option<usize> {
        self.scene
            .objects
            .iter()
            .position(|o| o.object_type() == ty)
    }

    /// Height of object `i` above where it was at the reset.
    fn lift(&self, i: usize) -> f64 {
        self.objects[i].pose.translation.z - self.objects[i].initial.translation.z
    }

    /// Pick-drop: the cylinder released inside the container.
    fn pick_drop_checks(&self) -> Vec<sim_check_t> {
        let (Some(cy), Some(co)) = (
            self.first_of_type("cylinder"),
            self.first_of_type("container"),
        ) else {
            return Vec::new();
        };
        let Some(container) = self.scene.objects[co].container else {
            return Vec::new();
        };
        let cylinder = &self.objects[cy].body;
        let local = self.objects[co].pose.inverse() * self.objects[cy].pose;
        let radial = local.translation.x.hypot(local.translation.y);
        let bottom = local.translation.z - cylinder.bottom_below_origin(&local);
        vec![
            check(
                "cylinder_released",
                self.objects[cy].holders.len() as f64,
                Relation::Equal,
                0.0,
                "hands holding the cylinder",
            ),
            check(
                "cylinder_radial_offset_m",
                radial,
                Relation::AtMost,
                container.inner_radius - cylinder.radius,
                "cylinder axis from the container axis",
            ),
            check(
                "cylinder_bottom_below_rim_m",
                container.rim_z - bottom,
                Relation::Greater,
                0.0,
                "rim height minus the cylinder's lowest point (container frame)",
            ),
        ]
    }

    /// Extraction: the cylinder out of the bore, never having touched its wall.
    fn extract_checks(&self) -> Vec<sim_check_t> {
        let Some(c) = self.cylinder_in_box() else {
            return Vec::new();
        };
        vec![
            check(
                "cylinder_above_bore_m",
                c.lower.z - c.mouth_z,
                Relation::AtLeast,
                self.scene.checks.extract_clear_m,
                "cylinder's lowest axis point above the bore mouth",
            ),
            check(
                "max_wall_offset_m",
                self.acc.max_wall_offset_m,
                Relation::AtMost,
                c.bore_radius - c.cylinder_radius,
                "largest axis offset inside the bore since reset (> clearance = touched the wall)",
            ),
        ]
    }

    /// Door and button: the door open far enough, the button pressed since the reset.
    fn door_button_checks(&self) -> Vec<sim_check_t> {
        let objects = &self.scene.objects;
        let door = objects
            .iter()
            .position(|o| o.object_type() == "door" && o.hinge.is_some());
        let button = objects
            .iter()
            .position(|o| o.object_type() == "button" && o.button.is_some());
        let mut out = Vec::new();
        if let Some(d) = door {
            out.push(check(
                "door_angle_deg",
                self.objects[d].angle.to_degrees(),
                Relation::AtLeast,
                self.scene.checks.door_open_deg,
                "door opening angle",
            ));
        }
        if let Some(b) = button {
            out.push(check(
                "button_pressed",
                f64::from(u8::from(self.objects[b].was_pressed)),
                Relation::Equal,
                1.0,
                "button pressed since reset",
            ));
        }
        out
    }

    /// Tray: lifted far enough, level throughout.
    fn tray_checks(&self) -> Vec<sim_check_t> {
        let Some(t) = self.first_of_type("tray") else {
            return Vec::new();
        };
        let c = &self.scene.checks;
        vec![
            check(
                "tray_lift_m",
                self.lift(t),
                Relation::AtLeast,
                c.tray_lift_m,
                "tray height above its start",
            ),
            check(
                "max_tilt_deg",
                self.acc.max_tray_tilt_rad.to_degrees(),
                Relation::AtMost,
                c.tray_tilt_deg,
                "largest tilt from level while lifted since reset",
            ),
        ]
    }

    /// A robot with support contacts: balanced over its feet, feet where they stood.
    fn balance_checks(&self) -> Vec<sim_check_t> {
        vec![
            check(
                "max_com_outside_support_m",
                self.acc.max_com_outside_m,
                Relation::AtMost,
                0.0,
                "largest distance of the centre of mass (ground projection) outside the feet's support polygon since reset (> 0 = fell)",
            ),
            check(
                "max_foot_drift_m",
                self.acc.max_foot_drift_m,
                Relation::AtMost,
                self.scene.checks.foot_drift_m,
                "largest displacement of a foot from where it stood at the reset",
            ),
        ]
    }

    /// The cylinder's axis in the frame of the box with the bore.
    fn cylinder_in_box(&self) -> Option<CylinderInBore> {
        let b = self
            .scene
            .objects
            .iter()
            .position(|o| o.object_type() == "box" && o.bore.is_some())
            .or_else(|| self.first_of_type("box"))?;
        let c = self.first_of_type("cylinder")?;
        let bore = self.scene.objects[b].bore?;
        let cylinder = &self.objects[c].body;
        let to_box =
            self.objects[b].pose.inverse() * self.objects[c].pose * cylinder.object_from_visual;
        let h = cylinder.size[2] / 2.0;
        let lo = to_box * Point3::new(0.0, 0.0, -h);
        let hi = to_box * Point3::new(0.0, 0.0, h);
        let (lower, upper) = if lo.z <= hi.z { (lo, hi) } else { (hi, lo) };
        Some(CylinderInBore {
            lower,
            upper,
            cylinder_radius: cylinder.radius,
            bore_radius: bore.radius,
            mouth_z: bore.top_z,
        })
    }

    /// Largest distance of the cylinder's axis from the bore's axis over the part inside the
    /// bore; `None` when the cylinder is out.
    fn wall_offset(&self) -> Option<f64> {
        let CylinderInBore {
            lower: lo,
            upper: hi,
            mouth_z: top,
            ..
        } = self.cylinder_in_box()?;
        if lo.z >= top {
            return None;
        }
        let at_mouth = if hi.z > top {
            let t = (top - lo.z) / (hi.z - lo.z);
            lo + (hi - lo) * t
        } else {
            hi
        };
        let r = |p: &Point3<f64>| (p.x * p.x + p.y * p.y).sqrt();
        Some(r(&lo).max(r(&at_mouth)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relations_compare_and_print_as_the_message_documents() {
        let all = [
            (Relation::AtMost, "<=", [false, true, true]),
            (Relation::Greater, ">", [true, false, false]),
            (Relation::AtLeast, ">=", [true, true, false]),
            (Relation::Equal, "==", [false, true, false]),
        ];
        for (rel, sym, expect) in all {
            assert_eq!(rel.symbol(), sym);
            // value above, at and below the threshold 1.0
            assert_eq!(
                [
                    rel.holds(1.5, 1.0),
                    rel.holds(1.0, 1.0),
                    rel.holds(0.5, 1.0)
                ],
                expect,
                "{sym}"
            );
        }
        let c = check("x", 0.25, Relation::AtMost, 0.5, "d");
        assert_eq!(
            (c.ok, c.relation.as_str(), c.detail.as_str()),
            (true, "<=", "d")
        );
    }

    #[test]
    fn tilt_is_the_angle_from_vertical() {
        let r = Isometry3::rotation(Vector3::x() * 0.3);
        assert!((tilt(&r) - 0.3).abs() < 1e-12);
        assert_eq!(tilt(&Isometry3::identity()), 0.0);
    }
}
