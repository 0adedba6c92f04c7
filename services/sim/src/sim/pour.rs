//! The CC-LfD pouring task's checks (scene `task = "pour"`): the cup is held in the hand from
//! the start (the 2018 recordings begin with it grasped; the Sawyer has no gripper model), so its
//! attitude is the hand's: upright while the configured effector axis stays within
//! `pour_upright_deg` of `pour_upright_direction`. Checked at every simulation step, along the
//! executed motion: the cup never tipped while the hand was not over the plate, and it ends over
//! the plate, tipped.

use super::checks::{check, Relation};
use super::Sim;
use apprentice_lcmtypes::apprentice::sim_check_t;
use nalgebra::Vector3;

/// Tilt of the cup from upright (deg) and distance (x, y) of the tool point from the plate (m),
/// now.
pub(super) struct PourState {
    pub tilt_deg: f64,
    pub plate_distance_m: f64,
}

impl Sim {
    pub(super) fn pour_state(&self) -> Option<PourState> {
        let c = &self.scene.checks;
        let eff = if c.pour_effector.is_empty() {
            self.effectors.first()?
        } else {
            self.effectors.iter().find(|e| e.name == c.pour_effector)?
        };
        let plate = self.first_of_type("plate")?;
        let axis = eff.tcp.rotation * Vector3::from(c.pour_effector_axis).normalize();
        let up = Vector3::from(c.pour_upright_direction).normalize();
        let tilt_deg = axis.dot(&up).clamp(-1.0, 1.0).acos().to_degrees();
        let d = eff.tcp.translation.vector - self.objects[plate].pose.translation.vector;
        Some(PourState {
            tilt_deg,
            plate_distance_m: d.x.hypot(d.y),
        })
    }

    pub(super) fn update_pour(&mut self) {
        if let Some(s) = self.pour_state() {
            if s.plate_distance_m > self.scene.checks.pour_over_radius_m {
                self.acc.max_tilt_away_deg = self.acc.max_tilt_away_deg.max(s.tilt_deg);
            }
        }
    }

    /// Upright until over the plate (running maximum since the reset), over the plate now,
    /// tipped now.
    pub(super) fn pour_checks(&self) -> Vec<sim_check_t> {
        let Some(s) = self.pour_state() else {
            return Vec::new();
        };
        let c = &self.scene.checks;
        vec![
            check(
                "cup_max_tilt_away_from_plate_deg",
                self.acc.max_tilt_away_deg,
                Relation::AtMost,
                c.pour_upright_deg,
                "largest tilt of the cup since reset while not over the plate",
            ),
            check(
                "plate_distance_m",
                s.plate_distance_m,
                Relation::AtMost,
                c.pour_over_radius_m,
                "tool point from the plate's vertical axis (x, y)",
            ),
            check(
                "cup_tilt_deg",
                s.tilt_deg,
                Relation::AtLeast,
                c.pour_upright_deg,
                "cup tipped (poured) now",
            ),
        ]
    }
}
