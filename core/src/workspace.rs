//! Workspace sampling (model.md §8): reachable and usable position workspace on a grid.
//!
//! Reachable: every `l_i ∈ [l_min, l_max]` on the up branch (`z > -h`). Usable, for a stated
//! orientation: reachable, orientation reachable by every limb, rotary inputs within range,
//! `κ(J_dir)` and `κ(orientation block)` at most `kappa_max`, and no interference. The grid is
//! evaluated slice by slice through the batch kernels ([`crate::batch`]).

use crate::batch;
use crate::geometry::Geometry;
use crate::status::Status;
use faer::{MatMut, MatRef};
use nalgebra::UnitQuaternion;

/// What to sample.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspaceParams {
    /// Grid points per axis over the bounding box of the reachable set.
    pub resolution: usize,
    /// Platform orientation for the usable workspace.
    pub orientation: UnitQuaternion<f64>,
    /// Largest condition number of `J_dir` and of the orientation block that counts as usable.
    pub kappa_max: f64,
}

impl Default for WorkspaceParams {
    fn default() -> Self {
        WorkspaceParams { resolution: 60, orientation: UnitQuaternion::identity(), kappa_max: 100.0 }
    }
}

/// Volumes, bounds and what each criterion removed.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspaceReport {
    /// Reachable volume in m³.
    pub reachable_volume_m3: f64,
    /// Usable volume in m³.
    pub usable_volume_m3: f64,
    /// Bounds `[[x_min, x_max], [y_min, y_max], [z_min, z_max]]` of the reachable points (mm).
    pub reachable_bounds_mm: [[f64; 2]; 3],
    /// Bounds of the usable points (NaN when there are none).
    pub usable_bounds_mm: [[f64; 2]; 3],
    /// Global conditioning index: mean of `1/κ(J_dir)` over the usable points.
    pub gci: f64,
    /// Grid points evaluated.
    pub points: usize,
    /// Reachable grid points.
    pub reachable_points: usize,
    /// Usable grid points.
    pub usable_points: usize,
    /// Reachable points removed by each criterion (a point can fail several):
    /// orientation unreachable, rotary range, conditioning, interference.
    pub removed_unreachable: usize,
    /// Reachable points whose rotary inputs are out of range.
    pub removed_angle_range: usize,
    /// Reachable points whose conditioning exceeds `kappa_max` (or singular).
    pub removed_conditioning: usize,
    /// Reachable points with interference.
    pub removed_interference: usize,
    /// Volume of one grid cell in mm³.
    pub cell_volume_mm3: f64,
}

/// The axis-aligned box that holds the reachable set: the intersection of the three balls
/// `|p - q_i| ≤ l_i0 + l_max`, and `z ≥ -h`.
pub fn bounding_box(g: &Geometry) -> [[f64; 2]; 3] {
    let q = g.base_points();
    let rmax = g.l0().map(|l0| l0 + g.params().l_max);
    let mut b = [[f64::NEG_INFINITY, f64::INFINITY]; 3];
    for i in 0..3 {
        for k in 0..3 {
            b[k][0] = b[k][0].max(q[i][k] - rmax[i]);
            b[k][1] = b[k][1].min(q[i][k] + rmax[i]);
        }
    }
    b[2][0] = b[2][0].max(-g.params().h);
    b
}

/// Samples the workspace on a `resolution³` grid of cell centres over [`bounding_box`].
///
/// ```
/// use tlpm_core::{Geometry, workspace::{sample, WorkspaceParams}};
/// let r = sample(&Geometry::default(), &WorkspaceParams { resolution: 20, ..Default::default() });
/// assert!(r.reachable_volume_m3 > 0.0 && r.usable_volume_m3 <= r.reachable_volume_m3);
/// ```
pub fn sample(g: &Geometry, params: &WorkspaceParams) -> WorkspaceReport {
    let n = params.resolution.max(1);
    let bb = bounding_box(g);
    let step = [0, 1, 2].map(|k| (bb[k][1] - bb[k][0]) / n as f64);
    let gp = g.params();
    let q = params.orientation.quaternion();
    let slice = n * n;
    let mut poses = vec![0.0; 7 * slice];
    let mut ik_out = vec![0.0; 6 * slice];
    let mut jac_out = vec![0.0; batch::JACOBIAN_COLS * slice];
    let mut chk_out = vec![0.0; batch::CHECK_COLS * slice];
    let mut st_ik = vec![0u32; slice];
    let mut st_jac = vec![0u32; slice];
    let mut st_chk = vec![0u32; slice];
    let mut rep = WorkspaceReport {
        reachable_volume_m3: 0.0,
        usable_volume_m3: 0.0,
        reachable_bounds_mm: [[f64::INFINITY, f64::NEG_INFINITY]; 3],
        usable_bounds_mm: [[f64::INFINITY, f64::NEG_INFINITY]; 3],
        gci: 0.0,
        points: n * n * n,
        reachable_points: 0,
        usable_points: 0,
        removed_unreachable: 0,
        removed_angle_range: 0,
        removed_conditioning: 0,
        removed_interference: 0,
        cell_volume_mm3: step[0] * step[1] * step[2],
    };
    let mut inv_kappa_sum = 0.0;
    for iz in 0..n {
        let z = bb[2][0] + (iz as f64 + 0.5) * step[2];
        for iy in 0..n {
            for ix in 0..n {
                let r = iy * n + ix;
                let x = [
                    bb[0][0] + (ix as f64 + 0.5) * step[0],
                    bb[1][0] + (iy as f64 + 0.5) * step[1],
                    z,
                    q.w,
                    q.i,
                    q.j,
                    q.k,
                ];
                for (k, v) in x.into_iter().enumerate() {
                    poses[k * slice + r] = v;
                }
            }
        }
        let pm = MatRef::from_column_major_slice(&poses, slice, 7);
        batch::ik(g, pm, MatMut::from_column_major_slice_mut(&mut ik_out, slice, 6), &mut st_ik).expect("shapes");
        batch::jacobian(
            g,
            pm,
            MatMut::from_column_major_slice_mut(&mut jac_out, slice, batch::JACOBIAN_COLS),
            &mut st_jac,
        )
        .expect("shapes");
        batch::check(g, pm, MatMut::from_column_major_slice_mut(&mut chk_out, slice, batch::CHECK_COLS), &mut st_chk)
            .expect("shapes");
        for r in 0..slice {
            let l = [ik_out[r], ik_out[slice + r], ik_out[2 * slice + r]];
            let reachable = z > -gp.h && l.iter().all(|&li| li >= gp.l_min && li <= gp.l_max);
            if !reachable {
                continue;
            }
            let p = [poses[r], poses[slice + r], z];
            rep.reachable_points += 1;
            for k in 0..3 {
                rep.reachable_bounds_mm[k][0] = rep.reachable_bounds_mm[k][0].min(p[k]);
                rep.reachable_bounds_mm[k][1] = rep.reachable_bounds_mm[k][1].max(p[k]);
            }
            let st = Status(st_ik[r]);
            let unreachable = st.contains(Status::UNREACHABLE);
            let angle = st.contains(Status::ANGLE_OUT_OF_RANGE);
            let kj = jac_out[39 * slice + r];
            let ko = jac_out[40 * slice + r];
            let cond_bad = !(kj <= params.kappa_max && ko <= params.kappa_max);
            let interf = Status(st_chk[r]).contains(Status::INTERFERENCE);
            rep.removed_unreachable += unreachable as usize;
            rep.removed_angle_range += angle as usize;
            rep.removed_conditioning += cond_bad as usize;
            rep.removed_interference += interf as usize;
            if !(unreachable || angle || cond_bad || interf) {
                rep.usable_points += 1;
                inv_kappa_sum += 1.0 / kj;
                for k in 0..3 {
                    rep.usable_bounds_mm[k][0] = rep.usable_bounds_mm[k][0].min(p[k]);
                    rep.usable_bounds_mm[k][1] = rep.usable_bounds_mm[k][1].max(p[k]);
                }
            }
        }
    }
    rep.reachable_volume_m3 = rep.reachable_points as f64 * rep.cell_volume_mm3 * 1e-9;
    rep.usable_volume_m3 = rep.usable_points as f64 * rep.cell_volume_mm3 * 1e-9;
    rep.gci = if rep.usable_points > 0 { inv_kappa_sum / rep.usable_points as f64 } else { f64::NAN };
    if rep.usable_points == 0 {
        rep.usable_bounds_mm = [[f64::NAN; 2]; 3];
    }
    rep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::SplitMix;

    #[test]
    fn reachable_volume_agrees_with_an_independent_monte_carlo_estimate() {
        let g = Geometry::default();
        let rep = sample(&g, &WorkspaceParams { resolution: 40, ..Default::default() });
        // Monte Carlo over the same box, testing the stroke condition directly from |p - q_i|.
        let bb = bounding_box(&g);
        let vol_box: f64 = (0..3).map(|k| bb[k][1] - bb[k][0]).product();
        let mut rng = SplitMix(11);
        let (mut hit, total) = (0usize, 200_000usize);
        for _ in 0..total {
            let p = [0, 1, 2].map(|k| rng.uniform(bb[k][0], bb[k][1]));
            let ok = (0..3).all(|i| {
                let q = g.base_points()[i];
                let rho = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                let l = rho - g.l0()[i];
                l >= g.params().l_min && l <= g.params().l_max
            });
            hit += ok as usize;
        }
        let mc = hit as f64 / total as f64 * vol_box * 1e-9;
        let rel = (rep.reachable_volume_m3 - mc).abs() / mc;
        assert!(rel < 0.02, "grid {} m³ vs Monte Carlo {mc} m³ ({rel})", rep.reachable_volume_m3);
        assert!(rep.usable_points > 0 && rep.usable_points < rep.reachable_points);
        assert!(rep.gci > 0.0 && rep.gci <= 1.0);
    }
}
