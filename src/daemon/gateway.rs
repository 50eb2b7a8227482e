//! `tlpm-gateway`'s flags and its run.

use clap::Parser;
use std::io::Write;
use std::path::PathBuf;
use std::sync::LazyLock;
use tlpm_remote::gateway::{GatewayError, GatewayParams, Ready, run};

/// The defaults, from the one place they are written.
static D: LazyLock<GatewayParams> = LazyLock::new(GatewayParams::default);

/// Zenoh gateway to a tlpm-server: remote callers reach the local service through it.
#[derive(Parser, Debug)]
#[command(name = "tlpm-gateway", version)]
struct Args {
    /// The local service to relay to (remote callers use `--service NAME` too).
    #[arg(long, default_value_t = D.service.clone())]
    service: String,
    /// Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 or unixsock-stream/PATH
    /// (repeatable; default: tcp/127.0.0.1:7447, or the --config file's). Beyond loopback it
    /// needs authentication in --config, or --insecure.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Zenoh endpoint to connect to, e.g. a router (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh configuration file (JSON5): user/password authentication, TLS, transport
    /// settings. Scouting stays off whatever it says.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Listen beyond loopback without authentication (anyone who reaches the port can call).
    #[arg(long)]
    insecure: bool,
    /// Threads relaying queries; each takes one client slot of the server.
    #[arg(long, default_value_t = D.workers)]
    workers: usize,
    /// Most queries waiting for a worker; more are answered "busy".
    #[arg(long, default_value_t = D.queue)]
    queue: usize,
    /// Most MiB of queries waiting for a worker; more are answered "busy".
    #[arg(long, default_value_t = D.queue_bytes >> 20)]
    queue_mib: usize,
    /// Permission bits (octal) of each unixsock-stream socket file: 600 lets only this user
    /// connect, 660 its group too.
    #[arg(long, value_name = "OCTAL", default_value_t = Octal(D.socket_mode), value_parser = octal_mode)]
    socket_mode: Octal,
}

/// A permission mode, written in octal.
#[derive(Clone, Copy, Debug)]
struct Octal(u32);

impl std::fmt::Display for Octal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:o}", self.0)
    }
}

/// A permission mode in octal (`600`, `0660`), at most `777`.
fn octal_mode(s: &str) -> Result<Octal, String> {
    match u32::from_str_radix(s, 8) {
        Ok(m) if m <= 0o777 => Ok(Octal(m)),
        _ => Err(format!("`{s}` is not an octal permission mode (600, 660 …)")),
    }
}

/// `tlpm-gateway`'s command line: parses `args` (program name first), serves, and returns the
/// exit code (0 stopped by SIGINT/SIGTERM, 1 bad arguments or configuration, 2 cannot serve).
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    super::init_logging("info,zenoh=error");
    let args = match super::parse::<Args>(args) {
        Ok(a) => a,
        Err(code) => return code,
    };
    let params = GatewayParams {
        service: args.service,
        listen: args.listen,
        connect: args.connect,
        config: args.config,
        insecure: args.insecure,
        workers: args.workers,
        queue: args.queue,
        queue_bytes: args.queue_mib.saturating_mul(1 << 20),
        socket_mode: args.socket_mode.0,
    };
    let ready = |r: &Ready| {
        println!("ready service={} key={} listen={}", params.service, r.key, r.listening.join(","));
        let _ = std::io::stdout().flush();
    };
    match run(&params, ready) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tlpm-gateway: {e}");
            match e {
                GatewayError::BadName(_) | GatewayError::Config(_) => 1,
                _ => 2,
            }
        }
    }
}
