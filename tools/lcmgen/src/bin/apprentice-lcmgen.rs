//! Stand-alone code generator, used by tools/regen-lcmtypes.sh so that regenerating never needs
//! the (possibly stale) generated crate to build. Same as `apprentice lcm gen`.
//!
//!     apprentice-lcmgen [--check] --out DIR FILES...

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut out = PathBuf::from("lcmgen_out");
    let mut check = false;
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--check" => check = true,
            "--out" => match args.next() {
                Some(d) => out = PathBuf::from(d),
                None => {
                    eprintln!("--out needs a directory");
                    return ExitCode::from(2);
                }
            },
            _ => files.push(PathBuf::from(a)),
        }
    }
    if files.is_empty() {
        eprintln!("usage: apprentice-lcmgen [--check] --out DIR FILES...");
        return ExitCode::from(2);
    }
    match apprentice_lcmgen::generate_to_dir(&files, &out, "apprentice_lcm", check) {
        Ok(changed) if check && !changed.is_empty() => {
            for p in changed {
                eprintln!("stale: {}", p.display());
            }
            ExitCode::from(1)
        }
        Ok(changed) => {
            for p in changed {
                eprintln!("wrote {}", p.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(1)
        }
    }
}
