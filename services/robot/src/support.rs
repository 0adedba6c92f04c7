//! The support polygon of a legged robot: the convex hull of its support contacts' sole
//! polygons on the ground (x-y), optionally shrunk by a margin. The planner constrains the centre
//! of mass inside it; the simulator checks that it stayed there.

use nalgebra::{Vector2, Vector3};

use crate::{KinematicState, KinematicsError, Robot, SupportContact};

/// `n·x <= b` for each edge, `n` the unit outward normal; already shrunk by the margin.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportPolygon {
    pub halfplanes: Vec<(Vector2<f64>, f64)>,
    /// Hull vertices, counter-clockwise (before shrinking).
    pub hull: Vec<Vector2<f64>>,
    pub margin_m: f64,
}

impl SupportPolygon {
    /// Convex hull (Andrew's monotone chain) of `points`, each edge moved inwards by `margin_m`.
    /// Fewer than three non-collinear points give no halfplanes' interior (`None`).
    pub fn new(points: &[Vector2<f64>], margin_m: f64) -> Option<SupportPolygon> {
        let mut pts: Vec<Vector2<f64>> = points.to_vec();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        pts.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
        if pts.len() < 3 {
            return None;
        }
        let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
            (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
        };
        let mut hull: Vec<Vector2<f64>> = Vec::new();
        for p in &pts {
            while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-15
            {
                hull.pop();
            }
            hull.push(*p);
        }
        let lower = hull.len() + 1;
        for p in pts.iter().rev().skip(1) {
            while hull.len() >= lower
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-15
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
        if hull.len() < 3 {
            return None;
        }
        let mut halfplanes = Vec::with_capacity(hull.len());
        for i in 0..hull.len() {
            let a = hull[i];
            let b = hull[(i + 1) % hull.len()];
            let e = b - a;
            let n = Vector2::new(e.y, -e.x).normalize();
            halfplanes.push((n, n.dot(&a) - margin_m));
        }
        Some(SupportPolygon {
            halfplanes,
            hull,
            margin_m,
        })
    }

    /// How far (m) the point lies outside the shrunk polygon, 0 inside (the largest halfplane
    /// excess: exact outside the faces, a lower bound near vertices).
    pub fn excess(&self, p: &Vector2<f64>) -> f64 {
        self.halfplanes
            .iter()
            .map(|(n, b)| n.dot(p) - b)
            .fold(0.0, f64::max)
    }
}

impl Robot {
    /// The world x-y vertices of the sole polygons of `contacts` (e.g. all of
    /// `self.support_contacts`) at `state` (FK done).
    pub fn support_points<'a>(
        &self,
        contacts: impl IntoIterator<Item = &'a SupportContact>,
        state: &KinematicState,
    ) -> Result<Vec<Vector2<f64>>, KinematicsError> {
        let mut pts = Vec::new();
        for c in contacts {
            let p = state.pose(c.frame)?;
            for v in &c.polygon {
                let w = p.transform_point(&Vector3::new(v[0], v[1], 0.0));
                pts.push(Vector2::new(w.x, w.y));
            }
        }
        Ok(pts)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn hull_of_two_rectangles_and_margin() {
        // Two 0.2 x 0.1 feet 0.3 apart in y: the hull is 0.2 x 0.4; 8 points, 4 of them inside.
        let mut pts = Vec::new();
        for y0 in [-0.2, 0.1] {
            for (x, y) in [(-0.1, 0.0), (0.1, 0.0), (0.1, 0.1), (-0.1, 0.1)] {
                pts.push(Vector2::new(x, y0 + y));
            }
        }
        let poly = SupportPolygon::new(&pts, 0.02).unwrap();
        assert_eq!(poly.hull.len(), 4);
        assert_eq!(poly.excess(&Vector2::new(0.0, 0.0)), 0.0);
        assert!((poly.excess(&Vector2::new(0.09, 0.0)) - 0.01).abs() < 1e-12);
        assert!((poly.excess(&Vector2::new(0.0, -0.25)) - 0.07).abs() < 1e-12);
        assert!(SupportPolygon::new(&pts[..2], 0.0).is_none());
    }

    #[test]
    fn atlas_standing_has_its_centre_of_mass_over_its_feet() {
        let r = Robot::load("atlas").unwrap();
        let mut st = r.model.new_state();
        r.model.forward_kinematics(&r.nominal, &mut st).unwrap();
        let pts = r.support_points(&r.support_contacts, &st).unwrap();
        assert_eq!(pts.len(), 8);
        let poly = SupportPolygon::new(&pts, 0.0).unwrap();
        let c = r.model.center_of_mass(&st).unwrap();
        assert_eq!(poly.excess(&Vector2::new(c.x, c.y)), 0.0);
        // one metre ahead is one metre minus the front edge outside
        let ahead = poly.excess(&Vector2::new(c.x + 1.0, c.y));
        assert!(ahead > 0.8 && ahead < 1.0, "{ahead}");
    }
}
