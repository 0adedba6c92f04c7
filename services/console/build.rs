//! Bundles the page: web/src/main.js and three.js (npm, pinned in web/package-lock.json, installed
//! by tools/setup.sh with `npm ci`; never committed) into OUT_DIR/app.js with esbuild (pinned in
//! the same lock file), and copies web/index.html beside it. src/assets.rs embeds both.
#![allow(clippy::expect_used)]
use std::path::PathBuf;
use std::process::Command;

fn main() {
    let dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    let web = dir.join("web");
    for p in ["src", "index.html", "package-lock.json"] {
        println!("cargo:rerun-if-changed={}", web.join(p).display());
    }
    println!(
        "cargo:rerun-if-changed={}",
        web.join("node_modules/.package-lock.json").display()
    );
    let esbuild = web.join("node_modules/.bin/esbuild");
    let three = web.join("node_modules/three/package.json");
    if !esbuild.exists() || !three.exists() {
        panic!(
            "\n\napprentice-console: the page's build dependencies are not installed ({} missing).\n\
             Run tools/setup.sh (it runs `npm ci` in services/console/web), or:\n    \
             npm ci --prefix services/console/web\n\n",
            if esbuild.exists() { three.display() } else { esbuild.display() }
        );
    }
    let status = Command::new(&esbuild)
        .current_dir(&web)
        .args([
            "src/main.js",
            "--bundle",
            "--minify",
            "--format=iife",
            "--target=es2020",
            "--log-level=warning",
        ])
        .arg(format!("--outfile={}", out.join("app.js").display()))
        .status()
        .unwrap_or_else(|e| panic!("run {}: {e}", esbuild.display()));
    if !status.success() {
        panic!("esbuild failed ({status}) bundling services/console/web/src/main.js");
    }
    std::fs::copy(web.join("index.html"), out.join("index.html"))
        .unwrap_or_else(|e| panic!("copy web/index.html: {e}"));
}
