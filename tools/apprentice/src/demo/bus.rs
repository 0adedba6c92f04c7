//! `apprentice demo --processes`: the trials on the product's real stack. Every service is its
//! own process on a udpm bus inside a private network namespace holding only `lo` (the launcher's
//! namespace, as `apprentice up`): apprentice-sim (faster than real time; SIM_CLOCK is followed
//! by the executor and the sequencer), apprentice-perception (object poses from the rendered
//! camera images), apprentice-planner, apprentice-executor and apprentice-logger stay up for a
//! task; each trial is a SIM_RESET with that trial's randomisation seed, then one
//! apprentice-sequencer process with the learned model, whose exit ends the trial. Success is
//! the simulator's checks in the first scene state after the sequencer exits.

use super::Outcome;
use anyhow::{bail, Context};
use apprentice_lcm::{Lcm, TypedSubscription};
use apprentice_lcmtypes::apprentice::{
    heartbeat_t, object_poses_t, request_header_t, sim_reset_t, sim_scene_state_t,
};
use apprentice_lcmtypes::channels;
use apprentice_sequencer::Counts;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const URL: &str = "udpm://239.255.76.67:7667?ttl=0";

/// A child process killed (SIGTERM, then SIGKILL) when dropped.
struct Service {
    name: String,
    child: Option<Child>,
}

impl Service {
    fn stop(&mut self) {
        let Some(mut c) = self.child.take() else {
            return;
        };
        if crate::up::terminate(&mut c, Duration::from_secs(5)).is_none() {
            log::warn!("{} did not stop on SIGTERM: killed", self.name);
        }
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The per-task services and the bus.
pub struct Stack {
    bin: PathBuf,
    logs: PathBuf,
    robot: String,
    lcm: Lcm,
    scenes: TypedSubscription<sim_scene_state_t>,
    poses: TypedSubscription<object_poses_t>,
    services: Vec<Service>,
    resets: u64,
}

/// Settings of the stack for one task.
pub struct StackConfig<'a> {
    pub robot: &'a str,
    pub scene: &'a Path,
    pub tracking_error: &'a str,
    /// `--calibration-error` and `--contact` of the simulator.
    pub calibration_error: &'a str,
    pub contact: &'a str,
    pub sim_seed: u64,
    pub speed: f64,
    /// Where service logs (and the MCAP) go.
    pub logs: &'a Path,
    pub log_prefix: &'a str,
    /// `apprentice-executor --mode` (stream | reactive); reactive runs the simulator at 200 Hz.
    pub executor_mode: &'a str,
}

fn spawn(bin: &Path, logs: &Path, name: &str, args: &[String]) -> anyhow::Result<Service> {
    let exe = bin.join(format!("apprentice-{name}"));
    if !exe.exists() {
        bail!(
            "{} is not built (cargo build --release --bins)",
            exe.display()
        );
    }
    let log = std::fs::File::create(logs.join(format!("{name}.log")))
        .with_context(|| format!("log file for {name}"))?;
    let child = Command::new(&exe)
        .args(args)
        .args(["--bus", URL])
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("start {}", exe.display()))?;
    Ok(Service {
        name: name.to_string(),
        child: Some(child),
    })
}

impl Stack {
    /// Start the services for one scene and wait until each has sent a heartbeat.
    pub fn start(bin: &Path, cfg: &StackConfig) -> anyhow::Result<Stack> {
        std::fs::create_dir_all(cfg.logs)?;
        let lcm = Lcm::new(URL)?;
        let beats = lcm.subscribe_on(channels::HEARTBEAT, 256)?;
        let scenes = lcm.subscribe_on(channels::SIM_SCENE_STATE, 256)?;
        let poses = lcm.subscribe_on(channels::OBJECT_POSES, 64)?;
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
        let p = |p: &Path| p.display().to_string();
        // A command key for this task's stack, as `apprentice up` writes one per session.
        let key = crate::up::command_key_file(cfg.logs)?;
        let key_arg = vec!["--command-key".to_string(), p(&key)];
        // Logger first: it records everything the others say from their first message on.
        let specs: [(&str, Vec<String>); 5] = [
            (
                "logger",
                [
                    s(&["--out"]),
                    vec![p(cfg.logs)],
                    s(&["--prefix", cfg.log_prefix, "--robot", cfg.robot]),
                    s(&["--seed", &cfg.sim_seed.to_string()]),
                ]
                .concat(),
            ),
            ("perception", [s(&["--scene"]), vec![p(cfg.scene)]].concat()),
            ("planner", s(&["--robot", cfg.robot])),
            (
                "sim",
                [
                    s(&["--robot", cfg.robot, "--scene"]),
                    vec![p(cfg.scene)],
                    s(&["--speed", &cfg.speed.to_string()]),
                    s(&["--tracking-error", cfg.tracking_error]),
                    s(&["--calibration-error", cfg.calibration_error]),
                    s(&["--contact", cfg.contact]),
                    s(&["--seed", &cfg.sim_seed.to_string()]),
                    // Poses are taken once per trial: 2 images per simulated second are plenty
                    // and leave the CPU to the planner.
                    s(&["--camera-hz", "2"]),
                    key_arg.clone(),
                    // (the reactive executor's 200 Hz ticks want a state each)
                    if cfg.executor_mode == "reactive" {
                        s(&["--rate-hz", "200"])
                    } else {
                        Vec::new()
                    },
                ]
                .concat(),
            ),
            (
                "executor",
                [
                    s(&["--robot", cfg.robot, "--mode", cfg.executor_mode]),
                    key_arg.clone(),
                ]
                .concat(),
            ),
        ];
        let mut services = Vec::with_capacity(specs.len());
        for (name, args) in &specs {
            services.push(spawn(bin, cfg.logs, name, args)?);
        }
        let want = ["logger", "perception", "planner", "sim", "executor"];
        let mut seen = std::collections::BTreeSet::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while seen.len() < want.len() {
            if Instant::now() > deadline {
                bail!(
                    "services without a heartbeat after 30 s: {:?} (logs in {})",
                    want.iter()
                        .filter(|w| !seen.contains(**w))
                        .collect::<Vec<_>>(),
                    cfg.logs.display()
                );
            }
            for sv in &mut services {
                if let Some(c) = sv.child.as_mut() {
                    if let Ok(Some(st)) = c.try_wait() {
                        bail!(
                            "{} exited at start ({st}); see {}",
                            sv.name,
                            cfg.logs.join(format!("{}.log", sv.name)).display()
                        );
                    }
                }
            }
            if let Ok(m) = beats.recv_timeout(Duration::from_millis(100)) {
                let hb: heartbeat_t = m.msg;
                let name = hb.service.trim_start_matches("apprentice-").to_string();
                if want.contains(&name.as_str()) {
                    seen.insert(name);
                }
            }
        }
        let stack = Stack {
            bin: bin.to_path_buf(),
            logs: cfg.logs.to_path_buf(),
            robot: cfg.robot.to_string(),
            lcm,
            scenes,
            poses,
            services,
            resets: 0,
        };
        // A heartbeat comes from a thread that starts before the simulator subscribes to
        // SIM_RESET; its first scene state comes from the loop, after (a reset sent on the
        // heartbeat alone was sometimes lost).
        stack
            .scene_until(Duration::from_secs(30), |_| true)
            .context("no scene state from the simulator")?;
        Ok(stack)
    }

    /// The next scene state that satisfies `ok`, within `timeout`.
    fn scene_until(
        &self,
        timeout: Duration,
        ok: impl Fn(&sim_scene_state_t) -> bool,
    ) -> anyhow::Result<sim_scene_state_t> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!("no matching scene state within {timeout:?}");
            }
            if let Ok(m) = self
                .scenes
                .recv_timeout(left.min(Duration::from_millis(200)))
            {
                if ok(&m.msg) {
                    return Ok(m.msg);
                }
            }
        }
    }

    /// One trial: reset with `reset_seed`, wait for perception to see the new scene, run one
    /// sequencer process with the model to its end, read the checks.
    pub fn trial(
        &mut self,
        model: &Path,
        task: &str,
        reset_seed: u64,
        sequencer_args: &[String],
        timeout: Duration,
    ) -> anyhow::Result<Outcome> {
        self.resets += 1;
        let id = format!("demo-reset-{}", self.resets);
        self.lcm.publish_on(
            channels::SIM_RESET,
            &sim_reset_t {
                header: request_header_t {
                    utime: 0,
                    request_id: id.clone(),
                    sender: "apprentice-demo".into(),
                    timeout_us: 0,
                },
                randomize: true,
                seed: reset_seed as i64,
                reset_robot: true,
            },
        )?;
        let reset = self
            .scene_until(Duration::from_secs(10), |s| s.last_reset_id == id)
            .context("the simulator did not answer SIM_RESET")?;
        // Poses of an image taken after the reset, every object seen.
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if Instant::now() > deadline {
                bail!("perception saw no image of the reset scene within 30 s");
            }
            if let Ok(m) = self.poses.recv_timeout(Duration::from_millis(200)) {
                let p = m.msg;
                if p.image_utime > reset.utime
                    && !p.objects.is_empty()
                    && p.objects.iter().all(|o| !o.stale)
                {
                    break;
                }
            }
        }
        let seq_log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.logs.join("sequencer.log"))?;
        let mut child = Command::new(self.bin.join("apprentice-sequencer"))
            .args(["--robot", &self.robot, "--task", task, "--model"])
            .arg(model)
            .arg("--auto-approve")
            .args(sequencer_args)
            .args(["--bus", URL])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(seq_log)
            .spawn()
            .context("start apprentice-sequencer")?;
        let started = Instant::now();
        loop {
            if child.try_wait()?.is_some() {
                break;
            }
            if started.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                bail!("sequencer did not finish within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = child.wait_with_output()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let last: serde_json::Value = text
            .lines()
            .last()
            .and_then(|l| serde_json::from_str(l).ok())
            .with_context(|| format!("sequencer printed no final status: {text:?}"))?;
        let counts: Counts = serde_json::from_value(last["counts"].clone())
            .with_context(|| format!("sequencer counts in {last}"))?;
        // The first scene state published after the sequencer's end.
        while self.scenes.recv_timeout(Duration::ZERO).is_ok() {}
        let end = self.scene_until(Duration::from_secs(10), |_| true)?;
        Ok(Outcome {
            success: end.success,
            planned: last["finished"].as_bool() == Some(true) && counts.unplanned_steps == 0,
            counts,
            checks: end.checks.clone(),
            sim_s: (end.utime - reset.utime) as f64 * 1e-6,
            detail: last["detail"].as_str().unwrap_or("").to_string(),
        })
    }

    /// Stop the services in reverse order of start.
    pub fn stop(mut self) {
        while let Some(mut s) = self.services.pop() {
            s.stop();
        }
    }
}
