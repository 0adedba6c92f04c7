//! `apprentice up`: start the stack as separate processes, watch them, restart crashed ones,
//! stop them in order. `apprentice status`: the services whose heartbeats are on the bus.
//!
//! With the simulator (no `--bus`), the launcher first re-executes itself in a private network
//! namespace holding only `lo` (`unshare --net` as root, `unshare --net --map-root-user`
//! otherwise), brings `lo` up with multicast routed over it (as `tools/netns-run` does), and runs
//! everything there on the default udpm bus, so the simulation cannot reach a real robot's
//! network. `--bus URL` runs on that bus instead (a real robot).
//!
//! Services are the binaries next to `apprentice` that exist, started in this order (stopped in
//! the reverse one): logger, kb, perception, planner, sim, executor, sequencer (with `--task`),
//! console (`--no-console` leaves the operator console out). Each gets its own process
//! group (Ctrl-C reaches only the launcher, which then stops them one by one: SIGTERM, wait up
//! to `--stop-timeout`, SIGKILL), a log file `<logs>/<session>/<service>.log`, and its lines on
//! the terminal prefixed with `[service]`. A service that exits on its own is restarted after 1,
//! 2, 4 ... 30 s (reset after 60 s of running).
//!
//! Services die with the launcher: each is started with `PR_SET_PDEATHSIG` = SIGTERM (Linux), so
//! kill -9 of `apprentice up` leaves no orphans (they stop as on Ctrl-C). One launcher per log
//! directory: `<logs>/up.lock` is held with an exclusive `flock` for the launcher's life (the
//! kernel drops it when the launcher dies); a second `up` on the same `--logs` refuses, naming
//! the running session, its pid and bus.
//!
//! Robot commands are authenticated: each session writes a new key to
//! `<logs>/state/command.key` (mode 0600) and passes `--command-key` to the executor (which
//! signs ROBOT_COMMAND and the GRIPPER_COMMANDs it forwards) and the simulator (which refuses
//! commands that do not verify);
//! `apprentice_service::command_auth`.

use anyhow::{bail, Context};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::heartbeat_t;
use apprentice_lcmtypes::channels;
use apprentice_service::Shutdown;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const NETNS_ENV: &str = "APPRENTICE_NETNS";
const DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Robot (name under robots/ or a path).
    #[arg(long)]
    robot: String,
    /// Scene (a shipped apprentice-sim scene name such as pick_drop, or a path).
    #[arg(long)]
    scene: String,
    /// Learned task to run: starts apprentice-sequencer, which fetches the model of that name
    /// from the KB (<logs>/kb) and waits for the operator's START (the console's Continue); it
    /// is started again after the task ends, waiting for the next START.
    #[arg(long)]
    task: Option<String>,
    /// With --task: what the sequencer does on a failed step (manual: wait for the operator's
    /// retry / skip / abort / nudge; shared: the scripted operator; autonomous: carry on).
    #[arg(long, default_value = "manual", value_parser = ["manual", "shared", "autonomous"])]
    task_operator: String,
    /// Bus of a real robot: no simulator, no private namespace.
    #[arg(long)]
    bus: Option<String>,
    /// Directory for session logs (and the KB store under <logs>/kb).
    #[arg(long, default_value = "logs")]
    logs: PathBuf,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Simulator tracking error model (none | field:RMS_M[:LENGTH_M]).
    #[arg(long, default_value = "none")]
    tracking_error: String,
    /// Executor mode: stream (the plan's knots open loop, default) or reactive (the
    /// constraint-based controller at 200 Hz; the simulator then steps at 200 Hz too).
    #[arg(long, default_value = "stream", value_parser = ["stream", "reactive"])]
    executor: String,
    /// Simulator steps (robot states) per simulated second (default: the simulator's 100, or
    /// 200 with --executor reactive); `apprentice soak` runs it at 1000.
    #[arg(long)]
    sim_rate_hz: Option<f64>,
    /// Simulated camera images per simulated second (default: the simulator's 10).
    #[arg(long)]
    camera_hz: Option<f64>,
    /// Simulator seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only these services (comma-separated names), e.g. sim,perception.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Seconds a service gets to exit after SIGTERM before SIGKILL.
    #[arg(long, default_value_t = 5.0)]
    stop_timeout: f64,
    /// Stop after this many seconds (default: run until Ctrl-C / SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// The logger starts a new MCAP file every N seconds (0: one file for the session), so after
    /// a crash at most the newest file lacks its summary (`apprentice log recover` completes it).
    #[arg(long, default_value_t = 600.0)]
    log_rotate_s: f64,
    /// Leave out the operator console (apprentice-console, started by default).
    #[arg(long)]
    no_console: bool,
    /// Where the operator console listens (its URL is printed at start-up and shown by
    /// `apprentice status`); a non-loopback address also needs --console-allow-remote.
    #[arg(long, default_value = "127.0.0.1:8642")]
    console_addr: String,
    /// Let the console listen on a non-loopback address (it then prints a token that every
    /// request must carry).
    #[arg(long)]
    console_allow_remote: bool,
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// LCM URL (default $LCM_DEFAULT_URL or the udpm default).
    #[arg(long)]
    bus: Option<String>,
    /// Seconds to listen.
    #[arg(long, default_value_t = 2.0)]
    listen: f64,
    /// One JSON object per service instead of a table.
    #[arg(long)]
    json: bool,
}

/// One service to launch.
#[derive(Debug, Clone)]
struct Spec {
    name: &'static str,
    exe: PathBuf,
    args: Vec<String>,
}

struct Running {
    spec: Spec,
    child: Option<Child>,
    started: Instant,
    restarts: u32,
    restart_at: Option<Instant>,
    log: Arc<Mutex<std::fs::File>>,
}

pub(crate) fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locate the apprentice binary")?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// `YYYYmmdd-HHMMSS` (UTC) of the wall clock.
fn session_name() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // civil from days (H. Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Re-execute in a private network namespace holding only `lo`, unless already in one.
pub(crate) fn ensure_private_namespace() -> anyhow::Result<()> {
    if std::env::var(NETNS_ENV).as_deref() == Ok("1") {
        // Inside: bring lo up and route multicast over it (tools/netns-run does the same).
        let out = Command::new("ip")
            .args(["-o", "link", "show"])
            .output()
            .context("run ip (iproute2)")?;
        let text = String::from_utf8_lossy(&out.stdout);
        let ifaces: Vec<&str> = text
            .lines()
            .filter_map(|l| l.split(": ").nth(1))
            .map(|s| s.split('@').next().unwrap_or(s))
            .collect();
        if ifaces != ["lo"] {
            bail!("refusing to run: this namespace has interfaces other than lo: {ifaces:?}");
        }
        for args in [
            vec!["link", "set", "lo", "up"],
            vec!["link", "set", "lo", "multicast", "on"],
        ] {
            let st = Command::new("ip").args(&args).status()?;
            if !st.success() {
                bail!("ip {} failed", args.join(" "));
            }
        }
        // (fails harmlessly when the route exists)
        let _ = Command::new("ip")
            .args(["route", "add", "224.0.0.0/4", "dev", "lo"])
            .stderr(Stdio::null())
            .status();
        return Ok(());
    }
    let exe = std::env::current_exe()?;
    let is_root = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false);
    let mut cmd = Command::new("unshare");
    cmd.arg("--net");
    if !is_root {
        cmd.arg("--map-root-user");
    }
    cmd.arg("--")
        .arg("env")
        .arg(format!("{NETNS_ENV}=1"))
        .arg(exe)
        .args(std::env::args_os().skip(1));
    let err = cmd.exec();
    Err(anyhow::anyhow!(
        "re-exec through unshare --net (util-linux) failed: {err}"
    ))
}

fn service_specs(a: &Args, session: &Path, url: &str) -> anyhow::Result<Vec<Spec>> {
    let dir = bin_dir()?;
    let simulated = a.bus.is_none();
    // One scene file for the simulator, perception and the logger, checked before anything
    // starts (a real robot's scene need not be simulable).
    let scene_path = apprentice_sim::scene::resolve_scene(&a.scene)?;
    if simulated {
        apprentice_sim::scene::load(&a.scene).with_context(|| format!("scene {}", a.scene))?;
    } else {
        apprentice_scene::Scene::load(&scene_path).with_context(|| format!("scene {}", a.scene))?;
    }
    if !(a.log_rotate_s.is_finite() && a.log_rotate_s >= 0.0) {
        bail!(
            "--log-rotate-s {}: seconds, 0 or more (0: one file)",
            a.log_rotate_s
        );
    }
    let bus = ["--bus".to_string(), url.to_string()];
    // A new command key per session (0600, in the state directory): the executor signs
    // ROBOT_COMMAND with it, the simulator refuses commands that do not verify.
    let key = command_key_file(&a.logs)?;
    let key_arg = vec!["--command-key".to_string(), p_(&key)];
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let p = |p: &Path| p.to_string_lossy().into_owned();
    let mut all: Vec<(&'static str, Vec<String>)> = vec![
        (
            "logger",
            [
                s(&["--out"]),
                vec![p(&session.join("mcap"))],
                s(&["--robot", &a.robot, "--scene"]),
                // The resolved scene file: the logger attaches it.
                vec![p(&scene_path)],
                if a.log_rotate_s > 0.0 {
                    vec!["--rotate-s".into(), a.log_rotate_s.to_string()]
                } else {
                    vec![]
                },
            ]
            .concat(),
        ),
        (
            "kb",
            vec![
                "--store".into(),
                p(&a.logs.join("kb")),
                "--robot".into(),
                a.robot.clone(),
            ],
        ),
        ("perception", {
            let mut v = vec!["--scene".to_string(), p(&scene_path)];
            // With the simulator the camera pose comes on CAMERA_POSE before each image.
            if !simulated {
                v.extend(s(&["--robot", &a.robot]));
            }
            v
        }),
        ("planner", s(&["--robot", &a.robot])),
    ];
    if simulated {
        all.push((
            "sim",
            [
                s(&["--robot", &a.robot, "--scene"]),
                vec![p(&scene_path)],
                s(&["--speed", &a.speed.to_string()]),
                s(&["--tracking-error", &a.tracking_error]),
                s(&["--seed", &a.seed.to_string()]),
                key_arg.clone(),
                match (a.sim_rate_hz, a.executor.as_str()) {
                    (Some(hz), _) => s(&["--rate-hz", &hz.to_string()]),
                    (None, "reactive") => s(&["--rate-hz", "200"]),
                    _ => Vec::new(),
                },
                a.camera_hz
                    .map(|hz| s(&["--camera-hz", &hz.to_string()]))
                    .unwrap_or_default(),
            ]
            .concat(),
        ));
    }
    // The stop latch outlives sessions, like the KB store: a STOP survives a crash and restart of
    // the executor and of the whole stack.
    all.push((
        "executor",
        [
            s(&["--robot", &a.robot, "--state-dir"]),
            vec![p(&a.logs.join("state"))],
            s(&["--mode", &a.executor]),
            key_arg,
        ]
        .concat(),
    ));
    if let Some(task) = &a.task {
        all.push(("sequencer", sequencer_args(a, task)));
    }
    if !a.no_console {
        let mut v = s(&["--robot", &a.robot, "--console-addr", &a.console_addr]);
        if a.console_allow_remote {
            v.push("--allow-remote".into());
        }
        all.push(("console", v));
    }
    let mut out = Vec::new();
    for (name, mut args) in all {
        if !a.only.is_empty() && !a.only.iter().any(|o| o == name) {
            continue;
        }
        let exe = dir.join(format!("apprentice-{name}"));
        if !exe.exists() {
            println!("[up] {name}: {} not built, skipped", exe.display());
            continue;
        }
        args.extend(bus.iter().cloned());
        out.push(Spec { name, exe, args });
    }
    if simulated && !out.iter().any(|s| s.name == "sim") {
        bail!("apprentice-sim is not built next to apprentice (cargo build --bins)");
    }
    Ok(out)
}

/// apprentice-sequencer's arguments for `task` (without the bus): the model fetched from the KB,
/// waiting for the operator's START; the session's command key signs its gripper commands (the
/// simulator refuses unsigned ones).
/// The sequencer's arguments. No command key: its gripper requests go through the executor,
/// which signs what it forwards (issue 19).
/// With `--executor reactive` the sequencer's line watch is at the line's tolerance and its
/// requests keep 0.1 rad inside the joint limits, as `apprentice demo --executor reactive` runs
/// them (README, "Reactive executor (issue 15)").
fn sequencer_args(a: &Args, task: &str) -> Vec<String> {
    let mut v: Vec<String> = [
        "--robot",
        &a.robot,
        "--task",
        task,
        "--kb",
        "--wait-start",
        "--operator",
        &a.task_operator,
    ]
    .iter()
    .map(|x| x.to_string())
    .collect();
    if a.executor == "reactive" {
        v.extend(
            ["--line-watch", "1", "--joint-limit-margin", "0.1"]
                .iter()
                .map(|x| x.to_string()),
        );
    }
    v
}

/// A TASK_START from the operator console: (re)start the sequencer for that task, unless a task
/// is under way (its last TASK_STATUS running or waiting for the operator). Returns the refusal
/// to answer on ERROR_REPLY, if any.
fn start_task(
    a: &Args,
    running: &mut Vec<Running>,
    task: &str,
    task_state: Option<(&str, i8)>,
    url: &str,
    session: &Path,
) -> Result<(), String> {
    use apprentice_lcmtypes::apprentice::task_status_t;
    if task.trim().is_empty() || task.contains(char::is_whitespace) {
        return Err(format!("task name {task:?}: a stored task's name"));
    }
    if !a.only.is_empty() && !a.only.iter().any(|o| o == "sequencer") {
        return Err("this stack runs without the sequencer (--only)".into());
    }
    if let Some((t, st)) = task_state {
        if st == task_status_t::STATE_RUNNING || st == task_status_t::STATE_WAITING_OPERATOR {
            return Err(format!(
                "task {t} is under way: abort it before starting {task}"
            ));
        }
    }
    let mut args = sequencer_args(a, task);
    args.extend(["--bus".to_string(), url.to_string()]);
    let exe = bin_dir()
        .map_err(|e| e.to_string())?
        .join("apprentice-sequencer");
    if let Some(r) = running.iter_mut().find(|r| r.spec.name == "sequencer") {
        stop(r, Duration::from_secs(5));
        r.spec.args = args;
        r.restarts = 0;
        start(r).map_err(|e| format!("{e:#}"))?;
        return Ok(());
    }
    let file = std::fs::File::create(session.join("sequencer.log")).map_err(|e| e.to_string())?;
    let mut r = Running {
        spec: Spec {
            name: "sequencer",
            exe,
            args,
        },
        child: None,
        started: Instant::now(),
        restarts: 0,
        restart_at: None,
        log: Arc::new(Mutex::new(file)),
    };
    start(&mut r).map_err(|e| format!("{e:#}"))?;
    // the sequencer runs before the console, as at start-up (stopped after it)
    let at = running
        .iter()
        .position(|r| r.spec.name == "console")
        .unwrap_or(running.len());
    running.insert(at, r);
    Ok(())
}

fn p_(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// Writes this session's command key, `<logs>/state/command.key` (mode 0600, replacing the
/// previous session's), and returns its path.
pub(crate) fn command_key_file(logs: &Path) -> anyhow::Result<PathBuf> {
    let dir = logs.join("state");
    std::fs::create_dir_all(&dir).with_context(|| format!("create {}", dir.display()))?;
    let path = dir.join(apprentice_service::command_auth::KEY_FILE);
    apprentice_service::command_auth::CommandKey::write_new(&path)?;
    Ok(path)
}

fn pump(
    name: &'static str,
    stream: impl std::io::Read + Send + 'static,
    log: Arc<Mutex<std::fs::File>>,
) {
    let _ = std::thread::Builder::new()
        .name(format!("up-{name}"))
        .spawn(move || {
            for line in BufReader::new(stream).lines() {
                let Ok(line) = line else { break };
                {
                    let mut f = log.lock().unwrap_or_else(|p| p.into_inner());
                    let _ = writeln!(f, "{line}");
                }
                println!("[{name}] {line}");
            }
        });
}

/// Asks the kernel to send SIGTERM to the calling (child) process when the thread that spawned
/// it exits: the launcher's main thread, which starts every service and lives as long as the
/// launcher. Runs between fork and exec, so only async-signal-safe calls (prctl, getppid).
fn die_with_parent(cmd: &mut Command) {
    let parent = std::process::id() as libc::pid_t;
    let hook = move || {
        // SAFETY: prctl(PR_SET_PDEATHSIG) and getppid are async-signal-safe system calls
        // without memory effects in this process.
        #[allow(unsafe_code)]
        let (rc, ppid) = unsafe {
            (
                libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGTERM as libc::c_ulong,
                    0,
                    0,
                    0,
                ),
                libc::getppid(),
            )
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        // the launcher died between fork and prctl: do not start an orphan
        if ppid != parent {
            return Err(std::io::Error::other("the launcher exited while starting"));
        }
        Ok(())
    };
    // SAFETY: the hook only makes the two system calls above (no allocation, no locks).
    #[allow(unsafe_code)]
    unsafe {
        cmd.pre_exec(hook);
    }
}

/// What `<logs>/up.lock` says about the launcher that holds it.
fn lock_text(session_id: &str, session: &Path, url: &str) -> String {
    serde_json::json!({
        "pid": std::process::id(), "session": session_id,
        "dir": session.display().to_string(), "bus": url,
    })
    .to_string()
}

/// Takes `<logs>/up.lock` for the life of the launcher, or names the session that holds it.
fn lock_logs(
    logs: &Path,
    session_id: &str,
    session: &Path,
    url: &str,
) -> anyhow::Result<std::fs::File> {
    use std::io::{Read, Seek};
    std::fs::create_dir_all(logs).with_context(|| format!("create {}", logs.display()))?;
    let path = logs.join("up.lock");
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("open {}", path.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = f.read_to_string(&mut text);
            let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
            let field = |k: &str| match &v[k] {
                serde_json::Value::Null => "?".to_string(),
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            bail!(
                "{} is in use by `apprentice up` session {} (pid {}, bus {}, logs in {}): stop it first (Ctrl-C, or kill {}), or give another --logs",
                logs.display(),
                field("session"),
                field("pid"),
                field("bus"),
                field("dir"),
                field("pid"),
            );
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("lock {}", path.display()))
        }
    }
    f.set_len(0)
        .and_then(|_| f.rewind())
        .and_then(|_| f.write_all(lock_text(session_id, session, url).as_bytes()))
        .with_context(|| format!("write {}", path.display()))?;
    Ok(f)
}

fn start(r: &mut Running) -> anyhow::Result<()> {
    let mut cmd = Command::new(&r.spec.exe);
    cmd.args(&r.spec.args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        // own process group: a terminal's Ctrl-C reaches only the launcher
        .process_group(0);
    die_with_parent(&mut cmd);
    let mut child = cmd
        .spawn()
        .with_context(|| format!("start {}", r.spec.exe.display()))?;
    if let Some(o) = child.stdout.take() {
        pump(r.spec.name, o, r.log.clone());
    }
    if let Some(e) = child.stderr.take() {
        pump(r.spec.name, e, r.log.clone());
    }
    println!(
        "[up] {} started (pid {}): {} {}",
        r.spec.name,
        child.id(),
        r.spec.exe.display(),
        r.spec.args.join(" ")
    );
    r.child = Some(child);
    r.started = Instant::now();
    r.restart_at = None;
    Ok(())
}

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .stderr(Stdio::null())
        .status();
}

/// SIGTERM, wait up to `timeout`, then SIGKILL: the exit status when it stopped on its own.
pub(crate) fn terminate(c: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    signal(c.id(), "TERM");
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(st)) = c.try_wait() {
            return Some(st);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
    None
}

/// SIGTERM, wait, SIGKILL. Returns whether it exited on its own within the timeout with status 0.
fn stop(r: &mut Running, timeout: Duration) -> bool {
    let Some(mut c) = r.child.take() else {
        return true;
    };
    if let Some(st) = terminate(&mut c, timeout) {
        println!("[up] {} stopped ({st})", r.spec.name);
        return st.success();
    }
    println!(
        "[up] {} did not stop within {:.1} s: killed",
        r.spec.name,
        timeout.as_secs_f64()
    );
    false
}

fn backoff(restarts: u32) -> Duration {
    Duration::from_secs((1u64 << restarts.min(5)).min(30))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.stop_timeout.is_nan() || a.stop_timeout <= 0.0 {
        bail!("--stop-timeout must be positive");
    }
    let url = match &a.bus {
        Some(u) => u.clone(),
        None => {
            ensure_private_namespace()?;
            DEFAULT_URL.to_string()
        }
    };
    let session_id = session_name();
    let session = a.logs.join(&session_id);
    // (after the re-exec into the namespace: exec closes the lock's descriptor)
    let _lock = lock_logs(&a.logs, &session_id, &session, &url)?;
    std::fs::create_dir_all(&session).with_context(|| format!("create {}", session.display()))?;
    std::fs::write(
        session.join("session.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "robot": a.robot, "scene": a.scene, "task": a.task, "bus": url,
            "simulated": a.bus.is_none(), "speed": a.speed, "tracking_error": a.tracking_error,
            "seed": a.seed, "launcher_pid": std::process::id(),
        }))?,
    )?;
    let specs = service_specs(&a, &session, &url)?;
    let shutdown = Shutdown::install()?;
    let lcm = Lcm::new(&url).with_context(|| format!("open bus {url}"))?;
    let heartbeats = lcm.subscribe_on(channels::HEARTBEAT, 1000)?;
    // The console's Start (TASK_START) and the running task's state.
    let task_starts = lcm.subscribe_on(channels::TASK_START, 10)?;
    let task_statuses = lcm.subscribe_on(channels::TASK_STATUS, 100)?;
    let mut task_state: Option<(String, i8)> = None;
    println!(
        "[up] session {} ({}), bus {url}, logs in {}",
        session_id,
        if a.bus.is_none() {
            "simulated, private network namespace"
        } else {
            "real robot bus"
        },
        session.display()
    );
    let mut running = Vec::new();
    for spec in specs {
        let file = std::fs::File::create(session.join(format!("{}.log", spec.name)))?;
        let mut r = Running {
            spec,
            child: None,
            started: Instant::now(),
            restarts: 0,
            restart_at: None,
            log: Arc::new(Mutex::new(file)),
        };
        start(&mut r)?;
        running.push(r);
    }
    let t0 = Instant::now();
    let mut last_seen: BTreeMap<String, (Instant, heartbeat_t)> = BTreeMap::new();
    let mut last_report = Instant::now();
    let mut warned: BTreeMap<String, bool> = BTreeMap::new();
    while !shutdown.requested() {
        if a.duration.is_some_and(|d| t0.elapsed().as_secs_f64() >= d) {
            break;
        }
        while let Ok(m) = heartbeats.recv_timeout(Duration::ZERO) {
            let name = m.msg.service.clone();
            if last_seen
                .get(&name)
                .is_none_or(|(_, h)| h.state != m.msg.state)
            {
                println!("[up] {name}: {} {}", state_name(m.msg.state), m.msg.detail);
            }
            warned.insert(name.clone(), false);
            last_seen.insert(name, (Instant::now(), m.msg));
        }
        while let Ok(m) = task_statuses.recv_timeout(Duration::ZERO) {
            task_state = Some((m.msg.task.clone(), m.msg.state));
        }
        while let Ok(m) = task_starts.recv_timeout(Duration::ZERO) {
            let task = m.msg.task_name.clone();
            let state = task_state.as_ref().map(|(t, s)| (t.as_str(), *s));
            match start_task(&a, &mut running, &task, state, &url, &session) {
                Ok(()) => {
                    println!("[up] task {task} started for {}", m.msg.header.sender);
                    task_state = None;
                }
                Err(why) => {
                    println!("[up] task {task} not started: {why}");
                    let clock = apprentice_service::SystemClock;
                    let e = apprentice_service::error_reply(
                        &clock,
                        &m.msg.header.request_id,
                        "up",
                        apprentice_lcmtypes::apprentice::error_reply_t::CODE_REFUSED,
                        why,
                    );
                    let _ = lcm.publish_on(channels::ERROR_REPLY, &e);
                }
            }
        }
        for r in &mut running {
            if let Some(c) = r.child.as_mut() {
                if let Ok(Some(st)) = c.try_wait() {
                    r.child = None;
                    if r.started.elapsed() > Duration::from_secs(60) {
                        r.restarts = 0;
                    }
                    let wait = backoff(r.restarts);
                    println!(
                        "[up] {} exited ({st}); restarting in {} s",
                        r.spec.name,
                        wait.as_secs()
                    );
                    r.restart_at = Some(Instant::now() + wait);
                    r.restarts += 1;
                }
            } else if r.restart_at.is_some_and(|t| Instant::now() >= t) {
                if let Err(e) = start(r) {
                    println!("[up] {}: {e:#}", r.spec.name);
                    r.restart_at = Some(Instant::now() + backoff(r.restarts));
                    r.restarts += 1;
                }
            }
            // Heartbeat watch: a running service silent for 3 s is reported once.
            let quiet = last_seen
                .get(r.spec.name)
                .map_or(r.started.elapsed(), |(t, _)| t.elapsed());
            if r.child.is_some()
                && quiet > Duration::from_secs(3)
                && r.started.elapsed() > Duration::from_secs(3)
                && !warned.get(r.spec.name).copied().unwrap_or(false)
            {
                println!(
                    "[up] {}: no heartbeat for {:.0} s",
                    r.spec.name,
                    quiet.as_secs_f64()
                );
                warned.insert(r.spec.name.to_string(), true);
            }
        }
        if last_report.elapsed() > Duration::from_secs(30) {
            last_report = Instant::now();
            let line: Vec<String> = last_seen
                .iter()
                .map(|(n, (t, h))| {
                    format!(
                        "{n} {} {:.0}s ago",
                        state_name(h.state),
                        t.elapsed().as_secs_f64()
                    )
                })
                .collect();
            println!("[up] heartbeats: {}", line.join(", "));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    println!("[up] stopping");
    let timeout = Duration::from_secs_f64(a.stop_timeout);
    let mut clean = true;
    for r in running.iter_mut().rev() {
        clean &= stop(r, timeout);
    }
    if !clean {
        bail!(
            "not every service stopped cleanly (see {})",
            session.display()
        );
    }
    println!("[up] all services stopped");
    Ok(())
}

fn state_name(s: i8) -> &'static str {
    match s {
        heartbeat_t::STATE_STARTING => "starting",
        heartbeat_t::STATE_OK => "ok",
        heartbeat_t::STATE_DEGRADED => "degraded",
        heartbeat_t::STATE_STOPPING => "stopping",
        _ => "unknown",
    }
}

/// One line per service heard from more than one instance (two stacks on one bus, or an orphan
/// of a killed launcher): `kb: 2 instances (pids 10, 11)`.
fn duplicates(seen: &BTreeMap<String, heartbeat_t>) -> Vec<String> {
    let mut by_service: BTreeMap<&str, Vec<i32>> = BTreeMap::new();
    for h in seen.values() {
        by_service.entry(&h.service).or_default().push(h.pid);
    }
    by_service
        .into_iter()
        .filter(|(_, pids)| pids.len() > 1)
        .map(|(name, mut pids)| {
            pids.sort_unstable();
            let pids: Vec<String> = pids.iter().map(i32::to_string).collect();
            format!(
                "{name}: {} instances (pids {})",
                pids.len(),
                pids.join(", ")
            )
        })
        .collect()
}

/// `apprentice status`: the services heard on the bus within `--listen` seconds.
pub fn status(a: StatusArgs) -> anyhow::Result<()> {
    let lcm = Lcm::new_or_env(a.bus.as_deref())?;
    let sub = lcm.subscribe_on(channels::HEARTBEAT, 1000)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.listen.max(0.1));
    let mut seen: BTreeMap<String, heartbeat_t> = BTreeMap::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if let Ok(m) = sub.recv_timeout(left) {
            seen.insert(m.msg.instance.clone(), m.msg);
        }
    }
    if a.json {
        for h in seen.values() {
            println!("{}", serde_json::to_string(h)?);
        }
        return Ok(());
    }
    if seen.is_empty() {
        println!("no heartbeats in {:.1} s on {:?}", a.listen, lcm.url());
        return Ok(());
    }
    println!(
        "{:<12} {:>7} {:<9} {:>9} {:>9} {:>9} {:>7}  detail",
        "service", "pid", "state", "uptime_s", "in", "out", "errors"
    );
    for h in seen.values() {
        println!(
            "{:<12} {:>7} {:<9} {:>9.1} {:>9} {:>9} {:>7}  {}",
            h.service,
            h.pid,
            state_name(h.state),
            h.uptime_us as f64 / 1e6,
            h.messages_in,
            h.messages_out,
            h.errors,
            h.detail
        );
    }
    for d in duplicates(&seen) {
        println!("DUPLICATE {d}: more than one stack on this bus?");
    }
    // The console's heartbeat names its URL.
    for h in seen.values().filter(|h| h.service == "console") {
        if h.detail.starts_with("http") {
            println!("console: {}", h.detail);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_services_heard_from_two_instances() {
        let hb = |service: &str, pid: i32| heartbeat_t {
            service: service.into(),
            pid,
            instance: format!("{service}-{pid}"),
            ..Default::default()
        };
        let seen: BTreeMap<String, heartbeat_t> = [hb("kb", 11), hb("sim", 12), hb("kb", 10)]
            .into_iter()
            .map(|h| (h.instance.clone(), h))
            .collect();
        assert_eq!(duplicates(&seen), vec!["kb: 2 instances (pids 10, 11)"]);
    }

    #[test]
    fn a_reactive_stack_runs_the_sequencer_with_the_reactive_watch_and_margin() {
        #[derive(clap::Parser)]
        struct W {
            #[command(flatten)]
            a: Args,
        }
        use clap::Parser;
        let base = ["up", "--robot", "dual_arm", "--scene", "extract"];
        let stream = W::try_parse_from(base).unwrap().a;
        let args = sequencer_args(&stream, "extract");
        assert!(!args
            .iter()
            .any(|x| x == "--line-watch" || x == "--joint-limit-margin"));
        let reactive = W::try_parse_from(base.iter().chain(&["--executor", "reactive"]))
            .unwrap()
            .a;
        let args = sequencer_args(&reactive, "extract");
        let tail: Vec<&str> = args[args.len() - 4..].iter().map(|x| x.as_str()).collect();
        assert_eq!(tail, ["--line-watch", "1", "--joint-limit-margin", "0.1"]);
        assert_eq!(args[3], "extract");
    }

    #[test]
    fn restart_backoff_doubles_to_30_s() {
        let s: Vec<u64> = (0..8).map(|r| backoff(r).as_secs()).collect();
        assert_eq!(s, vec![1, 2, 4, 8, 16, 30, 30, 30]);
    }

    #[test]
    fn session_names_are_utc_timestamps() {
        let n = session_name();
        assert_eq!(n.len(), 15);
        assert_eq!(&n[8..9], "-");
        assert!(n[..8]
            .chars()
            .chain(n[9..].chars())
            .all(|c| c.is_ascii_digit()));
        assert!(n.as_str() > "20240101-000000");
    }
}
