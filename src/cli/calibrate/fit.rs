//! The calibration of measurements already in memory, and its `--json` report: what `tlpm
//! calibrate` runs after reading its file, and what the Python package's `tlpm.calibrate` and
//! `tlpm.validate` run on numpy arrays. One function decides everything the command decides
//! (the parameter set, the residual, whether the frames are fitted), so both give the same
//! geometry and the same report, field for field.

use super::Rejected;
use serde_json::{Map, Value, json};
use tlpm_core::Geometry;
use tlpm_core::calib::tracker::{
    Probe, ResidualKind, TrackerCalibration, TrackerMeasurement, TrackerOptions, Validation, calibrate_tracker,
    validate,
};
use tlpm_core::calib::{CalError, CalOptions, Calibration, Measurement, ParamReport, ParamSet, ParamStatus, calibrate};

/// Where pose data are measured (`--frame`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameMode {
    /// Decide from the data: fit the frames when they lie in another frame than the nominal
    /// geometry's world frame (see [`Fit::run`]).
    Auto,
    /// In a tracker's frame: fit the base frame and the probe's offset too.
    Fit,
    /// In the nominal geometry's world frame, of its tool.
    Nominal,
}

impl FrameMode {
    /// The mode of a `--frame` word (`auto`, `fit`, `nominal`).
    pub fn parse(word: &str) -> Result<FrameMode, FitError> {
        match word {
            "auto" => Ok(FrameMode::Auto),
            "fit" => Ok(FrameMode::Fit),
            "nominal" => Ok(FrameMode::Nominal),
            _ => Err(FitError::Options(format!("frame must be auto, fit or nominal, found {word:?}"))),
        }
    }
}

/// The residual of a `--residual` word (`inverse`, `forward`).
pub fn parse_residual(word: &str) -> Result<ResidualKind, FitError> {
    match word {
        "inverse" => Ok(ResidualKind::Inverse),
        "forward" => Ok(ResidualKind::Forward),
        _ => Err(FitError::Options(format!("residual must be inverse or forward, found {word:?}"))),
    }
}

/// Why a calibration gave no geometry.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The request itself is wrong (a parameter set, a noise figure, a mode that the data
    /// cannot take): nothing was computed.
    #[error("{0}")]
    Options(String),
    /// Fewer usable rows than the parameters need.
    #[error("{usable} usable measurement rows for {params} parameters; at least {needed} are needed")]
    TooFewRows {
        /// Rows left after rejection.
        usable: usize,
        /// Parameters chosen.
        params: usize,
        /// Rows needed for them.
        needed: usize,
        /// Every row refused (unreadable, or rejected by the fit), in row order, with reasons.
        rejected: Vec<Rejected>,
    },
    /// The fit failed: it diverged, the tracker's frame could not be registered, or the
    /// targets cannot be used.
    #[error("{0}")]
    Failed(CalError),
}

/// The rows refused, for a message: the first ten, a line each (`\n  row R: reason`), and how
/// many more.
pub fn rejected_lines(rejected: &[Rejected]) -> String {
    let mut text: String = rejected.iter().take(10).map(|(row, why)| format!("\n  row {row}: {why}")).collect();
    if rejected.len() > 10 {
        text.push_str(&format!("\n  … and {} more rejected rows", rejected.len() - 10));
    }
    text
}

/// Checks the stated noise of the residuals (`--sigma-mm`, `--sigma-deg`).
pub fn check_sigmas(sigma_mm: f64, sigma_deg: f64) -> Result<(), FitError> {
    for (name, v) in [("sigma_mm", sigma_mm), ("sigma_deg", sigma_deg)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(FitError::Options(format!(
                "--{} must be a positive number, found {v}",
                name.replace('_', "-")
            )));
        }
    }
    Ok(())
}

/// A checked calibration request: the nominal geometry, the probe and the options of `tlpm
/// calibrate`, ready to run on measurements.
pub struct Fit<'a> {
    nominal: &'a Geometry,
    probe: &'a Probe,
    frame_named: bool,
    residual: Option<ResidualKind>,
    frame: FrameMode,
    opts: CalOptions,
}

/// One row's residuals: its number, whether the final fit used it (not an outlier), before
/// and after.
pub type ResidualRow<'a> = (usize, bool, &'a [f64], &'a [f64]);

/// A calibration's result: in the base frame, or with the frames fitted (tracker data).
pub enum Fitted {
    /// Poses in the nominal geometry's world frame: the limbs and offsets alone.
    Base(Box<Calibration>),
    /// Tracker data: the frames (and targets or probe) fitted with the limbs.
    Tracker(Box<TrackerCalibration>),
}

impl<'a> Fit<'a> {
    /// Checks the options: `params` as `--params` (`all`, `geometry`, `offsets`, `frame` or a
    /// key list), the noise figures, at least one iteration, and the probe's targets.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        nominal: &'a Geometry,
        probe: &'a Probe,
        params: &str,
        residual: Option<ResidualKind>,
        frame: FrameMode,
        sigma_mm: f64,
        sigma_deg: f64,
        max_iterations: usize,
    ) -> Result<Fit<'a>, FitError> {
        check_sigmas(sigma_mm, sigma_deg)?;
        probe.check(sigma_mm).map_err(|e| FitError::Options(format!("--targets: {e}")))?;
        let (free, frame_named) = parse_param_set(params)?;
        if max_iterations == 0 {
            return Err(FitError::Options("--max-iterations must be at least 1".into()));
        }
        let opts = CalOptions { free, sigma_mm, sigma_deg, max_iterations, ..CalOptions::default() };
        Ok(Fit { nominal, probe, frame_named, residual, frame, opts })
    }

    /// Calibrates from `meas` (rows numbered as the caller numbers them); `unreadable` are
    /// rows the caller could not read, reported with the fit's own rejections.
    ///
    /// The residual defaults to inverse for poses and forward for targets. Pose data are
    /// taken as tracker data (frames fitted) with [`FrameMode::Fit`], with `frame` among the
    /// parameters, with the forward residual, or, with [`FrameMode::Auto`], when through the
    /// nominal frames the median row's poses need strokes more than 5 mm off its readings.
    pub fn run(&self, meas: &[TrackerMeasurement], unreadable: Vec<Rejected>) -> Result<Fitted, FitError> {
        let residual = match (self.residual, self.probe) {
            (Some(r), _) => r,
            (None, Probe::Targets(_)) => ResidualKind::Forward,
            (None, Probe::Pose) => ResidualKind::Inverse,
        };
        let fit_frames = match (self.probe, self.frame) {
            (Probe::Targets(_), FrameMode::Nominal) => {
                return Err(FitError::Options(
                    "--frame nominal: targets are measured in a tracker's frame, which is always fitted".into(),
                ));
            }
            (Probe::Targets(_), _) | (Probe::Pose, FrameMode::Fit) => true,
            (Probe::Pose, FrameMode::Nominal) => false,
            (Probe::Pose, FrameMode::Auto) => {
                self.frame_named || residual == ResidualKind::Forward || in_another_frame(self.nominal, meas)
            }
        };
        let too_few = |e: CalError, unreadable: Vec<Rejected>| match e {
            CalError::TooFewRows { usable, params, needed, mut rejected } => {
                rejected.extend(unreadable);
                rejected.sort_by_key(|r| r.0);
                FitError::TooFewRows { usable, params, needed, rejected }
            }
            e => FitError::Failed(e),
        };
        if fit_frames {
            let opts = TrackerOptions { cal: self.opts.clone(), residual };
            let mut c =
                calibrate_tracker(self.nominal, self.probe, meas, &opts).map_err(|e| too_few(e, unreadable.clone()))?;
            c.rows_rejected.extend(unreadable);
            c.rows_rejected.sort_by_key(|r| r.0);
            return Ok(Fitted::Tracker(Box::new(c)));
        }
        if self.frame_named {
            return Err(FitError::Options("--params frame fits the frames: not with --frame nominal".into()));
        }
        if residual == ResidualKind::Forward {
            return Err(FitError::Options("--residual forward fits the frames: not with --frame nominal".into()));
        }
        // In the nominal geometry's world frame: the poses into its base frame, then the
        // base-frame calibration.
        let base: Vec<Measurement> = meas
            .iter()
            .map(|m| {
                let pose: [f64; 7] = std::array::from_fn(|k| m.measured.get(k).copied().unwrap_or(f64::NAN));
                Measurement { row: m.row, readings: m.readings, pose: self.nominal.frames().platform_from_world(&pose) }
            })
            .collect();
        let mut c = calibrate(self.nominal, &base, &self.opts).map_err(|e| too_few(e, unreadable.clone()))?;
        c.rows_rejected.extend(unreadable);
        c.rows_rejected.sort_by_key(|r| r.0);
        Ok(Fitted::Base(Box::new(c)))
    }
}

impl Fitted {
    /// The identified geometry (a complete geometry).
    pub fn geometry(&self) -> &Geometry {
        match self {
            Fitted::Base(c) => &c.geometry,
            Fitted::Tracker(c) => &c.geometry,
        }
    }

    /// The residuals' names and each row's `(row, used, before, after)`.
    pub fn residuals(&self) -> (Vec<String>, Vec<ResidualRow<'_>>) {
        match self {
            Fitted::Base(c) => (
                ["l1_mm", "l2_mm", "l3_mm", "phi1_deg", "phi2_deg", "phi3_deg"].map(String::from).to_vec(),
                c.residuals.iter().map(|r| (r.row, r.used, &r.before[..], &r.after[..])).collect(),
            ),
            Fitted::Tracker(c) => (
                c.residual_columns.clone(),
                c.residuals.iter().map(|r| (r.row, r.used, &r.before[..], &r.after[..])).collect(),
            ),
        }
    }

    /// The `--json` report (docs/calibration.md).
    pub fn to_json(&self) -> Value {
        match self {
            Fitted::Base(c) => base_json(c),
            Fitted::Tracker(c) => tracker_json(c),
        }
    }
}

/// `--validate`: `g`'s predictions of `meas` (its frames, and the probe's targets), with the
/// rows the caller could not read; an error when no row could be predicted.
/// The targets are checked as a calibration with noise `sigma_mm` checks them.
pub fn validate_rows(
    g: &Geometry,
    probe: &Probe,
    sigma_mm: f64,
    meas: &[TrackerMeasurement],
    unreadable: Vec<Rejected>,
) -> Result<Validation, FitError> {
    probe.check(sigma_mm).map_err(|e| FitError::Options(format!("--targets: {e}")))?;
    let mut v = validate(g, probe, meas);
    v.rows_rejected.extend(unreadable);
    v.rows_rejected.sort_by_key(|r| r.0);
    if v.rows_used == 0 {
        return Err(FitError::TooFewRows { usable: 0, params: 0, needed: 1, rejected: v.rows_rejected });
    }
    Ok(v)
}

/// The `--validate --json` report of `v`, made with geometry `g`.
pub fn validation_json(g: &Geometry, v: &Validation) -> Value {
    let mut m = Map::new();
    m.insert("rows_used".into(), json!(v.rows_used));
    m.insert("rows_rejected".into(), rejected_json(&v.rows_rejected));
    for (k, x) in &v.figures {
        m.insert(k.clone(), num(*x));
    }
    m.insert("fingerprint".into(), json!(format!("{:016x}", g.fingerprint())));
    Value::Object(m)
}

/// `--params`: the limb parameter set, and whether `frame` was named (the frames and targets
/// are fitted; named alone, nothing else is).
fn parse_param_set(spec: &str) -> Result<(ParamSet, bool), FitError> {
    let items: Vec<&str> = spec.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    let frame = items.contains(&"frame");
    let rest: Vec<&str> = items.into_iter().filter(|s| *s != "frame").collect();
    if frame && rest.is_empty() {
        return Ok(([[false; 9]; 3], true));
    }
    let set =
        tlpm_core::calib::parse_params(&rest.join(",")).map_err(|e| FitError::Options(format!("--params: {e}")))?;
    Ok((set, frame))
}

/// Whether pose data lie in another frame than the nominal geometry's world frame: taken
/// through its frames, the median row's poses would need strokes more than 5 mm away from its
/// readings (or are out of reach). Data in the base frame of a robot off its drawing by
/// millimetres stay well within that; a tracker's frame is almost never within it.
fn in_another_frame(nominal: &Geometry, meas: &[TrackerMeasurement]) -> bool {
    let mut misfit: Vec<f64> = meas
        .iter()
        .map(|m| {
            let pose: [f64; 7] = std::array::from_fn(|k| m.measured.get(k).copied().unwrap_or(f64::NAN));
            let ik = nominal.ik_array(&nominal.frames().platform_from_world(&pose));
            let bad = tlpm_core::Status(tlpm_core::Status::INVALID_INPUT.0 | tlpm_core::Status::UNREACHABLE.0);
            if ik.status.intersects(bad) {
                return f64::INFINITY;
            }
            (0..3).map(|i| (ik.inputs.l[i] - m.readings[i]).abs()).fold(0.0, f64::max)
        })
        .filter(|x| !x.is_nan())
        .collect();
    if misfit.is_empty() {
        return false;
    }
    misfit.sort_by(f64::total_cmp);
    misfit[misfit.len() / 2] > 5.0
}

/// A finite number, or JSON `null`.
pub(super) fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The parameters' part of a report: name → value maps and the fixed names.
struct ParamsJson {
    params: Map<String, Value>,
    std: Map<String, Value>,
    nominal: Map<String, Value>,
    fixed: Vec<String>,
}

fn params_json(params: &[ParamReport]) -> ParamsJson {
    let mut j = ParamsJson { params: Map::new(), std: Map::new(), nominal: Map::new(), fixed: vec![] };
    for p in params {
        j.params.insert(p.name.clone(), num(p.value));
        j.std.insert(p.name.clone(), num(p.std));
        j.nominal.insert(p.name.clone(), num(p.nominal));
        if p.status == ParamStatus::Fixed {
            j.fixed.push(p.name.clone());
        }
    }
    j
}

/// Rows refused, as JSON: `[{row, reason}]`.
fn rejected_json(rows: &[Rejected]) -> Value {
    rows.iter().map(|(row, reason)| json!({"row": row, "reason": reason})).collect()
}

/// A frame as JSON: `{position: [x, y, z], orientation: [qw, qx, qy, qz]}`.
fn frame_json(f: &[f64; 7]) -> Value {
    json!({"position": [num(f[0]), num(f[1]), num(f[2])], "orientation": [num(f[3]), num(f[4]), num(f[5]), num(f[6])]})
}

/// Standard deviations of a frame: `{position_mm: [..], orientation_deg: [..]}`.
fn std_json(s: &[f64; 6]) -> Value {
    json!({"position_mm": [num(s[0]), num(s[1]), num(s[2])], "orientation_deg": [num(s[3]), num(s[4]), num(s[5])]})
}

/// The name of a residual kind, as `--residual` takes it.
pub fn residual_name(r: ResidualKind) -> &'static str {
    match r {
        ResidualKind::Inverse => "inverse",
        ResidualKind::Forward => "forward",
    }
}

fn figures_json(f: &[(String, f64)]) -> Value {
    Value::Object(f.iter().map(|(k, v)| (k.clone(), num(*v))).collect())
}

/// What every calibration report holds, whatever the data: the parameters, the fit's
/// figures, the rows and the identified geometry.
struct Summary<'a> {
    params: &'a [ParamReport],
    iterations: usize,
    singular_values: &'a [f64],
    condition: f64,
    unidentifiable: &'a [String],
    combinations: &'a [String],
    outliers: &'a [usize],
    rows_used: usize,
    rows_rejected: &'a [Rejected],
    sigma_ratio: f64,
    geometry: &'a Geometry,
}

impl Summary<'_> {
    /// The report: the shared fields, then `specific` (the residuals' figures, the frame, the
    /// targets: what differs between the base-frame and the tracker calibrations).
    fn json(&self, specific: Value) -> Value {
        let ParamsJson { params, std, nominal, fixed } = params_json(self.params);
        let mut m = match json!({
            "params": params,
            "std": std,
            "nominal": nominal,
            "iterations": self.iterations,
            "singular_values": self.singular_values.iter().map(|&s| num(s)).collect::<Vec<_>>(),
            "condition": num(self.condition),
            "unidentifiable": self.unidentifiable,
            "combinations": self.combinations,
            "fixed": fixed,
            "outliers": self.outliers,
            "rows_used": self.rows_used,
            "rows_rejected": rejected_json(self.rows_rejected),
            "sigma_ratio": num(self.sigma_ratio),
            "fingerprint": format!("{:016x}", self.geometry.fingerprint()),
        }) {
            Value::Object(m) => m,
            _ => unreachable!("a JSON object literal"),
        };
        if let Value::Object(extra) = specific {
            m.extend(extra);
        }
        Value::Object(m)
    }
}

/// The [`Summary`] of a calibration result (`Calibration` and `TrackerCalibration` name these
/// fields alike).
macro_rules! summary {
    ($c:expr) => {
        Summary {
            params: &$c.params,
            iterations: $c.iterations,
            singular_values: &$c.singular_values,
            condition: $c.condition,
            unidentifiable: &$c.unidentifiable,
            combinations: &$c.combinations,
            outliers: &$c.outliers,
            rows_used: $c.rows_used,
            rows_rejected: &$c.rows_rejected,
            sigma_ratio: $c.sigma_ratio,
            geometry: &$c.geometry,
        }
    };
}

/// The report of a base-frame calibration.
fn base_json(c: &Calibration) -> Value {
    let rms = |r: &tlpm_core::calib::Rms| json!({"l_mm": num(r.l_mm), "phi_deg": num(r.phi_deg)});
    let frames = &c.geometry.params().frames;
    summary!(c).json(json!({
        "rms_before": rms(&c.rms_before),
        "rms_after": rms(&c.rms_after),
        "residual": "inverse",
        "frame": {
            "fitted": false,
            "base_in_world": frame_json(&frames.base_in_world),
            "base_in_world_std": Value::Null,
            "tool": frame_json(&frames.tool),
            "tool_std": Value::Null,
        },
        "targets": Vec::<Value>::new(),
    }))
}

/// The report of a tracker calibration.
fn tracker_json(c: &TrackerCalibration) -> Value {
    let (tool, tool_std) = match &c.frame.tool {
        Some((t, s)) => (frame_json(t), std_json(s)),
        None => (frame_json(&c.geometry.params().frames.tool), Value::Null),
    };
    summary!(c).json(json!({
        "residual": residual_name(c.residual),
        "rms_before": figures_json(&c.rms_before),
        "rms_after": figures_json(&c.rms_after),
        "convention": c.convention,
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
    }))
}
