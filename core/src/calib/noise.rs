//! How noisy each residual is: robust scales of the prismatic residuals, and for the rotary
//! ones their own sensitivity to pose-measurement error at each pose; the outlier test and the
//! robust pass's weights measure residuals in these units.

use super::model::{LIMB_PARAMS, LimbModel};
use super::{CalOptions, Row};
use rayon::prelude::*;

/// Robust scale of a sample: 1.4826 × the median absolute value (NaN when empty).
fn robust_scale(v: &[f64]) -> f64 {
    1.4826 * median(v.iter().map(|x| x.abs()).collect())
}

/// `|∂φ_i/∂p|²` (rad²/mm²) and `|∂φ_i/∂θ|²` of every row and limb: how strongly a pose
/// measurement error moves each rotary reading (central differences in the pose).
pub(super) fn phi_sensitivity(rows: &[Row], xs: &[[f64; LIMB_PARAMS]; 3], modes: [f64; 3]) -> Vec<[[f64; 2]; 3]> {
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    let models: [LimbModel<f64>; 3] = std::array::from_fn(|i| LimbModel::new(&xs[i], modes[i]));
    rows.par_iter()
        .map(|r| {
            let q = UnitQuaternion::new_unchecked(Quaternion::new(r.pose[3], r.pose[4], r.pose[5], r.pose[6]));
            let shifted = |k: usize, h: f64| {
                let mut p = r.pose;
                if k < 3 {
                    p[k] += h;
                } else {
                    let mut axis = Vector3::zeros();
                    axis[k - 3] = h;
                    let n = UnitQuaternion::from_scaled_axis(axis) * q;
                    p[3..].copy_from_slice(&[n.w, n.i, n.j, n.k]);
                }
                p
            };
            std::array::from_fn(|i| {
                let mut g = [0.0; 2];
                for k in 0..6 {
                    let h = if k < 3 { 1e-3 } else { 1e-6 };
                    let a = models[i].readings(&shifted(k, h)).1;
                    let b = models[i].readings(&shifted(k, -h)).1;
                    g[k / 3] += ((a - b) / (2.0 * h)).powi(2);
                }
                g
            })
        })
        .collect()
}

/// Median of a sample (NaN when empty).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Median of `|N(0, 1)|`.
const HALF_NORMAL_MEDIAN: f64 = 0.674_489_750_196_081_7;

/// Every residual in robust standard deviations, with the noise that pose measurement errors
/// make: a prismatic reading moves 1:1 with the position error along the limb, so each limb's
/// `σ_l` is 1.4826 × the MAD of its prismatic residuals, and the position noise `σ_p` their
/// mean; a rotary reading's noise varies from pose to pose, `√(|∂φ/∂p|² σ_p² + |∂φ/∂θ|² τ²)`,
/// with the orientation noise `τ` of each limb chosen so that the normalised residuals have
/// the median of a standard normal. Scales are floored at a thousandth of the stated noise
/// (exact data).
pub(super) fn normalised_residuals(res: &[[f64; 6]], sens: &[[[f64; 2]; 3]], opts: &CalOptions) -> Vec<f64> {
    let floor_l = 1e-3 * opts.sigma_mm;
    let floor_p = 1e-3 * opts.sigma_deg.to_radians();
    let sl: [f64; 3] = std::array::from_fn(|i| {
        let v: Vec<f64> = res.iter().map(|r| r[i]).collect();
        robust_scale(&v).max(floor_l)
    });
    let sp = (sl[0] + sl[1] + sl[2]) / 3.0;
    let mut z = vec![[0.0f64; 6]; res.len()];
    for (zk, r) in z.iter_mut().zip(res) {
        for i in 0..3 {
            zk[i] = r[i] / sl[i];
        }
    }
    for i in 0..3 {
        let scale = |tau: f64, k: usize| (sens[k][i][0] * sp * sp + sens[k][i][1] * tau * tau).sqrt().max(floor_p);
        let med = |tau: f64| median((0..res.len()).map(|k| res[k][3 + i].abs() / scale(tau, k)).collect());
        let m0 = med(0.0);
        let (tau, extra) = if !(m0 > HALF_NORMAL_MEDIAN) {
            (0.0, if m0 > 0.0 { HALF_NORMAL_MEDIAN / m0 } else { 1.0 })
        } else {
            let mut hi = 1e-6;
            while med(hi) > HALF_NORMAL_MEDIAN && hi < 1.0 {
                hi *= 4.0;
            }
            let mut lo = 0.0;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if med(mid) > HALF_NORMAL_MEDIAN { lo = mid } else { hi = mid }
            }
            (hi, 1.0)
        };
        for (k, zk) in z.iter_mut().enumerate() {
            zk[3 + i] = res[k][3 + i] / (scale(tau, k) * extra);
        }
    }
    z.iter()
        .map(|zk| {
            let e = zk.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            if e.is_finite() { e } else { f64::INFINITY }
        })
        .collect()
}
