//! `/joint_command` decoded in place: a [`Command`] holds what validation
//! reads of a `sensor_msgs/JointState` in fixed-size fields, so decoding one
//! allocates nothing. Each joint name is matched against the sim's joints as
//! it is decoded and kept as the index of the joint it names; the values of
//! `velocity` and `effort` go into arrays of [`MAX_JOINTS`] (a longer
//! sequence is kept as its length only: it can only be rejected); `position`
//! is kept as its length. The bounds of [`super::DECODE_LIMITS`] apply as the
//! fields are decoded, exactly as for any other sample ([`super::decode`]).
//!
//! The seed follows the field order of the ROS `.msg` definition (that is
//! what the CDR encoding is), as the derived `Deserialize` of
//! [`msgs::JointState`] does.

use std::fmt;
use std::marker::PhantomData;

use control::{match_names, NameMismatch, MAX_JOINTS};
use msgs::{JointState, Time};
use serde::de::{self, DeserializeSeed, Deserializer, SeqAccess, Visitor};

use super::decode::{missing, DecodeLimits, Overflow, OverflowCell};

/// Bytes of `header.frame_id` a [`Command`] holds; [`super::DECODE_LIMITS`]
/// bounds strings to at most this.
pub const FRAME_ID_CAPACITY: usize = 256;

/// What a command carries that validation reads, however it was decoded: a
/// whole [`JointState`] or a [`Command`] decoded in place.
pub trait CommandFields {
    /// `header.frame_id`.
    fn frame_id(&self) -> &str;
    /// `header.stamp`.
    fn stamp(&self) -> Time;
    /// Elements of `position`.
    fn position_len(&self) -> usize;
    /// The sim's index of each name, by [`match_names`] against `joints`.
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch>;
    /// Elements of `velocity`, and the values when there are at most
    /// [`MAX_JOINTS`] of them.
    fn velocity(&self) -> (usize, &[f64]);
    /// Elements of `effort`, and the values when there are at most
    /// [`MAX_JOINTS`] of them.
    fn effort(&self) -> (usize, &[f64]);
}

impl CommandFields for JointState {
    fn frame_id(&self) -> &str {
        &self.header.frame_id
    }
    fn stamp(&self) -> Time {
        self.header.stamp
    }
    fn position_len(&self) -> usize {
        self.position.len()
    }
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch> {
        match_names(&self.name, joints)
    }
    fn velocity(&self) -> (usize, &[f64]) {
        (self.velocity.len(), &self.velocity)
    }
    fn effort(&self) -> (usize, &[f64]) {
        (self.effort.len(), &self.effort)
    }
}

/// A `/joint_command` sample decoded by [`CommandSeed`], without allocating.
/// Its names are kept as the joints of the seed's model they name, so it is
/// validated against those joints.
#[derive(Clone, Copy, PartialEq)]
pub struct Command {
    stamp: Time,
    frame_id: [u8; FRAME_ID_CAPACITY],
    frame_id_len: usize,
    position_len: usize,
    names: Names,
    velocity: Values,
    effort: Values,
}

/// The names of a command: how many, and for the first [`MAX_JOINTS`] the
/// model joint each names (`None`: not one of them).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Names {
    len: usize,
    joint: [Option<&'static str>; MAX_JOINTS],
}

/// A sequence of values: how many, and the first [`MAX_JOINTS`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct Values {
    len: usize,
    first: [f64; MAX_JOINTS],
}

impl Values {
    fn get(&self) -> (usize, &[f64]) {
        (self.len, &self.first[..self.len.min(MAX_JOINTS)])
    }
}

/// Stands for a name that is none of the model's joints when the names are
/// matched again: no joint of the sim has it (joint names are non-empty
/// identifiers, `sim_core`).
const NOT_A_JOINT: &str = "";

impl CommandFields for Command {
    fn frame_id(&self) -> &str {
        // The bytes were copied from a decoded `&str`, so they are UTF-8.
        std::str::from_utf8(&self.frame_id[..self.frame_id_len]).unwrap_or_default()
    }
    fn stamp(&self) -> Time {
        self.stamp
    }
    fn position_len(&self) -> usize {
        self.position_len
    }
    fn slots(&self, joints: &[&str]) -> Result<[usize; MAX_JOINTS], NameMismatch> {
        let n = self.names.len;
        if n > MAX_JOINTS {
            // What `match_names` says of any list longer than a model can be.
            return Err(NameMismatch::Count {
                expected: joints.len(),
                got: n,
            });
        }
        let given = self.names.joint.map(|j| j.unwrap_or(NOT_A_JOINT));
        match_names(&given[..n], joints)
    }
    fn velocity(&self) -> (usize, &[f64]) {
        self.velocity.get()
    }
    fn effort(&self) -> (usize, &[f64]) {
        self.effort.get()
    }
}

impl fmt::Debug for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Command")
            .field("stamp", &self.stamp)
            .field("frame_id", &self.frame_id())
            .field("position_len", &self.position_len)
            .field("names", &self.names)
            .field("velocity", &self.velocity.get())
            .field("effort", &self.effort.get())
            .finish()
    }
}

/// A seed that decodes a `/joint_command` sample into a [`Command`] within
/// `limits`, matching its names against `joints`.
#[derive(Clone, Debug)]
pub struct CommandSeed {
    /// What the sample may hold at most.
    pub limits: DecodeLimits,
    /// The sim's joints, in its order.
    pub joints: &'static [&'static str],
    /// Where a refusal leaves the bound it broke.
    pub overflow: OverflowCell,
}

/// `header.frame_id` copied into a fixed buffer.
struct FrameIdSeed<'a> {
    max: usize,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for FrameIdSeed<'_> {
    type Value = ([u8; FRAME_ID_CAPACITY], usize);
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_str(self)
    }
}

impl Visitor<'_> for FrameIdSeed<'_> {
    type Value = ([u8; FRAME_ID_CAPACITY], usize);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a string of at most {} bytes", self.max)
    }
    fn visit_str<E: de::Error>(self, s: &str) -> Result<Self::Value, E> {
        if s.len() > self.max.min(FRAME_ID_CAPACITY) {
            self.cell.set(Overflow::FrameId);
            return Err(E::invalid_length(s.len(), &self));
        }
        let mut buf = [0; FRAME_ID_CAPACITY];
        buf[..s.len()].copy_from_slice(s.as_bytes());
        Ok((buf, s.len()))
    }
}

/// `std_msgs/Header`: the stamp and the frame_id in place.
struct HeaderSeed<'a> {
    max: usize,
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for HeaderSeed<'_> {
    type Value = (Time, [u8; FRAME_ID_CAPACITY], usize);
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_struct("Header", &["stamp", "frame_id"], self)
    }
}

impl<'de> Visitor<'de> for HeaderSeed<'_> {
    type Value = (Time, [u8; FRAME_ID_CAPACITY], usize);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("std_msgs/Header")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let stamp: Time = seq.next_element()?.ok_or_else(|| missing(0, &self))?;
        let (buf, len) = seq
            .next_element_seed(FrameIdSeed {
                max: self.max,
                cell: self.cell,
            })?
            .ok_or_else(|| missing(1, &self))?;
        Ok((stamp, buf, len))
    }
}

/// One joint name: the model joint it names, if any.
#[derive(Clone, Copy)]
struct NameSeed<'a> {
    max: usize,
    joints: &'static [&'static str],
    cell: &'a OverflowCell,
}

impl<'de> DeserializeSeed<'de> for NameSeed<'_> {
    type Value = Option<&'static str>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_str(self)
    }
}

impl Visitor<'_> for NameSeed<'_> {
    type Value = Option<&'static str>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a joint name of at most {} bytes", self.max)
    }
    fn visit_str<E: de::Error>(self, s: &str) -> Result<Self::Value, E> {
        if s.len() > self.max {
            self.cell.set(Overflow::Name);
            return Err(E::invalid_length(s.len(), &self));
        }
        Ok(self.joints.iter().find(|j| **j == s).copied())
    }
}

/// A sequence of at most `max` elements, each decoded with `elem` and kept
/// while there is room for it in `[T; MAX_JOINTS]`.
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

impl<'de> DeserializeSeed<'de> for CommandSeed {
    type Value = Command;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Command, D::Error> {
        d.deserialize_struct(
            "JointState",
            &["header", "name", "position", "velocity", "effort"],
            self,
        )
    }
}

impl<'de> Visitor<'de> for CommandSeed {
    type Value = Command;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("sensor_msgs/JointState")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Command, A::Error> {
        let (limits, cell) = (self.limits, &self.overflow);
        let (stamp, frame_id, frame_id_len) = seq
            .next_element_seed(HeaderSeed {
                max: limits.max_string_bytes,
                cell,
            })?
            .ok_or_else(|| missing(0, &self))?;
        let (len, joint) = seq
            .next_element_seed(BoundedSeq {
                max: limits.max_elements,
                elem: NameSeed {
                    max: limits.max_string_bytes,
                    joints: self.joints,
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
        let (position_len, _) = seq
            .next_element_seed(floats())?
            .ok_or_else(|| missing(2, &self))?;
        let (len_v, first_v) = seq
            .next_element_seed(floats())?
            .ok_or_else(|| missing(3, &self))?;
        let (len_e, first_e) = seq
            .next_element_seed(floats())?
            .ok_or_else(|| missing(4, &self))?;
        Ok(Command {
            stamp,
            frame_id,
            frame_id_len,
            position_len,
            names: Names { len, joint },
            velocity: Values {
                len: len_v,
                first: first_v,
            },
            effort: Values {
                len: len_e,
                first: first_e,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Header;

    const LIM: DecodeLimits = DecodeLimits {
        max_elements: 4,
        max_string_bytes: 16,
    };
    const LEG: &[&str] = &["ankle", "hip"];

    fn seed(joints: &'static [&'static str]) -> CommandSeed {
        CommandSeed {
            limits: LIM,
            joints,
            overflow: OverflowCell::default(),
        }
    }

    fn decode(seed: CommandSeed, bytes: &[u8]) -> Result<Command, String> {
        crate::wire::decode::tests::decode_seeded(seed, bytes)
    }

    fn js(frame: &str, names: &[&str], vel: &[f64], eff: &[f64]) -> JointState {
        JointState {
            header: Header::new(Time { sec: 3, nanosec: 7 }, frame),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: vec![],
            velocity: vel.to_vec(),
            effort: eff.to_vec(),
        }
    }

    /// The fields validation reads, as owned values.
    type Fields = (
        String,
        Time,
        usize,
        Result<[usize; MAX_JOINTS], NameMismatch>,
        (usize, Vec<f64>),
        (usize, Vec<f64>),
    );

    fn fields(c: &impl CommandFields, joints: &[&str]) -> Fields {
        let (v, e) = (c.velocity(), c.effort());
        (
            c.frame_id().to_owned(),
            c.stamp(),
            c.position_len(),
            c.slots(joints),
            (v.0, v.1.to_vec()),
            (e.0, e.1.to_vec()),
        )
    }

    #[test]
    fn holds_what_validation_reads_of_the_whole_message() {
        let many: Vec<f64> = (0..10).map(f64::from).collect();
        let cases = [
            js("lqr@sim#1", &["ankle", "hip"], &[], &[1.0, 2.0]),
            js("lqr", &["hip", "ankle"], &[0.5, -0.5], &[20.0, 10.0]),
            js("", &["ankle"], &[], &[1.0]),
            js("c", &["ankle", "ankle"], &[], &[1.0, 2.0]),
            js("c", &["knee", "hip"], &[], &[1.0, 2.0]),
            js("c", &["ankle", "hip", "knee"], &[1.0], &[]),
            js("c", &[], &[], &[]),
        ];
        for m in cases {
            let c = decode(seed(LEG), &msgs::cdr::encode(&m).unwrap()).unwrap();
            assert_eq!(fields(&c, LEG), fields(&m, LEG), "{m:?}");
        }
        // Up to the sequence bound, longer lists than a model's are kept as counts.
        let lim = CommandSeed {
            limits: DecodeLimits {
                max_elements: 64,
                max_string_bytes: 16,
            },
            ..seed(LEG)
        };
        let names = vec!["hip"; 10];
        let mut m = js("c", &names, &many, &many);
        m.position = many.clone();
        let c = decode(lim, &msgs::cdr::encode(&m).unwrap()).unwrap();
        let f = fields(&c, LEG);
        assert_eq!(f.2, 10);
        assert_eq!(f.3, fields(&m, LEG).3);
        assert_eq!((f.4 .0, f.5 .0), (10, 10));
    }

    #[test]
    fn refuses_each_oversized_field_and_says_which() {
        let long_name = "n".repeat(17);
        for (m, want) in [
            (
                js(&"x".repeat(17), &["ankle"], &[], &[1.0]),
                Overflow::FrameId,
            ),
            (js("lqr", &["ankle"; 5], &[], &[1.0]), Overflow::Sequence),
            (js("lqr", &["ankle"], &[], &[1.0; 5]), Overflow::Sequence),
            (js("lqr", &[&long_name], &[], &[1.0]), Overflow::Name),
        ] {
            let bytes = msgs::cdr::encode(&m).unwrap();
            let s = seed(LEG);
            assert!(decode(s.clone(), &bytes).is_err(), "{want:?}");
            assert_eq!(s.overflow.take(), Some(want));
            assert_eq!(s.overflow.take(), None, "cleared by reading");
        }
        let mut m = js("lqr", &["ankle"], &[], &[1.0]);
        m.position = vec![0.0; 5];
        let s = seed(LEG);
        assert!(decode(s.clone(), &msgs::cdr::encode(&m).unwrap()).is_err());
        assert_eq!(s.overflow.take(), Some(Overflow::Sequence));
    }

    #[test]
    fn a_huge_sequence_is_refused() {
        let m = JointState {
            name: vec!["ankle".into(); 1_000_000],
            ..js("lqr", &[], &[], &[1.0])
        };
        let s = seed(LEG);
        assert!(decode(s.clone(), &msgs::cdr::encode(&m).unwrap()).is_err());
        assert_eq!(s.overflow.take(), Some(Overflow::Sequence));
    }

    #[test]
    fn truncated_input_is_an_error_without_an_overflow() {
        let bytes = msgs::cdr::encode(&js("lqr", &["ankle"], &[], &[1.0])).unwrap();
        let s = seed(LEG);
        assert!(decode(s.clone(), &bytes[..bytes.len() - 6]).is_err());
        assert_eq!(s.overflow.take(), None);
    }
}
