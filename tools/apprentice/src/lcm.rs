//! `apprentice lcm ...`: code generation, fingerprints, spy and publish.
use anyhow::{bail, Context};
use apprentice_lcm::{registry, Lcm};
use apprentice_lcmgen::Schema;
use apprentice_lcmtypes::TYPES;
use clap::Subcommand;
use std::io::Read;
use std::path::PathBuf;

mod spy;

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
    /// Watch the bus: a per-channel table (latest type, count, rate, bandwidth, senders) with
    /// the rejected-datagram counters, every message as JSON, or one channel followed.
    Spy {
        /// Bus URL (default: $LCM_DEFAULT_URL or udpm://239.255.76.67:7667?ttl=0).
        #[arg(long)]
        url: Option<String>,
        /// Only channels whose whole name matches this regex.
        #[arg(long, default_value = ".*", conflicts_with = "channel")]
        channels: String,
        /// Only this channel (its exact name, not a regex).
        #[arg(long)]
        channel: Option<String>,
        /// With --channel: pretty-print every message of the channel, decoded, as it arrives.
        #[arg(long, requires = "channel", conflicts_with = "json")]
        follow: bool,
        /// Exit after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Exit after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// One JSON object per message (decoded when the type is known) instead of the table,
        /// and once a second (and at the end) a `{"stats": ...}` line with the bus counters.
        #[arg(long)]
        json: bool,
        /// At the end, print the bus's counters (received, rejected per reason) on stderr.
        #[arg(long)]
        stats: bool,
        /// Add a histogram of inter-arrival times per channel to the table.
        #[arg(long)]
        jitter: bool,
    },
    /// Publish one message of a known type, given as JSON (omitted fields take their defaults;
    /// non-finite floats as "NaN", "Infinity", "-Infinity").
    Pub {
        #[arg(long)]
        url: Option<String>,
        channel: String,
        /// `package.type`, or the short type name when unambiguous.
        #[arg(name = "TYPE")]
        type_name: String,
        /// The message: JSON text, `@FILE` to read it from a file, or `-` for standard input.
        json: String,
    },
    /// List every type this build knows, with its fingerprint.
    Types,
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
            channel,
            follow,
            count,
            duration,
            json,
            stats,
            jitter,
        } => spy::spy(&spy::SpyOptions {
            url,
            channels: channel.as_deref().map_or(channels, regex::escape),
            count,
            duration,
            json,
            stats,
            follow,
            jitter,
        }),
        LcmCommand::Pub {
            url,
            channel,
            type_name,
            json,
        } => {
            let t = registry::by_name(TYPES, &type_name).with_context(|| {
                format!("unknown type '{type_name}' (see `apprentice lcm types`)")
            })?;
            let text = message_text(&json)?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("the message is not valid JSON ({e})"))?;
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

/// The JSON of `lcm pub`: the argument itself, `@FILE`'s contents, or standard input for `-`
/// (no argument-length limit for big messages).
fn message_text(arg: &str) -> anyhow::Result<String> {
    if arg == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .context("cannot read the message from standard input")?;
        Ok(s)
    } else if let Some(path) = arg.strip_prefix('@') {
        std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the message from {path}"))
    } else {
        Ok(arg.to_string())
    }
}
