//! Process tests and system benchmarks live in `tests/` and `benches/`.
