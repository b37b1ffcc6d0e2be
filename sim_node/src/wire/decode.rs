//! Bounded decoding of `/joint_command` and `/impulse` samples (the command
//! itself is decoded in place, [`super::command`]).
//!
//! A sample is decoded on the tick thread, so what one sample may cost there
//! is bounded here, before anything is allocated for it: a sequence is refused
//! at its `max_elements + 1`-th element and a string longer than
//! `max_string_bytes` is refused before it is copied. A refused sample is an
//! error of the decoder; *which* bound it broke is left in an [`OverflowCell`]
//! so the caller can count it under the reason a too-long field would have
//! earned after a full decode ([`Overflow::reject_command`]).
//!
//! The seeds follow the field order of the ROS `.msg` definitions (that is
//! what the CDR encoding is), exactly as the derived `Deserialize` of
//! [`msgs::WrenchStamped`] does.

use std::fmt;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

use msgs::{Header, Time, Wrench, WrenchStamped};
use serde::de::{self, DeserializeSeed, Deserializer, SeqAccess, Visitor};

use crate::stats::Reject;

/// What one decoded sample may hold at most.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeLimits {
    /// Elements of any sequence (`name`, `position`, `velocity`, `effort`).
    pub max_elements: usize,
    /// Bytes of any string (`header.frame_id`, each joint name).
    pub max_string_bytes: usize,
}

/// Which bound a refused sample broke.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overflow {
    /// `header.frame_id` longer than the limit.
    FrameId = 1,
    /// A sequence with more elements than the limit.
    Sequence = 2,
    /// A joint name longer than the limit.
    Name = 3,
}

impl Overflow {
    fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::FrameId),
            2 => Some(Self::Sequence),
            3 => Some(Self::Name),
            _ => None,
        }
    }

    /// The reason a command with this field would be rejected for.
    pub fn reject_command(self) -> Reject {
        match self {
            Self::FrameId => Reject::NoSource,
            Self::Sequence => Reject::BadLength,
            Self::Name => Reject::WrongJoint,
        }
    }

    /// The reason an impulse with this field is rejected for.
    pub fn reject_impulse(self) -> Reject {
        Reject::BadFrameId
    }
}

/// Where a seed leaves the bound a refused sample broke (shared by the
/// clones of one seed; the decoder clones the seed per sample).
#[derive(Clone, Debug, Default)]
pub struct OverflowCell(Arc<AtomicU8>);

impl OverflowCell {
    pub(super) fn set(&self, o: Overflow) {
        self.0.store(o as u8, Ordering::Relaxed);
    }

    /// The bound the last refused sample broke, cleared by reading.
    pub fn take(&self) -> Option<Overflow> {
        Overflow::from_u8(self.0.swap(0, Ordering::Relaxed))
    }
}

/// A seed that decodes a [`WrenchStamped`] within `limits`.
#[derive(Clone, Debug)]
pub struct WrenchStampedSeed {
    /// What the sample may hold at most.
    pub limits: DecodeLimits,
    /// Where a refusal leaves the bound it broke.
    pub overflow: OverflowCell,
}

#[derive(Clone)]
struct BoundedStr<'a> {
    max: usize,
    what: Overflow,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for BoundedStr<'_> {
    type Value = String;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<String, D::Error> {
        d.deserialize_string(self)
    }
}

impl Visitor<'_> for BoundedStr<'_> {
    type Value = String;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a string of at most {} bytes", self.max)
    }
    fn visit_str<E: de::Error>(self, s: &str) -> Result<String, E> {
        if s.len() > self.max {
            self.cell.set(self.what);
            return Err(E::invalid_length(s.len(), &self));
        }
        Ok(s.to_owned())
    }
}

/// `std_msgs/Header` with a bounded `frame_id`.
#[derive(Clone)]
struct HeaderSeed<'a> {
    limits: DecodeLimits,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for HeaderSeed<'_> {
    type Value = Header;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Header, D::Error> {
        d.deserialize_struct("Header", &["stamp", "frame_id"], self)
    }
}

pub(super) fn missing<E: de::Error>(i: usize, what: &dyn de::Expected) -> E {
    E::invalid_length(i, what)
}

impl<'de> Visitor<'de> for HeaderSeed<'_> {
    type Value = Header;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("std_msgs/Header")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Header, A::Error> {
        let stamp: Time = seq.next_element()?.ok_or_else(|| missing(0, &self))?;
        let frame_id = seq
            .next_element_seed(BoundedStr {
                max: self.limits.max_string_bytes,
                what: Overflow::FrameId,
                cell: self.cell,
            })?
            .ok_or_else(|| missing(1, &self))?;
        Ok(Header { stamp, frame_id })
    }
}

impl<'de> DeserializeSeed<'de> for WrenchStampedSeed {
    type Value = WrenchStamped;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<WrenchStamped, D::Error> {
        d.deserialize_struct("WrenchStamped", &["header", "wrench"], self)
    }
}

impl<'de> Visitor<'de> for WrenchStampedSeed {
    type Value = WrenchStamped;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("geometry_msgs/WrenchStamped")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<WrenchStamped, A::Error> {
        let header = seq
            .next_element_seed(HeaderSeed {
                limits: self.limits,
                cell: &self.overflow,
            })?
            .ok_or_else(|| missing(0, &self))?;
        let wrench: Wrench = seq.next_element()?.ok_or_else(|| missing(1, &self))?;
        Ok(WrenchStamped { header, wrench })
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use msgs::Vector3;

    const LIM: DecodeLimits = DecodeLimits {
        max_elements: 4,
        max_string_bytes: 16,
    };

    /// Decode header-prefixed CDR bytes with a seed, the way the subscriber does.
    pub(in crate::wire) fn decode_seeded<'de, S: serde::de::DeserializeSeed<'de>>(
        seed: S,
        bytes: &'de [u8],
    ) -> Result<S::Value, String> {
        use ros2_client::dds::rustdds::serialization as ser;
        ser::deserialize_from_cdr_with_decoder_and_rep_id(
            &bytes[4..],
            ser::RepresentationIdentifier::CDR_LE,
            seed,
        )
        .map(|(v, _)| v)
        .map_err(|e| e.to_string())
    }

    fn seed() -> WrenchStampedSeed {
        WrenchStampedSeed {
            limits: LIM,
            overflow: OverflowCell::default(),
        }
    }

    #[test]
    fn decodes_what_the_derived_deserializer_decodes() {
        let w = WrenchStamped {
            header: Header::new(Time { sec: 1, nanosec: 2 }, "world"),
            wrench: Wrench {
                force: Vector3::new(0.0, 0.0, 0.0),
                torque: Vector3::new(1.0, 2.0, 3.0),
            },
        };
        let bytes = msgs::cdr::encode(&w).unwrap();
        let ws = seed();
        assert_eq!(decode_seeded(ws.clone(), &bytes).unwrap(), w);
        assert_eq!(msgs::cdr::decode::<WrenchStamped>(&bytes).unwrap(), w);
        assert_eq!(ws.overflow.take(), None);
    }

    #[test]
    fn refuses_an_oversized_frame_id_and_says_so() {
        let w = WrenchStamped {
            header: Header::new(Time::ZERO, "w".repeat(17)),
            wrench: Wrench::default(),
        };
        let ws = seed();
        assert!(decode_seeded(ws.clone(), &msgs::cdr::encode(&w).unwrap()).is_err());
        assert_eq!(ws.overflow.take(), Some(Overflow::FrameId));
        assert_eq!(ws.overflow.take(), None, "cleared by reading");
    }

    #[test]
    fn truncated_input_is_an_error_without_an_overflow() {
        let w = WrenchStamped::default();
        let bytes = msgs::cdr::encode(&w).unwrap();
        let ws = seed();
        assert!(decode_seeded(ws.clone(), &bytes[..bytes.len() - 6]).is_err());
        assert_eq!(ws.overflow.take(), None);
    }
}
