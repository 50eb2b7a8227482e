//! Op numbers and request-level error codes.

use crate::info::INFO_LEN;
use tlpm_core::ops::Kernel;

/// The operation a request asks for: a [`Kernel`] of the core, or [`Op::Info`]. The columns of
/// each are stated once, by the kernel ([`tlpm_core::ops`]).
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Op {
    /// Inverse kinematics ([`Kernel::Ik`]).
    Ik = 1,
    /// Every assembly mode ([`Kernel::FkAll`]).
    FkAll = 2,
    /// Tracking FK ([`Kernel::FkTrack`]).
    FkTrack = 3,
    /// Jacobian ([`Kernel::Jacobian`]).
    Jacobian = 4,
    /// Interference ([`Kernel::Check`]).
    Check = 5,
    /// Server information: no payload in; the geometry out (see [`INFO_LEN`]).
    Info = 6,
}

impl Op {
    /// Every op.
    pub const ALL: [Op; 6] = [Op::Ik, Op::FkAll, Op::FkTrack, Op::Jacobian, Op::Check, Op::Info];

    /// From the wire value.
    pub fn from_u32(v: u32) -> Option<Op> {
        Op::ALL.into_iter().find(|op| *op as u32 == v)
    }

    /// The kernel this op runs (none for [`Op::Info`]).
    pub fn kernel(self) -> Option<Kernel> {
        match self {
            Op::Ik => Some(Kernel::Ik),
            Op::FkAll => Some(Kernel::FkAll),
            Op::FkTrack => Some(Kernel::FkTrack),
            Op::Jacobian => Some(Kernel::Jacobian),
            Op::Check => Some(Kernel::Check),
            Op::Info => None,
        }
    }

    /// The op that runs `kernel`.
    pub fn of(kernel: Kernel) -> Op {
        match kernel {
            Kernel::Ik => Op::Ik,
            Kernel::FkAll => Op::FkAll,
            Kernel::FkTrack => Op::FkTrack,
            Kernel::Jacobian => Op::Jacobian,
            Kernel::Check => Op::Check,
        }
    }

    /// Input values per row (0 for [`Op::Info`]).
    pub fn input_cols(self) -> usize {
        self.kernel().map_or(0, Kernel::input_cols)
    }

    /// Request payload length for `count` rows.
    pub fn input_len(self, count: usize) -> usize {
        self.input_cols() * count
    }

    /// Response payload length for `count` rows.
    pub fn output_len(self, count: usize) -> usize {
        self.kernel().map_or(INFO_LEN, |k| k.output_len(count))
    }

    /// The expected kernel time of `count` rows on one core ([`Kernel::ns_per_row`]), with
    /// `count` clamped to [`MAX_BATCH`](crate::MAX_BATCH): a malformed count never makes a wait
    /// budget longer than the largest request's.
    pub fn service_time(self, count: usize) -> std::time::Duration {
        let ns_per_row = self.kernel().map_or(0, Kernel::ns_per_row);
        std::time::Duration::from_nanos(ns_per_row * count.min(crate::MAX_BATCH) as u64)
    }
}

/// Request-level outcome in [`ResponseHeader::error`](crate::ResponseHeader::error).
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorCode {
    /// Answered; per-row flags are in the status column.
    Ok = 0,
    /// The header does not start with [`MAGIC`](crate::MAGIC).
    BadMagic = 1,
    /// Another [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION).
    BadVersion = 2,
    /// Not an [`Op`].
    UnknownOp = 3,
    /// The payload length is not `count × input columns`.
    BadLength = 4,
    /// `count` is above [`MAX_BATCH`](crate::MAX_BATCH).
    TooLarge = 5,
    /// The request names a geometry fingerprint other than the server's.
    GeometryMismatch = 6,
    /// The server could not allocate the response.
    Internal = 7,
    /// Sent by a `tlpm-gateway`, never by a server: its queue of waiting queries is full; try
    /// again later.
    Busy = 8,
    /// Sent by a `tlpm-gateway`, never by a server: no `tlpm-server` serves the gateway's
    /// service (none started, or it went away during the call).
    NoServer = 9,
    /// The request's options are not valid for its op (unknown bits, or working modes on an op
    /// other than IK). Version 5.
    BadOptions = 10,
}

impl ErrorCode {
    /// Every code.
    pub const ALL: [ErrorCode; 11] = [
        ErrorCode::Ok,
        ErrorCode::BadMagic,
        ErrorCode::BadVersion,
        ErrorCode::UnknownOp,
        ErrorCode::BadLength,
        ErrorCode::TooLarge,
        ErrorCode::GeometryMismatch,
        ErrorCode::Internal,
        ErrorCode::Busy,
        ErrorCode::NoServer,
        ErrorCode::BadOptions,
    ];

    /// From the wire value (an unknown value reads as [`ErrorCode::Internal`]).
    pub fn from_u32(v: u32) -> ErrorCode {
        ErrorCode::ALL.into_iter().find(|c| *c as u32 == v).unwrap_or(ErrorCode::Internal)
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ErrorCode::Ok => "ok",
            ErrorCode::BadMagic => "bad magic",
            ErrorCode::BadVersion => "another protocol version",
            ErrorCode::UnknownOp => "unknown op",
            ErrorCode::BadLength => "payload length does not match count",
            ErrorCode::TooLarge => "batch too large",
            ErrorCode::GeometryMismatch => "geometry mismatch",
            ErrorCode::Internal => "internal server error",
            ErrorCode::Busy => "the gateway is busy (its queue is full)",
            ErrorCode::NoServer => "the gateway reaches no tlpm-server",
            ErrorCode::BadOptions => "the options are not valid for this op",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn op_numbers_round_trip_and_follow_the_kernels() {
        for op in Op::ALL {
            assert_eq!(Op::from_u32(op as u32), Some(op));
            if let Some(k) = op.kernel() {
                assert_eq!(Op::of(k), op);
            }
        }
        assert_eq!(Op::from_u32(0), None);
        assert_eq!(Op::from_u32(7), None);
        assert_eq!(
            [Op::Ik, Op::FkAll, Op::FkTrack, Op::Jacobian, Op::Check].map(|o| o.output_len(1)),
            [7, 129, 8, 42, 18]
        );
        assert_eq!(Op::Info.output_len(0), INFO_LEN);
        assert_eq!(Op::Info.service_time(5), std::time::Duration::ZERO);
        // A malformed count cannot stretch a wait beyond the largest request's.
        assert_eq!(Op::FkAll.service_time(u32::MAX as usize), Op::FkAll.service_time(crate::MAX_BATCH));
        assert!(Op::Ik.service_time(2) > Op::Ik.service_time(1));
    }

    #[test]
    fn error_codes_round_trip() {
        for c in ErrorCode::ALL {
            assert_eq!(ErrorCode::from_u32(c as u32), c);
        }
        assert_eq!(ErrorCode::from_u32(99), ErrorCode::Internal);
    }
}
