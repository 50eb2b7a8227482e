//! The command lines of the two daemons, `tlpm-server` (also `tlpm serve`) and
//! `tlpm-gateway`: flags (clap), logging (tracing-subscriber) and exit codes, on top of the
//! libraries' parameter structs ([`tlpm_server::ServerParams`], [`tlpm_remote::gateway::GatewayParams`]),
//! whose `Default` is the one place each default is written.

pub mod gateway;
pub mod server;

use std::io::IsTerminal;

/// Logs to standard error at `RUST_LOG`'s level (default `default`), colours only on a
/// terminal.
fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}

/// Parses `args` as `P`, or the exit code of a parse failure (0 for `--help`/`--version`, else 1)
/// after printing it. (The `tlpm` command line parses so as well.)
pub(crate) fn parse<P: clap::Parser>(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<P, i32> {
    P::try_parse_from(args).map_err(|e| {
        let code = if e.use_stderr() { 1 } else { 0 };
        let _ = e.print();
        code
    })
}
