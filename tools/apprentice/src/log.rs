//! `apprentice log foxglove IN.mcap OUT.mcap`: a log with Foxglove's well-known channels added
//! (see `apprentice_logger::foxglove`); `apprentice log recover IN.mcap OUT.mcap`: a log cut
//! short by a killed logger rewritten as a complete MCAP (see `apprentice_logger::recover`).

use apprentice_logger::foxglove::{add_to_log, FoxgloveOptions};
use apprentice_logger::schema::Catalog;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: LogCommand,
}

#[derive(clap::Subcommand)]
enum LogCommand {
    /// Copy IN to OUT adding, in Foxglove's JSON schemas, the robot's link transforms (/tf),
    /// the perceived objects and the simulated scene (/scene/...), plans (/plan), camera images
    /// and calibration (/camera/...) and plan / approval / executor events (/log).
    Foxglove {
        input: PathBuf,
        /// Written only when the whole conversion succeeds.
        output: PathBuf,
        /// Transforms from robot states at most this often (Hz; 0 = every state).
        #[arg(long, default_value_t = 20.0)]
        tf_hz: f64,
        /// Camera images at most this often (Hz; 0 = every image).
        #[arg(long, default_value_t = 5.0)]
        image_hz: f64,
    },
    /// Rewrite a log cut short (a killed logger: no summary or footer, maybe a torn last
    /// chunk) as a complete MCAP holding every intact record, which ordinary readers open.
    Recover {
        input: PathBuf,
        /// Written only when the recovery succeeds; must not be IN.
        output: PathBuf,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        LogCommand::Foxglove {
            input,
            output,
            tf_hz,
            image_hz,
        } => {
            let opts = FoxgloveOptions::from_rates(tf_hz, image_hz).map_err(anyhow::Error::msg)?;
            let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
            let s = add_to_log(&input, &output, catalog, &opts)?;
            println!(
                "{} LCM messages and {} attachments copied, {} Foxglove messages added -> {}{}",
                s.messages,
                s.attachments,
                s.foxglove_messages,
                output.display(),
                if s.not_converted > 0 {
                    format!(
                        "; {} messages could not be drawn (the last: {})",
                        s.not_converted,
                        s.last_reason.as_deref().unwrap_or("?")
                    )
                } else {
                    String::new()
                }
            );
            Ok(())
        }
        LogCommand::Recover { input, output } => {
            let s = apprentice_logger::recover::recover(&input, &output)?;
            println!(
                "recovered {} messages on {} channels ({} schemas, {} attachments, {} metadata) -> {}; {}",
                s.messages,
                s.channels,
                s.schemas,
                s.attachments,
                s.metadata,
                output.display(),
                match s.cut_at {
                    Some(at) => format!(
                        "{} bytes dropped at the torn tail (from offset {at} of {})",
                        s.dropped_bytes, s.input_bytes
                    ),
                    None => "the input was complete, 0 bytes dropped".to_string(),
                }
            );
            Ok(())
        }
    }
}
