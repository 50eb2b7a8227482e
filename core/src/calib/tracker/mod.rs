//! Calibration in a laser tracker's own frame (`docs/calibration.md`, "In the tracker's
//! frame"): the tracker measures either a 6-DOF probe's pose or the positions of one to three
//! reflector targets on the platform, in its own frame, at each set of joint readings.
//!
//! The unknowns are the 27 per-limb parameters (those chosen), the base frame in the tracker's
//! frame (`base_in_world`, 6) and the probe's offset on the platform (6) or the targets' true
//! positions (3 each). The fit starts from a closed-form registration (Kabsch's SVD fit) on
//! the nominal geometry's forward kinematics, then fits everything jointly with the same
//! Levenberg–Marquardt, robust pass, outlier test and sandwich covariance as the base-frame
//! calibration ([`super::calibrate`]).
//!
//! The frames duplicate five directions of the limb parameters exactly: the base frame's yaw
//! against a common rotation of every `η`, its height against a common shift of `h` (with the
//! offsets), and the platform frame's orientation (3) against `η₂`, `β₂` and `φ_offset` (with
//! the probe's or the targets' orientation). The convention fixes them by holding, where a
//! direction needs it, `eta1_deg[1]`, `h[1]`, `eta2_deg[1]`, `beta2_deg[1]` and `eta2_deg[2]`
//! at their nominal values: the drawing's limb 1 defines the base frame's azimuth and height
//! and, with limb 2, the platform frame. Predictions do not depend on the convention.

mod joint;
pub(crate) use joint::{Platform as PlatformPose, pose_sensitivity};
mod predict;
mod register;
pub(crate) mod rot;
mod targets;

pub use joint::ResidualKind;
pub use predict::{Validation, simulate_tracker, validate};
pub use targets::{parse_targets, targets_to_toml};

use super::lm::{Lm, Lsq, hold_in_factor, hold_unidentifiable, levenberg_marquardt, sandwich_std, triangular};
use super::model::{LIMB_PARAMS, is_angle, limb_params, nine, with_limb_params};
use super::noise::{normalised_residuals, phi_sensitivity};
use super::{CalError, CalOptions, ParamReport, ParamStatus, Row, check_readings, param_name};
use crate::frame::Frames;
use crate::geometry::Geometry;
use crate::pose::QUAT_NORM_TOL;
use crate::status::Status;
use crate::{Inputs, Pose, TrackParams};
use joint::{BASE, EXTRA, Joint, Platform, TRow};
use register::Rigid;
use rot::{M3, apply, cayley, matrix_quat, mul, quat_matrix};
use std::sync::RwLock;

/// Most targets a row may carry.
pub const MAX_TARGETS: usize = 3;

/// A reflector target on the platform: its name (the measurement columns are `NAME_x`,
/// `NAME_y`, `NAME_z`) and its position in the platform frame (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Name, e.g. `t1`.
    pub name: String,
    /// Position in the platform frame (mm).
    pub position: [f64; 3],
}

/// What the tracker measures at each row.
#[derive(Clone, Debug, PartialEq)]
pub enum Probe {
    /// A 6-DOF probe: the pose `x, y, z, qw, qx, qy, qz` of the probe, fixed on the platform
    /// (its offset from the platform frame is one of the unknowns).
    Pose,
    /// The positions of one to three targets, with their positions on the platform as the
    /// drawing gives them (the start of the fit).
    Targets(Vec<Target>),
}

impl Probe {
    /// The measurement columns, in the order of [`TrackerMeasurement::measured`].
    pub fn columns(&self) -> Vec<String> {
        match self {
            Probe::Pose => ["x", "y", "z", "qw", "qx", "qy", "qz"].map(String::from).to_vec(),
            Probe::Targets(t) => t.iter().flat_map(|t| ["x", "y", "z"].map(|a| format!("{}_{a}", t.name))).collect(),
        }
    }

    fn targets(&self) -> &[Target] {
        match self {
            Probe::Pose => &[],
            Probe::Targets(t) => t,
        }
    }

    /// Checks a target list: one to [`MAX_TARGETS`], names distinct and non-empty, finite
    /// positions, and no two closer together than `10 σ` (their noise could not tell them
    /// apart).
    pub fn check(&self, sigma_mm: f64) -> Result<(), String> {
        let t = self.targets();
        if matches!(self, Probe::Targets(_)) && (t.is_empty() || t.len() > MAX_TARGETS) {
            return Err(format!("{} targets: 1 to {MAX_TARGETS} are supported", t.len()));
        }
        for (a, ta) in t.iter().enumerate() {
            if ta.name.is_empty() || !ta.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("target name `{}`: use letters, digits and `_`", ta.name));
            }
            if !ta.position.iter().all(|x| x.is_finite()) {
                return Err(format!("target `{}`: its position is not finite", ta.name));
            }
            for tb in &t[a + 1..] {
                if tb.name == ta.name {
                    return Err(format!("two targets are named `{}`", ta.name));
                }
                let d = dist(ta.position, tb.position);
                if d < 10.0 * sigma_mm {
                    return Err(format!(
                        "targets `{}` and `{}` are {d:.4} mm apart: closer than their noise ({sigma_mm} mm) can separate",
                        ta.name, tb.name
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One tracker measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerMeasurement {
    /// The caller's row number.
    pub row: usize,
    /// The joint readings `l1, l2, l3` (mm, from home) and `φ1, φ2, φ3` (rad).
    pub readings: [f64; 6],
    /// The measured values, in the order of [`Probe::columns`] (mm, unit quaternion).
    pub measured: Vec<f64>,
}

/// Tuning of [`calibrate_tracker`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerOptions {
    /// The limb parameters to identify (all false: the frames and targets alone, i.e. a
    /// registration on the nominal geometry), the noise, iterations and thresholds.
    pub cal: CalOptions,
    /// The residual minimised. Targets need [`ResidualKind::Forward`].
    pub residual: ResidualKind,
}

/// The identified frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameReport {
    /// The base frame in the tracker's frame, `[x, y, z, qw, qx, qy, qz]`.
    pub base_in_world: [f64; 7],
    /// Its standard deviations: position (mm), then rotation about x, y, z (deg).
    pub base_std: [f64; 6],
    /// The probe's frame on the platform (a 6-DOF probe; written as the geometry's `tool`),
    /// with its standard deviations.
    pub tool: Option<([f64; 7], [f64; 6])>,
}

/// One identified target.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetReport {
    /// Its name.
    pub name: String,
    /// The drawing's position (mm).
    pub drawing: [f64; 3],
    /// The identified position (mm).
    pub position: [f64; 3],
    /// Standard deviations (mm).
    pub std: [f64; 3],
}

/// A set of named error figures (`target_mm`, `l_mm` …).
pub type Figures = Vec<(String, f64)>;

/// One row's residuals before (registration alone, nominal geometry) and after the fit, in mm
/// and degrees, in the order of [`TrackerCalibration::residual_columns`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerRowResidual {
    /// The measurement's row.
    pub row: usize,
    /// With the nominal geometry and the registration.
    pub before: Vec<f64>,
    /// With the identified values.
    pub after: Vec<f64>,
    /// In the final fit (false: an outlier).
    pub used: bool,
}

/// The result of [`calibrate_tracker`].
#[derive(Clone, Debug)]
pub struct TrackerCalibration {
    /// The nominal geometry with the identified values and `[frame]`.
    pub geometry: Geometry,
    /// The 27 limb parameters (report units).
    pub params: Vec<ParamReport>,
    /// The identified frames.
    pub frame: FrameReport,
    /// The identified targets.
    pub targets: Vec<TargetReport>,
    /// The residual minimised.
    pub residual: ResidualKind,
    /// RMS with the nominal geometry and the registration (the start), over the rows used.
    pub rms_before: Figures,
    /// RMS after the fit, over the rows used.
    pub rms_after: Figures,
    /// Levenberg–Marquardt iterations of all passes.
    pub iterations: usize,
    /// Singular values of the column-scaled Jacobian at the solution, largest first.
    pub singular_values: Vec<f64>,
    /// Largest over smallest of them.
    pub condition: f64,
    /// Chosen parameters held at nominal: by the convention, or not determined by the data.
    pub unidentifiable: Vec<String>,
    /// Those of them that the convention held (the frames' duplicates).
    pub convention: Vec<String>,
    /// The directions that made them so.
    pub combinations: Vec<String>,
    /// Rows left out as outliers.
    pub outliers: Vec<usize>,
    /// Rows in the final fit.
    pub rows_used: usize,
    /// Rows refused, with the reason.
    pub rows_rejected: Vec<(usize, String)>,
    /// Residuals' RMS against the stated noise.
    pub sigma_ratio: f64,
    /// Names of the residual columns (mm, deg).
    pub residual_columns: Vec<String>,
    /// Every usable row's residuals before and after.
    pub residuals: Vec<TrackerRowResidual>,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// How far (mm) two targets' measured distance may differ from the drawing's before the row
/// is refused (a target mixed up, or measured off its reflector).
pub const TARGET_DISTANCE_TOL_MM: f64 = 2.0;

/// Most rows the robust pass fits (spread over the file); the outlier test and the final fit
/// take every row.
const ROBUST_ROWS: usize = 1000;
/// The robust pass's step tolerance (standard deviations): its solution only seeds the final fit.
const ROBUST_STEP_TOL: f64 = 1e-3;

/// The parameters the convention holds, in priority order (module docs).
const CONVENTION: [(&str, usize); 5] = [("eta1_deg", 0), ("h", 0), ("eta2_deg", 0), ("beta2_deg", 0), ("eta2_deg", 1)];

/// Tracking FK with the nominal kernels from home: the platform pose a row's readings put the
/// robot in, in the working branch.
fn nominal_platform(g: &Geometry, readings: &[f64; 6]) -> Result<Platform, String> {
    let inputs = Inputs::from_array(*readings);
    let tp = TrackParams { iterations: 40, max_rotation: 1.5, ..TrackParams::default() };
    let (pose, status) = g.fk_track(&inputs, &Pose::home(), &tp);
    let sing = Status(Status::U_JOINT_SINGULAR.0 | Status::INVERSE_SINGULAR.0 | Status::POSITION_SINGULAR.0);
    match pose {
        Some(p) if !status.intersects(sing) && !status.intersects(Status::NOT_CONVERGED) => {
            let a = p.to_array();
            Ok(Platform { p: [a[0], a[1], a[2]], r: quat_matrix([a[3], a[4], a[5], a[6]]) })
        }
        Some(_) if status.intersects(sing) => Err(format!("the pose is singular ({status})")),
        _ => Err(format!(
            "the readings have no forward solution near home with the nominal geometry (the pose is out of reach: {status})"
        )),
    }
}

/// The row's values as a [`TRow`], or why it cannot be used.
fn screen_row(g: &Geometry, probe: &Probe, m: &TrackerMeasurement, sigma_mm: f64) -> Result<(TRow, Platform), String> {
    let want = probe.columns().len();
    if m.measured.len() != want {
        return Err(format!("{} measured values, {want} expected", m.measured.len()));
    }
    if !m.readings.iter().chain(&m.measured).all(|x| x.is_finite()) {
        return Err("a value is not a finite number".into());
    }
    let mut row = TRow { row: m.row, readings: m.readings, points: [[0.0; 3]; 3], rot: [[0.0; 3]; 3] };
    match probe {
        Probe::Pose => {
            let v = &m.measured;
            let qn = v[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
            if (qn - 1.0).abs() > QUAT_NORM_TOL {
                return Err(format!("the quaternion's norm is {qn}, not 1"));
            }
            row.points[0] = [v[0], v[1], v[2]];
            row.rot = quat_matrix([v[3] / qn, v[4] / qn, v[5] / qn, v[6] / qn]);
        }
        Probe::Targets(t) => {
            for j in 0..t.len() {
                row.points[j] = [m.measured[3 * j], m.measured[3 * j + 1], m.measured[3 * j + 2]];
            }
            for a in 0..t.len() {
                for b in a + 1..t.len() {
                    let d = dist(row.points[a], row.points[b]);
                    let want = dist(t[a].position, t[b].position);
                    if d < 10.0 * sigma_mm {
                        return Err(format!(
                            "targets `{}` and `{}` were measured {d:.4} mm apart: closer than their noise can separate",
                            t[a].name, t[b].name
                        ));
                    }
                    if (d - want).abs() > TARGET_DISTANCE_TOL_MM {
                        return Err(format!(
                            "targets `{}` and `{}` were measured {d:.3} mm apart, the drawing says {want:.3} mm \
                             (more than {TARGET_DISTANCE_TOL_MM} mm off: a target mixed up or measured off its reflector)",
                            t[a].name, t[b].name
                        ));
                    }
                }
            }
        }
    }
    check_readings(g.params(), &m.readings)?;
    let at = nominal_platform(g, &m.readings)?;
    Ok((row, at))
}

fn rigid_of(f: &[f64; 7]) -> Rigid {
    let n = f[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
    Rigid { r: quat_matrix([f[3] / n, f[4] / n, f[5] / n, f[6] / n]), t: [f[0], f[1], f[2]] }
}

fn frame_of(r: &M3<f64>, t: [f64; 3]) -> [f64; 7] {
    let q = matrix_quat(r);
    [t[0], t[1], t[2], q[0], q[1], q[2], q[3]]
}

/// The registration of the tracker's frame on the nominal geometry: the base frame in the
/// tracker's frame and the probe's offset (the nominal tool for targets), from the rows'
/// nominal forward kinematics. Refits once without the points beyond ten times the median
/// misfit (and 1 mm), so that a gross error does not move it.
fn registration(probe: &Probe, rows: &[TRow], at: &[Platform], tool0: Rigid) -> Result<(Rigid, Rigid), CalError> {
    let fail = |e: String| CalError::Registration(e);
    match probe {
        Probe::Targets(t) => {
            let pairs = |keep: &dyn Fn(usize, usize) -> bool| {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                for (k, (r, p)) in rows.iter().zip(at).enumerate() {
                    for (j, tj) in t.iter().enumerate() {
                        if keep(k, j) {
                            let q = apply(&p.r, tj.position);
                            a.push([q[0] + p.p[0], q[1] + p.p[1], q[2] + p.p[2]]);
                            b.push(r.points[j]);
                        }
                    }
                }
                (a, b)
            };
            let (a, b) = pairs(&|_, _| true);
            let w = register::kabsch(&a, &b).map_err(fail)?;
            let err = |k: usize, j: usize| {
                let p = &at[k];
                let q = apply(&p.r, t[j].position);
                let x = apply(&w.r, [q[0] + p.p[0], q[1] + p.p[1], q[2] + p.p[2]]);
                dist([x[0] + w.t[0], x[1] + w.t[1], x[2] + w.t[2]], rows[k].points[j])
            };
            let mut e: Vec<f64> =
                (0..rows.len()).flat_map(|k| (0..t.len()).map(move |j| (k, j))).map(|(k, j)| err(k, j)).collect();
            e.sort_by(f64::total_cmp);
            let cut = (10.0 * e[e.len() / 2]).max(1.0);
            let (a, b) = pairs(&|k, j| err(k, j) <= cut);
            let w = register::kabsch(&a, &b).map_err(fail)?;
            Ok((w, tool0))
        }
        Probe::Pose => {
            let meas: Vec<Rigid> = rows.iter().map(|r| Rigid { r: r.rot, t: r.points[0] }).collect();
            let plat: Vec<Rigid> = at.iter().map(|p| Rigid { r: p.r, t: p.p }).collect();
            let (w, t) = register::register_poses(&plat, &meas, tool0).map_err(fail)?;
            let err = |k: usize| {
                let x = apply(&w.r, apply(&plat[k].r, t.t));
                let y = apply(&w.r, plat[k].t);
                dist(std::array::from_fn(|c| x[c] + y[c] + w.t[c]), meas[k].t)
            };
            let mut e: Vec<f64> = (0..rows.len()).map(err).collect();
            e.sort_by(f64::total_cmp);
            let cut = (10.0 * e[e.len() / 2]).max(1.0);
            let keep: Vec<usize> = (0..rows.len()).filter(|&k| err(k) <= cut).collect();
            let plat2: Vec<Rigid> = keep.iter().map(|&k| plat[k]).collect();
            let meas2: Vec<Rigid> = keep.iter().map(|&k| meas[k]).collect();
            register::register_poses(&plat2, &meas2, tool0).map_err(fail)
        }
    }
}

/// The residuals' column names (mm, deg), per residual kind and probe.
fn residual_columns(probe: &Probe, kind: ResidualKind) -> Vec<String> {
    match (probe, kind) {
        (Probe::Pose, ResidualKind::Inverse) => {
            ["l1_mm", "l2_mm", "l3_mm", "phi1_deg", "phi2_deg", "phi3_deg"].map(String::from).to_vec()
        }
        (Probe::Pose, ResidualKind::Forward) => {
            ["x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"].map(String::from).to_vec()
        }
        (Probe::Targets(t), _) => {
            t.iter().flat_map(|t| ["x", "y", "z"].map(|a| format!("{}_{a}_mm", t.name))).collect()
        }
    }
}

/// RMS figures of a set of rows' residuals (mm and rad inside, reported in mm and degrees).
fn figures(probe: &Probe, kind: ResidualKind, res: &[Vec<f64>]) -> Figures {
    let n = res.len().max(1) as f64;
    let rms_of = |cols: std::ops::Range<usize>, per: f64| {
        (res.iter().map(|r| r[cols.clone()].iter().map(|x| x * x).sum::<f64>()).sum::<f64>() / (n * per)).sqrt()
    };
    match (probe, kind) {
        (Probe::Targets(t), _) => vec![("target_mm".into(), rms_of(0..3 * t.len(), t.len() as f64))],
        (Probe::Pose, ResidualKind::Forward) => {
            vec![("position_mm".into(), rms_of(0..3, 1.0)), ("orientation_deg".into(), rms_of(3..6, 1.0).to_degrees())]
        }
        (Probe::Pose, ResidualKind::Inverse) => {
            vec![("l_mm".into(), rms_of(0..3, 3.0)), ("phi_deg".into(), rms_of(3..6, 3.0).to_degrees())]
        }
    }
}

/// Identifies the chosen limb parameters, the base frame in the tracker's frame and the
/// probe's offset or the targets' positions from tracker measurements (module docs).
pub fn calibrate_tracker(
    nominal: &Geometry,
    probe: &Probe,
    meas: &[TrackerMeasurement],
    opts: &TrackerOptions,
) -> Result<TrackerCalibration, CalError> {
    let o = &opts.cal;
    probe.check(o.sigma_mm).map_err(CalError::Targets)?;
    if matches!(probe, Probe::Targets(_)) && opts.residual == ResidualKind::Inverse {
        return Err(CalError::Targets(
            "targets measure positions only: their residual is the forward one (--residual forward)".into(),
        ));
    }
    let targets = probe.targets();
    let names: Vec<String> = targets.iter().map(|t| t.name.clone()).collect();
    let gp = nominal.params();
    let modes = gp.modes.map(|m| m as f64);

    // Rows, and each row's platform pose by the nominal forward kinematics.
    let (mut rows, mut at, mut rejected) = (Vec::new(), Vec::new(), Vec::new());
    for m in meas {
        match screen_row(nominal, probe, m, o.sigma_mm) {
            Ok((r, p)) => {
                rows.push(r);
                at.push(p);
            }
            Err(e) => rejected.push((m.row, e)),
        }
    }
    let n_limb: usize = o.free.iter().flatten().filter(|b| **b).count();
    let n_extra = if targets.is_empty() { 6 } else { 3 * targets.len() };
    let n_free = n_limb + 6 + n_extra;
    let per_row = if targets.is_empty() { 6 } else { 3 * targets.len() };
    let min_rows = n_free.div_ceil(per_row).max(3);
    let too_few = |usable: usize, rejected: Vec<(usize, String)>| CalError::TooFewRows {
        usable,
        params: n_free,
        needed: min_rows,
        rejected,
    };
    if rows.len() < min_rows {
        return Err(too_few(rows.len(), rejected));
    }
    let tool0 = rigid_of(&gp.frames.tool);
    let (w0, t0) = registration(probe, &rows, &at, tool0)?;

    // The inverse residual needs every registered pose within reach.
    if opts.residual == ResidualKind::Inverse {
        let (mut keep_r, mut keep_a) = (Vec::new(), Vec::new());
        for (r, a) in rows.into_iter().zip(at) {
            let (rp, p) = joint::platform_of(&(w0.r, w0.t), &(t0.r, t0.t), &r.rot, r.points[0]);
            let pose = frame_of(&rp, p);
            let ik = nominal.ik_array(&pose);
            let bad = Status(
                Status::INVALID_INPUT.0
                    | Status::UNREACHABLE.0
                    | Status::U_JOINT_SINGULAR.0
                    | Status::INVERSE_SINGULAR.0
                    | Status::POSITION_SINGULAR.0,
            );
            if ik.status.intersects(bad) {
                rejected.push((
                    r.row,
                    format!("the pose, registered into the base frame, is not reachable ({})", ik.status),
                ));
            } else {
                keep_r.push(r);
                keep_a.push(a);
            }
        }
        (rows, at) = (keep_r, keep_a);
        rejected.sort_by_key(|r| r.0);
        if rows.len() < min_rows {
            return Err(too_few(rows.len(), rejected));
        }
    }

    // The start: nominal limbs, the registered frames, the drawing's targets.
    let mut x0 = vec![0.0; EXTRA + n_extra];
    for i in 0..3 {
        x0[LIMB_PARAMS * i..LIMB_PARAMS * (i + 1)].copy_from_slice(&limb_params(nominal, i));
    }
    x0[BASE..BASE + 3].copy_from_slice(&w0.t);
    if targets.is_empty() {
        x0[EXTRA..EXTRA + 3].copy_from_slice(&t0.t);
    } else {
        for (j, t) in targets.iter().enumerate() {
            x0[EXTRA + 3 * j..EXTRA + 3 * j + 3].copy_from_slice(&t.position);
        }
    }
    let setting = Joint {
        rows: &[],
        targets: targets.len(),
        target_names: &names,
        residual: opts.residual,
        modes,
        w_mm: 1.0 / o.sigma_mm,
        w_rad: 1.0 / o.sigma_deg.to_radians(),
        base_r0: w0.r,
        tool_r0: t0.r,
        weights: None,
        hints: RwLock::new(Vec::new()),
    };
    // Rows the limb models cannot solve at the start (forward) go too.
    let start = setting.with(&rows, at.clone(), None).raw(&x0);
    let bad: Vec<usize> = (0..rows.len()).filter(|&k| start[k].is_none()).collect();
    if !bad.is_empty() {
        for &k in &bad {
            rejected
                .push((rows[k].row, "the pose is singular for the forward fit (Newton on the readings fails)".into()));
        }
        rejected.sort_by_key(|r| r.0);
        let keep: Vec<usize> = (0..rows.len()).filter(|k| start[*k].is_some()).collect();
        rows = keep.iter().map(|&k| rows[k]).collect();
        at = keep.iter().map(|&k| at[k]).collect();
        if rows.len() < min_rows {
            return Err(too_few(rows.len(), rejected));
        }
    }
    let base = setting.with(&rows, at.clone(), None);

    let mut free: Vec<usize> = (0..3)
        .flat_map(|i| (0..LIMB_PARAMS).filter(move |&k| o.free[i][k]).map(move |k| LIMB_PARAMS * i + k))
        .chain(BASE..EXTRA + n_extra)
        .collect();
    let convention: Vec<usize> = CONVENTION.iter().map(|(k, i)| joint::limb_index(k, *i)).collect();

    // Robust scores of each row: the inverse residuals with the base-frame noise model, the
    // forward ones (measurement noise itself) against the pooled robust scale of each unit.
    let sens = (opts.residual == ResidualKind::Inverse).then(|| {
        let base_rows: Vec<Row> = rows
            .iter()
            .zip(base.raw(&x0))
            .map(|(r, v)| {
                let p =
                    v.map_or(Platform { p: [0.0; 3], r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] }, |v| v.1);
                let f = frame_of(&p.r, p.p);
                Row {
                    row: r.row,
                    l: [r.readings[0], r.readings[1], r.readings[2]],
                    phi: [r.readings[3], r.readings[4], r.readings[5]],
                    pose: f,
                }
            })
            .collect();
        let xs: [[f64; LIMB_PARAMS]; 3] = std::array::from_fn(|i| nine(&x0[LIMB_PARAMS * i..]));
        phi_sensitivity(&base_rows, &xs, modes)
    });
    let unit_rad = |c: usize| targets.is_empty() && c >= 3;
    let scores = |fit: &Joint, x: &[f64]| -> Vec<f64> {
        let raw = fit.raw(x);
        let res: Vec<Vec<f64>> =
            raw.iter().map(|r| r.as_ref().map_or(vec![f64::NAN; per_row], |v| v.0.clone())).collect();
        match &sens {
            Some(sens) => {
                let six: Vec<[f64; 6]> = res.iter().map(|r| std::array::from_fn(|c| r[c])).collect();
                normalised_residuals(&six, sens, o)
            }
            None => {
                let scale = |rad: bool| {
                    let mut v: Vec<f64> = res
                        .iter()
                        .flat_map(|r| {
                            r.iter().enumerate().filter(move |(c, _)| unit_rad(*c) == rad).map(|(_, x)| x.abs())
                        })
                        .filter(|x| x.is_finite())
                        .collect();
                    v.sort_by(f64::total_cmp);
                    (1.4826 * v.get(v.len() / 2).copied().unwrap_or(f64::NAN)).max(1e-300)
                };
                let (s_mm, s_rad) = (scale(false), if targets.is_empty() { scale(true) } else { 1.0 });
                res.iter()
                    .map(|r| {
                        r.iter()
                            .enumerate()
                            .map(|(c, x)| x.abs() / if unit_rad(c) { s_rad } else { s_mm })
                            .fold(0.0, f64::max)
                    })
                    .map(|z| if z.is_finite() { z } else { f64::INFINITY })
                    .collect()
            }
        }
    };
    let cauchy = |z: &[f64]| -> Vec<f64> {
        z.iter()
            .map(|&e| {
                let e = e / 2.385;
                if e.is_finite() { 1.0 / (1.0 + e * e) } else { 0.0 }
            })
            .collect()
    };
    let diverged = || {
        CalError::Diverged(format!(
            "the joint fit did not converge in {} iterations (see --max-iterations)",
            o.max_iterations
        ))
    };
    // The robust pass on at most ROBUST_ROWS rows spread over the file (every k-th): it only
    // finds a start that outliers cannot lead away; the scores below are of every row.
    let stride = rows.len().div_ceil(ROBUST_ROWS);
    let sub: Vec<TRow> = rows.iter().step_by(stride).copied().collect();
    let mut x = x0.clone();
    let mut hints: Vec<Platform> = at.iter().step_by(stride).copied().collect();
    // The frames' duplicates (exact, whatever the data) and directions these rows leave
    // undetermined, at the start.
    let mut holds =
        hold_unidentifiable(&base.with(&sub, hints.clone(), None), &x0, &mut free, o.min_singular, &convention);
    let mut weights = cauchy(&scores(&base.with(&sub, hints.clone(), None), &x));
    let mut iterations = 0;
    for round in 0..3 {
        let fit = base.with(&sub, hints, Some(&weights));
        let first = if round == 0 { Lm::cold(o.max_iterations) } else { Lm::warm(o.max_iterations) };
        let out = levenberg_marquardt(&fit, &x, &free, &Lm { step_tol: ROBUST_STEP_TOL, ..first });
        if !out.converged {
            return Err(diverged());
        }
        iterations += out.iterations;
        x = out.x;
        hints = fit.hints();
        weights = cauchy(&scores(&fit, &x));
    }
    let every = base.with(&rows, at.clone(), None);
    let z = scores(&every, &x);
    let hints = every.hints();
    let used: Vec<bool> = z.iter().map(|&e| e <= o.outlier_sigma).collect();
    let outliers: Vec<usize> = rows.iter().zip(&used).filter(|(_, u)| !**u).map(|(r, _)| r.row).collect();
    let keep: Vec<usize> = (0..rows.len()).filter(|&k| used[k]).collect();
    let inliers: Vec<TRow> = keep.iter().map(|&k| rows[k]).collect();
    if inliers.len() < min_rows {
        return Err(too_few(inliers.len(), rejected));
    }
    let fit = base.with(&inliers, keep.iter().map(|&k| hints[k]).collect(), None);
    // The final fit; at its solution, directions the data leave undetermined are held too
    // (and the fit repeated from the start), with the linearisation the covariance uses.
    let mut out = levenberg_marquardt(&fit, &x, &free, &Lm::warm(o.max_iterations));
    let (r, jac, tri) = loop {
        if !out.converged {
            return Err(diverged());
        }
        iterations += out.iterations;
        let (r, jac) = fit.linearise(&out.x, &free);
        let tri = triangular(&jac);
        let all = free.clone();
        let more = hold_in_factor(&tri, &all, &|j| fit.name(j), &mut free, o.min_singular, &convention);
        if more.held.is_empty() {
            break (r, jac, tri);
        }
        holds.held.extend(more.held);
        holds.combinations.extend(more.combinations);
        holds.by_convention.extend(more.by_convention);
        out = levenberg_marquardt(&fit, &x0, &free, &Lm::cold(o.max_iterations));
    };
    let x = out.x;

    // Covariance, by rows (each row's residuals together).
    let (sd, mut singular_values) = sandwich_std(&jac, &r, per_row, Some(&tri));
    let m_total = r.len();
    let ss: f64 = r.iter().map(|v| v * v).sum();
    let sigma_ratio = if m_total > free.len() { (ss / (m_total - free.len()) as f64).sqrt() } else { f64::NAN };
    singular_values.sort_by(|a, b| b.total_cmp(a));
    let condition = match (singular_values.first(), singular_values.last()) {
        (Some(a), Some(b)) => a / b,
        _ => f64::NAN,
    };
    let mut std = vec![f64::NAN; x.len()];
    for (c, &j) in free.iter().enumerate() {
        std[j] = sd[c];
    }

    // The geometry with the identified values and frames.
    let mut g2 = gp.clone();
    for i in 0..3 {
        g2 = with_limb_params(&g2, i, &nine(&x[LIMB_PARAMS * i..]));
    }
    let r_w = mul(&w0.r, &cayley([x[BASE + 3], x[BASE + 4], x[BASE + 5]]));
    let base_in_world = frame_of(&r_w, [x[BASE], x[BASE + 1], x[BASE + 2]]);
    let tool = if targets.is_empty() {
        let r_t = mul(&t0.r, &cayley([x[EXTRA + 3], x[EXTRA + 4], x[EXTRA + 5]]));
        frame_of(&r_t, [x[EXTRA], x[EXTRA + 1], x[EXTRA + 2]])
    } else {
        gp.frames.tool
    };
    g2.frames = Frames { base_in_world, tool };
    let geometry =
        Geometry::new(g2).map_err(|e| CalError::Diverged(format!("the fitted values are no geometry: {e}")))?;

    let six_std = |at: usize| -> [f64; 6] {
        // A Cayley vector's derivative at zero is the rotation vector's: radians.
        std::array::from_fn(|k| if k < 3 { std[at + k] } else { std[at + k].to_degrees() })
    };
    let frame = FrameReport {
        base_in_world,
        base_std: six_std(BASE),
        tool: targets.is_empty().then(|| (tool, six_std(EXTRA))),
    };
    let target_reports = targets
        .iter()
        .enumerate()
        .map(|(j, t)| TargetReport {
            name: t.name.clone(),
            drawing: t.position,
            position: std::array::from_fn(|k| x[EXTRA + 3 * j + k]),
            std: std::array::from_fn(|k| std[EXTRA + 3 * j + k]),
        })
        .collect();

    let mut params = Vec::with_capacity(3 * LIMB_PARAMS);
    let mut unidentifiable = Vec::new();
    for i in 0..3 {
        for k in 0..LIMB_PARAMS {
            let j = LIMB_PARAMS * i + k;
            let unit = |v: f64| if is_angle(k) { v.to_degrees() } else { v };
            let status = if free.contains(&j) {
                ParamStatus::Estimated
            } else if holds.held.contains(&j) {
                unidentifiable.push(param_name(i, k));
                ParamStatus::Held
            } else {
                ParamStatus::Fixed
            };
            params.push(ParamReport {
                name: param_name(i, k),
                nominal: unit(x0[j]),
                value: unit(x[j]),
                std: unit(std[j]),
                status,
            });
        }
    }
    // Frame parameters held (data that cannot determine them) are named too.
    for &j in holds.held.iter().filter(|&&j| j >= BASE) {
        unidentifiable.push(base.name(j));
    }
    let convention_names = holds.by_convention.iter().map(|&j| base.name(j)).collect();

    // Residuals before (the start) and after, in mm and degrees, of every usable row.
    let all = base.with(&rows, at, None);
    let before = all.raw(&x0);
    let all = base.with(&rows, hints, None);
    let after = all.raw(&x);
    let deg = |v: &Option<(Vec<f64>, Platform)>| -> Vec<f64> {
        v.as_ref().map_or(vec![f64::NAN; per_row], |v| {
            v.0.iter().enumerate().map(|(c, &e)| if unit_rad(c) { e.to_degrees() } else { e }).collect()
        })
    };
    let residuals: Vec<TrackerRowResidual> = rows
        .iter()
        .zip(&before)
        .zip(&after)
        .zip(&used)
        .map(|(((r, b), a), u)| TrackerRowResidual { row: r.row, before: deg(b), after: deg(a), used: *u })
        .collect();
    let pick = |v: &[Option<(Vec<f64>, Platform)>]| -> Vec<Vec<f64>> {
        v.iter()
            .zip(&used)
            .filter(|(_, u)| **u)
            .map(|(r, _)| r.as_ref().map_or(vec![f64::NAN; per_row], |r| r.0.clone()))
            .collect()
    };
    Ok(TrackerCalibration {
        geometry,
        params,
        frame,
        targets: target_reports,
        residual: opts.residual,
        rms_before: figures(probe, opts.residual, &pick(&before)),
        rms_after: figures(probe, opts.residual, &pick(&after)),
        iterations,
        singular_values,
        condition,
        unidentifiable,
        convention: convention_names,
        combinations: holds.combinations,
        outliers,
        rows_used: inliers.len(),
        rows_rejected: rejected,
        sigma_ratio,
        residual_columns: residual_columns(probe, opts.residual),
        residuals,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The joint problem's Jacobian (dual numbers, the implicit function theorem, the
    /// analytic frame derivatives) against central differences of its residuals, for targets
    /// and a probe, forward and inverse.
    #[test]
    fn the_joint_jacobian_matches_central_differences() {
        let truth = {
            let mut p = Geometry::from_toml_str(include_str!("../../../../examples/calibration/truth.toml"))
                .unwrap()
                .params()
                .clone();
            p.frames = crate::sample::sample_frames(3);
            Geometry::new(p).unwrap()
        };
        let nominal = Geometry::default();
        let poses = super::super::plan::random_usable_poses(&truth, 12, 0.5, 4);
        let drawing: Vec<Target> = [("t1", [80.0, 0.0, 25.0]), ("t2", [-40.0, 69.3, 25.0])]
            .map(|(n, p)| Target { name: n.into(), position: p })
            .to_vec();
        for (probe, residual) in [
            (Probe::Targets(drawing.clone()), ResidualKind::Forward),
            (Probe::Pose, ResidualKind::Forward),
            (Probe::Pose, ResidualKind::Inverse),
        ] {
            let meas = simulate_tracker(&truth, &probe, &poses, 0.0, 0.0, 5);
            let (mut rows, mut at) = (Vec::new(), Vec::new());
            for m in &meas {
                let (r, p) = screen_row(&nominal, &probe, m, 0.01).unwrap();
                rows.push(r);
                at.push(p);
            }
            let (w0, t0) = registration(&probe, &rows, &at, rigid_of(&nominal.params().frames.tool)).unwrap();
            let names: Vec<String> = probe.targets().iter().map(|t| t.name.clone()).collect();
            let joint = Joint {
                rows: &rows,
                targets: names.len(),
                target_names: &names,
                residual,
                modes: [1.0; 3],
                w_mm: 1.0,
                w_rad: 1.0,
                base_r0: w0.r,
                tool_r0: t0.r,
                weights: None,
                hints: RwLock::new(Vec::new()),
            }
            .with(&rows, at.clone(), None);
            let n = joint.params();
            let mut x = vec![0.0; n];
            for i in 0..3 {
                x[LIMB_PARAMS * i..LIMB_PARAMS * (i + 1)].copy_from_slice(&limb_params(&truth, i));
            }
            x[BASE..BASE + 3].copy_from_slice(&w0.t);
            // Away from zero in the frames' Cayley vectors, where their derivatives are general.
            for k in 0..3 {
                x[BASE + 3 + k] = 0.01 * (k as f64 + 1.0);
            }
            match &probe {
                Probe::Pose => {
                    x[EXTRA..EXTRA + 3].copy_from_slice(&t0.t);
                    x[EXTRA + 3..EXTRA + 6].copy_from_slice(&[-0.02, 0.01, 0.03]);
                }
                Probe::Targets(t) => {
                    for (j, t) in t.iter().enumerate() {
                        x[EXTRA + 3 * j..EXTRA + 3 * j + 3].copy_from_slice(&t.position);
                    }
                }
            }
            let all: Vec<usize> = (0..n).collect();
            let (r0, jac) = joint.linearise(&x, &all);
            let flat = |x: &[f64]| -> Vec<f64> {
                joint.raw(x).into_iter().flat_map(|v| v.expect("evaluable").0).collect::<Vec<f64>>()
            };
            let r_raw = flat(&x);
            for (a, b) in r0.iter().zip(&r_raw) {
                assert!((a - b).abs() < 1e-7, "{residual:?}: residual {a} vs {b}");
            }
            for j in 0..n {
                let h =
                    if j < BASE && is_angle(j % LIMB_PARAMS) || (BASE + 3..EXTRA).contains(&j) { 1e-6 } else { 1e-4 };
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j] += h;
                xm[j] -= h;
                let (rp, rm) = (flat(&xp), flat(&xm));
                for c in 0..rp.len() {
                    let fd = (rp[c] - rm[c]) / (2.0 * h);
                    let an = jac[(c, j)];
                    assert!(
                        (fd - an).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{probe:?} {residual:?}: d r{c} / d {}: {an} vs {fd}",
                        joint.name(j)
                    );
                }
            }
        }
    }
}
