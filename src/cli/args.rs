//! Flags that several commands share.

use clap::Args;
use std::path::PathBuf;

/// Where the kinematics run.
#[derive(Args, Debug, Clone)]
pub struct ConnArgs {
    /// Compute in this process (no server).
    #[arg(long, conflicts_with_all = ["service", "remote"])]
    pub local: bool,
    /// Use the `tlpm-server` on this iceoryx2 service (with `--remote`: the service behind
    /// the gateway).
    #[arg(long, value_name = "NAME")]
    pub service: Option<String>,
    /// Reach the server through the `tlpm-gateway` at this Zenoh endpoint
    /// (e.g. tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub remote: Option<String>,
    /// Zenoh configuration file for `--remote` (JSON5: the user/password a gateway asks for).
    #[arg(long, value_name = "FILE", requires = "remote")]
    pub remote_config: Option<PathBuf>,
    /// Geometry file (TOML, docs/cli.md); with `--service` it must match the server's.
    #[arg(long, value_name = "FILE")]
    pub geometry: Option<PathBuf>,
}

impl ConnArgs {
    /// Opens the backend these flags name.
    pub fn backend(&self) -> Result<crate::backend::Backend, crate::error::CliError> {
        let remote = self.remote.as_deref().map(|e| (e, self.remote_config.as_deref()));
        crate::backend::open(self.local, self.service.as_deref(), remote, self.geometry.as_deref())
    }
}

/// The flags of the CSV batch commands.
#[derive(Args, Debug, Clone)]
pub struct BatchArgs {
    /// Where the kinematics run.
    #[command(flatten)]
    pub conn: ConnArgs,
    /// Input CSV (default: standard input).
    #[arg(long, value_name = "FILE")]
    pub input: Option<PathBuf>,
    /// Output CSV (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
}
