//! `apprentice soak`: the stack under load and faults for a given time (issue 19).
//!
//! Re-executes itself in a private network namespace (lo only, as `apprentice up`), starts
//! `apprentice up` there with the simulator at `--state-hz` (1 kHz) and its camera at
//! `--camera-hz` (30 Hz) and `--camera` size (1280x720: the shipped pick_drop scene with the
//! camera's size and intrinsics scaled, written to `<logs>/soak_scene.toml`), and meanwhile:
//!
//! - publishes PLAN_REQUESTs (the schema example, `lcmtypes/schemas/examples/plan_request.json`)
//!   at `--plan-hz`, each with a deadline of `--plan-deadline-s`, and matches the answers (PLAN
//!   or ERROR_REPLY, by request id): on time, late (after the deadline), never;
//! - writes demonstrations to the KB (KB_DEMO, the schema example under a new id each) at
//!   `--kb-write-hz`, remembers the acknowledged ids (KB_REPLY naming the id), and at the end
//!   reads the KB's demo list back (KB_QUERY): every acknowledged id must be there;
//! - every `--kill-every-s` kills one service chosen at random (`--seed`) with SIGKILL and
//!   watches the launcher restart it (a new pid, then a heartbeat from it);
//! - counts messages dropped per channel from gaps in the sequences the messages carry: robot
//!   states (sim time advances one step per state), SIM_CLOCK (step counter), camera images (sim
//!   time on the camera period); a restart of the simulator is a discontinuity, not a loss;
//! - samples each service's resident memory (VmRSS) after start-up and at the end.
//!
//! The logger is left out unless `--with-logger` (30 Hz of 1280x720 images is ~28 MB/s before
//! compression); the console and the sequencer are not started.

use anyhow::{bail, Context};
use apprentice_lcm::{Lcm, Message};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, heartbeat_t, kb_demo_t, kb_query_t, kb_reply_t, plan_request_t, plan_t,
    request_header_t, sim_clock_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:7667?ttl=0";
const PLAN_REQUEST_JSON: &str =
    include_str!("../../../lcmtypes/schemas/examples/plan_request.json");
const DEMO_JSON: &str = include_str!("../../../lcmtypes/schemas/examples/demonstration.json");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// How long to run, in minutes (fractions allowed: 0.5 = 30 s).
    #[arg(long)]
    minutes: f64,
    /// Seed of the choice of services to kill (and the simulator's seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One JSON object instead of the tables.
    #[arg(long)]
    json: bool,
    /// Seconds between two kill -9 of a random service (0: none). None in the last 15 s, so that
    /// the last one killed has time to come back.
    #[arg(long, default_value_t = 20.0)]
    kill_every_s: f64,
    /// Robot states per second (the simulator's step rate).
    #[arg(long, default_value_t = 1000.0)]
    state_hz: f64,
    /// Camera images per second.
    #[arg(long, default_value_t = 30.0)]
    camera_hz: f64,
    /// Camera image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720")]
    camera: String,
    /// Plan requests per second.
    #[arg(long, default_value_t = 1.0)]
    plan_hz: f64,
    /// Each plan request's deadline (its header's timeout), seconds.
    #[arg(long, default_value_t = 5.0)]
    plan_deadline_s: f64,
    /// KB demonstration writes per second.
    #[arg(long, default_value_t = 0.5)]
    kb_write_hz: f64,
    /// Also run the MCAP logger (it then records every camera image).
    #[arg(long)]
    with_logger: bool,
    /// Directory for the stack's logs and KB store (default: a new one under the system's
    /// temporary directory, removed at the end unless the soak fails).
    #[arg(long)]
    logs: Option<PathBuf>,
}

/// Messages seen on one sequence-carrying channel.
#[derive(Debug, Default, Clone, Serialize)]
pub struct ChannelCount {
    pub received: u64,
    /// Missing from the sequence between two received messages.
    pub dropped: u64,
    /// Jumps that are a restart of the publisher (sequence back or far forward), not counted
    /// as drops.
    pub discontinuities: u64,
    /// Received per second of the run.
    pub rate_hz: f64,
}

/// A sequence watcher: `step` is the spacing of consecutive values; a jump over `restart_after`
/// steps, or backwards, is a discontinuity.
#[derive(Debug)]
struct Sequence {
    step: f64,
    restart_after: f64,
    last: Option<i64>,
    count: ChannelCount,
}

impl Sequence {
    fn new(step: f64, restart_after: f64) -> Sequence {
        Sequence {
            step,
            restart_after,
            last: None,
            count: ChannelCount::default(),
        }
    }

    fn see(&mut self, v: i64) {
        self.count.received += 1;
        if let Some(last) = self.last {
            let steps = ((v - last) as f64 / self.step).round();
            if steps < 1.0 || steps > self.restart_after {
                self.count.discontinuities += 1;
            } else {
                self.count.dropped += steps as u64 - 1;
            }
        }
        self.last = Some(v);
    }
}

#[derive(Debug, Default, Clone, Serialize)]
pub struct PlanCounts {
    pub sent: u64,
    /// Answered (PLAN or ERROR_REPLY) within the deadline.
    pub on_time: u64,
    /// Answered after the deadline.
    pub late: u64,
    /// Never answered (by the end of the run plus one deadline).
    pub unanswered: u64,
    /// Of the answers: ERROR_REPLYs (BUSY, EXPIRED, ...), by code.
    pub errors: BTreeMap<i32, u64>,
    /// Latency of the on-time answers, seconds: median and largest.
    pub p50_s: f64,
    pub max_s: f64,
}

#[derive(Debug, Default, Clone, Serialize)]
pub struct KbCounts {
    pub writes: u64,
    pub acknowledged: u64,
    /// Acknowledged ids that the final read-back did not list.
    pub missing: Vec<String>,
    /// Whether the final read-back was answered at all.
    pub read_back: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Kill {
    pub service: String,
    pub pid: u32,
    pub at_s: f64,
    /// Seconds until the launcher started it again, and until its new pid sent a heartbeat.
    pub restarted_after_s: Option<f64>,
    pub heartbeat_after_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ServiceReport {
    pub rss_start_kib: Option<u64>,
    pub rss_end_kib: Option<u64>,
    /// Starts by the launcher after the first (restarts after a kill or a crash).
    pub restarts: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub seconds: f64,
    pub seed: u64,
    pub load_average: Option<String>,
    pub channels: BTreeMap<String, ChannelCount>,
    /// Messages the soak's own subscriptions dropped for a full queue (0 = the counts above are
    /// the bus's, not the soak's).
    pub soak_queue_drops: u64,
    pub plans: PlanCounts,
    pub kb: KbCounts,
    pub kills: Vec<Kill>,
    pub services: BTreeMap<String, ServiceReport>,
}

impl Report {
    /// Every killed service was started again and heard from.
    pub fn every_kill_restarted(&self) -> bool {
        self.kills.iter().all(|k| k.heartbeat_after_s.is_some())
    }
}

fn rss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

/// The shipped pick_drop scene with its camera at `w` x `h` (intrinsics scaled from 640x480 by
/// the width ratio, principal point at the centre).
fn soak_scene(w: u32, h: u32) -> anyhow::Result<String> {
    let path = apprentice_sim::scene::resolve_scene("pick_drop")?;
    let text = std::fs::read_to_string(&path)?;
    let old = "width = 640\nheight = 480\nfx = 550.0\nfy = 550.0\ncx = 320.0\ncy = 240.0\n";
    if !text.contains(old) {
        bail!(
            "{}: camera section changed, the soak cannot rescale it",
            path.display()
        );
    }
    let f = 550.0 * f64::from(w) / 640.0;
    let new = format!(
        "width = {w}\nheight = {h}\nfx = {f:.1}\nfy = {f:.1}\ncx = {:.1}\ncy = {:.1}\n",
        f64::from(w) / 2.0,
        f64::from(h) / 2.0
    );
    Ok(text.replace(old, &new))
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("--camera {s}: WIDTHxHEIGHT, e.g. 1280x720"))?;
    let (w, h): (u32, u32) = (w.parse()?, h.parse()?);
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        bail!("--camera {s}: each side 16 to 4096 pixels");
    }
    Ok((w, h))
}

fn header(id: &str, timeout_s: f64) -> request_header_t {
    request_header_t {
        utime: apprentice_service::Clock::now_utime(&apprentice_service::SystemClock),
        request_id: id.to_string(),
        sender: "soak".into(),
        timeout_us: (timeout_s * 1e6) as i64,
    }
}

/// `[up] NAME started (pid N): ...` lines: per service, its pids in start order and when.
type Starts = Arc<Mutex<BTreeMap<String, Vec<(u32, Instant)>>>>;

pub fn run(a: Args) -> anyhow::Result<()> {
    let report = soak(&a)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    let mut failed = Vec::new();
    if !report.kb.missing.is_empty() {
        failed.push(format!(
            "{} acknowledged KB writes missing",
            report.kb.missing.len()
        ));
    }
    if !report.kb.read_back {
        failed.push("the KB did not answer the read-back".into());
    }
    if !report.every_kill_restarted() {
        failed.push("a killed service did not come back".into());
    }
    if !failed.is_empty() {
        bail!("soak failed: {}", failed.join("; "));
    }
    Ok(())
}

fn validate(a: &Args) -> anyhow::Result<(u32, u32)> {
    let positive = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(anyhow::anyhow!("--{name} {v}: must be positive"))
        }
    };
    positive("minutes", a.minutes)?;
    positive("state-hz", a.state_hz)?;
    positive("camera-hz", a.camera_hz)?;
    positive("plan-hz", a.plan_hz)?;
    positive("plan-deadline-s", a.plan_deadline_s)?;
    positive("kb-write-hz", a.kb_write_hz)?;
    if !(a.kill_every_s.is_finite() && a.kill_every_s >= 0.0) {
        bail!("--kill-every-s {}: 0 or more", a.kill_every_s);
    }
    parse_size(&a.camera)
}

fn soak(a: &Args) -> anyhow::Result<Report> {
    let (w, h) = validate(a)?;
    crate::up::ensure_private_namespace()?;
    let temp = a.logs.is_none();
    let logs = a.logs.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("apprentice-soak-{}", std::process::id()))
    });
    std::fs::create_dir_all(&logs).with_context(|| format!("create {}", logs.display()))?;
    let scene = logs.join("soak_scene.toml");
    std::fs::write(&scene, soak_scene(w, h)?)?;
    let mut services = vec!["kb", "perception", "planner", "sim", "executor"];
    if a.with_logger {
        services.insert(0, "logger");
    }
    let lcm = Lcm::new(URL)?;
    let states = lcm.subscribe_raw(channels::ROBOT_STATE.name(), 20_000)?;
    let clock = lcm.subscribe_raw(channels::SIM_CLOCK.name(), 20_000)?;
    let images = lcm.subscribe_raw(channels::CAMERA_IMAGE.name(), 64)?;
    let beats = lcm.subscribe_on(channels::HEARTBEAT, 1000)?;
    let plans = lcm.subscribe_raw(channels::PLAN.name(), 1000)?;
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 1000)?;
    let kb_replies = lcm.subscribe_raw(channels::KB_REPLY.name(), 1000)?;

    let mut up = Command::new(crate::up::bin_dir()?.join("apprentice"));
    up.args(["up", "--robot", "dual_arm", "--scene"])
        .arg(&scene)
        .arg("--logs")
        .arg(&logs)
        .args(["--only", &services.join(",")])
        .args(["--sim-rate-hz", &a.state_hz.to_string()])
        .args(["--camera-hz", &a.camera_hz.to_string()])
        .args(["--seed", &a.seed.to_string(), "--log-rotate-s", "0"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped());
    let mut child = up.spawn().context("start apprentice up")?;
    let out = child.stdout.take().context("up's stdout")?;
    let starts: Starts = Arc::default();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let (s2, l2) = (starts.clone(), lines.clone());
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("[up] ") {
                if let Some((name, pid)) = rest.split_once(" started (pid ") {
                    if let Some(pid) = pid.split(')').next().and_then(|p| p.parse().ok()) {
                        if let Ok(mut m) = s2.lock() {
                            m.entry(name.to_string())
                                .or_default()
                                .push((pid, Instant::now()));
                        }
                    }
                }
                if let Ok(mut l) = l2.lock() {
                    l.push(line);
                }
            }
        }
    });
    let result = drive(
        a,
        &services,
        &lcm,
        &starts,
        &mut child,
        Subs {
            states,
            clock,
            images,
            beats,
            plans,
            errors,
            kb_replies,
        },
    );
    // Stop the stack (SIGTERM to the launcher, which stops the services in order).
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait()?.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    if child.try_wait()?.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    let _ = reader.join();
    match &result {
        Ok(r) if temp && r.kb.missing.is_empty() && r.every_kill_restarted() => {
            let _ = std::fs::remove_dir_all(&logs);
        }
        _ => eprintln!("soak: logs kept in {}", logs.display()),
    }
    if result.is_err() {
        let l = lines.lock().map(|l| l.join("\n")).unwrap_or_default();
        eprintln!("soak: launcher output:\n{l}");
    }
    result
}

struct Subs {
    states: apprentice_lcm::Subscription,
    clock: apprentice_lcm::Subscription,
    images: apprentice_lcm::Subscription,
    beats: apprentice_lcm::TypedSubscription<heartbeat_t>,
    plans: apprentice_lcm::Subscription,
    errors: apprentice_lcm::TypedSubscription<error_reply_t>,
    kb_replies: apprentice_lcm::Subscription,
}

fn current_pid(starts: &Starts, service: &str) -> Option<u32> {
    starts
        .lock()
        .ok()?
        .get(service)
        .and_then(|v| v.last())
        .map(|s| s.0)
}

fn drive(
    a: &Args,
    services: &[&str],
    lcm: &Lcm,
    starts: &Starts,
    child: &mut std::process::Child,
    subs: Subs,
) -> anyhow::Result<Report> {
    // Every service heard from (its heartbeat) before the clock starts.
    let mut heard = BTreeMap::<String, (i32, Instant)>::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    while services.iter().any(|s| !heard.contains_key(*s)) {
        if Instant::now() > deadline {
            bail!("services not up within 120 s (heard from: {heard:?})");
        }
        if let Some(st) = child.try_wait()? {
            bail!("apprentice up exited ({st}) before the services were up");
        }
        if let Ok(m) = subs.beats.recv_timeout(Duration::from_millis(100)) {
            heard.insert(m.msg.service.clone(), (m.msg.pid, Instant::now()));
        }
    }
    // (a second for the first images and states to flow)
    std::thread::sleep(Duration::from_secs(1));
    let mut rss_start = BTreeMap::new();
    for s in services {
        rss_start.insert(s.to_string(), current_pid(starts, s).and_then(rss_kib));
    }
    for sub in [&subs.states, &subs.clock, &subs.images] {
        while sub.recv_timeout(Duration::ZERO).is_ok() {}
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    let step_us = 1e6 / a.state_hz;
    let mut seq_states = Sequence::new(step_us, 1e6 / step_us);
    let mut seq_clock = Sequence::new(1.0, 1e6 / step_us);
    let mut seq_images = Sequence::new(1e6 / a.camera_hz, a.camera_hz);
    let mut pending_plans: BTreeMap<String, Instant> = BTreeMap::new();
    let mut plans = PlanCounts::default();
    let mut latencies = Vec::new();
    let mut kb = KbCounts::default();
    let mut pending_kb: BTreeMap<String, String> = BTreeMap::new();
    let mut acked: BTreeSet<String> = BTreeSet::new();
    let mut kills: Vec<Kill> = Vec::new();
    let demo: serde_json::Value = serde_json::from_str(DEMO_JSON)?;
    let run_s = a.minutes * 60.0;
    let t0 = Instant::now();
    let (mut next_plan, mut next_kb, mut next_kill) = (0.0, 0.0, a.kill_every_s);
    let mut n = 0u64;
    let answer = |id: &str,
                  pending: &mut BTreeMap<String, Instant>,
                  plans: &mut PlanCounts,
                  lat: &mut Vec<f64>| {
        if let Some(sent) = pending.remove(id) {
            let dt = sent.elapsed().as_secs_f64();
            if dt <= a.plan_deadline_s {
                plans.on_time += 1;
                lat.push(dt);
            } else {
                plans.late += 1;
            }
        }
    };
    let mut drain = |plans: &mut PlanCounts,
                     pending_plans: &mut BTreeMap<String, Instant>,
                     latencies: &mut Vec<f64>,
                     pending_kb: &mut BTreeMap<String, String>,
                     acked: &mut BTreeSet<String>,
                     kills: &mut Vec<Kill>,
                     t0: Instant|
     -> Option<kb_reply_t> {
        let mut last_reply = None;
        while let Ok(m) = subs.states.recv_timeout(Duration::ZERO) {
            if let Ok(s) = robot_state_t::decode(&m.data) {
                seq_states.see(s.utime);
            }
        }
        while let Ok(m) = subs.clock.recv_timeout(Duration::ZERO) {
            if let Ok(c) = sim_clock_t::decode(&m.data) {
                seq_clock.see(c.step);
            }
        }
        while let Ok(m) = subs.images.recv_timeout(Duration::ZERO) {
            // (image_t's first field after the fingerprint: utime; no decode of the pixels)
            if let Some(b) = m.data.get(8..16) {
                let mut u = [0u8; 8];
                u.copy_from_slice(b);
                seq_images.see(i64::from_be_bytes(u));
            }
        }
        while let Ok(m) = subs.plans.recv_timeout(Duration::ZERO) {
            if let Ok(p) = plan_t::decode(&m.data) {
                answer(&p.request_id, pending_plans, plans, latencies);
            }
        }
        while let Ok(m) = subs.errors.recv_timeout(Duration::ZERO) {
            if pending_plans.contains_key(&m.msg.request_id) {
                *plans.errors.entry(m.msg.code).or_default() += 1;
                answer(&m.msg.request_id, pending_plans, plans, latencies);
            }
            pending_kb.remove(&m.msg.request_id);
        }
        while let Ok(m) = subs.kb_replies.recv_timeout(Duration::ZERO) {
            if let Ok(r) = kb_reply_t::decode(&m.data) {
                if let Some(id) = pending_kb.remove(&r.request_id) {
                    if r.keys.contains(&id) {
                        acked.insert(id);
                    }
                }
                last_reply = Some(r);
            }
        }
        while let Ok(m) = subs.beats.recv_timeout(Duration::ZERO) {
            for k in kills.iter_mut().filter(|k| k.heartbeat_after_s.is_none()) {
                if m.msg.service == k.service && m.msg.pid != k.pid as i32 {
                    k.heartbeat_after_s = Some(t0.elapsed().as_secs_f64() - k.at_s);
                }
            }
        }
        last_reply
    };
    while t0.elapsed().as_secs_f64() < run_s {
        if let Some(st) = child.try_wait()? {
            bail!("apprentice up exited ({st}) during the soak");
        }
        let now = t0.elapsed().as_secs_f64();
        if now >= next_plan {
            next_plan += 1.0 / a.plan_hz;
            n += 1;
            let id = format!("soak-plan-{}-{n}", a.seed);
            lcm.publish_on(
                channels::PLAN_REQUEST,
                &plan_request_t {
                    header: header(&id, a.plan_deadline_s),
                    robot: "dual_arm".into(),
                    request_json: PLAN_REQUEST_JSON.to_string(),
                },
            )?;
            plans.sent += 1;
            pending_plans.insert(id, Instant::now());
        }
        if now >= next_kb {
            next_kb += 1.0 / a.kb_write_hz;
            kb.writes += 1;
            let demo_id = format!("soak-{}-{}", a.seed, kb.writes);
            let mut d = demo.clone();
            d["id"] = demo_id.clone().into();
            let rid = format!("soak-kb-{}-{}", a.seed, kb.writes);
            lcm.publish_on(
                channels::KB_DEMO,
                &kb_demo_t {
                    header: header(&rid, 5.0),
                    demo_json: d.to_string(),
                },
            )?;
            pending_kb.insert(rid, demo_id);
        }
        if a.kill_every_s > 0.0 && now >= next_kill && now < run_s - 15.0 {
            next_kill += a.kill_every_s;
            let service = services[rng.gen_range(0..services.len())];
            if let Some(pid) = current_pid(starts, service) {
                // SAFETY: kill(2) of a service the launcher (our child) started.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                kills.push(Kill {
                    service: service.to_string(),
                    pid,
                    at_s: now,
                    restarted_after_s: None,
                    heartbeat_after_s: None,
                });
            }
        }
        drain(
            &mut plans,
            &mut pending_plans,
            &mut latencies,
            &mut pending_kb,
            &mut acked,
            &mut kills,
            t0,
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let seconds = t0.elapsed().as_secs_f64();
    // The answers still in flight: one more deadline for plans, KB acks and restarts.
    let settle = Instant::now();
    while settle.elapsed().as_secs_f64() < a.plan_deadline_s.max(5.0)
        || (kills.iter().any(|k| k.heartbeat_after_s.is_none())
            && settle.elapsed() < Duration::from_secs(30))
    {
        drain(
            &mut plans,
            &mut pending_plans,
            &mut latencies,
            &mut pending_kb,
            &mut acked,
            &mut kills,
            t0,
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    plans.unanswered = pending_plans.len() as u64;
    kb.acknowledged = acked.len() as u64;
    // Read back every demonstration id (retried while the KB may be restarting).
    let mut listed: Option<BTreeSet<String>> = None;
    for attempt in 0..10 {
        let rid = format!("soak-readback-{}-{attempt}", a.seed);
        lcm.publish_on(
            channels::KB_QUERY,
            &kb_query_t {
                header: header(&rid, 5.0),
                kind: kb_query_t::KIND_DEMO,
                filter: String::new(),
            },
        )?;
        let until = Instant::now() + Duration::from_secs(3);
        while listed.is_none() && Instant::now() < until {
            if let Some(r) = drain(
                &mut plans,
                &mut pending_plans,
                &mut latencies,
                &mut pending_kb,
                &mut acked,
                &mut kills,
                t0,
            ) {
                if r.request_id == rid {
                    listed = Some(r.keys.into_iter().collect());
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        if listed.is_some() {
            break;
        }
    }
    kb.read_back = listed.is_some();
    let listed = listed.unwrap_or_default();
    kb.missing = acked.difference(&listed).cloned().collect();
    latencies.sort_by(f64::total_cmp);
    plans.p50_s = latencies.get(latencies.len() / 2).copied().unwrap_or(0.0);
    plans.max_s = latencies.last().copied().unwrap_or(0.0);
    // Restart times from the launcher's start lines.
    if let Ok(m) = starts.lock() {
        for k in &mut kills {
            k.restarted_after_s = m.get(&k.service).and_then(|v| {
                v.iter()
                    .find(|(pid, at)| *pid != k.pid && at.duration_since(t0).as_secs_f64() > k.at_s)
                    .map(|(_, at)| at.duration_since(t0).as_secs_f64() - k.at_s)
            });
        }
    }
    let mut out = BTreeMap::new();
    for s in services {
        let pid = current_pid(starts, s);
        let restarts = starts
            .lock()
            .map(|m| m.get(*s).map_or(0, |v| v.len().saturating_sub(1) as u64))
            .unwrap_or(0);
        out.insert(
            s.to_string(),
            ServiceReport {
                rss_start_kib: rss_start.get(*s).copied().flatten(),
                rss_end_kib: pid.and_then(rss_kib),
                restarts,
            },
        );
    }
    // (rates over all the time the subscriptions were read: the run and the settling after it)
    let counted_s = t0.elapsed().as_secs_f64();
    let mut channel_counts = BTreeMap::new();
    for (name, s) in [
        (channels::ROBOT_STATE.name(), seq_states),
        (channels::SIM_CLOCK.name(), seq_clock),
        (channels::CAMERA_IMAGE.name(), seq_images),
    ] {
        let mut c = s.count;
        c.rate_hz = c.received as f64 / counted_s;
        channel_counts.insert(name.to_string(), c);
    }
    Ok(Report {
        seconds,
        seed: a.seed,
        load_average: std::fs::read_to_string("/proc/loadavg")
            .ok()
            .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" ")),
        channels: channel_counts,
        soak_queue_drops: subs.states.dropped()
            + subs.clock.dropped()
            + subs.images.dropped()
            + subs.plans.dropped()
            + subs.kb_replies.dropped(),
        plans,
        kb,
        kills,
        services: out,
    })
}

fn print_report(r: &Report) {
    println!(
        "soak: {:.0} s, seed {}, load average {}",
        r.seconds,
        r.seed,
        r.load_average.as_deref().unwrap_or("?")
    );
    println!(
        "{:<18} {:>9} {:>8} {:>8} {:>9}",
        "channel", "received", "Hz", "dropped", "restarts"
    );
    for (name, c) in &r.channels {
        println!(
            "{:<18} {:>9} {:>8.1} {:>8} {:>9}",
            name, c.received, c.rate_hz, c.dropped, c.discontinuities
        );
    }
    println!(
        "(the soak's own queues dropped {} messages)",
        r.soak_queue_drops
    );
    let p = &r.plans;
    println!(
        "plans: {} sent, {} on time (p50 {:.2} s, max {:.2} s), {} late, {} unanswered; error replies by code {:?}",
        p.sent, p.on_time, p.p50_s, p.max_s, p.late, p.unanswered, p.errors
    );
    println!(
        "kb: {} writes, {} acknowledged, {} acknowledged missing{}",
        r.kb.writes,
        r.kb.acknowledged,
        r.kb.missing.len(),
        if r.kb.read_back {
            ""
        } else {
            " (NO READ-BACK ANSWER)"
        }
    );
    for k in &r.kills {
        println!(
            "kill -9 {} (pid {}) at {:.1} s: started again after {}, heartbeat after {}",
            k.service,
            k.pid,
            k.at_s,
            k.restarted_after_s
                .map_or("never".into(), |s| format!("{s:.1} s")),
            k.heartbeat_after_s
                .map_or("never".into(), |s| format!("{s:.1} s"))
        );
    }
    println!(
        "{:<12} {:>12} {:>12} {:>9}",
        "service", "RSS start", "RSS end", "restarts"
    );
    let mib = |k: Option<u64>| k.map_or("-".into(), |k| format!("{:.1} MiB", k as f64 / 1024.0));
    for (name, s) in &r.services {
        println!(
            "{:<12} {:>12} {:>12} {:>9}",
            name,
            mib(s.rss_start_kib),
            mib(s.rss_end_kib),
            s.restarts
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn sequence_gaps_count_drops_and_restarts_apart() {
        let mut s = Sequence::new(1000.0, 100.0);
        for v in [0, 1000, 2000, 5000, 6000, 1000, 2000, 900_000, 901_000] {
            s.see(v);
        }
        // 2 missing between 2000 and 5000; back to 1000 and the jump to 900000 are restarts
        assert_eq!(
            (s.count.received, s.count.dropped, s.count.discontinuities),
            (9, 2, 2)
        );
    }

    #[test]
    fn the_soak_scene_rescales_the_camera() {
        let text = soak_scene(1280, 720).unwrap();
        assert!(text.contains(
            "width = 1280\nheight = 720\nfx = 1100.0\nfy = 1100.0\ncx = 640.0\ncy = 360.0\n"
        ));
        apprentice_scene::Scene::from_toml_str(&text, Path::new("soak.toml")).unwrap();
        assert!(parse_size("1280").is_err());
        assert!(parse_size("8x8").is_err());
    }
}
