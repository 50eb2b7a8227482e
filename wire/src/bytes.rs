//! The byte form of a whole request or response (header, then the payload's `f64`s, all
//! little-endian): what travels where there is no shared memory, e.g. through a
//! `tlpm-gateway` (`docs/protocol.md`, "Over the network").

use crate::header::{REQUEST_HEADER_BYTES, RESPONSE_HEADER_BYTES};
use crate::{ErrorCode, MAGIC, MAX_BATCH, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader};

/// The largest well-formed request in bytes: a header and [`MAX_BATCH`] rows of the op with
/// the most input columns.
pub fn max_request_bytes() -> usize {
    REQUEST_HEADER_BYTES + 8 * MAX_BATCH * Op::ALL.into_iter().map(Op::input_cols).max().unwrap_or(0)
}

/// The largest well-formed response in bytes.
pub fn max_response_bytes() -> usize {
    RESPONSE_HEADER_BYTES + 8 * Op::ALL.into_iter().map(|op| op.output_len(MAX_BATCH)).max().unwrap_or(0)
}

/// `header` followed by `payload`.
pub fn encode_request(header: &RequestHeader, payload: &[f64]) -> Vec<u8> {
    let mut b = Vec::with_capacity(REQUEST_HEADER_BYTES + 8 * payload.len());
    b.extend_from_slice(&header.to_le_bytes());
    extend_f64s(&mut b, payload);
    b
}

/// `header` followed by `payload`.
pub fn encode_response(header: &ResponseHeader, payload: &[f64]) -> Vec<u8> {
    let mut b = Vec::with_capacity(RESPONSE_HEADER_BYTES + 8 * payload.len());
    b.extend_from_slice(&header.to_le_bytes());
    extend_f64s(&mut b, payload);
    b
}

/// Appends `values` little-endian (one resize, then 8-byte stores the compiler vectorises).
pub fn extend_f64s(b: &mut Vec<u8>, values: &[f64]) {
    let start = b.len();
    b.resize(start + 8 * values.len(), 0);
    for (dst, v) in b[start..].chunks_exact_mut(8).zip(values) {
        dst.copy_from_slice(&v.to_le_bytes());
    }
}

/// A request's header and its payload's bytes, or [`ErrorCode::BadLength`] if `bytes` is
/// shorter than a header or its payload is not a whole number of `f64`s (the other checks are
/// the server's).
pub fn split_request(bytes: &[u8]) -> Result<(RequestHeader, &[u8]), ErrorCode> {
    let header = RequestHeader::from_le_bytes(bytes).ok_or(ErrorCode::BadLength)?;
    let payload = &bytes[REQUEST_HEADER_BYTES..];
    if payload.len().is_multiple_of(8) { Ok((header, payload)) } else { Err(ErrorCode::BadLength) }
}

/// A response's header and payload (`None` if `bytes` is too short or not whole `f64`s).
pub fn decode_response(bytes: &[u8]) -> Option<(ResponseHeader, Vec<f64>)> {
    let header = ResponseHeader::from_le_bytes(bytes)?;
    Some((header, f64s(&bytes[RESPONSE_HEADER_BYTES..])?))
}

/// The `i`-th little-endian `f64` of `bytes` (whose length is a multiple of 8).
pub fn f64_at(bytes: &[u8], i: usize) -> f64 {
    let c = &bytes[8 * i..8 * i + 8];
    f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
}

/// The little-endian `f64`s of `bytes` (`None` unless its length is a multiple of 8).
pub fn f64s(bytes: &[u8]) -> Option<Vec<f64>> {
    if !bytes.len().is_multiple_of(8) {
        return None;
    }
    Some((0..bytes.len() / 8).map(|i| f64_at(bytes, i)).collect())
}

/// The response that refuses `request` (as far as it could be read) with `code`: no payload,
/// the request's op and sequence echoed, fingerprint 0.
pub fn refusal(request: Option<&RequestHeader>, code: ErrorCode) -> ResponseHeader {
    ResponseHeader {
        magic: MAGIC,
        version: PROTOCOL_VERSION,
        op: request.map_or(0, |h| h.op),
        error: code as u32,
        count: 0,
        queued: 0,
        sequence: request.map_or(0, |h| h.sequence),
        fingerprint: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_responses_round_trip_through_bytes() {
        let h = RequestHeader { sequence: 9, ..RequestHeader::new(Op::Ik, 1) };
        let p = [0.5, -1.0, 2.0, 1.0, 0.0, 0.0, f64::NAN];
        let bytes = encode_request(&h, &p);
        let (h2, p2) = split_request(&bytes).unwrap();
        let p2 = f64s(p2).unwrap();
        assert_eq!(h2, h);
        assert_eq!(p2[..6], p[..6]);
        assert!(p2[6].is_nan());
        let r = ResponseHeader { count: 1, queued: 3, ..refusal(Some(&h), ErrorCode::Ok) };
        assert_eq!(decode_response(&encode_response(&r, &[1.5, 2.5])), Some((r, vec![1.5, 2.5])));
        assert_eq!(r.sequence, 9);
    }

    #[test]
    fn malformed_bytes_are_refused_not_misread() {
        assert_eq!(split_request(&[0; 47]), Err(ErrorCode::BadLength));
        assert_eq!(split_request(&[0; 51]), Err(ErrorCode::BadLength));
        assert!(split_request(&[0; 56]).is_ok());
        assert_eq!(decode_response(&[0; 39]), None);
        assert_eq!(decode_response(&[0; 41]), None);
        assert_eq!(max_request_bytes(), 48 + 8 * MAX_BATCH * 13); // fk --track: 6 readings, 7 pose hints
    }
}
