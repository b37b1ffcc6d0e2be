//! A message built once and published again and again without being rebuilt.
//!
//! ros2-client's `Publisher::publish` and RustDDS's `DataWriter::write` take the message by
//! value, although RustDDS only serializes it from a reference and drops it after the write
//! (the history keeps the serialized bytes, not the value). A [`Reused`] hands the writer a
//! second handle to the same message instead of a new message: publishing it costs a
//! reference count, and once the writer has dropped its handle the owner updates the same
//! buffers in place for the next sample ([`Reused::get_mut`]). It serializes exactly as the
//! message it holds, so the wire type is the message's.

use std::ops::Deref;
use std::sync::Arc;

use serde::{Serialize, Serializer};

/// A message shared with the writer that publishes it (see the module docs).
#[derive(Debug, Default, PartialEq)]
pub struct Reused<T>(Arc<T>);

impl<T> Reused<T> {
    /// Take ownership of `value` (the one allocation of its handle).
    pub fn new(value: T) -> Self {
        Self(Arc::new(value))
    }

    /// Another handle to the same message, to publish (no copy, no allocation).
    pub fn share(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

impl<T: Clone> Reused<T> {
    /// The message, to update in place. No copy once every other handle is gone (a writer
    /// drops its handle when the write returns); a handle still held elsewhere keeps its
    /// sample, and this one gets a copy to change.
    pub fn get_mut(&mut self) -> &mut T {
        Arc::make_mut(&mut self.0)
    }
}

impl<T> Deref for Reused<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T: Serialize> Serialize for Reused<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (*self.0).serialize(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{cdr, Header, JointState, Time};

    #[test]
    fn serializes_as_the_message_and_updates_in_place_once_unshared() {
        let m = JointState::single(
            Header::new(Time { sec: 1, nanosec: 2 }, "f"),
            "a",
            1.0,
            2.0,
            3.0,
        );
        let mut r = Reused::new(m.clone());
        assert_eq!(cdr::encode(&r).unwrap(), cdr::encode(&m).unwrap());
        let before = r.position.as_ptr();
        let published = r.share();
        // While a published handle is alive, changing the message leaves that sample alone.
        r.get_mut().position[0] = 5.0;
        assert_eq!(published.position, [1.0]);
        assert_eq!(r.position, [5.0]);
        drop(published);
        let now = r.position.as_ptr();
        let kept = r.share();
        drop(kept);
        r.get_mut().position[0] = 6.0;
        assert_eq!(r.position.as_ptr(), now, "no copy once unshared");
        assert_ne!(before, now, "the shared one was copied");
    }
}
