//! What a geometry predicts a tracker will measure: simulated tracker data for a robot of
//! known geometry ([`simulate_tracker`]), and the validation of a calibrated geometry on
//! measurements it was not fitted to ([`validate`]).

use super::register::kabsch;
use super::rot::{angle, apply, apply_t, quat_matrix, tmul};
use super::{Figures, Probe, TrackerMeasurement, dist, rigid_of};
use crate::geometry::Geometry;
use crate::pose::QUAT_NORM_TOL;
use crate::sample::SplitMix;
use crate::status::Status;
use crate::{Inputs, Pose, TrackParams};

/// The measurements a tracker would take of a robot of geometry `truth` at the platform poses
/// `poses` (base frame): the exact readings (IK), and, in the tracker's frame (`truth`'s
/// `base_in_world`), the probe's pose (`truth`'s `tool`) with normal noise of `noise_mm` per
/// axis and `noise_deg` about each axis, or each target of `probe` (their true positions) with
/// `noise_mm` per coordinate. Poses the robot does not reach cleanly are skipped; rows are
/// numbered from 1 in pose order.
pub fn simulate_tracker(
    truth: &Geometry,
    probe: &Probe,
    poses: &[Pose],
    noise_mm: f64,
    noise_deg: f64,
    seed: u64,
) -> Vec<TrackerMeasurement> {
    use nalgebra::{UnitQuaternion, Vector3};
    let mut rng = SplitMix(seed);
    let w = rigid_of(&truth.params().frames.base_in_world);
    let mut out = Vec::with_capacity(poses.len());
    for (k, p) in poses.iter().enumerate() {
        let ik = truth.ik(p);
        if !ik.status.is_ok() {
            continue;
        }
        let measured = match probe {
            Probe::Pose => {
                let world = truth.frames().world_tcp_pose(p);
                let dp = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise_mm;
                let dr = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise_deg.to_radians();
                Pose::new(world.position + dp, UnitQuaternion::from_scaled_axis(dr) * world.orientation)
                    .to_array()
                    .to_vec()
            }
            Probe::Targets(t) => {
                let a = p.to_array();
                let r = quat_matrix([a[3], a[4], a[5], a[6]]);
                t.iter()
                    .flat_map(|t| {
                        let q = apply(&r, t.position);
                        let x = apply(&w.r, [q[0] + a[0], q[1] + a[1], q[2] + a[2]]);
                        [x[0] + w.t[0], x[1] + w.t[1], x[2] + w.t[2]]
                    })
                    .collect::<Vec<f64>>()
                    .into_iter()
                    .map(|v| v + rng.normal() * noise_mm)
                    .collect()
            }
        };
        out.push(TrackerMeasurement { row: k + 1, readings: ik.inputs.to_array(), measured });
    }
    out
}

/// The result of [`validate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Validation {
    /// RMS and worst errors: `rms_target_mm`, `worst_target_mm` (targets: the distance between
    /// predicted and measured position), or `rms_position_mm`, `worst_position_mm`,
    /// `rms_orientation_deg`, `worst_orientation_deg` (forward) and `rms_stroke_mm`,
    /// `worst_stroke_mm`, `rms_rotary_deg`, `worst_rotary_deg` (inverse: readings predicted
    /// from the measured pose) for a probe.
    pub figures: Figures,
    /// Rows predicted.
    pub rows_used: usize,
    /// Rows that could not be, with the reason.
    pub rows_rejected: Vec<(usize, String)>,
    /// Names of the per-row values (mm, deg).
    pub columns: Vec<String>,
    /// Each predicted row's errors.
    pub rows: Vec<(usize, Vec<f64>)>,
}

/// Predicts each row's measured quantity from its readings with geometry `g` (its frames
/// included; for targets, their positions in `probe`) and reports the errors. Fits nothing.
pub fn validate(g: &Geometry, probe: &Probe, meas: &[TrackerMeasurement]) -> Validation {
    let w = rigid_of(&g.params().frames.base_in_world);
    let columns: Vec<String> = match probe {
        Probe::Pose => [
            "position_mm",
            "orientation_deg",
            "dx_mm",
            "dy_mm",
            "dz_mm",
            "l1_mm",
            "l2_mm",
            "l3_mm",
            "phi1_deg",
            "phi2_deg",
            "phi3_deg",
        ]
        .map(String::from)
        .to_vec(),
        Probe::Targets(t) => {
            t.iter().flat_map(|t| ["mm", "dx_mm", "dy_mm", "dz_mm"].map(|c| format!("{}_{c}", t.name))).collect()
        }
    };
    let tp = TrackParams { iterations: 40, max_rotation: 1.5, ..TrackParams::default() };
    let (mut rows, mut rejected) = (Vec::new(), Vec::new());
    for m in meas {
        let row = (|| -> Result<Vec<f64>, String> {
            if m.measured.len() != probe.columns().len() {
                return Err(format!("{} measured values, {} expected", m.measured.len(), probe.columns().len()));
            }
            if !m.readings.iter().chain(&m.measured).all(|x| x.is_finite()) {
                return Err("a value is not a finite number".into());
            }
            let inputs = Inputs::from_array(m.readings);
            match probe {
                Probe::Pose => {
                    let v: [f64; 7] = std::array::from_fn(|k| m.measured[k]);
                    let qn = v[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
                    if (qn - 1.0).abs() > QUAT_NORM_TOL {
                        return Err(format!("the quaternion's norm is {qn}, not 1"));
                    }
                    let platform = g.frames().platform_from_world(&v);
                    let hint = Pose::from_array(platform).ok_or("not a pose")?;
                    let (pose, status) = g.fk_track(&inputs, &hint, &tp);
                    let pose = pose.filter(|_| !status.intersects(Status::NOT_CONVERGED)).ok_or_else(|| {
                        format!("the readings have no forward solution near the measured pose ({status})")
                    })?;
                    let pred = g.frames().world_from_platform(&pose.to_array());
                    let dp = [pred[0] - v[0], pred[1] - v[1], pred[2] - v[2]];
                    let rm = quat_matrix([v[3] / qn, v[4] / qn, v[5] / qn, v[6] / qn]);
                    let rp = quat_matrix([pred[3], pred[4], pred[5], pred[6]]);
                    let ang = angle(&tmul(&rm, &rp)).to_degrees();
                    let ik = g.ik_array(&platform);
                    let mut out = vec![dist([pred[0], pred[1], pred[2]], [v[0], v[1], v[2]]), ang];
                    out.extend(dp);
                    if ik.status.intersects(Status(Status::INVALID_INPUT.0 | Status::UNREACHABLE.0)) {
                        out.extend([f64::NAN; 6]);
                    } else {
                        let r = ik.inputs.to_array();
                        out.extend((0..3).map(|i| r[i] - m.readings[i]));
                        out.extend((3..6).map(|i| crate::math::wrap_angle(r[i] - m.readings[i]).to_degrees()));
                    }
                    Ok(out)
                }
                Probe::Targets(t) => {
                    // The hint: the targets' rigid fit when there are three, else home.
                    let local: Vec<[f64; 3]> = (0..t.len())
                        .map(|j| {
                            let d = [
                                m.measured[3 * j] - w.t[0],
                                m.measured[3 * j + 1] - w.t[1],
                                m.measured[3 * j + 2] - w.t[2],
                            ];
                            apply_t(&w.r, d)
                        })
                        .collect();
                    let drawn: Vec<[f64; 3]> = t.iter().map(|t| t.position).collect();
                    let hint = match kabsch(&drawn, &local) {
                        Ok(f) => {
                            let q = super::rot::matrix_quat(&f.r);
                            Pose::from_array([f.t[0], f.t[1], f.t[2], q[0], q[1], q[2], q[3]])
                                .unwrap_or_else(Pose::home)
                        }
                        Err(_) => Pose::home(),
                    };
                    let (pose, status) = g.fk_track(&inputs, &hint, &tp);
                    let pose = pose
                        .filter(|_| !status.intersects(Status::NOT_CONVERGED))
                        .ok_or_else(|| format!("the readings have no forward solution ({status})"))?;
                    let a = pose.to_array();
                    let r = quat_matrix([a[3], a[4], a[5], a[6]]);
                    let mut out = Vec::new();
                    for (j, tj) in t.iter().enumerate() {
                        let q = apply(&r, tj.position);
                        let x = apply(&w.r, [q[0] + a[0], q[1] + a[1], q[2] + a[2]]);
                        let pred = [x[0] + w.t[0], x[1] + w.t[1], x[2] + w.t[2]];
                        let meas = [m.measured[3 * j], m.measured[3 * j + 1], m.measured[3 * j + 2]];
                        out.push(dist(pred, meas));
                        out.extend((0..3).map(|k| pred[k] - meas[k]));
                    }
                    Ok(out)
                }
            }
        })();
        match row {
            Ok(v) => rows.push((m.row, v)),
            Err(e) => rejected.push((m.row, e)),
        }
    }
    let stat = |cols: &[usize]| {
        let v: Vec<f64> = rows.iter().flat_map(|(_, r)| cols.iter().map(|&c| r[c])).filter(|x| x.is_finite()).collect();
        let n = v.len().max(1) as f64;
        ((v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(), v.iter().fold(0.0f64, |a, x| a.max(x.abs())))
    };
    let mut figures = Figures::new();
    let mut push = |name: &str, cols: &[usize]| {
        let (rms, worst) = stat(cols);
        figures.push((format!("rms_{name}"), rms));
        figures.push((format!("worst_{name}"), worst));
    };
    match probe {
        Probe::Pose => {
            push("position_mm", &[0]);
            push("orientation_deg", &[1]);
            push("stroke_mm", &[5, 6, 7]);
            push("rotary_deg", &[8, 9, 10]);
        }
        Probe::Targets(t) => {
            let cols: Vec<usize> = (0..t.len()).map(|j| 4 * j).collect();
            push("target_mm", &cols);
        }
    }
    Validation { figures, rows_used: rows.len(), rows_rejected: rejected, columns, rows }
}
