//! `apprentice-schemas --out DIR [--check]`: write the JSON Schema of every JSON payload carried
//! inside LCM messages (`apprentice_contract::schema::PAYLOADS`); with `--check`, write nothing
//! and exit 1 when a file is missing or differs (the drift check of `tools/regen-lcmtypes.sh`).

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut out: Option<PathBuf> = None;
    let mut check = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = args.next().map(PathBuf::from),
            "--check" => check = true,
            other => {
                eprintln!("error: unknown argument `{other}` (usage: apprentice-schemas --out DIR [--check])");
                return ExitCode::from(2);
            }
        }
    }
    let Some(dir) = out else {
        eprintln!("error: --out DIR is required (usage: apprentice-schemas --out DIR [--check])");
        return ExitCode::from(2);
    };
    match apprentice_contract::schema::write_all(&dir, check) {
        Ok(stale) if stale.is_empty() => ExitCode::SUCCESS,
        Ok(stale) => {
            for s in &stale {
                let what = if s.missing { "missing" } else { "stale" };
                if check {
                    eprintln!("{what}: {}", s.path.display());
                } else {
                    eprintln!("wrote {}", s.path.display());
                }
            }
            if check {
                eprintln!("error: JSON Schemas are out of date: run tools/regen-lcmtypes.sh");
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {}: {e}", dir.display());
            ExitCode::FAILURE
        }
    }
}
