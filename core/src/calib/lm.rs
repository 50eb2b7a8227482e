//! One limb's least-squares problem and its solution: Levenberg–Marquardt with column scaling
//! and faer QR steps, the SVD of the scaled Jacobian, and the holding of parameters the data
//! cannot determine.

use super::model::{LIMB_PARAMS, LimbModel, limb_model_grad};
use super::{Row, param_name};
use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use rayon::prelude::*;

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

    /// Weighted sum of squares (∞ when a row is unreachable).
    pub(super) fn cost(&self, x: &[f64; LIMB_PARAMS]) -> f64 {
        let s: f64 = self
            .raw(x)
            .iter()
            .enumerate()
            .map(|(k, r)| self.row_weight(k).powi(2) * ((r[0] * self.w_l).powi(2) + (r[1] * self.w_phi).powi(2)))
            .sum();
        if s.is_finite() { s } else { f64::INFINITY }
    }

    /// Weighted residuals and the Jacobian's `free` columns (`2n × free`, rows `l, φ` per
    /// measurement).
    pub(super) fn linearise(&self, x: &[f64; LIMB_PARAMS], free: &[usize]) -> (Vec<f64>, Mat<f64>) {
        let model = limb_model_grad(x, self.sigma);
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
}

/// Result of one Levenberg–Marquardt fit.
pub(super) struct LmOut {
    pub x: [f64; LIMB_PARAMS],
    pub iterations: usize,
    pub converged: bool,
}

pub(super) fn col_norms(j: &Mat<f64>) -> Vec<f64> {
    (0..j.ncols()).map(|c| (0..j.nrows()).map(|r| j[(r, c)] * j[(r, c)]).sum::<f64>().sqrt()).collect()
}

/// Levenberg–Marquardt on the `free` parameters of `fit` from `x0`, with column scaling
/// (Moré's: the largest column norm seen) and each step the least-squares solution of
/// `[J D⁻¹; √λ I] δ = [-r; 0]` by a faer QR.
pub(super) fn levenberg_marquardt(fit: &LimbFit, x0: [f64; LIMB_PARAMS], free: &[usize], max_iter: usize) -> LmOut {
    let mut x = x0;
    if free.is_empty() {
        return LmOut { x, iterations: 0, converged: true };
    }
    let p = free.len();
    let (mut r, mut jac) = fit.linearise(&x, free);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut scale: Vec<f64> = col_norms(&jac).iter().map(|&n| if n > 0.0 { n } else { 1.0 }).collect();
    let mut lambda: f64 = 1e-3;
    for it in 1..=max_iter {
        loop {
            let m = r.len();
            let a = Mat::from_fn(m + p, p, |i, c| {
                if i < m {
                    jac[(i, c)] / scale[c]
                } else if i - m == c {
                    lambda.sqrt()
                } else {
                    0.0
                }
            });
            let b = Mat::from_fn(m + p, 1, |i, _| if i < m { -r[i] } else { 0.0 });
            let step = a.qr().solve_lstsq(&b);
            let mut xn = x;
            let mut step_norm: f64 = 0.0;
            for (c, &j) in free.iter().enumerate() {
                let ds = step[(c, 0)];
                step_norm = step_norm.max(ds.abs());
                xn[j] += ds / scale[c];
            }
            let cn = fit.cost(&xn);
            if cn < cost {
                let decrease = cost - cn;
                x = xn;
                (r, jac) = fit.linearise(&x, free);
                cost = r.iter().map(|v| v * v).sum();
                for (s, n) in scale.iter_mut().zip(col_norms(&jac)) {
                    *s = s.max(n);
                }
                lambda = (lambda / 3.0).max(1e-12);
                // Converged once the step is a millionth of a standard deviation (the scaled
                // parameters' unit) or the cost has stopped falling.
                if decrease <= 1e-10 * cost.max(1e-300) || step_norm <= 1e-6 {
                    return LmOut { x, iterations: it, converged: true };
                }
                break;
            }
            lambda *= 5.0;
            if lambda > 1e12 || step_norm <= 1e-14 {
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
    let norms = col_norms(jac);
    let js = Mat::from_fn(jac.nrows(), jac.ncols(), |i, c| if norms[c] > 0.0 { jac[(i, c)] / norms[c] } else { 0.0 });
    match js.thin_svd() {
        Ok(svd) => {
            let s: Vec<f64> = (0..jac.ncols()).map(|k| svd.S().column_vector()[k]).collect();
            (s, svd.V().to_owned())
        }
        Err(_) => (vec![0.0; jac.ncols()], Mat::identity(jac.ncols(), jac.ncols())),
    }
}

/// Holds, one at a time, the parameter that dominates the weakest direction while that
/// direction is below `min_singular` of the largest singular value. Returns the held
/// parameters (indices into the limb's nine) and the directions, as text.
pub(super) fn hold_unidentifiable(
    fit: &LimbFit,
    x: &[f64; LIMB_PARAMS],
    free: &mut Vec<usize>,
    min_singular: f64,
) -> (Vec<usize>, Vec<String>) {
    let (mut held, mut combos) = (Vec::new(), Vec::new());
    while !free.is_empty() {
        let (_, jac) = fit.linearise(x, free);
        let (s, v) = scaled_svd(&jac);
        let smax = s.iter().cloned().fold(0.0, f64::max);
        let (kmin, smin) =
            s.iter().cloned().enumerate().fold((0, f64::INFINITY), |a, (k, x)| if x < a.1 { (k, x) } else { a });
        if smax > 0.0 && smin >= min_singular * smax {
            break;
        }
        let comp: Vec<f64> = (0..free.len()).map(|c| v[(c, kmin)]).collect();
        let big =
            comp.iter().cloned().enumerate().fold((0, 0.0), |a, (c, x)| if x.abs() > a.1 { (c, x.abs()) } else { a }).0;
        let sign = if comp[big] < 0.0 { -1.0 } else { 1.0 };
        let mut terms: Vec<(f64, usize)> =
            comp.iter().enumerate().filter(|(_, x)| x.abs() >= 0.1).map(|(c, &x)| (sign * x, free[c])).collect();
        terms.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        let text: Vec<String> = terms
            .iter()
            .enumerate()
            .map(|(n, (w, j))| {
                let name = param_name(fit.limb, *j);
                match (n, *w < 0.0) {
                    (0, _) => format!("{:.2} {name}", w),
                    (_, true) => format!("- {:.2} {name}", -w),
                    _ => format!("+ {:.2} {name}", w),
                }
            })
            .collect();
        combos.push(format!("{} (scaled singular value {:.1e} of {:.1e})", text.join(" "), smin, smax));
        held.push(free.remove(big));
    }
    (held, combos)
}
