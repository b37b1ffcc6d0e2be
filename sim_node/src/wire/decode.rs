//! Bounded decoding of `/joint_command` and `/impulse` samples, by the seeds
//! of [`msgs::seed`] (the command itself is decoded in place there, into a
//! [`msgs::seed::JointStateView`], [`super::command`]): which bound a refused
//! sample broke is counted under the reason a too-long field would have
//! earned after a full decode ([`OverflowReject`]).

use std::fmt;

use msgs::seed::{missing, HeaderSeed};
pub use msgs::seed::{DecodeLimits, Overflow, OverflowCell};
use msgs::{Wrench, WrenchStamped};
use serde::de::{DeserializeSeed, Deserializer, SeqAccess, Visitor};

use crate::stats::Reject;

/// The reason a sample is rejected for, by the bound it broke.
pub trait OverflowReject {
    /// The reason a command with this field would be rejected for.
    fn reject_command(self) -> Reject;
    /// The reason an impulse with this field is rejected for.
    fn reject_impulse(self) -> Reject;
}

impl OverflowReject for Overflow {
    fn reject_command(self) -> Reject {
        match self {
            Self::FrameId => Reject::NoSource,
            Self::Sequence => Reject::BadLength,
            Self::Name => Reject::WrongJoint,
        }
    }

    fn reject_impulse(self) -> Reject {
        Reject::BadFrameId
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
mod tests {
    use super::*;
    use msgs::seed::decode_seeded;
    use msgs::{Header, Time, Vector3};

    const LIM: DecodeLimits = DecodeLimits {
        max_elements: 4,
        max_string_bytes: 16,
    };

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
