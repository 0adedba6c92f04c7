//! Bus-wide LCM message types.
//!
//! Everything under `gen/` is generated from `lcmtypes/lcm/**/*.lcm` by `apprentice lcm gen`
//! (run `tools/regen-lcmtypes.sh`; a test fails when the committed code is stale). Hand-written
//! additions live beside it: [`channels`] pairs every channel name with its message type.
//!
//! ```
//! use apprentice_lcm::Message;
//! use apprentice_lcmtypes::bot_core::vector_3d_t;
//! let v = vector_3d_t { x: 1.0, y: 2.0, z: 3.0 };
//! let bytes = v.encode().unwrap();
//! assert_eq!(&bytes[..8], &vector_3d_t::FINGERPRINT.to_be_bytes());
//! assert_eq!(vector_3d_t::decode(&bytes).unwrap(), v);
//! ```

#[rustfmt::skip]
mod gen;
pub use gen::*;

pub mod channels;
