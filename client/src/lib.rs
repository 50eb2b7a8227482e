//! # tlpm-client
//!
//! The client side of tlpm: the service client library ([`service::Client`]: typed calls, the
//! zero-copy `call_in_place`, typed errors), the wire protocol ([`protocol`]), and the `tlpm`
//! command line (the CSV batch commands of `shared/docs/cli-contract.md`, demo, info, bench,
//! soak and the analysis commands).
//!
//! # Layout
//! - [`service`]: [`service::Client`] on iceoryx2 (request-response plus event wake-ups).
//! - [`protocol`]: headers, ops, error codes, names, and [`protocol::compute`] (one request
//!   through the batch kernels, shared with the server).
//! - [`cli`]: argument parsing and the batch commands, in process or through a server.
//! - [`csvio`]: CSV in (named columns, errors with line and column) and out (shortest
//!   round-trip floats).
//! - [`analysis`], [`plot`]: `tlpm workspace`, `map`, `sweep`, `draw` and their PNG pictures.
//! - [`demo`], [`bench`](mod@bench), [`soak`]: `tlpm demo`, `tlpm bench`, `tlpm soak`.

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod csvio;
pub mod demo;
pub mod plot;
pub mod protocol;
pub mod service;
pub mod soak;
