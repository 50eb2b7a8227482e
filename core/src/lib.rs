//! # tlpm-core
//!
//! The complete kinematic model of the TLPM six-DOF parallel robot (three U-P-R-R-R limbs),
//! as specified in `shared/docs/model.md`: inverse kinematics, every forward solution and
//! tracking forward kinematics, the 6×6 Jacobians with singularity measures, link
//! interference and workspace sampling. Float64 throughout, math only (no I/O).
//!
//! # Layout
//! - [`geometry`]: parameters (§2), TOML form, derived constants.
//! - [`ik`]: pose → inputs (§3–§4).
//! - [`fk`]: inputs → all assembly modes, and tracking FK (§5).
//! - [`jacobian`]: A, B, J, J⁻¹, determinants, condition numbers (§6).
//! - [`interference`]: joint angles, link distances (§7).
//! - [`workspace`]: reachable / usable workspace sampling (§8).
//! - [`batch`]: structure-of-arrays kernels over faer views, vectorised with runtime CPU
//!   dispatch (pulp); results equal the per-pose path exactly.
//! - [`math`]: the branch-free scalar math both paths share.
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
pub mod fk;
pub mod geometry;
pub mod ik;
pub mod interference;
pub mod jacobian;
pub mod lanes;
pub mod math;
pub mod pose;
pub mod status;
pub mod testdata;
pub mod workspace;

pub use fk::{AssemblyMode, Branch, FkSolutions, TrackParams};
pub use geometry::{Geometry, GeometryError, GeometryParams};
pub use ik::{IkSolution, LimbAxes};
pub use interference::Interference;
pub use jacobian::JacobianInfo;
pub use pose::{Inputs, Pose};
pub use status::Status;
