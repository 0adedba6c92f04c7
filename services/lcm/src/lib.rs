//! Pure-Rust LCM: the wire codec used by generated types, typed channels, the `udpm`, `memq` and
//! `file` providers, and LCM event logs. Byte-compatible with liblcm 1.5.
//!
//! ```
//! use apprentice_lcm::Lcm;
//! use std::time::Duration;
//! let lcm = Lcm::new("memq://").unwrap();
//! let sub = lcm.subscribe_raw("EXAMPLE.*", 10).unwrap();
//! lcm.publish_raw("EXAMPLE_A", b"hello").unwrap();
//! let m = sub.recv_timeout(Duration::from_secs(1)).unwrap();
//! assert_eq!((m.channel.as_str(), &m.data[..]), ("EXAMPLE_A", &b"hello"[..]));
//! ```

pub mod bus;
pub mod channel;
pub mod codec;
pub mod eventlog;
pub mod json;
pub mod packet;
pub mod registry;
mod udpm;
pub mod url;

pub use bus::{
    Lcm, LcmError, RawMessage, Received, RecvError, Stats, Subscription, TypedSubscription,
};
pub use channel::Channel;
pub use codec::{DecodeError, EncodeError, Message};
pub use udpm::{interfaces, namespace_is_isolated};
pub use url::Url;
