//! The simulator on the bus.
//!
//! [`SimService`] wraps a [`Sim`] with its output schedule and is driven one tick at a time
//! ([`SimService::tick`] returns what to publish), so tests step it deterministically without a
//! bus. [`run`] is the loop of the binary: drain commands, tick, publish, and sleep so that the
//! simulation advances `speed` simulated seconds per wall second. Images are rendered on a worker
//! thread; when it is still busy with the previous frame, a frame is skipped (counted).

use crate::camera;
use crate::error::{CommandError, SimError};
use crate::sim::Sim;
use apprentice_lcm::{Lcm, LcmError};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, gripper_command_t, heartbeat_t, joint_command_t, sim_clock_t, sim_reset_t,
    sim_scene_state_t,
};
use apprentice_lcmtypes::bot_core::{image_t, pose_t, robot_state_t};
use apprentice_lcmtypes::channels;
use apprentice_scene::{RenderObject, Renderer};
use apprentice_service::command_auth::{AuthCounts, CommandKey, Verifier};
use apprentice_service::{error_reply, Clock, ServiceStats, Shutdown};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Service name in heartbeats and error replies.
pub const SERVICE: &str = "sim";

/// Output rates (per simulated second) and the real-time factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    /// Steps (and robot states, clock ticks) per simulated second. Default 100.
    pub rate_hz: f64,
    /// Camera images per simulated second (0 = no camera). Default 10.
    pub camera_hz: f64,
    /// Scene states per simulated second. Default 10.
    pub scene_hz: f64,
    /// Simulated seconds per wall second. Default 1.
    pub speed: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Rates {
            rate_hz: 100.0,
            camera_hz: 10.0,
            scene_hz: 10.0,
            speed: 1.0,
        }
    }
}

impl Rates {
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |arg: &'static str, value: f64, reason| SimError::Rate { arg, value, reason };
        if !(self.rate_hz >= 1.0 && self.rate_hz <= 10_000.0) {
            return Err(bad("--rate-hz", self.rate_hz, "must be in 1..=10000"));
        }
        for (f, v) in [
            ("--camera-hz", self.camera_hz),
            ("--scene-hz", self.scene_hz),
        ] {
            if !(v >= 0.0 && v <= self.rate_hz) {
                return Err(bad(f, v, "must be in 0..=rate-hz"));
            }
        }
        if !(self.speed > 0.0 && self.speed <= 1000.0) {
            return Err(bad("--speed", self.speed, "must be in (0, 1000]"));
        }
        Ok(())
    }

    /// Microseconds of simulated time per step.
    pub fn step_us(&self) -> i64 {
        (1e6 / self.rate_hz).round() as i64
    }
}

/// What one tick produced.
#[derive(Debug, Clone)]
pub struct TickOutput {
    pub robot_state: robot_state_t,
    pub clock: sim_clock_t,
    /// When a scene state is due.
    pub scene_state: Option<sim_scene_state_t>,
    /// When an image is due: the render boxes, the camera pose and the image time.
    pub camera: Option<(Vec<RenderObject>, pose_t, i64)>,
}

/// The shared simulation time, for heartbeats and logs (`Clock`).
#[derive(Debug, Clone, Default)]
pub struct SimTime(Arc<AtomicI64>);

impl SimTime {
    pub fn set(&self, utime: i64) {
        self.0.store(utime, Ordering::SeqCst);
    }
}

impl Clock for SimTime {
    fn now_utime(&self) -> i64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// A simulation with its output schedule.
pub struct SimService {
    sim: Sim,
    rates: Rates,
    next_camera: i64,
    next_scene: i64,
    time: SimTime,
    wall: Arc<dyn Clock>,
    /// With a session key: commands must carry a valid tag and a rising counter.
    auth: Option<Verifier>,
}

fn pose_msg(iso: &nalgebra::Isometry3<f64>, utime: i64) -> pose_t {
    let t = iso.translation.vector;
    let q = iso.rotation;
    pose_t {
        utime,
        pos: vec![t.x, t.y, t.z],
        vel: vec![0.0; 3],
        orientation: vec![q.w, q.i, q.j, q.k],
        rotation_rate: vec![0.0; 3],
        accel: vec![0.0; 3],
    }
}

impl SimService {
    /// `wall` stamps `sim_clock_t.wall_utime` only; nothing in the simulation reads it.
    pub fn new(sim: Sim, rates: Rates, wall: Arc<dyn Clock>) -> Result<SimService, SimError> {
        rates.validate()?;
        let t = sim.utime();
        let time = SimTime::default();
        time.set(t);
        Ok(SimService {
            sim,
            rates,
            next_camera: t,
            next_scene: t,
            time,
            wall,
            auth: None,
        })
    }

    /// Refuse every ROBOT_COMMAND / GRIPPER_COMMAND that does not carry a valid tag under `key`
    /// with a counter above the last accepted one on its channel and at most `max_age_us` behind
    /// the wall clock (`apprentice_service::command_auth`).
    pub fn with_command_key(mut self, key: CommandKey, max_age_us: i64) -> SimService {
        self.auth = Some(Verifier::new(key, max_age_us));
        self
    }

    /// Commands refused for their authentication so far (None: commands are not authenticated).
    pub fn auth_counts(&self) -> Option<AuthCounts> {
        self.auth.as_ref().map(Verifier::counts)
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }
    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }
    pub fn rates(&self) -> Rates {
        self.rates
    }
    /// A clock reading the simulation time (heartbeats).
    pub fn time(&self) -> SimTime {
        self.time.clone()
    }

    /// A joint command from the bus: authenticated first (when the service has a key), then
    /// validated and applied by the simulation.
    pub fn handle_joint_command(&mut self, cmd: &joint_command_t) -> Result<(), CommandError> {
        if let Some(v) = &mut self.auth {
            v.verify(channels::ROBOT_COMMAND.name(), cmd, self.wall.now_utime())?;
        }
        self.sim.command_joints(cmd)
    }

    /// A gripper command from the bus, as [`SimService::handle_joint_command`].
    pub fn handle_gripper_command(&mut self, cmd: &gripper_command_t) -> Result<(), CommandError> {
        if let Some(v) = &mut self.auth {
            v.verify(channels::GRIPPER_COMMAND.name(), cmd, self.wall.now_utime())?;
        }
        self.sim.command_gripper(cmd)
    }

    /// A reset request: the scene state to publish (echoing the request id), or the error reply.
    pub fn handle_reset(&mut self, req: &sim_reset_t) -> Result<sim_scene_state_t, error_reply_t> {
        let seed = req.randomize.then_some(req.seed as u64);
        match self
            .sim
            .reset(seed, req.reset_robot, &req.header.request_id)
        {
            Ok(()) => Ok(self.sim.scene_state()),
            Err(e) => Err(error_reply(
                &self.time,
                &req.header.request_id,
                SERVICE,
                error_reply_t::CODE_INTERNAL,
                e.to_string(),
            )),
        }
    }

    /// One step of `1 / rate_hz` simulated seconds and the messages due after it.
    pub fn tick(&mut self) -> Result<TickOutput, SimError> {
        let dt = self.rates.step_us();
        self.sim.step(dt)?;
        let now = self.sim.utime();
        self.time.set(now);
        let scene_state = if self.rates.scene_hz > 0.0 && now >= self.next_scene {
            self.next_scene += (1e6 / self.rates.scene_hz).round() as i64;
            Some(self.sim.scene_state())
        } else {
            None
        };
        let camera = if self.rates.camera_hz > 0.0 && now >= self.next_camera {
            self.next_camera += (1e6 / self.rates.camera_hz).round() as i64;
            Some((
                self.sim.render_objects(),
                pose_msg(&self.sim.camera_pose(), now),
                now,
            ))
        } else {
            None
        };
        Ok(TickOutput {
            robot_state: self.sim.robot_state(),
            clock: sim_clock_t {
                utime: now,
                wall_utime: self.wall.now_utime(),
                speed: self.rates.speed,
                step: self.sim.step_count(),
            },
            scene_state,
            camera,
        })
    }
}

fn command_reply(clock: &dyn Clock, plan_id: &str, e: &CommandError) -> error_reply_t {
    let code = match e {
        CommandError::UnknownJoint { .. } | CommandError::UnknownEffector { .. } => {
            error_reply_t::CODE_NOT_FOUND
        }
        CommandError::Unauthenticated(_) => error_reply_t::CODE_REFUSED,
        _ => error_reply_t::CODE_MALFORMED,
    };
    error_reply(clock, plan_id, SERVICE, code, e.to_string())
}

/// The heartbeat detail while running: what was skipped or refused so far.
fn running_detail(camera_skipped: u64, undecodable: u64, auth: Option<AuthCounts>) -> String {
    let mut d = match auth {
        Some(c) if c.total() > 0 => format!("running; {c}"),
        Some(_) => "running".to_string(),
        None => "running; commands NOT authenticated (no --command-key)".to_string(),
    };
    if camera_skipped > 0 {
        d += &format!("; {camera_skipped} camera frames skipped (renderer busy)");
    }
    if undecodable > 0 {
        d += &format!("; {undecodable} undecodable commands refused");
    }
    d
}

/// Logs a refused command: every content error, but an authentication refusal only the first
/// time and then every 1000th (a peer flooding unsigned commands must not flood the log).
fn refused(e: &CommandError, what: &str, auth: Option<AuthCounts>) {
    if let CommandError::Unauthenticated(_) = e {
        let n = auth.map_or(0, |c| c.total());
        if n != 1 && !n.is_multiple_of(1000) {
            return;
        }
        log::warn!("sim: {what} command refused: {e} ({n} so far)");
    } else {
        log::warn!("sim: {what} command rejected: {e}");
    }
}

/// The render worker: renders and publishes CAMERA_POSE then CAMERA_IMAGE.
fn spawn_renderer(
    lcm: Lcm,
    renderer: Renderer,
    seed: u64,
    stats: Arc<ServiceStats>,
) -> Option<SyncSender<(Vec<RenderObject>, pose_t, i64)>> {
    let (tx, rx) = sync_channel::<(Vec<RenderObject>, pose_t, i64)>(1);
    std::thread::Builder::new()
        .name("sim-camera".into())
        .spawn(move || {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            while let Ok((objects, pose, utime)) = rx.recv() {
                let img: Result<image_t, SimError> =
                    camera::render_image(&renderer, &objects, utime, &mut rng);
                match img {
                    Ok(img) => {
                        let sent = lcm
                            .publish_on(channels::CAMERA_POSE, &pose)
                            .and_then(|()| lcm.publish_on(channels::CAMERA_IMAGE, &img));
                        match sent {
                            Ok(()) => {
                                stats.count_out();
                                stats.count_out();
                            }
                            Err(e) => {
                                stats.count_error();
                                log::warn!("sim: image not sent: {e}");
                            }
                        }
                    }
                    Err(e) => {
                        stats.count_error();
                        log::warn!("sim: {e}");
                    }
                }
            }
        })
        .ok()?;
    Some(tx)
}

/// Serve until `shutdown`: commands in; robot state and clock every step, scene state and
/// camera at their rates; paced to `speed` x real time.
pub fn run(
    lcm: &Lcm,
    service: &mut SimService,
    stats: Arc<ServiceStats>,
    shutdown: &Shutdown,
) -> Result<(), LcmError> {
    let commands = lcm.subscribe_on(channels::ROBOT_COMMAND, 1000)?;
    let grippers = lcm.subscribe_on(channels::GRIPPER_COMMAND, 100)?;
    let resets = lcm.subscribe_on(channels::SIM_RESET, 10)?;
    let renderer = match camera::renderer(service.sim().scene()) {
        Ok(r) if service.rates().camera_hz > 0.0 => {
            spawn_renderer(lcm.clone(), r, service.sim().config().seed, stats.clone())
        }
        Ok(_) => None,
        Err(e) => {
            log::warn!("sim: camera disabled: {e}");
            None
        }
    };
    let time = service.time();
    let period = Duration::from_secs_f64(1.0 / (service.rates().rate_hz * service.rates().speed));
    let mut skipped: u64 = 0;
    let mut counted_undecodable: u64 = 0;
    let mut counted_auth = service.auth_counts().unwrap_or_default();
    let start = Instant::now();
    let mut ticks: u32 = 0;
    if service.auth_counts().is_none() {
        log::warn!("sim: no --command-key: any bus peer can command the robot");
    }
    stats.set_state(
        heartbeat_t::STATE_OK,
        running_detail(0, 0, service.auth_counts()),
    );
    while !shutdown.requested() {
        while let Ok(m) = commands.recv_timeout(Duration::ZERO) {
            stats.count_in();
            if let Err(e) = service.handle_joint_command(&m.msg) {
                stats.count_error();
                refused(&e, "joint", service.auth_counts());
                lcm.publish_on(
                    channels::ERROR_REPLY,
                    &command_reply(&time, &m.msg.plan_id, &e),
                )?;
            }
        }
        while let Ok(m) = grippers.recv_timeout(Duration::ZERO) {
            stats.count_in();
            if let Err(e) = service.handle_gripper_command(&m.msg) {
                stats.count_error();
                refused(&e, "gripper", service.auth_counts());
                lcm.publish_on(
                    channels::ERROR_REPLY,
                    &command_reply(&time, &m.msg.plan_id, &e),
                )?;
            }
        }
        // Undecodable commands have no plan id to answer: counted as errors and named in the
        // heartbeat detail, as are the commands refused for their authentication.
        let undecodable = commands.decode_errors() + grippers.decode_errors();
        let auth = service.auth_counts().unwrap_or_default();
        if undecodable > counted_undecodable || auth != counted_auth {
            for _ in counted_undecodable..undecodable {
                stats.count_error();
            }
            if undecodable > counted_undecodable {
                log::warn!("sim: {undecodable} undecodable commands refused so far");
            }
            counted_undecodable = undecodable;
            counted_auth = auth;
            stats.set_state(
                heartbeat_t::STATE_OK,
                running_detail(skipped, undecodable, service.auth_counts()),
            );
        }
        while let Ok(m) = resets.recv_timeout(Duration::ZERO) {
            stats.count_in();
            match service.handle_reset(&m.msg) {
                Ok(state) => lcm.publish_on(channels::SIM_SCENE_STATE, &state)?,
                Err(reply) => {
                    stats.count_error();
                    lcm.publish_on(channels::ERROR_REPLY, &reply)?;
                }
            }
        }
        let out = match service.tick() {
            Ok(o) => o,
            Err(e) => {
                stats.count_error();
                stats.set_state(heartbeat_t::STATE_DEGRADED, e.to_string());
                log::warn!("sim: step failed: {e}");
                std::thread::sleep(period);
                continue;
            }
        };
        lcm.publish_on(channels::SIM_CLOCK, &out.clock)?;
        lcm.publish_on(channels::ROBOT_STATE, &out.robot_state)?;
        stats.count_out();
        stats.count_out();
        if let Some(s) = &out.scene_state {
            lcm.publish_on(channels::SIM_SCENE_STATE, s)?;
            stats.count_out();
        }
        if let (Some(cam), Some(tx)) = (out.camera, renderer.as_ref()) {
            if let Err(TrySendError::Full(_)) = tx.try_send(cam) {
                skipped += 1;
                stats.set_state(
                    heartbeat_t::STATE_OK,
                    running_detail(skipped, counted_undecodable, service.auth_counts()),
                );
            }
        }
        // Pace against the start so that sleep jitter does not accumulate.
        ticks = ticks.saturating_add(1);
        let due = start + period * ticks;
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
    stats.set_state(heartbeat_t::STATE_STOPPING, "stopping");
    Ok(())
}
