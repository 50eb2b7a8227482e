//! # tlpm (the application)
//!
//! The `tlpm` command line and the binaries `tlpm`, `tlpm-server` and `tlpm-rogue`, on top of
//! the libraries: `tlpm-core` (the model), `tlpm-wire` (the protocol), `tlpm-client` (the
//! client library) and `tlpm-server` (the service).
//!
//! # Layout
//! - [`cli`]: argument parsing and one module per command (`batch`: ik, fk, jacobian, check;
//!   `analysis`: workspace, map, sweep; `draw`, `demo`, `bench`, `soak`, `verify`).
//! - [`backend`]: where a command's kinematics run, in process or through a server.
//! - [`csvio`]: CSV in (named columns, chunk by chunk, errors with line and column) and out
//!   (shortest round-trip floats).
//! - [`plot`]: the PNG pictures of the analysis commands.
//! - [`child`]: a private `tlpm-server` child process.
//! - [`daemon`]: the command lines of `tlpm-server` (and `tlpm serve`) and `tlpm-gateway`.
//! - [`error`]: [`CliError`](error::CliError) and the exit codes.
//! - [`stats`], [`text`]: percentiles; text for humans.

#![forbid(unsafe_code)]

pub mod backend;
pub mod child;
pub mod cli;
pub mod csvio;
pub mod daemon;
pub mod error;
pub mod plot;
pub mod stats;
pub mod text;
