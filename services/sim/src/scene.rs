//! The simulator's scenes: the shipped ones under `scenes/` by name, or any scene file by path.
//! The file format is apprentice-scene's ([`apprentice_scene::Scene`]); the simulator needs, on
//! top of what the format requires, every object's `size` and `pose`.

use crate::error::SimError;
use apprentice_scene::{ObjectConfig, Scene};
use nalgebra::{Isometry3, Point3};
use std::path::{Path, PathBuf};

/// Where shipped scenes live.
pub fn builtin_scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// A scene name (file stem under the shipped `scenes/`) or a path.
pub fn resolve_scene(spec: &str) -> Result<PathBuf, SimError> {
    let p = Path::new(spec);
    if p.exists() {
        return Ok(p.to_path_buf());
    }
    let shipped = builtin_scenes_dir().join(format!("{spec}.toml"));
    if shipped.exists() {
        return Ok(shipped);
    }
    Err(SimError::SceneNotFound {
        spec: spec.to_string(),
        tried: vec![p.to_path_buf(), shipped],
    })
}

/// Load a shipped scene by name or a scene file by path, checked for simulation
/// ([`check_simulable`]).
pub fn load(spec: &str) -> Result<Scene, SimError> {
    let scene = Scene::load(resolve_scene(spec)?)?;
    check_simulable(&scene)?;
    Ok(scene)
}

/// Every object has a size (its box) and a pose (where it starts).
pub fn check_simulable(scene: &Scene) -> Result<(), SimError> {
    for o in &scene.objects {
        Body::of(o)?;
    }
    Ok(())
}

/// What the simulator reads of an object's geometry: its box, where it starts, and the radius
/// of the container and bore checks. Taken from the scene when the simulation is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Extents of the box, metres, centred at `object_from_visual`.
    pub size: [f64; 3],
    pub object_from_visual: Isometry3<f64>,
    /// `base_from_object` in the scene file.
    pub start: Isometry3<f64>,
    pub radius: f64,
}

impl Body {
    pub fn of(o: &ObjectConfig) -> Result<Body, SimError> {
        let missing = |missing| SimError::ObjectIncomplete {
            object: o.name.clone(),
            missing,
        };
        let size = o.size.ok_or_else(|| missing("size"))?;
        let start = o.pose.ok_or_else(|| missing("pose"))?.isometry();
        Ok(Body {
            size,
            object_from_visual: o.visual(),
            start,
            radius: o.radius.unwrap_or_else(|| size[0].min(size[1]) / 2.0),
        })
    }

    /// Highest point of the box above the object origin along base z, for `base_from_object`.
    pub fn top_above_origin(&self, base_from_object: &Isometry3<f64>) -> f64 {
        let flipped = Isometry3::from_parts(
            Default::default(),
            nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::PI,
            ) * base_from_object.rotation,
        );
        self.bottom_below_origin(&flipped)
    }

    /// Lowest point of the box below the object origin along base z, for `base_from_object`.
    pub fn bottom_below_origin(&self, base_from_object: &Isometry3<f64>) -> f64 {
        let mut lo = f64::INFINITY;
        for i in 0..8 {
            let s = |b: usize| if i & b == 0 { -0.5 } else { 0.5 };
            let c = Point3::new(
                s(1) * self.size[0],
                s(2) * self.size[1],
                s(4) * self.size[2],
            );
            let w = base_from_object.rotation * (self.object_from_visual * c).coords;
            lo = lo.min(w.z);
        }
        -lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use apprentice_scene::Task;

    #[test]
    fn every_shipped_scene_loads_for_simulation_and_perception() {
        let mut tasks = Vec::new();
        for entry in std::fs::read_dir(builtin_scenes_dir()).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let scene = load(path.to_str().unwrap()).unwrap();
                assert_eq!(
                    scene.name,
                    path.file_stem().unwrap().to_str().unwrap(),
                    "name defaults to the file stem"
                );
                // One file drives both: its TOML form reads back as the same scene.
                let text = scene.to_toml().unwrap();
                assert_eq!(Scene::from_toml_str(&text, &path).unwrap(), scene);
                assert_eq!(scene.render_objects().len(), scene.objects.len());
                tasks.extend(scene.task);
            }
        }
        // one scene per paper task at least
        for t in Task::ALL {
            assert!(tasks.contains(&t), "no shipped scene for {t}: {tasks:?}");
        }
    }

    #[test]
    fn scene_errors_are_specific() {
        let text = std::fs::read_to_string(builtin_scenes_dir().join("pick_drop.toml")).unwrap();
        let p = Path::new("x.toml");
        let typo = text.replacen("table_z", "tablez", 1);
        assert!(matches!(
            Scene::from_toml_str(&typo, p),
            Err(apprentice_scene::SceneError::Parse { .. })
        ));
        let task = text.replacen("task = \"pick-drop\"", "task = \"juggle\"", 1);
        let e = Scene::from_toml_str(&task, p).unwrap_err().to_string();
        assert!(
            e.contains(
                "unknown task 'juggle' (expected one of pick-drop, extract, door-button, tray, pour, place)"
            ),
            "{e}"
        );
        let missing = text.replacen("type = \"container\"", "type = \"bucket\"", 1);
        assert!(matches!(
            Scene::from_toml_str(&missing, p),
            Err(apprentice_scene::SceneError::TaskObjectMissing {
                object_type: "container",
                ..
            })
        ));
        assert!(matches!(
            load("no-such-scene"),
            Err(SimError::SceneNotFound { .. })
        ));
        // A perception-only object (no box, no pose) cannot be simulated.
        let mut scene = Scene::from_toml_str(&text, p).unwrap();
        scene.objects[0].pose = None;
        assert!(matches!(
            check_simulable(&scene),
            Err(SimError::ObjectIncomplete {
                missing: "pose",
                ..
            })
        ));
        scene.objects[1].size = None;
        assert!(matches!(
            check_simulable(&scene),
            Err(SimError::ObjectIncomplete {
                missing: "pose",
                ..
            })
        ));
        scene.objects[0].pose = Some(Default::default());
        assert!(matches!(
            check_simulable(&scene),
            Err(SimError::ObjectIncomplete { missing: "size", ref object }) if *object == scene.objects[1].name
        ));
    }

    #[test]
    fn body_bottom_and_radius() {
        let text = std::fs::read_to_string(builtin_scenes_dir().join("pick_drop.toml")).unwrap();
        let scene = Scene::from_toml_str(&text, Path::new("x.toml")).unwrap();
        let mut o = scene.objects[0].clone();
        o.size = Some([0.06, 0.10, 0.12]);
        o.radius = None;
        o.visual_offset = [0.0, 0.0, 0.02];
        let b = Body::of(&o).unwrap();
        assert_eq!(b.radius, 0.03);
        // Upright: half the height minus the offset; on its side (90 deg about x): half of y.
        let up = Isometry3::identity();
        assert!((b.bottom_below_origin(&up) - 0.04).abs() < 1e-12);
        let side = Isometry3::rotation(nalgebra::Vector3::x() * std::f64::consts::FRAC_PI_2);
        assert!((b.bottom_below_origin(&side) - 0.05).abs() < 1e-12);
        o.radius = Some(0.025);
        assert_eq!(Body::of(&o).unwrap().radius, 0.025);
    }
}
