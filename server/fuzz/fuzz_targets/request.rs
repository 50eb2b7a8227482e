//! Fuzz target: arbitrary bytes as a request (48-byte header, then f64 payload) through the
//! server's request path (`plan`, `respond`, the kernels), checking the response invariants.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn geometry() -> &'static tlpm_core::Geometry {
    static G: OnceLock<tlpm_core::Geometry> = OnceLock::new();
    G.get_or_init(tlpm_core::Geometry::default)
}

fuzz_target!(|data: &[u8]| {
    if let Err(broken) = tlpm_server::check_request_bytes(geometry(), data) {
        panic!("{broken}");
    }
});
