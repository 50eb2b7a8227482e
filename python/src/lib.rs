//! `tlpm._native`: the TLPM model in the Python process. The kernels, the workspace analysis,
//! the plane maps and calibration of the Rust crates, called with numpy arrays; the Python
//! package `tlpm` wraps it (`tlpm.Local`, `tlpm.Geometry`, `tlpm.workspace`, …) beside its
//! shared-memory and Zenoh clients. Every call releases the GIL while it computes.
//!
//! - `Geometry`: a robot's geometry (the embedded default, a TOML file or text).
//! - `Local`: the clients' calls (`ik`, `fk`, `jacobian`, `check`) on the kernels in process,
//!   through the one road of every call (`Kernel::run_split_with`), bit for bit the answers of
//!   a server of the same geometry.
//! - `workspace_report`, `map_report`: the analysis commands' numbers (their `--json` reports,
//!   from the same functions).
//! - `calibrate`, `validate`: `tlpm calibrate` and its `--validate` on arrays (the command's
//!   own pipeline and `--json` report).
//! - `DesignTask`, `evaluate_designs`, `DesignOptimizer`: the design indices of `tlpm design`
//!   and its search as an ask/tell object (`tlpm.design`, on every core or a cluster).
//! - `info_json`: the geometry and protocol tables of `tlpm info --json` (the package's op
//!   numbers, row layouts and costs come from it).

mod analysis;
mod arrays;
mod calib;
mod design;
mod geometry;
mod kernels;
mod rows;

use pyo3::prelude::*;

pyo3::create_exception!(
    tlpm,
    TlpmError,
    pyo3::exceptions::PyException,
    "Base class of tlpm's errors (the clients', the geometry's, calibration's)."
);
pyo3::create_exception!(
    tlpm,
    GeometryError,
    TlpmError,
    "A geometry that cannot be loaded: `key` names the TOML key at fault (empty for the whole file)."
);

pyo3::create_exception!(
    tlpm,
    CalibrationError,
    TlpmError,
    "A calibration that gave no geometry (the base of the calibration errors below)."
);
pyo3::create_exception!(
    tlpm,
    TooFewRowsError,
    CalibrationError,
    "Too few usable measurement rows for the parameters: `usable`, `params`, `needed`, and `rejected` (a list of (row, reason))."
);
pyo3::create_exception!(
    tlpm,
    DivergedError,
    CalibrationError,
    "The fit did not converge, or converged to parameters that are not a geometry."
);
pyo3::create_exception!(
    tlpm,
    RegistrationError,
    CalibrationError,
    "The tracker's frame cannot be registered (too few points, points on a line)."
);
pyo3::create_exception!(
    tlpm,
    TargetsError,
    CalibrationError,
    "Reflector targets that cannot be used (a bad target list or file, or a residual they cannot take)."
);

/// The module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("TlpmError", py.get_type::<TlpmError>())?;
    m.add("GeometryError", py.get_type::<GeometryError>())?;
    m.add("CalibrationError", py.get_type::<CalibrationError>())?;
    m.add("TooFewRowsError", py.get_type::<TooFewRowsError>())?;
    m.add("DivergedError", py.get_type::<DivergedError>())?;
    m.add("RegistrationError", py.get_type::<RegistrationError>())?;
    m.add("TargetsError", py.get_type::<TargetsError>())?;
    m.add_class::<geometry::Geometry>()?;
    m.add_class::<kernels::Kernels>()?;
    m.add_function(wrap_pyfunction!(geometry::info_json, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::workspace_report, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::map_report, m)?)?;
    m.add_function(wrap_pyfunction!(kernels::kernel_seconds, m)?)?;
    m.add_function(wrap_pyfunction!(kernels::set_result_types, m)?)?;
    m.add_function(wrap_pyfunction!(kernels::options_bits, m)?)?;
    m.add_function(wrap_pyfunction!(calib::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(calib::validate, m)?)?;
    m.add_function(wrap_pyfunction!(calib::read_targets, m)?)?;
    m.add_class::<design::Task>()?;
    m.add_class::<design::Optimizer>()?;
    m.add_function(wrap_pyfunction!(design::design_index_names, m)?)?;
    m.add_function(wrap_pyfunction!(design::evaluate_designs, m)?)?;
    Ok(())
}
