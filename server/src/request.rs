//! The request path as pure functions: what the server makes of a request ([`validate`],
//! [`plan`]), the answer it writes ([`respond`]), and the same path on raw bytes with the
//! invariants every response keeps ([`check_request_bytes`], for the fuzz target and the
//! property tests).

use tlpm_core::Geometry;
use tlpm_core::batch::{FK_SLOTS, POSE_COLS};
use tlpm_core::ops::{Join, Scratch};
use tlpm_wire::header::REQUEST_HEADER_BYTES;
use tlpm_wire::{
    ErrorCode, MAGIC, MAX_BATCH, MIN_PROTOCOL_VERSION, Op, PROTOCOL_VERSION, RequestHeader, ResponseHeader,
    info_payload,
};

/// Why a request is refused; the error code goes back in the response header.
pub fn validate(h: &RequestHeader, payload_len: usize, fingerprint: u64) -> Result<Op, ErrorCode> {
    if h.magic != MAGIC {
        return Err(ErrorCode::BadMagic);
    }
    if !(MIN_PROTOCOL_VERSION..=PROTOCOL_VERSION).contains(&h.version) {
        return Err(ErrorCode::BadVersion);
    }
    let op = Op::from_u32(h.op).ok_or(ErrorCode::UnknownOp)?;
    let opts = h.options().map_err(|_| ErrorCode::BadOptions)?;
    if !op.kernel().map_or(opts.is_none(), |k| k.accepts(&opts)) {
        return Err(ErrorCode::BadOptions);
    }
    if h.fingerprint != 0 && h.fingerprint != fingerprint {
        return Err(ErrorCode::GeometryMismatch);
    }
    let count = h.count as usize;
    if count > MAX_BATCH {
        return Err(ErrorCode::TooLarge);
    }
    // (INFO has no input columns: its payload must be empty, whatever the count.)
    if payload_len != op.input_len(count) {
        return Err(ErrorCode::BadLength);
    }
    Ok(op)
}

/// What the server makes of a request: the verdict of [`validate`] and the length of the
/// response payload to loan (0 for a refused request).
pub fn plan(h: &RequestHeader, payload_len: usize, fingerprint: u64) -> (Result<Op, ErrorCode>, usize) {
    let verdict = validate(h, payload_len, fingerprint);
    let len = verdict.map_or(0, |op| op.output_len(h.count as usize));
    (verdict, len)
}

/// Answers one request whose response payload `out` was loaned after [`plan`]: runs the kernels
/// when the request is valid and `out` has the planned length (else [`ErrorCode::Internal`]),
/// and returns the response header. Total: any header and payload get a header back, and a
/// refused request gets an error code and `count = 0`.
///
/// A batch with halves of at least [`min_half_rows`](crate::helpers::min_half_rows) rows is
/// split, its halves run by `join` (the server's [`Helpers`](crate::helpers::Helpers); the same
/// results bit for bit wherever each half runs).
#[allow(clippy::too_many_arguments)]
pub fn respond(
    g: &Geometry,
    fingerprint: u64,
    h: &RequestHeader,
    verdict: Result<Op, ErrorCode>,
    payload: &[f64],
    out: &mut [f64],
    scratch: &mut Scratch,
    join: &dyn Join,
) -> ResponseHeader {
    let err = match verdict {
        Ok(op) if out.len() == op.output_len(h.count as usize) && payload.len() == op.input_len(h.count as usize) => {
            match op.kernel() {
                Some(k) => {
                    let min = crate::helpers::min_half_rows(k);
                    k.run_split_with(g, &options_of(h), h.count as usize, payload, out, scratch, min, join);
                }
                None => out.copy_from_slice(&info_payload(g)),
            }
            ErrorCode::Ok
        }
        Ok(_) => {
            // (Never planned so: the payload is not cleared when loaned, so write it.)
            out.fill(f64::NAN);
            ErrorCode::Internal
        }
        Err(e) => e,
    };
    response_header(h, fingerprint, err)
}

/// The options of a request that [`validate`] accepted.
fn options_of(h: &RequestHeader) -> tlpm_core::ops::Options {
    h.options().unwrap_or_default()
}

/// The header answering `h` with `err`: `count` echoes the request's when it was answered, 0
/// when it was refused; the version is the request's when this server speaks it, else its own.
fn response_header(h: &RequestHeader, fingerprint: u64, err: ErrorCode) -> ResponseHeader {
    let known = (MIN_PROTOCOL_VERSION..=PROTOCOL_VERSION).contains(&h.version);
    ResponseHeader {
        magic: MAGIC,
        version: if known { h.version } else { PROTOCOL_VERSION },
        op: h.op,
        error: err as u32,
        count: if err == ErrorCode::Ok { h.count } else { 0 },
        queued: 0,
        sequence: h.sequence,
        fingerprint,
    }
}

/// Kernel work on one core (ns) of each range of a large batch that [`respond_in_ranges`]
/// answers range by range: what a small request from another client may wait at most (half
/// of it when the range is split over a helper).
pub const RANGE_NS: u64 = 150_000;

/// Rows per range of a large batch of `k` (a multiple of 8: the ranges keep the SIMD lanes
/// aligned, so the result equals one run bit for bit).
pub fn range_rows(k: tlpm_core::ops::Kernel) -> usize {
    ((RANGE_NS / k.ns_per_row().max(1)) as usize).max(8).next_multiple_of(8)
}

/// [`respond`], with a batch of at least two ranges ([`range_rows`]) computed range by range
/// and `between` called after each range but the last (the server answers other clients'
/// small requests there). The response equals [`respond`]'s bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn respond_in_ranges(
    g: &Geometry,
    fingerprint: u64,
    h: &RequestHeader,
    verdict: Result<Op, ErrorCode>,
    payload: &[f64],
    out: &mut [f64],
    scratch: &mut Scratch,
    join: &dyn Join,
    between: &mut dyn FnMut(),
) -> ResponseHeader {
    let n = h.count as usize;
    let ranged = verdict
        .ok()
        .and_then(|op| op.kernel())
        .filter(|&k| n >= 2 * range_rows(k) && out.len() == k.output_len(n) && payload.len() == k.input_cols() * n);
    let Some(k) = ranged else { return respond(g, fingerprint, h, verdict, payload, out, scratch, join) };
    let (step, min) = (range_rows(k), crate::helpers::min_half_rows(k));
    let opts = options_of(h);
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + step).min(n);
        k.run_rows_with(g, &opts, n, r0..r1, payload, out, scratch, min, join);
        r0 = r1;
        if r0 < n {
            between();
        }
    }
    response_header(h, fingerprint, ErrorCode::Ok)
}

/// Decodes a request from raw bytes as a fuzzer or a hostile client could lay them out: the
/// first 48 bytes are the [`RequestHeader`] (little-endian fields), the rest `f64`s (a ragged
/// tail is ignored, as iceoryx2 would never deliver one).
pub fn decode_raw(bytes: &[u8]) -> Option<(RequestHeader, Vec<f64>)> {
    let h = RequestHeader::from_le_bytes(bytes)?;
    let payload = bytes[REQUEST_HEADER_BYTES..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    Some((h, payload))
}

/// The whole request path of the server on raw bytes, with the invariants every response must
/// keep (used by the fuzz target and the proptest): `Err` names a broken invariant.
pub fn check_request_bytes(g: &Geometry, bytes: &[u8]) -> Result<(), String> {
    let Some((h, payload)) = decode_raw(bytes) else { return Ok(()) };
    let fp = g.fingerprint();
    let (verdict, len) = plan(&h, payload.len(), fp);
    if len > MAX_BATCH * Op::FkAll.output_len(1) {
        return Err(format!("planned a response of {len} values"));
    }
    let mut out = vec![f64::NAN; len];
    let r = respond(g, fp, &h, verdict, &payload, &mut out, &mut Scratch::default(), &tlpm_core::ops::Serial);
    if r.sequence != h.sequence || r.op != h.op || r.fingerprint != fp || r.magic != MAGIC {
        return Err(format!("response header does not echo the request: {r:?}"));
    }
    match verdict {
        Err(code) => {
            if r.error != code as u32 || code == ErrorCode::Ok || r.count != 0 {
                return Err(format!("refused request answered as {r:?}"));
            }
        }
        Ok(op) => {
            if r.error != ErrorCode::Ok as u32 || r.count != h.count {
                return Err(format!("valid request answered as {r:?}"));
            }
            let n = h.count as usize;
            let statuses = match op {
                Op::Info => &out[..0],
                // The slots' statuses, then the rows'.
                Op::FkAll => &out[(POSE_COLS * FK_SLOTS * n).min(out.len())..],
                _ => &out[out.len() - n..],
            };
            if let Some(bad) = statuses.iter().find(|s| !(s.fract() == 0.0 && **s >= 0.0 && **s < 4096.0)) {
                return Err(format!("{op:?}: status {bad} is not a set of flags"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tlpm_core::ops::Kernel;

    fn header(op: u32, count: u32) -> RequestHeader {
        RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, op, count, ..Default::default() }
    }

    #[test]
    fn malformed_requests_get_their_error_code() {
        let fp = 42;
        assert_eq!(validate(&header(1, 2), 14, fp), Ok(Op::Ik));
        assert_eq!(validate(&RequestHeader { magic: 7, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadMagic));
        assert_eq!(validate(&RequestHeader { version: 9, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadVersion));
        assert_eq!(validate(&header(99, 2), 14, fp), Err(ErrorCode::UnknownOp));
        assert_eq!(validate(&header(1, 3), 14, fp), Err(ErrorCode::BadLength));
        assert_eq!(validate(&header(1, 70_000), 7 * 70_000, fp), Err(ErrorCode::TooLarge));
        assert_eq!(
            validate(&RequestHeader { fingerprint: 5, ..header(1, 2) }, 14, fp),
            Err(ErrorCode::GeometryMismatch)
        );
        assert_eq!(validate(&header(6, 0), 0, fp), Ok(Op::Info));
        assert_eq!(validate(&header(6, 0), 3, fp), Err(ErrorCode::BadLength));
        // Version 5's options: working modes on IK only, no unknown bits; version 4 has none.
        let modes = tlpm_core::ops::Options::with_modes([1, -1, 1]).unwrap().to_bits();
        assert_eq!(validate(&RequestHeader { options: modes, ..header(1, 2) }, 14, fp), Ok(Op::Ik));
        assert_eq!(validate(&RequestHeader { options: modes, ..header(4, 2) }, 14, fp), Err(ErrorCode::BadOptions));
        assert_eq!(validate(&RequestHeader { options: modes, ..header(6, 0) }, 0, fp), Err(ErrorCode::BadOptions));
        assert_eq!(validate(&RequestHeader { options: 0x10, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadOptions));
        assert_eq!(validate(&RequestHeader { options: 0x10, version: 4, ..header(1, 2) }, 14, fp), Ok(Op::Ik));
        assert_eq!(validate(&RequestHeader { version: 3, ..header(1, 2) }, 14, fp), Err(ErrorCode::BadVersion));
    }

    /// A request with working modes is answered as the in-process kernel with those modes, and
    /// a version-4 request's leftover `reserved` word is not read as options.
    #[test]
    fn requests_honour_their_options_and_version_4_has_none() {
        let g = Geometry::default();
        let pose = [10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0];
        let opts = tlpm_core::ops::Options::with_modes([-1, 1, -1]).unwrap();
        let answer = |h: RequestHeader| {
            let mut out = vec![0.0; 7];
            let r = respond(
                &g,
                g.fingerprint(),
                &h,
                validate(&h, 7, g.fingerprint()),
                &pose,
                &mut out,
                &mut Scratch::default(),
                &tlpm_core::ops::Serial,
            );
            (r, out)
        };
        let (r5, with_modes) = answer(RequestHeader { options: opts.to_bits(), ..header(1, 1) });
        let mut want = vec![0.0; 7];
        Kernel::Ik.run_split(&g, &opts, 1, &pose, &mut want, &mut Scratch::default());
        assert_eq!((r5.error, r5.version), (0, PROTOCOL_VERSION));
        assert_eq!(
            with_modes.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let (r4, old) = answer(RequestHeader { options: opts.to_bits(), version: 4, ..header(1, 1) });
        let mut plain = vec![0.0; 7];
        Kernel::Ik.run(&g, 1, &pose, &mut plain, &mut Scratch::default());
        assert_eq!((r4.error, r4.version), (0, 4));
        assert_eq!(
            old.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            plain.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_ne!(old[..6], with_modes[..6], "the modes change the answer");
    }

    /// Little-endian bytes of a header and payload, as [`decode_raw`] reads them.
    fn encode(h: &RequestHeader, payload: &[f64]) -> Vec<u8> {
        let mut b = h.to_le_bytes().to_vec();
        for x in payload {
            b.extend(x.to_le_bytes());
        }
        b
    }

    #[test]
    fn decode_raw_reads_back_what_encode_wrote() {
        let h = RequestHeader { sequence: 77, wake_id: 5, ..header(4, 1) };
        let p = [1.5, -0.0, f64::NAN, 3.0, 0.0, 1.0, 0.0];
        let (back, payload) = decode_raw(&encode(&h, &p)).unwrap();
        assert_eq!(back, h);
        assert!(payload.iter().zip(&p).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(decode_raw(&[0; 39]).is_none());
        check_request_bytes(&Geometry::default(), &encode(&h, &p)).unwrap();
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, ..Default::default() })]

        /// Near-valid requests (arbitrary header fields around the valid ones, payload lengths
        /// around `count × columns`, arbitrary payload bits) through the server's request path:
        /// no panic, every refused request gets its error code and `count = 0`, every accepted
        /// one a status word per row.
        #[test]
        fn no_request_bytes_panic_the_server(
            magic_ok in proptest::bool::weighted(0.9),
            version_ok in proptest::bool::weighted(0.9),
            op in 0u32..9,
            count in proptest::prop_oneof![0u32..70, proptest::prelude::any::<u32>()],
            fingerprint in proptest::prop_oneof![proptest::strategy::Just(0u64), proptest::strategy::Just(1u64), proptest::prelude::any::<u64>()],
            extra in -3i64..4,
            options in proptest::prop_oneof![proptest::strategy::Just(0u32), 0u32..40, proptest::prelude::any::<u32>()],
            bits in proptest::collection::vec(proptest::prelude::any::<u64>(), 0..64),
        ) {
            let g = Geometry::default();
            let fp = g.fingerprint();
            let h = RequestHeader {
                magic: if magic_ok { MAGIC } else { 0x1234 },
                version: if version_ok { PROTOCOL_VERSION } else { 7 },
                op,
                count,
                fingerprint: match fingerprint { 0 => 0, 1 => fp, other => other },
                options,
                ..Default::default()
            };
            let cols = Op::from_u32(op).map_or(7, |o| o.input_cols()) as i64;
            let len = ((count.min(70) as i64) * cols + extra).max(0) as usize;
            let payload: Vec<f64> = (0..len).map(|i| f64::from_bits(bits.get(i % bits.len().max(1)).copied().unwrap_or(0))).collect();
            let verdict = validate(&h, payload.len(), fp);
            if let Err(code) = verdict {
                proptest::prop_assert!(code != ErrorCode::Ok);
            }
            if let Err(broken) = check_request_bytes(&g, &encode(&h, &payload)) {
                proptest::prop_assert!(false, "{}", broken);
            }
        }

        /// Entirely arbitrary bytes (the fuzz target's input space).
        #[test]
        fn arbitrary_bytes_keep_the_response_invariants(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
            if let Err(broken) = check_request_bytes(&Geometry::default(), &bytes) {
                proptest::prop_assert!(false, "{}", broken);
            }
        }
    }

    #[test]
    fn compute_writes_the_kernels_results_and_statuses() {
        let g = Geometry::default();
        let input = [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut out = vec![0.0; Op::Ik.output_len(2)];
        Kernel::Ik.run_split(&g, &tlpm_core::ops::Options::NONE, 2, &input, &mut out, &mut Scratch::default());
        assert!(out[0].abs() < 1e-12);
        assert_eq!(out[12], 0.0);
        assert_eq!(out[13], tlpm_core::Status::INVALID_INPUT.0 as f64);
    }
}
