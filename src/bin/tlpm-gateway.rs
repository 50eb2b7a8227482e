//! `tlpm-gateway`: a tlpm service for remote callers through Zenoh (see `tlpm-gateway --help`
//! and the README's "Remote callers").
//!
//! Exit codes: 0 stopped by SIGINT/SIGTERM, 1 bad arguments or configuration (a non-loopback
//! `--listen` without authentication or `--insecure` included), 2 Zenoh could not serve.

fn main() {
    std::process::exit(tlpm::daemon::gateway::main_with_args(std::env::args_os()));
}
