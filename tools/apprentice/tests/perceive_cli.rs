#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice perceive` on a PNG whose header declares 32767x32767 (issue 19, finding 10): it
//! peaked at 5.25 GB; now it fails by name before decoding, and `--max-image-bytes` moves the
//! limit. (`perceive` reads a file and opens no bus.)

use std::process::Command;

fn perceive(file: &std::path::Path, extra: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .arg("perceive")
        .arg(file)
        .args(["--camera", "600,600,32,24", "--tag-size", "0.05"])
        .args(extra)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn perceive_refuses_a_png_declaring_32767_squared() {
    let dir = std::env::temp_dir().join(format!("apprentice-perceive-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A valid 64x48 grey PNG, then the same with its IHDR declaring 32767x32767 (CRC fixed).
    let mut good = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut good, 64, 48);
        enc.set_color(png::ColorType::Grayscale);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[128u8; 64 * 48]).unwrap();
        w.finish().unwrap();
    }
    let mut bad = good.clone();
    bad[16..20].copy_from_slice(&32767u32.to_be_bytes());
    bad[20..24].copy_from_slice(&32767u32.to_be_bytes());
    let crc = crc32fast::hash(&bad[12..29]);
    bad[29..33].copy_from_slice(&crc.to_be_bytes());
    let (good_path, bad_path) = (dir.join("good.png"), dir.join("huge.png"));
    std::fs::write(&good_path, &good).unwrap();
    std::fs::write(&bad_path, &bad).unwrap();

    let (ok, stderr) = perceive(&good_path, &[]);
    assert!(ok, "{stderr}");
    let (ok, stderr) = perceive(&bad_path, &[]);
    assert!(!ok);
    assert!(
        stderr.contains(&format!("reading {}", bad_path.display()))
            && stderr.contains(
                "PNG image declares 32767x32767 (1073676289 bytes decoded), over the limit of 50331648 bytes"
            ),
        "{stderr}"
    );
    // The limit is a flag: the good image refused under 3072 bytes, taken at 3072.
    let (ok, stderr) = perceive(&good_path, &["--max-image-bytes", "3071"]);
    assert!(
        !ok && stderr.contains("declares 64x48 (3072 bytes decoded)"),
        "{stderr}"
    );
    assert!(perceive(&good_path, &["--max-image-bytes", "3072"]).0);
    std::fs::remove_dir_all(&dir).unwrap();
}
