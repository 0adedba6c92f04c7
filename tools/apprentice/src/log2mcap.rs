//! `apprentice log2mcap IN.lcmlog OUT.mcap`: an LCM event log (lcm-logger) to MCAP in the
//! logger's layout, every event byte for byte with its timestamp.

use anyhow::Context;
use apprentice_logger::schema::Catalog;
use apprentice_logger::session::Session;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    /// LCM event log (as written by lcm-logger).
    input: PathBuf,
    /// MCAP file to write (overwritten).
    output: PathBuf,
    /// Robot whose TOML and URDF are attached.
    #[arg(long)]
    robot: Option<String>,
    /// Scene file attached.
    #[arg(long)]
    scene: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut session = Session::new(0, format!("lcmlog {}", args.input.display()));
    if let Some(r) = &args.robot {
        session = session.with_robot(r)?;
    }
    if let Some(s) = &args.scene {
        session = session.with_scene(s)?;
    }
    let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
    let s = apprentice_logger::log2mcap::convert(&args.input, &args.output, catalog, session)
        .with_context(|| format!("{} -> {}", args.input.display(), args.output.display()))?;
    if s.events == 0 && s.skipped_bytes > 0 {
        anyhow::bail!(
            "{} is not an LCM event log: no sync word in {} bytes",
            args.input.display(),
            s.skipped_bytes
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
