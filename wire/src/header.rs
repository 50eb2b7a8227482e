//! The user headers of requests and responses.

use iceoryx2::prelude::ZeroCopySend;

/// Protocol version of the requests this build sends. Version 4 added the world and tool
/// frames to the INFO payload (and poses in the world frame to every op); version 5 the
/// request's [`RequestHeader::options`] word (IK's working modes), which version 4 called
/// `reserved` and sent as zero.
///
/// The compatibility rule: a server answers every version from [`MIN_PROTOCOL_VERSION`] to
/// [`PROTOCOL_VERSION`], each in its own terms (a version-4 request has no options, whatever
/// its `reserved` word holds) and with the request's version in the response header; any other
/// version gets [`ErrorCode::BadVersion`](crate::ErrorCode::BadVersion). A client of version
/// 5 talking to a version-4 server gets `BadVersion` when it connects.
pub const PROTOCOL_VERSION: u32 = 5;
/// The oldest request version a server of this build answers (see [`PROTOCOL_VERSION`]).
pub const MIN_PROTOCOL_VERSION: u32 = 4;
/// `"TLPM"` little-endian: the first field of every header.
pub const MAGIC: u32 = u32::from_le_bytes(*b"TLPM");
/// Largest batch a request may carry.
pub const MAX_BATCH: usize = 65_536;

/// The request's user header (48 bytes, `#[repr(C)]`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("TlpmRequestHeader")]
pub struct RequestHeader {
    /// [`MAGIC`].
    pub magic: u32,
    /// [`PROTOCOL_VERSION`].
    pub version: u32,
    /// An [`Op`](crate::Op) value.
    pub op: u32,
    /// Rows in the payload.
    pub count: u32,
    /// Chosen by the client, echoed in the response.
    pub sequence: u64,
    /// The geometry the client expects (0: any).
    pub fingerprint: u64,
    /// The requester's wake-up id: nonzero asks the server to notify the listener named
    /// [`wake_listener_name`](crate::names::wake_listener_name)`(wake_id)` on the
    /// [`wake_service_name`](crate::names::wake_service_name) event service once the response
    /// is sent; 0 asks for no notification (the client polls).
    pub wake_id: u64,
    /// The CPU the requester ran on when it sent, plus one (0: unknown). A periodic caller
    /// sleeps and wakes there; the server keeps its polling windows for that caller off this
    /// CPU, so that the woken caller does not wait behind the polling server.
    pub cpu: u32,
    /// The call's options ([`tlpm_core::ops::Options::to_bits`]; 0: none). Version 4 called
    /// it `reserved`, and a server ignores it in a version-4 request.
    pub options: u32,
}

/// Bytes of a [`RequestHeader`].
pub const REQUEST_HEADER_BYTES: usize = 48;

impl RequestHeader {
    /// A header of the current protocol for `count` rows of `op`.
    pub fn new(op: crate::Op, count: u32) -> RequestHeader {
        RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, op: op as u32, count, ..Default::default() }
    }

    /// [`RequestHeader::new`] with the options `opts`.
    pub fn with_options(op: crate::Op, count: u32, opts: &tlpm_core::ops::Options) -> RequestHeader {
        RequestHeader { options: opts.to_bits(), ..RequestHeader::new(op, count) }
    }

    /// The options the request asks for: none in a version-4 request, else its `options`
    /// word decoded (an error for bits that no option uses).
    pub fn options(&self) -> Result<tlpm_core::ops::Options, tlpm_core::ops::OptionsError> {
        if self.version < 5 {
            return Ok(tlpm_core::ops::Options::NONE);
        }
        tlpm_core::ops::Options::from_bits(self.options)
    }

    /// The header's little-endian byte form (the `#[repr(C)]` layout on a little-endian
    /// machine).
    pub fn to_le_bytes(&self) -> [u8; REQUEST_HEADER_BYTES] {
        let mut b = [0u8; REQUEST_HEADER_BYTES];
        for (k, v) in [self.magic, self.version, self.op, self.count].into_iter().enumerate() {
            b[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        for (k, v) in [self.sequence, self.fingerprint, self.wake_id].into_iter().enumerate() {
            b[16 + 8 * k..24 + 8 * k].copy_from_slice(&v.to_le_bytes());
        }
        b[40..44].copy_from_slice(&self.cpu.to_le_bytes());
        b[44..48].copy_from_slice(&self.options.to_le_bytes());
        b
    }

    /// Reads a header from the first [`REQUEST_HEADER_BYTES`] of `bytes` (`None` if shorter).
    pub fn from_le_bytes(bytes: &[u8]) -> Option<RequestHeader> {
        let bytes = bytes.get(..REQUEST_HEADER_BYTES)?;
        let u32_at = |k: usize| u32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
        let u64_at = |k: usize| u64::from(u32_at(k)) | (u64::from(u32_at(k + 4)) << 32);
        Some(RequestHeader {
            magic: u32_at(0),
            version: u32_at(4),
            op: u32_at(8),
            count: u32_at(12),
            sequence: u64_at(16),
            fingerprint: u64_at(24),
            wake_id: u64_at(32),
            cpu: u32_at(40),
            options: u32_at(44),
        })
    }
}

/// The response's user header (40 bytes, `#[repr(C)]`).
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
    /// An [`ErrorCode`](crate::ErrorCode) value.
    pub error: u32,
    /// Rows answered.
    pub count: u32,
    /// Requests of other clients the server still held, to answer after this one, when it
    /// sent this response: a hint for how long the client's next request will wait (0: the
    /// server was free; the client's own requests in flight are not counted). Old clients
    /// ignore it (it was a reserved 0).
    pub queued: u32,
    /// The request's sequence id.
    pub sequence: u64,
    /// The server's geometry fingerprint.
    pub fingerprint: u64,
}

/// The tlpm service as iceoryx2 types it: request-response with `[f64]` payloads and the
/// two headers above, on the process-to-process (`ipc`) service kind. The server creates it,
/// clients open it.
pub type ServiceFactory = iceoryx2::service::port_factory::request_response::PortFactory<
    iceoryx2::service::ipc::Service,
    [f64],
    RequestHeader,
    [f64],
    ResponseHeader,
>;

/// Bytes of a [`ResponseHeader`].
pub const RESPONSE_HEADER_BYTES: usize = 40;

impl ResponseHeader {
    /// The header's little-endian byte form (the `#[repr(C)]` layout on a little-endian
    /// machine).
    pub fn to_le_bytes(&self) -> [u8; RESPONSE_HEADER_BYTES] {
        let mut b = [0u8; RESPONSE_HEADER_BYTES];
        for (k, v) in [self.magic, self.version, self.op, self.error, self.count, self.queued].into_iter().enumerate() {
            b[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        b[24..32].copy_from_slice(&self.sequence.to_le_bytes());
        b[32..40].copy_from_slice(&self.fingerprint.to_le_bytes());
        b
    }

    /// Reads a header from the first [`RESPONSE_HEADER_BYTES`] of `bytes` (`None` if shorter).
    pub fn from_le_bytes(bytes: &[u8]) -> Option<ResponseHeader> {
        let bytes = bytes.get(..RESPONSE_HEADER_BYTES)?;
        let u32_at = |k: usize| u32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
        let u64_at = |k: usize| u64::from(u32_at(k)) | (u64::from(u32_at(k + 4)) << 32);
        Some(ResponseHeader {
            magic: u32_at(0),
            version: u32_at(4),
            op: u32_at(8),
            error: u32_at(12),
            count: u32_at(16),
            queued: u32_at(20),
            sequence: u64_at(24),
            fingerprint: u64_at(32),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_have_the_documented_layout() {
        assert_eq!(std::mem::size_of::<RequestHeader>(), REQUEST_HEADER_BYTES);
        assert_eq!(std::mem::size_of::<ResponseHeader>(), RESPONSE_HEADER_BYTES);
        assert_eq!(MAGIC, 0x4d50_4c54);
    }

    #[test]
    fn the_byte_form_round_trips() {
        let h = RequestHeader {
            sequence: 77,
            wake_id: 5,
            fingerprint: u64::MAX - 3,
            cpu: 3,
            options: 0xdead_beef,
            ..RequestHeader::new(crate::Op::Jacobian, 1)
        };
        assert_eq!(RequestHeader::from_le_bytes(&h.to_le_bytes()), Some(h));
        assert_eq!(RequestHeader::from_le_bytes(&[0; 47]), None);
        let r = ResponseHeader {
            magic: MAGIC,
            op: 4,
            error: 6,
            count: 2,
            queued: 1,
            sequence: 77,
            fingerprint: 5,
            version: 2,
        };
        assert_eq!(ResponseHeader::from_le_bytes(&r.to_le_bytes()), Some(r));
        assert_eq!(ResponseHeader::from_le_bytes(&[0; 39]), None);
    }
}
