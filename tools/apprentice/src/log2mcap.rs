//! `apprentice log2mcap IN.lcmlog OUT.mcap`: an LCM event log (lcm-logger) to MCAP in the
//! logger's layout, every event byte for byte with its timestamp. Skipped corrupt bytes and a
//! torn last event are warnings naming their offsets; an input without one whole event is an
//! error, and OUT appears only when the conversion succeeded.

use apprentice_logger::schema::Catalog;
use apprentice_logger::session::Session;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    /// LCM event log (as written by lcm-logger).
    input: PathBuf,
    /// MCAP file to write (replaced only when the conversion succeeds).
    output: PathBuf,
    /// Robot whose TOML and URDF are attached.
    #[arg(long)]
    robot: Option<String>,
    /// Scene file attached.
    #[arg(long)]
    scene: Option<String>,
}

/// Warnings printed for the first skipped regions (all are counted).
const SHOWN_REGIONS: usize = 10;

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut session = Session::new(0, format!("lcmlog {}", args.input.display()));
    if let Some(r) = &args.robot {
        session = session.with_robot(r)?;
    }
    if let Some(s) = &args.scene {
        session = session.with_scene(s)?;
    }
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
    let s = apprentice_logger::log2mcap::convert(&args.input, &args.output, catalog, session)?;
    let input = args.input.display();
    for (offset, len) in s.skipped_regions.iter().take(SHOWN_REGIONS) {
        eprintln!("warning: {input}: skipped {len} corrupt bytes at offset {offset}");
    }
    let shown: u64 = s
        .skipped_regions
        .iter()
        .take(SHOWN_REGIONS)
        .map(|r| r.1)
        .sum();
    if s.skipped_bytes > shown {
        eprintln!(
            "warning: {input}: skipped {} more corrupt bytes after those",
            s.skipped_bytes - shown
        );
    }
    if let Some(at) = s.truncated_at {
        eprintln!(
            "warning: {input}: the last event, at offset {at}, is cut short and is not included"
        );
    }
    println!(
        "{} events ({} payload bytes) -> {}{}{}",
        s.events,
        s.payload_bytes,
        args.output.display(),
        if s.skipped_bytes > 0 {
            format!("; skipped {} corrupt bytes", s.skipped_bytes)
        } else {
            String::new()
        },
        if s.truncated {
            "; the last event was torn and is not included"
        } else {
            ""
        }
    );
    Ok(())
}
