//! Bounded, in-place decoding of the samples a node takes on its hot path: serde seeds that run
//! over a sample's CDR bytes (ros2-client's `take_seed` / `async_stream_seed`), the same code
//! path as [`crate::cdr`]'s derived decoders but within [`DecodeLimits`].
//!
//! What one sample may cost is bounded before anything is allocated for it: a sequence is
//! refused at its `max_elements + 1`-th element and a string longer than `max_string_bytes` is
//! refused before it is copied. A refused sample is an error of the decoder; *which* bound it
//! broke is left in an [`OverflowCell`] so the caller can count it under the reason a too-long
//! field would have earned after a full decode.
//!
//! A `sensor_msgs/JointState` is decoded into a [`JointStateView`]: fixed-size fields holding
//! `header`, the first [`MAX_JOINTS`] names and values of each sequence and every sequence's
//! length (a longer one can only be rejected), so decoding one allocates nothing. The user
//! validates the view against its own joints (the sim a command, a controller a state).
//!
//! The seeds follow the field order of the ROS `.msg` definitions (that is what the CDR encoding
//! is), exactly as the derived `Deserialize` of [`JointState`](crate::JointState) and
//! [`Header`] do.

use std::fmt;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

use control::MAX_JOINTS;
use serde::de::{self, DeserializeSeed, Deserializer, SeqAccess, Visitor};

use crate::{Header, Time};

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
}

/// Where a seed leaves the bound a refused sample broke (shared by the clones of one seed; the
/// decoder clones the seed per sample).
#[derive(Clone, Debug, Default)]
pub struct OverflowCell(Arc<AtomicU8>);

impl OverflowCell {
    /// Record the bound a sample broke.
    pub fn set(&self, o: Overflow) {
        self.0.store(o as u8, Ordering::Relaxed);
    }

    /// The bound the last refused sample broke, cleared by reading.
    pub fn take(&self) -> Option<Overflow> {
        Overflow::from_u8(self.0.swap(0, Ordering::Relaxed))
    }
}

/// The error of a struct visitor that found field `i` missing.
pub fn missing<E: de::Error>(i: usize, what: &dyn de::Expected) -> E {
    E::invalid_length(i, what)
}

/// Bytes of `header.frame_id` a [`JointStateView`] holds; a frame_id longer than this or than
/// the seed's `max_string_bytes` is refused ([`Overflow::FrameId`]).
pub const FRAME_ID_CAPACITY: usize = 256;

/// Bytes of each joint name a [`JointStateView`] holds; a name longer than this or than the
/// seed's `max_string_bytes` is refused ([`Overflow::Name`]).
pub const NAME_CAPACITY: usize = 256;

/// A string of at most `N` bytes held in place.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct FixedStr<const N: usize> {
    len: usize,
    bytes: [u8; N],
}

impl<const N: usize> FixedStr<N> {
    const EMPTY: Self = Self {
        len: 0,
        bytes: [0; N],
    };

    /// The string.
    pub fn as_str(&self) -> &str {
        // The bytes were copied from a decoded `&str`, so they are UTF-8.
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or_default()
    }
}

impl<const N: usize> Default for FixedStr<N> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<const N: usize> AsRef<str> for FixedStr<N> {
    fn as_ref(&self) -> &str {
        self.as_str()
    }
}

impl<const N: usize> fmt::Debug for FixedStr<N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

/// A sequence of values: how many, and the first [`MAX_JOINTS`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Values {
    len: usize,
    first: [f64; MAX_JOINTS],
}

impl Values {
    /// Elements of the sequence.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the sequence is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The values when there are at most [`MAX_JOINTS`] of them, else the first
    /// [`MAX_JOINTS`].
    pub fn as_slice(&self) -> &[f64] {
        &self.first[..self.len.min(MAX_JOINTS)]
    }
}

/// A `sensor_msgs/JointState` decoded in place by [`JointStateSeed`], without allocating.
#[derive(Clone, Copy, Default, PartialEq)]
pub struct JointStateView {
    /// `header.stamp`.
    pub stamp: Time,
    frame_id: FixedStr<FRAME_ID_CAPACITY>,
    names_len: usize,
    names: [FixedStr<NAME_CAPACITY>; MAX_JOINTS],
    /// `position`.
    pub position: Values,
    /// `velocity`.
    pub velocity: Values,
    /// `effort`.
    pub effort: Values,
}

impl JointStateView {
    /// `header.frame_id`.
    pub fn frame_id(&self) -> &str {
        self.frame_id.as_str()
    }

    /// Elements of `name`.
    pub fn names_len(&self) -> usize {
        self.names_len
    }

    /// The names when there are at most [`MAX_JOINTS`] of them, else the first [`MAX_JOINTS`].
    pub fn names(&self) -> &[FixedStr<NAME_CAPACITY>] {
        &self.names[..self.names_len.min(MAX_JOINTS)]
    }
}

impl fmt::Debug for JointStateView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("JointStateView")
            .field("stamp", &self.stamp)
            .field("frame_id", &self.frame_id())
            .field("names", &(self.names_len, self.names()))
            .field("position", &(self.position.len, self.position.as_slice()))
            .field("velocity", &(self.velocity.len, self.velocity.as_slice()))
            .field("effort", &(self.effort.len, self.effort.as_slice()))
            .finish()
    }
}

/// A seed that decodes a `sensor_msgs/JointState` sample into a [`JointStateView`] within
/// `limits`.
#[derive(Clone, Debug)]
pub struct JointStateSeed {
    /// What the sample may hold at most.
    pub limits: DecodeLimits,
    /// Where a refusal leaves the bound it broke.
    pub overflow: OverflowCell,
}

/// A string copied into a [`FixedStr`], refused beyond `max` bytes.
struct FixedStrSeed<'a, const N: usize> {
    max: usize,
    what: Overflow,
    cell: &'a OverflowCell,
}

impl<const N: usize> Clone for FixedStrSeed<'_, N> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<const N: usize> Copy for FixedStrSeed<'_, N> {}

impl<'de, const N: usize> DeserializeSeed<'de> for FixedStrSeed<'_, N> {
    type Value = FixedStr<N>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_str(self)
    }
}

impl<const N: usize> Visitor<'_> for FixedStrSeed<'_, N> {
    type Value = FixedStr<N>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a string of at most {} bytes", self.max.min(N))
    }
    fn visit_str<E: de::Error>(self, s: &str) -> Result<Self::Value, E> {
        if s.len() > self.max.min(N) {
            self.cell.set(self.what);
            return Err(E::invalid_length(s.len(), &self));
        }
        let mut out = FixedStr::EMPTY;
        out.bytes[..s.len()].copy_from_slice(s.as_bytes());
        out.len = s.len();
        Ok(out)
    }
}

/// A string of at most `max` bytes, owned.
struct BoundedString<'a> {
    max: usize,
    what: Overflow,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for BoundedString<'_> {
    type Value = String;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<String, D::Error> {
        d.deserialize_string(self)
    }
}

impl Visitor<'_> for BoundedString<'_> {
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

/// A seed that decodes a `std_msgs/Header` whose `frame_id` is at most `max_string_bytes`
/// (owned: for samples off the hot path, such as an impulse).
#[derive(Clone, Copy)]
pub struct HeaderSeed<'a> {
    /// What the sample may hold at most.
    pub limits: DecodeLimits,
    /// Where a refusal leaves the bound it broke.
    pub cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for HeaderSeed<'_> {
    type Value = Header;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Header, D::Error> {
        d.deserialize_struct("Header", &["stamp", "frame_id"], self)
    }
}

impl<'de> Visitor<'de> for HeaderSeed<'_> {
    type Value = Header;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("std_msgs/Header")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Header, A::Error> {
        let stamp: Time = seq.next_element()?.ok_or_else(|| missing(0, &self))?;
        let frame_id = seq
            .next_element_seed(BoundedString {
                max: self.limits.max_string_bytes,
                what: Overflow::FrameId,
                cell: self.cell,
            })?
            .ok_or_else(|| missing(1, &self))?;
        Ok(Header { stamp, frame_id })
    }
}

/// `std_msgs/Header` in place: the stamp and the frame_id.
struct FixedHeaderSeed<'a> {
    max: usize,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for FixedHeaderSeed<'_> {
    type Value = (Time, FixedStr<FRAME_ID_CAPACITY>);
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_struct("Header", &["stamp", "frame_id"], self)
    }
}

impl<'de> Visitor<'de> for FixedHeaderSeed<'_> {
    type Value = (Time, FixedStr<FRAME_ID_CAPACITY>);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("std_msgs/Header")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let stamp: Time = seq.next_element()?.ok_or_else(|| missing(0, &self))?;
        let frame_id = seq
            .next_element_seed(FixedStrSeed {
                max: self.max,
                what: Overflow::FrameId,
                cell: self.cell,
            })?
            .ok_or_else(|| missing(1, &self))?;
        Ok((stamp, frame_id))
    }
}

/// A sequence of at most `max` elements, each decoded with `elem` and kept while there is room
/// for it in `[T; MAX_JOINTS]`.
struct BoundedSeq<'a, E> {
    max: usize,
    elem: E,
    cell: &'a OverflowCell,
}

impl<'de, E, T> DeserializeSeed<'de> for BoundedSeq<'_, E>
where
    E: DeserializeSeed<'de, Value = T> + Copy,
    T: Copy + Default,
{
    type Value = (usize, [T; MAX_JOINTS]);
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de, E, T> Visitor<'de> for BoundedSeq<'_, E>
where
    E: DeserializeSeed<'de, Value = T> + Copy,
    T: Copy + Default,
{
    type Value = (usize, [T; MAX_JOINTS]);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a sequence of at most {} elements", self.max)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut first = [T::default(); MAX_JOINTS];
        let mut len = 0;
        while let Some(v) = seq.next_element_seed(self.elem)? {
            if len == self.max {
                self.cell.set(Overflow::Sequence);
                return Err(de::Error::invalid_length(self.max + 1, &self));
            }
            if let Some(slot) = first.get_mut(len) {
                *slot = v;
            }
            len += 1;
        }
        Ok((len, first))
    }
}

impl<'de> DeserializeSeed<'de> for JointStateSeed {
    type Value = JointStateView;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<JointStateView, D::Error> {
        d.deserialize_struct(
            "JointState",
            &["header", "name", "position", "velocity", "effort"],
            self,
        )
    }
}

impl<'de> Visitor<'de> for JointStateSeed {
    type Value = JointStateView;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("sensor_msgs/JointState")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<JointStateView, A::Error> {
        let (limits, cell) = (self.limits, &self.overflow);
        let (stamp, frame_id) = seq
            .next_element_seed(FixedHeaderSeed {
                max: limits.max_string_bytes,
                cell,
            })?
            .ok_or_else(|| missing(0, &self))?;
        let (names_len, names) = seq
            .next_element_seed(BoundedSeq {
                max: limits.max_elements,
                elem: FixedStrSeed::<NAME_CAPACITY> {
                    max: limits.max_string_bytes,
                    what: Overflow::Name,
                    cell,
                },
                cell,
            })?
            .ok_or_else(|| missing(1, &self))?;
        let floats = || BoundedSeq {
            max: limits.max_elements,
            elem: PhantomData::<f64>,
            cell,
        };
        let mut values = [Values::default(); 3];
        for (i, v) in values.iter_mut().enumerate() {
            let (len, first) = seq
                .next_element_seed(floats())?
                .ok_or_else(|| missing(2 + i, &self))?;
            *v = Values { len, first };
        }
        let [position, velocity, effort] = values;
        Ok(JointStateView {
            stamp,
            frame_id,
            names_len,
            names,
            position,
            velocity,
            effort,
        })
    }
}

/// Decode header-prefixed CDR bytes (what [`crate::cdr::encode`] writes) with a seed, the way a
/// subscription does.
pub fn decode_seeded<'de, S: DeserializeSeed<'de>>(
    seed: S,
    bytes: &'de [u8],
) -> Result<S::Value, crate::cdr::CdrError> {
    let rep = crate::cdr::representation(bytes)
        .filter(|_| bytes.len() >= 4)
        .ok_or_else(|| {
            crate::cdr::CdrError::Encapsulation(bytes.iter().take(4).copied().collect())
        })?;
    rustdds::serialization::deserialize_from_cdr_with_decoder_and_rep_id(&bytes[4..], rep, seed)
        .map(|(v, _)| v)
        .map_err(|e| crate::cdr::CdrError::Decode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointState;

    const LIM: DecodeLimits = DecodeLimits {
        max_elements: 4,
        max_string_bytes: 16,
    };

    fn seed() -> JointStateSeed {
        JointStateSeed {
            limits: LIM,
            overflow: OverflowCell::default(),
        }
    }

    fn js(frame: &str, names: &[&str], pos: &[f64], vel: &[f64], eff: &[f64]) -> JointState {
        JointState {
            header: Header::new(Time { sec: 3, nanosec: 7 }, frame),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: pos.to_vec(),
            velocity: vel.to_vec(),
            effort: eff.to_vec(),
        }
    }

    /// The view's fields as a whole message (the sequences cut at [`MAX_JOINTS`]), and their
    /// lengths.
    fn as_message(v: &JointStateView) -> (JointState, [usize; 4]) {
        let m = JointState {
            header: Header::new(v.stamp, v.frame_id()),
            name: v.names().iter().map(|n| n.as_str().to_owned()).collect(),
            position: v.position.as_slice().to_vec(),
            velocity: v.velocity.as_slice().to_vec(),
            effort: v.effort.as_slice().to_vec(),
        };
        let lens = [
            v.names_len(),
            v.position.len(),
            v.velocity.len(),
            v.effort.len(),
        ];
        (m, lens)
    }

    #[test]
    fn holds_what_the_whole_message_holds() {
        for m in [
            js(
                "sim#1",
                &["ankle", "hip"],
                &[0.1, 0.2],
                &[1.0, 2.0],
                &[0.0; 2],
            ),
            js(
                "lqr@sim#1",
                &["hip", "ankle"],
                &[],
                &[0.5, -0.5],
                &[20.0, 10.0],
            ),
            js("", &[], &[], &[], &[]),
            js("c", &["knee", "knee", "x"], &[1.0], &[], &[f64::NAN]),
        ] {
            let v = decode_seeded(seed(), &crate::cdr::encode(&m).unwrap()).unwrap();
            let lens = [
                m.name.len(),
                m.position.len(),
                m.velocity.len(),
                m.effort.len(),
            ];
            assert_eq!(format!("{:?}", as_message(&v)), format!("{:?}", (&m, lens)));
        }
        // Up to the sequence bound, lists longer than a model can have are kept as counts.
        let lim = JointStateSeed {
            limits: DecodeLimits {
                max_elements: 64,
                max_string_bytes: 16,
            },
            ..seed()
        };
        let many: Vec<f64> = (0..10).map(f64::from).collect();
        let m = js("c", &["hip"; 10], &many, &many, &[]);
        let v = decode_seeded(lim, &crate::cdr::encode(&m).unwrap()).unwrap();
        let (cut, lens) = as_message(&v);
        assert_eq!(lens, [10, 10, 10, 0]);
        assert_eq!(cut.name.len(), MAX_JOINTS);
        assert_eq!(cut.position, many[..MAX_JOINTS]);
    }

    #[test]
    fn refuses_each_oversized_field_and_says_which() {
        let long = "n".repeat(17);
        for (m, want) in [
            (js(&long, &["ankle"], &[], &[], &[1.0]), Overflow::FrameId),
            (
                js("lqr", &["ankle"; 5], &[], &[], &[1.0]),
                Overflow::Sequence,
            ),
            (
                js("lqr", &["ankle"], &[0.0; 5], &[], &[]),
                Overflow::Sequence,
            ),
            (
                js("lqr", &["ankle"], &[], &[], &[1.0; 5]),
                Overflow::Sequence,
            ),
            (js("lqr", &[&long], &[], &[], &[1.0]), Overflow::Name),
        ] {
            let s = seed();
            assert!(decode_seeded(s.clone(), &crate::cdr::encode(&m).unwrap()).is_err());
            assert_eq!(s.overflow.take(), Some(want), "{m:?}");
            assert_eq!(s.overflow.take(), None, "cleared by reading");
        }
        // A name is held in place: longer than its capacity is refused whatever the limit.
        let wide = JointStateSeed {
            limits: DecodeLimits {
                max_elements: 4,
                max_string_bytes: 1024,
            },
            ..seed()
        };
        let m = js("lqr", &[&"n".repeat(NAME_CAPACITY + 1)], &[], &[], &[]);
        assert!(decode_seeded(wide.clone(), &crate::cdr::encode(&m).unwrap()).is_err());
        assert_eq!(wide.overflow.take(), Some(Overflow::Name));
    }

    #[test]
    fn a_huge_sequence_is_refused() {
        let m = JointState {
            name: vec!["ankle".into(); 1_000_000],
            ..js("lqr", &[], &[], &[], &[1.0])
        };
        let s = seed();
        assert!(decode_seeded(s.clone(), &crate::cdr::encode(&m).unwrap()).is_err());
        assert_eq!(s.overflow.take(), Some(Overflow::Sequence));
    }

    #[test]
    fn truncated_or_foreign_input_is_an_error_without_an_overflow() {
        let bytes = crate::cdr::encode(&js("lqr", &["ankle"], &[0.5], &[], &[1.0])).unwrap();
        for cut in [6, 9, bytes.len() - 4] {
            let s = seed();
            assert!(decode_seeded(s.clone(), &bytes[..cut]).is_err(), "{cut}");
            assert_eq!(s.overflow.take(), None);
        }
        assert!(decode_seeded(seed(), &[9, 9, 0, 0, 1, 0, 0, 0]).is_err());
    }

    #[test]
    fn an_owned_header_is_bounded_too() {
        let cell = OverflowCell::default();
        let h = Header::new(Time { sec: 1, nanosec: 2 }, "world");
        let bytes = crate::cdr::encode(&h).unwrap();
        let s = HeaderSeed {
            limits: LIM,
            cell: &cell,
        };
        assert_eq!(decode_seeded(s, &bytes).unwrap(), h);
        let bytes = crate::cdr::encode(&Header::new(Time::ZERO, "w".repeat(17))).unwrap();
        assert!(decode_seeded(s, &bytes).is_err());
        assert_eq!(cell.take(), Some(Overflow::FrameId));
    }
}
