//! Closed-loop tests: the controller's `q̇` integrated with the robots' real kinematics
//! (apprentice-robot, iiwa14 and dual_arm) at 200 Hz. One test per constraint type: its task
//! function converges (residual below a number within N ticks) and the hard constraints hold on
//! every tick of the run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_contract::{AxisLock, AxisRelation, Interval, MoveInLine, Pose, Tsr};
use apprentice_control::{ControlError, Controller, HardKind, Outcome, Stop, TaskConfig};
use apprentice_robot::nalgebra::{UnitQuaternion, Vector3};
use apprentice_robot::Robot;

const DT: f64 = 0.005;

struct Sim {
    robot: Robot,
    q: Vec<f64>,
    state: apprentice_robot::KinematicState,
}

impl Sim {
    fn new(name: &str) -> Sim {
        let robot = Robot::load(name).unwrap();
        let q = robot.nominal.clone();
        let state = robot.model.new_state();
        Sim { robot, q, state }
    }

    fn tool(&mut self, effector: &str) -> apprentice_robot::Pose {
        let f = self.robot.end_effector(effector).unwrap().frame;
        self.robot
            .model
            .forward_kinematics(&self.q, &mut self.state)
            .unwrap();
        self.state.pose(f).unwrap()
    }

    fn step(&mut self, ctl: &mut Controller) -> Outcome {
        let out = ctl.tick(&self.q, DT).unwrap();
        let vmax = self.robot.velocity_limits().to_vec();
        for (i, v) in ctl.report().qdot.iter().enumerate() {
            assert!(
                v.abs() <= vmax[i] * (1.0 + 1e-6) + 1e-9,
                "joint {i}: |qdot| = {v} above its limit {}",
                vmax[i]
            );
            self.q[i] += v * DT;
        }
        assert!(
            self.robot.model.within_limits(&self.q, 1e-6),
            "joint limits violated: {:?}",
            self.robot
                .model
                .limit_violations(&self.q, 1e-6)
                .collect::<Vec<_>>()
        );
        out
    }
}

fn v3(v: Vector3<f64>) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

fn controller(sim: &Sim, toml: &str) -> Controller {
    let task = TaskConfig::from_toml_str(toml).unwrap();
    Controller::new(&sim.robot, task).unwrap()
}

fn pose_at(p: Vector3<f64>, r: UnitQuaternion<f64>) -> Pose {
    Pose::from_parts(p, r)
}

#[test]
fn path_following_reaches_the_end_with_trapezoidal_progress() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let p1 = p0 + Vector3::new(0.0, 0.15, 0.0);
    let p2 = p1 + Vector3::new(0.0, 0.0, -0.1);
    let toml = format!(
        r#"
[[path]]
effector = "flange"
waypoints = [{}, {}, {}]
max_speed_mps = 0.1
max_accel_mps2 = 0.4
[[orientation]]
effector = "flange"
"#,
        v3(p0),
        v3(p1),
        v3(p2)
    );
    let mut ctl = controller(&sim, &toml);
    let lines = apprentice_control::geometry::Polyline::new(&[p0.into(), p1.into(), p2.into()]);
    let mut max_off: f64 = 0.0;
    let mut max_rate: f64 = 0.0;
    let mut done_at = None;
    for k in 0..800 {
        assert_eq!(sim.step(&mut ctl), Outcome::Move);
        let p = sim.tool("flange").translation;
        max_off = max_off.max(lines.distance(&p));
        max_rate = max_rate.max(ctl.report().paths[0].s_rate);
        if done_at.is_none() && ctl.paths_done(1e-3) {
            done_at = Some(k);
        }
    }
    let end = sim.tool("flange").translation;
    assert!((end - p2).norm() < 1e-3, "end error {}", (end - p2).norm());
    // 0.25 m at <= 0.1 m/s with 0.4 m/s^2 ramps: >= 2.5 s = 500 ticks, done well before 800.
    let k = done_at.expect("path never finished");
    assert!((500..780).contains(&k), "finished at tick {k}");
    assert!(max_rate <= 0.1 + 1e-6, "progress rate {max_rate}");
    assert!(max_off < 5e-3, "left the path by {max_off} m");
    let orient = ctl.report().soft[1];
    assert!(orient.error < 1e-3, "orientation drift {}", orient.error);
}

#[test]
fn path_pulls_an_offset_tool_back_onto_it() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let a = p0 + Vector3::new(0.0, 0.0, 0.02);
    let b = a + Vector3::new(0.2, 0.0, 0.0);
    let toml = format!(
        r#"
[[path]]
effector = "flange"
waypoints = [{}, {}]
gain = 5.0
max_speed_mps = 0.05
max_accel_mps2 = 0.5
"#,
        v3(a),
        v3(b)
    );
    let mut ctl = controller(&sim, &toml);
    let line = apprentice_control::geometry::Polyline::new(&[a.into(), b.into()]);
    let mut at = None;
    for k in 0..300 {
        sim.step(&mut ctl);
        let d = line.distance(&sim.tool("flange").translation);
        if d < 1e-3 && at.is_none() {
            at = Some(k);
        }
    }
    // e(t) = 0.02 exp(-5 t): below 1 mm after ~0.6 s = 120 ticks.
    let k = at.expect("never reached the path");
    assert!(k < 200, "reached the path at tick {k}");
}

#[test]
fn tangential_force_against_the_motion_reverses_the_progress() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let p1 = p0 + Vector3::new(0.2, 0.0, 0.0);
    let toml = format!(
        r#"
[limits]
force_limit_n = 100.0
[[path]]
effector = "flange"
waypoints = [{}, {}]
max_speed_mps = 0.05
max_accel_mps2 = 0.5
force_gain_mps_per_n = 0.01
"#,
        v3(p0),
        v3(p1)
    );
    let mut ctl = controller(&sim, &toml);
    for _ in 0..200 {
        sim.step(&mut ctl);
    }
    let s_before = ctl.progress(0).unwrap();
    assert!(s_before > 0.03, "progress {s_before}");
    // 10 N against the motion: v_ref = 0.05 - 0.01 * 10 = -0.05 m/s.
    ctl.inputs.wrench[0] = [-10.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for _ in 0..100 {
        sim.step(&mut ctl);
    }
    let pr = ctl.report().paths[0];
    assert!((pr.v_ref + 0.05).abs() < 1e-9, "v_ref {}", pr.v_ref);
    assert!(pr.tangential_force_n < -9.99);
    let s_after = ctl.progress(0).unwrap();
    assert!(
        s_after < s_before - 0.015,
        "progress {s_before} -> {s_after}"
    );
    // 3 N only slows it: 0.05 - 0.03 = 0.02 m/s.
    ctl.inputs.wrench[0] = [-3.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    sim.step(&mut ctl);
    let pr = ctl.report().paths[0];
    assert!((pr.v_ref - 0.02).abs() < 1e-9, "v_ref {}", pr.v_ref);
}

#[test]
fn orientation_converges_to_a_rotated_goal() {
    let mut sim = Sim::new("iiwa14");
    let r0 = sim.tool("flange").quaternion();
    let goal = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.3, 0.2)) * r0;
    let toml = format!(
        r#"
[[orientation]]
effector = "flange"
orientation = {{ w = {}, x = {}, y = {}, z = {} }}
gain = 4.0
"#,
        goal.w, goal.i, goal.j, goal.k
    );
    let mut ctl = controller(&sim, &toml);
    let mut errs = Vec::new();
    for _ in 0..400 {
        sim.step(&mut ctl);
        errs.push(ctl.report().soft[0].error);
    }
    assert!((errs[0] - 0.3f64.hypot(0.2)).abs() < 1e-6, "{}", errs[0]);
    let fin = sim.tool("flange").quaternion().angle_to(&goal);
    // exp(-4 * 2 s) * 0.36 = 1.2e-4.
    assert!(fin < 1e-3, "orientation error after 2 s: {fin}");
}

#[test]
fn target_pose_from_perception_is_tracked_on_both_arms() {
    let mut sim = Sim::new("dual_arm");
    let l0 = sim.tool("left");
    let r0 = sim.tool("right");
    let toml = r#"
[limits]
joints = ["left_arm", "right_arm"]
[[target]]
effector = "left"
[[target]]
effector = "right"
max_speed_mps = 0.1
"#;
    let mut ctl = controller(&sim, toml);
    assert_eq!(ctl.active_dofs().len(), 14);
    let lt = l0.translation + Vector3::new(0.05, 0.05, 0.05);
    let rrot = UnitQuaternion::from_scaled_axis(Vector3::new(0.2, 0.0, 0.0)) * r0.quaternion();
    let rt = r0.translation + Vector3::new(-0.05, 0.0, 0.1);
    // Perception sends the targets from the 10th tick on; before, the tool holds still.
    for k in 0..600 {
        if k == 10 {
            ctl.inputs.targets[0] = Some(pose_at(lt, l0.quaternion()));
            ctl.inputs.targets[1] = Some(pose_at(rt, rrot));
        }
        sim.step(&mut ctl);
        if k < 10 {
            assert!((sim.tool("left").translation - l0.translation).norm() < 1e-6);
        }
    }
    let l = sim.tool("left");
    let r = sim.tool("right");
    assert!(
        (l.translation - lt).norm() < 1e-3,
        "{}",
        (l.translation - lt).norm()
    );
    assert!(
        (r.translation - rt).norm() < 1e-3,
        "{}",
        (r.translation - rt).norm()
    );
    assert!(r.quaternion().angle_to(&rrot) < 2e-3);
    assert!(l.quaternion().angle_to(&l0.quaternion()) < 2e-3);
    // The torso was not in limits.joints: it never moved.
    let torso = sim.robot.model.dof_index("torso_yaw").unwrap();
    assert_eq!(sim.q[torso], sim.robot.nominal[torso]);
}

/// A table surface at height `z0` as a spring: the force on the tool when below it.
fn table_force(p: &Vector3<f64>, z0: f64, k: f64) -> [f64; 6] {
    let pen = (z0 - p.z).max(0.0);
    [0.0, 0.0, k * pen, 0.0, 0.0, 0.0]
}

#[test]
fn admittance_presses_with_the_desired_force_and_yields_elsewhere() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let z0 = p0.z - 0.01;
    let toml = r#"
[[admittance]]
effector = "flange"
directions = [[0.0, 0.0, -1.0]]
force_n = [10.0]
gain_mps_per_n = 0.004
compliance_mps_per_n = 0.002
[[orientation]]
effector = "flange"
"#;
    let mut ctl = controller(&sim, toml);
    let k_env = 2000.0;
    for _ in 0..800 {
        let w = table_force(&sim.tool("flange").translation, z0, k_env);
        ctl.inputs.wrench[0] = w;
        sim.step(&mut ctl);
    }
    let p = sim.tool("flange").translation;
    let f = table_force(&p, z0, k_env)[2];
    // Equilibrium: 10 N into a 2000 N/m table = 5 mm below its surface.
    assert!((f - 10.0).abs() < 0.2, "contact force {f}");
    assert!((p.x - p0.x).abs() < 1e-3 && (p.y - p0.y).abs() < 1e-3);
    // A 5 N sideways push: the tool yields along y at compliance * 5 = 10 mm/s.
    let y0 = p.y;
    for _ in 0..100 {
        let mut w = table_force(&sim.tool("flange").translation, z0, k_env);
        w[1] = 5.0;
        ctl.inputs.wrench[0] = w;
        sim.step(&mut ctl);
    }
    let dy = sim.tool("flange").translation.y - y0;
    assert!((dy - 0.005).abs() < 1e-3, "yielded {dy} m in 0.5 s");
    assert!(
        ctl.report().soft[0].error < 0.5,
        "force error {}",
        ctl.report().soft[0].error
    );
}

#[test]
fn workspace_box_is_never_left_while_a_target_pulls_out_of_it() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let zmin = p0.z - 0.05;
    let toml = format!(
        r#"
[[target]]
effector = "flange"
orientation_weight = 0.0
[[workspace]]
effector = "flange"
min = [-2.0, -2.0, {zmin}]
max = [2.0, 2.0, 2.0]
"#
    );
    let mut ctl = controller(&sim, &toml);
    ctl.inputs.targets[0] = Some(pose_at(
        p0 + Vector3::new(0.0, 0.0, -0.2),
        UnitQuaternion::identity(),
    ));
    let mut lowest = f64::INFINITY;
    let mut active = false;
    for _ in 0..500 {
        sim.step(&mut ctl);
        lowest = lowest.min(sim.tool("flange").translation.z);
        active |= ctl
            .report()
            .active_hard
            .iter()
            .any(|(k, _)| *k == HardKind::Workspace);
    }
    assert!(
        lowest >= zmin - 1e-5,
        "went {} below the box",
        zmin - lowest
    );
    let z = sim.tool("flange").translation.z;
    assert!(z - zmin < 1e-3, "stopped {} above the floor", z - zmin);
    assert!(active, "the workspace row was never reported active");
}

#[test]
fn tsr_box_holds_on_dual_arm() {
    let mut sim = Sim::new("dual_arm");
    let t0 = sim.tool("right");
    // TSR frame at the start pose; ±2 cm in x, ±1 cm in y, free z; roll/pitch ±0.1, yaw free.
    let tsr = Tsr {
        origin: pose_at(t0.translation, t0.quaternion()),
        ee_offset: Pose::IDENTITY,
        position_bounds_m: [
            Interval::symmetric(0.02),
            Interval::symmetric(0.01),
            Interval { lo: -1.0, hi: 1.0 },
        ],
        rpy_bounds_rad: [
            Interval::symmetric(0.1),
            Interval::symmetric(0.1),
            Interval::FREE_ANGLE,
        ],
    };
    let tsr_toml = toml::to_string(&serde_json::json!({
        "tsr": [{"effector": "right", "constraint": serde_json::to_value(&tsr).unwrap()}],
        "target": [{"effector": "right", "max_speed_mps": 0.1}],
    }))
    .unwrap();
    let mut ctl = controller(&sim, &tsr_toml);
    // The target lies 10 cm along the TSR's x (outside) and rotated 0.4 rad about its x (outside).
    let rt = t0.quaternion() * UnitQuaternion::from_scaled_axis(Vector3::new(0.4, 0.0, 0.0));
    let pt = t0.translation + t0.rotation * Vector3::new(0.1, 0.0, 0.05);
    ctl.inputs.targets[0] = Some(pose_at(pt, rt));
    let mut worst = 0.0f64;
    let mut worst_rot = 0.0f64;
    for _ in 0..600 {
        sim.step(&mut ctl);
        let t = sim.tool("right");
        let r = tsr.residual(&pose_at(t.translation, t.quaternion()));
        worst = worst.max(r.position_m);
        worst_rot = worst_rot.max(r.rotation_rad);
    }
    assert!(worst < 1e-4, "TSR position violated by {worst} m");
    assert!(worst_rot < 1e-3, "TSR rotation violated by {worst_rot} rad");
    // Converged onto the boundary: x at +2 cm in the TSR frame, z at its target (+5 cm).
    let t = sim.tool("right");
    let d = t0.rotation.transpose() * (t.translation - t0.translation);
    assert!((d.x - 0.02).abs() < 1e-3, "x in TSR frame {}", d.x);
    assert!((d.z - 0.05).abs() < 2e-3, "z in TSR frame {}", d.z);
}

#[test]
fn axis_lock_cone_holds_while_the_target_rotates_out_of_it() {
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    let axis_world = t0.rotation * Vector3::x();
    let lock = AxisLock {
        effector_axis: [1.0, 0.0, 0.0],
        frame_axis: [axis_world.x, axis_world.y, axis_world.z],
        relation: AxisRelation::Parallel,
        tolerance_rad: 0.1,
    };
    let toml = toml::to_string(&serde_json::json!({
        "axis_lock": [{"effector": "flange", "constraint": serde_json::to_value(&lock).unwrap()}],
        "target": [{"effector": "flange"}],
    }))
    .unwrap();
    let mut ctl = controller(&sim, &toml);
    // Target tilted 0.5 rad about the tool's y: its x axis leaves the cone.
    let rt = t0.quaternion() * UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.5, 0.0));
    ctl.inputs.targets[0] = Some(pose_at(t0.translation, rt));
    let mut worst = 0.0f64;
    for _ in 0..500 {
        sim.step(&mut ctl);
        let t = sim.tool("flange");
        worst = worst.max(lock.deviation(&pose_at(t.translation, t.quaternion())));
    }
    assert!(worst <= 0.1 + 1e-4, "cone left: {worst} rad");
    let t = sim.tool("flange");
    let dev = lock.deviation(&pose_at(t.translation, t.quaternion()));
    assert!(dev > 0.1 - 1e-3, "did not reach the cone's edge: {dev}");
}

#[test]
fn perpendicular_axis_lock_holds() {
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    // The tool's y axis stays perpendicular (±0.05 rad) to its starting x axis.
    let x0 = t0.rotation * Vector3::x();
    let lock = AxisLock {
        effector_axis: [0.0, 1.0, 0.0],
        frame_axis: [x0.x, x0.y, x0.z],
        relation: AxisRelation::Perpendicular,
        tolerance_rad: 0.05,
    };
    let toml = toml::to_string(&serde_json::json!({
        "axis_lock": [{"effector": "flange", "constraint": serde_json::to_value(&lock).unwrap()}],
        "target": [{"effector": "flange"}],
    }))
    .unwrap();
    let mut ctl = controller(&sim, &toml);
    // Rotating 0.4 rad about z tilts y towards x.
    let rt = t0.quaternion() * UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.4));
    ctl.inputs.targets[0] = Some(pose_at(t0.translation, rt));
    let mut worst = 0.0f64;
    for _ in 0..400 {
        sim.step(&mut ctl);
        let t = sim.tool("flange");
        worst = worst.max(lock.deviation(&pose_at(t.translation, t.quaternion())));
    }
    assert!(worst <= 0.05 + 1e-4, "perpendicular lock left: {worst}");
    assert!(worst > 0.05 - 1e-3, "never reached the edge: {worst}");
}

#[test]
fn line_tube_keeps_the_tool_near_the_line() {
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    let a = t0.translation;
    let b = a + Vector3::new(0.0, 0.0, -0.2);
    let tube = MoveInLine {
        lateral_tolerance_m: 0.01,
        orientation_tolerance_rad: Some(0.05),
    };
    let toml = toml::to_string(&serde_json::json!({
        "line_tube": [{"effector": "flange", "start": [a.x, a.y, a.z], "end": [b.x, b.y, b.z],
                        "constraint": serde_json::to_value(&tube).unwrap()}],
        "target": [{"effector": "flange"}],
    }))
    .unwrap();
    let mut ctl = controller(&sim, &toml);
    assert_eq!(ctl.qp_size().3, 1);
    // The target: 10 cm down the line and 5 cm off it, turned 0.3 rad.
    let rt = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.0, 0.0)) * t0.quaternion();
    ctl.inputs.targets[0] = Some(pose_at(a + Vector3::new(0.05, 0.0, -0.1), rt));
    let start = pose_at(a, t0.quaternion());
    let end = pose_at(b, t0.quaternion());
    let mut worst = 0.0f64;
    let mut worst_rot = 0.0f64;
    for _ in 0..500 {
        sim.step(&mut ctl);
        let t = sim.tool("flange");
        let r = tube.residual(&start, &end, &pose_at(t.translation, t.quaternion()));
        worst = worst.max(r.position_m);
        worst_rot = worst_rot.max(r.rotation_rad);
    }
    assert!(worst < 1e-4, "tube left by {worst} m");
    assert!(worst_rot < 1e-4, "orientation tube left by {worst_rot} rad");
    let p = sim.tool("flange").translation;
    assert!(
        (p.z - (a.z - 0.1)).abs() < 1e-3,
        "along the line: {}",
        p.z - a.z
    );
    assert!(
        (p.x - a.x - 0.01).abs() < 1e-3,
        "at the tube wall: {}",
        p.x - a.x
    );
}

#[test]
fn joint_position_and_velocity_limits_hold_against_an_unreachable_target() {
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    let toml = r#"
[limits]
velocity_scale = 0.5
[[target]]
effector = "flange"
orientation_weight = 0.0
gain = 20.0
max_speed_mps = 5.0
"#;
    let mut ctl = controller(&sim, toml);
    // 3 m away: out of reach, the arm stretches into its limits at half its velocity limits.
    ctl.inputs.targets[0] = Some(pose_at(
        t0.translation + Vector3::new(3.0, 0.0, 0.0),
        UnitQuaternion::identity(),
    ));
    let vmax: Vec<f64> = sim.robot.velocity_limits().to_vec();
    let mut peak = 0.0f64;
    for _ in 0..600 {
        sim.step(&mut ctl);
        for (v, m) in ctl.report().qdot.iter().zip(&vmax) {
            assert!(v.abs() <= 0.5 * m + 1e-6, "{v} above half of {m}");
            peak = peak.max(v.abs() / m);
        }
    }
    assert!(peak > 0.45, "never near the scaled velocity limit: {peak}");
}

#[test]
fn contact_force_above_the_limit_stops_with_a_named_outcome() {
    let mut sim = Sim::new("iiwa14");
    let p0 = sim.tool("flange").translation;
    let toml = format!(
        r#"
[limits]
force_limit_n = 30.0
[[path]]
effector = "flange"
waypoints = [{}, {}]
max_speed_mps = 0.05
max_accel_mps2 = 0.5
"#,
        v3(p0),
        v3(p0 + Vector3::new(0.1, 0.0, 0.0))
    );
    let mut ctl = controller(&sim, &toml);
    for _ in 0..50 {
        assert_eq!(sim.step(&mut ctl), Outcome::Move);
    }
    assert!(ctl.report().qdot.iter().any(|v| v.abs() > 1e-3));
    ctl.inputs.wrench[0] = [0.0, 20.0, 25.0, 0.0, 0.0, 0.0];
    let q_before = sim.q.clone();
    let out = sim.step(&mut ctl);
    let Outcome::Stop(Stop::ForceLimit {
        effector,
        force_n,
        limit_n,
    }) = out
    else {
        panic!("expected a force-limit stop, got {out:?}");
    };
    assert_eq!(effector, "flange");
    assert!((force_n - 20.0f64.hypot(25.0)).abs() < 1e-9);
    assert_eq!(limit_n, 30.0);
    assert!(ctl.report().qdot.iter().all(|v| *v == 0.0));
    assert_eq!(sim.q, q_before);
    // 29 N is below the limit: it moves again.
    ctl.inputs.wrench[0] = [0.0, 0.0, 29.0, 0.0, 0.0, 0.0];
    assert_eq!(sim.step(&mut ctl), Outcome::Move);
}

#[test]
fn bad_tick_inputs_are_named_errors() {
    let sim = Sim::new("iiwa14");
    let mut ctl = controller(&sim, "[[orientation]]\neffector = \"flange\"\n");
    let e = ctl.tick(&sim.q[..3], DT).unwrap_err();
    assert!(matches!(e, ControlError::Input(_)), "{e}");
    let mut q = sim.q.clone();
    q[2] = f64::NAN;
    assert!(ctl.tick(&q, DT).unwrap_err().to_string().contains("q[2]"));
    assert!(matches!(
        ctl.tick(&sim.q, 0.0).unwrap_err(),
        ControlError::Input(_)
    ));
}

#[test]
fn snapshot_matches_the_qp_size() {
    let mut sim = Sim::new("dual_arm");
    let l = sim.tool("left").translation;
    let toml = format!(
        r#"
[limits]
joints = ["left_arm", "right_arm"]
[[path]]
effector = "left"
waypoints = [{}, {}]
max_speed_mps = 0.05
max_accel_mps2 = 0.5
[[orientation]]
effector = "left"
[[target]]
effector = "right"
"#,
        v3(l),
        v3(l + Vector3::new(0.1, 0.0, 0.0))
    );
    let mut ctl = controller(&sim, &toml);
    sim.step(&mut ctl);
    let (n, neq, nin, nsoc) = ctl.qp_size();
    // 14 joints + 1 progress + (4 + 3 + 6) slacks; 2 x 14 joint rows + 2 progress rows.
    assert_eq!((n, neq, nin, nsoc), (14 + 1 + 13, 13, 30, 0));
    let s = ctl.snapshot();
    assert_eq!(s.a_eq.len(), neq * n);
    assert_eq!(s.g.len(), nin * n);
    // Clarabel's solution satisfies the exported equalities and inequalities.
    for r in 0..neq {
        let ax: f64 = (0..n).map(|c| s.a_eq[r * n + c] * s.x[c]).sum();
        assert!(
            (ax - s.b_eq[r]).abs() < 1e-6,
            "eq row {r}: {ax} vs {}",
            s.b_eq[r]
        );
    }
    for r in 0..nin {
        let gx: f64 = (0..n).map(|c| s.g[r * n + c] * s.x[c]).sum();
        assert!(gx <= s.h[r] + 1e-6, "ineq row {r}: {gx} > {}", s.h[r]);
    }
}

#[test]
fn a_joint_driven_into_its_position_limit_stops_at_it() {
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    // Only joint 1 moves; perception's target runs ahead of the tool, 0.3 rad further about the
    // base axis on every tick, so it pulls joint 1 into its +2.97 rad limit.
    let toml = r#"
[limits]
joints = ["iiwa_joint_1"]
[[target]]
effector = "flange"
orientation_weight = 0.0
max_speed_mps = 1.0
"#;
    let mut ctl = controller(&sim, toml);
    let _ = t0;
    let j1 = sim.robot.model.dof_index("iiwa_joint_1").unwrap();
    let hi = sim.robot.model.upper_limits()[j1];
    let lo = sim.robot.model.lower_limits()[j1];
    let mut extreme = 0.0f64;
    let ahead = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.3));
    for _ in 0..1000 {
        let p = sim.tool("flange").translation;
        ctl.inputs.targets[0] = Some(pose_at(ahead * p, UnitQuaternion::identity()));
        sim.step(&mut ctl); // asserts within_limits on every tick
        extreme = extreme.max(sim.q[j1].abs());
    }
    let q1 = sim.q[j1];
    let gap = (hi - q1).min(q1 - lo);
    assert!(gap < 1e-3, "joint 1 at {q1}, {gap} from its limit");
    assert!(gap >= 0.0 && extreme <= hi.max(-lo));
    assert!(ctl
        .report()
        .active_hard
        .iter()
        .any(|(k, d)| *k == HardKind::Joint && *d == j1));
}

#[test]
fn path_orientations_are_followed_along_the_progress() {
    // The tool turns 0.4 rad about the base z axis over the first segment and 0.3 rad about x
    // over the second, while its point follows the path: the orientation rows (slerp at s, the
    // segment's rotation rate as feed-forward on ṡ) keep it within a few mrad all the way.
    let mut sim = Sim::new("iiwa14");
    let t0 = sim.tool("flange");
    let (p0, r0) = (t0.translation, t0.quaternion());
    let p1 = p0 + Vector3::new(0.0, 0.12, 0.0);
    let p2 = p1 + Vector3::new(0.0, 0.0, -0.08);
    let r1 = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.4)) * r0;
    let r2 = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.0, 0.0)) * r1;
    let q = |r: &UnitQuaternion<f64>| {
        format!("{{ w = {}, x = {}, y = {}, z = {} }}", r.w, r.i, r.j, r.k)
    };
    let toml = format!(
        r#"
[[path]]
effector = "flange"
waypoints = [{}, {}, {}]
orientations = [{}, {}, {}]
max_speed_mps = 0.08
max_accel_mps2 = 0.3
"#,
        v3(p0),
        v3(p1),
        v3(p2),
        q(&r0),
        q(&r1),
        q(&r2)
    );
    let mut ctl = controller(&sim, &toml);
    let mut worst: f64 = 0.0;
    let mut done = false;
    for _ in 0..1200 {
        assert_eq!(sim.step(&mut ctl), Outcome::Move);
        worst = worst.max(ctl.report().soft[0].rotation);
        if ctl.paths_done(1e-3) {
            done = true;
            break;
        }
    }
    assert!(done, "path never finished");
    let end = sim.tool("flange");
    assert!((end.translation - p2).norm() < 1e-3);
    let err = end.quaternion().angle_to(&r2);
    assert!(
        err < 2e-3,
        "end orientation {err} rad from the last waypoint's"
    );
    // along the way: within 0.02 rad of the slerped reference
    assert!(worst < 0.02, "orientation lagged {worst} rad");
}

#[test]
fn path_orientations_need_one_unit_quaternion_per_waypoint() {
    let base = r#"
[[path]]
effector = "flange"
waypoints = [[0.5, 0.0, 0.5], [0.5, 0.1, 0.5]]
max_speed_mps = 0.1
max_accel_mps2 = 0.4
"#;
    let e = TaskConfig::from_toml_str(&format!(
        "{base}orientations = [{{ w = 1.0, x = 0.0, y = 0.0, z = 0.0 }}]\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("path[0].orientations") && e.contains("one orientation per waypoint"),
        "{e}"
    );
    let e = TaskConfig::from_toml_str(&format!(
        "{base}orientations = [{{ w = 1.0, x = 0.0, y = 0.0, z = 0.0 }}, {{ w = 2.0, x = 0.0, y = 0.0, z = 0.0 }}]\n"
    ))
    .unwrap_err()
    .to_string();
    // (the contract's quaternion reader refuses it while parsing, naming the line)
    assert!(e.contains("line 7") && e.contains("unit quaternion"), "{e}");
}

#[test]
fn posture_converges_to_its_reference_and_follows_a_path_without_holding_it_back() {
    // Alone: every active joint to the reference (ė = -k e, k = 5: < 1e-3 of 0.3 rad in 2 s).
    let mut sim = Sim::new("iiwa14");
    let mut ctl = controller(&sim, "[posture]\ngain = 5.0\nweight = 1.0\n");
    let mut reference = sim.q.clone();
    reference[2] += 0.3;
    reference[5] -= 0.2;
    ctl.inputs.posture = Some(reference.clone());
    for _ in 0..400 {
        assert_eq!(sim.step(&mut ctl), Outcome::Move);
    }
    let err: f64 = sim
        .q
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 1e-3, "posture error {err}");
    // With a path: a joint motion q(λ) = q0 + λ u, its tool curve (FK at 11 points) as the
    // path, and the posture reference at the progress with its rate along it as the
    // feed-forward: the path finishes on the trapezoid's time and the joints end on the
    // reference (without the feed-forward, `path` unset, they end 0.016 rad off: checked by hand).
    let mut sim = Sim::new("iiwa14");
    let q0 = sim.q.clone();
    let u = [0.3, 0.2, -0.1, -0.3, 0.1, 0.2, 0.0];
    let at = |l: f64| -> Vec<f64> {
        let mut q = q0.clone();
        for (i, ui) in u.iter().enumerate() {
            q[i] += l * ui;
        }
        q
    };
    let mut pts = Vec::new();
    for i in 0..=10 {
        sim.q = at(i as f64 / 10.0);
        pts.push(sim.tool("flange").translation);
    }
    sim.q = q0.clone();
    let cum: Vec<f64> = std::iter::once(0.0)
        .chain(pts.windows(2).scan(0.0, |a, w| {
            *a += (w[1] - w[0]).norm();
            Some(*a)
        }))
        .collect();
    let toml = format!(
        "[[path]]\neffector = \"flange\"\nwaypoints = [{}]\nmax_speed_mps = 0.1\nmax_accel_mps2 = 0.4\nprogress_weight = 100.0\n[posture]\npath = 0\n",
        pts.iter().map(|p| v3(*p)).collect::<Vec<_>>().join(", ")
    );
    let mut ctl = controller(&sim, &toml);
    let len = cum[10];
    let mut done = None;
    for k in 0..1000 {
        let s = ctl.progress(0).unwrap();
        let j = cum.partition_point(|&c| c <= s).clamp(1, 10) - 1;
        let seg = cum[j + 1] - cum[j];
        let l = (j as f64 + ((s - cum[j]) / seg).clamp(0.0, 1.0)) / 10.0;
        ctl.inputs.posture = Some(at(l));
        ctl.inputs.posture_rate = Some(
            (0..q0.len())
                .map(|i| u.get(i).copied().unwrap_or(0.0) * 0.1 / seg)
                .collect(),
        );
        assert_eq!(sim.step(&mut ctl), Outcome::Move);
        if ctl.paths_done(1e-3) {
            done = Some(k);
            break;
        }
    }
    let k = done.expect("path with a posture never finished");
    // length / top speed plus the ramps, in ticks of 5 ms
    let nominal = (len / 0.1 + 0.1 / 0.4) / DT;
    assert!(
        (k as f64) < 1.2 * nominal,
        "finished at tick {k}, the trapezoid takes {nominal:.0} ({len:.3} m)"
    );
    let err: f64 = sim
        .q
        .iter()
        .zip(at(1.0))
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 0.01, "ended {err} rad from the reference's end");
}
