//! `tlpm-server`'s flags ([`ServerArgs`], also the `tlpm serve` subcommand) and its run.

use clap::{Args, Parser};
use std::io::Write;
use std::path::PathBuf;
use std::sync::LazyLock;
use std::time::Duration;
use tlpm_server::{ServerError, ServerParams};

/// The defaults, from the one place they are written.
static D: LazyLock<ServerParams> = LazyLock::new(ServerParams::default);

/// The flags of `tlpm-server` and `tlpm serve`.
#[derive(Args, Debug, Clone)]
pub struct ServerArgs {
    /// Service name (clients use `tlpm --service NAME`).
    #[arg(long, default_value_t = D.service.clone())]
    pub service: String,
    /// Geometry file (TOML, docs/cli.md); default: the embedded default geometry.
    #[arg(long, value_name = "FILE")]
    pub geometry: Option<PathBuf>,
    /// Most clients at once.
    #[arg(long, default_value_t = D.max_clients)]
    pub max_clients: usize,
    /// Requests each client may have in flight.
    #[arg(long, default_value_t = D.max_in_flight)]
    pub max_in_flight: usize,
    /// Microseconds to keep polling after a request before blocking on the WaitSet.
    #[arg(long, default_value_t = D.spin.as_micros() as u64)]
    pub spin_us: u64,
    /// Longest block, in ms, while idle: how late a client that does not notify
    /// `tlpm/<name>/requests` can be noticed (the tlpm clients notify and are served at once).
    #[arg(long, default_value_t = D.max_block.as_millis() as u64)]
    pub max_block_ms: u64,
    /// Kernel threads, the serving thread included (large batches are split over them);
    /// default: the number of cores.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Microseconds before a periodic client's next request is due that the server wakes and
    /// polls for it (0: no periodic scheduling; more: fewer late wake-ups, more CPU). With
    /// `--max-lead-us` above it, the server raises it to how late its own wake-ups come (their
    /// 99th percentile plus 20 µs).
    #[arg(long, default_value_t = D.lead.as_micros() as u64)]
    pub lead_us: u64,
    /// The most microseconds the server raises the lead to (at most `--lead-us`, the default:
    /// a fixed lead).
    #[arg(long, default_value_t = D.max_lead.as_micros() as u64)]
    pub max_lead_us: u64,
    /// Nice value of the serving thread (0: leave it; below 0 needs CAP_SYS_NICE, else a
    /// warning): keeps spinning callers from taking its core.
    #[arg(long, default_value_t = D.nice, allow_negative_numbers = true)]
    pub nice: i32,
    /// Seconds between stats lines (0: none).
    #[arg(long, default_value_t = D.stats_every.as_secs())]
    pub stats_secs: u64,
    /// Milliseconds between passes of the dead-node cleanup, which frees the slots of killed
    /// clients (0: only at start).
    #[arg(long, default_value_t = D.cleanup_every.as_millis() as u64)]
    pub cleanup_ms: u64,
}

/// Shared-memory kinematics server for the TLPM parallel robot.
#[derive(Parser, Debug)]
#[command(name = "tlpm-server", version)]
struct Cli {
    #[command(flatten)]
    args: ServerArgs,
}

impl ServerArgs {
    /// The server's parameters.
    pub fn params(&self) -> ServerParams {
        ServerParams {
            service: self.service.clone(),
            max_clients: self.max_clients,
            max_in_flight: self.max_in_flight,
            spin: Duration::from_micros(self.spin_us),
            max_block: Duration::from_millis(self.max_block_ms.max(1)),
            stats_every: Duration::from_secs(self.stats_secs),
            threads: self.threads.unwrap_or(D.threads),
            lead: Duration::from_micros(self.lead_us),
            max_lead: Duration::from_micros(self.max_lead_us),
            nice: self.nice,
            cleanup_every: Duration::from_millis(self.cleanup_ms),
        }
    }

    /// Loads the geometry, serves until SIGINT/SIGTERM, and returns the exit code (0 stopped,
    /// 1 bad arguments or geometry, 2 cannot serve).
    pub fn serve(&self) -> i32 {
        super::init_logging("info");
        let geometry = match &self.geometry {
            None => tlpm_core::Geometry::default(),
            Some(p) => match tlpm_core::Geometry::from_toml_file(p) {
                Ok(g) => g,
                Err(e) => {
                    eprintln!("tlpm-server: {e}");
                    return 1;
                }
            },
        };
        let fp = geometry.fingerprint();
        let ready = || {
            println!("ready service={} fingerprint={fp:016x}", self.service);
            let _ = std::io::stdout().flush();
        };
        match tlpm_server::run(&geometry, &self.params(), ready) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("tlpm-server: {}", tlpm_client::report(&e));
                // A bad --service is a bad argument; anything else means it cannot serve.
                if matches!(e, ServerError::BadName(_)) { 1 } else { 2 }
            }
        }
    }
}

/// `tlpm-server`'s command line: parses `args` (program name first), serves, and returns the
/// exit code.
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    match super::parse::<Cli>(args) {
        Ok(cli) => cli.args.serve(),
        Err(code) => code,
    }
}
