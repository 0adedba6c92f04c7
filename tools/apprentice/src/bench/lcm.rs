//! `apprentice bench lcm`: the Rust LCM (apprentice-lcm) against the C liblcm, over udpm, in
//! the same run.
//!
//! Both implementations run the same four peer programs as separate processes, with the same
//! URL, payload bytes, queue capacity and SO_RCVBUF:
//! - latency: `echo` republishes each BENCH_PING payload on BENCH_PONG; `ping` sends one
//!   message, waits for its pong, repeats. Latency = round trip / 2 (Rust ping<->Rust echo,
//!   C ping<->C echo).
//! - throughput: `flood` publishes N messages as fast as it can; `sink` counts what arrives.
//!   Rate = messages received / (last - first arrival); loss = 1 - received / sent.
//!
//! The C peer is tools/bench/lcm_peer.c, compiled here with gcc against the liblcm of the PyPI
//! `lcm` wheel in `.venv`.

use anyhow::{bail, Context};
use apprentice_lcm::{namespace_is_isolated, Lcm, RecvError};
use apprentice_lcmtypes::channels::{BENCH_PING, BENCH_PONG};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct LcmArgs {
    /// Message sizes in bytes (comma separated; at least 8).
    #[arg(long, value_delimiter = ',', default_values_t = [100usize, 10_000, 1_000_000])]
    sizes: Vec<usize>,
    /// Round trips per size for latency (a tenth of it, at least 100, for sizes >= 1 MB).
    #[arg(long, default_value_t = 2000)]
    count: usize,
    /// Messages per size for throughput (default: ~200 MB worth, between 500 and 100000).
    #[arg(long)]
    flood_count: Option<usize>,
    /// Rounds (Rust and C alternate within each); each figure is the median over rounds.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// SO_RCVBUF for every peer (`recv_buf_size` URL option; the kernel caps it at
    /// net.core.rmem_max).
    #[arg(long, default_value_t = 4 << 20)]
    recv_buf_size: usize,
    /// Subscription queue capacity (messages) for sink and echo, both implementations.
    #[arg(long, default_value_t = 1000)]
    capacity: usize,
    /// Multicast group.
    #[arg(long, default_value = "239.255.76.67")]
    group: String,
    /// First UDP port; every run uses its own port.
    #[arg(long, default_value_t = 7710)]
    port: u16,
    /// Python virtualenv holding the `lcm` wheel (liblcm.so and headers).
    #[arg(long)]
    venv: Option<PathBuf>,
    /// Use this prebuilt C peer instead of compiling tools/bench/lcm_peer.c.
    #[arg(long)]
    c_peer: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    #[arg(skip)]
    load_before: String,
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

#[derive(clap::Args)]
pub struct PeerArgs {
    /// Bus URL.
    url: String,
    #[command(subcommand)]
    mode: PeerMode,
}

#[derive(clap::Subcommand)]
enum PeerMode {
    /// Republish every BENCH_PING payload on BENCH_PONG until SECONDS without a ping.
    Echo {
        #[arg(default_value_t = 5)]
        seconds: u64,
        #[arg(default_value_t = 30)]
        capacity: usize,
    },
    /// N round trips of SIZE-byte payloads; one line each: `rtt_ns NS` or `lost`.
    Ping { size: usize, n: usize },
    /// Count BENCH_PING messages until COUNT or IDLE_MS of silence; print one summary line.
    Sink {
        count: u64,
        #[arg(default_value_t = 1000)]
        idle_ms: u64,
        #[arg(default_value_t = 30)]
        capacity: usize,
    },
    /// Publish N SIZE-byte payloads on BENCH_PING as fast as possible.
    Flood { size: usize, n: usize },
}

fn payload(size: usize) -> Vec<u8> {
    // Same bytes as lcm_peer.c: 8-byte little-endian sequence number, then i*7.
    (0..size.max(8)).map(|i| (i * 7) as u8).collect()
}

fn seq_of(data: &[u8]) -> u64 {
    data.get(..8)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u64::from_le_bytes)
}

/// The Rust peer: the same protocol and output lines as tools/bench/lcm_peer.c.
pub fn peer(a: PeerArgs) -> anyhow::Result<()> {
    let lcm = Lcm::new(&a.url)?;
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 20, out.lock());
    match a.mode {
        PeerMode::Echo { seconds, capacity } => {
            let sub = lcm.subscribe_raw(BENCH_PING.name(), capacity)?;
            writeln!(out, "ready")?;
            out.flush()?;
            let mut echoed = 0u64;
            while let Ok(m) = sub.recv_timeout(Duration::from_secs(seconds)) {
                lcm.publish_raw(BENCH_PONG.name(), &m.data)?;
                echoed += 1;
            }
            writeln!(out, "echoed {echoed} dropped {}", sub.dropped())?;
        }
        PeerMode::Ping { size, n } => {
            let sub = lcm.subscribe_raw(BENCH_PONG.name(), 30)?;
            let mut buf = payload(size);
            for i in 0..n as u64 {
                let want = i + 1;
                buf[..8].copy_from_slice(&want.to_le_bytes());
                let t0 = Instant::now();
                lcm.publish_raw(BENCH_PING.name(), &buf)?;
                let deadline = t0 + Duration::from_secs(1);
                let mut got = false;
                loop {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    match sub.recv_timeout(left) {
                        Ok(m) if seq_of(&m.data) == want => {
                            got = true;
                            break;
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
                if got {
                    writeln!(out, "rtt_ns {}", t0.elapsed().as_nanos())?;
                } else {
                    writeln!(out, "lost")?;
                }
            }
        }
        PeerMode::Sink {
            count,
            idle_ms,
            capacity,
        } => {
            let sub = lcm.subscribe_raw(BENCH_PING.name(), capacity)?;
            writeln!(out, "ready")?;
            out.flush()?;
            let origin = Instant::now();
            let (mut n, mut bytes, mut first, mut last, mut max_seq) = (0u64, 0u64, 0u128, 0, 0);
            while n < count {
                let to = if n == 0 { 100 } else { idle_ms };
                match sub.recv_timeout(Duration::from_millis(to)) {
                    Ok(m) => {
                        let t = origin.elapsed().as_nanos();
                        if n == 0 {
                            first = t;
                        }
                        last = t;
                        n += 1;
                        bytes += m.data.len() as u64;
                        max_seq = max_seq.max(seq_of(&m.data));
                    }
                    Err(RecvError::Timeout) if n == 0 && origin.elapsed().as_secs() < 30 => {}
                    Err(_) => break,
                }
            }
            let st = lcm.stats();
            let rejected: Vec<String> = st
                .rejected
                .iter()
                .filter(|(_, c)| *c > 0)
                .map(|(r, c)| format!("{r}={c}"))
                .collect();
            writeln!(
                out,
                "sink count {n} bytes {bytes} first_ns {first} last_ns {last} max_seq {max_seq} \
                 dropped {} rejected {}",
                sub.dropped(),
                if rejected.is_empty() {
                    "-".to_string()
                } else {
                    rejected.join(",")
                }
            )?;
        }
        PeerMode::Flood { size, n } => {
            let mut buf = payload(size);
            let t0 = Instant::now();
            let mut errors = 0u64;
            for i in 0..n as u64 {
                buf[..8].copy_from_slice(&(i + 1).to_le_bytes());
                if lcm.publish_raw(BENCH_PING.name(), &buf).is_err() {
                    errors += 1;
                }
            }
            let elapsed = t0.elapsed().as_nanos();
            // Our own receive socket hears our own multicast (liblcm opens none until the first
            // subscribe): count what it took in, to make that cost visible.
            std::thread::sleep(Duration::from_millis(200));
            writeln!(
                out,
                "flood sent {n} errors {errors} elapsed_ns {elapsed} self_received {}",
                lcm.stats().received
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Driver

#[derive(Clone, Copy, PartialEq, Eq)]
enum Impl {
    Rust,
    C,
}

impl Impl {
    fn name(self) -> &'static str {
        match self {
            Impl::Rust => "rust",
            Impl::C => "c",
        }
    }
}

struct Peers {
    rust: PathBuf,
    c: PathBuf,
}

impl Peers {
    fn command(&self, which: Impl, url: &str, args: &[String]) -> Command {
        let mut c = match which {
            Impl::Rust => {
                let mut c = Command::new(&self.rust);
                c.args(["bench", "lcm-peer", url]);
                c
            }
            Impl::C => {
                let mut c = Command::new(&self.c);
                c.arg(url);
                c
            }
        };
        c.args(args).stdin(Stdio::null()).stderr(Stdio::inherit());
        c
    }
}

/// A background peer (echo or sink) that printed "ready".
struct Background {
    child: Child,
    lines: std::io::Lines<BufReader<std::process::ChildStdout>>,
}

impl Background {
    fn start(mut cmd: Command) -> anyhow::Result<Background> {
        let mut child = cmd
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {cmd:?}"))?;
        let stdout = child.stdout.take().context("peer stdout")?;
        let mut lines = BufReader::new(stdout).lines();
        match lines.next() {
            Some(Ok(l)) if l.trim() == "ready" => {}
            other => {
                let _ = child.kill();
                let _ = child.wait();
                bail!("peer {cmd:?} did not start: {other:?}");
            }
        }
        Ok(Background { child, lines })
    }

    /// Wait for exit and return the remaining output.
    fn finish(mut self) -> anyhow::Result<Vec<String>> {
        let out: Vec<String> = self.lines.by_ref().map_while(Result::ok).collect();
        let st = self.child.wait()?;
        if !st.success() {
            bail!("peer exited with {st}");
        }
        Ok(out)
    }

    fn stop(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn run_to_end(mut cmd: Command) -> anyhow::Result<String> {
    let out = cmd
        .stdout(Stdio::piped())
        .output()
        .with_context(|| format!("running {cmd:?}"))?;
    if !out.status.success() {
        bail!("{cmd:?} exited with {}", out.status);
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Value after `key` in a line of `key value` pairs.
fn field<T: std::str::FromStr>(line: &str, key: &str) -> anyhow::Result<T> {
    let mut it = line.split_whitespace();
    while let Some(k) = it.next() {
        if k == key {
            if let Some(v) = it.next().and_then(|v| v.parse().ok()) {
                return Ok(v);
            }
        }
    }
    bail!("no '{key}' in peer output line '{line}'")
}

fn field_str<'a>(line: &'a str, key: &str) -> &'a str {
    let mut it = line.split_whitespace();
    while let Some(k) = it.next() {
        if k == key {
            return it.next().unwrap_or("-");
        }
    }
    "-"
}

#[derive(Clone, Default)]
struct Latency {
    /// One-way (RTT/2) percentiles, microseconds.
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    lost: usize,
    samples: usize,
}

#[derive(Clone, Default)]
struct Throughput {
    sent: u64,
    received: u64,
    msgs_per_s: f64,
    mb_per_s: f64,
    send_msgs_per_s: f64,
    loss_pct: f64,
    /// Dropped at the subscription queue (Rust only; liblcm does not expose it).
    queue_dropped: i64,
    /// Messages the flooding process received from its own publishing (-1: not reported).
    self_received: i64,
    rejected: String,
}

pub(super) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    percentile(&v, 0.5)
}

struct Ctx {
    peers: Peers,
    args: LcmArgs,
    next_port: u16,
}

impl Ctx {
    fn url(&mut self) -> String {
        let p = self.next_port;
        self.next_port = self.next_port.wrapping_add(1).max(1024);
        format!(
            "udpm://{}:{p}?ttl=0&recv_buf_size={}",
            self.args.group, self.args.recv_buf_size
        )
    }

    fn latency(&mut self, which: Impl, size: usize, n: usize) -> anyhow::Result<Latency> {
        let url = self.url();
        let cap = self.args.capacity.to_string();
        let echo = Background::start(self.peers.command(
            which,
            &url,
            &["echo".into(), "5".into(), cap],
        ))?;
        let warmup = (n / 20).clamp(5, 50);
        let out = run_to_end(self.peers.command(
            which,
            &url,
            &["ping".into(), size.to_string(), (n + warmup).to_string()],
        ));
        echo.stop();
        let out = out?;
        let mut rtts = Vec::new();
        let mut lost = 0;
        for l in out.lines().skip(warmup) {
            if l.starts_with("lost") {
                lost += 1;
            } else {
                rtts.push(field::<f64>(l, "rtt_ns")? / 2.0 / 1000.0);
            }
        }
        rtts.sort_by(f64::total_cmp);
        Ok(Latency {
            p50_us: percentile(&rtts, 0.5),
            p99_us: percentile(&rtts, 0.99),
            max_us: rtts.last().copied().unwrap_or(f64::NAN),
            lost,
            samples: rtts.len(),
        })
    }

    fn throughput(&mut self, which: Impl, size: usize, n: usize) -> anyhow::Result<Throughput> {
        let url = self.url();
        let sink = Background::start(self.peers.command(
            which,
            &url,
            &[
                "sink".into(),
                n.to_string(),
                "1000".into(),
                self.args.capacity.to_string(),
            ],
        ))?;
        let flood = run_to_end(self.peers.command(
            which,
            &url,
            &["flood".into(), size.to_string(), n.to_string()],
        ));
        let flood = match flood {
            Ok(f) => f,
            Err(e) => {
                sink.stop();
                return Err(e);
            }
        };
        let sink_out = sink.finish()?;
        let sl = sink_out
            .iter()
            .find(|l| l.starts_with("sink"))
            .context("no sink summary")?;
        let fl = flood
            .lines()
            .find(|l| l.starts_with("flood"))
            .context("no flood summary")?;
        let sent: u64 = field(fl, "sent")?;
        let send_ns: f64 = field(fl, "elapsed_ns")?;
        let received: u64 = field(sl, "count")?;
        let bytes: f64 = field(sl, "bytes")?;
        let span_ns = field::<f64>(sl, "last_ns")? - field::<f64>(sl, "first_ns")?;
        let (msgs_per_s, mb_per_s) = if received > 1 && span_ns > 0.0 {
            let per = (received - 1) as f64 / received as f64;
            (
                (received - 1) as f64 / (span_ns / 1e9),
                bytes * per / (span_ns / 1e9) / 1e6,
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        Ok(Throughput {
            sent,
            received,
            msgs_per_s,
            mb_per_s,
            send_msgs_per_s: sent as f64 / (send_ns / 1e9),
            loss_pct: 100.0 * (1.0 - received as f64 / sent.max(1) as f64),
            queue_dropped: field(sl, "dropped").unwrap_or(-1),
            self_received: field(fl, "self_received").unwrap_or(-1),
            rejected: field_str(sl, "rejected").to_string(),
        })
    }
}

pub(super) fn repo_root() -> Option<PathBuf> {
    let mut d = std::env::current_dir().ok()?;
    loop {
        if d.join("tools/bench/lcm_peer.c").is_file() {
            return Some(d);
        }
        if !d.pop() {
            break;
        }
    }
    // The binary normally lives in <repo>/target/release; else the checkout it was built from.
    let mut d = std::env::current_exe().ok()?;
    while d.pop() {
        if d.join("tools/bench/lcm_peer.c").is_file() {
            return Some(d);
        }
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    built
        .join("tools/bench/lcm_peer.c")
        .is_file()
        .then_some(built)
}

fn site_packages(venv: &Path) -> Option<PathBuf> {
    let lib = venv.join("lib");
    std::fs::read_dir(&lib)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path().join("site-packages"))
        .find(|p| p.join("lib/liblcm.so").exists() && p.join("include/lcm/lcm.h").exists())
}

fn build_c_peer(args: &LcmArgs) -> anyhow::Result<PathBuf> {
    if let Some(p) = &args.c_peer {
        return Ok(p.clone());
    }
    let root = repo_root().context(
        "cannot find tools/bench/lcm_peer.c: run from the repository (or pass --c-peer)",
    )?;
    let venv = args.venv.clone().unwrap_or_else(|| root.join(".venv"));
    let sp = site_packages(&venv).with_context(|| {
        format!(
            "no liblcm in {}: create it with `python3 -m venv .venv && \
             .venv/bin/pip install -r tools/python/requirements-ci.txt` (or pass --venv)",
            venv.display()
        )
    })?;
    let sp = sp.canonicalize()?;
    let dir = std::env::temp_dir().join(format!("apprentice-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let exe = dir.join("lcm_peer");
    let st = Command::new("gcc")
        .arg("-O2")
        .arg("-o")
        .arg(&exe)
        .arg(root.join("tools/bench/lcm_peer.c"))
        .arg(format!("-I{}", sp.join("include").display()))
        .arg(format!("-L{}", sp.join("lib").display()))
        .arg(format!("-Wl,-rpath,{}", sp.join("lib").display()))
        .arg("-llcm")
        .status()
        .context("running gcc (needed to build the C liblcm peer)")?;
    if !st.success() {
        bail!("gcc failed building tools/bench/lcm_peer.c ({st})");
    }
    Ok(exe)
}

fn default_flood_count(size: usize) -> usize {
    (200_000_000 / size.max(1)).clamp(500, 100_000)
}

fn human_size(s: usize) -> String {
    if s >= 1_000_000 && s.is_multiple_of(1_000_000) {
        format!("{} MB", s / 1_000_000)
    } else if s >= 1000 && s.is_multiple_of(1000) {
        format!("{} KB", s / 1000)
    } else {
        format!("{s} B")
    }
}

struct SizeResult {
    size: usize,
    lat: [Latency; 2],
    thr: [Throughput; 2],
}

fn median_latency(v: &[Latency]) -> Latency {
    Latency {
        p50_us: median(v.iter().map(|l| l.p50_us).collect()),
        p99_us: median(v.iter().map(|l| l.p99_us).collect()),
        max_us: v.iter().map(|l| l.max_us).fold(f64::NAN, f64::max),
        lost: v.iter().map(|l| l.lost).sum(),
        samples: v.iter().map(|l| l.samples).sum(),
    }
}

fn median_throughput(v: &[Throughput]) -> Throughput {
    Throughput {
        sent: v.iter().map(|t| t.sent).sum(),
        received: v.iter().map(|t| t.received).sum(),
        msgs_per_s: median(v.iter().map(|t| t.msgs_per_s).collect()),
        mb_per_s: median(v.iter().map(|t| t.mb_per_s).collect()),
        send_msgs_per_s: median(v.iter().map(|t| t.send_msgs_per_s).collect()),
        loss_pct: median(v.iter().map(|t| t.loss_pct).collect()),
        queue_dropped: if v.iter().any(|t| t.queue_dropped < 0) {
            -1
        } else {
            v.iter().map(|t| t.queue_dropped).sum()
        },
        self_received: if v.iter().any(|t| t.self_received < 0) {
            -1
        } else {
            v.iter().map(|t| t.self_received).sum()
        },
        rejected: v
            .iter()
            .map(|t| t.rejected.as_str())
            .filter(|r| *r != "-")
            .collect::<Vec<_>>()
            .join(";"),
    }
}

pub fn run(mut args: LcmArgs) -> anyhow::Result<()> {
    args.load_before = loadavg();
    if !namespace_is_isolated() {
        let real: Vec<String> = apprentice_lcm::interfaces()
            .into_iter()
            .filter(|i| i != "lo")
            .collect();
        // A polite refusal, not a failure with a backtrace.
        eprintln!(
            "apprentice bench lcm: refusing to run LCM multicast here: this network namespace \
             has real interfaces ({}).\nRun it inside a private namespace that holds only lo:\n\
             \n    tools/netns-run target/release/apprentice bench lcm",
            real.join(", ")
        );
        std::process::exit(2);
    }
    if args.sizes.iter().any(|&s| s < 8) {
        bail!("--sizes: each size must be at least 8 bytes (the sequence number)");
    }
    let c = build_c_peer(&args)?;
    let rust = std::env::current_exe()?;
    let rounds = args.rounds.max(1);
    let sizes = args.sizes.clone();
    let mut ctx = Ctx {
        peers: Peers { rust, c },
        next_port: args.port,
        args,
    };
    let mut results = Vec::new();
    for &size in &sizes {
        let n = if size >= 1_000_000 {
            (ctx.args.count / 10).max(100)
        } else {
            ctx.args.count
        };
        let fc = ctx
            .args
            .flood_count
            .unwrap_or_else(|| default_flood_count(size));
        let mut lat: [Vec<Latency>; 2] = Default::default();
        let mut thr: [Vec<Throughput>; 2] = Default::default();
        for r in 0..rounds {
            // Alternate which implementation goes first, so neither always runs warm.
            let order = if r % 2 == 0 {
                [Impl::Rust, Impl::C]
            } else {
                [Impl::C, Impl::Rust]
            };
            for which in order {
                let i = (which == Impl::C) as usize;
                if !ctx.args.json {
                    eprint!(
                        "\r{:>6} round {}/{rounds}: {:<5}latency ...   ",
                        human_size(size),
                        r + 1,
                        which.name()
                    );
                }
                lat[i].push(ctx.latency(which, size, n)?);
                if !ctx.args.json {
                    eprint!(
                        "\r{:>6} round {}/{rounds}: {:<5}throughput ...",
                        human_size(size),
                        r + 1,
                        which.name()
                    );
                }
                thr[i].push(ctx.throughput(which, size, fc)?);
            }
        }
        results.push(SizeResult {
            size,
            lat: [median_latency(&lat[0]), median_latency(&lat[1])],
            thr: [median_throughput(&thr[0]), median_throughput(&thr[1])],
        });
    }
    if !ctx.args.json {
        eprintln!("\r{:60}\r", "");
    }
    if ctx.args.json {
        print_json(&results, &ctx.args, rounds);
    } else {
        print_table(&results, &ctx.args, rounds);
    }
    Ok(())
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "null".into()
    }
}

fn print_json(results: &[SizeResult], a: &LcmArgs, rounds: usize) {
    let mut parts = Vec::new();
    for r in results {
        let mut impls = Vec::new();
        for (i, which) in [Impl::Rust, Impl::C].into_iter().enumerate() {
            let (l, t) = (&r.lat[i], &r.thr[i]);
            impls.push(format!(
                "\"{}\":{{\"latency_p50_us\":{},\"latency_p99_us\":{},\"latency_max_us\":{},\
                 \"pings\":{},\"pings_lost\":{},\"sent\":{},\"received\":{},\"msgs_per_s\":{},\
                 \"mb_per_s\":{},\"send_msgs_per_s\":{},\"loss_pct\":{},\"queue_dropped\":{},\
                 \"self_received\":{},\"rejected\":\"{}\"}}",
                which.name(),
                num(l.p50_us),
                num(l.p99_us),
                num(l.max_us),
                l.samples,
                l.lost,
                t.sent,
                t.received,
                num(t.msgs_per_s),
                num(t.mb_per_s),
                num(t.send_msgs_per_s),
                num(t.loss_pct),
                if t.queue_dropped < 0 {
                    "null".to_string()
                } else {
                    t.queue_dropped.to_string()
                },
                t.self_received,
                t.rejected
            ));
        }
        let (rl, cl) = (&r.lat[0], &r.lat[1]);
        let (rt, ct) = (&r.thr[0], &r.thr[1]);
        parts.push(format!(
            "{{\"size\":{},{},\"ratio\":{{\"throughput\":{},\"p50\":{},\"p99\":{}}}}}",
            r.size,
            impls.join(","),
            num(rt.msgs_per_s / ct.msgs_per_s),
            num(rl.p50_us / cl.p50_us),
            num(rl.p99_us / cl.p99_us)
        ));
    }
    println!(
        "{{\"rounds\":{rounds},\"recv_buf_size\":{},\"capacity\":{},\"results\":[{}]}}",
        a.recv_buf_size,
        a.capacity,
        parts.join(",")
    );
}

fn print_table(results: &[SizeResult], a: &LcmArgs, rounds: usize) {
    println!(
        "LCM udpm benchmark, Rust (apprentice-lcm) vs C (liblcm 1.5.3); median of {rounds} \
         round(s); recv_buf_size={} capacity={}",
        a.recv_buf_size, a.capacity
    );
    println!(
        "load average before/after: {} / {} on {} cpu(s)",
        a.load_before,
        loadavg(),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!("latency = round trip / 2 (ping <-> echo, same implementation both ends)");
    println!("throughput = messages received by the sink / (last - first arrival), flood as fast as possible");
    println!();
    println!(
        "{:>6}  {:<4}  {:>9}  {:>9}  {:>9}  {:>5}  {:>11}  {:>9}  {:>11}  {:>6}  {:>7}",
        "size",
        "impl",
        "p50 us",
        "p99 us",
        "max us",
        "lost",
        "recv msg/s",
        "recv MB/s",
        "sent msg/s",
        "loss%",
        "qdrop"
    );
    for r in results {
        for (i, which) in [Impl::Rust, Impl::C].into_iter().enumerate() {
            let (l, t) = (&r.lat[i], &r.thr[i]);
            println!(
                "{:>6}  {:<4}  {:>9.1}  {:>9.1}  {:>9.1}  {:>5}  {:>11.0}  {:>9.1}  {:>11.0}  {:>6.1}  {:>7}",
                human_size(r.size),
                which.name(),
                l.p50_us,
                l.p99_us,
                l.max_us,
                l.lost,
                t.msgs_per_s,
                t.mb_per_s,
                t.send_msgs_per_s,
                t.loss_pct,
                if t.queue_dropped < 0 {
                    "n/a".to_string()
                } else {
                    t.queue_dropped.to_string()
                }
            );
        }
    }
    println!();
    println!(
        "{:>6}  {:>16}  {:>12}  {:>12}  {:>8}",
        "size", "throughput R/C", "p50 R/C", "p99 R/C", "goal"
    );
    for r in results {
        let thr = r.thr[0].msgs_per_s / r.thr[1].msgs_per_s;
        let p50 = r.lat[0].p50_us / r.lat[1].p50_us;
        let p99 = r.lat[0].p99_us / r.lat[1].p99_us;
        let goal = match (thr >= 1.0, p99 <= 1.0) {
            (true, true) => "met",
            (false, true) => "thr<C",
            (true, false) => "p99>C",
            (false, false) => "both",
        };
        println!(
            "{:>6}  {:>16.2}  {:>12.2}  {:>12.2}  {:>8}",
            human_size(r.size),
            thr,
            p50,
            p99,
            goal
        );
    }
    for r in results {
        if !r.thr[0].rejected.is_empty() {
            println!(
                "note: {} rust sink rejected datagrams: {}",
                human_size(r.size),
                r.thr[0].rejected
            );
        }
        if r.thr[0].self_received > 0 {
            println!(
                "note: {} the rust flood process also received and reassembled {} of its own \
                 messages (its udpm receive socket is open without any subscription)",
                human_size(r.size),
                r.thr[0].self_received
            );
        }
        for (i, which) in [Impl::Rust, Impl::C].into_iter().enumerate() {
            if r.thr[i].loss_pct > 0.0 {
                println!(
                    "note: {} {} sink lost {:.1}% of flooded messages ({} of {} sent over {rounds} round(s))",
                    human_size(r.size),
                    which.name(),
                    r.thr[i].loss_pct,
                    r.thr[i].sent - r.thr[i].received,
                    r.thr[i].sent
                );
            }
        }
    }
}
