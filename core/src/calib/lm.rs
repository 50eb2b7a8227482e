//! Least squares for calibration: Levenberg–Marquardt with column scaling and faer QR steps,
//! the SVD of the scaled Jacobian, the holding of parameters the data cannot determine, and
//! the sandwich covariance. Written once over [`Lsq`], which one limb's problem ([`LimbFit`])
//! and the joint problem of frames, targets and all limbs (`tracker`) implement.

use super::model::{LIMB_PARAMS, LimbModel, limb_model_grad, nine};
use super::{Row, param_name};
use faer::Mat;
use faer::linalg::solvers::Solve;
use rayon::prelude::*;

/// A weighted least-squares problem over a parameter vector.
pub(super) trait Lsq {
    /// The weighted sum of squares at `x` (∞ when a row cannot be evaluated).
    fn cost(&self, x: &[f64]) -> f64;
    /// The weighted residuals and the Jacobian's `free` columns at `x`.
    fn linearise(&self, x: &[f64], free: &[usize]) -> (Vec<f64>, Mat<f64>);
    /// Parameter `j`'s report name.
    fn name(&self, j: usize) -> String;
}

/// One limb's least-squares problem over a set of rows.
pub(super) struct LimbFit<'a> {
    rows: &'a [Row],
    limb: usize,
    sigma: f64,
    /// `1/σ` of each kind (mm⁻¹, rad⁻¹).
    w_l: f64,
    w_phi: f64,
    /// Row weights (robust pass), or all 1.
    weights: Option<&'a [f64]>,
}

impl<'a> LimbFit<'a> {
    pub(super) fn new(
        rows: &'a [Row],
        limb: usize,
        sigma: f64,
        w: (f64, f64),
        weights: Option<&'a [f64]>,
    ) -> LimbFit<'a> {
        LimbFit { rows, limb, sigma, w_l: w.0, w_phi: w.1, weights }
    }

    fn row_weight(&self, k: usize) -> f64 {
        self.weights.map_or(1.0, |w| w[k].sqrt())
    }

    /// The unweighted residuals `(l mm, φ rad)` of every row.
    pub(super) fn raw(&self, x: &[f64; LIMB_PARAMS]) -> Vec<[f64; 2]> {
        let model = LimbModel::new(x, self.sigma);
        self.rows
            .par_iter()
            .map(|r| {
                let (l, phi) = model.readings(&r.pose);
                [l - r.l[self.limb], crate::math::wrap_angle(phi - r.phi[self.limb])]
            })
            .collect()
    }
}

impl Lsq for LimbFit<'_> {
    fn cost(&self, x: &[f64]) -> f64 {
        let s: f64 = self
            .raw(&nine(x))
            .iter()
            .enumerate()
            .map(|(k, r)| self.row_weight(k).powi(2) * ((r[0] * self.w_l).powi(2) + (r[1] * self.w_phi).powi(2)))
            .sum();
        if s.is_finite() { s } else { f64::INFINITY }
    }

    /// Rows `l, φ` per measurement.
    fn linearise(&self, x: &[f64], free: &[usize]) -> (Vec<f64>, Mat<f64>) {
        let model = limb_model_grad(&nine(x), self.sigma);
        let rows: Vec<_> = self
            .rows
            .par_iter()
            .map(|r| {
                let (l, phi) = model.readings(&r.pose);
                (l.v - r.l[self.limb], crate::math::wrap_angle(phi.v - r.phi[self.limb]), l.d, phi.d)
            })
            .collect();
        let n = rows.len();
        let mut res = vec![0.0; 2 * n];
        let mut jac = Mat::zeros(2 * n, free.len());
        for (k, (rl, rp, dl, dp)) in rows.iter().enumerate() {
            let w = self.row_weight(k);
            res[2 * k] = w * self.w_l * rl;
            res[2 * k + 1] = w * self.w_phi * rp;
            for (c, &j) in free.iter().enumerate() {
                jac[(2 * k, c)] = w * self.w_l * dl[j];
                jac[(2 * k + 1, c)] = w * self.w_phi * dp[j];
            }
        }
        (res, jac)
    }

    fn name(&self, j: usize) -> String {
        param_name(self.limb, j)
    }
}

/// When a Levenberg–Marquardt fit stops, and how it starts.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lm {
    /// Most iterations.
    pub max_iter: usize,
    /// Step tolerance (standard deviations: the scaled parameters' unit).
    pub step_tol: f64,
    /// The first damping, relative to the scaled normal matrix's unit diagonal: 1e-3 from a
    /// far start, much less from a start near the solution (a warm start), so that weakly
    /// determined directions are not held back for iterations.
    pub lambda0: f64,
}

impl Lm {
    /// A final fit from a far start: steps to a millionth of a standard deviation.
    pub(super) fn cold(max_iter: usize) -> Lm {
        Lm { max_iter, step_tol: 1e-6, lambda0: 1e-3 }
    }

    /// The same from a start near the solution.
    pub(super) fn warm(max_iter: usize) -> Lm {
        Lm { lambda0: 1e-9, ..Lm::cold(max_iter) }
    }
}

/// Result of one Levenberg–Marquardt fit.
pub(super) struct LmOut {
    pub x: Vec<f64>,
    pub iterations: usize,
    pub converged: bool,
}

pub(super) fn col_norms(j: &Mat<f64>) -> Vec<f64> {
    (0..j.ncols()).map(|c| (0..j.nrows()).map(|r| j[(r, c)] * j[(r, c)]).sum::<f64>().sqrt()).collect()
}

/// The damped step `(D⁻¹JᵀJD⁻¹ + λI) δ = -D⁻¹Jᵀr`, the normal equations of
/// `[J D⁻¹; √λ I] δ = [-r; 0]`: `JᵀJ` and `Jᵀr` are formed once per linearisation (one
/// matrix product), so a damped step costs a `p × p` solve however many rows there are.
struct Normal {
    jtj: Mat<f64>,
    jtr: Vec<f64>,
}

impl Normal {
    fn new(jac: &Mat<f64>, r: &[f64]) -> Normal {
        let jtj = jac.transpose() * jac;
        let rv = faer::ColRef::from_slice(r);
        let jtr = jac.transpose() * rv;
        Normal { jtj, jtr: (0..jac.ncols()).map(|c| jtr[c]).collect() }
    }

    /// The scaled step for damping `lambda`, or `None` when the system is singular.
    fn step(&self, scale: &[f64], lambda: f64) -> Option<Vec<f64>> {
        let p = scale.len();
        let a = Mat::from_fn(p, p, |i, j| self.jtj[(i, j)] / (scale[i] * scale[j]) + if i == j { lambda } else { 0.0 });
        let b = Mat::from_fn(p, 1, |i, _| -self.jtr[i] / scale[i]);
        let x = a.llt(faer::Side::Lower).ok()?.solve(&b);
        let v: Vec<f64> = (0..p).map(|i| x[(i, 0)]).collect();
        v.iter().all(|x| x.is_finite()).then_some(v)
    }
}

/// Levenberg–Marquardt on the `free` parameters of `fit` from `x0`, with column scaling
/// (Moré's: the largest column norm seen) and each step the least-squares solution of
/// `[J D⁻¹; √λ I] δ = [-r; 0]`, through its normal equations (scaled columns and the damping
/// keep them well conditioned; the solution is where `Jᵀr = 0`, however a step is solved).
/// Stops once a step is below `stop.step_tol` in the scaled parameters (standard
/// deviations), or the cost falls by less than `1e-4 × step_tol²` relative.
pub(super) fn levenberg_marquardt(fit: &impl Lsq, x0: &[f64], free: &[usize], stop: &Lm) -> LmOut {
    let Lm { max_iter, step_tol, lambda0 } = *stop;
    let mut x = x0.to_vec();
    if free.is_empty() {
        return LmOut { x, iterations: 0, converged: true };
    }
    let (mut r, mut jac) = fit.linearise(&x, free);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut scale: Vec<f64> = col_norms(&jac).iter().map(|&n| if n > 0.0 { n } else { 1.0 }).collect();
    let mut normal = Normal::new(&jac, &r);
    let mut lambda = lambda0;
    for it in 1..=max_iter {
        loop {
            let step = normal.step(&scale, lambda);
            let mut xn = x.clone();
            let mut step_norm: f64 = 0.0;
            if let Some(step) = &step {
                for (c, &j) in free.iter().enumerate() {
                    step_norm = step_norm.max(step[c].abs());
                    xn[j] += step[c] / scale[c];
                }
            }
            let cn = if step.is_some() { fit.cost(&xn) } else { f64::INFINITY };
            if cn < cost {
                let decrease = cost - cn;
                x = xn;
                // Converged once the step is below the tolerance (standard deviations: the
                // scaled parameters' unit) or the cost has stopped falling.
                if decrease <= 1e-4 * step_tol * step_tol * cn.max(1e-300) || step_norm <= step_tol {
                    return LmOut { x, iterations: it, converged: true };
                }
                (r, jac) = fit.linearise(&x, free);
                cost = r.iter().map(|v| v * v).sum();
                for (s, n) in scale.iter_mut().zip(col_norms(&jac)) {
                    *s = s.max(n);
                }
                normal = Normal::new(&jac, &r);
                lambda = (lambda / 3.0).max(1e-12);
                break;
            }
            lambda *= 5.0;
            if lambda > 1e12 || (step.is_some() && step_norm <= 1e-14) {
                // No step lowers the cost: a minimum (to the working precision).
                return LmOut { x, iterations: it, converged: true };
            }
        }
    }
    LmOut { x, iterations: max_iter, converged: false }
}

/// Singular values and right singular vectors of the column-scaled Jacobian (columns of unit
/// norm; a zero column stays zero).
pub(super) fn scaled_svd(jac: &Mat<f64>) -> (Vec<f64>, Mat<f64>) {
    svd_of_r(&triangular(jac))
}

/// The triangular factor `R` of the QR of `jac` (`min(m, p) × p`): `jac` and `R` have the same
/// column norms, singular values and right singular vectors, and any subset of columns of
/// `jac` has those of the same columns of `R`.
pub(super) fn triangular(jac: &Mat<f64>) -> Mat<f64> {
    let qr = jac.qr();
    let t = qr.thin_R();
    Mat::from_fn(t.nrows(), t.ncols(), |i, c| t[(i, c)])
}

/// [`scaled_svd`] of the matrix whose triangular factor is `r`.
fn svd_of_r(r: &Mat<f64>) -> (Vec<f64>, Mat<f64>) {
    let norms = col_norms(r);
    let js = Mat::from_fn(r.nrows(), r.ncols(), |i, c| if norms[c] > 0.0 { r[(i, c)] / norms[c] } else { 0.0 });
    match js.thin_svd() {
        Ok(svd) => {
            let k = r.nrows().min(r.ncols());
            let mut s: Vec<f64> = (0..k).map(|k| svd.S().column_vector()[k]).collect();
            s.resize(r.ncols(), 0.0);
            let v = svd.V();
            (s, Mat::from_fn(r.ncols(), r.ncols(), |i, j| if j < v.ncols() { v[(i, j)] } else { 0.0 }))
        }
        Err(_) => (vec![0.0; r.ncols()], Mat::identity(r.ncols(), r.ncols())),
    }
}

/// What [`hold_unidentifiable`] held.
#[derive(Default)]
pub(super) struct Holds {
    /// The held parameters (indices into the problem's vector).
    pub held: Vec<usize>,
    /// The directions that made them so, as text.
    pub combinations: Vec<String>,
    /// Those of `held` that the convention chose (see [`hold_unidentifiable`]).
    pub by_convention: Vec<usize>,
}

/// Holds, one at a time, a parameter of the weakest direction while that direction is below
/// `min_singular` of the largest singular value: the first of `convention` (a priority list)
/// that takes a real part in it (at least 0.3 of the largest part among them), else the
/// parameter that dominates it.
pub(super) fn hold_unidentifiable(
    fit: &impl Lsq,
    x: &[f64],
    free: &mut Vec<usize>,
    min_singular: f64,
    convention: &[usize],
) -> Holds {
    if free.is_empty() {
        return Holds::default();
    }
    // One linearisation: the columns of the parameters still free, of its triangular factor.
    let all = free.clone();
    let (_, jac) = fit.linearise(x, &all);
    hold_in_factor(&triangular(&jac), &all, &|j| fit.name(j), free, min_singular, convention)
}

/// [`hold_unidentifiable`] on the triangular factor `r_all` of a Jacobian whose columns are
/// the parameters `all` (a superset of `free`).
pub(super) fn hold_in_factor(
    r_all: &Mat<f64>,
    all: &[usize],
    name: &dyn Fn(usize) -> String,
    free: &mut Vec<usize>,
    min_singular: f64,
    convention: &[usize],
) -> Holds {
    let mut out = Holds::default();
    while !free.is_empty() {
        let cols: Vec<usize> = free.iter().map(|j| all.iter().position(|a| a == j).unwrap_or(0)).collect();
        let sub = Mat::from_fn(r_all.nrows(), cols.len(), |i, c| r_all[(i, cols[c])]);
        let (s, v) = svd_of_r(&sub);
        let smax = s.iter().cloned().fold(0.0, f64::max);
        let (kmin, smin) =
            s.iter().cloned().enumerate().fold((0, f64::INFINITY), |a, (k, x)| if x < a.1 { (k, x) } else { a });
        if smax > 0.0 && smin >= min_singular * smax {
            break;
        }
        let comp: Vec<f64> = (0..free.len()).map(|c| v[(c, kmin)]).collect();
        let dominant =
            comp.iter().cloned().enumerate().fold((0, 0.0), |a, (c, x)| if x.abs() > a.1 { (c, x.abs()) } else { a }).0;
        let part = |j: usize| free.iter().position(|&f| f == j).map_or(0.0, |c| comp[c].abs());
        let top = convention.iter().map(|&j| part(j)).fold(0.0, f64::max);
        let chosen = convention.iter().find(|&&j| top > 1e-6 && part(j) >= 0.3 * top);
        let big = chosen.map_or(dominant, |&j| free.iter().position(|&f| f == j).unwrap_or(dominant));
        let sign = if comp[big] < 0.0 { -1.0 } else { 1.0 };
        let mut terms: Vec<(f64, usize)> =
            comp.iter().enumerate().filter(|(_, x)| x.abs() >= 0.1).map(|(c, &x)| (sign * x, free[c])).collect();
        terms.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        let text: Vec<String> = terms
            .iter()
            .enumerate()
            .map(|(n, (w, j))| {
                let name = name(*j);
                match (n, *w < 0.0) {
                    (0, _) => format!("{:.2} {name}", w),
                    (_, true) => format!("- {:.2} {name}", -w),
                    _ => format!("+ {:.2} {name}", w),
                }
            })
            .collect();
        out.combinations.push(format!("{} (scaled singular value {:.1e} of {:.1e})", text.join(" "), smin, smax));
        let j = free.remove(big);
        if chosen.is_some() {
            out.by_convention.push(j);
        }
        out.held.push(j);
    }
    out
}

/// Standard deviations of the free parameters (in their own units) from the sandwich
/// covariance `(JᵀJ)⁻¹ (Σ_k J_kᵀ r̃_k r̃_kᵀ J_k) (JᵀJ)⁻¹`, the sum over the measurements, each
/// `block` consecutive rows of `jac` and `r` one measurement, whose residuals are inflated by
/// `(I - H_kk)⁻¹` (the jackknife-like "HC3" leverage correction). It holds when the noise
/// differs from pose to pose and between the residuals of a measurement. `(JᵀJ)⁻¹` from the
/// SVD of the column-scaled Jacobian; also returns its singular values.
/// `tri`, when given, is the triangular factor of `jac` (see [`triangular`]).
pub(super) fn sandwich_std(jac: &Mat<f64>, r: &[f64], block: usize, tri: Option<&Mat<f64>>) -> (Vec<f64>, Vec<f64>) {
    let p = jac.ncols();
    let norms = col_norms(jac);
    let (s, v) = match tri {
        Some(t) => svd_of_r(t),
        None => scaled_svd(jac),
    };
    // A = V S⁻² Vᵀ in scaled coordinates.
    let a = Mat::from_fn(p, p, |x, y| (0..p).map(|k| v[(x, k)] * v[(y, k)] / (s[k] * s[k])).sum::<f64>());
    // The rows' terms are summed in chunks of a fixed size, in parallel, and the chunks' sums
    // in order: the same figures (bit for bit) whatever the number of threads and however
    // rayon schedules them (a work-stealing fold would sum in a different order each run).
    const CHUNK: usize = 32;
    let blocks = jac.nrows() / block;
    let parts: Vec<Mat<f64>> = (0..blocks.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut meat = Mat::<f64>::zeros(p, p);
            for k in CHUNK * c..(CHUNK * (c + 1)).min(blocks) {
                let jk = Mat::from_fn(block, p, |t, c| jac[(block * k + t, c)] / norms[c]);
                let ja = &jk * &a;
                let h = &ja * jk.transpose();
                let i_h = Mat::from_fn(block, block, |x, y| f64::from(x == y) - h[(x, y)]);
                let rk = Mat::from_fn(block, 1, |t, _| r[block * k + t]);
                let e = i_h.partial_piv_lu().solve(&rk);
                let g = jk.transpose() * &e;
                for x in 0..p {
                    for y in 0..p {
                        meat[(x, y)] += g[(x, 0)] * g[(y, 0)];
                    }
                }
            }
            meat
        })
        .collect();
    let mut meat = Mat::<f64>::zeros(p, p);
    for m in &parts {
        meat += m;
    }
    let cov = &a * &meat * &a;
    ((0..p).map(|c| cov[(c, c)].sqrt() / norms[c]).collect(), s)
}
