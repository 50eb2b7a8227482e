//! # tlpm-remote
//!
//! A tlpm service for callers on other machines, through [Zenoh](https://zenoh.io): the
//! `tlpm-gateway` runs beside the server as an ordinary client of it and answers Zenoh queries
//! on `tlpm/<name>/call`; [`RemoteClient`] is the caller's side, with the calls of the local
//! [`tlpm_client::Client`] (both implement [`tlpm_client::Transport`] and
//! [`tlpm_client::Connection`]) and its errors, plus the network's own ([`error`]).
//!
//! A query carries exactly the bytes of one request (header, then payload, little-endian:
//! [`tlpm_wire::bytes`]); the reply carries the response's. Zenoh lives in this crate only:
//! the server and the local client library do not link it.
//!
//! # Layout
//! - [`config`]: session configurations (explicit endpoints, multicast and gossip scouting
//!   off in every one), the loopback check, the key expression.
//! - [`gateway`]: the gateway ([`gateway::run`]): bounded queue, workers, refusals.
//! - [`client`]: the remote caller, [`RemoteClient`].
//! - [`error`]: [`RemoteConnectError`], [`RemoteCallError`], [`NetError`].
//! - [`echo`]: a Zenoh echo of a remote call's sizes, the transport's floor for the benchmark.
//! - the `tlpm-gateway` command line lives in the application (`tlpm::daemon`); this crate
//!   takes a [`gateway::GatewayParams`].
//!
//! ```no_run
//! use tlpm_remote::RemoteClient;
//! use tlpm_client::Transport;
//! use tlpm_wire::Op;
//! let mut c = RemoteClient::connect("tcp/127.0.0.1:7447", "tlpm").unwrap();
//! let out = c.call(Op::Ik, 1, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
//! assert_eq!(out.len(), 7);
//! ```

#![forbid(unsafe_code)]

pub mod client;
pub mod config;
pub mod echo;
pub mod error;
pub mod gateway;

pub use client::RemoteClient;
pub use config::DEFAULT_ENDPOINT;
pub use error::{NetError, RemoteCallError, RemoteConnectError};
