//! # tlpm-design: optimal design of the TLPM
//!
//! Which robot should be built for a task? This crate answers with the model of `tlpm-core`
//! (math only: no I/O beyond reading the task's and space's files):
//!
//! - [`task`]: the task, the poses the robot must serve (a box, a cylinder or a pose file,
//!   times an orientation set) and the usable criterion's bound;
//! - [`indices`]: a geometry's design indices on a task (reach, coverage, the stroke it
//!   needs, footprint, dexterity, conditioning, accuracy, interference margin; on request the
//!   workspace volumes and the sensitivity to manufacturing tolerances), from the batch
//!   kernels;
//! - [`keys`], [`space`]: designs as values of scalar geometry keys over a base geometry, and
//!   the box of a search;
//! - [`nsga2`]: the multi-objective search (NSGA-II with constraint domination) as an
//!   ask/tell loop, and the hypervolume;
//! - [`optimize`]: objectives and constraints over the indices, the run, its history, its
//!   front and knee.
//!
//! `docs/design.md` defines every index and shows a worked example; `tlpm design evaluate`
//! and `tlpm design optimize` are the command line, `tlpm.design` the Python API.

#![forbid(unsafe_code)]

pub mod indices;
pub mod keys;
pub mod nsga2;
pub mod optimize;
pub mod space;
pub mod task;

pub use indices::{INDEX_NAMES, Indices, evaluate};
pub use optimize::{Constraint, DesignResult, Objective, Problem, Run};
pub use space::Space;
pub use task::Task;
