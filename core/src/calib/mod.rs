//! Calibration: the per-limb geometry and encoder offsets of a built robot, identified from
//! measured poses and the joint readings at them (`docs/calibration.md`).
//!
//! Inverse calibration: for each measurement, the IK of the measured pose with the current
//! parameters minus the readings, scaled by the noise of each kind. Levenberg–Marquardt on
//! column-scaled parameters, each step a faer QR least-squares solve of the damped system; the
//! Jacobian is exact, by forward-mode dual numbers (the private `dual` module) through the model ([`model`]).
//! The readings of limb `i` depend only on limb `i`'s nine parameters, so the `6N × 27`
//! Jacobian is block diagonal and each limb is solved as its own `2N × 9` problem (the
//! blocks' singular values together are the whole Jacobian's).
//!
//! - Identifiability: singular values of the column-scaled Jacobian; a direction below
//!   [`CalOptions::min_singular`] (relative) names the parameters that the data cannot
//!   separate, and the one that dominates it is held at its nominal value, until none is left.
//! - Outliers: a first pass reweighted with Cauchy weights; a row with a residual above
//!   [`CalOptions::outlier_sigma`] robust standard deviations is listed and left out of the
//!   final, unweighted fit. The standard deviations model pose-measurement noise seen
//!   through the IK: 1.4826 × MAD of each limb's prismatic residuals, and for a rotary
//!   reading its own sensitivity to position and orientation errors at that pose.
//! - Standard deviations from the covariance: the sandwich `(JᵀJ)⁻¹ (Σ J_kᵀ r_k r_kᵀ J_k)
//!   (JᵀJ)⁻¹` over the measurements, which stays right when the noise varies from pose to pose
//!   (as pose-measurement noise seen through the IK does); [`Calibration::sigma_ratio`] is the
//!   residuals' RMS against the stated noise.

mod dual;
mod lm;
pub mod model;
mod noise;
pub mod plan;
pub mod tracker;

use crate::geometry::Geometry;
use crate::pose::QUAT_NORM_TOL;
use crate::status::Status;
use lm::{LimbFit, Lm, Lsq, hold_unidentifiable, levenberg_marquardt, sandwich_std};
use model::{LIMB_PARAMS, PARAM_KEYS, is_angle, limb_params, with_limb_params};
use noise::{normalised_residuals, phi_sensitivity};
use std::fmt;

/// One measurement: the joint readings `l1, l2, l3` (mm, relative to home) and `φ1, φ2, φ3`
/// (rad), and the platform pose measured in the fixed frame `[x, y, z, qw, qx, qy, qz]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// The caller's row number (reported with rejections and outliers).
    pub row: usize,
    /// `l1, l2, l3, φ1, φ2, φ3`.
    pub readings: [f64; 6],
    /// `x, y, z, qw, qx, qy, qz`.
    pub pose: [f64; 7],
}

/// The measurements a robot of geometry `truth` gives at `poses`: its exact readings (IK),
/// and the poses as a tracker would measure them, with normal noise of `noise_mm` per axis
/// on the position and `noise_deg` about each axis on the orientation. Poses the robot does
/// not reach cleanly (any IK flag) are skipped. Rows are numbered from 1 in pose order.
///
/// ```
/// use tlpm_core::{Geometry, Pose, calib::simulate};
/// let m = simulate(&Geometry::default(), &[Pose::home()], 0.0, 0.0, 1);
/// assert!(m[0].readings.iter().all(|r| r.abs() < 1e-12));
/// ```
pub fn simulate(truth: &Geometry, poses: &[crate::Pose], noise_mm: f64, noise_deg: f64, seed: u64) -> Vec<Measurement> {
    // The base frame: the truth without its frames.
    let mut p = truth.params().clone();
    p.frames = crate::frame::Frames::default();
    let base = Geometry::new(p).unwrap_or_else(|_| truth.clone());
    tracker::simulate_tracker(&base, &tracker::Probe::Pose, poses, noise_mm, noise_deg, seed)
        .into_iter()
        .map(|m| Measurement { row: m.row, readings: m.readings, pose: std::array::from_fn(|k| m.measured[k]) })
        .collect()
}

/// Which parameters to identify: `free[i][k]` for limb `i` and parameter `k` of
/// [`model::PARAM_KEYS`].
pub type ParamSet = [[bool; LIMB_PARAMS]; 3];

/// Tuning of [`calibrate`].
#[derive(Clone, Debug, PartialEq)]
pub struct CalOptions {
    /// Parameters to identify (the rest keep their nominal values).
    pub free: ParamSet,
    /// Noise of a prismatic residual (mm).
    pub sigma_mm: f64,
    /// Noise of a rotary residual (degrees).
    pub sigma_deg: f64,
    /// Most Levenberg–Marquardt iterations per fit.
    pub max_iterations: usize,
    /// A row with a residual above this many robust standard deviations is an outlier.
    pub outlier_sigma: f64,
    /// A singular value of the column-scaled Jacobian below this fraction of the largest
    /// marks a direction the data cannot determine.
    pub min_singular: f64,
}

impl Default for CalOptions {
    fn default() -> Self {
        CalOptions {
            free: [[true; LIMB_PARAMS]; 3],
            sigma_mm: 0.01,
            sigma_deg: 0.005,
            max_iterations: 100,
            outlier_sigma: 5.0,
            min_singular: 1e-6,
        }
    }
}

/// Parses a parameter set: `all` (the default), `geometry` (no offsets), `offsets`, or a
/// comma list of keys (`L`, `h`, `eta1_deg`, `eta2_deg`, `alpha1_deg`, `alpha2_deg`,
/// `beta2_deg`, `l_offset`, `phi_offset_deg`), each for every limb or one limb as `key[i]`
/// (`i` in 1..=3).
///
/// ```
/// let s = tlpm_core::calib::parse_params("h,l_offset[2]").unwrap();
/// assert!(s[0][1] && s[2][1] && s[1][7] && !s[0][7] && !s[0][0]);
/// assert!(tlpm_core::calib::parse_params("bogus").is_err());
/// ```
pub fn parse_params(spec: &str) -> Result<ParamSet, String> {
    let mut set = [[false; LIMB_PARAMS]; 3];
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match item {
            "all" => set = [[true; LIMB_PARAMS]; 3],
            "geometry" => set.iter_mut().for_each(|l| l[..7].iter_mut().for_each(|b| *b = true)),
            "offsets" => set.iter_mut().for_each(|l| l[7..].iter_mut().for_each(|b| *b = true)),
            _ => {
                let (key, limb) = match item.split_once('[') {
                    Some((k, rest)) => {
                        let i: usize = rest
                            .strip_suffix(']')
                            .and_then(|s| s.parse().ok())
                            .filter(|i| (1..=3).contains(i))
                            .ok_or_else(|| format!("`{item}`: the limb index must be 1, 2 or 3, as in `L[2]`"))?;
                        (k, Some(i - 1))
                    }
                    None => (item, None),
                };
                let k = PARAM_KEYS.iter().position(|&p| p == key).ok_or_else(|| {
                    format!("unknown parameter `{key}` (known: all, geometry, offsets, {})", PARAM_KEYS.join(", "))
                })?;
                match limb {
                    Some(i) => set[i][k] = true,
                    None => set.iter_mut().for_each(|l| l[k] = true),
                }
            }
        }
    }
    if set.iter().flatten().all(|b| !b) {
        return Err(format!("`{spec}` selects no parameter"));
    }
    Ok(set)
}

/// The report name of limb `i`'s parameter `k`: `L[1]`, `phi_offset_deg[3]`.
pub fn param_name(i: usize, k: usize) -> String {
    format!("{}[{}]", PARAM_KEYS[k], i + 1)
}

/// What happened to one parameter.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamStatus {
    /// Identified from the data.
    Estimated,
    /// Chosen, but the data cannot determine it: held at its nominal value.
    Held,
    /// Not chosen (`--params`): kept at its nominal value.
    Fixed,
}

/// One parameter's outcome, in report units (mm, degrees).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamReport {
    /// `key[limb]`.
    pub name: String,
    /// Nominal value.
    pub nominal: f64,
    /// Identified value (the nominal one unless estimated).
    pub value: f64,
    /// Standard deviation (NaN unless estimated).
    pub std: f64,
    /// Estimated, held or fixed.
    pub status: ParamStatus,
}

/// RMS of the residuals of each kind.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rms {
    /// Prismatic (mm).
    pub l_mm: f64,
    /// Rotary (degrees).
    pub phi_deg: f64,
}

/// One measurement's residuals (predicted reading − reading; mm and degrees).
#[derive(Clone, Debug, PartialEq)]
pub struct RowResidual {
    /// The measurement's row.
    pub row: usize,
    /// With the nominal geometry.
    pub before: [f64; 6],
    /// With the identified geometry.
    pub after: [f64; 6],
    /// Used in the final fit (false: an outlier).
    pub used: bool,
}

/// The result of [`calibrate`].
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The nominal geometry with the identified values.
    pub geometry: Geometry,
    /// Every parameter of every limb (27), limb by limb.
    pub params: Vec<ParamReport>,
    /// RMS over the rows used, with the nominal geometry.
    pub rms_before: Rms,
    /// RMS over the rows used, with the identified geometry.
    pub rms_after: Rms,
    /// Levenberg–Marquardt iterations of all passes (robust and final), the most of the three
    /// limbs.
    pub iterations: usize,
    /// Singular values of the column-scaled Jacobian of the estimated parameters at the
    /// solution, largest first.
    pub singular_values: Vec<f64>,
    /// Largest over smallest of them.
    pub condition: f64,
    /// Chosen parameters the data cannot determine (held at nominal).
    pub unidentifiable: Vec<String>,
    /// The directions that made them so, as combinations (`0.71 h[1] - 0.70 l_offset[1]`).
    pub combinations: Vec<String>,
    /// Rows left out as outliers.
    pub outliers: Vec<usize>,
    /// Rows in the final fit.
    pub rows_used: usize,
    /// Rows refused before fitting, with the reason.
    pub rows_rejected: Vec<(usize, String)>,
    /// The a-posteriori standard deviation of unit weight (1 when `--sigma-*` are right).
    pub sigma_ratio: f64,
    /// Every usable row's residuals before and after.
    pub residuals: Vec<RowResidual>,
}

/// Why calibration gave no geometry.
#[derive(Clone, Debug, PartialEq)]
pub enum CalError {
    /// Fewer usable rows than parameters to identify.
    TooFewRows {
        /// Rows left after rejection.
        usable: usize,
        /// Parameters chosen.
        params: usize,
        /// Rows needed for them.
        needed: usize,
        /// The rows refused, with reasons.
        rejected: Vec<(usize, String)>,
    },
    /// The fit did not converge, or converged to parameters that are not a geometry.
    Diverged(String),
    /// The tracker's frame cannot be registered (too few points, points on a line).
    Registration(String),
    /// The targets cannot be used as given (a bad target list, or a residual they cannot take).
    Targets(String),
}

impl fmt::Display for CalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalError::TooFewRows { usable, params, needed, rejected } => write!(
                f,
                "{usable} usable measurement rows for {params} parameters ({} rejected): at least {needed} are needed",
                rejected.len()
            ),
            CalError::Diverged(why) => write!(f, "calibration diverged: {why}"),
            CalError::Registration(why) => write!(f, "the tracker's frame cannot be registered: {why}"),
            CalError::Targets(why) => write!(f, "targets: {why}"),
        }
    }
}

impl std::error::Error for CalError {}

/// A usable measurement, quaternion normalised.
#[derive(Clone, Copy)]
pub(crate) struct Row {
    pub row: usize,
    pub l: [f64; 3],
    pub phi: [f64; 3],
    pub pose: [f64; 7],
}

/// How far beyond the stroke (mm) a prismatic reading may lie, with the nominal offsets,
/// before its row is refused: the offsets being identified move the limits by about as much.
pub const READING_MARGIN_MM: f64 = 10.0;
/// The same for a rotary reading (degrees).
pub const READING_MARGIN_DEG: f64 = 10.0;

/// Refuses readings more than the margins beyond their limits (with the nominal offsets).
pub(crate) fn check_readings(gp: &crate::GeometryParams, readings: &[f64; 6]) -> Result<(), String> {
    for i in 0..3 {
        let l = readings[i] + gp.l_offset[i];
        if l < gp.l_min - READING_MARGIN_MM || l > gp.l_max + READING_MARGIN_MM {
            return Err(format!(
                "reading l{} = {} mm is outside the stroke [{}, {}] by more than {READING_MARGIN_MM} mm",
                i + 1,
                readings[i],
                gp.l_min,
                gp.l_max
            ));
        }
        let ph = crate::math::wrap_angle(readings[3 + i] + gp.phi_offset[i]);
        let margin = READING_MARGIN_DEG.to_radians();
        if ph < gp.phi_min - margin || ph > gp.phi_max + margin {
            return Err(format!(
                "reading phi{} = {} rad is outside the rotary range by more than {READING_MARGIN_DEG}°",
                i + 1,
                readings[3 + i]
            ));
        }
    }
    Ok(())
}

/// Refuses rows that cannot be used, with the reason.
fn screen(g: &Geometry, meas: &[Measurement]) -> (Vec<Row>, Vec<(usize, String)>) {
    let gp = g.params();
    let (mut rows, mut rejected) = (Vec::with_capacity(meas.len()), Vec::new());
    for m in meas {
        let why = (|| {
            if !m.readings.iter().chain(&m.pose).all(|x| x.is_finite()) {
                return Err("a value is not a finite number".to_string());
            }
            let qn = m.pose[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
            if (qn - 1.0).abs() > QUAT_NORM_TOL {
                return Err(format!("the quaternion's norm is {qn}, not 1"));
            }
            let mut pose = m.pose;
            pose[3..].iter_mut().for_each(|x| *x /= qn);
            check_readings(gp, &m.readings)?;
            let ik = g.ik_array(&pose);
            let bad = Status(Status::INVALID_INPUT.0 | Status::UNREACHABLE.0);
            if ik.status.intersects(bad) {
                return Err(format!("the pose is not reachable with the nominal geometry ({})", ik.status));
            }
            for i in 0..3 {
                let l = ik.inputs.l[i] + gp.l_offset[i];
                if l < gp.l_min - READING_MARGIN_MM || l > gp.l_max + READING_MARGIN_MM {
                    return Err(format!(
                        "the pose is not reachable with the nominal geometry (limb {} would be {l:.3} mm long, \
                         beyond the stroke by more than {READING_MARGIN_MM} mm)",
                        i + 1
                    ));
                }
            }
            let sing = Status(Status::U_JOINT_SINGULAR.0 | Status::INVERSE_SINGULAR.0 | Status::POSITION_SINGULAR.0);
            if ik.status.intersects(sing) {
                return Err(format!("the pose is singular ({})", ik.status));
            }
            let r = m.readings;
            Ok(Row { row: m.row, l: [r[0], r[1], r[2]], phi: [r[3], r[4], r[5]], pose })
        })();
        match why {
            Ok(r) => rows.push(r),
            Err(e) => rejected.push((m.row, e)),
        }
    }
    (rows, rejected)
}

/// Every limb's raw residuals `[l1, l2, l3, φ1, φ2, φ3]` (mm, rad) of each row.
fn all_residuals(rows: &[Row], xs: &[[f64; LIMB_PARAMS]; 3], modes: [f64; 3]) -> Vec<[f64; 6]> {
    let mut out = vec![[0.0; 6]; rows.len()];
    for i in 0..3 {
        let fit = LimbFit::new(rows, i, modes[i], (1.0, 1.0), None);
        for (o, r) in out.iter_mut().zip(fit.raw(&xs[i])) {
            o[i] = r[0];
            o[3 + i] = r[1];
        }
    }
    out
}

fn rms(res: &[[f64; 6]], used: &[bool]) -> Rms {
    let (mut sl, mut sp, mut n) = (0.0, 0.0, 0usize);
    for (r, _) in res.iter().zip(used).filter(|(_, u)| **u) {
        sl += r[..3].iter().map(|x| x * x).sum::<f64>();
        sp += r[3..].iter().map(|x| x * x).sum::<f64>();
        n += 3;
    }
    let n = n.max(1) as f64;
    Rms { l_mm: (sl / n).sqrt(), phi_deg: (sp / n).sqrt().to_degrees() }
}

/// Identifies the chosen parameters of `nominal` from `meas` (module docs).
pub fn calibrate(nominal: &Geometry, meas: &[Measurement], opts: &CalOptions) -> Result<Calibration, CalError> {
    let (rows, rejected) = screen(nominal, meas);
    let n_free: usize = opts.free.iter().flatten().filter(|b| **b).count();
    if rows.len() < n_free.max(1) {
        return Err(CalError::TooFewRows { usable: rows.len(), params: n_free, needed: n_free.max(1), rejected });
    }
    let modes = nominal.params().modes.map(|m| m as f64);
    let x_nom: [[f64; LIMB_PARAMS]; 3] = std::array::from_fn(|i| limb_params(nominal, i));
    let (w_l, w_phi) = (1.0 / opts.sigma_mm, 1.0 / opts.sigma_deg.to_radians());
    let wts = (w_l, w_phi);

    // Identifiability at the nominal geometry, limb by limb.
    let mut free: [Vec<usize>; 3] = std::array::from_fn(|i| (0..LIMB_PARAMS).filter(|&k| opts.free[i][k]).collect());
    let mut held: [Vec<usize>; 3] = Default::default();
    let mut combinations = Vec::new();
    for i in 0..3 {
        let h = hold_unidentifiable(
            &LimbFit::new(&rows, i, modes[i], wts, None),
            &x_nom[i],
            &mut free[i],
            opts.min_singular,
            &[],
        );
        held[i] = h.held;
        combinations.extend(h.combinations);
    }

    // Robust first pass: Cauchy-reweighted fits on every row, the first weights from the
    // nominal geometry's residuals (so that a gross outlier cannot lead the first fit away).
    let mut xs = x_nom;
    let mut weights = vec![1.0; rows.len()];
    // The rotary readings' sensitivities to pose error barely change with the parameters:
    // once, at the nominal geometry.
    let sens = phi_sensitivity(&rows, &x_nom, modes);
    let reweigh = |weights: &mut Vec<f64>, xs: &[[f64; LIMB_PARAMS]; 3]| {
        let res = all_residuals(&rows, xs, modes);
        let z = normalised_residuals(&res, &sens, opts);
        for (w, e) in weights.iter_mut().zip(z) {
            let e = e / 2.385;
            *w = if e.is_finite() { 1.0 / (1.0 + e * e) } else { 0.0 };
        }
    };
    reweigh(&mut weights, &xs);
    let mut iterations = [0usize; 3];
    let diverged = |i: usize| {
        CalError::Diverged(format!(
            "limb {} did not converge in {} iterations (see --max-iterations)",
            i + 1,
            opts.max_iterations
        ))
    };
    for _ in 0..3 {
        for i in 0..3 {
            let fit = LimbFit::new(&rows, i, modes[i], wts, Some(&weights));
            let x = levenberg_marquardt(&fit, &xs[i], &free[i], &Lm::cold(opts.max_iterations));
            if !x.converged {
                return Err(diverged(i));
            }
            iterations[i] += x.iterations;
            xs[i] = model::nine(&x.x);
        }
        reweigh(&mut weights, &xs);
    }
    let res = all_residuals(&rows, &xs, modes);
    let z = normalised_residuals(&res, &sens, opts);
    let used: Vec<bool> = z.iter().map(|&e| e <= opts.outlier_sigma).collect();
    let outliers: Vec<usize> = rows.iter().zip(&used).filter(|(_, u)| !**u).map(|(r, _)| r.row).collect();
    let inliers: Vec<Row> = rows.iter().zip(&used).filter(|(_, u)| **u).map(|(r, _)| *r).collect();
    if inliers.len() < n_free.max(1) {
        return Err(CalError::TooFewRows { usable: inliers.len(), params: n_free, needed: n_free.max(1), rejected });
    }

    // Final unweighted fit on the inliers, from the robust solution; directions that the
    // solution shows to be undetermined are held too, and the limb fitted again.
    for i in 0..3 {
        let fit = LimbFit::new(&inliers, i, modes[i], wts, None);
        let mut x = levenberg_marquardt(&fit, &xs[i], &free[i], &Lm::cold(opts.max_iterations));
        let h = hold_unidentifiable(&fit, &x.x, &mut free[i], opts.min_singular, &[]);
        if !h.held.is_empty() {
            held[i].extend(h.held);
            combinations.extend(h.combinations);
            x = levenberg_marquardt(&fit, &x_nom[i], &free[i], &Lm::cold(opts.max_iterations));
        }
        if !x.converged {
            return Err(diverged(i));
        }
        iterations[i] += x.iterations;
        xs[i] = model::nine(&x.x);
    }
    let iterations = iterations.into_iter().max().unwrap_or(0);
    let mut gp = nominal.params().clone();
    for (i, x) in xs.iter().enumerate() {
        gp = with_limb_params(&gp, i, x);
    }
    let geometry =
        Geometry::new(gp).map_err(|e| CalError::Diverged(format!("the fitted values are no geometry: {e}")))?;

    // Covariance per limb, the sandwich over the rows (each row's two residuals together).
    let m_total = 6 * inliers.len();
    let p_total: usize = free.iter().map(Vec::len).sum();
    let fits: Vec<_> = (0..3).map(|i| LimbFit::new(&inliers, i, modes[i], wts, None)).collect();
    let ss: f64 = (0..3).map(|i| fits[i].cost(&xs[i])).sum();
    let var = if m_total > p_total { ss / (m_total - p_total) as f64 } else { f64::NAN };
    let mut singular_values: Vec<f64> = Vec::new();
    let mut std = [[f64::NAN; LIMB_PARAMS]; 3];
    for i in 0..3 {
        let p = free[i].len();
        if p == 0 {
            continue;
        }
        let (r, jac) = fits[i].linearise(&xs[i], &free[i]);
        let (sd, s) = sandwich_std(&jac, &r, 2, None);
        singular_values.extend(&s);
        for (c, &j) in free[i].iter().enumerate() {
            std[i][j] = sd[c];
        }
    }
    singular_values.sort_by(|a, b| b.total_cmp(a));
    let condition = match (singular_values.first(), singular_values.last()) {
        (Some(a), Some(b)) => a / b,
        _ => f64::NAN,
    };

    let mut params = Vec::with_capacity(3 * LIMB_PARAMS);
    let mut unidentifiable = Vec::new();
    for i in 0..3 {
        for k in 0..LIMB_PARAMS {
            let unit = |x: f64| if is_angle(k) { x.to_degrees() } else { x };
            let status = if free[i].contains(&k) {
                ParamStatus::Estimated
            } else if held[i].contains(&k) {
                unidentifiable.push(param_name(i, k));
                ParamStatus::Held
            } else {
                ParamStatus::Fixed
            };
            params.push(ParamReport {
                name: param_name(i, k),
                nominal: unit(x_nom[i][k]),
                value: unit(xs[i][k]),
                std: unit(std[i][k]),
                status,
            });
        }
    }

    let before = all_residuals(&rows, &x_nom, modes);
    let after = all_residuals(&rows, &xs, modes);
    let deg = |r: &[f64; 6]| std::array::from_fn(|k| if k < 3 { r[k] } else { r[k].to_degrees() });
    let residuals = rows
        .iter()
        .zip(&before)
        .zip(&after)
        .zip(&used)
        .map(|(((r, b), a), u)| RowResidual { row: r.row, before: deg(b), after: deg(a), used: *u })
        .collect();
    Ok(Calibration {
        geometry,
        params,
        rms_before: rms(&before, &used),
        rms_after: rms(&after, &used),
        iterations,
        singular_values,
        condition,
        unidentifiable,
        combinations,
        outliers,
        rows_used: inliers.len(),
        rows_rejected: rejected,
        sigma_ratio: var.sqrt(),
        residuals,
    })
}
