//! Typed channels: a channel name paired with its message type at compile time.

use crate::codec::Message;
use std::marker::PhantomData;

/// A channel carrying messages of type `T`. Declared once (see `apprentice_lcmtypes::channels`).
pub struct Channel<T> {
    name: &'static str,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for Channel<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Channel<T> {}

impl<T> std::fmt::Debug for Channel<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Channel({})", self.name)
    }
}

impl<T> Channel<T> {
    pub const fn new(name: &'static str) -> Channel<T> {
        Channel {
            name,
            _type: PhantomData,
        }
    }

    pub const fn name(&self) -> &'static str {
        self.name
    }
}

impl<T: Message> Channel<T> {
    pub const fn type_name(&self) -> &'static str {
        T::TYPE_NAME
    }
}
