//! Shared helpers for cross-process tests.
//!
//! Tests that use UDP multicast call [`isolated`] first: outside a private network namespace it
//! re-runs the same test inside one (through `tools/netns-run`) and reports that run's result,
//! so multicast never leaves the machine whichever way the suite is started.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Returns true when the caller should run the test body (we are in an isolated namespace);
/// otherwise runs `test_name` of the current test binary inside one, asserts it passed, and
/// returns false.
pub fn isolated(test_name: &str) -> bool {
    if apprentice_lcm::namespace_is_isolated() {
        return true;
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(repo_root().join("tools/netns-run"))
        .arg(&exe)
        .args([test_name, "--exact", "--nocapture", "--test-threads", "1"])
        .output()
        .expect("run tools/netns-run (needs unshare and ip from util-linux and iproute2)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{test_name} failed inside the network namespace:\n{stdout}\n{stderr}"
    );
    assert!(
        stdout.contains("1 passed"),
        "{test_name} did not run inside the namespace:\n{stdout}\n{stderr}"
    );
    // what the test printed there (its figures; shown with --no-capture)
    print!("{stdout}");
    false
}

/// The Python interpreter of the reference-peer venv (created by tools/setup.sh).
pub fn python() -> PathBuf {
    let p = repo_root().join(".venv/bin/python");
    assert!(
        p.exists(),
        "reference peers missing: run tools/setup.sh (creates .venv with the peers of tools/python/requirements-ci.txt)"
    );
    p
}

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("apprentice-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every .lcm file of the project, sorted.
pub fn lcm_files() -> Vec<PathBuf> {
    apprentice_lcmgen::find_lcm_files(&repo_root().join("lcmtypes/lcm")).unwrap()
}

/// A binary of the workspace (built by `cargo build --workspace` / the test run), next to the test
/// executable's `deps/` directory.
/// `APPRENTICE_BIN_DIR` overrides the directory (to run a test against another build, e.g. to
/// see a new test fail on the binaries of the commit before a fix).
pub fn workspace_bin(name: &str) -> PathBuf {
    if let Some(dir) = std::env::var_os("APPRENTICE_BIN_DIR") {
        return PathBuf::from(dir).join(name);
    }
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(Path::parent).unwrap();
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} not built: run `cargo build --workspace --bins` first (tools/test.sh does)",
        p.display()
    );
    p
}

/// What a finished `apprentice` run said.
pub struct Run {
    pub ok: bool,
    pub stdout: String,
    pub stderr: String,
}

/// Run the workspace's `apprentice` with `args` in `cwd` (None: the test's), feeding `stdin`
/// (none: an empty standard input).
pub fn run_apprentice(cwd: Option<&Path>, args: &[&str], stdin: Option<&[u8]>) -> Run {
    use std::io::Write;
    use std::process::Stdio;
    let mut c = Command::new(workspace_bin("apprentice"));
    c.args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    let mut child = c.spawn().unwrap();
    let mut input = child.stdin.take().unwrap();
    if let Some(b) = stdin {
        input.write_all(b).unwrap();
    }
    drop(input);
    let out = child.wait_with_output().unwrap();
    Run {
        ok: out.status.success(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A child process that is killed (SIGKILL) if the test panics before it is stopped.
pub struct ChildGuard(pub Option<std::process::Child>);

impl ChildGuard {
    /// SIGTERM, then wait up to `secs` for the exit status.
    pub fn terminate(&mut self, secs: u64) -> Option<std::process::ExitStatus> {
        let mut c = self.0.take()?;
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
        while std::time::Instant::now() < deadline {
            if let Ok(Some(st)) = c.try_wait() {
                return Some(st);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = c.kill();
        None
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Workspace binary `name` started with `LCM_DEFAULT_URL=url` (inside the test's namespace),
/// killed if the test panics.
pub fn spawn_service(url: &str, name: &str, args: &[&str]) -> ChildGuard {
    ChildGuard(Some(
        Command::new(workspace_bin(name))
            .args(args)
            .env("LCM_DEFAULT_URL", url)
            .spawn()
            .unwrap(),
    ))
}

/// Whether `s` says plan `plan_id` has ended (DONE, FAILED or REFUSED).
pub fn plan_ended(s: &apprentice_lcmtypes::apprentice::exec_status_t, plan_id: &str) -> bool {
    use apprentice_lcmtypes::apprentice::exec_status_t as st;
    s.plan_id == plan_id
        && matches!(
            s.state,
            st::STATE_DONE | st::STATE_FAILED | st::STATE_REFUSED
        )
}

/// Waits (at most 30 s) for an OK heartbeat of each of `services`, named without `apprentice-`.
pub fn wait_heartbeats(lcm: &apprentice_lcm::Lcm, services: &[&str]) {
    use std::time::{Duration, Instant};
    let beats = lcm
        .subscribe_on(apprentice_lcmtypes::channels::HEARTBEAT, 100)
        .unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while seen.len() < services.len() {
        assert!(Instant::now() < deadline, "heartbeats seen: {seen:?}");
        if let Ok(m) = beats.recv_timeout(Duration::from_millis(100)) {
            let s = m.msg.service.trim_start_matches("apprentice-").to_string();
            // OK, not just alive: a service says OK once it has subscribed (a request sent on
            // a STARTING heartbeat can go unheard).
            let ok = m.msg.state == apprentice_lcmtypes::apprentice::heartbeat_t::STATE_OK;
            if ok && services.contains(&s.as_str()) {
                seen.insert(s);
            }
        }
    }
}

/// `apprentice up --robot dual_arm --scene pick_drop --only ONLY --logs LOGS`, its stdout (the
/// launcher's `[up] ...` lines) collected on a thread; join the thread after terminating `up`.
pub fn spawn_up(
    only: &str,
    logs: &Path,
) -> (
    ChildGuard,
    std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    std::thread::JoinHandle<()>,
) {
    use std::io::BufRead;
    let mut up = ChildGuard(Some(
        Command::new(workspace_bin("apprentice"))
            .args(["up", "--robot", "dual_arm", "--scene", "pick_drop"])
            .args(["--only", only, "--logs"])
            .arg(logs)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let out = up.0.as_mut().unwrap().stdout.take().unwrap();
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let l2 = lines.clone();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            l2.lock().unwrap().push(line.unwrap());
        }
    });
    (up, lines, reader)
}

/// The operator's approval of `p`: its id and content digest, as the console and CLI send it.
pub fn approval(
    p: &apprentice_lcmtypes::apprentice::plan_t,
) -> apprentice_lcmtypes::apprentice::plan_approval_t {
    apprentice_lcmtypes::apprentice::plan_approval_t {
        header: apprentice_lcmtypes::apprentice::request_header_t {
            utime: 0,
            request_id: format!("approve-{}", p.plan_id),
            sender: "test".into(),
            timeout_us: 0,
        },
        plan_id: p.plan_id.clone(),
        plan_digest: apprentice_service::plan_digest(p).unwrap(),
        approve: true,
        operator_name: "test".into(),
    }
}

/// What the independent Python reader (`tests/interop/mcap_check.py`, PyPI `mcap` with CRC
/// validation) sees in an MCAP file, messages included; `prefix`: a file cut short is expected.
pub fn mcap_check(path: &Path, prefix: bool) -> serde_json::Value {
    let mut c = Command::new(python());
    c.arg(repo_root().join("tests/interop/mcap_check.py"))
        .arg(path)
        .arg("--messages");
    if prefix {
        c.arg("--prefix");
    }
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "mcap_check {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `apprentice ARGS`, which must succeed (its stderr in the panic message otherwise).
pub fn run_ok(args: &[&str]) {
    let out = std::process::Command::new(workspace_bin("apprentice"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "apprentice {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Teaches pick-drop as the C-LEARN operator does, into `dir`: 7 generated demonstrations per
/// (object, mode) (`demos/`), the KB learned from them (`kb.json`), the task learned from one
/// demonstration. Returns the task model's path (`pick.json`).
pub fn learn_pick_drop_task(dir: &Path) -> PathBuf {
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    run_ok(&[
        "demos",
        "generate",
        "--task",
        "all",
        "--n",
        "7",
        "--seed",
        "1",
        "--out",
        &d("demos"),
    ]);
    run_ok(&[
        "kb",
        "learn",
        "--demos",
        &d("demos/kb"),
        "--out",
        &d("kb.json"),
        "--seed",
        "1",
    ]);
    run_ok(&[
        "kb",
        "learn-task",
        "--kb",
        &d("kb.json"),
        "--demo",
        &d("demos/tasks/pick-drop__000.json"),
        "--out",
        &d("pick.json"),
    ]);
    dir.join("pick.json")
}
