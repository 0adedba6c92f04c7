//! The operator console: one page (three.js, bundled at build time and embedded in the binary) and
//! a WebSocket that bridges the bus.
//!
//! - [`bridge`]: bus messages to the page as JSON (`{"channel", "type", "msg"}`, plans with their
//!   digest and parsed report), and the page's actions (approve, reject, stop, pause, resume,
//!   clear-stop, sequencer commands, nudges) to bus messages built by
//!   `apprentice_service::operator`, as the command line builds them.
//! - [`rates`]: every channel's message and byte rate for the status panel.
//! - [`access`]: where the server may listen and the token a non-loopback address needs.
//! - [`server`]: the HTTP routes (page, `/api/robot`, `/api/action`, `/ws`) and the token check.
//! - [`teach`]: teach mode: teach moves, keyframes from the live state, the demonstration sent to
//!   the KB.

pub mod access;
pub mod assets;
pub mod bridge;
pub mod rates;
pub mod server;
pub mod teach;

/// The service name in heartbeats and request ids.
pub const SERVICE: &str = "console";
/// Where the console listens unless `--console-addr` says otherwise.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8642";
