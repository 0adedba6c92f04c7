//! MCAP logging of the LCM bus, LCM event log conversion, and replay.
//!
//! - [`schema`]: one MCAP schema per LCM type (the `.lcm` sources) and JSON schemas for the
//!   product's own messages, derived from the registry (`apprentice_lcmtypes::TYPES`).
//! - [`writer`]: one file in the layout described in the crate README.
//! - [`service`]: the logger service (rotation, flushing, disk-full handling, the bus loop).
//! - [`foxglove`]: the Foxglove channels (transforms, scene, plans, images, events) in
//!   Foxglove's published JSON Schemas.
//! - [`log2mcap`]: LCM event logs to the same layout.
//! - [`reader`]: a CRC-checking streaming reader whose errors name byte offsets.
//! - [`recover`]: a cut log (killed logger) rewritten as a complete MCAP.
//! - [`replay`]: republish with the original timing; `info`.
//!
//! ```
//! use apprentice_logger::{reader::Contents, schema::Catalog, session::Session};
//! use apprentice_logger::writer::{FileWriter, WriterOptions};
//! use std::sync::Arc;
//! let dir = std::env::temp_dir().join(format!("logger-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("a.mcap");
//! let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES).unwrap());
//! let (mut w, _) = FileWriter::create(&path, catalog, &Session::new(0, "doc"), &WriterOptions::default()).unwrap();
//! w.write("OTHER_TEAM", b"\x01\x02\x03\x04\x05\x06\x07\x08payload", 1_000, None).unwrap();
//! w.finish().unwrap();
//! let c = Contents::read(&path).unwrap();
//! assert!(c.error.is_none());
//! assert_eq!(c.messages[0].data, b"\x01\x02\x03\x04\x05\x06\x07\x08payload");
//! assert_eq!(c.channels[0].metadata["lcm.fingerprint"], "0x0102030405060708");
//! ```

pub mod foxglove;
pub mod log2mcap;
pub mod reader;
pub mod recover;
pub mod replay;
pub mod schema;
pub mod service;
pub mod session;
pub mod writer;
