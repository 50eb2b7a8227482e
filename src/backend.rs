//! [`Backend`]: where a command's kinematics run, in process or through a `tlpm-server`. Both
//! answer in the response layout of [`tlpm_core::ops`], so every command is written once.

use crate::error::CliError;
use std::path::Path;
use tlpm_client::Client;
use tlpm_core::Geometry;
use tlpm_core::ops::{Kernel, Scratch};
use tlpm_remote::RemoteClient;

/// The default service name used when neither `--local` nor `--service` is given.
pub const DEFAULT_SERVICE: &str = "tlpm";

/// In process, or through a server.
pub enum Backend {
    /// The batch kernels in this process.
    Local(Box<Geometry>, Scratch),
    /// A connected server.
    Service(Box<Client>),
    /// A server reached through a `tlpm-gateway`.
    Remote(Box<RemoteClient>),
}

impl Backend {
    /// `--local` (with `geometry`, default: the embedded one), or a connection to `service`
    /// (default [`DEFAULT_SERVICE`]) — through the gateway at `remote` (endpoint, Zenoh
    /// configuration file) if given — whose geometry must then match `geometry` if given.
    pub fn open(
        local: bool,
        service: Option<&str>,
        remote: Option<(&str, Option<&Path>)>,
        geometry: Option<&Path>,
    ) -> Result<Backend, CliError> {
        if local {
            return Ok(Backend::Local(Box::new(load_geometry(geometry)?), Scratch::default()));
        }
        let wanted = geometry.map(|p| load_geometry(Some(p))).transpose()?;
        let name = service.unwrap_or(DEFAULT_SERVICE);
        let b = match remote {
            Some((endpoint, config)) => Backend::Remote(Box::new(RemoteClient::connect_with(endpoint, name, config)?)),
            None => Backend::Service(Box::new(Client::connect(name)?)),
        };
        if let Some(g) = wanted
            && g.fingerprint() != b.geometry().fingerprint()
        {
            return Err(CliError::Service(format!(
                "service `{name}` serves geometry {:016x}, but --geometry gives {:016x}",
                b.geometry().fingerprint(),
                g.fingerprint()
            )));
        }
        Ok(b)
    }

    /// The geometry the kinematics use.
    pub fn geometry(&self) -> &Geometry {
        match self {
            Backend::Local(g, _) => g,
            Backend::Service(c) => c.geometry(),
            Backend::Remote(c) => c.geometry(),
        }
    }

    /// `in process` or `through service `NAME``.
    pub fn describe(&self) -> String {
        match self {
            Backend::Local(..) => "in process".into(),
            Backend::Service(c) => format!("through service `{}`", c.service_name()),
            Backend::Remote(c) => format!("through service `{}` at {}", c.service_name(), c.endpoint()),
        }
    }

    /// Runs `kernel` on `n` rows of SoA `input`.
    pub fn run(&mut self, kernel: Kernel, n: usize, input: &[f64]) -> Result<Vec<f64>, CliError> {
        let mut out = vec![0.0; kernel.output_len(n)];
        self.run_into(kernel, n, input, &mut out)?;
        Ok(out)
    }

    /// [`Backend::run`] into `out` (`kernel.output_len(n)` values); any `n` (a server gets
    /// chunks of at most `MAX_BATCH` rows).
    pub fn run_into(&mut self, kernel: Kernel, n: usize, input: &[f64], out: &mut [f64]) -> Result<(), CliError> {
        match self {
            Backend::Local(g, scratch) => kernel.run_split(g, n, input, out, scratch),
            Backend::Service(c) => c.run(kernel, n, input, out)?,
            Backend::Remote(c) => c.run(kernel, n, input, out)?,
        }
        Ok(())
    }
}

impl tlpm_core::workspace::Evaluator for Backend {
    type Error = CliError;

    fn geometry(&self) -> &Geometry {
        Backend::geometry(self)
    }

    fn eval(&mut self, kernel: Kernel, poses: &[f64], n: usize, out: &mut [f64]) -> Result<(), CliError> {
        self.run_into(kernel, n, &poses[..kernel.input_cols() * n], &mut out[..kernel.output_len(n)])
    }
}

/// The geometry file at `path`, or the embedded default.
pub fn load_geometry(path: Option<&Path>) -> Result<Geometry, CliError> {
    match path {
        None => Ok(Geometry::default()),
        Some(p) => Geometry::from_toml_file(p).map_err(|e| CliError::Input(e.to_string())),
    }
}
