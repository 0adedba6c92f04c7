//! The whole loop in one thread, in lock step with the simulation clock: the simulator, planner
//! and executor libraries exchange exactly the messages their services would publish (robot
//! state, plans, approvals, joint and gripper commands, executor status), so a trial is
//! deterministic and runs as fast as the CPU allows. Object poses are the simulator's ground
//! truth (the bus stack uses perception instead), or that truth with a seeded perception error
//! ([`PerceptionNoise`], `apprentice demo --perception-noise`).
//!
//! The messages are the services' own: plans and planner error replies come from
//! [`PlannerService::handle_with`] (timed by [`NoClock`]: no wall-clock budget, so the same
//! request always gives the same plan), object poses from the sequencer service's reading of
//! SIM_SCENE_STATE ([`scene_poses`]), robot and scene state from the simulator library, executor
//! status from the executor library.

use apprentice_contract::Pose;
use apprentice_executor::Executor;
use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{
    error_reply_t, plan_request_t, plan_t, sim_check_t, task_step_t,
};
use apprentice_lcmtypes::channels;
use apprentice_planner::service::{PlannerService, Reply};
use apprentice_planner::NoClock;
use apprentice_robot::Robot;
use apprentice_sequencer::service::scene_poses;
use apprentice_sequencer::{Counts, Output, Sequencer};
use apprentice_service::ManualClock;
use apprentice_sim::Sim;
use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The result of one trial.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// Every physical check of the simulator ok (and there is at least one).
    pub success: bool,
    pub checks: Vec<sim_check_t>,
    pub counts: Counts,
    pub finished: bool,
    pub aborted: bool,
    /// Steps reached (index of the step the sequencer ended on).
    pub steps_done: usize,
    pub sim_s: f64,
    pub detail: String,
    /// Every TASK_STEP message, for replays and tests.
    pub steps: Vec<task_step_t>,
}

/// The simulator's ground-truth object poses, read as the sequencer service reads
/// SIM_SCENE_STATE.
pub fn ground_truth(sim: &Sim) -> BTreeMap<String, Pose> {
    scene_poses(&sim.scene_state())
}

/// A perception error on the object poses the sequencer sees (and through its requests the
/// planner), never on the simulator's truth: per trial and per object a constant pose error,
/// the position `position_m` off in a uniformly random direction and the orientation turned by
/// `rotation_rad` about a uniformly random axis (through the object's origin), drawn from
/// `seed` and the object's name. Constant, not fresh per reading: a fixed camera sees a static
/// object with the same bias every frame (calibration, tag corner error), and the sequencer's
/// goal frames keep the first poses anyway; a moving object (a door swinging open, a carried
/// cylinder) keeps its error in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionNoise {
    pub position_m: f64,
    pub rotation_rad: f64,
    pub seed: u64,
}

/// RNG stream of the perception error (apart from the simulator's).
const PERCEPTION_STREAM: u64 = 0x7065_7263;

impl PerceptionNoise {
    /// `none` or `POS_M:ROT_RAD` (e.g. `0.005:0.02`), both finite and >= 0; None for `none`
    /// and `0:0`.
    pub fn parse(spec: &str, seed: u64) -> Result<Option<PerceptionNoise>, String> {
        let bad = |why: &str| {
            format!("--perception-noise {spec}: {why} (none | POS_M:ROT_RAD, e.g. 0.005:0.02)")
        };
        let Some((position_m, rotation_rad)) =
            apprentice_sim::calibration::parse_magnitudes(spec).map_err(bad)?
        else {
            return Ok(None);
        };
        if position_m > 0.1 || rotation_rad > 0.5 {
            return Err(bad("at most 0.1 m and 0.5 rad"));
        }
        Ok(Some(PerceptionNoise {
            position_m,
            rotation_rad,
            seed,
        }))
    }

    /// The pose error of `object` this trial: (translation, rotation), applied as
    /// `p + dp`, `dR * R`.
    pub fn error(&self, object: &str) -> (Vector3<f64>, UnitQuaternion<f64>) {
        // FNV-1a of the name: a per-object stream that does not depend on which objects exist
        let h = object.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
        });
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ h);
        rng.set_stream(PERCEPTION_STREAM);
        let dp = apprentice_sim::calibration::random_unit(&mut rng) * self.position_m;
        let axis = Unit::new_normalize(apprentice_sim::calibration::random_unit(&mut rng));
        (
            dp,
            UnitQuaternion::from_axis_angle(&axis, self.rotation_rad),
        )
    }

    /// `truth` as this perception sees it.
    pub fn apply(&self, truth: BTreeMap<String, Pose>) -> BTreeMap<String, Pose> {
        truth
            .into_iter()
            .map(|(name, p)| {
                let (dp, dr) = self.error(&name);
                let seen = Pose::from_parts(p.translation() + dp, dr * p.rotation());
                (name, seen)
            })
            .collect()
    }
}

/// What the sequencer is told about the objects: the truth, or the truth with `noise`.
fn perceived(sim: &Sim, noise: Option<&PerceptionNoise>) -> BTreeMap<String, Pose> {
    let truth = ground_truth(sim);
    match noise {
        Some(n) => n.apply(truth),
        None => truth,
    }
}

/// apprentice-planner in lock step: the planner service on the simulation clock (plans and error
/// replies stamped with the simulated time), untimed, with no budget cap of its own (a request's
/// budget is its own and its header's, as on the bus).
pub struct LockstepPlanner {
    clock: Arc<ManualClock>,
    service: PlannerService,
}

impl LockstepPlanner {
    pub fn new(robot: Robot) -> LockstepPlanner {
        let clock = Arc::new(ManualClock::new(0));
        let service = PlannerService::new(Arc::new(robot), clock.clone(), f64::INFINITY);
        LockstepPlanner { clock, service }
    }

    /// What apprentice-planner answers to `request` at simulated time `now`.
    pub fn answer(&self, request: &plan_request_t, now: i64) -> Reply {
        self.clock.set(now);
        self.service.handle_with(request, &NoClock)
    }
}

/// Run one task until the sequencer finishes or aborts (or `max_sim_s` of simulated time),
/// stepping the simulator by `dt_us`.
pub fn run_trial(
    sim: &mut Sim,
    executor: &mut Executor,
    seq: &mut Sequencer,
    dt_us: i64,
    max_sim_s: f64,
) -> TrialResult {
    run_trial_tapped(sim, executor, seq, dt_us, max_sim_s, &mut |_, _, _| {})
}

/// Robot states are handed to the tap at this fraction of the simulation steps (10 Hz at the
/// usual 100 Hz step): enough to follow the motion in a log without swamping it.
pub const TAP_STATE_EVERY: u64 = 10;

/// [`run_trial`], handing `tap(channel, encoded message, sim utime)` every message the services
/// would have published on the bus (plan requests, plans, approvals, gripper commands, task steps
/// and status, executor status changes, robot state at 10 Hz, and the final scene state), so that
/// a lockstep run can be logged and replayed like a bus session.
pub fn run_trial_tapped(
    sim: &mut Sim,
    executor: &mut Executor,
    seq: &mut Sequencer,
    dt_us: i64,
    max_sim_s: f64,
    tap: &mut dyn FnMut(&str, &[u8], i64),
) -> TrialResult {
    run_trial_perceived(sim, executor, seq, dt_us, max_sim_s, None, tap)
}

/// [`run_trial_tapped`] with the sequencer seeing the objects through `noise` (None: the truth).
pub fn run_trial_perceived(
    sim: &mut Sim,
    executor: &mut Executor,
    seq: &mut Sequencer,
    dt_us: i64,
    max_sim_s: f64,
    noise: Option<&PerceptionNoise>,
    tap: &mut dyn FnMut(&str, &[u8], i64),
) -> TrialResult {
    fn send<T: Message>(
        tap: &mut dyn FnMut(&str, &[u8], i64),
        ch: apprentice_lcm::Channel<T>,
        m: &T,
        t: i64,
    ) {
        if let Ok(b) = m.encode() {
            tap(ch.name(), &b, t);
        }
    }
    let mut step_no: u64 = 0;
    let mut last_exec: Option<(i8, String)> = None;
    let planner = LockstepPlanner::new(executor.robot().clone());
    let t0 = sim.utime();
    let mut steps = Vec::new();
    let mut pending_plans: Vec<plan_t> = Vec::new();
    seq.on_object_poses(perceived(sim, noise));
    loop {
        let now = sim.utime();
        if seq.done() || (now - t0) as f64 * 1e-6 > max_sim_s {
            break;
        }
        let rs = sim.robot_state();
        if step_no.is_multiple_of(TAP_STATE_EVERY) {
            send(tap, channels::ROBOT_STATE, &rs, now);
        }
        step_no += 1;
        if step_no.is_multiple_of(TAP_STATE_EVERY) {
            // As perception keeps publishing on the bus: the sequencer's goal frames keep the
            // first poses, its collision requests follow the objects (a door that swung open).
            seq.on_object_poses(perceived(sim, noise));
        }
        if let Err(e) = executor.on_robot_state(&rs) {
            log::warn!("executor: {e}");
        }
        if let Err(e) = seq.on_robot_state(&rs) {
            log::warn!("sequencer: {e}");
        }
        for p in pending_plans.drain(..) {
            send(tap, channels::PLAN, &p, now);
            if let Err(e) = executor.on_plan(p.clone()) {
                log::warn!("executor: {e}");
            }
            seq.on_plan(&p);
        }
        for o in seq.tick(now) {
            match o {
                Output::PlanRequest(r) => {
                    send(tap, channels::PLAN_REQUEST, &r, now);
                    match planner.answer(&r, now) {
                        Reply::Plan(p) => pending_plans.push(*p),
                        Reply::Error(e) => {
                            send(tap, channels::ERROR_REPLY, &e, now);
                            seq.on_error_reply(&e);
                        }
                    }
                }
                Output::Approval(a) => {
                    send(tap, channels::PLAN_APPROVAL, &a, now);
                    if let Err(e) = executor.on_approval(&a.plan_id, &a.plan_digest, a.approve, now)
                    {
                        log::warn!("executor refused {}: {e}", a.plan_id);
                        // as the executor service answers a refusal
                        let st = executor.last_status(now);
                        send(tap, channels::EXEC_STATUS, &st, now);
                        seq.on_exec_status(&st);
                    }
                }
                Output::Control(c) => {
                    send(tap, channels::EXEC_CONTROL, &c, now);
                    if let Err(e) = executor.on_control(c.command, now) {
                        log::warn!("executor control {}: {e}", c.command);
                    }
                }
                // (through the executor, as on the bus: a stop or pause refuses it)
                Output::Gripper(r) => {
                    send(tap, channels::GRIPPER_REQUEST, &r, now);
                    match executor.on_gripper_request(&r, now) {
                        Ok(g) => {
                            send(tap, channels::GRIPPER_COMMAND, &g, now);
                            if let Err(e) = sim.command_gripper(&g) {
                                log::warn!("sim: gripper {}: {e}", g.effector);
                            }
                        }
                        Err(e) => {
                            log::warn!("executor: {e}");
                            let reply = error_reply_t {
                                utime: now,
                                request_id: r.header.request_id.clone(),
                                service: "executor".into(),
                                code: error_reply_t::CODE_REFUSED,
                                message: e.to_string(),
                            };
                            send(tap, channels::ERROR_REPLY, &reply, now);
                            seq.on_error_reply(&reply);
                        }
                    }
                }
                Output::Step(s) => {
                    send(tap, channels::TASK_STEP, &s, now);
                    log::debug!(
                        "{} step {}/{} phase {} {} (keyframe error {:.4} m / {:.4} rad; nudge {} {:.4?})",
                        s.task,
                        s.step,
                        s.num_steps,
                        s.phase,
                        s.detail,
                        s.keyframe_error_m,
                        s.keyframe_error_rad,
                        s.nudge_effector,
                        s.nudge
                    );
                    steps.push(s);
                }
                Output::Status(st) => send(tap, channels::TASK_STATUS, &st, now),
            }
        }
        let (cmd, st) = executor.tick(now);
        if let Some(cmd) = cmd {
            if let Err(e) = sim.command_joints(&cmd) {
                log::warn!("sim: command: {e}");
            }
        }
        let key = (st.state, st.plan_id.clone());
        if last_exec.as_ref() != Some(&key) {
            log::debug!(
                "executor {} state {}: {} (max tracking error {:.4})",
                st.plan_id,
                st.state,
                st.detail,
                st.max_tracking_error
            );
            send(tap, channels::EXEC_STATUS, &st, now);
            last_exec = Some(key);
        }
        seq.on_exec_status(&st);
        if let Err(e) = sim.step(dt_us) {
            log::warn!("sim: {e}");
            break;
        }
    }
    send(
        tap,
        channels::SIM_SCENE_STATE,
        &sim.scene_state(),
        sim.utime(),
    );
    let checks = sim.checks();
    TrialResult {
        success: !checks.is_empty() && checks.iter().all(|c| c.ok),
        checks,
        counts: seq.counts(),
        finished: seq.finished(),
        aborted: seq.aborted(),
        steps_done: seq.step(),
        sim_s: (sim.utime() - t0) as f64 * 1e-6,
        detail: seq.detail().to_string(),
        steps,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn scene() -> BTreeMap<String, Pose> {
        let mut m = BTreeMap::new();
        m.insert(
            "cylinder".to_string(),
            Pose::from_parts(Vector3::new(0.6, -0.2, 0.8), UnitQuaternion::identity()),
        );
        m.insert(
            "container".to_string(),
            Pose::from_parts(
                Vector3::new(0.5, 0.3, 0.75),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7),
            ),
        );
        m
    }

    #[test]
    fn every_object_is_seen_exactly_the_magnitude_off_and_the_same_every_reading() {
        let n = PerceptionNoise::parse("0.005:0.02", 42).unwrap().unwrap();
        let truth = scene();
        let seen = n.apply(truth.clone());
        assert_eq!(seen, n.apply(truth.clone()));
        let mut dirs = Vec::new();
        for (name, t) in &truth {
            let s = &seen[name];
            let dp = s.translation() - t.translation();
            assert!((dp.norm() - 0.005).abs() < 1e-12, "{name}: {}", dp.norm());
            let a = s.rotation().angle_to(&t.rotation());
            assert!((a - 0.02).abs() < 1e-12, "{name}: {a}");
            dirs.push(dp / 0.005);
        }
        // different objects, different errors; another trial's seed, another error
        assert!((dirs[0] - dirs[1]).norm() > 1e-3);
        let other = PerceptionNoise::parse("0.005:0.02", 43).unwrap().unwrap();
        let (a, _) = n.error("cylinder");
        let (b, _) = other.error("cylinder");
        assert!((a - b).norm() > 1e-4);
        // the error does not depend on which other objects are seen
        let mut one = BTreeMap::new();
        one.insert("cylinder".to_string(), truth["cylinder"]);
        assert_eq!(n.apply(one)["cylinder"], seen["cylinder"]);
    }

    #[test]
    fn perception_noise_specs() {
        assert_eq!(PerceptionNoise::parse("none", 1).unwrap(), None);
        assert_eq!(PerceptionNoise::parse("0:0", 1).unwrap(), None);
        assert_eq!(
            PerceptionNoise::parse("0.005:0", 7).unwrap(),
            Some(PerceptionNoise {
                position_m: 0.005,
                rotation_rad: 0.0,
                seed: 7
            })
        );
        for bad in ["5", "a:1", "-0.1:0", "0.2:0", "0:0.6", "1:2:3", "inf:0"] {
            let e = PerceptionNoise::parse(bad, 1).unwrap_err();
            assert!(e.starts_with(&format!("--perception-noise {bad}:")), "{e}");
        }
    }
}
