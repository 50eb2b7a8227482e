//! `tlpm calibrate`: identifies a built robot's per-limb geometry and encoder offsets from
//! measured poses and the joint readings at them ([`tlpm_core::calib`]), or plans where to
//! measure (`--plan N`). In process: calibration is a computation over a file, not a service
//! call. See `docs/calibration.md`.

use crate::csvio::CsvOut;
use crate::error::CliError;
use serde_json::{Map, Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};
use tlpm_core::Geometry;
use tlpm_core::calib::{CalError, CalOptions, Calibration, Measurement, ParamStatus, calibrate, parse_params};

/// The columns of a pose file (`--plan`'s output, `--simulate`'s `--poses`).
const POSE_COLUMNS: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];

/// The input columns, in the order a measurement holds them.
pub const COLUMNS: [&str; 13] = ["l1", "l2", "l3", "phi1", "phi2", "phi3", "x", "y", "z", "qw", "qx", "qy", "qz"];

/// Largest measurement file read (100 000 rows of 13 numbers are ≈ 30 MB).
pub const MAX_INPUT_BYTES: u64 = 1 << 30;

/// The options of `tlpm calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The measurements: CSV with columns l1,l2,l3,phi1,phi2,phi3,x,y,z,qw,qx,qy,qz (readings
    /// in mm from home and radians; the measured pose in the fixed frame, mm and a unit
    /// quaternion). Extra columns are ignored.
    #[arg(long, value_name = "MEAS.csv", required_unless_present_any = ["plan", "simulate"])]
    input: Option<PathBuf>,
    /// The nominal geometry the fit starts from and keeps for everything not identified
    /// (default: the embedded one).
    #[arg(long, value_name = "FILE")]
    geometry: Option<PathBuf>,
    /// Parameters to identify: all (default), geometry, offsets, or a list of keys such as
    /// `h,l_offset,phi_offset_deg[2]` (L, h, eta1_deg, eta2_deg, alpha1_deg, alpha2_deg,
    /// beta2_deg, l_offset, phi_offset_deg; `KEY[i]` for limb i only).
    #[arg(long, value_name = "SET", default_value = "all")]
    params: String,
    /// Write the identified geometry (a complete geometry file) here; with --plan the poses,
    /// with --simulate the measurements (default then: standard output).
    #[arg(long, value_name = "CAL.toml")]
    output: Option<PathBuf>,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Write each row's residuals before and after (mm, degrees) to this CSV.
    #[arg(long, value_name = "FILE.csv")]
    residuals: Option<PathBuf>,
    /// Noise of a prismatic residual (mm).
    #[arg(long, default_value_t = 0.01)]
    sigma_mm: f64,
    /// Noise of a rotary residual (degrees).
    #[arg(long, default_value_t = 0.005)]
    sigma_deg: f64,
    /// Most Levenberg–Marquardt iterations per fit.
    #[arg(long, default_value_t = 100)]
    max_iterations: usize,
    /// Instead of calibrating: choose N measurement poses (D-optimal) and write them
    /// (x,y,z,qw,qx,qy,qz) to --output or standard output.
    #[arg(long, value_name = "N")]
    plan: Option<usize>,
    /// Random usable candidate poses the plan is chosen from (default 20 N, at least 500).
    #[arg(long, value_name = "COUNT")]
    candidates: Option<usize>,
    /// Seed of the plan's candidates and of --simulate's noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Instead of calibrating: simulate measurements of the robot whose true geometry is
    /// this file at the poses of --poses, and write them (the --input format) to --output or
    /// standard output: its exact readings, and the poses with measurement noise.
    #[arg(long, value_name = "TRUTH.toml", conflicts_with_all = ["plan", "input"], requires = "poses")]
    simulate: Option<PathBuf>,
    /// The poses to simulate (CSV x,y,z,qw,qx,qy,qz, e.g. from --plan).
    #[arg(long, value_name = "POSES.csv")]
    poses: Option<PathBuf>,
    /// Standard deviation of the simulated position measurement, per axis (mm).
    #[arg(long, default_value_t = 0.005)]
    noise_mm: f64,
    /// Standard deviation of the simulated orientation measurement, about each axis (degrees).
    #[arg(long, default_value_t = 0.001)]
    noise_deg: f64,
}

/// Runs `tlpm calibrate`.
pub fn run(a: &CalibrateArgs) -> Result<(), CliError> {
    let nominal = crate::backend::load_geometry(a.geometry.as_deref())?;
    for (name, v) in [("--sigma-mm", a.sigma_mm), ("--sigma-deg", a.sigma_deg)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CliError::Input(format!("{name} must be a positive number, found {v}")));
        }
    }
    if let Some(n) = a.plan {
        return plan(a, &nominal, n);
    }
    if let (Some(truth), Some(poses)) = (&a.simulate, &a.poses) {
        return simulate(a, truth, poses);
    }
    let free = parse_params(&a.params).map_err(|e| CliError::Input(format!("--params: {e}")))?;
    if a.max_iterations == 0 {
        return Err(CliError::Input("--max-iterations must be at least 1".into()));
    }
    let path = a.input.as_deref().ok_or_else(|| CliError::Input("--input MEAS.csv is required".into()))?;
    let (meas, unreadable) = read_measurements(path)?;
    let opts = CalOptions {
        free,
        sigma_mm: a.sigma_mm,
        sigma_deg: a.sigma_deg,
        max_iterations: a.max_iterations,
        ..CalOptions::default()
    };
    let mut cal = match calibrate(&nominal, &meas, &opts) {
        Ok(c) => c,
        Err(CalError::TooFewRows { usable, params, mut rejected }) => {
            rejected.extend(unreadable);
            rejected.sort_by_key(|r| r.0);
            let mut msg = format!(
                "{}: {usable} usable measurement rows for {params} parameters; at least {params} are needed",
                path.display()
            );
            for (row, why) in rejected.iter().take(10) {
                msg.push_str(&format!("\n  row {row}: {why}"));
            }
            if rejected.len() > 10 {
                msg.push_str(&format!("\n  … and {} more rejected rows", rejected.len() - 10));
            }
            return Err(CliError::Input(msg));
        }
        Err(e) => return Err(CliError::Input(e.to_string())),
    };
    cal.rows_rejected.extend(unreadable);
    cal.rows_rejected.sort_by_key(|r| r.0);
    if let Some(out) = &a.output {
        let text = format!(
            "# tlpm calibrate: identified from {} ({} rows used; RMS {:.4} mm, {:.5} deg after)\n{}",
            path.display(),
            cal.rows_used,
            cal.rms_after.l_mm,
            cal.rms_after.phi_deg,
            cal.geometry.to_toml()
        );
        std::fs::write(out, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))?;
    }
    if let Some(res) = &a.residuals {
        write_residuals(res, &cal)?;
    }
    let mut so = std::io::stdout().lock();
    if a.json {
        writeln!(so, "{}", serde_json::to_string_pretty(&to_json(&cal)).unwrap_or_default())?;
    } else {
        print_table(&mut so, &cal, a)?;
    }
    Ok(())
}

/// A row refused, with the reason.
pub type Rejected = (usize, String);

/// Reads the measurement CSV: a header naming the 13 columns is required (exit 1 without it);
/// a data row that does not parse is returned as rejected with its reason, the rest read.
/// Rows are numbered from 1 (the first data row, the file's line 2).
pub fn read_measurements(path: &Path) -> Result<(Vec<Measurement>, Vec<Rejected>), CliError> {
    let meta = std::fs::metadata(path).map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    if !meta.is_file() {
        return Err(CliError::Input(format!("{} is not a regular file", path.display())));
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(CliError::Input(format!("{} is over {MAX_INPUT_BYTES} bytes", path.display())));
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    let header =
        rdr.headers().map_err(|e| CliError::Input(format!("{}: cannot read the header: {e}", path.display())))?;
    let index: Vec<usize> = COLUMNS
        .iter()
        .map(|c| {
            header.iter().position(|h| h.eq_ignore_ascii_case(c)).ok_or_else(|| {
                CliError::Input(format!(
                    "{}: the header lacks column `{c}` (expected {})",
                    path.display(),
                    COLUMNS.join(",")
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let (mut meas, mut bad) = (Vec::new(), Vec::new());
    for (k, rec) in rdr.records().enumerate() {
        let row = k + 1;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                bad.push((row, format!("cannot be read: {e}")));
                continue;
            }
        };
        let mut v = [0.0; 13];
        let mut why = None;
        for (c, &i) in index.iter().enumerate() {
            match rec.get(i).map(crate::csvio::parse_f64) {
                Some(Some(x)) => v[c] = x,
                Some(None) => {
                    why = Some(format!("`{}` is not a number (column `{}`)", &rec[i], COLUMNS[c]));
                    break;
                }
                None => {
                    why = Some(format!("{} fields, column `{}` is missing", rec.len(), COLUMNS[c]));
                    break;
                }
            }
        }
        match why {
            Some(w) => bad.push((row, w)),
            None => meas.push(Measurement {
                row,
                readings: [v[0], v[1], v[2], v[3], v[4], v[5]],
                pose: [v[6], v[7], v[8], v[9], v[10], v[11], v[12]],
            }),
        }
    }
    Ok((meas, bad))
}

fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The `--json` form (docs/calibration.md).
pub fn to_json(c: &Calibration) -> Value {
    let mut params = Map::new();
    let mut std = Map::new();
    let mut nominal = Map::new();
    let (mut held, mut fixed) = (vec![], vec![]);
    for p in &c.params {
        params.insert(p.name.clone(), num(p.value));
        std.insert(p.name.clone(), num(p.std));
        nominal.insert(p.name.clone(), num(p.nominal));
        match p.status {
            ParamStatus::Held => held.push(p.name.clone()),
            ParamStatus::Fixed => fixed.push(p.name.clone()),
            ParamStatus::Estimated => {}
        }
    }
    let rms = |r: &tlpm_core::calib::Rms| json!({"l_mm": num(r.l_mm), "phi_deg": num(r.phi_deg)});
    json!({
        "params": params,
        "std": std,
        "nominal": nominal,
        "rms_before": rms(&c.rms_before),
        "rms_after": rms(&c.rms_after),
        "iterations": c.iterations,
        "singular_values": c.singular_values.iter().map(|&s| num(s)).collect::<Vec<_>>(),
        "condition": num(c.condition),
        "unidentifiable": c.unidentifiable,
        "combinations": c.combinations,
        "fixed": fixed,
        "outliers": c.outliers,
        "rows_used": c.rows_used,
        "rows_rejected": c.rows_rejected.iter().map(|(row, reason)| json!({"row": row, "reason": reason})).collect::<Vec<_>>(),
        "sigma_ratio": num(c.sigma_ratio),
        "fingerprint": format!("{:016x}", c.geometry.fingerprint()),
    })
}

fn print_table(so: &mut impl Write, c: &Calibration, a: &CalibrateArgs) -> std::io::Result<()> {
    let est = c.params.iter().filter(|p| p.status == ParamStatus::Estimated).count();
    writeln!(
        so,
        "calibration: {} rows used, {} rejected, {} outliers; {est} parameters estimated, {} held, {} fixed; {} iterations",
        c.rows_used,
        c.rows_rejected.len(),
        c.outliers.len(),
        c.unidentifiable.len(),
        c.params.len() - est - c.unidentifiable.len(),
        c.iterations
    )?;
    writeln!(
        so,
        "RMS before {:.5} mm {:.6} deg, after {:.5} mm {:.6} deg (stated noise {} mm, {} deg; residuals/noise {:.3})",
        c.rms_before.l_mm,
        c.rms_before.phi_deg,
        c.rms_after.l_mm,
        c.rms_after.phi_deg,
        a.sigma_mm,
        a.sigma_deg,
        c.sigma_ratio
    )?;
    let sv: Vec<String> = c.singular_values.iter().map(|s| format!("{s:.3e}")).collect();
    writeln!(so, "scaled Jacobian: condition {:.3e}, singular values {}", c.condition, sv.join(" "))?;
    writeln!(so, "{:<18} {:>14} {:>14} {:>11} {:>11}  status", "parameter", "nominal", "identified", "std", "change")?;
    for p in &c.params {
        let status = match p.status {
            ParamStatus::Estimated => "estimated",
            ParamStatus::Held => "held: not determined by the data",
            ParamStatus::Fixed => "fixed (--params)",
        };
        writeln!(
            so,
            "{:<18} {:>14.6} {:>14.6} {:>11.2e} {:>+11.6}  {status}",
            p.name,
            p.nominal,
            p.value,
            p.std,
            p.value - p.nominal
        )?;
    }
    for comb in &c.combinations {
        writeln!(so, "undetermined direction: {comb}")?;
    }
    if !c.outliers.is_empty() {
        let rows: Vec<String> = c.outliers.iter().map(|r| r.to_string()).collect();
        writeln!(so, "outliers (left out): rows {}", rows.join(", "))?;
    }
    for (row, why) in &c.rows_rejected {
        writeln!(so, "rejected row {row}: {why}")?;
    }
    if let Some(out) = &a.output {
        writeln!(so, "wrote {} (fingerprint {:016x})", out.display(), c.geometry.fingerprint())?;
    }
    Ok(())
}

fn write_residuals(path: &Path, c: &Calibration) -> Result<(), CliError> {
    let names = ["l1_mm", "l2_mm", "l3_mm", "phi1_deg", "phi2_deg", "phi3_deg"];
    let cols: Vec<String> =
        ["before", "after"].iter().flat_map(|w| names.iter().map(move |n| format!("{w}_{n}"))).collect();
    let header: Vec<&str> = ["row", "used"].into_iter().chain(cols.iter().map(String::as_str)).collect();
    let mut w = CsvOut::new(super::batch::open_output(&Some(path.to_path_buf()))?, &header)?;
    for r in &c.residuals {
        let values: Vec<f64> = r.before.iter().chain(&r.after).copied().collect();
        w.row_prefixed(&[&r.row.to_string(), if r.used { "true" } else { "outlier" }], &values, &[])?;
    }
    w.finish()?;
    Ok(())
}

fn plan(a: &CalibrateArgs, g: &Geometry, n: usize) -> Result<(), CliError> {
    if !(1..=100_000).contains(&n) {
        return Err(CliError::Input(format!("--plan N: N must be within 1..=100000, found {n}")));
    }
    let cands = a.candidates.unwrap_or((20 * n).max(500));
    if cands < n {
        return Err(CliError::Input(format!("--candidates {cands} is fewer than the {n} poses asked for")));
    }
    let ratio = a.sigma_mm / a.sigma_deg.to_radians();
    let p = tlpm_core::calib::plan::plan(g, n, cands, ratio, a.seed);
    if p.poses.len() < n {
        return Err(CliError::Input(format!(
            "only {} usable poses were found in the workspace (of {n} asked for)",
            p.poses.len()
        )));
    }
    let mut w = CsvOut::new(super::batch::open_output(&a.output)?, &POSE_COLUMNS)?;
    for pose in &p.poses {
        w.row(pose, &[])?;
    }
    w.finish()?;
    let summary = format!(
        "plan: {n} poses from {} usable candidates; observability index det(JᵀJ)^(1/27)/N {:.4e}, the first {n} random candidates {:.4e} ({:.2}×)",
        p.candidates,
        p.index,
        p.random_index,
        p.index / p.random_index
    );
    let j = json!({"poses": n, "candidates": p.candidates, "index": num(p.index), "random_index": num(p.random_index)});
    let line = if a.json { j.to_string() } else { summary };
    // The summary goes beside the CSV: to standard output when the poses went to a file.
    if a.output.is_some() {
        println!("{line}");
    } else {
        eprintln!("{line}");
    }
    Ok(())
}

/// `--simulate`: the measurements a robot of geometry `truth` would give at `poses`.
fn simulate(a: &CalibrateArgs, truth: &Path, poses: &Path) -> Result<(), CliError> {
    for (name, v) in [("--noise-mm", a.noise_mm), ("--noise-deg", a.noise_deg)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(CliError::Input(format!("{name} must be a number ≥ 0, found {v}")));
        }
    }
    let g = crate::backend::load_geometry(Some(truth))?;
    let mut rdr = crate::csvio::ColumnReader::new(
        std::fs::File::open(poses).map_err(|e| CliError::Input(format!("cannot read {}: {e}", poses.display())))?,
        &POSE_COLUMNS,
    )?;
    let mut soa = Vec::new();
    let n = rdr.read_chunk(usize::MAX, &mut soa)?;
    let mut list = Vec::with_capacity(n);
    for r in 0..n {
        let x: [f64; 7] = std::array::from_fn(|k| soa[k * n + r]);
        list.push(
            tlpm_core::Pose::from_array(x)
                .ok_or_else(|| CliError::Input(format!("{} row {}: not a pose", poses.display(), r + 1)))?,
        );
    }
    let meas = tlpm_core::calib::simulate(&g, &list, a.noise_mm, a.noise_deg, a.seed);
    let skipped = n - meas.len();
    let mut w = CsvOut::new(super::batch::open_output(&a.output)?, &COLUMNS)?;
    for m in &meas {
        let row: Vec<f64> = m.readings.iter().chain(&m.pose).copied().collect();
        w.row(&row, &[])?;
    }
    w.finish()?;
    eprintln!(
        "simulated {} measurements of {} ({skipped} poses skipped: not reachable cleanly by that robot); pose noise {} mm, {} deg",
        meas.len(),
        truth.display(),
        a.noise_mm,
        a.noise_deg
    );
    Ok(())
}
