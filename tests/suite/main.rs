//! The multi-process tests, one test binary (each binary links the whole application and
//! Zenoh: one link instead of seven). Each module is one area; `cargo test --test suite
//! service::` runs one of them.

mod common;

mod analysis;
mod c_abi;
mod calibrate;
mod cli;
mod reliability;
mod remote;
mod service;
