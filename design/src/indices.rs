//! The design indices of a geometry on a task (docs/design.md, "Indices"), from the batch
//! kernels: IK, the Jacobian and the interference check of every task pose, and, on request,
//! the workspace volumes and the tolerance index.

use crate::task::Task;
use std::cell::RefCell;
use tlpm_core::ops::{Kernel, Scratch};
use tlpm_core::workspace::WorkspaceParams;
use tlpm_core::{Geometry, Status};

/// The indices, in the order of the columns `tlpm design evaluate` writes.
pub const INDEX_NAMES: [&str; 13] = [
    "task_reach",
    "task_coverage",
    "task_l_min",
    "task_l_max",
    "stroke",
    "footprint_mm",
    "gci_task",
    "worst_kappa_task",
    "accuracy_worst_task",
    "interference_margin_task",
    "usable_volume_m3",
    "reachable_volume_m3",
    "tolerance_mm_task",
];

/// The indices a task always gives (the last three come on request: `[volumes]`,
/// `[tolerance]` in the task file).
pub const ALWAYS: usize = 10;

/// A geometry's indices on a task; NaN where not defined (no pose reached, no usable pose, or
/// not asked for).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Indices {
    /// The values, in [`INDEX_NAMES`] order.
    pub values: [f64; 13],
}

impl Indices {
    /// The value of the index named `name` (`None` for an unknown name).
    pub fn get(&self, name: &str) -> Option<f64> {
        INDEX_NAMES.iter().position(|n| *n == name).map(|k| self.values[k])
    }
}

/// The names a task's evaluation gives: the ten of every task, then those it asks for.
pub fn index_names(task: &Task) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = INDEX_NAMES[..ALWAYS].to_vec();
    if task.volumes.is_some() {
        out.extend(["usable_volume_m3", "reachable_volume_m3"]);
    }
    if task.tolerance.is_some() {
        out.push("tolerance_mm_task");
    }
    out
}

/// The buffers of one thread's evaluations.
#[derive(Default)]
struct Buffers {
    poses: Vec<f64>,
    ik: Vec<f64>,
    jac: Vec<f64>,
    chk: Vec<f64>,
    scratch: Scratch,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

/// The radius of the circle through the three base points (the U joints; mm), in the base
/// plane: the robot's footprint.
pub fn footprint_mm(g: &Geometry) -> f64 {
    let q = g.base_points().map(nalgebra::Vector3::from);
    let (a, b, c) = (q[0], q[1], q[2]);
    let (ab, ac, bc) = ((b - a).norm(), (c - a).norm(), (c - b).norm());
    let area2 = (b - a).cross(&(c - a)).norm();
    if area2 > 0.0 { ab * ac * bc / (2.0 * area2) } else { f64::NAN }
}

/// The position accuracy index of a forward Jacobian (row-major 6 × 6, rates → twist): the
/// largest singular value of its position rows with the inputs in mm and degrees, mm of
/// platform motion per unit input error in the worst combination (the position half of
/// [`tlpm_core::workspace::accuracy_indices`], by the closed-form eigenvalues of a symmetric
/// 3 × 3 matrix instead of an iterative decomposition: equal to within a few ulps, and fast
/// enough to run at every task pose). NaN where `J` is not finite.
pub fn position_accuracy(j: &[f64; 36]) -> f64 {
    let d = std::f64::consts::PI / 180.0;
    let m = |r: usize, c: usize| j[r * 6 + c] * if c >= 3 { d } else { 1.0 };
    let dot = |a: usize, b: usize| (0..6).map(|c| m(a, c) * m(b, c)).sum::<f64>();
    let (a00, a11, a22, a01, a02, a12) = (dot(0, 0), dot(1, 1), dot(2, 2), dot(0, 1), dot(0, 2), dot(1, 2));
    if ![a00, a11, a22, a01, a02, a12].iter().all(|x| x.is_finite()) {
        return f64::NAN;
    }
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    if p2 <= 0.0 {
        return a00.max(a11).max(a22).max(0.0).sqrt();
    }
    let p = (p2 / 6.0).sqrt();
    let (b00, b11, b22, b01, b02, b12) = ((a00 - q) / p, (a11 - q) / p, (a22 - q) / p, a01 / p, a02 / p, a12 / p);
    let det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02);
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    (q + 2.0 * p * phi.cos()).max(0.0).sqrt()
}

/// Smallest margin of `x` to the open interval `(lo, hi)`.
fn margin(x: f64, lo: f64, hi: f64) -> f64 {
    (x - lo).min(hi - x)
}

/// The indices of geometry `g` on `task`; each pose is a platform pose in `g`'s base frame (the
/// kernels take it through the geometry's frames).
///
/// Per pose: *reached* when its IK status has none of invalid input, out of stroke, rotary
/// input out of range, unreachable orientation, and the platform point lies above the base
/// plane; *usable* when reached, `κ(J_dir)` and `κ(orientation block)` are at most
/// `kappa_max`, and the check finds no interference (the workspace command's criterion, pose
/// by pose).
pub fn evaluate(g: &Geometry, task: &Task) -> Indices {
    let n = task.poses.len();
    let gp = g.params();
    let frames = g.frames();
    let mut v = [f64::NAN; 13];
    BUFFERS.with(|b| {
        let mut b = b.borrow_mut();
        let Buffers { poses, ik, jac, chk, scratch } = &mut *b;
        poses.clear();
        poses.resize(7 * n, 0.0);
        for (r, p) in task.poses.iter().enumerate() {
            let w = if frames.is_identity() { *p } else { frames.world_from_platform(p) };
            for k in 0..7 {
                poses[k * n + r] = w[k];
            }
        }
        ik.resize(Kernel::Ik.output_len(n), 0.0);
        jac.resize(Kernel::Jacobian.output_len(n), 0.0);
        chk.resize(Kernel::Check.output_len(n), 0.0);
        Kernel::Ik.run(g, n, poses, ik, scratch);
        Kernel::Jacobian.run(g, n, poses, jac, scratch);
        Kernel::Check.run(g, n, poses, chk, scratch);
        let col = |buf: &[f64], c: usize, r: usize| buf[c * n + r];
        let not_reached = Status(
            Status::INVALID_INPUT.0 | Status::OUT_OF_STROKE.0 | Status::ANGLE_OUT_OF_RANGE.0 | Status::UNREACHABLE.0,
        );
        let (base_n, base_d) = g.base_plane();
        let (mut reached, mut usable) = (0usize, 0usize);
        let (mut l_lo, mut l_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut inv_k, mut worst_k, mut worst_acc, mut least_margin) =
            (0.0, f64::NEG_INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        let mut worst_tol = f64::NEG_INFINITY;
        let mut j = [0.0; 36];
        for r in 0..n {
            let st = Status(col(ik, 6, r) as u32);
            if !st.intersects(Status(Status::INVALID_INPUT.0 | Status::UNREACHABLE.0)) {
                // The stroke the task needs: the readings, the stroke limits ignored.
                for i in 0..3 {
                    let l = col(ik, i, r);
                    l_lo = l_lo.min(l);
                    l_hi = l_hi.max(l);
                }
            }
            let p = &task.poses[r];
            let above = base_n[0] * p[0] + base_n[1] * p[1] + base_n[2] * p[2] > base_d;
            if st.intersects(not_reached) || !above {
                continue;
            }
            reached += 1;
            let (kj, ko) = (col(jac, 39, r), col(jac, 40, r));
            let interferes = Status(col(chk, 17, r) as u32).contains(Status::INTERFERENCE);
            worst_k = if kj.is_nan() || worst_k.is_nan() { f64::NAN } else { worst_k.max(kj) };
            for (k, x) in j.iter_mut().enumerate() {
                *x = col(jac, k, r);
            }
            let acc = position_accuracy(&j);
            worst_acc = if acc.is_nan() { worst_acc } else { worst_acc.max(acc) };
            let th1 =
                (0..3).map(|i| margin(col(chk, i, r), gp.theta1_min, gp.theta1_max)).fold(f64::INFINITY, f64::min);
            let th2 =
                (0..3).map(|i| margin(col(chk, 3 + i, r), gp.theta2_min, gp.theta2_max)).fold(f64::INFINITY, f64::min);
            let dist = (6..15).map(|c| col(chk, c, r)).fold(f64::INFINITY, f64::min) - gp.a;
            let m = th1.to_degrees().min(th2.to_degrees()).min(dist);
            if !m.is_nan() {
                least_margin = least_margin.min(m);
            }
            if let Some(tol) = &task.tolerance {
                worst_tol = worst_tol.max(tolerance_error(g, p, &j, tol.mm, tol.deg.to_radians()));
            }
            if kj <= task.kappa_max && ko <= task.kappa_max && !interferes {
                usable += 1;
                inv_k += 1.0 / kj;
            }
        }
        v[0] = reached as f64 / n as f64;
        v[1] = usable as f64 / n as f64;
        if l_lo <= l_hi {
            v[2] = l_lo;
            v[3] = l_hi;
            v[4] = l_hi - l_lo;
        }
        v[5] = footprint_mm(g);
        if usable > 0 {
            v[6] = inv_k / usable as f64;
        }
        if reached > 0 {
            v[7] = worst_k;
            v[8] = if worst_acc.is_finite() { worst_acc } else { f64::NAN };
            v[9] = if least_margin.is_finite() { least_margin } else { f64::NAN };
            if task.tolerance.is_some() {
                v[12] = worst_tol;
            }
        }
    });
    if let Some(vol) = &task.volumes {
        let params = WorkspaceParams {
            resolution: vol.resolution,
            orientations: task.orientations.clone(),
            kappa_max: task.kappa_max,
            keep_cells: false,
        };
        let rep = tlpm_core::workspace::sample(g, &params);
        v[10] = rep.usable_volume_m3;
        v[11] = rep.reachable_volume_m3;
    }
    Indices { values: v }
}

/// The worst position error (mm) at platform pose `p` for parameter errors of up to `mm` in
/// each length and `rad` in each angle of the calibration model's 27 parameters, the readings
/// held: `δx = −J (∂r/∂p) δp` (`J` the forward Jacobian, row-major, rates → twist), bounded
/// axis by axis over the box of errors (`sqrt Σ_axis (Σ_j |A_axis,j| t_j)²`).
fn tolerance_error(g: &Geometry, p: &[f64; 7], j: &[f64; 36], mm: f64, rad: f64) -> f64 {
    use tlpm_core::calib::model::{LIMB_PARAMS, is_angle, reading_gradients};
    let grads: [_; 3] = std::array::from_fn(|i| reading_gradients(g, i, p));
    let mut sum = 0.0;
    for axis in 0..3 {
        let mut bound = 0.0;
        for i in 0..3 {
            for k in 0..LIMB_PARAMS {
                // Row `axis` of J times column (limb i, parameter k) of ∂r/∂p: the l_i and φ_i
                // readings' gradients.
                let a = j[axis * 6 + i] * grads[i].0[k] + j[axis * 6 + 3 + i] * grads[i].1[k];
                bound += a.abs() * if is_angle(k) { rad } else { mm };
            }
        }
        sum += bound * bound;
    }
    sum.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_accuracy_equals_the_workspace_index() {
        let g = Geometry::default();
        let mut rng = tlpm_core::sample::SplitMix(5);
        let mut checked = 0;
        for _ in 0..400 {
            let p =
                [rng.uniform(-120.0, 120.0), rng.uniform(-120.0, 120.0), rng.uniform(0.0, 200.0), 1.0, 0.0, 0.0, 0.0];
            let Some(jm) = g.jacobian_array(&p).j else { continue };
            let j: [f64; 36] = std::array::from_fn(|k| jm[(k / 6, k % 6)]);
            let (want, _) = tlpm_core::workspace::accuracy_indices(&j);
            let got = position_accuracy(&j);
            if want.is_finite() {
                assert!((got - want).abs() <= 1e-9 * want.max(1.0), "{got} {want}");
                checked += 1;
            } else {
                assert!(got.is_nan() || !want.is_finite());
            }
        }
        assert!(checked > 100);
    }
}
