//! `tlpm.workspace` and `tlpm.map_plane`: the analysis commands' reports (their `--json`, from
//! the same functions of the root crate) and cells, computed with the GIL released.

use crate::geometry::Geometry;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The error of an analysis, as the command line words it.
fn cli_error(e: tlpm::error::CliError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `tlpm workspace --local --json`'s report of `geometry`, as a JSON string, and the cells
/// (`class` bits, `kappa_jdir`, `kappa_orient`, each (nz, ny, nx)) when `cells` is true. The
/// options are the command's (validated by the same code).
#[pyfunction]
#[pyo3(signature = (geometry, resolution, orientation, rpy_deg, tilt_deg, tilt_dirs, kappa_max, cells))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn workspace_report(
    py: Python<'_>,
    geometry: PyRef<'_, Geometry>,
    resolution: usize,
    orientation: Option<Vec<f64>>,
    rpy_deg: Option<Vec<f64>>,
    tilt_deg: f64,
    tilt_dirs: usize,
    kappa_max: f64,
    cells: bool,
) -> PyResult<(String, [usize; 3], [[f64; 2]; 3], Option<(Vec<u8>, Vec<f64>, Vec<f64>)>)> {
    use tlpm::cli::analysis::{OrientationArgs, SampleArgs};
    let args =
        SampleArgs { orient: OrientationArgs { orientation, rpy_deg, kappa_max }, resolution, tilt_deg, tilt_dirs };
    let params = args.params(cells).map_err(cli_error)?;
    let g = (*geometry.inner).clone();
    let rep = py.detach(move || {
        let mut local = tlpm_core::conn::Local::new(g);
        tlpm_core::workspace::sample_with(&mut local, &params, &mut |_, _| ()).map(|r| (r, params))
    });
    let (rep, params) = match rep {
        Ok(x) => x,
        Err(never) => match never {},
    };
    let json = tlpm::cli::analysis::report_json(&rep, &params).to_string();
    let kept = rep.cells.map(|c| (c.class, c.kappa_jdir, c.kappa_orient));
    Ok((json, rep.grid.n, rep.grid.bounds, kept))
}

/// `tlpm map --local --json`'s report of `geometry` on `plane` (as a JSON string), and the
/// map's cells: the plane's in-plane bounds, `reachable`, `usable`, the chosen index's values,
/// `det_d`, `det_b` and `status`, each n × n (horizontal index fastest).
#[pyfunction]
#[pyo3(signature = (geometry, plane, index, resolution, gci_resolution, orientation, rpy_deg, kappa_max))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn map_report(
    py: Python<'_>,
    geometry: PyRef<'_, Geometry>,
    plane: &str,
    index: &str,
    resolution: usize,
    gci_resolution: usize,
    orientation: Option<Vec<f64>>,
    rpy_deg: Option<Vec<f64>>,
    kappa_max: f64,
) -> PyResult<(String, [[f64; 2]; 2], Vec<bool>, Vec<bool>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<u32>)> {
    use tlpm::cli::analysis::{OrientationArgs, map_report, parse_index, parse_plane};
    let plane = parse_plane(plane).map_err(PyValueError::new_err)?;
    let index = parse_index(index).map_err(PyValueError::new_err)?;
    let orient = OrientationArgs { orientation, rpy_deg, kappa_max };
    let g = (*geometry.inner).clone();
    let (map, _, report) = py
        .detach(move || {
            let mut b = tlpm::backend::local(g);
            map_report(&mut b, &orient, plane, resolution, index, gci_resolution)
        })
        .map_err(cli_error)?;
    let values = map.values_of(index).to_vec();
    Ok((report.to_string(), map.bounds, map.reachable, map.usable, values, map.det_d, map.det_b, map.status))
}
