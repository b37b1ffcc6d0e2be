//! CDR (XCDR1, little endian) encoding with the 4-byte RTPS encapsulation header — the exact
//! bytes of a ROS 2 serialized message (what rosbag2 stores and `rclpy.serialization` produces).
//!
//! Uses RustDDS's own CDR adapters, i.e. the same code path as the wire.

use rustdds::{
    no_key::{DeserializerAdapter, SerializerAdapter},
    CDRDeserializerAdapter, CDRSerializerAdapter, RepresentationIdentifier,
};
use serde::{de::DeserializeOwned, Serialize};

/// Encapsulation header of CDR little endian (`CDR_LE`, options 0).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// CDR errors.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Encoding failed.
    #[error("CDR encode: {0}")]
    Encode(String),
    /// Decoding failed (malformed or truncated input).
    #[error("CDR decode: {0}")]
    Decode(String),
    /// The encapsulation header is missing or not plain CDR.
    #[error("unsupported encapsulation header {0:02x?} (expected CDR_LE or CDR_BE)")]
    Encapsulation(Vec<u8>),
}

/// Serialize `value` to header + little-endian CDR body.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body =
        CDRSerializerAdapter::<T>::to_bytes(value).map_err(|e| CdrError::Encode(e.to_string()))?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Serialize `value` to header + little-endian CDR body into `out`, replacing its contents.
/// Reuses `out`'s buffer: once it has held one sample, a sample of the same size allocates
/// nothing (the encoding itself never allocates).
pub fn encode_into<T: Serialize>(value: &T, out: &mut Vec<u8>) -> Result<(), CdrError> {
    out.clear();
    out.extend_from_slice(&CDR_LE_HEADER);
    rustdds::serialization::to_writer_with_rep_id(
        &mut *out,
        value,
        RepresentationIdentifier::CDR_LE,
    )
    .map_err(|e| CdrError::Encode(e.to_string()))
}

/// The representation identifier of a header-prefixed payload, if it is plain CDR.
pub fn representation(bytes: &[u8]) -> Option<RepresentationIdentifier> {
    let id = RepresentationIdentifier::from_bytes(bytes.get(..2)?).ok()?;
    (id == RepresentationIdentifier::CDR_LE || id == RepresentationIdentifier::CDR_BE).then_some(id)
}

/// Deserialize header + CDR body (little or big endian).
pub fn decode<T: DeserializeOwned + 'static>(bytes: &[u8]) -> Result<T, CdrError> {
    let rep = representation(bytes)
        .filter(|_| bytes.len() >= 4)
        .ok_or_else(|| CdrError::Encapsulation(bytes.iter().take(4).copied().collect()))?;
    CDRDeserializerAdapter::<T>::from_bytes(&bytes[4..], rep)
        .map_err(|e| CdrError::Decode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::*;

    fn round_trip<T: RosMessage + Serialize + DeserializeOwned>(v: T) -> Vec<u8> {
        let bytes = encode(&v).unwrap();
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        let back: T = decode(&bytes).unwrap();
        assert_eq!(back, v);
        bytes
    }

    fn hdr(sec: i32, nanosec: u32, frame: &str) -> Header {
        Header::new(Time { sec, nanosec }, frame)
    }

    #[test]
    fn every_type_round_trips() {
        round_trip(Time {
            sec: -3,
            nanosec: 7,
        });
        round_trip(hdr(1, 2, "lqr"));
        round_trip(StringMsg::new("gains"));
        round_trip(JointState::single(
            hdr(1, 33_333_333, ""),
            "ankle",
            0.1,
            -0.2,
            3.5,
        ));
        round_trip(JointState::default());
        round_trip(Vector3::new(1.0, 0.0, -2.5));
        round_trip(Wrench {
            force: Vector3::new(1.0, 2.0, 3.0),
            torque: Vector3::new(4.0, 5.0, 6.0),
        });
        round_trip(WrenchStamped {
            header: hdr(5, 0, "world"),
            wrench: Wrench {
                force: Vector3::default(),
                torque: Vector3::new(1.0, 0.0, 0.0),
            },
        });
        round_trip(Clock {
            clock: Time {
                sec: 12,
                nanosec: 999_999_999,
            },
        });
        round_trip(KeyValue::new("ticks", 42));
        round_trip(DiagnosticStatus {
            level: DiagnosticStatus::WARN,
            name: "sim".into(),
            message: "late".into(),
            hardware_id: "".into(),
            values: vec![KeyValue::new("a", 1), KeyValue::new("b", "x")],
        });
        round_trip(DiagnosticArray {
            header: hdr(1, 0, ""),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::STALE,
                ..Default::default()
            }],
        });
        let b = encode(&TriggerRequest::default()).unwrap();
        assert_eq!(b, vec![0, 1, 0, 0, 0]);
        let r = TriggerResponse {
            success: true,
            message: "ok".into(),
        };
        assert_eq!(decode::<TriggerResponse>(&encode(&r).unwrap()).unwrap(), r);
        let r = SetBoolRequest { data: true };
        assert_eq!(encode(&r).unwrap(), vec![0, 1, 0, 0, 1]);
        let r = SetBoolResponse {
            success: false,
            message: "no".into(),
        };
        assert_eq!(decode::<SetBoolResponse>(&encode(&r).unwrap()).unwrap(), r);
    }

    #[test]
    fn joint_state_bytes_match_rclpy() {
        // rclpy.serialization.serialize_message(JointState(header=Header(stamp=Time(sec=1,
        // nanosec=2), frame_id='a'), name=['ankle'], position=[1.5], velocity=[], effort=[]))
        let js = JointState {
            header: hdr(1, 2, "a"),
            name: vec!["ankle".into()],
            position: vec![1.5],
            velocity: vec![],
            effort: vec![],
        };
        let expected: Vec<u8> = vec![
            0, 1, 0, 0, // encapsulation
            1, 0, 0, 0, 2, 0, 0, 0, // stamp
            2, 0, 0, 0, b'a', 0, 0, 0, // frame_id "a\0" + pad to 4
            1, 0, 0, 0, 6, 0, 0, 0, b'a', b'n', b'k', b'l', b'e', 0, // name
            0, 0, // pad to 4
            1, 0, 0, 0, // position len
            0, 0, 0, 0, // pad: f64 aligned to 8 relative to the body start
            0, 0, 0, 0, 0, 0, 0xf8, 0x3f, // 1.5
            0, 0, 0, 0, // velocity len
            0, 0, 0, 0, // effort len
        ];
        assert_eq!(encode(&js).unwrap(), expected);
    }

    #[test]
    fn encode_into_writes_what_encode_writes() {
        let js = JointState::single(hdr(3, 4, "sim"), "ankle", 0.5, -1.0, 2.0);
        let mut buf = vec![9; 3];
        encode_into(&js, &mut buf).unwrap();
        assert_eq!(buf, encode(&js).unwrap());
        encode_into(&StringMsg::new("x"), &mut buf).unwrap();
        assert_eq!(buf, encode(&StringMsg::new("x")).unwrap());
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(decode::<JointState>(&[]).is_err());
        assert!(decode::<JointState>(&[0, 1, 0, 0, 1, 2]).is_err());
        assert!(decode::<JointState>(&[9, 9, 0, 0, 0, 0, 0, 0]).is_err());
        let mut b = encode(&StringMsg::new("x")).unwrap();
        b[4] = 0xff; // absurd length
        assert!(decode::<StringMsg>(&b).is_err());
    }
}
