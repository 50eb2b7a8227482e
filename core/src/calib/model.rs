//! One limb's joint readings at a measured pose as a function of that limb's nine parameters
//! (model.md §3, §4 and the per-limb values and offsets of §2), written over a number type so that
//! the same code gives the value (`f64`) and the exact gradient (a dual number).
//!
//! The readings of limb `i` depend on limb `i`'s parameters only, so the stacked `6N × 27`
//! residual Jacobian is block diagonal: three `2N × 9` blocks, one per limb.

use super::dual::{Dual, Scalar};
use crate::Geometry;

/// The parameters of one limb, in this order (mm and radians).
pub const LIMB_PARAMS: usize = 9;

/// Names of a limb's parameters as geometry-file keys (angles reported in degrees).
pub const PARAM_KEYS: [&str; LIMB_PARAMS] =
    ["L", "h", "eta1_deg", "eta2_deg", "alpha1_deg", "alpha2_deg", "beta2_deg", "l_offset", "phi_offset_deg"];

/// The first nine values of a slice, as one limb's parameters.
pub(crate) fn nine(x: &[f64]) -> [f64; LIMB_PARAMS] {
    std::array::from_fn(|k| x[k])
}

/// Whether parameter `k` is an angle (radians inside, degrees in reports).
pub fn is_angle(k: usize) -> bool {
    PARAM_KEYS[k].ends_with("_deg")
}

/// Limb `i`'s nine parameters of a geometry.
pub fn limb_params(g: &Geometry, i: usize) -> [f64; LIMB_PARAMS] {
    let p = g.params();
    [p.l_base[i], p.h[i], p.eta1[i], p.eta2[i], p.alpha1[i], p.alpha2[i], p.beta2[i], p.l_offset[i], p.phi_offset[i]]
}

/// A geometry with limb `i`'s parameters replaced, or why it is not one.
pub fn with_limb_params(g: &crate::GeometryParams, i: usize, x: &[f64; LIMB_PARAMS]) -> crate::GeometryParams {
    let mut p = g.clone();
    p.l_base[i] = x[0];
    p.h[i] = x[1];
    p.eta1[i] = x[2];
    p.eta2[i] = x[3];
    p.alpha1[i] = x[4];
    p.alpha2[i] = x[5];
    p.beta2[i] = x[6];
    p.l_offset[i] = x[7];
    p.phi_offset[i] = x[8];
    p
}

/// One limb's model at one parameter vector: everything that does not depend on the pose
/// computed once (base point, axes, the trigonometry of the parameters, `ψ_home`), so that each
/// measurement costs only its pose's part.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LimbModel<S: Scalar> {
    q: [S; 3],
    a: [S; 3],
    vp: [S; 3],
    s1: S,
    c1: S,
    c2: S,
    /// `|q| + l_offset`: `l = ρ - l_zero`.
    l_zero: S,
    /// `ψ_home + φ_offset`: `φ = ψ - psi_zero`.
    psi_zero: S,
    sigma: f64,
}

impl<S: Scalar> LimbModel<S> {
    /// The model at parameters `k` ([`PARAM_KEYS`] order, mm and rad) and working mode `sigma`.
    pub(crate) fn new(k: &[S; LIMB_PARAMS], sigma: f64) -> Self {
        let (l, h, eta1, eta2, a1, a2, b2) = (k[0], k[1], k[2], k[3], k[4], k[5], k[6]);
        let (ce, se) = (eta1.cos(), eta1.sin());
        let q = [l * ce, l * se, -h];
        let sb = b2.sin();
        let mut m = LimbModel {
            q,
            a: [-se, ce, S::c(0.0)],
            vp: [sb * eta2.cos(), sb * eta2.sin(), b2.cos()],
            s1: a1.sin(),
            c1: a1.cos(),
            c2: a2.cos(),
            l_zero: dot(q, q).sqrt() + k[7],
            psi_zero: S::c(0.0),
            sigma,
        };
        let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|r: [f64; 3]| r.map(S::c));
        m.psi_zero = m.psi([S::c(0.0); 3], &eye).0 + k[8];
        m
    }

    /// `(ψ, ρ)` at position `p` and rotation `r` (row-major); NaN `ψ` out of the limb's reach.
    #[inline(always)]
    fn psi(&self, p: [S; 3], r: &[[S; 3]; 3]) -> (S, S) {
        let vp = self.vp;
        let v: [S; 3] = std::array::from_fn(|row| vp[0] * r[row][0] + vp[1] * r[row][1] + vp[2] * r[row][2]);
        let q = self.q;
        let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let rho = dot(d, d).sqrt();
        let u = d.map(|x| x / rho);
        let c = cross(self.a, u);
        let cn = dot(c, c).sqrt();
        let e1 = c.map(|x| x / cn);
        let e2 = cross(u, e1);
        let aa = self.s1 * dot(e1, v);
        let bb = self.s1 * dot(e2, v);
        let cc = self.c2 - self.c1 * dot(u, v);
        let r2 = aa * aa + bb * bb;
        let s2 = r2 - cc * cc;
        let s = if s2.v() >= 0.0 { s2.sqrt() } else { S::c(f64::NAN) };
        let psi = (bb * cc + aa * s.scale(self.sigma)).atan2(aa * cc - bb * s.scale(self.sigma));
        (psi, rho)
    }

    /// The readings `(l, φ unwrapped)` the limb would show at pose `[x, y, z, qw, qx, qy, qz]`
    /// (unit quaternion): `l = ρ - |q| - l_offset`, `φ = ψ - ψ_home - φ_offset` (wrap the
    /// value to compare).
    #[inline(always)]
    pub(crate) fn readings(&self, pose: &[f64; 7]) -> (S, S) {
        self.readings_at([pose[0], pose[1], pose[2]].map(S::c), &rotation(pose).map(|r| r.map(S::c)))
    }

    /// The readings at position `p` and rotation `r` (row-major) given in the number type:
    /// the pose itself may carry derivatives (of frames, or of a pose perturbation).
    #[inline(always)]
    pub(crate) fn readings_at(&self, p: [S; 3], r: &[[S; 3]; 3]) -> (S, S) {
        let (psi, rho) = self.psi(p, r);
        (rho - self.l_zero, psi - self.psi_zero)
    }
}

/// The readings of [`LimbModel::readings`] for one pose (the model built for it alone).
#[cfg(test)]
pub(crate) fn limb_readings<S: Scalar>(k: &[S; LIMB_PARAMS], pose: &[f64; 7], sigma: f64) -> (S, S) {
    LimbModel::new(k, sigma).readings(pose)
}

/// The model with the gradient with respect to the nine parameters.
pub(crate) fn limb_model_grad(x: &[f64; LIMB_PARAMS], sigma: f64) -> LimbModel<Dual<LIMB_PARAMS>> {
    let k: [Dual<LIMB_PARAMS>; LIMB_PARAMS] = std::array::from_fn(|j| Dual::var(x[j], j));
    LimbModel::new(&k, sigma)
}

/// The readings of [`limb_readings`] and their gradients with respect to the nine parameters.
pub(crate) fn limb_readings_grad(
    x: &[f64; LIMB_PARAMS],
    pose: &[f64; 7],
    sigma: f64,
) -> (Dual<LIMB_PARAMS>, Dual<LIMB_PARAMS>) {
    limb_model_grad(x, sigma).readings(pose)
}

/// The gradients of limb `i`'s readings at the platform pose `pose` (base frame; x y z mm,
/// qw qx qy qz) with respect to its nine parameters ([`PARAM_KEYS`], mm and radians): `(∂l_i,
/// ∂φ_i)` (mm and radians per unit parameter). The calibration's own model and exact
/// derivatives: how a parameter error moves the readings at a pose (and, through the forward
/// Jacobian, the platform at fixed readings).
pub fn reading_gradients(g: &Geometry, i: usize, pose: &[f64; 7]) -> ([f64; LIMB_PARAMS], [f64; LIMB_PARAMS]) {
    let (l, phi) = limb_readings_grad(&limb_params(g, i), pose, f64::from(g.params().modes[i]));
    (l.d, phi.d)
}

/// Row-major rotation of a unit quaternion (scalar first).
pub(crate) fn rotation(x: &[f64; 7]) -> [[f64; 3]; 3] {
    let (w, a, b, c) = (x[3], x[4], x[5], x[6]);
    [
        [1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b - w * c), 2.0 * (a * c + w * b)],
        [2.0 * (a * b + w * c), 1.0 - 2.0 * (a * a + c * c), 2.0 * (b * c - w * a)],
        [2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)],
    ]
}

#[inline(always)]
fn dot<S: Scalar>(a: [S; 3], b: [S; 3]) -> S {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross<S: Scalar>(a: [S; 3], b: [S; 3]) -> [S; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Pose;

    fn perlimb() -> Geometry {
        Geometry::from_toml_str(
            "L = [300, 310, 295]\nh = [590, 600, 584]\neta1_deg = [0, 121, 238.5]\neta2_deg = [1, 119, 241]\n\
             alpha1_deg = [90, 85, 95]\nalpha2_deg = [90, 95, 88]\nbeta2_deg = [45, 40, 50]\n\
             l_offset = [1.5, -2, 0.5]\nphi_offset_deg = [2, -3, 1]",
        )
        .unwrap()
    }

    /// The calibration model is a second writing of the limb IK: it must agree with the
    /// kernels' IK on a per-limb geometry with offsets.
    #[test]
    fn the_calibration_model_agrees_with_the_core_ik() {
        let g = perlimb();
        let mut n = 0;
        for pose in crate::sample::sample_poses(300, 9, 150.0, 0.5) {
            let ik = g.ik(&pose);
            if !ik.status.is_ok() {
                continue;
            }
            n += 1;
            let a = pose.to_array();
            for i in 0..3 {
                let (l, phi) = limb_readings(&limb_params(&g, i), &a, g.params().modes[i] as f64);
                assert!((l - ik.inputs.l[i]).abs() < 1e-9, "{l} vs {}", ik.inputs.l[i]);
                let dphi = crate::math::wrap_angle(phi - ik.inputs.phi[i]);
                assert!(dphi.abs() < 1e-11, "limb {i}: {phi} vs {}", ik.inputs.phi[i]);
            }
        }
        assert!(n > 200, "{n}");
        let home = limb_readings(&limb_params(&g, 1), &Pose::home().to_array(), 1.0);
        // Home readings are minus the offsets (limb 2: l_offset -2 mm, phi_offset -3°).
        assert!((home.0 - 2.0).abs() < 1e-12 && (home.1 - 3f64.to_radians()).abs() < 1e-12, "{home:?}");
    }

    #[test]
    fn the_gradient_matches_central_differences() {
        let g = perlimb();
        let pose = [40.0, -30.0, 60.0, 0.99, 0.05, -0.08, 0.1];
        let nq = (pose[3..].iter().map(|x| x * x).sum::<f64>()).sqrt();
        let pose: [f64; 7] = std::array::from_fn(|k| if k >= 3 { pose[k] / nq } else { pose[k] });
        for i in 0..3 {
            let x = limb_params(&g, i);
            let (dl, dp) = limb_readings_grad(&x, &pose, 1.0);
            for j in 0..LIMB_PARAMS {
                let h = if is_angle(j) { 1e-7 } else { 1e-5 };
                let mut xp = x;
                let mut xm = x;
                xp[j] += h;
                xm[j] -= h;
                let (lp, pp) = limb_readings(&xp, &pose, 1.0);
                let (lm, pm) = limb_readings(&xm, &pose, 1.0);
                let (fl, fp) = ((lp - lm) / (2.0 * h), (pp - pm) / (2.0 * h));
                assert!((dl.d[j] - fl).abs() < 1e-5 * (1.0 + fl.abs()), "limb {i} param {j}: {} vs {fl}", dl.d[j]);
                assert!((dp.d[j] - fp).abs() < 1e-5 * (1.0 + fp.abs()), "limb {i} param {j}: {} vs {fp}", dp.d[j]);
            }
        }
    }
}
