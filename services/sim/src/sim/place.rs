//! The CC-LfD placement task's checks (scene `task = "place"`): the item is held in the hand from
//! the start (as in the 2018 recordings), so the checks follow the tool point: it never enters
//! the `obstacle` object's box (its render box, `size` about `visual_offset`, axis-aligned in the
//! base frame) except within `place_zone_radius_m` of the `zone` (where the item is set down on
//! it), checked at every step; and it ends in the zone.

use super::checks::{check, Relation};
use super::Sim;
use apprentice_lcmtypes::apprentice::sim_check_t;
use nalgebra::{Isometry3, Vector3};

impl Sim {
    fn place_tool(&self) -> Option<Isometry3<f64>> {
        let name = &self.scene.checks.place_effector;
        let eff = if name.is_empty() {
            self.effectors.first()?
        } else {
            self.effectors.iter().find(|e| &e.name == name)?
        };
        Some(eff.tcp)
    }

    /// How deep (m, below its top) the tool point is inside the obstacle's box outside the zone
    /// disc; 0 outside.
    fn obstacle_depth(&self) -> Option<f64> {
        let p = self.place_tool()?.translation.vector;
        let o = self.first_of_type("obstacle")?;
        let z = self.first_of_type("zone")?;
        let cfg = &self.scene.objects[o];
        let size = Vector3::from(cfg.size?);
        let centre =
            self.objects[o].pose * nalgebra::Point3::from(Vector3::from(cfg.visual_offset));
        let d = p - centre.coords;
        let inside = (0..3).all(|k| d[k].abs() <= 0.5 * size[k]);
        let zd = p - self.objects[z].pose.translation.vector;
        if !inside || zd.x.hypot(zd.y) <= self.scene.checks.place_zone_radius_m {
            return Some(0.0);
        }
        Some(centre.z + 0.5 * size.z - p.z)
    }

    pub(super) fn update_place(&mut self) {
        if let Some(d) = self.obstacle_depth() {
            self.acc.max_obstacle_depth_m = self.acc.max_obstacle_depth_m.max(d);
        }
    }

    /// Never in the obstacle (running maximum since the reset), in the zone now.
    pub(super) fn place_checks(&self) -> Vec<sim_check_t> {
        let (Some(tool), Some(z)) = (self.place_tool(), self.first_of_type("zone")) else {
            return Vec::new();
        };
        let c = &self.scene.checks;
        let d = tool.translation.vector - self.objects[z].pose.translation.vector;
        vec![
            check(
                "max_obstacle_depth_m",
                self.acc.max_obstacle_depth_m,
                Relation::AtMost,
                0.0,
                "deepest entry of the tool point below the obstacle's top since reset (outside the zone)",
            ),
            check(
                "zone_distance_m",
                d.x.hypot(d.y),
                Relation::AtMost,
                c.place_zone_radius_m,
                "tool point from the zone's vertical axis (x, y)",
            ),
            check(
                "zone_height_error_m",
                d.z.abs(),
                Relation::AtMost,
                c.place_height_tolerance_m,
                "tool point height from the zone's origin",
            ),
        ]
    }
}
