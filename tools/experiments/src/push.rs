//! The disturbance experiment of issue 15 (`apprentice experiment push`, tests/reactive_push.rs):
//! the reactive executor runs a move-in-line of dual_arm's right hand in the simulator (contact
//! model on: a 2000 N/m arm impedance, the wrist wrench in the robot state), in lock step at
//! 200 Hz, while a scripted push acts on the tool across the line. Reported: how far the true
//! tool point is off the straight line before, during and after the push, the measured wrist
//! force, and how the plan ended (DONE, or FAILED by the force limit).

use apprentice_contract::{PlanReport, Report, ResidualEntry, Status};
use apprentice_executor::reactive::ReactiveConfig;
use apprentice_executor::{ExecConfig, Executor, Fault};
use apprentice_lcmtypes::apprentice::{exec_status_t, plan_t};
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;
use apprentice_sim::contact::{ContactConfig, Push};
use apprentice_sim::{Sim, SimConfig};

/// Simulation (and control) step, µs.
pub const DT_US: i64 = 5_000;
/// The push starts this far into the plan, s.
pub const PUSH_START_S: f64 = 1.0;

/// The right arm's joints moved by a small step (a nearly straight tool motion) over 2.5 s in 8
/// knots, with a move-in-line row for the right hand in its report.
pub fn line_plan(robot: &Robot) -> Result<plan_t, String> {
    let g = robot
        .joint_group("right_arm")
        .ok_or_else(|| format!("robot {} has no joint group right_arm", robot.name))?;
    let dofs = robot.model.dofs();
    let names: Vec<String> = g.dofs.iter().map(|&d| dofs[d].name.clone()).collect();
    let dir = [0.1, 0.08, 0.0, -0.12, 0.0, 0.06, 0.0];
    let n = 8;
    let q: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let a = k as f64 / (n - 1) as f64;
            g.dofs
                .iter()
                .zip(dir)
                .map(|(&d, u)| robot.nominal[d] + a * u)
                .collect()
        })
        .collect();
    let e = robot
        .end_effector("right")
        .ok_or_else(|| format!("robot {} has no end effector right", robot.name))?;
    let frame = robot
        .model
        .frames()
        .get(e.frame.index())
        .map(|f| f.name.clone())
        .unwrap_or_default();
    let mut report = Report::default();
    report.residuals.push(ResidualEntry {
        constraint: "move_in_line".into(),
        effector: "right".into(),
        frame,
        target_frame: "line:right".into(),
        knot: 1,
        position_m: 0.0,
        rotation_rad: 0.0,
        detail: String::new(),
        satisfied: true,
    });
    Ok(plan_t {
        utime: 0,
        request_id: "req-line".into(),
        status: plan_t::STATUS_SOLVED,
        plan_id: "line".into(),
        robot: robot.name.clone(),
        num_joints: names.len() as i32,
        joint_names: names,
        num_knots: n,
        t: (0..n).map(|k| 2.5 * k as f64 / (n - 1) as f64).collect(),
        q,
        report_json: serde_json::to_string(&PlanReport {
            status: Status::Solved,
            report,
            ppca: None,
        })
        .map_err(|e| e.to_string())?,
        ..Default::default()
    })
}

/// One run.
#[derive(Debug, Clone)]
pub struct PushRun {
    pub push_n: f64,
    pub push_s: f64,
    pub end: exec_status_t,
    pub fault: Option<Fault>,
    /// (time s, lateral distance of the true tool point from the straight line, m), per step.
    pub lateral: Vec<(f64, f64)>,
    /// Largest measured wrist force, N.
    pub max_force: f64,
}

impl PushRun {
    /// Largest lateral distance in `[from, to)` s.
    pub fn max_in(&self, from: f64, to: f64) -> f64 {
        self.lateral
            .iter()
            .filter(|(t, _)| *t >= from && *t < to)
            .map(|(_, d)| *d)
            .fold(0.0, f64::max)
    }

    /// Time of the last step, s.
    pub fn end_s(&self) -> f64 {
        self.lateral.last().map_or(0.0, |l| l.0)
    }

    /// The figures: off the line before / during / from 0.3 s after the push / at the end
    /// (mm), force, outcome.
    pub fn to_json(&self) -> serde_json::Value {
        let (a, b) = (PUSH_START_S, PUSH_START_S + self.push_s);
        serde_json::json!({
            "push_n": self.push_n,
            "push_s": self.push_s,
            "state": match self.end.state {
                exec_status_t::STATE_DONE => "DONE",
                exec_status_t::STATE_FAILED => "FAILED",
                _ => "OTHER",
            },
            "end_s": self.end_s(),
            "detail": self.end.detail,
            "max_off_line_mm": self.max_in(0.0, f64::INFINITY) * 1e3,
            "before_push_mm": self.max_in(0.0, a) * 1e3,
            "during_push_mm": self.max_in(a, b) * 1e3,
            "after_push_mm": self.max_in(b + 0.3, f64::INFINITY) * 1e3,
            "end_mm": self.lateral.last().map_or(0.0, |l| l.1) * 1e3,
            "max_force_n": self.max_force,
            "force_limit_stop": matches!(self.fault, Some(Fault::ForceLimit { .. })),
        })
    }
}

/// The move-in-line under a push of `push_n` N across the line for `push_s` s from
/// [`PUSH_START_S`] (0 N: no push), force limit `force_limit_n`.
pub fn run(push_n: f64, push_s: f64, force_limit_n: f64) -> Result<PushRun, String> {
    let robot = Robot::load("dual_arm").map_err(|e| e.to_string())?;
    let scene = apprentice_sim::scene::load("pick_drop").map_err(|e| e.to_string())?;
    let mut sim =
        Sim::new(robot.clone(), scene, SimConfig::default()).map_err(|e| e.to_string())?;
    sim.set_contact(ContactConfig::default())
        .map_err(|e| e.to_string())?;
    let plan = line_plan(&robot)?;
    let frame = robot
        .end_effector("right")
        .ok_or("no end effector right")?
        .frame;
    // The line: FK of the first and last knots (what the executor makes its tube).
    let fk = |q: &[f64]| -> Result<Vector3<f64>, String> {
        let mut full = robot.nominal.clone();
        for (n, v) in plan.joint_names.iter().zip(q) {
            let d = robot.model.dof_index(n).ok_or("unknown joint")?;
            full[d] = *v;
        }
        let mut st = robot.model.new_state();
        robot
            .model
            .forward_kinematics(&full, &mut st)
            .map_err(|e| e.to_string())?;
        Ok(st.pose(frame).map_err(|e| e.to_string())?.translation)
    };
    let last = plan.q.last().ok_or("plan without knots")?;
    let (a, b) = (fk(&plan.q[0])?, fk(last)?);
    let u = (b - a).normalize();
    let side = u.cross(&Vector3::z()).normalize();
    if push_n > 0.0 {
        sim.add_push(Push {
            effector: "right".into(),
            force: side * push_n,
            start_s: PUSH_START_S,
            duration_s: push_s,
        })
        .map_err(|e| e.to_string())?;
    }
    let mut ex = Executor::new(
        robot.clone(),
        ExecConfig {
            // (the plan turns the hand: a joint-space interpolation, not a learned line; the
            // tube's orientation bound would hold it back)
            reactive: Some(ReactiveConfig {
                line_orientation_tolerance_rad: None,
                force_limit_n,
                ..Default::default()
            }),
            ..Default::default()
        },
    );
    let e = |x: &dyn std::fmt::Display| x.to_string();
    ex.on_robot_state(&sim.robot_state()).map_err(|x| e(&x))?;
    ex.on_plan(plan).map_err(|x| e(&x))?;
    let digest = ex.held_digest("line").ok_or("plan not held")?.to_string();
    ex.on_approval("line", &digest, true, sim.utime())
        .map_err(|x| e(&x))?;
    let mut lateral = Vec::new();
    let mut max_force: f64 = 0.0;
    loop {
        sim.step(DT_US).map_err(|x| e(&x))?;
        let rs = sim.robot_state();
        let f = &rs.force_torque.r_hand_force;
        max_force = max_force.max(f.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt());
        ex.on_robot_state(&rs).map_err(|x| e(&x))?;
        let (cmd, st) = ex.tick(sim.utime());
        if let Some(c) = cmd {
            sim.command_joints(&c).map_err(|x| e(&x))?;
        }
        let p = sim
            .effector_pose("right")
            .ok_or("the simulator has no effector right")?
            .translation
            .vector;
        let t = ((p - a).dot(&u)).clamp(0.0, (b - a).norm());
        lateral.push((sim.utime() as f64 * 1e-6, (p - (a + u * t)).norm()));
        if matches!(
            st.state,
            exec_status_t::STATE_DONE | exec_status_t::STATE_FAILED
        ) || sim.utime() > 12_000_000
        {
            return Ok(PushRun {
                push_n,
                push_s,
                end: st,
                fault: ex.faults().2.cloned(),
                lateral,
                max_force,
            });
        }
    }
}
