//! # tlpm-server
//!
//! Hosts `tlpm-core` for one robot geometry on an iceoryx2 request-response service and
//! answers batches of poses from many local clients. The kernels read the request's
//! structure-of-arrays columns straight from shared memory and write straight into the loaned
//! response (no intermediate copy). Depends on `tlpm-core` and `tlpm-wire` only.
//!
//! # Layout
//! - [`request`]: the request path as pure functions ([`validate`], [`plan`], [`respond`],
//!   [`check_request_bytes`]).
//! - [`serve`](mod@serve): [`run`], the service loop.
//! - [`params`]: [`ServerParams`] and [`ServerError`].
//! - [`helpers`]: the threads that take half of a large batch, warm between batches.
//! - `events`: the request listener and the per-client wake-ups.
//! - [`schedule`]: the rhythm of periodic clients, and when to be awake for them.
//! - `stats`: the periodic stats line.
//! - the command line (`tlpm-server`, `tlpm serve`) lives in the application (`tlpm::daemon`);
//!   this crate takes a [`ServerParams`].

#![deny(unsafe_code)]

mod events;
pub mod helpers;
pub mod params;
pub mod request;
pub mod schedule;
pub mod serve;
mod stats;

pub use params::{ServerError, ServerParams};
pub use request::{check_request_bytes, decode_raw, plan, respond, validate};
pub use serve::run;
