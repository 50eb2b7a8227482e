//! Measurement planning: poses in the usable workspace chosen so that calibration determines
//! the parameters well (D-optimal: the largest `det(JᵀJ)` of the column-scaled Jacobian), by
//! greedy selection from random usable candidates.

use super::model::{LIMB_PARAMS, limb_params, limb_readings_grad};
use crate::sample::SplitMix;
use crate::workspace::bounding_box;
use crate::{Geometry, Pose};
use nalgebra::{SMatrix, UnitQuaternion, Vector3};

type M9 = SMatrix<f64, LIMB_PARAMS, LIMB_PARAMS>;
type J2 = SMatrix<f64, 2, LIMB_PARAMS>;

/// A measurement plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The poses to measure, `[x, y, z, qw, qx, qy, qz]`.
    pub poses: Vec<[f64; 7]>,
    /// Observability index of the plan: `det(JᵀJ)^(1/27) / N` of the column-scaled
    /// Jacobian of all 27 parameters (larger is better; comparable across plans of one
    /// geometry).
    pub index: f64,
    /// The same index for the first `N` of the random candidates.
    pub random_index: f64,
    /// Usable candidates the plan was chosen from.
    pub candidates: usize,
}

/// Whether a pose is in the usable workspace (the criteria of `workspace`): IK without a flag,
/// condition numbers of `J_dir` and of the orientation block at most 100, no interference.
pub fn usable(g: &Geometry, pose: &Pose) -> bool {
    let ik = g.ik(pose);
    if !ik.status.is_ok() || !g.above_base(&pose.position) {
        return false;
    }
    let j = g.jacobian(pose);
    let c = g.check(pose);
    j.status.is_ok() && j.cond_jdir <= 100.0 && j.cond_orient <= 100.0 && c.angle_ok && c.distance_ok
}

/// `count` random usable poses: positions uniform in the reachable set's bounding box,
/// rotations of up to `tilt` rad about random axes. Gives up after `100 × count` draws.
pub fn random_usable_poses(g: &Geometry, count: usize, tilt: f64, seed: u64) -> Vec<Pose> {
    let bb = bounding_box(g);
    let mut rng = SplitMix(seed);
    let mut out = Vec::with_capacity(count);
    for _ in 0..count.saturating_mul(100) {
        if out.len() == count {
            break;
        }
        let p = Vector3::new(
            rng.uniform(bb[0][0], bb[0][1]),
            rng.uniform(bb[1][0], bb[1][1]),
            rng.uniform(bb[2][0], bb[2][1]),
        );
        let axis = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        let angle = rng.uniform(0.0, tilt);
        let pose = Pose::new(p, UnitQuaternion::from_scaled_axis(axis.normalize() * angle));
        if usable(g, &pose) {
            out.push(pose);
        }
    }
    out
}

/// The 2 × 9 Jacobian of limb `i`'s readings at a pose.
fn limb_jacobian(x: &[f64; LIMB_PARAMS], pose: &[f64; 7], sigma: f64) -> J2 {
    let (l, phi) = limb_readings_grad(x, pose, sigma);
    J2::from_fn(|r, c| if r == 0 { l.d[c] } else { phi.d[c] })
}

/// `log det` of the three limbs' information matrices together.
fn log_det(m: &[M9; 3]) -> f64 {
    m.iter().map(|mi| mi.determinant().max(1e-300).ln()).sum()
}

/// Chooses `n` poses from `candidates` random usable ones (at least `n`) by greedy
/// D-optimal selection. `sigma_ratio` weighs a rotary reading (rad) against a prismatic one
/// (mm) as the calibration will (`σ_mm / σ_rad`).
///
/// ```
/// let g = tlpm_core::Geometry::default();
/// let plan = tlpm_core::calib::plan::plan(&g, 30, 600, 0.01 / 0.005f64.to_radians(), 7);
/// assert_eq!(plan.poses.len(), 30);
/// assert!(plan.index > plan.random_index);
/// ```
pub fn plan(g: &Geometry, n: usize, candidates: usize, sigma_ratio: f64, seed: u64) -> Plan {
    let cands = random_usable_poses(g, candidates.max(n), 0.5, seed);
    let modes = g.params().modes.map(|m| m as f64);
    let xs: [[f64; LIMB_PARAMS]; 3] = std::array::from_fn(|i| limb_params(g, i));
    let weigh = |mut j: J2| {
        for c in 0..LIMB_PARAMS {
            j[(1, c)] *= sigma_ratio;
        }
        j
    };
    let jacs: Vec<[J2; 3]> = cands
        .iter()
        .map(|p| {
            let a = p.to_array();
            std::array::from_fn(|i| weigh(limb_jacobian(&xs[i], &a, modes[i])))
        })
        .collect();
    // Column scales from all candidates, so that the index does not depend on units.
    let scale: [[f64; LIMB_PARAMS]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|c| {
            let s: f64 = jacs.iter().map(|j| j[i][(0, c)].powi(2) + j[i][(1, c)].powi(2)).sum::<f64>();
            let s = (s / jacs.len().max(1) as f64).sqrt();
            if s > 0.0 { 1.0 / s } else { 1.0 }
        })
    });
    let jacs: Vec<[J2; 3]> =
        jacs.into_iter().map(|j| std::array::from_fn(|i| J2::from_fn(|r, c| j[i][(r, c)] * scale[i][c]))).collect();
    let info = |picked: &[usize]| -> [M9; 3] {
        std::array::from_fn(|i| picked.iter().fold(M9::zeros(), |m, &k| m + jacs[k][i].transpose() * jacs[k][i]))
    };
    let index = |m: &[M9; 3], count: usize| (log_det(m) / (3 * LIMB_PARAMS) as f64).exp() / count.max(1) as f64;
    let n = n.min(jacs.len());
    let random: Vec<usize> = (0..n).collect();
    let random_index = index(&info(&random), n);

    // Greedy: start from a small ridge, add the candidate with the largest gain
    // Σ_i log det(I + J_i M_i⁻¹ J_iᵀ) each time.
    let mut m: [M9; 3] = [M9::identity() * 1e-6; 3];
    let mut taken = vec![false; jacs.len()];
    let mut picked = Vec::with_capacity(n);
    for _ in 0..n {
        let inv: [M9; 3] = std::array::from_fn(|i| m[i].try_inverse().unwrap_or_else(M9::identity));
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for (k, j) in jacs.iter().enumerate() {
            if taken[k] {
                continue;
            }
            let gain: f64 = (0..3)
                .map(|i| {
                    let s = SMatrix::<f64, 2, 2>::identity() + j[i] * inv[i] * j[i].transpose();
                    s.determinant().max(1e-300).ln()
                })
                .sum();
            if gain > best.0 {
                best = (gain, k);
            }
        }
        let k = best.1;
        taken[k] = true;
        picked.push(k);
        for (i, mi) in m.iter_mut().enumerate() {
            *mi += jacs[k][i].transpose() * jacs[k][i];
        }
    }
    Plan {
        poses: picked.iter().map(|&k| cands[k].to_array()).collect(),
        index: index(&info(&picked), n),
        random_index,
        candidates: cands.len(),
    }
}

/// Chooses `n` poses for measuring `targets` (their positions on the platform, mm) with a
/// tracker: greedy D-optimal on the information about the 27 limb parameters that the
/// targets' positions carry (forward sense: `∂y/∂θ = ∂y/∂P · dP/dθ`, the platform pose moving
/// with the parameters at fixed readings). The frames and the targets' own positions are
/// left out of the criterion: every plan determines them far better than the limbs.
///
/// ```
/// let g = tlpm_core::Geometry::default();
/// let plan = tlpm_core::calib::plan::plan_targets(&g, 30, 600, &[[80.0, 0.0, 25.0], [-40.0, 69.3, 25.0]], 7);
/// assert_eq!(plan.poses.len(), 30);
/// assert!(plan.index > plan.random_index);
/// ```
pub fn plan_targets(g: &Geometry, n: usize, candidates: usize, targets: &[[f64; 3]], seed: u64) -> Plan {
    use super::tracker::{PlatformPose, pose_sensitivity};
    use rayon::prelude::*;
    type M27 = SMatrix<f64, 27, 27>;
    type J9 = SMatrix<f64, 9, 27>;
    let cands = random_usable_poses(g, candidates.max(n), 0.5, seed);
    let modes = g.params().modes.map(|m| m as f64);
    let x: Vec<f64> = (0..3).flat_map(|i| limb_params(g, i)).collect();
    // Each candidate's rows: 3 per target (unused rows zero).
    let jacs: Vec<(usize, J9)> = cands
        .par_iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let a = p.to_array();
            let r = super::tracker::rot::quat_matrix([a[3], a[4], a[5], a[6]]);
            let jp = pose_sensitivity(&x, modes, &PlatformPose { p: [a[0], a[1], a[2]], r })?;
            let mut j = J9::zeros();
            for (t, tp) in targets.iter().take(3).enumerate() {
                let u = super::tracker::rot::apply(&r, *tp);
                // ∂y/∂(dp, dω) = [I, -[u]×].
                let d: [[f64; 6]; 3] = [
                    [1.0, 0.0, 0.0, 0.0, u[2], -u[1]],
                    [0.0, 1.0, 0.0, -u[2], 0.0, u[0]],
                    [0.0, 0.0, 1.0, u[1], -u[0], 0.0],
                ];
                for (row, dr) in d.iter().enumerate() {
                    for c in 0..27 {
                        j[(3 * t + row, c)] = (0..6).map(|m| dr[m] * jp[(m, c)]).sum();
                    }
                }
            }
            Some((k, j))
        })
        .collect();
    let scale: Vec<f64> = (0..27)
        .map(|c| {
            let s: f64 = jacs.iter().map(|(_, j)| j.column(c).norm_squared()).sum::<f64>();
            let s = (s / jacs.len().max(1) as f64).sqrt();
            if s > 0.0 { 1.0 / s } else { 1.0 }
        })
        .collect();
    let jacs: Vec<(usize, J9)> = jacs.into_iter().map(|(k, j)| (k, J9::from_fn(|r, c| j[(r, c)] * scale[c]))).collect();
    let info = |picked: &[usize]| picked.iter().fold(M27::zeros(), |m, &k| m + jacs[k].1.transpose() * jacs[k].1);
    let index = |m: &M27, count: usize| (m.determinant().max(1e-300).ln() / 27.0).exp() / count.max(1) as f64;
    let n = n.min(jacs.len());
    let random: Vec<usize> = (0..n).collect();
    let random_index = index(&info(&random), n);
    let mut m = M27::identity() * 1e-6;
    let mut taken = vec![false; jacs.len()];
    let mut picked = Vec::with_capacity(n);
    for _ in 0..n {
        let inv = m.try_inverse().unwrap_or_else(M27::identity);
        let best = jacs
            .par_iter()
            .enumerate()
            .filter(|(k, _)| !taken[*k])
            .map(|(k, (_, j))| {
                let s = SMatrix::<f64, 9, 9>::identity() + j * inv * j.transpose();
                (s.determinant().max(1e-300).ln(), k)
            })
            .reduce(
                || (f64::NEG_INFINITY, usize::MAX),
                |a, b| if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) { b } else { a },
            );
        let k = best.1;
        if k == usize::MAX {
            break;
        }
        taken[k] = true;
        picked.push(k);
        m += jacs[k].1.transpose() * jacs[k].1;
    }
    Plan {
        poses: picked.iter().map(|&k| cands[jacs[k].0].to_array()).collect(),
        index: index(&info(&picked), picked.len()),
        random_index,
        candidates: cands.len(),
    }
}
