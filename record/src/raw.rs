//! A RustDDS deserializer adapter that keeps the serialized bytes instead of decoding them.
//!
//! RustDDS strips the 4-byte encapsulation header and passes the representation identifier
//! separately; [`RawCdr`] puts the header back (identifier + two zero option bytes), giving the
//! payload exactly as a ROS 2 serialized message.

use std::convert::Infallible;

use rustdds::{no_key, RepresentationIdentifier};

/// A serialized message: encapsulation header + CDR body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawCdr(pub Vec<u8>);

/// Adapter for `create_simple_datareader_no_key::<RawCdr, RawAdapter>`.
pub struct RawAdapter;

/// Its (trivial) decoder.
#[derive(Clone, Copy, Debug)]
pub struct RawDecoder;

const ENCODINGS: [RepresentationIdentifier; 2] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
];

impl no_key::DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = Infallible;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl no_key::DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> no_key::Decode<'de, RawCdr> for RawDecoder {
    type Error = Infallible;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, Infallible> {
        Ok(RawCdr(with_header(input_bytes, encoding)))
    }
}

/// `encoding` bytes + `[0, 0]` options + `body`.
pub fn with_header(body: &[u8], encoding: RepresentationIdentifier) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&encoding.to_bytes());
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(body);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustdds::no_key::Decode;

    #[test]
    fn restores_the_header() {
        let m = msgs::StringMsg::new("lqr");
        let full = msgs::cdr::encode(&m).unwrap();
        let raw = RawDecoder
            .decode_bytes(&full[4..], RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(raw.0, full);
        assert_eq!(msgs::cdr::decode::<msgs::StringMsg>(&raw.0).unwrap(), m);
    }
}
