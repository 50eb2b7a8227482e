//! # tlpm-core
//!
//! The complete kinematic model of the TLPM six-DOF parallel robot (three U-P-R-R-R limbs),
//! as specified in the repository's `docs/model.md`: inverse kinematics, every forward solution and
//! tracking forward kinematics, the 6×6 Jacobians with singularity measures, link
//! interference and workspace sampling. Float64 throughout, math only (no I/O).
//!
//! # Layout
//! The source is in folders by the model's parts; the modules keep their short paths
//! (`tlpm_core::ik`, `tlpm_core::ops` …), re-exported at the root.
//! - `geometry/`: [`geometry`] (parameters §2, TOML form, derived constants), [`frame`] (world
//!   and tool frames: the TCP pose in the world frame of every operation), `params` (the free
//!   parameters, internal).
//! - `kinematics/`, the per-pose model: [`pose`], [`ik`] (pose → inputs, §3–§4), [`fk`] (inputs
//!   → all assembly modes, and tracking FK, §5), [`jacobian`] (A, B, J, J⁻¹, determinants,
//!   condition numbers, §6), [`interference`] (joint angles, link distances, §7); internal:
//!   `limb` (one limb's frame and IK, the derived constants), `orient` and `resultant` (the
//!   orientation solutions of all-solution FK).
//! - `batch/`: [`batch`] (structure-of-arrays kernels over faer views, vectorised with runtime
//!   CPU dispatch (pulp); results equal the per-pose path exactly), [`ops`] (each service
//!   operation named once, its input and output columns, run over flat SoA buffers on one
//!   thread or split over a rayon pool; [`ops::view`] names the columns of each output), `lanes`
//!   (the branch-free arithmetic both paths share, internal).
//! - `analysis/`: [`workspace`] (reachable / usable workspace sampling, §8), [`sample`] (seeded
//!   random poses for benchmarks, load runs, tests).
//! - `calib/`: [`calib`], calibration of a built robot from measured poses (per-limb geometry
//!   and encoder offsets by Levenberg–Marquardt on faer least squares, in the robot's or a laser
//!   tracker's frame) and measurement planning.
//! - [`conn`]: [`conn::Connection`], the one way to run the operations (in process with
//!   [`conn::Local`], or through a server with the client crates); [`status`]: the per-row
//!   flags; `math` (internal): vectors and angles over lanes.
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

pub mod analysis;
pub mod batch;
pub mod calib;
pub mod conn;
pub mod geometry;
pub mod kinematics;
mod math;
pub mod status;

pub use analysis::{sample, workspace};
use batch::lanes;
pub use batch::ops;
pub use geometry::frame;
use geometry::params;
pub use kinematics::{fk, ik, interference, jacobian, pose};
use kinematics::{limb, orient, resultant};

pub use fk::{AssemblyMode, Branch, FkSolutions, TrackParams};
pub use geometry::{Geometry, GeometryError, GeometryParams};
pub use ik::{IkSolution, LimbAxes};
pub use interference::Interference;
pub use jacobian::JacobianInfo;
pub use pose::{Inputs, Pose};
pub use status::Status;
