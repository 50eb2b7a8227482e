//! The `tlpm-server` command line (also `tlpm serve`).

use clap::Parser;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

/// Shared-memory kinematics server for the TLPM parallel robot.
#[derive(Parser, Debug)]
#[command(name = "tlpm-server", version, about)]
struct Args {
    /// Service name (clients use `tlpm --service NAME`).
    #[arg(long, default_value = "tlpm")]
    service: String,
    /// Geometry file (TOML, cli-contract.md); default: the embedded default geometry.
    #[arg(long, value_name = "FILE")]
    geometry: Option<PathBuf>,
    /// Most clients at once.
    #[arg(long, default_value_t = 32)]
    max_clients: usize,
    /// Requests each client may have in flight.
    #[arg(long, default_value_t = 4)]
    max_in_flight: usize,
    /// Microseconds to keep polling after a request before blocking on the WaitSet.
    #[arg(long, default_value_t = 200)]
    spin_us: u64,
    /// Longest block, in ms, while idle: how late a client that does not notify
    /// `tlpm/<name>/requests` can be noticed (the tlpm clients notify and are served at once).
    #[arg(long, default_value_t = 50)]
    max_block_ms: u64,
    /// Kernel threads, the serving thread included (large batches are split over them);
    /// default: the number of cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Microseconds before a periodic client's next request is due that the server wakes and
    /// polls for it (0: no periodic scheduling; more: fewer late wake-ups, more CPU).
    #[arg(long, default_value_t = 150)]
    lead_us: u64,
    /// Nice value of the serving thread (0: leave it; below 0 needs CAP_SYS_NICE, else a
    /// warning): keeps spinning callers from taking its core.
    #[arg(long, default_value_t = -10, allow_negative_numbers = true)]
    nice: i32,
    /// Seconds between stats lines (0: none).
    #[arg(long, default_value_t = 10)]
    stats_secs: u64,
}

/// `tlpm-server`'s command line: parses `args` (program name first), serves, and returns the
/// exit code (0 stopped by SIGINT/SIGTERM, 1 bad arguments or geometry, 2 cannot serve).
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let geometry = match &args.geometry {
        None => tlpm_core::Geometry::default(),
        Some(p) => match tlpm_core::Geometry::from_toml_file(p) {
            Ok(g) => g,
            Err(e) => {
                eprintln!("tlpm-server: {e}");
                return 1;
            }
        },
    };
    let params = crate::ServerParams {
        service: args.service.clone(),
        max_clients: args.max_clients,
        max_in_flight: args.max_in_flight,
        spin: Duration::from_micros(args.spin_us),
        max_block: Duration::from_millis(args.max_block_ms.max(1)),
        stats_every: Duration::from_secs(args.stats_secs),
        threads: args.threads.unwrap_or_else(|| crate::ServerParams::default().threads),
        lead: Duration::from_micros(args.lead_us),
        nice: args.nice,
    };
    let fp = geometry.fingerprint();
    let ready = || {
        println!("ready service={} fingerprint={fp:016x}", args.service);
        use std::io::Write;
        let _ = std::io::stdout().flush();
    };
    match crate::run(&geometry, &params, ready) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tlpm-server: {e}");
            // A bad --service is a bad argument; anything else means it cannot serve.
            if matches!(e, crate::ServerError::BadName(_)) { 1 } else { 2 }
        }
    }
}
