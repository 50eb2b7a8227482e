//! # tlpm-client
//!
//! The client side of tlpm: the `tlpm` command line (CSV batch commands of
//! `shared/docs/cli-contract.md`, a demo, info). The service client (iceoryx2) arrives with
//! the server; until then `--service` reports, with exit code 2, that no server answers.
//!
//! # Layout
//! - [`cli`]: argument parsing and the batch commands over the core's batch kernels.
//! - [`csvio`]: CSV in (named columns, errors with line and column) and out (shortest
//!   round-trip floats).
//! - [`demo`]: `tlpm demo`.
//! - [`analysis`], [`plot`]: `tlpm workspace`, `map`, `sweep`, `draw` and their PNG pictures.

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod csvio;
pub mod demo;
pub mod plot;
pub mod protocol;
pub mod service;
pub mod soak;
