//! `tlpm.Geometry`: one robot's geometry, as the server and the command line load it.

use crate::GeometryError;
use pyo3::prelude::*;
use std::sync::Arc;

/// A robot's geometry: `Geometry.default()` (the embedded one), `Geometry.load(path)` or
/// `Geometry.from_toml(text)` (the geometry file of docs/cli.md). Immutable; equal geometries
/// have equal fingerprints.
#[pyclass(module = "tlpm._native", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct Geometry {
    /// The geometry (shared by the `Local`s made from it).
    pub inner: Arc<tlpm_core::Geometry>,
}

/// The Python error of a geometry that does not load: its message as the command line prints
/// it, and `key` the key at fault.
pub fn geometry_error(py: Python<'_>, e: tlpm_core::GeometryError) -> PyErr {
    let err = GeometryError::new_err(e.to_string());
    let _ = err.value(py).setattr("key", e.key.clone());
    err
}

impl Geometry {
    /// A geometry object of `g`.
    pub fn of(g: tlpm_core::Geometry) -> Geometry {
        Geometry { inner: Arc::new(g) }
    }
}

#[pymethods]
impl Geometry {
    /// The embedded default geometry (the one `tlpm-server` serves without `--geometry`).
    #[staticmethod]
    fn default() -> Geometry {
        Geometry::of(tlpm_core::Geometry::default())
    }

    /// The geometry file at `path` (TOML). A missing, unreadable or invalid file raises
    /// `GeometryError` naming the file and, for a bad value, the key.
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Geometry> {
        tlpm_core::Geometry::from_toml_file(&path).map(Geometry::of).map_err(|e| geometry_error(py, e))
    }

    /// The geometry of a geometry file's text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Geometry> {
        tlpm_core::Geometry::from_toml_str(text).map(Geometry::of).map_err(|e| geometry_error(py, e))
    }

    /// The fingerprint, 16 hex digits, as `tlpm info` prints it.
    #[getter]
    fn fingerprint(&self) -> String {
        format!("{:016x}", self.inner.fingerprint())
    }

    /// A complete geometry file of this geometry (loads back to the same fingerprint).
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// The INFO payload a server of this geometry answers (the 56 parameter values, the
    /// fingerprint's halves, the largest batch): how `Local.info()` describes it, as a
    /// client does.
    fn _info_payload(&self) -> Vec<f64> {
        tlpm_wire::info_payload(&self.inner).to_vec()
    }

    fn __repr__(&self) -> String {
        format!("tlpm.Geometry(fingerprint='{}')", self.fingerprint())
    }

    fn __hash__(&self) -> u64 {
        self.inner.fingerprint()
    }

    /// Pickles as its geometry file (for process pools and Dask workers).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let from_toml = py.get_type::<Geometry>().getattr("from_toml")?;
        Ok((from_toml, (self.to_toml(),)))
    }
}

/// `tlpm info --json` of `geometry` (default: the embedded one), as a JSON string: its
/// fingerprint and file, and the protocol's tables (ops, their columns and costs, error
/// codes, status flags), from the same function as the command.
#[pyfunction]
#[pyo3(signature = (geometry=None))]
pub fn info_json(geometry: Option<PyRef<'_, Geometry>>) -> String {
    let g = geometry.map_or_else(tlpm_core::Geometry::default, |g| (*g.inner).clone());
    tlpm::cli::info_json(&g).to_string()
}
