//! One limb's kinematics at a pose (model.md §3–§4): its frame, its R1 axis and its IK, and
//! the constants of a geometry derived from its parameters once (base points, axes, home
//! lengths and the home rotary angles `ψ_home`, which are themselves a limb IK at the home
//! pose). Below both [`crate::geometry`] and [`crate::ik`].

use crate::lanes::Real;
use crate::math::{self, V, V3, cross, dot};
use crate::params::{GeometryError, GeometryParams, err};

/// Quantities derived once from the parameters.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Derived {
    /// Base points `q_i`.
    pub q: [V3; 3],
    /// U-joint fixed axes `a_i = (-sin η_i1, cos η_i1, 0)`.
    pub ua: [V3; 3],
    /// Platform axes `v_i'` in the MCS.
    pub vp: [V3; 3],
    /// Home limb lengths `l_i0 = |q_i|`.
    pub l0: [f64; 3],
    /// `ψ_i` at the home pose with the configured modes.
    pub psi_home: [f64; 3],
    /// Modes as ±1.0.
    pub sigma: [f64; 3],
    /// `sin α1`, `cos α1`, `cos α2`.
    pub s_a1: f64,
    pub c_a1: f64,
    pub c_a2: f64,
    /// Inverse of the 2×2 matrix `2 (q_1 - q_i)_xy` (rows i = 2, 3) for position FK.
    pub pos_inv: [[f64; 2]; 2],
    /// `|q_1|² - |q_i|²` for i = 2, 3.
    pub pos_k: [f64; 2],
}

/// One limb's frame and IK at a pose (model.md §3, §4), per lane; NaN-propagating.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LimbIk<T: Real> {
    /// `ρ_i = |p - q_i|` and its reciprocal.
    pub rho: T,
    pub inv_rho: T,
    /// Limb axis `u_i`.
    pub u: V<T>,
    /// U-joint frame axis `e1_i`.
    pub e1: V<T>,
    /// `|a_i × u_i|` and its reciprocal.
    pub ua_cross: T,
    pub inv_cn: T,
    /// `v_i = R v_i'`.
    pub v: V<T>,
    /// `cos ψ_i`, `sin ψ_i` of the absolute rotary angle (NaN when unreachable).
    pub cos_psi: T,
    pub sin_psi: T,
    /// R1 axis `w_i` (NaN when unreachable).
    pub w: V<T>,
    /// `b_i = -v_i·(u_i × w_i) = σ_i √(r² - C²)`.
    pub b: T,
    /// Whether `|C| ≤ r`.
    pub reachable: T::Mask,
}

/// The limb frame `(u, e1, e2)` at position `p` (model.md §3) and `|a × u|`.
#[inline(always)]
pub(crate) fn limb_frame<T: Real>(d: &Derived, i: usize, p: V<T>) -> (T, V<T>, V<T>, V<T>, T) {
    let kc = |v: f64| p[0].k(v);
    let one = kc(1.0);
    let dv = math::sub(p, math::splat3(p[0], d.q[i]));
    let rho = math::norm(dv);
    let u = math::scale(one / rho, dv);
    let c = cross(math::splat3(p[0], d.ua[i]), u);
    let cn = math::norm(c);
    let e1 = math::scale(one / cn, c);
    let e2 = cross(u, e1);
    (rho, u, e1, e2, cn)
}

/// `w_i = cos α1 u + sin α1 (cos ψ e1 + sin ψ e2)`.
#[inline(always)]
pub(crate) fn r1_axis<T: Real>(d: &Derived, u: V<T>, e1: V<T>, e2: V<T>, cos_psi: T, sin_psi: T) -> V<T> {
    let kc = |v: f64| u[0].k(v);
    let k0 = kc(d.c_a1);
    let k1 = kc(d.s_a1) * cos_psi;
    let k2 = kc(d.s_a1) * sin_psi;
    [k0 * u[0] + k1 * e1[0] + k2 * e2[0], k0 * u[1] + k1 * e1[1] + k2 * e2[1], k0 * u[2] + k1 * e1[2] + k2 * e2[2]]
}

/// IK of limb `i` at position `p` and orientation `r` (row-major) with the geometry's mode.
#[inline(always)]
pub(crate) fn limb_ik(d: &Derived, i: usize, p: V3, r: &[V3; 3]) -> LimbIk<f64> {
    limb_ik_mode(d, i, p, r, d.sigma[i])
}

/// IK of limb `i` with working mode `sigma` (±1), with the full frame:
/// `ψ = atan2(B, A) + σ acos(C / r)` evaluated as `atan2(BC + σAS, AC - σBS)`, and `cos ψ`,
/// `sin ψ` formed algebraically (no trigonometric call).
#[inline(always)]
pub(crate) fn limb_ik_mode<T: Real>(d: &Derived, i: usize, p: V<T>, r: &[V<T>; 3], sigma: f64) -> LimbIk<T> {
    let c0 = |v: f64| p[0].k(v);
    // The frame of `limb_frame`, keeping the reciprocals for the Jacobian.
    let dv = math::sub(p, math::splat3(p[0], d.q[i]));
    let rho = math::norm(dv);
    let inv_rho = c0(1.0) / rho;
    let u = math::scale(inv_rho, dv);
    let cu = cross(math::splat3(p[0], d.ua[i]), u);
    let ua_cross = math::norm(cu);
    let inv_cn = c0(1.0) / ua_cross;
    let e1 = math::scale(inv_cn, cu);
    let e2 = cross(u, e1);
    let v = math::mat_vec(r, math::splat3(p[0], d.vp[i]));
    let a = c0(d.s_a1) * dot(e1, v);
    let b = c0(d.s_a1) * dot(e2, v);
    let c = c0(d.c_a2) - c0(d.c_a1) * dot(u, v);
    let r2 = a * a + b * b;
    let rr = r2.sqrt();
    let reachable = c.abs().le(rr) & r2.gt(c0(0.0));
    let s = (r2 - c * c).max(c0(0.0)).sqrt(); // r sin(acos(C/r))
    let s = T::select(reachable, s, c0(f64::NAN));
    // cos(θ0 + σγ), sin(θ0 + σγ) with cos θ0 = A/r, sin θ0 = B/r, cos γ = C/r, sin γ = S/r.
    let sg = c0(sigma);
    let yn = b * c + sg * a * s;
    let xn = a * c - sg * b * s;
    let inv_r2 = c0(1.0) / r2;
    let cos_psi = xn * inv_r2;
    let sin_psi = yn * inv_r2;
    let w = r1_axis(d, u, e1, e2, cos_psi, sin_psi);
    LimbIk { rho, inv_rho, u, e1, ua_cross, inv_cn, v, cos_psi, sin_psi, w, b: sg * s, reachable }
}

/// Working modes as the ±1.0 factors `σ_i` of the kernels (any negative mode is -1).
pub(crate) fn sigma_of(modes: [i8; 3]) -> [f64; 3] {
    modes.map(|m| if m < 0 { -1.0 } else { 1.0 })
}

pub(crate) fn derive(p: &GeometryParams) -> Result<Derived, GeometryError> {
    let q = p.eta1.map(|e| [p.l_base * e.cos(), p.l_base * e.sin(), -p.h]);
    let ua = p.eta1.map(|e| [-e.sin(), e.cos(), 0.0]);
    let vp = p.eta2.map(|e| [p.beta2.sin() * e.cos(), p.beta2.sin() * e.sin(), p.beta2.cos()]);
    let l0 = q.map(math::norm);
    if p.l_min <= -l0.iter().cloned().fold(f64::INFINITY, f64::min) {
        return Err(err("l_min", format!("would make a limb shorter than zero (home lengths are {:.3} mm)", l0[0])));
    }
    // Position FK: 2 (q_1 - q_i)_xy · (x, y) = |q_1|² - |q_i|² - ρ_1² + ρ_i².
    let m = [
        [2.0 * (q[0][0] - q[1][0]), 2.0 * (q[0][1] - q[1][1])],
        [2.0 * (q[0][0] - q[2][0]), 2.0 * (q[0][1] - q[2][1])],
    ];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if det.abs() < 1e-9 * p.l_base * p.l_base {
        return Err(err("eta1_deg", "the three base points are collinear (no position FK)"));
    }
    let pos_inv = [[m[1][1] / det, -m[0][1] / det], [-m[1][0] / det, m[0][0] / det]];
    let n2 = |v: V3| math::dot(v, v);
    let pos_k = [n2(q[0]) - n2(q[1]), n2(q[0]) - n2(q[2])];
    let sigma = sigma_of(p.modes);
    let mut d = Derived {
        q,
        ua,
        vp,
        l0,
        psi_home: [0.0; 3],
        sigma,
        s_a1: p.alpha1.sin(),
        c_a1: p.alpha1.cos(),
        c_a2: p.alpha2.cos(),
        pos_inv,
        pos_k,
    };
    // ψ_home: the IK of the home pose (p = 0, R = I) with the configured modes.
    for i in 0..3 {
        let limb = limb_ik(&d, i, [0.0; 3], &[[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]]);
        let psi = crate::math::atan2(limb.sin_psi, limb.cos_psi);
        if !psi.is_finite() {
            return Err(err(
                "alpha2_deg",
                format!("the home pose is not reachable by limb {} with this geometry", i + 1),
            ));
        }
        d.psi_home[i] = psi;
    }
    Ok(d)
}
