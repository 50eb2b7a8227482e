//! `tlpm calibrate` with a laser tracker's data in its own frame (a 6-DOF probe or reflector
//! targets: [`tlpm_core::calib::tracker`]), and `--validate`: the reports, the targets file,
//! the residual files.

use super::{CalibrateArgs, Rejected, num, params_json, print_params, rejected_json, too_few, write_residual_rows};
use crate::csvio::CsvOut;
use crate::error::CliError;
use serde_json::{Map, Value, json};
use std::io::Write;
use std::path::Path;
use tlpm_core::Geometry;
use tlpm_core::calib::tracker::{
    Probe, ResidualKind, Target, TrackerCalibration, TrackerMeasurement, TrackerOptions, calibrate_tracker,
    parse_targets, targets_to_toml, validate,
};
use tlpm_core::calib::{CalError, CalOptions, ParamStatus};

/// Reads a `--targets` file (exit 1 with the reason when it cannot be used).
pub(super) fn read_targets(path: &Path) -> Result<Vec<Target>, CliError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    parse_targets(&text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
}

/// A frame as JSON: `{position: [x, y, z], orientation: [qw, qx, qy, qz]}`.
pub(super) fn frame_json(f: &[f64; 7]) -> Value {
    json!({"position": [num(f[0]), num(f[1]), num(f[2])], "orientation": [num(f[3]), num(f[4]), num(f[5]), num(f[6])]})
}

/// Standard deviations of a frame: `{position_mm: [..], orientation_deg: [..]}`.
fn std_json(s: &[f64; 6]) -> Value {
    json!({"position_mm": [num(s[0]), num(s[1]), num(s[2])], "orientation_deg": [num(s[3]), num(s[4]), num(s[5])]})
}

fn residual_name(r: ResidualKind) -> &'static str {
    match r {
        ResidualKind::Inverse => "inverse",
        ResidualKind::Forward => "forward",
    }
}

fn figures_json(f: &[(String, f64)]) -> Value {
    Value::Object(f.iter().map(|(k, v)| (k.clone(), num(*v))).collect())
}

/// The `--json` report of a tracker calibration (docs/calibration.md).
pub(super) fn to_json(c: &TrackerCalibration) -> Value {
    let super::ParamsJson { params, std, nominal, fixed } = params_json(&c.params);
    let (tool, tool_std) = match &c.frame.tool {
        Some((t, s)) => (frame_json(t), std_json(s)),
        None => (frame_json(&c.geometry.params().frames.tool), Value::Null),
    };
    json!({
        "params": params,
        "std": std,
        "nominal": nominal,
        "residual": residual_name(c.residual),
        "rms_before": figures_json(&c.rms_before),
        "rms_after": figures_json(&c.rms_after),
        "iterations": c.iterations,
        "singular_values": c.singular_values.iter().map(|&s| num(s)).collect::<Vec<_>>(),
        "condition": num(c.condition),
        "unidentifiable": c.unidentifiable,
        "convention": c.convention,
        "combinations": c.combinations,
        "fixed": fixed,
        "outliers": c.outliers,
        "rows_used": c.rows_used,
        "rows_rejected": rejected_json(&c.rows_rejected),
        "sigma_ratio": num(c.sigma_ratio),
        "fingerprint": format!("{:016x}", c.geometry.fingerprint()),
        "frame": {
            "fitted": true,
            "base_in_world": frame_json(&c.frame.base_in_world),
            "base_in_world_std": std_json(&c.frame.base_std),
            "tool": tool,
            "tool_std": tool_std,
        },
        "targets": c.targets.iter().map(|t| json!({
            "name": t.name,
            "position": t.position.map(num),
            "std": t.std.map(num),
            "drawing": t.drawing.map(num),
        })).collect::<Vec<_>>(),
    })
}

fn print_table(so: &mut impl Write, c: &TrackerCalibration, a: &CalibrateArgs) -> std::io::Result<()> {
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

/// Calibration of tracker data: the frames (and targets or probe) fitted with the limbs.
#[allow(clippy::too_many_arguments)]
pub(super) fn calibrate_cmd(
    a: &CalibrateArgs,
    nominal: &Geometry,
    probe: &Probe,
    meas: &[TrackerMeasurement],
    unreadable: Vec<Rejected>,
    cal: CalOptions,
    residual: ResidualKind,
    path: &Path,
) -> Result<(), CliError> {
    let opts = TrackerOptions { cal, residual };
    let mut c = match calibrate_tracker(nominal, probe, meas, &opts) {
        Ok(c) => c,
        Err(CalError::TooFewRows { usable, params, needed, rejected }) => {
            return Err(too_few(path, usable, params, needed, rejected, unreadable));
        }
        Err(e) => return Err(CliError::Input(format!("{}: {e}", path.display()))),
    };
    c.rows_rejected.extend(unreadable);
    c.rows_rejected.sort_by_key(|r| r.0);
    if let Some(out) = &a.output {
        let fig: Vec<String> = c.rms_after.iter().map(|(k, v)| format!("{k} {v:.5}")).collect();
        let text = format!(
            "# tlpm calibrate: identified from {} in the tracker's frame ({} rows used; RMS after: {})\n{}",
            path.display(),
            c.rows_used,
            fig.join(", "),
            c.geometry.to_toml()
        );
        std::fs::write(out, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))?;
    }
    if let Some(out) = &a.targets_out {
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
        let text = format!(
            "# tlpm calibrate: targets identified from {}\n{}",
            path.display(),
            targets_to_toml(&targets, &notes)
        );
        std::fs::write(out, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))?;
    }
    if let Some(res) = &a.residuals {
        let rows = c.residuals.iter().map(|r| (r.row, r.used, &r.before[..], &r.after[..]));
        write_residual_rows(res, &c.residual_columns, rows)?;
    }
    let mut so = std::io::stdout().lock();
    if a.json {
        writeln!(so, "{}", serde_json::to_string_pretty(&to_json(&c)).unwrap_or_default())?;
    } else {
        print_table(&mut so, &c, a)?;
    }
    Ok(())
}

/// `--validate`: the geometry's predictions of fresh measurements.
pub(super) fn validate_cmd(a: &CalibrateArgs, g: &Geometry, probe: &Probe) -> Result<(), CliError> {
    let path = a.input.as_deref().ok_or_else(|| CliError::Input("--validate needs --input MEAS.csv".into()))?;
    let (meas, unreadable) = super::read_rows(path, probe)?;
    let mut v = validate(g, probe, &meas);
    v.rows_rejected.extend(unreadable);
    v.rows_rejected.sort_by_key(|r| r.0);
    if v.rows_used == 0 {
        let first = v.rows_rejected.first().map(|(r, w)| format!(": row {r}: {w}")).unwrap_or_default();
        return Err(CliError::Input(format!("{}: no row could be predicted{first}", path.display())));
    }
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
        let mut m = Map::new();
        m.insert("rows_used".into(), json!(v.rows_used));
        m.insert("rows_rejected".into(), rejected_json(&v.rows_rejected));
        for (k, x) in &v.figures {
            m.insert(k.clone(), num(*x));
        }
        m.insert("fingerprint".into(), json!(format!("{:016x}", g.fingerprint())));
        writeln!(so, "{}", serde_json::to_string_pretty(&Value::Object(m)).unwrap_or_default())?;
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
