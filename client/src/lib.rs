//! # tlpm-client
//!
//! The client library of a `tlpm-server`: connect to a service, ask it for IK, every forward
//! solution, tracking FK, Jacobians and interference checks in batches, and get typed errors
//! back (no server, server gone within 1 s, refused, timeout).
//!
//! # Layout
//! - [`Client`] (`client.rs`): the connection (request-response port plus event wake-ups) and
//!   its calls: [`Client::submit_in_place`] and [`Client::collect`] (zero-copy, in two halves
//!   so that a caller streaming batches keeps two in flight: a [`Ticket`] per open request),
//!   [`Client::call_in_place`] (both at once), [`Client::call_raw`] and [`Client::relay`] (any
//!   header, for tests and the gateway).
//! - [`transport`]: the [`Transport`] trait every transport implements (this crate's
//!   [`Client`], and `tlpm-remote`'s client through a gateway), the copied calls
//!   ([`Transport::call`]) and [`run_pipelined`] (any number of rows, in chunks of at most
//!   [`MAX_BATCH`](tlpm_wire::MAX_BATCH), two in flight) written once for all of them.
//! - [`Connection`] (from `tlpm-core`): the typed operations,
//!   which [`Client`] implements on top of [`run_pipelined`], exactly as the in-process
//!   [`Local`](tlpm_core::conn::Local) does on the kernels.
//! - [`error`]: [`ConnectError`], [`CallError`], [`ProtocolError`], and [`report`] to print a
//!   cause chain.
//!
//! The protocol itself is `tlpm-wire`; the kernels and the response layout are
//! [`tlpm_core::ops`].
//!
//! ```no_run
//! use tlpm_client::{Client, Connection};
//! let mut c = Client::connect("tlpm").unwrap();
//! // One pose, SoA: x, y, z, qw, qx, qy, qz.
//! let mut out = Vec::new();
//! let ik = c.ik(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 1, &mut out).unwrap();
//! println!("l1 = {} mm, {}", ik.l[0][0], ik.status(0));
//! ```

#![deny(unsafe_code)]

mod client;
pub mod error;
pub mod transport;

pub use client::{Client, NOTIFY_AFTER, PURE_SPINS, Ticket, YIELD_EARLY_FROM};
pub use error::{CallError, ConnectError, ProtocolError, report};
pub use tlpm_core::conn::Connection;
pub use tlpm_wire::{ErrorCode, Op};
pub use transport::{Transport, run_pipelined, run_rows};
