//! `apprentice replay`: `info` (what an MCAP log holds), `play` (republish it on LCM with the
//! original timing) and `replan` (solve every logged plan request again in-process with the
//! logged robot, compare with the logged answer).

use apprentice_lcm::Lcm;
use apprentice_logger::replay::{self, anchored, PlayOptions, WallPacer};
use clap::Subcommand;
use std::io::BufRead;
use std::path::PathBuf;

mod replan;
pub mod ticks;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: ReplayCommand,
}

#[derive(Subcommand)]
enum ReplayCommand {
    /// Channels, message counts, time span, schemas, attachments and metadata of a log.
    Info {
        log: PathBuf,
        /// Accept a truncated tail (a killed logger's file) with a warning.
        #[arg(long)]
        allow_truncated: bool,
    },
    /// Republish a log's LCM messages with their original timing (scaled by --rate).
    Play {
        log: PathBuf,
        /// LCM URL (default: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0).
        #[arg(long)]
        url: Option<String>,
        /// Speed factor: 2 = twice as fast.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Start again at the end, until interrupted.
        #[arg(long = "loop")]
        loop_forever: bool,
        /// Only channels matching this regex (anchored, as LCM subscriptions).
        #[arg(long)]
        channels: Option<String>,
        /// Leave out channels matching this regex (anchored).
        #[arg(long)]
        exclude: Option<String>,
        /// Skip the first S seconds of the log.
        #[arg(long, default_value_t = 0.0)]
        start_offset: f64,
        /// Wait for Enter on stdin before publishing.
        #[arg(long)]
        paused: bool,
        /// Stream the readable prefix of a truncated file instead of failing. Without it the
        /// whole file is read and checked before anything is published.
        #[arg(long)]
        allow_truncated: bool,
        /// Step over damaged chunks using the file's chunk index (they are counted and their
        /// offsets printed) instead of stopping at the first.
        #[arg(long)]
        skip_damaged: bool,
    },
    /// The reactive executor's controller ticks (CONTROL_TICK) per plan: ticks logged and held
    /// for a missed deadline, the logged rate, every soft constraint's largest residual (and
    /// its tick), how often each hard row was active, the largest force, solve and tick times.
    Ticks {
        log: PathBuf,
        /// Only this plan.
        #[arg(long)]
        plan: Option<String>,
        /// One JSON document instead of lines.
        #[arg(long)]
        json: bool,
    },
    /// Write each logged plan request as DIR/<request id>.json (a `PlanRequest`, for
    /// `apprentice plan --robot R --request FILE`), listing the logged answer beside it.
    Requests {
        log: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// Only requests whose id contains this text.
        #[arg(long)]
        id: Option<String>,
    },
    /// Solve each logged plan request again (robot from the log's attachment) and compare with
    /// the logged plan: status, knots, joint values within --tolerance. Exits non-zero on any
    /// regression.
    Replan {
        log: PathBuf,
        /// Largest accepted joint-value difference (rad or m) and knot-time difference (s).
        #[arg(long, default_value_t = 1e-4)]
        tolerance: f64,
        /// Write an MCAP with the requests, the logged plans (PLAN) and the new ones
        /// (PLAN_REPLAN) for inspection.
        #[arg(long)]
        diff: Option<PathBuf>,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        ReplayCommand::Info {
            log,
            allow_truncated,
        } => info(&log, allow_truncated),
        ReplayCommand::Ticks { log, plan, json } => {
            let mut plans = ticks::summarize(&log)?;
            if let Some(id) = &plan {
                plans.retain(|p| &p.plan_id == id);
                if plans.is_empty() {
                    anyhow::bail!("{}: no CONTROL_TICK messages of plan '{id}'", log.display());
                }
            }
            if json {
                let v: Vec<serde_json::Value> = plans.iter().map(|p| p.to_json()).collect();
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                for line in ticks::lines(&plans) {
                    println!("{line}");
                }
            }
            Ok(())
        }
        ReplayCommand::Requests { log, out, id } => {
            let n =
                replan::dump_requests(&log, &out, id.as_deref(), &mut |line| println!("{line}"))?;
            println!("{n} request(s) written to {}", out.display());
            Ok(())
        }
        ReplayCommand::Replan {
            log,
            tolerance,
            diff,
        } => {
            let r = replan::replan(&log, tolerance, diff.as_deref())?;
            for line in &r.lines {
                println!("{line}");
            }
            println!("{} passed, {} failed", r.passed, r.failed);
            if r.failed > 0 {
                anyhow::bail!("{} of {} plan(s) regressed", r.failed, r.passed + r.failed);
            }
            Ok(())
        }
        ReplayCommand::Play {
            log,
            url,
            rate,
            loop_forever,
            channels,
            exclude,
            start_offset,
            paused,
            allow_truncated,
            skip_damaged,
        } => {
            let opts = PlayOptions {
                rate,
                loop_forever,
                channels: channels.map(|c| anchored("channels", &c)).transpose()?,
                exclude: exclude.map(|c| anchored("exclude", &c)).transpose()?,
                start_offset_s: start_offset,
                allow_truncated,
                skip_damaged,
            };
            let lcm = Lcm::new_or_env(url.as_deref())?;
            if paused {
                eprintln!("paused: press Enter to start");
                let mut line = String::new();
                std::io::stdin().lock().read_line(&mut line)?;
            }
            let shutdown = apprentice_service::Shutdown::install()?;
            let mut publish = |ch: &str, data: &[u8]| -> Result<(), String> {
                lcm.publish_raw(ch, data).map_err(|e| e.to_string())
            };
            let s = replay::play(&log, &opts, &mut publish, &mut WallPacer::start(), &|| {
                !shutdown.requested()
            })?;
            println!(
                "published {} messages ({} not selected) in {} pass(es){}{}",
                s.published,
                s.filtered_out,
                s.passes,
                s.truncated_at
                    .map_or_else(String::new, |o| format!("; file truncated at offset {o}")),
                if s.damaged_offsets.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; skipped {} damaged chunk(s), damaged records at offsets {}",
                        s.damaged_chunks,
                        s.damaged_offsets
                            .iter()
                            .map(|o| o.to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                }
            );
            Ok(())
        }
    }
}

fn secs(ns: u64) -> f64 {
    ns as f64 / 1e9
}

fn info(log: &std::path::Path, allow_truncated: bool) -> anyhow::Result<()> {
    let i = replay::info(log)?;
    println!("file:      {}", log.display());
    println!("profile:   {}  library: {}", i.profile, i.library);
    println!("messages:  {}", i.messages);
    if let (Some(s), Some(e)) = (i.start_ns, i.end_ns) {
        println!(
            "start:     {:.6} s\nend:       {:.6} s\nduration:  {:.3} s",
            secs(s),
            secs(e),
            secs(e - s)
        );
    }
    println!("channels:");
    for c in &i.channels {
        let span = match (c.first_ns, c.last_ns) {
            (Some(a), Some(b)) if c.messages > 1 && b > a => {
                format!("{:8.2} Hz", (c.messages - 1) as f64 / secs(b - a))
            }
            _ => format!("{:>11}", "-"),
        };
        let schema = if c.schema.is_empty() {
            format!(
                "(no schema, fingerprint {})",
                c.metadata
                    .get("lcm.fingerprint")
                    .map_or("?", |s| s.as_str())
            )
        } else {
            c.schema.clone()
        };
        println!(
            "  ({:>3}) {:<28} {:>8} msgs {} {:>12} B  [{}] {}",
            c.id, c.topic, c.messages, span, c.bytes, c.message_encoding, schema
        );
    }
    println!("schemas:   {}", i.schemas.len());
    for (id, name, enc, size) in &i.schemas {
        println!("  ({id:>3}) {name} [{enc}] {size} B");
    }
    println!("attachments: {}", i.attachments.len());
    for (name, media, size) in &i.attachments {
        println!("  {name} [{media}] {size} B");
    }
    println!("metadata:  {}", i.metadata.len());
    for (name, kv) in &i.metadata {
        println!("  {name}:");
        for (k, v) in kv {
            println!("    {k} = {v}");
        }
    }
    match i.error {
        None => Ok(()),
        Some(e) if allow_truncated && e.is_truncation() => {
            eprintln!("warning: {e}");
            Ok(())
        }
        Some(e) => Err(e.into()),
    }
}
