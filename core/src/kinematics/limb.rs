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
    /// `sin α1_i`, `cos α1_i`, `cos α2_i`.
    pub s_a1: [f64; 3],
    pub c_a1: [f64; 3],
    pub c_a2: [f64; 3],
    /// Inverse of the 2×2 matrix `2 (q_1 - q_i)_xy` (rows i = 2, 3) for position FK.
    pub pos_inv: [[f64; 2]; 2],
    /// `|q_1|² - |q_i|²` for i = 2, 3.
    pub pos_k: [f64; 2],
    /// Whether the base points have different heights (model.md §8a): position FK then
    /// follows the line of the two difference planes, `(x, y) = (x0, y0) + z g`.
    pub tilted: bool,
    /// `g = -M⁻¹ 2 (q_1 - q_i)_z` (zero when the base is level).
    pub pos_g: [f64; 2],
    /// Unit upward normal of the base plane through `q_1, q_2, q_3` (`n_z > 0`) and `n·q_1`.
    pub base_n: V3,
    pub base_d: f64,
    /// Encoder offsets: model value = reading + offset (model.md §8a).
    pub l_off: [f64; 3],
    pub phi_off: [f64; 3],
    /// `l_i0 + l_offset_i`: `ρ_i = rho0_i + reading` in FK.
    pub rho0: [f64; 3],
    /// `ψ_home_i + φ_offset_i`: `ψ_i = psi_zero_i + reading` in FK.
    pub psi_zero: [f64; 3],
}

impl Derived {
    /// A prismatic reading from the model length `l_i = ρ_i - l_i0` (unchanged without
    /// offset, so the default geometry's results keep their bits).
    #[inline(always)]
    pub(crate) fn l_reading<T: Real>(&self, i: usize, l_model: T) -> T {
        if self.l_off[i] != 0.0 { l_model - l_model.k(self.l_off[i]) } else { l_model }
    }

    /// A rotary reading from the model angle `φ_i ∈ (-π, π]`.
    #[inline(always)]
    pub(crate) fn phi_reading<T: Real>(&self, i: usize, phi_model: T) -> T {
        if self.phi_off[i] != 0.0 {
            math::wrap_angle_small(phi_model - phi_model.k(self.phi_off[i]))
        } else {
            phi_model
        }
    }

    /// The side of the base plane that its upward normal points to (`z ≥ -h` on a level base).
    #[inline(always)]
    pub(crate) fn above_base<T: Real>(&self, p: V<T>) -> T::Mask {
        if self.tilted {
            let n = math::splat3(p[0], self.base_n);
            dot(n, p).ge(p[0].k(self.base_d))
        } else {
            p[2].ge(p[2].k(self.q[0][2]))
        }
    }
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
pub(crate) fn r1_axis<T: Real>(d: &Derived, i: usize, u: V<T>, e1: V<T>, e2: V<T>, cos_psi: T, sin_psi: T) -> V<T> {
    let kc = |v: f64| u[0].k(v);
    let k0 = kc(d.c_a1[i]);
    let k1 = kc(d.s_a1[i]) * cos_psi;
    let k2 = kc(d.s_a1[i]) * sin_psi;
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
    let a = c0(d.s_a1[i]) * dot(e1, v);
    let b = c0(d.s_a1[i]) * dot(e2, v);
    let c = c0(d.c_a2[i]) - c0(d.c_a1[i]) * dot(u, v);
    let r2 = a.mul_add(a, b * b);
    let s2 = c.mul_add(-c, r2);
    // |C| ≤ r, without the square root of r².
    let reachable = s2.ge(c0(0.0)) & r2.gt(c0(0.0));
    let s = s2.max(c0(0.0)).sqrt(); // r sin(acos(C/r))
    let s = T::select(reachable, s, c0(f64::NAN));
    // cos(θ0 + σγ), sin(θ0 + σγ) with cos θ0 = A/r, sin θ0 = B/r, cos γ = C/r, sin γ = S/r.
    let sg = c0(sigma);
    let yn = b.mul_add(c, sg * a * s);
    let xn = a.mul_add(c, -(sg * b * s));
    let inv_r2 = c0(1.0) / r2;
    let cos_psi = xn * inv_r2;
    let sin_psi = yn * inv_r2;
    let w = r1_axis(d, i, u, e1, e2, cos_psi, sin_psi);
    LimbIk { rho, inv_rho, u, e1, ua_cross, inv_cn, v, cos_psi, sin_psi, w, b: sg * s, reachable }
}

/// Working modes as the ±1.0 factors `σ_i` of the kernels (any negative mode is -1).
pub(crate) fn sigma_of(modes: [i8; 3]) -> [f64; 3] {
    modes.map(|m| if m < 0 { -1.0 } else { 1.0 })
}

pub(crate) fn derive(p: &GeometryParams) -> Result<Derived, GeometryError> {
    let q: [V3; 3] = std::array::from_fn(|i| {
        let e = p.eta1[i];
        [p.l_base[i] * e.cos(), p.l_base[i] * e.sin(), -p.h[i]]
    });
    let ua = p.eta1.map(|e| [-e.sin(), e.cos(), 0.0]);
    let vp: [V3; 3] = std::array::from_fn(|i| {
        let (b, e) = (p.beta2[i], p.eta2[i]);
        [b.sin() * e.cos(), b.sin() * e.sin(), b.cos()]
    });
    let l0 = q.map(math::norm);
    for i in 0..3 {
        if p.l_min <= -l0[i] {
            return Err(err(
                "l_min",
                format!("would make limb {} shorter than zero (its home length is {:.3} mm)", i + 1, l0[i]),
            ));
        }
    }
    // Position FK: 2 (q_1 - q_i)_xy · (x, y) = |q_1|² - |q_i|² - ρ_1² + ρ_i² - 2 (q_1 - q_i)_z z.
    let m = [
        [2.0 * (q[0][0] - q[1][0]), 2.0 * (q[0][1] - q[1][1])],
        [2.0 * (q[0][0] - q[2][0]), 2.0 * (q[0][1] - q[2][1])],
    ];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let scale = p.l_base.iter().fold(0.0f64, |a, &l| a.max(l));
    if det.abs() < 1e-9 * scale * scale {
        return Err(err("eta1_deg", "the three base points are collinear seen from above (no position FK)"));
    }
    let pos_inv = [[m[1][1] / det, -m[0][1] / det], [-m[1][0] / det, m[0][0] / det]];
    let n2 = |v: V3| math::dot(v, v);
    let pos_k = [n2(q[0]) - n2(q[1]), n2(q[0]) - n2(q[2])];
    let tilted = !(p.h[0] == p.h[1] && p.h[1] == p.h[2]);
    let mz = [2.0 * (q[0][2] - q[1][2]), 2.0 * (q[0][2] - q[2][2])];
    let pos_g = if tilted {
        [-(pos_inv[0][0] * mz[0] + pos_inv[0][1] * mz[1]), -(pos_inv[1][0] * mz[0] + pos_inv[1][1] * mz[1])]
    } else {
        [0.0; 2]
    };
    let nrm = cross(math::sub(q[1], q[0]), math::sub(q[2], q[0]));
    let nrm = math::scale(nrm[2].signum() / math::norm(nrm), nrm);
    let base_d = dot(nrm, q[0]);
    let sigma = sigma_of(p.modes);
    let mut d = Derived {
        q,
        ua,
        vp,
        l0,
        psi_home: [0.0; 3],
        sigma,
        s_a1: p.alpha1.map(f64::sin),
        c_a1: p.alpha1.map(f64::cos),
        c_a2: p.alpha2.map(f64::cos),
        pos_inv,
        pos_k,
        tilted,
        pos_g,
        base_n: nrm,
        base_d,
        l_off: p.l_offset,
        phi_off: p.phi_offset,
        rho0: std::array::from_fn(|i| l0[i] + p.l_offset[i]),
        psi_zero: [0.0; 3],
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
        d.psi_zero[i] = psi + p.phi_offset[i];
    }
    Ok(d)
}
