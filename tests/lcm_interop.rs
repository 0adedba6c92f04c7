//! Interoperability with the reference LCM (PyPI `lcm==1.5.3`: Python module, lcm-gen,
//! lcm-logger, lcm-logplayer) and Debian's liblcm-bin 1.3.1, inside a private network namespace.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::eventlog::{EventLogReader, EventLogWriter};
use apprentice_lcm::{registry, Lcm, Message};
use apprentice_lcmgen::{sample, Schema};
use apprentice_lcmtypes::bot_core::{image_t, robot_state_t};
use apprentice_lcmtypes::TYPES;
use apprentice_tests::{isolated, lcm_files, python, repo_root, temp_dir};
use rand::SeedableRng;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const PEER: &str = "tests/interop/lcm_gen_python.py";
/// The reference peers' bus: liblcm keeps the kernel's default receive buffer (208 KiB here),
/// too small for a burst of 1 MB of fragments, unless asked for more.
const PEER_URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";

fn peer(args: &[&str]) -> Command {
    let mut c = Command::new(python());
    c.current_dir(repo_root())
        .env("LCM_DEFAULT_URL", PEER_URL)
        .arg(PEER)
        .args(args);
    c
}

/// Generate lcm-gen Python for every project type into `dir`; returns the fingerprint lines.
fn python_types(dir: &Path) -> Vec<String> {
    let mut c = peer(&["fingerprints", dir.to_str().unwrap()]);
    c.args(lcm_files());
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "lcm-gen failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

fn schema() -> Schema {
    Schema::from_paths(&lcm_files()).unwrap()
}

#[test]
fn fingerprints_of_every_project_type_equal_lcm_gen() {
    if !isolated("fingerprints_of_every_project_type_equal_lcm_gen") {
        return;
    }
    let dir = temp_dir("fp");
    let mut theirs = python_types(&dir);
    theirs.sort();
    let mut ours: Vec<String> = schema()
        .fingerprints()
        .iter()
        .map(|(n, f)| format!("{n} {f:#018x}"))
        .collect();
    ours.sort();
    assert_eq!(ours, theirs);
    assert!(ours.len() >= 20);
}

#[test]
fn same_values_encode_to_identical_bytes_in_rust_and_python() {
    if !isolated("same_values_encode_to_identical_bytes_in_rust_and_python") {
        return;
    }
    let dir = temp_dir("enc");
    python_types(&dir);
    let s = schema();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut child = peer(&["batch", dir.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut checked = 0;
    for t in TYPES {
        let name = s
            .structs()
            .map(|x| x.name.clone())
            .find(|n| n.full() == t.name)
            .unwrap();
        for _ in 0..15 {
            let v = sample::random_value(&s, &name, &mut rng, 3, 3);
            let ours = (t.encode_json)(v.clone()).unwrap();
            let hex: String = ours.iter().map(|b| format!("{b:02x}")).collect();
            writeln!(stdin, "{}", json!({"type": t.name, "value": v, "hex": hex})).unwrap();
            let reply: Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
            assert_eq!(
                reply["hex"],
                json!(hex),
                "{} encodes differently for {v}",
                t.name
            );
            assert_eq!(
                reply["decoded"], v,
                "{}: Python decodes our bytes differently",
                t.name
            );
            checked += 1;
        }
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    assert_eq!(checked, TYPES.len() * 15);
}

fn big_image(bytes: usize) -> image_t {
    let data: Vec<u8> = (0..bytes).map(|i| (i * 31 % 256) as u8).collect();
    image_t {
        utime: 42,
        width: 1000,
        height: (bytes / 1000) as i32,
        row_stride: 1000,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: bytes as i32,
        data,
        nmetadata: 0,
        metadata: vec![],
    }
}

fn small_state() -> robot_state_t {
    robot_state_t {
        utime: 7,
        num_joints: 2,
        joint_name: vec!["j1".into(), "j2".into()],
        joint_position: vec![0.5, -1.25],
        joint_velocity: vec![0.0, 1.0],
        joint_effort: vec![2.0, 3.0],
        ..Default::default()
    }
}

fn wait_ready(child: &mut Child) -> std::io::Lines<BufReader<std::process::ChildStdout>> {
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "READY");
    lines
}

#[test]
fn rust_publishes_python_receives_small_and_fragmented() {
    if !isolated("rust_publishes_python_receives_small_and_fragmented") {
        return;
    }
    let dir = temp_dir("r2p");
    python_types(&dir);
    let mut child = peer(&["sub", dir.to_str().unwrap(), "INTEROP_R2P", "3"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = wait_ready(&mut child);
    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let img = big_image(1_500_000);
    let state = small_state();
    let hb = apprentice_lcmtypes::apprentice::heartbeat_t {
        service: "test".into(),
        pid: 9,
        ..Default::default()
    };
    lcm.publish("INTEROP_R2P", &state).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish("INTEROP_R2P", &img).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish("INTEROP_R2P", &hb).unwrap();
    let got: Vec<Value> = (0..3)
        .map(|_| serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap())
        .collect();
    assert!(child.wait().unwrap().success());
    assert_eq!(got[0]["type"], "bot_core.robot_state_t");
    assert_eq!(got[0]["msg"]["joint_position"], json!([0.5, -1.25]));
    assert_eq!(got[1]["type"], "bot_core.image_t");
    assert_eq!(got[1]["size"], json!(img.encode().unwrap().len()));
    assert_eq!(
        got[1]["msg"]["data"],
        serde_json::to_value(&img.data).unwrap()
    );
    assert_eq!(got[2]["msg"]["service"], "test");
}

#[test]
fn python_publishes_rust_receives_small_and_fragmented() {
    if !isolated("python_publishes_rust_receives_small_and_fragmented") {
        return;
    }
    let dir = temp_dir("p2r");
    python_types(&dir);
    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let sub = lcm.subscribe_raw("INTEROP_P2R", 100).unwrap();
    let img = big_image(1_200_000);
    let state = small_state();
    let mut child = peer(&["pub", dir.to_str().unwrap(), "INTEROP_P2R"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    for (t, v) in [
        (
            "bot_core.robot_state_t",
            serde_json::to_value(&state).unwrap(),
        ),
        ("bot_core.image_t", serde_json::to_value(&img).unwrap()),
    ] {
        writeln!(stdin, "{}", json!({"type": t, "value": v})).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    let a = sub.recv_timeout(Duration::from_secs(5)).unwrap();
    let b = sub.recv_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!(robot_state_t::decode(&a.data).unwrap(), state);
    assert_eq!(image_t::decode(&b.data).unwrap(), img);
    assert_eq!(lcm.stats().rejected.iter().map(|(_, c)| c).sum::<u64>(), 0);
}

fn logger_binaries() -> Vec<(String, std::path::PathBuf, std::path::PathBuf)> {
    // The wheel's C binaries themselves: its bin/ wrappers are Python scripts that do not pass
    // SIGINT on, so the logger would never flush.
    let bin = repo_root().join(".venv/lib/python3.11/site-packages/bin");
    let mut v = vec![(
        "pypi-1.5.3".to_string(),
        bin.join("lcm-logger"),
        bin.join("lcm-logplayer"),
    )];
    let deb = Path::new("/usr/bin/lcm-logger");
    assert!(
        deb.exists(),
        "Debian liblcm-bin missing: apt-get install liblcm-bin (done by .ci/run)"
    );
    v.push((
        "debian-1.3.1".into(),
        deb.to_path_buf(),
        "/usr/bin/lcm-logplayer".into(),
    ));
    v
}

#[test]
fn logs_written_by_lcm_logger_read_in_rust() {
    if !isolated("logs_written_by_lcm_logger_read_in_rust") {
        return;
    }
    let dir = temp_dir("logger");
    for (name, logger, _) in logger_binaries() {
        let path = dir.join(format!("{name}.lcmlog"));
        let mut child = Command::new(&logger)
            .env("LCM_DEFAULT_URL", PEER_URL)
            .arg("--quiet")
            .arg(&path)
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(700));
        let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
        let img = big_image(300_000);
        let state = small_state();
        lcm.publish("LOG_A", &state).unwrap();
        lcm.publish("LOG_B", &img).unwrap();
        lcm.publish("LOG_A", &state).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        unsafe_sigint(&child);
        child.wait().unwrap();
        let events: Vec<_> = EventLogReader::open(&path)
            .unwrap()
            .map(|e| e.unwrap())
            .collect();
        let chans: Vec<&str> = events.iter().map(|e| e.channel.as_str()).collect();
        assert_eq!(chans, ["LOG_A", "LOG_B", "LOG_A"], "{name}");
        assert_eq!(events[1].data, img.encode().unwrap(), "{name}");
        assert_eq!(
            robot_state_t::decode(&events[2].data).unwrap(),
            state,
            "{name}"
        );
        let nums: Vec<(i64, i64)> = events.iter().map(|e| (e.eventnum, e.utime)).collect();
        // Event numbers increase; receive times are close together (liblcm stamps a fragmented
        // message with its first fragment's time, so they need not be monotonic).
        assert!(
            nums.windows(2)
                .all(|w| w[1].0 > w[0].0 && (w[1].1 - w[0].1).abs() < 2_000_000),
            "{name}: {nums:?}"
        );
    }
}

fn unsafe_sigint(child: &Child) {
    // lcm-logger flushes and closes its log on SIGINT.
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
}

#[test]
fn logs_written_in_rust_replay_through_lcm_logplayer() {
    if !isolated("logs_written_in_rust_replay_through_lcm_logplayer") {
        return;
    }
    let dir = temp_dir("player");
    let path = dir.join("rust.lcmlog");
    let img = big_image(400_000);
    let state = small_state();
    {
        let mut w = EventLogWriter::create(&path).unwrap();
        let t0 = 1_700_000_000_000_000;
        w.write(t0, "PLAY_A", &state.encode().unwrap()).unwrap();
        w.write(t0 + 20_000, "PLAY_A", &img.encode().unwrap())
            .unwrap();
        w.write(t0 + 40_000, "PLAY_A", &state.encode().unwrap())
            .unwrap();
    }
    let types = temp_dir("player-py");
    python_types(&types);
    for (name, _, player) in logger_binaries() {
        let mut sub = peer(&["sub", types.to_str().unwrap(), "PLAY_A", "3"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = wait_ready(&mut sub);
        let st = Command::new(&player)
            .env("LCM_DEFAULT_URL", PEER_URL)
            .arg(&path)
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(st.success(), "{name}");
        let got: Vec<Value> = (0..3)
            .map(|_| serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap())
            .collect();
        assert!(sub.wait().unwrap().success());
        assert_eq!(
            got[1]["msg"]["data"],
            serde_json::to_value(&img.data).unwrap(),
            "{name}"
        );
        assert_eq!(got[2]["msg"]["joint_name"], json!(["j1", "j2"]), "{name}");
    }
}

#[test]
fn receiver_survives_malformed_datagrams_and_counts_them() {
    if !isolated("receiver_survives_malformed_datagrams_and_counts_them") {
        return;
    }
    let lcm = Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let sub = lcm.subscribe_raw(".*", 1000).unwrap();
    let sock = std::net::UdpSocket::bind("0.0.0.0:0").unwrap();
    let dest = "239.255.76.67:7667";
    let mut bad: Vec<Vec<u8>> = vec![
        vec![0x4c, 0x43],                 // truncated
        b"XXXX\0\0\0\0CH\0data".to_vec(), // bad magic
        b"LC02\0\0\0\x01NO_NUL".to_vec(), // unterminated channel
    ];
    let mut long = b"LC02\0\0\0\x02".to_vec();
    long.extend(std::iter::repeat_n(b'c', 64));
    long.extend_from_slice(b"\0x");
    bad.push(long); // channel over 63 bytes
                    // Fragment lying about its offset.
    let mut frag = apprentice_lcm::packet::encode_datagrams(5, "F", &vec![1u8; 200_000]).remove(1);
    frag[12..16].copy_from_slice(&500_000u32.to_be_bytes());
    bad.push(frag);
    for b in &bad {
        sock.send_to(b, dest).unwrap();
    }
    // A valid message with a wrong fingerprint for the typed subscriber, then a good one.
    let typed = lcm.subscribe::<robot_state_t>("TYPED", 10).unwrap();
    lcm.publish_raw("TYPED", &image_t::default().encode().unwrap())
        .unwrap();
    lcm.publish("TYPED", &small_state()).unwrap();
    let got = typed.recv_timeout(Duration::from_secs(2)).unwrap();
    assert_eq!(got.msg, small_state());
    assert_eq!(typed.decode_errors(), 1);
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline && lcm.stats().rejected.iter().map(|(_, c)| c).sum::<u64>() < 5
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = lcm.stats();
    use apprentice_lcm::packet::Reject;
    assert_eq!(st.rejected(Reject::Truncated), 1);
    assert_eq!(st.rejected(Reject::BadMagic), 1);
    assert_eq!(st.rejected(Reject::UnterminatedChannel), 1);
    assert_eq!(st.rejected(Reject::ChannelTooLong), 1);
    assert_eq!(st.rejected(Reject::BadFragment), 1);
    // Only the two well-formed messages reached the raw subscriber.
    let mut n = 0;
    while sub.recv_timeout(Duration::from_millis(200)).is_ok() {
        n += 1;
    }
    assert_eq!(n, 2);
    let _ = registry::by_name(TYPES, "image_t").unwrap();
}

#[test]
fn lcm_spy_decodes_what_lcm_pub_and_python_publish() {
    if !isolated("lcm_spy_decodes_what_lcm_pub_and_python_publish") {
        return;
    }
    let app = apprentice_tests::workspace_bin("apprentice");
    let spy = Command::new(&app)
        .args([
            "lcm",
            "spy",
            "--json",
            "--count",
            "3",
            "--duration",
            "10",
            "--channels",
            "SPY_.*",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    let st = Command::new(&app)
        .args(["lcm", "pub", "SPY_POSE", "vector_3d_t", r#"{"x": 1.5}"#])
        .status()
        .unwrap();
    assert!(st.success());
    // A malformed message is refused before it reaches the bus.
    let out = Command::new(&app)
        .args([
            "lcm",
            "pub",
            "SPY_IMG",
            "bot_core.image_t",
            r#"{"size": 4}"#,
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("bot_core.image_t.data has 0 elements but its length member size says 4"));
    let out = Command::new(&app)
        .args(["lcm", "pub", "SPY_X", "no_such_t", "{}"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown type 'no_such_t'"));
    // An unknown type from another team (raw bytes from liblcm) shows its fingerprint.
    let py = Command::new(python())
        .env("LCM_DEFAULT_URL", PEER_URL)
        .args([
            "-c",
            "import lcm; lcm.LCM().publish('SPY_RAW', bytes.fromhex('0102030405060708ff'))",
        ])
        .status()
        .unwrap();
    assert!(py.success());
    lcm_pub_heartbeat(&app);
    let out = spy.wait_with_output().unwrap();
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|l| l.get("stats").is_none())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(
        (lines[0]["channel"].as_str(), lines[0]["type"].as_str()),
        (Some("SPY_POSE"), Some("bot_core.vector_3d_t"))
    );
    assert_eq!(lines[0]["msg"], json!({"x": 1.5, "y": 0.0, "z": 0.0}));
    assert_eq!(lines[1]["fingerprint"], "0x0102030405060708");
    assert_eq!(lines[2]["msg"]["service"], "spy-test");
}

fn lcm_pub_heartbeat(app: &Path) {
    let st = Command::new(app)
        .args([
            "lcm",
            "pub",
            "SPY_HB",
            "apprentice.heartbeat_t",
            r#"{"service": "spy-test", "state": 1}"#,
        ])
        .status()
        .unwrap();
    assert!(st.success());
}
