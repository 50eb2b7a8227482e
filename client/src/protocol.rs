//! The wire protocol of the tlpm service (see `docs/protocol.md`).
//!
//! One iceoryx2 request-response service per robot: `tlpm/<name>`, request and response
//! payloads are `[f64]` slices of structure-of-arrays columns, and both carry a `#[repr(C)]`
//! user header with an explicit type name, so that other languages can open the service.

use faer::{MatMut, MatRef};
use iceoryx2::prelude::ZeroCopySend;
use tlpm_core::geometry::PARAM_VALUES;
use tlpm_core::{Geometry, GeometryParams, TrackParams, batch};

/// Protocol version; a request of another version gets [`ErrorCode::BadVersion`].
pub const PROTOCOL_VERSION: u32 = 1;
/// `"TLPM"` little-endian: the first field of every header.
pub const MAGIC: u32 = u32::from_le_bytes(*b"TLPM");
/// Largest batch a request may carry.
pub const MAX_BATCH: usize = 65_536;

/// The operation a request asks for.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// Inverse kinematics: 7 columns in, `l1..3, phi1..3, status` out.
    Ik = 1,
    /// Every assembly mode: 6 columns in, 16 slots × (7 + status) and `count` input statuses out.
    FkAll = 2,
    /// Tracking FK: 6 input + 7 hint columns in, `x..qz, status` out.
    FkTrack = 3,
    /// Jacobian: 7 columns in, 41 + status out.
    Jacobian = 4,
    /// Interference: 7 columns in, 17 + status out.
    Check = 5,
    /// Server information: no payload in; the geometry out (see [`INFO_LEN`]).
    Info = 6,
}

impl Op {
    /// From the wire value.
    pub fn from_u32(v: u32) -> Option<Op> {
        Some(match v {
            1 => Op::Ik,
            2 => Op::FkAll,
            3 => Op::FkTrack,
            4 => Op::Jacobian,
            5 => Op::Check,
            6 => Op::Info,
            _ => return None,
        })
    }

    /// Input columns per row.
    pub fn input_cols(self) -> usize {
        match self {
            Op::Ik | Op::Jacobian | Op::Check => 7,
            Op::FkAll => 6,
            Op::FkTrack => 13,
            Op::Info => 0,
        }
    }

    /// Response payload length for `count` rows.
    pub fn output_len(self, count: usize) -> usize {
        match self {
            Op::Ik => 7 * count,
            Op::FkAll => 16 * count * 8 + count,
            Op::FkTrack => 8 * count,
            Op::Jacobian => 42 * count,
            Op::Check => 18 * count,
            Op::Info => INFO_LEN,
        }
    }
}

/// Request-level outcome in [`ResponseHeader::error`].
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorCode {
    /// Answered; per-row flags are in the status column.
    Ok = 0,
    /// The header does not start with [`MAGIC`].
    BadMagic = 1,
    /// Another [`PROTOCOL_VERSION`].
    BadVersion = 2,
    /// Not an [`Op`].
    UnknownOp = 3,
    /// The payload length is not `count × input columns`.
    BadLength = 4,
    /// `count` is above [`MAX_BATCH`].
    TooLarge = 5,
    /// The request names a geometry fingerprint other than the server's.
    GeometryMismatch = 6,
    /// The server could not allocate the response.
    Internal = 7,
}

impl ErrorCode {
    /// From the wire value.
    pub fn from_u32(v: u32) -> ErrorCode {
        match v {
            0 => ErrorCode::Ok,
            1 => ErrorCode::BadMagic,
            2 => ErrorCode::BadVersion,
            3 => ErrorCode::UnknownOp,
            4 => ErrorCode::BadLength,
            5 => ErrorCode::TooLarge,
            6 => ErrorCode::GeometryMismatch,
            _ => ErrorCode::Internal,
        }
    }
}

/// The request's user header.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("TlpmRequestHeader")]
pub struct RequestHeader {
    /// [`MAGIC`].
    pub magic: u32,
    /// [`PROTOCOL_VERSION`].
    pub version: u32,
    /// An [`Op`] value.
    pub op: u32,
    /// Rows in the payload.
    pub count: u32,
    /// Chosen by the client, echoed in the response.
    pub sequence: u64,
    /// The geometry the client expects (0: any).
    pub fingerprint: u64,
    /// The requester's wake-up id: nonzero asks the server to notify the listener named
    /// [`wake_listener_name`]`(wake_id)` on the [`wake_service_name`] event service once the
    /// response is sent; 0 asks for no notification (the client polls).
    pub wake_id: u64,
}

/// The response's user header.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("TlpmResponseHeader")]
pub struct ResponseHeader {
    /// [`MAGIC`].
    pub magic: u32,
    /// [`PROTOCOL_VERSION`].
    pub version: u32,
    /// The request's op.
    pub op: u32,
    /// An [`ErrorCode`] value.
    pub error: u32,
    /// Rows answered.
    pub count: u32,
    /// Reserved.
    pub reserved: u32,
    /// The request's sequence id.
    pub sequence: u64,
    /// The server's geometry fingerprint.
    pub fingerprint: u64,
}

/// Length of the [`Op::Info`] payload: the 26 geometry values in the TOML contract's key
/// order (lengths in mm, angles in radians, the three `eta` and `modes` entries each, modes as
/// ±1.0), then the fingerprint's low and high 32 bits, then [`MAX_BATCH`].
pub const INFO_LEN: usize = PARAM_VALUES + 3;

/// The [`Op::Info`] payload of a geometry.
pub fn info_payload(g: &tlpm_core::Geometry) -> [f64; INFO_LEN] {
    let fp = g.fingerprint();
    let mut v = [0.0; INFO_LEN];
    v[..PARAM_VALUES].copy_from_slice(&g.params().to_values());
    v[PARAM_VALUES] = (fp & 0xffff_ffff) as f64;
    v[PARAM_VALUES + 1] = (fp >> 32) as f64;
    v[PARAM_VALUES + 2] = MAX_BATCH as f64;
    v
}

/// The geometry of an [`Op::Info`] payload, and the fingerprint it states.
pub fn geometry_from_info(v: &[f64]) -> Option<(tlpm_core::Geometry, u64)> {
    if v.len() != INFO_LEN {
        return None;
    }
    let values: [f64; PARAM_VALUES] = v[..PARAM_VALUES].try_into().ok()?;
    let g = tlpm_core::Geometry::new(GeometryParams::from_values(&values)).ok()?;
    let fp = (v[PARAM_VALUES] as u64) | ((v[PARAM_VALUES + 1] as u64) << 32);
    Some((g, fp))
}

/// Longest service name.
pub const MAX_SERVICE_NAME: usize = 64;

/// Checks a tlpm service name: 1 to [`MAX_SERVICE_NAME`] ASCII letters, digits, `_`, `-` and
/// `.`, starting with a letter, digit or `_`. (iceoryx2 itself accepts far more, including `/`
/// and control characters, which would let a name reach into another service's namespace
/// `tlpm/<name>/…` or garble logs.)
pub fn check_service_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > MAX_SERVICE_NAME {
        return Err(format!("`{}`: a service name has 1 to {MAX_SERVICE_NAME} characters", name.escape_debug()));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))) {
        return Err(format!(
            "`{}`: `{}` is not allowed in a service name (letters, digits, _, - and . only)",
            name.escape_debug(),
            c.escape_debug()
        ));
    }
    if name.starts_with(['-', '.']) {
        return Err(format!("`{name}`: a service name starts with a letter, a digit or _"));
    }
    Ok(())
}

/// The iceoryx2 node name of the server of `name` (so that tools and tests can find it).
pub fn server_node_name(name: &str) -> String {
    format!("tlpm-server/{name}")
}

/// The iceoryx2 node name of a client of `name`.
pub fn client_node_name(name: &str) -> String {
    format!("tlpm-client/{name}")
}

/// The iceoryx2 service name of a tlpm service called `name`.
pub fn service_name(name: &str) -> String {
    format!("tlpm/{name}")
}

/// The event service on which clients tell the server that a request is waiting
/// (`tlpm/<name>/requests`; the server listens, clients notify).
pub fn request_event_name(name: &str) -> String {
    format!("tlpm/{name}/requests")
}

/// The event service on which the server wakes the client that asked (`tlpm/<name>/wake`; the
/// server notifies one listener per response, each client listens on its own port).
pub fn wake_service_name(name: &str) -> String {
    format!("tlpm/{name}/wake")
}

/// The listener port name of the client whose header carries `wake_id`.
pub fn wake_listener_name(wake_id: u64) -> String {
    format!("tlpm-client-{wake_id:016x}")
}

/// Scratch buffers reused across requests (no allocation per request once warmed up).
#[derive(Default)]
pub struct Scratch {
    status: Vec<u32>,
    slot_status: Vec<u32>,
}

fn statuses_to_f64(st: &[u32], out: &mut [f64]) {
    for (o, s) in out.iter_mut().zip(st) {
        *o = *s as f64;
    }
}

/// Rows below which a request runs on one thread: about 150 µs of kernel work per half. A
/// hand-off to a sleeping thread costs tens of µs on a VM, and a waiting client may hold the
/// other core: measured on the 2-core VM, splitting 4096 IK rows (≈90 µs) made the service
/// time worse (105 → 157 µs), splitting 65 536 rows made it better (2.3 → 1.7 ms).
fn min_split_rows(op: Op) -> usize {
    match op {
        Op::Ik => 6144,
        Op::FkTrack => 2048,
        Op::Jacobian | Op::Check => 1024,
        Op::FkAll => 16,
        Op::Info => usize::MAX,
    }
}

/// Runs one validated request: `input` (`count × op.input_cols()` SoA) → `out`
/// (`op.output_len(count)`).
///
/// Large batches are cut into row ranges run with `rayon::join` on the current rayon pool (the
/// server runs inside its own pool of `--threads`; elsewhere the global pool). Each row is
/// computed by the same kernel code whichever range it falls in, so the result does not depend
/// on the split.
pub fn compute(g: &Geometry, op: Op, count: usize, input: &[f64], out: &mut [f64], scratch: &mut Scratch) {
    let n = count;
    scratch.status.resize(n, 0);
    let st = &mut scratch.status[..];
    let split = if rayon::current_num_threads() > 1 { min_split_rows(op) } else { usize::MAX };
    match op {
        Op::Ik | Op::Jacobian | Op::Check => {
            let k = op.output_len(1) - 1;
            let (cols, status) = out.split_at_mut(k * n);
            let pm = MatRef::from_column_major_slice(input, n, 7);
            let om = MatMut::from_column_major_slice_mut(cols, n, k);
            split_rows(pm, None, om, 1, st, None, split, &|x, _, o, _, s| {
                let r = match op {
                    Op::Ik => batch::ik(g, x, o, s),
                    Op::Jacobian => batch::jacobian(g, x, o, s),
                    _ => batch::check(g, x, o, s),
                };
                r.expect("shapes are checked by validate");
            });
            statuses_to_f64(st, status);
        }
        Op::FkTrack => {
            let (cols, status) = out.split_at_mut(7 * n);
            let (inp, hints) = input.split_at(6 * n);
            let xm = MatRef::from_column_major_slice(inp, n, 6);
            let hm = MatRef::from_column_major_slice(hints, n, 7);
            let om = MatMut::from_column_major_slice_mut(cols, n, 7);
            split_rows(xm, Some(hm), om, 1, st, None, split, &|x, h, o, _, s| {
                let h = h.expect("hints");
                batch::fk_track(g, x, h, &TrackParams::default(), o, s).expect("shapes are checked by validate");
            });
            statuses_to_f64(st, status);
        }
        Op::FkAll => {
            let slots = batch::FK_SLOTS * n;
            scratch.slot_status.resize(slots, 0);
            let (poses, rest) = out.split_at_mut(7 * slots);
            let (slot_out, status) = rest.split_at_mut(slots);
            let xm = MatRef::from_column_major_slice(input, n, 6);
            let om = MatMut::from_column_major_slice_mut(poses, slots, 7);
            let slot_st = Some(&mut scratch.slot_status[..]);
            split_rows(xm, None, om, batch::FK_SLOTS, st, slot_st, split, &|x, _, o, ss, s| {
                batch::fk_all(g, x, o, ss.expect("slot statuses"), s).expect("shapes are checked by validate");
            });
            statuses_to_f64(&scratch.slot_status, slot_out);
            statuses_to_f64(st, status);
        }
        Op::Info => out[..INFO_LEN].copy_from_slice(&info_payload(g)),
    }
}

/// The kernel call on one row range: input rows, hint rows, output rows (`per_row` output rows
/// per input row), per-output-row statuses, per-input-row statuses.
type RangeKernel<'k> =
    dyn Fn(MatRef<'_, f64>, Option<MatRef<'_, f64>>, MatMut<'_, f64>, Option<&mut [u32]>, &mut [u32]) + Sync + 'k;

/// Halves the row range until it is below `min_rows`, running the halves with `rayon::join`.
#[allow(clippy::too_many_arguments)]
fn split_rows(
    x: MatRef<'_, f64>,
    h: Option<MatRef<'_, f64>>,
    out: MatMut<'_, f64>,
    per_row: usize,
    st: &mut [u32],
    out_st: Option<&mut [u32]>,
    min_rows: usize,
    kernel: &RangeKernel<'_>,
) {
    let n = st.len();
    if n / 2 < min_rows {
        kernel(x, h, out, out_st, st);
        return;
    }
    // A multiple of 8 rows: every SIMD width's lanes stay full in the first half.
    let mid = (n / 2 + 7) & !7;
    let (x1, x2) = (x.subrows(0, mid), x.subrows(mid, n - mid));
    let (h1, h2) = (h.map(|h| h.subrows(0, mid)), h.map(|h| h.subrows(mid, n - mid)));
    let (o1, o2) = out.split_at_row_mut(mid * per_row);
    let (s1, s2) = st.split_at_mut(mid);
    let (os1, os2) = match out_st {
        Some(os) => {
            let (a, b) = os.split_at_mut(mid * per_row);
            (Some(a), Some(b))
        }
        None => (None, None),
    };
    rayon::join(
        || split_rows(x1, h1, o1, per_row, s1, os1, min_rows, kernel),
        || split_rows(x2, h2, o2, per_row, s2, os2, min_rows, kernel),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_are_checked() {
        for ok in ["tlpm", "robot-1", "a.b_c", "_x", &"x".repeat(64)] {
            assert!(check_service_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", "a/b", "../x", "-x", ".x", "a b", "a\nb", "é", &"x".repeat(65)] {
            assert!(check_service_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn headers_have_the_documented_layout() {
        assert_eq!(std::mem::size_of::<RequestHeader>(), 40);
        assert_eq!(std::mem::size_of::<ResponseHeader>(), 40);
        assert_eq!(MAGIC, 0x4d50_4c54);
    }

    #[test]
    fn info_payload_round_trips_the_geometry_and_fingerprint() {
        let g = Geometry::from_toml_str("L = 250\nalpha1_deg = 80\nmodes = [1, -1, 1]").unwrap();
        let (back, fp) = geometry_from_info(&info_payload(&g)).unwrap();
        assert_eq!(back, g);
        assert_eq!(fp, g.fingerprint());
    }

    /// A batch split over two threads gives the same bits as on one thread, for every op
    /// (sizes above each op's split threshold, odd so that the halves are uneven).
    #[test]
    fn split_batches_equal_the_single_thread_result() {
        use tlpm_core::testdata::{pose_columns, sample_poses};
        let g = Geometry::default();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for (op, n) in
            [(Op::Ik, 13_001), (Op::Jacobian, 2_051), (Op::Check, 2_051), (Op::FkTrack, 4_099), (Op::FkAll, 37)]
        {
            assert!(n / 2 >= min_split_rows(op), "{op:?} would not split");
            let poses = pose_columns(&sample_poses(n, 5, 120.0, 0.3));
            let mut ik = vec![0.0; Op::Ik.output_len(n)];
            compute(&g, Op::Ik, n, &poses, &mut ik, &mut Scratch::default());
            let input: Vec<f64> = match op {
                Op::Ik | Op::Jacobian | Op::Check => poses.clone(),
                Op::FkAll => ik[..6 * n].to_vec(),
                _ => ik[..6 * n].iter().chain(&poses).copied().collect(),
            };
            let run = |pool: &rayon::ThreadPool| {
                let mut out = vec![0.0; op.output_len(n)];
                pool.install(|| compute(&g, op, n, &input, &mut out, &mut Scratch::default()));
                out
            };
            let (a, b) = (run(&one), run(&two));
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{op:?}: split result differs");
            assert!(a[a.len() - n..].contains(&0.0), "{op:?}: some rows are valid");
        }
    }
}
