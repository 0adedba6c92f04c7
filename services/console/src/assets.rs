//! The page, built by build.rs (esbuild bundles web/src with three.js from web/node_modules) and
//! embedded: the binary needs no files and no network at run time.
pub const INDEX_HTML: &str = include_str!(concat!(env!("OUT_DIR"), "/index.html"));
pub const APP_JS: &str = include_str!(concat!(env!("OUT_DIR"), "/app.js"));
