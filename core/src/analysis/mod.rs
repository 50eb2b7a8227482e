//! Analysis over many poses: workspace sampling (`docs/model.md` §8) and seeded random poses.
//! Both are re-exported at the crate's root (`tlpm_core::workspace`, `tlpm_core::sample`).

pub mod sample;
pub mod workspace;
