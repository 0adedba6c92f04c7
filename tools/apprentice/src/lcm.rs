//! `apprentice lcm ...`: code generation, fingerprints, spy and publish.
use anyhow::{bail, Context};
use apprentice_lcm::{registry, Lcm, RecvError};
use apprentice_lcmgen::Schema;
use apprentice_lcmtypes::TYPES;
use clap::Subcommand;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: LcmCommand,
}

#[derive(Subcommand)]
enum LcmCommand {
    /// Generate Rust from .lcm files (one module per package, plus mod.rs with a type registry).
    Gen {
        /// Output directory (created if missing).
        #[arg(long, default_value = "lcmgen_out")]
        out: PathBuf,
        /// Path of the runtime crate in the generated `use` lines.
        #[arg(long, default_value = "apprentice_lcm")]
        runtime: String,
        /// Check only: exit non-zero if any generated file differs from what is on disk.
        #[arg(long)]
        check: bool,
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Print one line per type: `package.type 0x<16 hex digits>`.
    Fingerprints {
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Watch the bus: per-channel rate and bandwidth, or every message decoded as JSON.
    Spy {
        /// Bus URL (default: $LCM_DEFAULT_URL or udpm://239.255.76.67:7667?ttl=0).
        #[arg(long)]
        url: Option<String>,
        /// Only channels whose whole name matches this regex.
        #[arg(long, default_value = ".*")]
        channels: String,
        /// Exit after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Exit after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// One JSON object per message (decoded when the type is known) instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Publish one message of a known type, given as JSON (omitted fields take their defaults).
    Pub {
        #[arg(long)]
        url: Option<String>,
        channel: String,
        /// `package.type`, or the short type name when unambiguous.
        #[arg(name = "TYPE")]
        type_name: String,
        json: String,
    },
    /// List every type this build knows, with its fingerprint.
    Types,
}

struct ChannelStats {
    type_name: String,
    count: u64,
    bytes: u64,
    window: std::collections::VecDeque<(Instant, usize)>,
}

fn spy(
    url: &Option<String>,
    channels: &str,
    count: Option<u64>,
    duration: Option<f64>,
    json: bool,
) -> anyhow::Result<()> {
    let lcm = Lcm::new_or_env(url.as_deref())?;
    let sub = lcm.subscribe_raw(channels, 10_000)?;
    let start = Instant::now();
    let end = duration.map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let mut stats: BTreeMap<String, ChannelStats> = BTreeMap::new();
    let mut seen = 0u64;
    let mut last_print = Instant::now();
    let stdout = std::io::stdout();
    loop {
        if count.is_some_and(|c| seen >= c) || end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        let m = match sub.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => m,
            Err(RecvError::Timeout) => {
                if !json && last_print.elapsed() >= Duration::from_secs(1) {
                    print_table(&stats);
                    last_print = Instant::now();
                }
                continue;
            }
            Err(RecvError::Closed) => break,
        };
        seen += 1;
        let info = registry::by_payload(TYPES, &m.data);
        if json {
            let mut line = serde_json::json!({
                "channel": m.channel,
                "utime": m.recv_utime,
                "size": m.data.len(),
            });
            match info {
                Some(t) => {
                    line["type"] = t.name.into();
                    match (t.decode_json)(&m.data) {
                        Ok(v) => line["msg"] = v,
                        Err(e) => line["error"] = e.to_string().into(),
                    }
                }
                None => {
                    let fp = m
                        .data
                        .get(..8)
                        .map(|b| u64::from_be_bytes(b.try_into().unwrap_or([0; 8])));
                    line["fingerprint"] = fp.map(|f| format!("{f:#018x}")).into();
                }
            }
            let mut out = stdout.lock();
            writeln!(out, "{line}")?;
            out.flush()?;
        } else {
            let e = stats
                .entry(m.channel.clone())
                .or_insert_with(|| ChannelStats {
                    type_name: info.map_or_else(|| "?".to_string(), |t| t.name.to_string()),
                    count: 0,
                    bytes: 0,
                    window: Default::default(),
                });
            e.count += 1;
            e.bytes += m.data.len() as u64;
            e.window.push_back((Instant::now(), m.data.len()));
            if last_print.elapsed() >= Duration::from_secs(1) {
                print_table(&stats);
                last_print = Instant::now();
            }
        }
    }
    if !json {
        print_table(&stats);
    }
    Ok(())
}

fn print_table(stats: &BTreeMap<String, ChannelStats>) {
    let now = Instant::now();
    println!(
        "{:<32} {:<28} {:>8} {:>9} {:>11}",
        "channel", "type", "count", "Hz", "kB/s"
    );
    for (ch, s) in stats {
        let recent: Vec<&(Instant, usize)> = s
            .window
            .iter()
            .filter(|(t, _)| now.duration_since(*t) <= Duration::from_secs(2))
            .collect();
        let hz = recent.len() as f64 / 2.0;
        let kbs = recent.iter().map(|(_, n)| *n).sum::<usize>() as f64 / 2.0 / 1000.0;
        println!(
            "{ch:<32} {:<28} {:>8} {hz:>9.1} {kbs:>11.1}",
            s.type_name, s.count
        );
    }
    println!();
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        LcmCommand::Gen {
            out,
            runtime,
            check,
            files,
        } => {
            let changed = apprentice_lcmgen::generate_to_dir(&files, &out, &runtime, check)?;
            if check && !changed.is_empty() {
                let names: Vec<String> = changed.iter().map(|p| p.display().to_string()).collect();
                bail!(
                    "generated code is out of date (run tools/regen-lcmtypes.sh): {}",
                    names.join(", ")
                );
            }
            for p in changed {
                eprintln!("wrote {}", p.display());
            }
            Ok(())
        }
        LcmCommand::Spy {
            url,
            channels,
            count,
            duration,
            json,
        } => spy(&url, &channels, count, duration, json),
        LcmCommand::Pub {
            url,
            channel,
            type_name,
            json,
        } => {
            let t = registry::by_name(TYPES, &type_name).with_context(|| {
                format!("unknown type '{type_name}' (see `apprentice lcm types`)")
            })?;
            let v: serde_json::Value =
                serde_json::from_str(&json).context("message is not valid JSON")?;
            let bytes = (t.encode_json)(v)?;
            Lcm::new_or_env(url.as_deref())?.publish_raw(&channel, &bytes)?;
            eprintln!("published {} ({} bytes) on {channel}", t.name, bytes.len());
            Ok(())
        }
        LcmCommand::Types => {
            for t in TYPES {
                println!("{} {:#018x}", t.name, t.fingerprint);
            }
            Ok(())
        }
        LcmCommand::Fingerprints { files } => {
            let schema = Schema::from_paths(&files)?;
            for (name, fp) in schema.fingerprints() {
                println!("{name} {fp:#018x}");
            }
            Ok(())
        }
    }
}
