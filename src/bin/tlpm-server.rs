//! `tlpm-server`: serves one geometry on an iceoryx2 service (see `tlpm-server --help`).
//!
//! Exit codes: 0 stopped by SIGINT/SIGTERM, 1 bad arguments or geometry, 2 the service could
//! not be served (a live server already holds it, or iceoryx2 failed).

fn main() {
    std::process::exit(tlpm::daemon::server::main_with_args(std::env::args_os()));
}
