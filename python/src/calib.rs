//! `tlpm.calibrate` and `tlpm.validate`: the calibration of `tlpm calibrate` on numpy arrays,
//! through the command's own pipeline (`tlpm::cli::calibrate::fit`), so that the identified
//! geometry and the report are the command's, field for field.

use crate::arrays::rows_in;
use crate::geometry::Geometry;
use crate::{CalibrationError, DivergedError, RegistrationError, TargetsError, TooFewRowsError};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use tlpm::cli::calibrate::fit::{self, Fit, FitError, FrameMode};
use tlpm_core::calib::CalError;
use tlpm_core::calib::tracker::{Probe, Target, TrackerMeasurement};

/// A reflector target: its name and position (mm, platform frame).
type TargetSpec = (String, [f64; 3]);

/// The Python error of a failed calibration: `ValueError` for a bad request, else the
/// subclass of `CalibrationError` that names the failure (`TooFewRowsError` carries
/// `usable`, `params`, `needed` and `rejected`, a list of `(row, reason)`).
fn fit_error(py: Python<'_>, e: FitError) -> PyErr {
    let msg = e.to_string();
    match e {
        FitError::Options(m) => PyValueError::new_err(m),
        FitError::TooFewRows { usable, params, needed, rejected } => {
            let text = format!("{msg}{}", fit::rejected_lines(&rejected));
            too_few_error(py, text, (usable, params, needed), rejected)
        }
        FitError::Failed(CalError::Diverged(_)) => DivergedError::new_err(msg),
        FitError::Failed(CalError::Registration(_)) => RegistrationError::new_err(msg),
        FitError::Failed(CalError::Targets(_)) => TargetsError::new_err(msg),
        FitError::Failed(_) => CalibrationError::new_err(msg),
    }
}

/// `TooFewRowsError(text)` with its `usable`, `params` and `needed` counts and the `rejected`
/// rows `(row, reason)` as attributes.
fn too_few_error(
    py: Python<'_>,
    text: String,
    (usable, params, needed): (usize, usize, usize),
    rejected: Vec<(usize, String)>,
) -> PyErr {
    let err = TooFewRowsError::new_err(text);
    let v = err.value(py);
    let _ = v.setattr("usable", usable);
    let _ = v.setattr("params", params);
    let _ = v.setattr("needed", needed);
    let _ = v.setattr("rejected", rejected);
    err
}

/// The probe of a target list (none: a 6-DOF pose probe).
fn probe_of(targets: Option<Vec<TargetSpec>>) -> Probe {
    match targets {
        None => Probe::Pose,
        Some(t) => Probe::Targets(t.into_iter().map(|(name, position)| Target { name, position }).collect()),
    }
}

/// The measurement rows of `readings` (n, 6) and `measured` (n, the probe's columns), numbered
/// from 1 as the command numbers a file's data rows.
fn measurements(
    readings: &Bound<'_, PyAny>,
    measured: &Bound<'_, PyAny>,
    probe: &Probe,
) -> PyResult<Vec<TrackerMeasurement>> {
    let cols = probe.columns().len();
    let (r, n) = rows_in("readings", readings, 6, None)?;
    let (m, _) = rows_in("measured", measured, cols, Some(n))?;
    // SAFETY: `rows_in` checked both arrays: float64, C-contiguous, aligned, n rows of 6 and
    // `cols` values, alive (borrowed) while they are copied here, with the GIL held.
    #[allow(unsafe_code)]
    let (r, m) = unsafe { (std::slice::from_raw_parts(r, 6 * n), std::slice::from_raw_parts(m, cols * n)) };
    Ok((0..n)
        .map(|i| TrackerMeasurement {
            row: i + 1,
            readings: std::array::from_fn(|k| r[6 * i + k]),
            measured: m[cols * i..cols * (i + 1)].to_vec(),
        })
        .collect())
}

/// The reflector targets of a `--targets` file: a list of `(name, (x, y, z))`.
#[pyfunction]
pub fn read_targets(path: std::path::PathBuf) -> PyResult<Vec<TargetSpec>> {
    let text = std::fs::read_to_string(&path)
        .map_err(|e| TargetsError::new_err(format!("cannot read {}: {e}", path.display())))?;
    let t = tlpm_core::calib::tracker::parse_targets(&text)
        .map_err(|e| TargetsError::new_err(format!("{}: {e}", path.display())))?;
    Ok(t.into_iter().map(|t| (t.name, t.position)).collect())
}

/// A calibration's result for the package: the `--json` report (a JSON string), the geometry,
/// and the residuals (their names; each row's number, whether it was used, before and after).
type Calibrated = (String, Geometry, Vec<String>, Vec<usize>, Vec<bool>, Vec<f64>, Vec<f64>);

/// `tlpm calibrate --json` on arrays: `readings` (n, 6: l1..l3 mm from home, φ1..φ3 rad) and
/// `measured` (n, 7 poses x y z qw qx qy qz; or with `targets`, n × 3 per target), from
/// `geometry` with the command's options. The GIL is released while it fits.
#[pyfunction]
#[pyo3(signature = (geometry, readings, measured, params, targets, residual, frame, sigma_mm, sigma_deg, max_iterations))]
#[allow(clippy::too_many_arguments)]
pub fn calibrate(
    py: Python<'_>,
    geometry: PyRef<'_, Geometry>,
    readings: &Bound<'_, PyAny>,
    measured: &Bound<'_, PyAny>,
    params: &str,
    targets: Option<Vec<TargetSpec>>,
    residual: Option<&str>,
    frame: &str,
    sigma_mm: f64,
    sigma_deg: f64,
    max_iterations: usize,
) -> PyResult<Calibrated> {
    let probe = probe_of(targets);
    let residual = residual.map(fit::parse_residual).transpose().map_err(|e| fit_error(py, e))?;
    let frame = FrameMode::parse(frame).map_err(|e| fit_error(py, e))?;
    let nominal = geometry.inner.clone();
    let request = Fit::new(&nominal, &probe, params, residual, frame, sigma_mm, sigma_deg, max_iterations)
        .map_err(|e| fit_error(py, e))?;
    let meas = measurements(readings, measured, &probe)?;
    let out = py.detach(|| {
        let fitted = request.run(&meas, Vec::new())?;
        let (names, rows) = fitted.residuals();
        let (mut nums, mut used, mut before, mut after) = (vec![], vec![], vec![], vec![]);
        for (row, u, b, a) in rows {
            nums.push(row);
            used.push(u);
            before.extend_from_slice(b);
            after.extend_from_slice(a);
        }
        Ok::<_, FitError>((
            fitted.to_json().to_string(),
            Geometry::of(fitted.geometry().clone()),
            names,
            nums,
            used,
            before,
            after,
        ))
    });
    out.map_err(|e| fit_error(py, e))
}

/// `tlpm calibrate --validate --json` on arrays: `geometry`'s predictions of the measured
/// quantity from the readings (its frames; the targets' positions), as a JSON string, and
/// each predicted row's errors (their names, row numbers, values).
#[pyfunction]
#[pyo3(signature = (geometry, readings, measured, targets, sigma_mm))]
#[allow(clippy::type_complexity)]
pub fn validate(
    py: Python<'_>,
    geometry: PyRef<'_, Geometry>,
    readings: &Bound<'_, PyAny>,
    measured: &Bound<'_, PyAny>,
    targets: Option<Vec<TargetSpec>>,
    sigma_mm: f64,
) -> PyResult<(String, Vec<String>, Vec<usize>, Vec<f64>)> {
    let probe = probe_of(targets);
    let meas = measurements(readings, measured, &probe)?;
    let g = geometry.inner.clone();
    let v = py.detach(|| fit::validate_rows(&g, &probe, sigma_mm, &meas, Vec::new())).map_err(|e| match e {
        FitError::TooFewRows { rejected, .. } => {
            let first = rejected.first().map(|(r, w)| format!(": row {r}: {w}")).unwrap_or_default();
            too_few_error(py, format!("no row could be predicted{first}"), (0, 0, 1), rejected)
        }
        e => fit_error(py, e),
    })?;
    let json = fit::validation_json(&g, &v).to_string();
    let rows = v.rows.iter().map(|(r, _)| *r).collect();
    let values = v.rows.iter().flat_map(|(_, x)| x.iter().copied()).collect();
    Ok((json, v.columns, rows, values))
}
