//! The analysis commands: `tlpm workspace`, `tlpm map`, `tlpm sweep` (and the options they
//! share). The numbers come from [`tlpm_core::workspace`] through a [`Connection`](tlpm_core::conn::Connection): the batch
//! kernels in process, or requests to a `tlpm-server`; `tlpm draw` lives in [`crate::cli`].

use crate::backend::Backend;
use crate::csvio::CsvOut;
use crate::error::CliError;
use crate::plot;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nalgebra::UnitQuaternion;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use tlpm_core::workspace::{self, CRITERIA, MapIndex, Plane, PlaneMap, WorkspaceParams, WorkspaceReport, class};
use tlpm_core::{Geometry, Status};

/// The platform orientation of an analysis.
#[derive(Args, Debug, Clone)]
pub struct OrientationArgs {
    /// Platform orientation as a unit quaternion `qw,qx,qy,qz` (default: the identity).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true, conflicts_with = "rpy_deg")]
    pub orientation: Option<Vec<f64>>,
    /// Platform orientation as roll, pitch, yaw in degrees (rotations about x, y, z).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub rpy_deg: Option<Vec<f64>>,
    /// Largest condition number (of J_dir and of the orientation block) that counts as usable.
    #[arg(long, default_value_t = 100.0)]
    pub kappa_max: f64,
}

impl OrientationArgs {
    /// The stated orientation, validated.
    pub fn orientation(&self) -> Result<UnitQuaternion<f64>, CliError> {
        if let Some(q) = &self.orientation {
            if q.len() != 4 {
                return Err(CliError::Input(format!("--orientation takes four values qw,qx,qy,qz, got {}", q.len())));
            }
            let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !q.iter().all(|x| x.is_finite()) || (norm - 1.0).abs() > 1e-6 {
                return Err(CliError::Input(format!(
                    "--orientation {q:?} is not a unit quaternion (norm {norm}); give qw,qx,qy,qz of norm 1"
                )));
            }
            let q = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
            return Ok(UnitQuaternion::new_unchecked(q));
        }
        if let Some(a) = &self.rpy_deg {
            if a.len() != 3 {
                return Err(CliError::Input(format!("--rpy-deg takes three values roll,pitch,yaw, got {}", a.len())));
            }
            if !a.iter().all(|x| x.is_finite()) {
                return Err(CliError::Input(format!("--rpy-deg {a:?}: angles must be finite")));
            }
            return Ok(UnitQuaternion::from_euler_angles(a[0].to_radians(), a[1].to_radians(), a[2].to_radians()));
        }
        Ok(UnitQuaternion::identity())
    }

    /// The stated `--kappa-max`, validated.
    pub fn kappa_max(&self) -> Result<f64, CliError> {
        if !(self.kappa_max >= 1.0) {
            return Err(CliError::Input(format!("--kappa-max {} must be at least 1", self.kappa_max)));
        }
        Ok(self.kappa_max)
    }
}

/// The grid and orientation set of a workspace sample.
#[derive(Args, Debug, Clone)]
pub struct SampleArgs {
    #[command(flatten)]
    /// The orientation and the usable criterion.
    pub orient: OrientationArgs,
    /// Grid cells per axis over the reachable set's bounding box.
    #[arg(long, default_value_t = workspace::DEFAULT_RESOLUTION)]
    pub resolution: usize,
    /// Also require every tilt of this many degrees from the stated orientation (an
    /// orientation set: usable means usable at all of them).
    #[arg(long, default_value_t = 0.0)]
    pub tilt_deg: f64,
    /// Directions of the tilts, evenly spaced in azimuth.
    #[arg(long, default_value_t = 8)]
    pub tilt_dirs: usize,
}

impl SampleArgs {
    /// The sample parameters, validated.
    pub fn params(&self, keep_cells: bool) -> Result<WorkspaceParams, CliError> {
        if !(1..=1000).contains(&self.resolution) {
            return Err(CliError::Input(format!("--resolution {} is outside 1..=1000", self.resolution)));
        }
        if !(self.tilt_deg.is_finite() && (0.0..=90.0).contains(&self.tilt_deg)) {
            return Err(CliError::Input(format!("--tilt-deg {} is outside 0..=90", self.tilt_deg)));
        }
        if self.tilt_deg > 0.0 && !(1..=360).contains(&self.tilt_dirs) {
            return Err(CliError::Input(format!("--tilt-dirs {} is outside 1..=360", self.tilt_dirs)));
        }
        let base = self.orient.orientation()?;
        let orientations =
            workspace::tilt_set(self.tilt_deg.to_radians(), self.tilt_dirs).into_iter().map(|t| base * t).collect();
        Ok(WorkspaceParams {
            resolution: self.resolution,
            orientations,
            kappa_max: self.orient.kappa_max()?,
            keep_cells,
        })
    }

    fn describe(&self) -> String {
        if self.tilt_deg > 0.0 {
            format!("the stated orientation and {} tilts of {}°", self.tilt_dirs, self.tilt_deg)
        } else {
            "the stated orientation".into()
        }
    }
}

/// `--size WxH` of a picture.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once('x').ok_or_else(|| format!("`{s}`: give the size as WIDTHxHEIGHT, e.g. 1600x900"))?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("`{s}`: {e}"));
    let (w, h) = (parse(w)?, parse(h)?);
    if !(200..=8000).contains(&w) || !(200..=8000).contains(&h) {
        return Err(format!("`{s}`: each side must be within 200..=8000 pixels"));
    }
    Ok((w, h))
}

/// A PNG path: must end in `.png` (so that a typo does not write a picture over a CSV).
pub fn check_png(path: &Path) -> Result<(), CliError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(()),
        _ => {
            Err(CliError::Input(format!("--out {}: pictures are PNG, give a file name ending in .png", path.display())))
        }
    }
}

fn plot_error(path: &Path, e: plot::PlotError) -> CliError {
    CliError::Input(format!("cannot write {}: {e}", path.display()))
}

fn create(path: &Path) -> Result<std::fs::File, CliError> {
    std::fs::File::create(path).map_err(|e| CliError::Input(format!("cannot create {}: {e}", path.display())))
}

fn bounds_json(b: &[[f64; 2]; 3]) -> Value {
    json!(b.iter().map(|r| vec![Value::from(r[0]), Value::from(r[1])]).collect::<Vec<_>>())
}

fn fmt_bounds(b: &[[f64; 2]; 3]) -> String {
    format!(
        "x [{:.1}, {:.1}]  y [{:.1}, {:.1}]  z [{:.1}, {:.1}] mm",
        b[0][0], b[0][1], b[1][0], b[1][1], b[2][0], b[2][1]
    )
}

/// The JSON form of a report (`--json`).
pub fn report_json(rep: &WorkspaceReport, params: &WorkspaceParams) -> Value {
    let removed: serde_json::Map<String, Value> =
        CRITERIA.iter().zip(rep.removed).map(|(k, v)| (k.to_string(), json!(v))).collect();
    let only: serde_json::Map<String, Value> =
        CRITERIA.iter().zip(rep.removed_only).map(|(k, v)| (k.to_string(), json!(v))).collect();
    json!({
        "reachable_volume_m3": rep.reachable_volume_m3,
        "usable_volume_m3": rep.usable_volume_m3,
        "gci": Value::from(rep.gci),
        "bounds_mm": bounds_json(&rep.reachable_bounds_mm),
        "usable_bounds_mm": bounds_json(&rep.usable_bounds_mm),
        "gci_orient": Value::from(rep.gci_orient),
        "accuracy_position_mean": Value::from(rep.accuracy_position[0]),
        "accuracy_position_worst": Value::from(rep.accuracy_position[1]),
        "accuracy_orientation_mean": Value::from(rep.accuracy_orientation[0]),
        "accuracy_orientation_worst": Value::from(rep.accuracy_orientation[1]),
        "resolution": params.resolution,
        "cells": rep.points,
        "reachable_cells": rep.reachable_points,
        "usable_cells": rep.usable_points,
        "cell_volume_mm3": rep.cell_volume_mm3,
        "kappa_max": params.kappa_max,
        "orientations": params.orientations.iter().map(|q| { let q = q.quaternion(); vec![q.w, q.i, q.j, q.k] }).collect::<Vec<_>>(),
        "removed_cells": removed,
        "removed_only_cells": only,
    })
}

/// Largest `--resolution` whose per-cell data `workspace --out/--csv` keeps in memory.
pub const MAX_KEPT_RESOLUTION: usize = 400;

/// Bytes kept per cell for pictures and CSV (class, two condition numbers).
const CELL_BYTES: usize = 17;

/// `tlpm workspace`.
#[allow(clippy::too_many_arguments)]
pub fn cmd_workspace(
    ev: &mut Backend,
    args: &SampleArgs,
    json: bool,
    out: Option<&Path>,
    csv: Option<&Path>,
    slices: usize,
    size: (u32, u32),
    via: &str,
) -> Result<(), CliError> {
    if let Some(p) = out {
        check_png(p)?;
    }
    let keep = out.is_some() || csv.is_some();
    if keep && args.resolution > MAX_KEPT_RESOLUTION {
        return Err(CliError::Input(format!(
            "--resolution {} with --out or --csv keeps every cell ({} bytes each); at most {MAX_KEPT_RESOLUTION} \
             (about {} MB), or drop --out/--csv for the figures alone",
            args.resolution,
            CELL_BYTES,
            MAX_KEPT_RESOLUTION.pow(3) * CELL_BYTES / 1_000_000
        )));
    }
    let params = args.params(keep)?;
    let t0 = std::time::Instant::now();
    let rep = workspace::sample_with(ev, &params, &mut |_, _| ())?;
    let secs = t0.elapsed().as_secs_f64();
    if let Some(p) = csv {
        write_cells_csv(p, &rep)?;
    }
    if let Some(p) = out {
        let title = format!(
            "TLPM workspace ({} m³ reachable, {} m³ usable, GCI {:.3}; {})",
            sig(rep.reachable_volume_m3),
            sig(rep.usable_volume_m3),
            rep.gci,
            args.describe()
        );
        plot::workspace_png(p, size, &rep, slices, &title).map_err(|e| plot_error(p, e))?;
    }
    let mut so = std::io::stdout().lock();
    if json {
        writeln!(so, "{}", report_json(&rep, &params))?;
        return Ok(());
    }
    let n = params.resolution;
    let step = rep.grid.step();
    writeln!(
        so,
        "grid: {n}³ = {} cells over {} (cell {:.2} × {:.2} × {:.2} mm), {} orientation(s): {}; κ ≤ {}",
        rep.points,
        fmt_bounds(&rep.grid.bounds),
        step[0],
        step[1],
        step[2],
        params.orientations.len(),
        args.describe(),
        params.kappa_max
    )?;
    writeln!(so, "computed {via} in {secs:.3} s")?;
    writeln!(
        so,
        "reachable: {} m³ ({} cells), bounds {}",
        sig(rep.reachable_volume_m3),
        rep.reachable_points,
        fmt_bounds(&rep.reachable_bounds_mm)
    )?;
    writeln!(
        so,
        "usable:    {} m³ ({} cells, {:.1} % of reachable), bounds {}",
        sig(rep.usable_volume_m3),
        rep.usable_points,
        100.0 * rep.usable_points as f64 / rep.reachable_points.max(1) as f64,
        fmt_bounds(&rep.usable_bounds_mm)
    )?;
    writeln!(so, "removed from the reachable cells (failing it / failing only it):")?;
    for (k, name) in CRITERIA.iter().enumerate() {
        writeln!(
            so,
            "  {name:<24} {:>9} cells {:>10} m³ / {:>9} cells",
            rep.removed[k],
            sig(rep.removed[k] as f64 * rep.cell_volume_mm3 * 1e-9),
            rep.removed_only[k]
        )?;
    }
    writeln!(so, "GCI (mean 1/κ(J_dir) over the usable cells): {:.4}", rep.gci)?;
    writeln!(so, "orientation GCI (mean 1/κ(orientation block)): {:.4}", rep.gci_orient)?;
    writeln!(
        so,
        "accuracy over the usable cells, per unit input error (1 mm or 1°): position mean {:.4} mm, worst {:.4} mm; \
         orientation mean {:.4}°, worst {:.4}°",
        rep.accuracy_position[0], rep.accuracy_position[1], rep.accuracy_orientation[0], rep.accuracy_orientation[1]
    )?;
    if let Some(p) = out {
        writeln!(so, "wrote {} ({}×{})", p.display(), size.0, size.1)?;
    }
    if let Some(p) = csv {
        writeln!(so, "wrote {} (the {} reachable cells)", p.display(), rep.reachable_points)?;
    }
    Ok(())
}

/// Four significant digits.
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

fn fails_text(cl: u8) -> String {
    let names: Vec<&str> = [class::UNREACHABLE, class::ANGLE_RANGE, class::CONDITIONING, class::INTERFERENCE]
        .iter()
        .zip(CRITERIA)
        .filter(|(b, _)| cl & **b != 0)
        .map(|(_, n)| n)
        .collect();
    if names.is_empty() { "ok".into() } else { names.join("|") }
}

fn write_cells_csv(path: &Path, rep: &WorkspaceReport) -> Result<(), CliError> {
    let cells = rep.cells.as_ref().expect("cells were kept for the CSV");
    let mut w = CsvOut::new(
        std::io::BufWriter::new(create(path)?),
        &["x", "y", "z", "usable", "kappa_jdir", "kappa_orient", "fails"],
    )?;
    let g = rep.grid;
    for iz in 0..g.n[2] {
        for iy in 0..g.n[1] {
            for ix in 0..g.n[0] {
                let k = g.index(ix, iy, iz);
                let cl = cells.class[k];
                if cl & class::REACHABLE == 0 {
                    continue;
                }
                let usable = if cl & class::USABLE != 0 { "true" } else { "false" };
                w.row_prefixed(
                    &[],
                    &[g.coord(0, ix), g.coord(1, iy), g.coord(2, iz)],
                    &[usable, &fmt_f(cells.kappa_jdir[k]), &fmt_f(cells.kappa_orient[k]), &fails_text(cl)],
                )?;
            }
        }
    }
    Ok(w.finish()?)
}

fn fmt_f(x: f64) -> String {
    let mut s = String::new();
    crate::csvio::push_f64(&mut s, x);
    s
}

/// `--plane AXIS=VALUE`.
pub fn parse_plane(s: &str) -> Result<Plane, String> {
    let (a, v) =
        s.split_once('=').ok_or_else(|| format!("`{s}`: give the plane as x=VALUE, y=VALUE or z=VALUE (mm)"))?;
    let axis = match a.trim() {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        other => return Err(format!("`{s}`: unknown axis `{other}` (x, y or z)")),
    };
    let value: f64 = v.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    if !value.is_finite() {
        return Err(format!("`{s}`: the offset must be finite"));
    }
    Ok(Plane { axis, value })
}

/// `--index NAME`.
pub fn parse_index(s: &str) -> Result<MapIndex, String> {
    MapIndex::parse(s).ok_or_else(|| {
        let names: Vec<&str> = MapIndex::ALL.iter().map(|i| i.name()).collect();
        format!("unknown index `{s}`; one of {}", names.join(", "))
    })
}

/// The numbers of `tlpm map --json` (the plane's map, the workspace sample its GCI comes
/// from, and the report), validated as the command validates them: the command and the Python
/// package's `tlpm.map_plane` call this one function.
pub fn map_report(
    ev: &mut Backend,
    orient: &OrientationArgs,
    plane: Plane,
    resolution: usize,
    index: MapIndex,
    gci_resolution: usize,
) -> Result<(PlaneMap, WorkspaceReport, Value), CliError> {
    if !(2..=2000).contains(&resolution) {
        return Err(CliError::Input(format!("--resolution {resolution} is outside 2..=2000")));
    }
    if !(1..=400).contains(&gci_resolution) {
        return Err(CliError::Input(format!("--gci-resolution {gci_resolution} is outside 1..=400")));
    }
    let q = orient.orientation()?;
    let kappa_max = orient.kappa_max()?;
    let map = workspace::map_plane(ev, plane, resolution, &q, kappa_max)?;
    let ws_params = WorkspaceParams { resolution: gci_resolution, orientations: vec![q], kappa_max, keep_cells: false };
    let ws = workspace::sample_with(ev, &ws_params, &mut |_, _| ())?;
    let (orient_cells, inverse_cells) = map.singular_cells();
    let vals = map.values_of(index);
    let reach: Vec<f64> =
        (0..vals.len()).filter(|&k| map.reachable[k] && vals[k].is_finite()).map(|k| vals[k]).collect();
    let (lo, hi) = reach.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let usable = map.usable.iter().filter(|&&u| u).count();
    let reachable = map.reachable.iter().filter(|&&u| u).count();
    let report = json!({
        "plane": format!("{}={}", ["x", "y", "z"][plane.axis], plane.value),
        "index": index.name(),
        "resolution": resolution,
        "reachable_cells": reachable,
        "usable_cells": usable,
        "index_min": Value::from(lo),
        "index_max": Value::from(hi),
        "plane_gci": Value::from(map.gci),
        "gci": Value::from(ws.gci),
        "gci_resolution": gci_resolution,
        "orientation_singular_cells": orient_cells.len(),
        "inverse_singular_cells": inverse_cells.len(),
    });
    Ok((map, ws, report))
}

/// `tlpm map`.
#[allow(clippy::too_many_arguments)]
pub fn cmd_map(
    ev: &mut Backend,
    orient: &OrientationArgs,
    plane: Plane,
    resolution: usize,
    index: MapIndex,
    gci_resolution: usize,
    json: bool,
    out: Option<&Path>,
    csv: Option<&Path>,
    size: (u32, u32),
) -> Result<(), CliError> {
    if let Some(p) = out {
        check_png(p)?;
    }
    let (map, ws, report) = map_report(ev, orient, plane, resolution, index, gci_resolution)?;
    let kappa_max = orient.kappa_max()?;
    let q = orient.orientation()?;
    let g = ev.geometry().clone();
    // The report's figures (JSON writes a non-finite number as null: an index with no finite
    // value over the reachable cells, whose min and max stay ±∞).
    let lo = report["index_min"].as_f64().unwrap_or(f64::INFINITY);
    let hi = report["index_max"].as_f64().unwrap_or(f64::NEG_INFINITY);
    let count = |key: &str| report[key].as_u64().unwrap_or_default();
    let plane_name = format!("{}={}", ["x", "y", "z"][plane.axis], plane.value);
    if let Some(p) = csv {
        write_map_csv(p, &map)?;
    }
    if let Some(p) = out {
        let qq = q.quaternion();
        let title = format!(
            "{} on {plane_name} mm at q = ({:.3}, {:.3}, {:.3}, {:.3}); plane GCI {:.3}",
            index.label(),
            qq.w,
            qq.i,
            qq.j,
            qq.k,
            map.gci
        );
        plot::map_png(p, size, &map, index, kappa_max, &g, &title).map_err(|e| plot_error(p, e))?;
    }
    let mut so = std::io::stdout().lock();
    let usable = map.usable.iter().filter(|&&u| u).count();
    let reachable = map.reachable.iter().filter(|&&u| u).count();
    if json {
        let v = &report;
        writeln!(so, "{v}")?;
        return Ok(());
    }
    writeln!(so, "plane {plane_name} mm, {resolution}×{resolution} cells: {reachable} reachable, {usable} usable")?;
    writeln!(so, "{} over the reachable cells: min {lo:.4}, max {hi:.4}", index.label())?;
    writeln!(
        so,
        "singular curves: {} cells along det D = 0 (orientation), {} along the b_i = 0 edge (inverse); base plane z = {}",
        count("orientation_singular_cells"),
        count("inverse_singular_cells"),
        g.base_top()
    )?;
    writeln!(so, "GCI of this plane (mean 1/κ(J_dir) over its usable cells): {:.4}", map.gci)?;
    writeln!(
        so,
        "GCI of the usable workspace at this orientation ({gci_resolution}³ grid): {:.4} ({} m³ usable)",
        ws.gci,
        sig(ws.usable_volume_m3)
    )?;
    if let Some(p) = out {
        writeln!(so, "wrote {} ({}×{})", p.display(), size.0, size.1)?;
    }
    Ok(())
}

fn write_map_csv(path: &Path, map: &PlaneMap) -> Result<(), CliError> {
    let (ha, va) = map.plane.axes();
    let names = ["x", "y", "z"];
    let mut header = vec![names[ha], names[va], "reachable", "usable"];
    header.extend(MapIndex::ALL.iter().map(|i| i.name()));
    header.extend(["det_d", "det_b", "status"]);
    let mut w = CsvOut::new(std::io::BufWriter::new(create(path)?), &header)?;
    for j in 0..map.n {
        for i in 0..map.n {
            let k = j * map.n + i;
            let b = |x: bool| if x { "true" } else { "false" };
            let mut text = vec![b(map.reachable[k]).to_string(), b(map.usable[k]).to_string()];
            text.extend(MapIndex::ALL.iter().map(|&ix| fmt_f(map.values_of(ix)[k])));
            text.extend([fmt_f(map.det_d[k]), fmt_f(map.det_b[k]), Status(map.status[k]).to_string()]);
            let refs: Vec<&str> = text.iter().map(String::as_str).collect();
            w.row(&[map.coord(0, i), map.coord(1, j)], &refs)?;
        }
    }
    Ok(w.finish()?)
}

/// One `--vary KEY=START:STOP:COUNT` of `tlpm sweep`.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// A scalar geometry key of the TOML file.
    pub key: String,
    /// The values.
    pub values: Vec<f64>,
}

/// Scalar keys of the geometry file that `--vary` accepts (every limb at once): the design
/// keys of one value for every limb ([`tlpm_core::geometry::Key::sweepable`]).
pub fn sweep_keys() -> impl Iterator<Item = &'static str> {
    tlpm_core::geometry::KEYS.iter().filter(|k| k.sweepable()).map(|k| k.name)
}

/// `KEY=START:STOP:COUNT` (COUNT values from START to STOP inclusive) or `KEY=V1,V2,…`.
pub fn parse_vary(s: &str) -> Result<Vary, String> {
    let (key, range) = s.split_once('=').ok_or_else(|| format!("`{s}`: give KEY=START:STOP:COUNT or KEY=V1,V2,…"))?;
    let key = key.trim();
    if !sweep_keys().any(|k| k == key) {
        let keys: Vec<&str> = sweep_keys().collect();
        return Err(format!("`{s}`: `{key}` is not a scalar geometry key; one of {}", keys.join(", ")));
    }
    let num = |v: &str| -> Result<f64, String> {
        let x: f64 = v.trim().parse().map_err(|e| format!("`{s}`: `{v}`: {e}"))?;
        if x.is_finite() { Ok(x) } else { Err(format!("`{s}`: `{v}` is not finite")) }
    };
    let values = if range.contains(':') {
        let parts: Vec<&str> = range.split(':').collect();
        let [a, b, c] = parts[..] else {
            return Err(format!("`{s}`: a range is START:STOP:COUNT"));
        };
        let (a, b) = (num(a)?, num(b)?);
        let count: usize = c.trim().parse().map_err(|e| format!("`{s}`: COUNT `{c}`: {e}"))?;
        if !(1..=10_000).contains(&count) {
            return Err(format!("`{s}`: COUNT must be within 1..=10000"));
        }
        if count == 1 { vec![a] } else { (0..count).map(|k| a + (b - a) * k as f64 / (count - 1) as f64).collect() }
    } else {
        range.split(',').map(num).collect::<Result<_, _>>()?
    };
    Ok(Vary { key: key.to_string(), values })
}

/// The designs of a sweep: the Cartesian product of the varied values, first key slowest.
pub fn designs(vary: &[Vary]) -> Vec<Vec<f64>> {
    let mut out = vec![vec![]];
    for v in vary {
        out = out.iter().flat_map(|d| v.values.iter().map(move |&x| [d.clone(), vec![x]].concat())).collect();
    }
    out
}

/// The geometry of one design: the base file's table with the varied keys replaced, validated
/// like a geometry file (an impossible design is an error naming the key).
pub fn design_geometry(base: &toml::Table, vary: &[Vary], values: &[f64]) -> Result<Geometry, String> {
    let mut t = base.clone();
    for (v, &x) in vary.iter().zip(values) {
        t.insert(v.key.clone(), toml::Value::Float(x));
    }
    Geometry::from_toml_str(&toml::to_string(&t).map_err(|e| e.to_string())?).map_err(|e| e.to_string())
}

/// `tlpm sweep`: every design sampled in process (in parallel), one CSV row each.
pub fn cmd_sweep(
    base: &Geometry,
    vary: &[Vary],
    args: &SampleArgs,
    output: Option<&PathBuf>,
    max_designs: usize,
) -> Result<(), CliError> {
    if vary.is_empty() {
        return Err(CliError::Input("sweep needs at least one --vary KEY=START:STOP:COUNT".into()));
    }
    let mut keys: Vec<&str> = vary.iter().map(|v| v.key.as_str()).collect();
    keys.sort();
    if keys.windows(2).any(|w| w[0] == w[1]) {
        return Err(CliError::Input("each key may be varied once".into()));
    }
    let params = args.params(false)?;
    let designs = designs(vary);
    if designs.len() > max_designs {
        return Err(CliError::Input(format!(
            "{} designs exceed --max-designs {max_designs}; narrow the ranges or raise the limit",
            designs.len()
        )));
    }
    let base_table: toml::Table = toml::from_str(&base.to_toml()).map_err(|e| CliError::Input(e.to_string()))?;
    let bar = ProgressBar::with_draw_target(
        Some(designs.len() as u64),
        if std::io::stderr().is_terminal() { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() },
    );
    bar.set_style(
        ProgressStyle::with_template("{spinner} designs {pos}/{len} [{bar:40}] {elapsed_precise} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let results: Vec<Result<WorkspaceReport, String>> = designs
        .par_iter()
        .map(|d| {
            let r = design_geometry(&base_table, vary, d).map(|g| workspace::sample(&g, &params));
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let out: Box<dyn Write> = match output {
        Some(p) => Box::new(std::io::BufWriter::new(create(p)?)),
        None => Box::new(std::io::stdout().lock()),
    };
    let mut header: Vec<&str> = vec!["design"];
    header.extend(vary.iter().map(|v| v.key.as_str()));
    header.extend(["reachable_volume_m3", "usable_volume_m3", "gci", "gci_orient", "usable_fraction", "status"]);
    let mut w = CsvOut::new(out, &header)?;
    let mut best: Option<(usize, f64)> = None;
    for (k, (d, r)) in designs.iter().zip(&results).enumerate() {
        let (nums, status) = match r {
            Ok(rep) => {
                if best.is_none_or(|(_, v)| rep.usable_volume_m3 > v) {
                    best = Some((k, rep.usable_volume_m3));
                }
                let frac = rep.usable_points as f64 / rep.reachable_points.max(1) as f64;
                ([rep.reachable_volume_m3, rep.usable_volume_m3, rep.gci, rep.gci_orient, frac], "ok".to_string())
            }
            Err(e) => ([f64::NAN; 5], format!("invalid: {e}")),
        };
        let mut numbers = d.clone();
        numbers.extend(nums);
        w.row_prefixed(&[&k.to_string()], &numbers, &[&status])?;
    }
    w.finish()?;
    let bad = results.iter().filter(|r| r.is_err()).count();
    if let Some((k, v)) = best {
        let desc: Vec<String> = vary.iter().zip(&designs[k]).map(|(v, x)| format!("{}={x}", v.key)).collect();
        eprintln!(
            "tlpm sweep: {} designs ({bad} invalid); largest usable volume {} m³ at design {k} ({})",
            designs.len(),
            sig(v),
            desc.join(", ")
        );
    } else {
        eprintln!("tlpm sweep: {} designs, all invalid", designs.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_keys_are_the_seventeen_scalar_keys() {
        let keys: Vec<&str> = sweep_keys().collect();
        assert_eq!(keys.len(), 17);
        assert!(keys.contains(&"L") && keys.contains(&"r2") && !keys.contains(&"modes"));
    }

    #[test]
    fn vary_ranges_and_lists_parse_and_bad_ones_are_named() {
        assert_eq!(parse_vary("L=250:350:3").unwrap().values, vec![250.0, 300.0, 350.0]);
        assert_eq!(parse_vary("h=500,600").unwrap().values, vec![500.0, 600.0]);
        assert!(parse_vary("eta1_deg=0:1:2").unwrap_err().contains("not a scalar geometry key"));
        assert!(parse_vary("L=1:2").unwrap_err().contains("START:STOP:COUNT"));
        assert!(parse_vary("L=1:2:0").unwrap_err().contains("COUNT"));
        assert!(parse_vary("L=nan,1").unwrap_err().contains("not finite"));
        let d = designs(&[parse_vary("L=1,2").unwrap(), parse_vary("h=3,4,5").unwrap()]);
        assert_eq!(d.len(), 6);
        assert_eq!(d[0], vec![1.0, 3.0]);
        assert_eq!(d[5], vec![2.0, 5.0]);
    }

    #[test]
    fn an_impossible_design_names_its_key() {
        let base: toml::Table = toml::from_str(&Geometry::default().to_toml()).unwrap();
        let v = [parse_vary("l_max=-200").unwrap()];
        let e = design_geometry(&base, &v, &[-200.0]).unwrap_err();
        assert!(e.contains("l_m"), "{e}");
        let ok = design_geometry(&base, &[parse_vary("L=280").unwrap()], &[280.0]).unwrap();
        assert_eq!(ok.params().l_base, [280.0; 3]);
    }

    #[test]
    fn sizes_planes_and_indices_parse() {
        assert_eq!(parse_size("800x600").unwrap(), (800, 600));
        assert!(parse_size("80x600").is_err());
        assert!(parse_size("800").is_err());
        assert_eq!(parse_plane("y=12.5").unwrap(), Plane { axis: 1, value: 12.5 });
        assert!(parse_plane("w=1").is_err());
        assert!(parse_index("dexterity").is_ok());
        assert!(parse_index("nope").unwrap_err().contains("kappa-jdir"));
    }
}
