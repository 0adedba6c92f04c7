//! Collision geometry of a scene: the table and every object with a `size` as convex solids
//! (boxes and cylinders) that a planner's collision term and the simulator's collision check
//! place at the perceived or simulated object poses.
//!
//! - The **table**: a slab whose top is `table_z`, over the base-frame extent
//!   [`TABLE_X`] x [`TABLE_Y`] (the contact model's default table) and [`TABLE_THICKNESS`] thick.
//! - A **container** (`container`): a floor slab up to `floor_z` and four walls up to `rim_z`,
//!   leaving the square of half-width `inner_radius` open; the outer extent is the object's box.
//! - A **bore** (`bore`): four walls around a square hole of half-width `radius` through the whole
//!   box (the bore's circle is inscribed in the square, so the walls never reach into it).
//! - An object of type `cylinder`: a cylinder of the check radius and the box's height.
//! - A **hinged** object (`hinge`, a door): its box as `object/panel`, and per grasp region a
//!   handle bar `object/<grasp name>` (`object/handle`): the region's core box
//!   (`point +- half_lengths`) thickened by [`HANDLE_RADIUS`] on every side. A hand may close on
//!   the handle while the panel keeps the margin.
//! - Everything else (button, tray, stand, ...): its box.
//!
//! Solids are named `object` for single solids and `object/part` otherwise
//! (`container/floor`, `container/wall+x`, `box/wall-y`), so a planner's allowed-contact pattern
//! `container*` covers every part.

use crate::scene::{ObjectConfig, Scene};
use nalgebra::{Isometry3, Translation3, Vector3};
use std::collections::BTreeMap;

/// Base-frame x extent of the table slab, metres.
pub const TABLE_X: [f64; 2] = [0.35, 1.2];
/// Base-frame y extent of the table slab, metres.
pub const TABLE_Y: [f64; 2] = [-0.8, 0.8];
/// Thickness of the table slab below `table_z`, metres.
pub const TABLE_THICKNESS: f64 = 0.05;
/// The table's name among the solids.
pub const TABLE: &str = "table";
/// Half-thickness of a hinged object's handle bar around its grasp region's core, metres.
pub const HANDLE_RADIUS: f64 = 0.01;
/// The name of a hinged object's panel solid (`door/panel`).
pub const PANEL: &str = "panel";

/// The name of a hinged object's handle solid for grasp region `grasp` (`door/handle`; an
/// unnamed region is `door/grasp<index>`).
pub fn handle_name(object: &str, grasp: &str, index: usize) -> String {
    if grasp.is_empty() {
        format!("{object}/grasp{index}")
    } else {
        format!("{object}/{grasp}")
    }
}

/// A convex solid in its own frame (centred; a cylinder along its z axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    Box { size: [f64; 3] },
    Cylinder { radius: f64, length: f64 },
}

/// One solid of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSolid {
    /// `object` or `object/part`.
    pub name: String,
    /// The scene object it belongs to ([`TABLE`] for the table).
    pub object: String,
    pub solid: Solid,
    /// The solid's pose in the object frame (for the table: in the base frame).
    pub object_from_solid: Isometry3<f64>,
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), Default::default())
}

/// Four walls of height `z0..z1` between the square of half-width `inner` and the box of
/// half-extents `hx`, `hy` around the object's z axis (x walls span the full y extent).
fn walls(object: &str, inner: f64, hx: f64, hy: f64, z0: f64, z1: f64) -> Vec<SceneSolid> {
    let mut out = Vec::new();
    let (h, zc) = (z1 - z0, (z0 + z1) / 2.0);
    if h <= 0.0 {
        return out;
    }
    let tx = hx - inner;
    let ty = hy - inner;
    if tx > 0.0 {
        for (s, tag) in [(1.0, "+x"), (-1.0, "-x")] {
            out.push(SceneSolid {
                name: format!("{object}/wall{tag}"),
                object: object.to_string(),
                solid: Solid::Box {
                    size: [tx, 2.0 * hy, h],
                },
                object_from_solid: at(s * (inner + tx / 2.0), 0.0, zc),
            });
        }
    }
    if ty > 0.0 {
        for (s, tag) in [(1.0, "+y"), (-1.0, "-y")] {
            out.push(SceneSolid {
                name: format!("{object}/wall{tag}"),
                object: object.to_string(),
                solid: Solid::Box {
                    size: [2.0 * inner.min(hx), ty, h],
                },
                object_from_solid: at(0.0, s * (inner + ty / 2.0), zc),
            });
        }
    }
    out
}

impl Scene {
    /// The table slab (base frame), when the scene has a `table_z`.
    pub fn table_solid(&self) -> Option<SceneSolid> {
        let z = self.table_z?;
        Some(SceneSolid {
            name: TABLE.into(),
            object: TABLE.into(),
            solid: Solid::Box {
                size: [
                    TABLE_X[1] - TABLE_X[0],
                    TABLE_Y[1] - TABLE_Y[0],
                    TABLE_THICKNESS,
                ],
            },
            object_from_solid: at(
                (TABLE_X[0] + TABLE_X[1]) / 2.0,
                (TABLE_Y[0] + TABLE_Y[1]) / 2.0,
                z - TABLE_THICKNESS / 2.0,
            ),
        })
    }

    /// The solids of one object in its frame; none for an object without a `size`.
    pub fn object_solids(&self, o: &ObjectConfig) -> Vec<SceneSolid> {
        let Some(size) = o.size else {
            return Vec::new();
        };
        let c = Vector3::from(o.visual_offset);
        let (hx, hy, hz) = (size[0] / 2.0, size[1] / 2.0, size[2] / 2.0);
        let name = o.name.as_str();
        if let Some(k) = &o.container {
            let mut out = vec![SceneSolid {
                name: format!("{name}/floor"),
                object: name.into(),
                solid: Solid::Box {
                    size: [size[0], size[1], k.floor_z.max(1e-3)],
                },
                object_from_solid: at(c.x, c.y, k.floor_z.max(1e-3) / 2.0),
            }];
            out.extend(walls(name, k.inner_radius, hx, hy, k.floor_z, k.rim_z));
            return out;
        }
        if let Some(b) = &o.bore {
            return walls(name, b.radius, hx, hy, c.z - hz, c.z + hz);
        }
        if o.hinge.is_some() {
            let mut out = vec![SceneSolid {
                name: format!("{name}/{PANEL}"),
                object: name.into(),
                solid: Solid::Box { size },
                object_from_solid: o.visual(),
            }];
            for (i, g) in o.grasps.iter().enumerate() {
                out.push(SceneSolid {
                    name: handle_name(name, &g.name, i),
                    object: name.into(),
                    solid: Solid::Box {
                        size: g.half_lengths.map(|h| 2.0 * (h + HANDLE_RADIUS)),
                    },
                    object_from_solid: at(g.point[0], g.point[1], g.point[2]),
                });
            }
            return out;
        }
        let solid = if o.object_type() == "cylinder" {
            Solid::Cylinder {
                radius: o.radius().unwrap_or(hx.min(hy)),
                length: size[2],
            }
        } else {
            Solid::Box { size }
        };
        vec![SceneSolid {
            name: name.into(),
            object: name.into(),
            solid,
            object_from_solid: o.visual(),
        }]
    }

    /// Every solid of the scene in the base frame: the table, and each object with a `size` at
    /// its pose in `poses` (by object name; objects missing there at their pose in the file;
    /// objects with neither are left out).
    pub fn collision_solids(&self, poses: &BTreeMap<String, Isometry3<f64>>) -> Vec<SceneSolid> {
        let mut out: Vec<SceneSolid> = self.table_solid().into_iter().collect();
        for o in &self.objects {
            let Some(pose) = poses
                .get(&o.name)
                .copied()
                .or_else(|| o.pose.map(|p| p.isometry()))
            else {
                continue;
            };
            for mut s in self.object_solids(o) {
                s.object_from_solid = pose * s.object_from_solid;
                out.push(s);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SCENE: &str = r#"
tag_size = 0.05
table_z = 0.8
[camera]
width = 640
height = 480
fx = 500.0
fy = 500.0
cx = 320.0
cy = 240.0
[[objects]]
name = "cylinder"
type = "cylinder"
size = [0.06, 0.06, 0.12]
pose = { translation = [0.6, -0.15, 0.86] }
[[objects]]
name = "container"
size = [0.16, 0.16, 0.12]
visual_offset = [0.0, 0.0, 0.06]
pose = { translation = [0.6, 0.25, 0.8] }
container = { inner_radius = 0.07, floor_z = 0.01, rim_z = 0.12 }
[[objects]]
name = "box"
size = [0.16, 0.16, 0.10]
pose = { translation = [0.65, 0.05, 0.85], rpy_deg = [0.0, 0.0, 90.0] }
bore = { radius = 0.04, top_z = 0.05 }
[[objects]]
name = "tag_only"
"#;

    fn scene() -> Scene {
        Scene::from_toml_str(SCENE, Path::new("t.toml")).unwrap()
    }

    /// Whether a base-frame point is inside one of the solids.
    fn inside(solids: &[SceneSolid], p: Vector3<f64>) -> Option<String> {
        solids.iter().find_map(|s| {
            let l = s.object_from_solid.inverse_transform_point(&p.into());
            let hit = match s.solid {
                Solid::Box { size } => (0..3).all(|k| l[k].abs() <= size[k] / 2.0),
                Solid::Cylinder { radius, length } => {
                    l.x.hypot(l.y) <= radius && l.z.abs() <= length / 2.0
                }
            };
            hit.then(|| s.name.clone())
        })
    }

    #[test]
    fn solids_fill_the_boxes_and_leave_the_holes_open() {
        let s = scene();
        let all = s.collision_solids(&BTreeMap::new());
        let names: Vec<&str> = all.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "table",
                "cylinder",
                "container/floor",
                "container/wall+x",
                "container/wall-x",
                "container/wall+y",
                "container/wall-y",
                "box/wall+x",
                "box/wall-x",
                "box/wall+y",
                "box/wall-y",
            ]
        );
        // The table: top at table_z, over its extent only.
        assert_eq!(
            inside(&all, Vector3::new(0.5, 0.6, 0.79)).as_deref(),
            Some("table")
        );
        assert_eq!(inside(&all, Vector3::new(0.5, 0.6, 0.801)), None);
        assert_eq!(inside(&all, Vector3::new(0.2, 0.0, 0.79)), None);
        // The cylinder is round: a corner of its box is outside it.
        assert_eq!(
            inside(&all, Vector3::new(0.6, -0.15, 0.9)).as_deref(),
            Some("cylinder")
        );
        assert_eq!(inside(&all, Vector3::new(0.628, -0.122, 0.86)), None);
        // Container: the inside is free above the floor, the walls and floor are solid.
        assert_eq!(inside(&all, Vector3::new(0.6, 0.25, 0.85)), None);
        assert_eq!(inside(&all, Vector3::new(0.66, 0.31, 0.85)), None);
        assert_eq!(
            inside(&all, Vector3::new(0.6, 0.25, 0.805)).as_deref(),
            Some("container/floor")
        );
        assert_eq!(
            inside(&all, Vector3::new(0.675, 0.25, 0.9)).as_deref(),
            Some("container/wall+x")
        );
        assert_eq!(
            inside(&all, Vector3::new(0.6, 0.175, 0.9)).as_deref(),
            Some("container/wall-y")
        );
        assert_eq!(inside(&all, Vector3::new(0.6, 0.25, 0.93)), None);
        // Bore: open through the box within the bore radius, solid beyond; rotated 90 deg about
        // z, the object's +x wall lies towards base +y.
        for z in [0.81, 0.85, 0.89] {
            assert_eq!(inside(&all, Vector3::new(0.65, 0.05, z)), None, "{z}");
            assert_eq!(
                inside(&all, Vector3::new(0.65 + 0.039, 0.05, z)),
                None,
                "{z}"
            );
        }
        assert_eq!(
            inside(&all, Vector3::new(0.65, 0.05 + 0.06, 0.85)).as_deref(),
            Some("box/wall+x")
        );
        assert_eq!(inside(&all, Vector3::new(0.65, 0.05, 0.91)), None);
        // Poses given move the object's solids.
        let mut poses = BTreeMap::new();
        poses.insert("cylinder".to_string(), at(0.9, 0.0, 1.0));
        let moved = s.collision_solids(&poses);
        assert_eq!(
            inside(&moved, Vector3::new(0.9, 0.0, 1.05)).as_deref(),
            Some("cylinder")
        );
        assert_eq!(inside(&moved, Vector3::new(0.6, -0.15, 0.9)), None);
    }

    #[test]
    fn a_door_is_a_panel_and_a_handle_bar_in_front_of_it() {
        let text = format!(
            "{SCENE}{}",
            r#"
[[objects]]
name = "door"
type = "door"
size = [0.02, 0.45, 0.60]
visual_offset = [-0.01, -0.225, 0.0]
pose = { translation = [0.85, 0.05, 1.0], rpy_deg = [0.0, 0.0, 180.0] }
hinge = { point = [0.0, 0.0, 0.0], axis = [0.0, 0.0, 1.0], max_angle_deg = 110.0 }
grasps = [{ name = "handle", point = [0.04, -0.35, 0.0], half_lengths = [0.0, 0.0, 0.03], radius = 0.03 }]
"#
        );
        let s = Scene::from_toml_str(&text, Path::new("t.toml")).unwrap();
        let door = s.object("door").unwrap();
        let solids = s.object_solids(door);
        let names: Vec<&str> = solids.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(names, ["door/panel", "door/handle"]);
        assert_eq!(
            solids[1].solid,
            Solid::Box {
                size: [0.02, 0.02, 0.08]
            }
        );
        // Door frame (turned 180 deg about z): its +x (the face side) points to base -x.
        let all = s.collision_solids(&BTreeMap::new());
        // The panel behind the face, the handle bar 4 cm in front of it, the gap between open.
        assert_eq!(
            inside(&all, Vector3::new(0.86, 0.05 + 0.2, 1.0)).as_deref(),
            Some("door/panel")
        );
        assert_eq!(
            inside(&all, Vector3::new(0.81, 0.05 + 0.35, 1.039)).as_deref(),
            Some("door/handle")
        );
        assert_eq!(inside(&all, Vector3::new(0.835, 0.05 + 0.35, 1.0)), None);
        assert_eq!(inside(&all, Vector3::new(0.81, 0.05 + 0.35, 1.041)), None);
        assert_eq!(handle_name("door", "", 2), "door/grasp2");
    }

    #[test]
    fn without_table_z_there_is_no_table() {
        let text = SCENE.replace("table_z = 0.8\n", "");
        let s = Scene::from_toml_str(&text, Path::new("t.toml")).unwrap();
        assert!(s.table_solid().is_none());
        assert_eq!(s.collision_solids(&BTreeMap::new()).len(), 10);
    }
}
