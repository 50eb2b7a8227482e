//! The per-pose model: poses and inputs, inverse and forward kinematics, the Jacobians and
//! link interference (`docs/model.md` §3–§7). Each is re-exported at the crate's root
//! (`tlpm_core::ik` …).

pub mod fk;
pub mod ik;
pub mod interference;
pub mod jacobian;
pub(crate) mod limb;
pub(crate) mod orient;
pub mod pose;
pub(crate) mod resultant;
