//! The simulator's camera read by perception, in process: the images apprentice-sim renders from
//! a shipped scene give object poses within 1 cm of the simulator's ground truth, with the same
//! scene file driving both (the two crates do not depend on each other).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_perception::service::PerceptionService;
use apprentice_robot::Robot;
use apprentice_service::ManualClock;
use apprentice_sim::service::{Rates, SimService};
use apprentice_sim::{camera, Sim, SimConfig};
use rand::SeedableRng;
use std::sync::Arc;

fn service(scene: &str, rates: Rates) -> SimService {
    let sim = Sim::new(
        Robot::load("dual_arm").unwrap(),
        apprentice_sim::scene::load(scene).unwrap(),
        SimConfig {
            start_utime: 1_000_000,
            ..SimConfig::default()
        },
    )
    .unwrap();
    SimService::new(sim, rates, Arc::new(ManualClock::new(42))).unwrap()
}

#[test]
fn rendered_images_give_object_poses_through_perception() {
    let mut s = service("pick_drop", Rates::default());
    let out = s.tick().unwrap();
    let (objects, pose, utime) = out.camera.unwrap();
    let renderer = camera::renderer(s.sim().scene()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let img = camera::render_image(&renderer, &objects, utime, &mut rng).unwrap();
    assert_eq!((img.width, img.height, img.size), (640, 480, 640 * 480));
    // The simulator's scene file is perception's too.
    let scene = s.sim().scene().clone();
    let mut p = PerceptionService::new(scene, Arc::new(ManualClock::new(0))).unwrap();
    p.set_camera_pose(&pose).unwrap();
    let (_, poses) = p.handle_image(&img).unwrap();
    for name in ["cylinder", "container"] {
        let got = poses.objects.iter().find(|o| o.name == name).unwrap();
        let truth = s.sim().object_pose(name).unwrap().translation.vector;
        let err = ((got.position[0] - truth.x).powi(2)
            + (got.position[1] - truth.y).powi(2)
            + (got.position[2] - truth.z).powi(2))
        .sqrt();
        assert!(
            err < 0.01,
            "{name}: perceived {:?}, truth {truth:?}",
            got.position
        );
    }
}
