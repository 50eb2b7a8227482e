//! # tlpm-core
//!
//! The complete kinematic model of the TLPM six-DOF parallel robot (three U-P-R-R-R limbs),
//! as specified in the repository's `docs/model.md`: inverse kinematics, every forward solution and
//! tracking forward kinematics, the 6×6 Jacobians with singularity measures, link
//! interference and workspace sampling. Float64 throughout, math only (no I/O).
//!
//! # Layout
//! - [`geometry`]: parameters (§2), TOML form, derived constants.
//! - [`frame`]: world and tool frames (§2): the TCP pose in the world frame of every operation.
//! - [`ik`]: pose → inputs (§3–§4).
//! - [`fk`]: inputs → all assembly modes, and tracking FK (§5).
//! - [`jacobian`]: A, B, J, J⁻¹, determinants, condition numbers (§6).
//! - [`interference`]: joint angles, link distances (§7).
//! - [`workspace`]: reachable / usable workspace sampling (§8).
//! - [`batch`]: structure-of-arrays kernels over faer views, vectorised with runtime CPU
//!   dispatch (pulp); results equal the per-pose path exactly.
//! - [`ops`]: each service operation named once (its input and output columns) and run over
//!   flat SoA buffers, on one thread or split over a rayon pool; [`ops::view`] names the
//!   columns of each output.
//! - [`conn`]: [`conn::Connection`], the one way to run the operations (in process with
//!   [`conn::Local`], or through a server with the client crates).
//! - [`sample`]: seeded random poses (benchmarks, load runs, tests).
//! - [`calib`]: calibration of a built robot from measured poses (per-limb geometry and encoder
//!   offsets by Levenberg–Marquardt on faer least squares) and measurement planning.
//! - internal: `params` (the free parameters), `limb` (one limb's frame and IK, the derived
//!   constants), `lanes` and `math` (the branch-free arithmetic both paths share).
//!
//! ```
//! use tlpm_core::{Geometry, Pose};
//! let g = Geometry::default();
//! let pose = Pose::home();
//! let ik = g.ik(&pose);
//! let fk = g.fk_all(&ik.inputs);
//! assert!(fk.modes.iter().any(|m| (m.pose.position - pose.position).norm() < 1e-9
//!     && m.pose.orientation.angle_to(&pose.orientation) < 1e-9));
//! ```

#![forbid(unsafe_code)]

pub mod batch;
pub mod calib;
pub mod conn;
pub mod fk;
pub mod frame;
pub mod geometry;
pub mod ik;
pub mod interference;
pub mod jacobian;
mod lanes;
mod limb;
mod math;
pub mod ops;
mod orient;
mod params;
pub mod pose;
mod resultant;
pub mod sample;
pub mod status;
pub mod workspace;

pub use fk::{AssemblyMode, Branch, FkSolutions, TrackParams};
pub use geometry::{Geometry, GeometryError, GeometryParams};
pub use ik::{IkSolution, LimbAxes};
pub use interference::Interference;
pub use jacobian::JacobianInfo;
pub use pose::{Inputs, Pose};
pub use status::Status;
