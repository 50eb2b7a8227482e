//! `tlpm calibrate`: identifies a built robot's per-limb geometry and encoder offsets from
//! measurements and the joint readings at them ([`tlpm_core::calib`]): poses in the robot's
//! base frame, or a laser tracker's data in its own frame (a 6-DOF probe, or reflector
//! targets: [`tlpm_core::calib::tracker`]). Also plans where to measure (`--plan N`), simulates measurements
//! (`--simulate`) and validates a calibrated geometry on fresh data (`--validate`). In
//! process: calibration is a computation over a file, not a service call. See
//! `docs/calibration.md`.

pub mod fit;
mod tracker;

use crate::csvio::CsvOut;
use crate::error::CliError;
use fit::{Fit, FitError, Fitted, num};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use tlpm_core::Geometry;
use tlpm_core::calib::tracker::{Probe, TrackerMeasurement};
use tlpm_core::calib::{Calibration, ParamReport, ParamStatus};

/// The columns of a pose file (`--plan`'s output, `--simulate`'s `--poses`).
const POSE_COLUMNS: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];

/// The input columns, in the order a measurement holds them.
pub const COLUMNS: [&str; 13] = ["l1", "l2", "l3", "phi1", "phi2", "phi3", "x", "y", "z", "qw", "qx", "qy", "qz"];

/// The readings' columns, first in every measurement file.
const READINGS: [&str; 6] = ["l1", "l2", "l3", "phi1", "phi2", "phi3"];

/// Largest measurement file read (100 000 rows of 13 numbers are ≈ 30 MB).
pub const MAX_INPUT_BYTES: u64 = 1 << 30;

/// The options of `tlpm calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The measurements: CSV with the readings l1,l2,l3,phi1,phi2,phi3 (mm from home,
    /// radians) and either the measured pose x,y,z,qw,qx,qy,qz (mm, unit quaternion; in the
    /// base frame, or a tracker's frame) or, with --targets, each target's NAME_x,NAME_y,NAME_z
    /// (mm, tracker frame). Extra columns are ignored.
    #[arg(long, value_name = "MEAS.csv", required_unless_present_any = ["plan", "simulate"])]
    input: Option<PathBuf>,
    /// Reflector targets on the platform (TOML: [[target]] name = "t1", position = [x, y, z],
    /// mm in the platform frame): the drawing's positions to calibrate from, the true ones to
    /// --simulate, the identified ones to --validate. Without it the data are 6-DOF poses.
    #[arg(long, value_name = "FILE")]
    targets: Option<PathBuf>,
    /// Write the identified targets here (the --targets format).
    #[arg(long, value_name = "FILE")]
    targets_out: Option<PathBuf>,
    /// The residual minimised: inverse (predicted readings minus readings; poses only, the
    /// default for them) or forward (predicted measurement minus measurement; the default and
    /// the only one for targets).
    #[arg(long, value_name = "KIND", value_parser = ["forward", "inverse"])]
    residual: Option<String>,
    /// Pose data: fit (the poses are in a tracker's frame: fit the base frame and the probe's
    /// offset too), nominal (they are in the nominal geometry's world frame, of its tool), or
    /// auto (default: fit when, through the nominal frames, the median row's poses need
    /// strokes more than 5 mm off its readings, or with --params frame or --residual
    /// forward). Targets always fit the frame.
    #[arg(long, value_name = "MODE", default_value = "auto", value_parser = ["auto", "fit", "nominal"])]
    frame: String,
    /// Instead of calibrating: predict each row's measured quantity with --geometry (its
    /// frames, and the --targets) from its readings and report the RMS and worst errors.
    #[arg(long, conflicts_with_all = ["plan", "simulate"])]
    validate: bool,
    /// With --simulate: put the truth's base at a random pose within 2 m, at any orientation
    /// (from --seed), as a tracker frame would be; it is printed on standard error.
    #[arg(long)]
    random_frame: bool,
    /// The nominal geometry the fit starts from and keeps for everything not identified
    /// (default: the embedded one).
    #[arg(long, value_name = "FILE")]
    geometry: Option<PathBuf>,
    /// Parameters to identify: all (default), geometry, offsets, frame (the frames and
    /// targets alone, on the nominal geometry: a registration), or a list of keys such as
    /// `h,l_offset,phi_offset_deg[2]` (L, h, eta1_deg, eta2_deg, alpha1_deg, alpha2_deg,
    /// beta2_deg, l_offset, phi_offset_deg; `KEY[i]` for limb i only). Tracker data fit
    /// their frames with any set.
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
    /// (x,y,z,qw,qx,qy,qz) to --output or standard output; with --targets, for measuring
    /// those targets with a tracker.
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
    fit::check_sigmas(a.sigma_mm, a.sigma_deg).map_err(input)?;
    if let Some(n) = a.plan {
        return plan(a, &nominal, n);
    }
    if let (Some(truth), Some(poses)) = (&a.simulate, &a.poses) {
        return simulate(a, truth, poses);
    }
    let probe = match &a.targets {
        Some(path) => Probe::Targets(tracker::read_targets(path)?),
        None => Probe::Pose,
    };
    probe.check(a.sigma_mm).map_err(|e| CliError::Input(format!("--targets: {e}")))?;
    if a.validate {
        return tracker::validate_cmd(a, &nominal, &probe);
    }
    let residual = a.residual.as_deref().map(fit::parse_residual).transpose().map_err(input)?;
    let frame = fit::FrameMode::parse(&a.frame).map_err(input)?;
    let request = Fit::new(&nominal, &probe, &a.params, residual, frame, a.sigma_mm, a.sigma_deg, a.max_iterations)
        .map_err(input)?;
    let path = a.input.as_deref().ok_or_else(|| CliError::Input("--input MEAS.csv is required".into()))?;
    let (meas, unreadable) = read_rows(path, &probe)?;
    let fitted = request.run(&meas, unreadable).map_err(|e| match e {
        FitError::TooFewRows { ref rejected, .. } => too_few(path, &e, rejected),
        FitError::Options(m) => CliError::Input(m),
        e => CliError::Input(format!("{}: {e}", path.display())),
    })?;
    if let Some(out) = &a.output {
        let text = match &fitted {
            Fitted::Base(c) => format!(
                "# tlpm calibrate: identified from {} ({} rows used; RMS {:.4} mm, {:.5} deg after)\n{}",
                path.display(),
                c.rows_used,
                c.rms_after.l_mm,
                c.rms_after.phi_deg,
                c.geometry.to_toml()
            ),
            Fitted::Tracker(c) => {
                let fig: Vec<String> = c.rms_after.iter().map(|(k, v)| format!("{k} {v:.5}")).collect();
                format!(
                    "# tlpm calibrate: identified from {} in the tracker's frame ({} rows used; RMS after: {})\n{}",
                    path.display(),
                    c.rows_used,
                    fig.join(", "),
                    c.geometry.to_toml()
                )
            }
        };
        std::fs::write(out, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))?;
    }
    if let Fitted::Tracker(c) = &fitted {
        tracker::write_targets_out(a, c, path)?;
    } else if a.targets_out.is_some() {
        return Err(CliError::Input("--targets-out: the data have no targets (use --targets)".into()));
    }
    if let Some(res) = &a.residuals {
        let (names, rows) = fitted.residuals();
        write_residual_rows(res, &names, rows.into_iter())?;
    }
    let mut so = std::io::stdout().lock();
    if a.json {
        writeln!(so, "{}", serde_json::to_string_pretty(&fitted.to_json()).unwrap_or_default())?;
    } else {
        match &fitted {
            Fitted::Base(c) => print_table(&mut so, c, a)?,
            Fitted::Tracker(c) => tracker::print_table(&mut so, c, a)?,
        }
    }
    Ok(())
}

/// A request error as the command's exit-1 error.
fn input(e: FitError) -> CliError {
    CliError::Input(e.to_string())
}

/// A row refused, with the reason.
pub type Rejected = (usize, String);

/// The exit-1 message of too few usable rows, with the first reasons.
fn too_few(path: &Path, e: &FitError, rejected: &[Rejected]) -> CliError {
    CliError::Input(format!("{}: {e}{}", path.display(), fit::rejected_lines(rejected)))
}

/// Reads a measurement CSV: the readings and `probe`'s columns, found by a header that must
/// name them all (exit 1 without one); a data row that does not parse is returned as rejected
/// with its reason, the rest read. Rows are numbered from 1 (the first data row, the file's
/// line 2).
pub fn read_rows(path: &Path, probe: &Probe) -> Result<(Vec<TrackerMeasurement>, Vec<Rejected>), CliError> {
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
    let columns: Vec<String> = READINGS.iter().map(|c| c.to_string()).chain(probe.columns()).collect();
    let index: Vec<usize> = columns
        .iter()
        .map(|c| {
            header.iter().position(|h| h.eq_ignore_ascii_case(c)).ok_or_else(|| {
                CliError::Input(format!(
                    "{}: the header lacks column `{c}` (expected {})",
                    path.display(),
                    columns.join(",")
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
        let mut v = vec![0.0; columns.len()];
        let mut why = None;
        for (c, &i) in index.iter().enumerate() {
            match rec.get(i) {
                Some("") => {
                    why = Some(format!("column `{}` is empty", columns[c]));
                    break;
                }
                Some(text) => match crate::csvio::parse_f64(text) {
                    Some(x) => v[c] = x,
                    None => {
                        why = Some(format!("`{text}` is not a number (column `{}`)", columns[c]));
                        break;
                    }
                },
                None => {
                    why = Some(format!("{} fields, column `{}` is missing", rec.len(), columns[c]));
                    break;
                }
            }
        }
        match why {
            Some(w) => bad.push((row, w)),
            None => meas.push(TrackerMeasurement {
                row,
                readings: std::array::from_fn(|k| v[k]),
                measured: v[6..].to_vec(),
            }),
        }
    }
    Ok((meas, bad))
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
    print_params(so, &c.params, &[], &c.combinations, &c.outliers, &c.rows_rejected)?;
    if let Some(out) = &a.output {
        writeln!(so, "wrote {} (fingerprint {:016x})", out.display(), c.geometry.fingerprint())?;
    }
    Ok(())
}

/// The parameter table of a report and what follows it: the undetermined directions, the
/// outliers and the rejected rows. Names in `convention` are marked as held by it.
pub(super) fn print_params(
    so: &mut impl Write,
    params: &[ParamReport],
    convention: &[String],
    combinations: &[String],
    outliers: &[usize],
    rejected: &[Rejected],
) -> std::io::Result<()> {
    writeln!(so, "{:<18} {:>14} {:>14} {:>11} {:>11}  status", "parameter", "nominal", "identified", "std", "change")?;
    for p in params {
        let status = match p.status {
            ParamStatus::Estimated => "estimated",
            ParamStatus::Held if convention.contains(&p.name) => "held by the frame convention",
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
    for comb in combinations {
        writeln!(so, "undetermined direction: {comb}")?;
    }
    if !outliers.is_empty() {
        let rows: Vec<String> = outliers.iter().map(|r| r.to_string()).collect();
        writeln!(so, "outliers (left out): rows {}", rows.join(", "))?;
    }
    for (row, why) in rejected {
        writeln!(so, "rejected row {row}: {why}")?;
    }
    Ok(())
}

/// `--residuals`: `row,used`, then each of `names` before and after, a line per row
/// (`used` is `outlier` for rows left out of the final fit).
pub(super) fn write_residual_rows<'a>(
    path: &Path,
    names: &[impl AsRef<str>],
    rows: impl Iterator<Item = (usize, bool, &'a [f64], &'a [f64])>,
) -> Result<(), CliError> {
    let cols: Vec<String> =
        ["before", "after"].iter().flat_map(|w| names.iter().map(move |n| format!("{w}_{}", n.as_ref()))).collect();
    let header: Vec<&str> = ["row", "used"].into_iter().chain(cols.iter().map(String::as_str)).collect();
    let mut w = CsvOut::new(super::batch::open_output(&Some(path.to_path_buf()))?, &header)?;
    for (row, used, before, after) in rows {
        let values: Vec<f64> = before.iter().chain(after).copied().collect();
        w.row_prefixed(&[&row.to_string(), if used { "true" } else { "outlier" }], &values, &[])?;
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
    let p = match &a.targets {
        // Targets: the information their positions carry (forward), not the readings'.
        Some(path) => {
            let targets = tracker::read_targets(path)?;
            let t: Vec<[f64; 3]> = targets.iter().map(|t| t.position).collect();
            Probe::Targets(targets).check(a.sigma_mm).map_err(|e| CliError::Input(format!("--targets: {e}")))?;
            tlpm_core::calib::plan::plan_targets(g, n, cands, &t, a.seed)
        }
        None => tlpm_core::calib::plan::plan(g, n, cands, ratio, a.seed),
    };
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
    let mut g = g;
    if a.random_frame {
        let mut p = g.params().clone();
        p.frames.base_in_world = tlpm_core::sample::sample_frames(a.seed).base_in_world;
        g = Geometry::new(p).map_err(|e| CliError::Input(format!("{}: {e}", truth.display())))?;
        eprintln!("tracker frame (base_in_world): {:?}", g.params().frames.base_in_world);
    }
    let probe = match &a.targets {
        Some(path) => Probe::Targets(tracker::read_targets(path)?),
        None => Probe::Pose,
    };
    probe.check(a.noise_mm.max(1e-6)).map_err(|e| CliError::Input(format!("--targets: {e}")))?;
    let meas = tlpm_core::calib::tracker::simulate_tracker(&g, &probe, &list, a.noise_mm, a.noise_deg, a.seed);
    let skipped = n - meas.len();
    let columns: Vec<String> = READINGS.iter().map(|c| c.to_string()).chain(probe.columns()).collect();
    let header: Vec<&str> = columns.iter().map(String::as_str).collect();
    let mut w = CsvOut::new(super::batch::open_output(&a.output)?, &header)?;
    for m in &meas {
        let row: Vec<f64> = m.readings.iter().chain(&m.measured).copied().collect();
        w.row(&row, &[])?;
    }
    w.finish()?;
    let what = match &probe {
        Probe::Pose => format!("pose noise {} mm, {} deg", a.noise_mm, a.noise_deg),
        Probe::Targets(t) => format!("{} targets, noise {} mm a coordinate", t.len(), a.noise_mm),
    };
    eprintln!(
        "simulated {} measurements of {} ({skipped} poses skipped: not reachable cleanly by that robot); {what}",
        meas.len(),
        truth.display(),
    );
    Ok(())
}
