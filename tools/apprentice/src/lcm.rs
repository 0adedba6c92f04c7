//! `apprentice lcm ...`
use clap::Subcommand;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: LcmCommand,
}

#[derive(Subcommand)]
enum LcmCommand {
    /// Print one line per type: `package.type 0x<16 hex digits>`.
    Fingerprints { files: Vec<std::path::PathBuf> },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        LcmCommand::Fingerprints { files } => {
            let _ = files;
            Ok(())
        }
    }
}
