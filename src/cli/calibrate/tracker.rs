//! `tlpm calibrate` with a laser tracker's data in its own frame (a 6-DOF probe or reflector
//! targets: [`tlpm_core::calib::tracker`]), and `--validate`: the tables, the targets file,
//! the validation's residual file.

use super::fit::{FitError, residual_name, validate_rows, validation_json};
use super::{CalibrateArgs, print_params};
use crate::csvio::CsvOut;
use crate::error::CliError;
use std::io::Write;
use std::path::Path;
use tlpm_core::Geometry;
use tlpm_core::calib::ParamStatus;
use tlpm_core::calib::tracker::{Probe, Target, TrackerCalibration, parse_targets, targets_to_toml};

/// Reads a `--targets` file (exit 1 with the reason when it cannot be used).
pub(super) fn read_targets(path: &Path) -> Result<Vec<Target>, CliError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    parse_targets(&text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
}

pub(super) fn print_table(so: &mut impl Write, c: &TrackerCalibration, a: &CalibrateArgs) -> std::io::Result<()> {
    let est = c.params.iter().filter(|p| p.status == ParamStatus::Estimated).count();
    let held = c.params.iter().filter(|p| p.status == ParamStatus::Held).count();
    writeln!(
        so,
        "tracker calibration ({} residual): {} rows used, {} rejected, {} outliers; {est} limb parameters estimated, {held} held, {} fixed; {} iterations",
        residual_name(c.residual),
        c.rows_used,
        c.rows_rejected.len(),
        c.outliers.len(),
        c.params.len() - est - held,
        c.iterations
    )?;
    let fig = |f: &[(String, f64)]| f.iter().map(|(k, v)| format!("{k} {v:.5}")).collect::<Vec<_>>().join(", ");
    writeln!(
        so,
        "RMS with the registration alone {}; after {} (stated noise {} mm, {} deg; residuals/noise {:.3})",
        fig(&c.rms_before),
        fig(&c.rms_after),
        a.sigma_mm,
        a.sigma_deg,
        c.sigma_ratio
    )?;
    let f = &c.frame;
    let b = f.base_in_world;
    writeln!(
        so,
        "base_in_world: position [{:.4}, {:.4}, {:.4}] mm (std {:.1e} {:.1e} {:.1e}), orientation [{:.9}, {:.9}, {:.9}, {:.9}] (std {:.1e} {:.1e} {:.1e} deg)",
        b[0],
        b[1],
        b[2],
        f.base_std[0],
        f.base_std[1],
        f.base_std[2],
        b[3],
        b[4],
        b[5],
        b[6],
        f.base_std[3],
        f.base_std[4],
        f.base_std[5]
    )?;
    if let Some((t, s)) = &f.tool {
        writeln!(
            so,
            "probe (tool): position [{:.4}, {:.4}, {:.4}] mm (std {:.1e} {:.1e} {:.1e}), orientation [{:.9}, {:.9}, {:.9}, {:.9}] (std {:.1e} {:.1e} {:.1e} deg)",
            t[0], t[1], t[2], s[0], s[1], s[2], t[3], t[4], t[5], t[6], s[3], s[4], s[5]
        )?;
    }
    for t in &c.targets {
        writeln!(
            so,
            "target {}: [{:.4}, {:.4}, {:.4}] mm (std {:.1e} {:.1e} {:.1e}; drawing [{}, {}, {}])",
            t.name,
            t.position[0],
            t.position[1],
            t.position[2],
            t.std[0],
            t.std[1],
            t.std[2],
            t.drawing[0],
            t.drawing[1],
            t.drawing[2]
        )?;
    }
    print_params(so, &c.params, &c.convention, &c.combinations, &c.outliers, &c.rows_rejected)?;
    if let Some(out) = &a.output {
        writeln!(so, "wrote {} (fingerprint {:016x})", out.display(), c.geometry.fingerprint())?;
    }
    Ok(())
}

/// `--targets-out`: the identified targets (the `--targets` format), when asked for.
pub(super) fn write_targets_out(a: &CalibrateArgs, c: &TrackerCalibration, path: &Path) -> Result<(), CliError> {
    let Some(out) = &a.targets_out else { return Ok(()) };
    if c.targets.is_empty() {
        return Err(CliError::Input("--targets-out: the data have no targets (use --targets)".into()));
    }
    let targets: Vec<Target> =
        c.targets.iter().map(|t| Target { name: t.name.clone(), position: t.position }).collect();
    let notes: Vec<String> = c
        .targets
        .iter()
        .map(|t| {
            format!(
                "identified; std [{:.2e}, {:.2e}, {:.2e}] mm; drawing {:?}",
                t.std[0], t.std[1], t.std[2], t.drawing
            )
        })
        .collect();
    let text =
        format!("# tlpm calibrate: targets identified from {}\n{}", path.display(), targets_to_toml(&targets, &notes));
    std::fs::write(out, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))
}

/// `--validate`: the geometry's predictions of fresh measurements.
pub(super) fn validate_cmd(a: &CalibrateArgs, g: &Geometry, probe: &Probe) -> Result<(), CliError> {
    let path = a.input.as_deref().ok_or_else(|| CliError::Input("--validate needs --input MEAS.csv".into()))?;
    let (meas, unreadable) = super::read_rows(path, probe)?;
    let v = match validate_rows(g, probe, a.sigma_mm, &meas, unreadable) {
        Ok(v) => v,
        Err(FitError::TooFewRows { rejected, .. }) => {
            let first = rejected.first().map(|(r, w)| format!(": row {r}: {w}")).unwrap_or_default();
            return Err(CliError::Input(format!("{}: no row could be predicted{first}", path.display())));
        }
        Err(e) => return Err(CliError::Input(e.to_string())),
    };
    if let Some(res) = &a.residuals {
        let header: Vec<&str> = ["row"].into_iter().chain(v.columns.iter().map(String::as_str)).collect();
        let mut w = CsvOut::new(crate::cli::batch::open_output(&Some(res.to_path_buf()))?, &header)?;
        for (row, values) in &v.rows {
            w.row_prefixed(&[&row.to_string()], values, &[])?;
        }
        w.finish()?;
    }
    let mut so = std::io::stdout().lock();
    if a.json {
        writeln!(so, "{}", serde_json::to_string_pretty(&validation_json(g, &v)).unwrap_or_default())?;
    } else {
        writeln!(so, "validation: {} rows predicted, {} rejected", v.rows_used, v.rows_rejected.len())?;
        for (k, x) in &v.figures {
            writeln!(so, "{k:<22} {x:.6}")?;
        }
        for (row, why) in &v.rows_rejected {
            writeln!(so, "rejected row {row}: {why}")?;
        }
    }
    Ok(())
}
