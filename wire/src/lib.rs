//! # tlpm-wire
//!
//! The protocol that a `tlpm-server` and its clients speak (`docs/protocol.md`): one iceoryx2
//! request-response service per robot, `tlpm/<name>`, whose payloads are `[f64]` slices of
//! structure-of-arrays columns in the layout of [`tlpm_core::ops`], and whose `#[repr(C)]` user
//! headers carry an explicit type name so that other languages can open the service.
//!
//! No kernels and no I/O beyond iceoryx2's node bookkeeping: both sides depend on this crate,
//! and neither on the other.
//!
//! # Layout
//! - [`op`]: [`Op`] (the op numbers, each mapped to a [`Kernel`](tlpm_core::ops::Kernel)) and
//!   [`ErrorCode`].
//! - [`header`]: [`RequestHeader`], [`ResponseHeader`], [`MAGIC`], [`PROTOCOL_VERSION`],
//!   [`MAX_BATCH`], the little-endian byte form of a request, and [`ServiceFactory`] (the
//!   service's iceoryx2 type).
//! - [`bytes`]: a whole request or response as little-endian bytes (for the network).
//! - [`names`]: service names and the iceoryx2 names derived from them.
//! - [`info`]: the [`Op::Info`] payload (the geometry and its fingerprint).
//! - [`nodes`]: removal of dead iceoryx2 nodes' resources.
//! - [`error`]: [`IpcError`], an iceoryx2 failure with its source.
//!
//! ```
//! use tlpm_wire::{Op, RequestHeader, MAGIC, PROTOCOL_VERSION};
//! let h = RequestHeader { magic: MAGIC, version: PROTOCOL_VERSION, op: Op::Ik as u32, count: 2, ..Default::default() };
//! assert_eq!(RequestHeader::from_le_bytes(&h.to_le_bytes()), Some(h));
//! assert_eq!(Op::from_u32(h.op).unwrap().input_len(2), 14);
//! ```

#![forbid(unsafe_code)]

pub mod bytes;
pub mod error;
pub mod header;
pub mod info;
pub mod names;
pub mod nodes;
pub mod op;

pub use error::IpcError;
pub use header::{
    MAGIC, MAX_BATCH, MIN_PROTOCOL_VERSION, PROTOCOL_VERSION, REQUEST_HEADER_BYTES, RESPONSE_HEADER_BYTES,
    RequestHeader, ResponseHeader, ServiceFactory,
};
pub use info::{INFO_LEN, geometry_from_info, info_payload};
pub use names::NameError;
pub use op::{ErrorCode, Op};
