//! Ground truth from the renderer: corner bias, pose accuracy by distance, no false positives,
//! every tag36h11 id decodes, and object poses of a rendered three-object scene.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_perception::{estimate_tag_pose, Detection, Detector, DetectorConfig, Perception};
use apprentice_scene::render::project_tag_corners;
use apprentice_scene::tag_image::{tag_outer_size, TAG36H11_COUNT};
use apprentice_scene::{
    GrayImage, Intrinsics, RenderObject, RenderSettings, Renderer, Scene, TagPlacement,
};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TAG: f64 = 0.05;

fn camera() -> Intrinsics {
    Intrinsics::new(900.0, 900.0, 640.0, 360.0).unwrap()
}

fn settings(blur: f64, noise: f64) -> RenderSettings {
    RenderSettings {
        blur_sigma: blur,
        noise_sigma: noise,
        ..RenderSettings::new(1280, 720, camera())
    }
}

fn detector(decimate: f32) -> Detector {
    Detector::new(DetectorConfig {
        decimate,
        ..DetectorConfig::default()
    })
    .unwrap()
}

/// A random camera-from-tag pose at depth `z`: tilted by 20..40 degrees about a random axis in the
/// tag plane, any in-plane rotation, centre anywhere that keeps the whole tag inside the image.
fn random_pose(rng: &mut ChaCha8Rng, z: f64) -> Isometry3<f64> {
    let k = camera();
    let reach = tag_outer_size(TAG) * 0.9; // plate half-diagonal, roughly
    let half_w = ((600.0 - k.cx).abs().max(580.0) / k.fx * z - reach).max(0.0);
    let half_h = ((320.0 / k.fy) * z - reach).max(0.0);
    let x = rng.gen_range(-half_w..=half_w);
    let y = rng.gen_range(-half_h..=half_h);
    let phi: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    let axis = Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0));
    let tilt = rng.gen_range(20f64..40.0).to_radians();
    let roll = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let r = UnitQuaternion::from_axis_angle(&axis, tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(Translation3::new(x, y, z), r)
}

fn render_one(r: &Renderer, id: u32, pose: Isometry3<f64>, rng: &mut ChaCha8Rng) -> GrayImage {
    r.render(&[RenderObject::tag_plate(id, TAG, pose)], rng)
        .unwrap()
}

fn only(dets: Vec<Detection>, id: u32) -> Detection {
    let mut d: Vec<Detection> = dets.into_iter().filter(|d| d.id == id).collect();
    assert_eq!(d.len(), 1, "expected exactly one tag {id}");
    d.remove(0)
}

#[test]
fn conventions_fronto_parallel_tag() {
    // An upright tag facing the camera: identity rotation, corners in the documented order.
    let r = Renderer::new(settings(0.8, 0.0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let pose = Isometry3::translation(0.02, -0.01, 0.4);
    let img = render_one(&r, 7, pose, &mut rng);
    let det = only(detector(1.0).detect(&img).unwrap(), 7);
    let truth = project_tag_corners(&camera(), &pose, TAG).unwrap();
    for (d, t) in det.corners.iter().zip(truth.iter()) {
        assert!((d - t).norm() < 0.1, "corner {d} vs {t}");
    }
    // Corner 0 is bottom-left: smallest u, largest v; corner 2 top-right.
    assert!(det.corners[0].x < det.corners[1].x && det.corners[0].y > det.corners[3].y);
    assert!(det.corners[2].x > det.corners[3].x && det.corners[2].y < det.corners[1].y);
    let p = estimate_tag_pose(&det, &camera(), TAG).unwrap();
    let angle = p.isometry().rotation.angle_to(&pose.rotation).to_degrees();
    assert!(angle < 0.5, "rotation off by {angle} deg");
    assert!((p.translation - pose.translation.vector).norm() < 5e-4);
    assert!(p.error < 1e-6 && p.reprojection_px < 0.1, "{p:?}");
}

/// Mean signed corner error (u, v, outward) over random tilted tags.
fn corner_bias(decimate: f32, blur: f64, seed: u64) -> ([f64; 3], f64) {
    let r = Renderer::new(settings(blur, 0.0)).unwrap();
    let mut det = detector(decimate);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut sum, mut sq, mut n) = ([0.0; 3], 0.0, 0.0);
    for i in 0..40 {
        let z = 0.3 + 0.7 * f64::from(i) / 40.0;
        let pose = random_pose(&mut rng, z);
        let img = render_one(&r, 9, pose, &mut rng);
        let d = only(det.detect(&img).unwrap(), 9);
        let truth = project_tag_corners(&camera(), &pose, TAG).unwrap();
        let centre = truth
            .iter()
            .map(|p| p.coords)
            .sum::<nalgebra::Vector2<f64>>()
            / 4.0;
        for (p, t) in d.corners.iter().zip(truth.iter()) {
            let e = p - t;
            let out = (t.coords - centre).normalize();
            sum[0] += e.x;
            sum[1] += e.y;
            sum[2] += e.dot(&out);
            sq += e.norm_squared();
            n += 1.0;
        }
    }
    (sum.map(|s| s / n), (sq / n).sqrt())
}

#[test]
fn corner_bias_below_0_03_px() {
    for (decimate, blur) in [(1.0, 0.8), (2.0, 0.8), (1.0, 0.0)] {
        let (bias, rms) = corner_bias(decimate, blur, 11);
        println!(
            "decimate {decimate} blur {blur}: corner bias u {:+.4} v {:+.4} outward {:+.4} px, rms {rms:.4} px",
            bias[0], bias[1], bias[2]
        );
        for b in bias {
            assert!(
                b.abs() < 0.03,
                "bias {bias:?} at decimate {decimate} blur {blur}"
            );
        }
        assert!(rms < 0.1, "rms {rms}");
    }
}

#[derive(Default)]
struct Errors {
    t_max: f64,
    t_rms: f64,
    r_max: f64,
    n: usize,
}

fn pose_errors(z: f64, decimate: f32, seed: u64, count: usize) -> Errors {
    // Realistic imaging: 0.8 px blur, noise sigma 2 grey levels.
    let r = Renderer::new(settings(0.8, 2.0)).unwrap();
    let mut det = detector(decimate);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut e = Errors::default();
    for _ in 0..count {
        let pose = random_pose(&mut rng, z);
        let img = render_one(&r, 42, pose, &mut rng);
        let d = only(det.detect(&img).unwrap(), 42);
        let p = estimate_tag_pose(&d, &camera(), TAG).unwrap();
        let dt = (p.translation - pose.translation.vector).norm();
        let dr = p.isometry().rotation.angle_to(&pose.rotation).to_degrees();
        e.t_max = e.t_max.max(dt);
        e.t_rms += dt * dt;
        e.r_max = e.r_max.max(dr);
        e.n += 1;
    }
    e.t_rms = (e.t_rms / e.n as f64).sqrt();
    e
}

#[test]
fn pose_accuracy_by_distance() {
    // (distance, translation tolerance m, rotation tolerance deg)
    let cases = [
        (0.3, 1e-3, Some(0.5)),
        (0.5, 1e-3, Some(0.5)),
        (1.0, 3e-3, None),
        (1.5, 15e-3, None),
    ];
    for decimate in [1.0, 2.0] {
        for (i, (z, t_tol, r_tol)) in cases.iter().enumerate() {
            let e = pose_errors(*z, decimate, 100 + i as u64, 12);
            println!(
                "decimate {decimate} z {z} m: translation max {:.3} mm rms {:.3} mm, rotation max {:.3} deg ({} tags)",
                e.t_max * 1e3,
                e.t_rms * 1e3,
                e.r_max,
                e.n
            );
            assert!(e.t_max < *t_tol, "z {z}: translation error {} m", e.t_max);
            if let Some(r_tol) = r_tol {
                assert!(e.r_max < *r_tol, "z {z}: rotation error {} deg", e.r_max);
            }
        }
    }
}

#[test]
fn no_tag_no_detection() {
    let r = Renderer::new(settings(0.8, 3.0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Empty noisy frame, and untagged boxes with sharp edges and corners.
    let boxes: Vec<RenderObject> = (0..6)
        .map(|i| RenderObject {
            camera_from_object: Isometry3::from_parts(
                Translation3::new(
                    -0.3 + 0.12 * f64::from(i),
                    0.05 * f64::from(i % 3) - 0.05,
                    0.8,
                ),
                UnitQuaternion::from_euler_angles(0.3 * f64::from(i), 0.5, 0.2 * f64::from(i)),
            ),
            half_extents: Vector3::new(0.03, 0.04, 0.05),
            albedo: 40.0 + 35.0 * f64::from(i) as f32,
            tags: vec![],
            transparent: false,
        })
        .collect();
    let mut det = detector(1.0);
    for objects in [vec![], boxes] {
        let img = r.render(&objects, &mut rng).unwrap();
        assert_eq!(det.detect(&img).unwrap(), vec![]);
    }
}

#[test]
fn every_tag36h11_id_decodes() {
    // Frontal tags at 1 m (45 px black square) on small plates, 19 x 10 per frame.
    let r = Renderer::new(settings(0.8, 2.0)).unwrap();
    let mut det = detector(2.0);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let k = camera();
    let (z, cols, rows, pitch) = (1.0, 19usize, 10usize, 66.0);
    let half = tag_outer_size(TAG) / 2.0 * 1.08;
    let mut seen = vec![0u32; TAG36H11_COUNT];
    let ids: Vec<u32> = (0..TAG36H11_COUNT as u32).collect();
    for chunk in ids.chunks(cols * rows) {
        let objects: Vec<RenderObject> = chunk
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                let (c, r) = ((i % cols) as f64, (i / cols) as f64);
                let u = k.cx + (c - (cols as f64 - 1.0) / 2.0) * pitch;
                let v = k.cy + (r - (rows as f64 - 1.0) / 2.0) * pitch;
                let x = (u - k.cx) / k.fx * z;
                let y = (v - k.cy) / k.fy * z;
                RenderObject {
                    camera_from_object: Isometry3::translation(x, y, z + 0.001),
                    half_extents: Vector3::new(half, half, 0.001),
                    albedo: 200.0,
                    tags: vec![TagPlacement {
                        id,
                        size: TAG,
                        object_from_tag: Isometry3::translation(0.0, 0.0, -0.001),
                    }],
                    transparent: false,
                }
            })
            .collect();
        let img = r.render(&objects, &mut rng).unwrap();
        let dets = det.detect(&img).unwrap();
        assert_eq!(dets.len(), chunk.len(), "tags {}..", chunk[0]);
        for d in dets {
            assert_eq!(d.hamming, 0, "tag {} decoded with bit errors", d.id);
            seen[d.id as usize] += 1;
        }
    }
    let missing: Vec<usize> = (0..TAG36H11_COUNT).filter(|&i| seen[i] != 1).collect();
    assert!(
        missing.is_empty(),
        "ids not decoded exactly once: {missing:?}"
    );
}

#[test]
fn three_object_scene_object_poses() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/three_objects.toml");
    let scene = Scene::load(path).unwrap();
    let mount = scene.camera.mount.isometry();
    let mut settings = scene.render_settings();
    settings.blur_sigma = 0.8;
    settings.noise_sigma = 2.0;
    let r = Renderer::new(settings).unwrap();
    let objects = scene.render_objects();
    assert_eq!(objects.len(), 3);
    let mut perception = Perception::new(scene.clone()).unwrap();
    for seed in 0..3 {
        let img = r
            .render(&objects, &mut ChaCha8Rng::seed_from_u64(seed))
            .unwrap();
        let frame = perception.process(&img).unwrap();
        let mut ids: Vec<u32> = frame.tags.iter().map(|t| t.detection.id).collect();
        ids.sort_unstable();
        assert_eq!(ids, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(frame.objects.len(), 3);
        for (est, cfg) in frame.objects.iter().zip(scene.objects.iter()) {
            assert_eq!(est.name, cfg.name);
            assert!(!est.low_margin);
            assert_eq!(est.tag_ids.len(), 2, "{}: both tags fused", est.name);
            let truth = cfg.pose.unwrap().isometry();
            let dt = (est.base_from_object.translation.vector - truth.translation.vector).norm();
            let dr = est
                .base_from_object
                .rotation
                .angle_to(&truth.rotation)
                .to_degrees();
            let range = (mount.inverse() * truth).translation.vector.norm();
            println!(
                "seed {seed} {}: range {range:.2} m, translation error {:.3} mm, rotation error {dr:.3} deg, rms {:.3} px",
                est.name,
                dt * 1e3,
                est.rms_px
            );
            let t_tol = if range <= 0.5 {
                1e-3
            } else if range <= 1.0 {
                3e-3
            } else {
                15e-3
            };
            assert!(
                dt < t_tol,
                "{}: translation error {dt} m at {range} m",
                est.name
            );
            assert!(dr < 0.5, "{}: rotation error {dr} deg", est.name);
            assert!(est.rms_px < 0.5);
        }
    }
}

#[test]
fn in_place_blur_does_not_leak_between_calls() {
    // C 3.4.5 blurs its input in place when sigma > 0 at decimate 1. The wrapper refills its own
    // buffer every call, so repeated calls agree exactly, also across image-size changes.
    let r = Renderer::new(settings(0.5, 1.0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let big = render_one(&r, 3, random_pose(&mut rng, 0.6), &mut rng);
    let small =
        GrayImage::from_strided(640, 360, 1280, &big.as_bytes()[180 * 1280 + 320..]).unwrap();
    let before = big.clone();
    let mut det = Detector::new(DetectorConfig {
        decimate: 1.0,
        sigma: 1.5,
        ..DetectorConfig::default()
    })
    .unwrap();
    let first = det.detect(&big).unwrap();
    assert_eq!(first.len(), 1);
    let small_first = det.detect(&small).unwrap();
    for _ in 0..3 {
        assert_eq!(det.detect(&big).unwrap(), first);
        assert_eq!(det.detect(&small).unwrap(), small_first);
    }
    assert_eq!(big, before);
}
