//! Workspace (model.md §8).
