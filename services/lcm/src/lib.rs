//! Pure-Rust LCM runtime.
pub mod channel;
pub mod codec;
pub mod packet;
pub mod registry;
pub use channel::Channel;
pub use codec::{DecodeError, EncodeError, Message};
