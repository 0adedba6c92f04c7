//! The perception service: rendered camera images in over the bus, object poses out; bad images
//! are rejected with a reason and the service goes on.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Lcm;
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_lcmtypes::channels;
use apprentice_perception::service::{run, ImageRejected, PerceptionService};
use apprentice_scene::{GrayImage, Renderer, Scene};
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::sync::Arc;
use std::time::Duration;

fn scene() -> Scene {
    Scene::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/three_objects.toml"
    ))
    .unwrap()
}

fn camera_image(img: &GrayImage, utime: i64) -> image_t {
    image_t {
        utime,
        width: img.width() as i32,
        height: img.height() as i32,
        row_stride: img.width() as i32,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: img.as_bytes().len() as i32,
        data: img.as_bytes().to_vec(),
        nmetadata: 0,
        metadata: vec![],
    }
}

fn rendered(scene: &Scene, seed: u64) -> GrayImage {
    let mut settings = scene.render_settings();
    settings.blur_sigma = 0.8;
    settings.noise_sigma = 2.0;
    Renderer::new(settings)
        .unwrap()
        .render(
            &scene.render_objects(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        )
        .unwrap()
}

#[test]
fn images_over_the_bus_give_object_poses_in_the_base_frame() {
    let scene = scene();
    let truth: Vec<(String, nalgebra::Isometry3<f64>)> = scene
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.pose.unwrap().isometry()))
        .collect();
    let img = rendered(&scene, 1);
    let lcm = Lcm::new("memq://perception-service-test").unwrap();
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 10).unwrap();
    let tags = lcm.subscribe_on(channels::TAG_DETECTIONS, 10).unwrap();
    let shutdown = Shutdown::manual();
    let stats = Arc::new(ServiceStats::default());
    let server = {
        let (lcm, shutdown, stats) = (lcm.clone(), shutdown.clone(), stats.clone());
        let mut svc =
            PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(77))).unwrap();
        std::thread::spawn(move || run(&lcm, &mut svc, &stats, &shutdown))
    };
    std::thread::sleep(Duration::from_millis(100));
    // A garbage image first: rejected, counted, service keeps going.
    let mut bad = camera_image(&img, 1);
    bad.height = -3;
    lcm.publish_on(channels::CAMERA_IMAGE, &bad).unwrap();
    lcm.publish_raw(channels::CAMERA_IMAGE.name(), b"not an image_t")
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    lcm.publish_on(channels::CAMERA_IMAGE, &camera_image(&img, 123))
        .unwrap();
    let p = poses.recv_timeout(Duration::from_secs(20)).unwrap().msg;
    let t = tags.recv_timeout(Duration::from_secs(1)).unwrap().msg;
    shutdown.request();
    server.join().unwrap().unwrap();
    assert_eq!(
        (p.image_utime, p.utime, p.frame.as_str(), p.nobjects),
        (123, 77, "base", 3)
    );
    assert_eq!(t.ndetections, 6);
    assert!(t
        .detections
        .iter()
        .all(|d| d.has_pose && !d.low_margin && d.corners.len() == 4));
    for o in &p.objects {
        let (_, want) = truth.iter().find(|(n, _)| *n == o.name).unwrap();
        let pos = Vector3::new(o.position[0], o.position[1], o.position[2]);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            o.orientation[0],
            o.orientation[1],
            o.orientation[2],
            o.orientation[3],
        ));
        let dt = (pos - want.translation.vector).norm();
        let dr = q.angle_to(&want.rotation).to_degrees();
        assert!(dt < 3e-3 && dr < 0.5, "{}: {dt} m, {dr} deg", o.name);
        assert!(!o.stale);
        assert_eq!(o.ntags, 2);
    }
    assert_eq!(stats.errors.load(std::sync::atomic::Ordering::Relaxed), 1);
}

#[test]
fn objects_out_of_view_are_flagged_stale_with_their_last_pose() {
    let scene = scene();
    let mut svc = PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(0))).unwrap();
    let (_, first) = svc
        .handle_image(&camera_image(&rendered(&scene, 2), 10))
        .unwrap();
    let blank = GrayImage::filled(1280, 720, 128);
    let (tags, second) = svc.handle_image(&camera_image(&blank, 20)).unwrap();
    assert_eq!(tags.ndetections, 0);
    assert_eq!(second.nobjects, 3);
    for (a, b) in first.objects.iter().zip(&second.objects) {
        assert!(b.stale && !a.stale);
        assert_eq!((b.last_seen_utime, &b.position), (10, &a.position));
    }
}

#[test]
fn inconsistent_images_are_rejected_with_a_reason() {
    let scene = scene();
    let mut svc = PerceptionService::new(scene, Arc::new(ManualClock::new(0))).unwrap();
    let mut img = camera_image(&GrayImage::filled(64, 48, 0), 1);
    img.row_stride = 10; // shorter than a row
    assert!(matches!(
        svc.handle_image(&img),
        Err(ImageRejected::Decode(_))
    ));
    img.width = 0;
    assert!(matches!(
        svc.handle_image(&img),
        Err(ImageRejected::Geometry { .. })
    ));
    let mut img = camera_image(&GrayImage::filled(64, 48, 0), 1);
    img.pixelformat = image_t::PIXEL_FORMAT_BAYER_RGGB;
    assert!(matches!(
        svc.handle_image(&img),
        Err(ImageRejected::Decode(_))
    ));
}

/// A camera on a pan joint: base -> (revolute z) -> pan -> (fixed: the scene's mount) -> camera.
fn pan_camera_robot() -> apprentice_robot::Robot {
    let urdf = r#"<robot name="pan_cam">
  <link name="base"><inertial><mass value="1"/><origin xyz="0 0 0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="pan"><inertial><mass value="0.5"/><origin xyz="0 0 0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="camera"/>
  <joint name="pan_joint" type="revolute"><parent link="base"/><child link="pan"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="camera_fixed" type="fixed"><parent link="pan"/><child link="camera"/>
    <origin xyz="0 0 0.5" rpy="-2.2689280275926285 0 -1.5707963267948966"/></joint>
</robot>"#;
    let toml = "name = \"pan_cam\"\ndescription = \"test\"\ncamera_mount = \"camera\"\n";
    apprentice_robot::Robot::from_strs(toml, urdf).unwrap()
}

#[test]
fn camera_pose_follows_the_robot_mount() {
    use apprentice_lcmtypes::bot_core::robot_state_t;
    use apprentice_perception::mount::{MountError, RobotMount};
    let scene = scene();
    let img = camera_image(&rendered(&scene, 5), 1);
    let mut svc = PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(0)))
        .unwrap()
        .with_robot_mount(RobotMount::new(pan_camera_robot()).unwrap());
    // No robot state yet: tags, but no object poses.
    let (tags, poses) = svc.handle_image(&img).unwrap();
    assert_eq!((tags.ndetections, poses.nobjects), (6, 0));
    // Pan by 0.2 rad: the camera (and so every object seen) turns by 0.2 rad about base z.
    let pan = 0.2;
    let state = robot_state_t {
        num_joints: 1,
        joint_name: vec!["pan_joint".into()],
        joint_position: vec![pan as f32],
        joint_velocity: vec![0.0],
        joint_effort: vec![0.0],
        ..Default::default()
    };
    svc.set_robot_state(&state).unwrap();
    let (_, poses) = svc.handle_image(&img).unwrap();
    assert_eq!(poses.nobjects, 3);
    let turn = nalgebra::Isometry3::rotation(Vector3::z() * (pan as f32) as f64);
    for o in &poses.objects {
        let truth = turn
            * scene
                .objects
                .iter()
                .find(|c| c.name == o.name)
                .unwrap()
                .pose
                .unwrap()
                .isometry();
        let pos = Vector3::new(o.position[0], o.position[1], o.position[2]);
        let dt = (pos - truth.translation.vector).norm();
        assert!(dt < 3e-3, "{}: {dt} m", o.name);
    }
    // Bad states are rejected with a reason; the last good mount stays.
    let mut bad = state.clone();
    bad.joint_position[0] = f32::NAN;
    assert!(matches!(
        svc.set_robot_state(&bad),
        Err(MountError::NotFinite { .. })
    ));
    let mut bad = state.clone();
    bad.joint_name = vec!["elbow".into()];
    assert!(matches!(
        svc.set_robot_state(&bad),
        Err(MountError::NoKnownJoint { .. })
    ));
    let mut bad = state;
    bad.num_joints = 2;
    assert!(matches!(
        svc.set_robot_state(&bad),
        Err(MountError::Lengths { .. })
    ));
    let iiwa = apprentice_robot::Robot::load("iiwa14").unwrap();
    assert!(matches!(
        RobotMount::new(iiwa),
        Err(MountError::NoCameraMount { .. })
    ));
}

#[test]
fn over_the_bus_the_camera_follows_robot_states() {
    use apprentice_lcmtypes::bot_core::robot_state_t;
    use apprentice_perception::mount::RobotMount;
    let scene = scene();
    let img = camera_image(&rendered(&scene, 6), 9);
    let lcm = Lcm::new("memq://perception-mount-test").unwrap();
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 10).unwrap();
    let shutdown = Shutdown::manual();
    let server = {
        let (lcm, shutdown, scene) = (lcm.clone(), shutdown.clone(), scene.clone());
        std::thread::spawn(move || {
            let mut svc = PerceptionService::new(scene, Arc::new(ManualClock::new(0)))
                .unwrap()
                .with_robot_mount(RobotMount::new(pan_camera_robot()).unwrap());
            run(&lcm, &mut svc, &ServiceStats::default(), &shutdown)
        })
    };
    std::thread::sleep(Duration::from_millis(100));
    let pan = 0.3f32;
    let state = robot_state_t {
        num_joints: 1,
        joint_name: vec!["pan_joint".into()],
        joint_position: vec![pan],
        joint_velocity: vec![0.0],
        joint_effort: vec![0.0],
        ..Default::default()
    };
    // The service subscribes once its thread has started (later on a loaded machine than the
    // 100 ms above): a state sent before that is not seen, so the pair is sent until poses of
    // the three objects come back.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let p = loop {
        lcm.publish_on(channels::ROBOT_STATE, &state).unwrap();
        std::thread::sleep(Duration::from_millis(150));
        lcm.publish_on(channels::CAMERA_IMAGE, &img).unwrap();
        if let Ok(m) = poses.recv_timeout(Duration::from_secs(3)) {
            if m.msg.nobjects == 3 || std::time::Instant::now() > deadline {
                break m.msg;
            }
        }
        assert!(std::time::Instant::now() < deadline, "no object poses");
    };
    shutdown.request();
    server.join().unwrap().unwrap();
    assert_eq!(p.nobjects, 3);
    let turn = nalgebra::Isometry3::rotation(Vector3::z() * pan as f64);
    for o in &p.objects {
        let truth = turn
            * scene
                .objects
                .iter()
                .find(|c| c.name == o.name)
                .unwrap()
                .pose
                .unwrap()
                .isometry();
        let dt = (Vector3::new(o.position[0], o.position[1], o.position[2])
            - truth.translation.vector)
            .norm();
        assert!(dt < 3e-3, "{}: {dt} m", o.name);
    }
}

/// Issue 19 input audit: every pose a peer can send perception (CAMERA_POSE, a floating base's
/// rotation in EST_ROBOT_STATE) must have a unit quaternion within 0.001 (the contract's
/// tolerance); a zero, 1e-13 or doubled one was normalised into some rotation before (the camera
/// pose check refused only norms below 1e-9; the mount took any base rotation).
#[test]
fn poses_from_peers_need_unit_quaternions() {
    use apprentice_lcmtypes::bot_core::{pose_t, robot_state_t};
    use apprentice_perception::mount::{MountError, RobotMount};
    use apprentice_perception::service::QUAT_NORM_TOLERANCE;
    assert_eq!(
        QUAT_NORM_TOLERANCE,
        apprentice_contract::Quat::NORM_TOLERANCE
    );
    let scene = scene();
    let mut svc = PerceptionService::new(scene.clone(), Arc::new(ManualClock::new(0))).unwrap();
    let camera = |q: [f64; 4]| pose_t {
        pos: vec![0.0, 0.0, 1.0],
        vel: vec![0.0; 3],
        orientation: q.to_vec(),
        rotation_rate: vec![0.0; 3],
        accel: vec![0.0; 3],
        ..Default::default()
    };
    for q in [
        [0.0; 4],
        [1e-13, 0.0, 0.0, 0.0],
        [1e-8, 0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0, 0.0],
        [0.998, 0.0, 0.0, 0.0],
    ] {
        let e = svc.set_camera_pose(&camera(q)).unwrap_err();
        assert!(
            e.contains("a unit quaternion (w, x, y, z) is required"),
            "{e}"
        );
    }
    let e = svc
        .set_camera_pose(&camera([f64::NAN, 0.0, 0.0, 1.0]))
        .unwrap_err();
    assert!(e.contains("NaN is not finite"), "{e}");
    // four typed decimals (0.7072: norm 1.00013) are taken
    svc.set_camera_pose(&camera([0.7072, 0.7072, 0.0, 0.0]))
        .unwrap();
    svc.set_camera_pose(&camera([1.0, 0.0, 0.0, 0.0])).unwrap();

    // atlas: a floating base and a camera mount
    let mut m = RobotMount::new(apprentice_robot::Robot::load("atlas").unwrap()).unwrap();
    let state = |w: f64, x: f64| {
        let mut s = robot_state_t::default();
        s.pose.rotation.w = w;
        s.pose.rotation.x = x;
        s
    };
    for (w, x) in [(0.0, 0.0), (1e-13, 0.0), (1.5, 0.0), (f64::NAN, 0.0)] {
        assert!(
            matches!(
                m.base_from_camera(&state(w, x)),
                Err(MountError::BaseRotation { .. })
            ),
            "{w} {x}"
        );
    }
    let e = m
        .base_from_camera(&state(0.0, 0.0))
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "robot state: base rotation [0.0, 0.0, 0.0, 0.0] (w, x, y, z) has norm 0.000000; a unit quaternion is required (norm 1 within 0.001)"
    );
    m.base_from_camera(&state(1.0, 0.0)).unwrap();
    m.base_from_camera(&state(0.7072, 0.7072)).unwrap();
    // a fixed-base robot ignores the base pose (bot_core's default state has a zero rotation)
    let mut fixed = RobotMount::new(pan_camera_robot()).unwrap();
    fixed.base_from_camera(&state(0.0, 0.0)).unwrap();
}
