//! [`Backend`]: where a command's kinematics run, in process or through a `tlpm-server` (by
//! shared memory or through a gateway). Every one is a
//! [`Connection`] answering in the layout of [`tlpm_core::ops`],
//! so every command is written once.

use crate::error::CliError;
use std::path::Path;
use tlpm_client::Client;
use tlpm_core::Geometry;
use tlpm_core::conn::{Connection, ErrInto, Local};
use tlpm_remote::RemoteClient;

/// The default service name used when neither `--local` nor `--service` is given.
pub const DEFAULT_SERVICE: &str = "tlpm";

/// A command's connection, whichever transport it uses.
pub type Backend = Box<dyn Connection<Error = CliError>>;

/// The kernels of `g` in this process.
pub fn local(g: Geometry) -> Backend {
    Box::new(ErrInto::<_, CliError>::new(Local::new(g)))
}

/// `--local` (with `geometry`, default: the embedded one), or a connection to `service`
/// (default [`DEFAULT_SERVICE`]) — through the gateway at `remote` (endpoint, Zenoh
/// configuration file) if given — whose geometry must then match `geometry` if given.
pub fn open(
    local_: bool,
    service: Option<&str>,
    remote: Option<(&str, Option<&Path>)>,
    geometry: Option<&Path>,
) -> Result<Backend, CliError> {
    if local_ {
        return Ok(local(load_geometry(geometry)?));
    }
    let wanted = geometry.map(|p| load_geometry(Some(p))).transpose()?;
    let name = service.unwrap_or(DEFAULT_SERVICE);
    let b: Backend = match remote {
        Some((endpoint, config)) => {
            Box::new(ErrInto::<_, CliError>::new(RemoteClient::connect_with(endpoint, name, config)?))
        }
        None => Box::new(ErrInto::<_, CliError>::new(Client::connect(name)?)),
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

/// The geometry file at `path`, or the embedded default.
pub fn load_geometry(path: Option<&Path>) -> Result<Geometry, CliError> {
    match path {
        None => Ok(Geometry::default()),
        Some(p) => Geometry::from_toml_file(p).map_err(|e| CliError::Input(e.to_string())),
    }
}
