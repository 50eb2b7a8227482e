//! # tlpm-client
//!
//! The client library of a `tlpm-server`: connect to a service, ask it for IK, every forward
//! solution, tracking FK, Jacobians and interference checks in batches, and get typed errors
//! back (no server, server gone within 1 s, refused, timeout).
//!
//! # Layout
//! - [`Client`] (`client.rs`): the connection (request-response port plus event wake-ups) and
//!   its calls: [`Client::call`] (copy in and out), [`Client::call_in_place`] (zero-copy),
//!   [`Client::submit_in_place`] and [`Client::collect`] (the same in two halves, so that a
//!   caller streaming batches keeps two in flight: a [`Ticket`] per open request),
//!   [`Client::run`] (any number of rows, sent in chunks of at most
//!   [`MAX_BATCH`](tlpm_wire::MAX_BATCH), two in flight), [`Client::call_raw`] (any header, for tests), and
//!   the [`Evaluator`](tlpm_core::workspace::Evaluator) impl that runs the workspace analysis
//!   through a server.
//! - [`calls`]: the [`Calls`] trait that every connection (this crate's [`Client`], and
//!   `tlpm-remote`'s client through a gateway) implements, and [`run_chunked`] on top of it.
//! - [`error`]: [`ConnectError`] and [`CallError`].
//!
//! The protocol itself is `tlpm-wire`; the kernels and the response layout are
//! [`tlpm_core::ops`].
//!
//! ```no_run
//! use tlpm_client::{Client, Op};
//! let mut c = Client::connect("tlpm").unwrap();
//! // One pose, SoA: x, y, z, qw, qx, qy, qz.
//! let out = c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
//! assert_eq!(out.len(), 7); // l1..3, phi1..3, status
//! ```

#![deny(unsafe_code)]

pub mod calls;
mod client;
pub mod error;

pub use calls::{Calls, run_chunked};
pub use client::{Client, NOTIFY_AFTER, Ticket};
pub use error::{CallError, ConnectError, NetError};
pub use tlpm_wire::{ErrorCode, Op};
