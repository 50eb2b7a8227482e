//! All orientations of one position branch (model.md §5): the spherical sub-problem's
//! degree-8 resultant in `T = tan(t/2)`, its roots, and from each real root a polished
//! orientation. Below [`crate::fk`], which owns positions, tracking and the API.
//!
//! # Two paths, one answer per input
//! - **Lanes** ([`branch_lanes`]): the whole pipeline — R1 axes, resultant, Aberth–Ehrlich
//!   roots, candidate orientations as quaternions, SO(3) Newton polish, de-duplication and
//!   solution flags — generic over [`Real`], so the batch kernel runs it on a register of
//!   inputs and the per-pose API on one `f64`, with identical bits. Every loop has a fixed
//!   budget and freezes lane by lane, so a lane's result never depends on its neighbours.
//! - **Fallback** ([`fk_branch_scalar`]): the rare inputs the lanes do not take — a
//!   resultant whose leading terms vanish (a root at `t = π`, degree < 8) or a real root
//!   where constraints 2 and 3 are too close to parallel to give the second angle — are
//!   solved one by one with every special case handled. Both paths decide this from the
//!   input alone, so the batch and the per-pose API pick the same one.
//!
//! The per-pose API of this part, [`Geometry::fk_all`], is here too; [`crate::fk`] holds its
//! types, positions and tracking.

use crate::fk::{
    AssemblyMode, Branch, FK_ACCEPT_RESIDUAL, FkSolutions, closures, input_limit_bits, input_limit_flags,
    position_lanes, quat_step, r1_axes, solve3, to_pose,
};
use crate::geometry::Geometry;
use crate::ik::SINGULAR_EPS;
use crate::lanes::Real;
use crate::limb::{Derived, limb_frame};
use crate::math::{self, V, V3, cross, dot};
use crate::pose::Inputs;
use crate::status::Status;

/// Most SO(3) Newton steps that polish one candidate (each lane stops at a residual of
/// 1e-15, a step below 1e-16 rad or a singular system; almost all need none or one).
const POLISH_STEPS: usize = 12;

/// A polish step (rad) below which the candidate is done (the next would be ~its square).
const POLISH_DONE: f64 = 1e-9;

/// An Aberth step below this fraction of its root's size freezes the root: convergence is
/// cubic, so the step taken leaves an error ~its cube, and the polish supplies the rest.
const ABERTH_DONE: f64 = 1e-6;

/// Most Aberth–Ehrlich sweeps.
const ABERTH_SWEEPS: usize = 100;

/// The radius of the Aberth start circle in `z` (real roots lie on the unit circle; a start on
/// it would keep every iterate there, by the polynomial's symmetry `z ↔ 1/z̄`).
const START_RADIUS: f64 = 1.05;

/// `|Im T| ≤ REAL_ROOT · (1 + |T|)`: a root counts as real and becomes a candidate (the
/// polish then decides; generous, so that near-double roots are never lost).
const REAL_ROOT: f64 = 1e-4;

/// Two solutions closer than this (quaternion components, either sign) are one.
const SAME_SOLUTION: f64 = 1e-7;

/// `c = a · b` for polynomials, lowest degree first.
#[inline(always)]
fn poly_mul<T: Real, const A: usize, const B: usize, const C: usize>(a: &[T; A], b: &[T; B]) -> [T; C] {
    let mut c = [a[0].k(0.0); C];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] = x.mul_add(*y, c[i + j]);
        }
    }
    c
}

#[inline(always)]
fn poly_sub<T: Real, const N: usize>(a: &[T; N], b: &[T; N]) -> [T; N] {
    let mut c = *a;
    for i in 0..N {
        c[i] = a[i] - b[i];
    }
    c
}

/// The T-quadratic of `c_c cos t + c_s sin t + c_1` times `(1 + T²)`.
#[inline(always)]
fn half_angle_quadratic<T: Real>(c: [T; 3]) -> [T; 3] {
    [c[0] + c[2], c[1] + c[1], c[2] - c[0]]
}

/// `(cos(a/2), sin(a/2))` up to a common sign from `(cos a, sin a)`: `(1 + cos a, sin a)`
/// normalised, or `(sin a, 1 - cos a)` when `cos a < 0` (no cancellation either way).
#[inline(always)]
fn half_angle<T: Real>(c: T, s: T) -> (T, T) {
    half_angle_of(c, s, c.k(1.0))
}

/// [`half_angle`] of the angle of the vector `(x, y)` of length `r`, without normalising it.
#[inline(always)]
fn half_angle_of<T: Real>(x: T, y: T, r: T) -> (T, T) {
    let pos = x.ge(x.k(0.0));
    let (h0, h1) = (T::select(pos, r + x, y), T::select(pos, y, r - x));
    let k = x.k(1.0) / h0.mul_add(h0, h1 * h1).sqrt();
    (h0 * k, h1 * k)
}

/// A constraint's bilinear form `mm` as a quadratic in `U = tan(s/2)` whose coefficients
/// (of `U²`, `U`, `1`) are T-quadratics.
#[inline(always)]
fn u_coefficients<T: Real>(mm: &[[T; 3]; 3]) -> ([T; 3], [T; 3], [T; 3]) {
    let col = |k: [T; 3]| half_angle_quadratic(k);
    (
        col([mm[0][2] - mm[0][0], mm[1][2] - mm[1][0], mm[2][2] - mm[2][0]]),
        col([mm[0][1] + mm[0][1], mm[1][1] + mm[1][1], mm[2][1] + mm[2][1]]),
        col([mm[0][0] + mm[0][2], mm[1][0] + mm[1][2], mm[2][0] + mm[2][2]]),
    )
}

/// Hamilton product `a ⊗ b` of quaternions `(w, x, y, z)`.
#[inline(always)]
fn quat_mul<T: Real>(a: [T; 4], b: [T; 4]) -> [T; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The spherical sub-problem of one branch reduced to one polynomial, per lane: the frame
/// (`R_b` as a quaternion, the cone point `n1`), the bilinear forms of constraints 2 and 3,
/// and their resultant in `T = tan(t/2)`, scaled to a largest coefficient of 1.
pub(crate) struct OrientSetup<T: Real> {
    qb: [T; 4],
    n1: V<T>,
    m: [[[T; 3]; 3]; 2],
    /// The resultant (lowest degree first).
    p: [T; 9],
    /// Lanes whose resultant is finite and not identically zero.
    ok: T::Mask,
}

/// Sets up the spherical sub-problem for the R1 axes `w` (model.md §5).
#[inline(always)]
pub(crate) fn orient_setup<T: Real>(d: &Derived, w: &[V<T>; 3]) -> OrientSetup<T> {
    let w1 = w[0];
    let x = w1[0];
    let c = |v: f64| x.k(v);
    let (zero, one) = (c(0.0), c(1.0));
    // The cone of limb 1 has half-angle α2_1; constraints 2 and 3 close with α2_2, α2_3.
    let (c_a2, s_a2) = (d.c_a2[0], (1.0 - d.c_a2[0] * d.c_a2[0]).max(0.0).sqrt());
    // Orthonormal basis (k1, k2) of the plane normal to w1: k1 ∝ w1 × e_x, or w1 × e_y when
    // w1 is near e_x.
    let use_x = x.abs().lt(c(0.6));
    let kx = T::select(use_x, zero, -w1[2]);
    let ky = T::select(use_x, w1[2], zero);
    let kz = T::select(use_x, -w1[1], w1[0]);
    let inv = one / (kx * kx + ky * ky + kz * kz).sqrt();
    let k1 = [kx * inv, ky * inv, kz * inv];
    let k2 = cross(w1, k1);
    // A generic point n1 on the cone of half-angle α2 about w1 (keeps t = π off special poses).
    let tau: f64 = 0.917_307_942_216_105;
    let (ct, st) = (c(s_a2 * tau.cos()), c(s_a2 * tau.sin()));
    let mut n1 = w1;
    for i in 0..3 {
        n1[i] = c(c_a2) * w1[i] + ct * k1[i] + st * k2[i];
    }
    // R_b: the shortest rotation with R_b v1' = n1, as the quaternion (1 + v1·n1, v1 × n1)
    // / √(2 (1 + v1·n1)); half a turn about a fixed normal of v1 when they are opposite.
    let v1 = math::splat3(x, d.vp[0]);
    let cb = dot(v1, n1);
    let axis = cross(v1, n1);
    let opposite = (one + cb).le(c(1e-12));
    let kb = one / ((one + cb) * c(2.0)).sqrt();
    let perp = {
        let v = d.vp[0];
        let h = if v[0].abs() < 0.6 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
        let cc = math::cross(v, h);
        let n = math::norm(cc);
        [cc[0] / n, cc[1] / n, cc[2] / n]
    };
    let qb = [
        T::select(opposite, zero, (one + cb) * kb),
        T::select(opposite, c(perp[0]), axis[0] * kb),
        T::select(opposite, c(perp[1]), axis[1] * kb),
        T::select(opposite, c(perp[2]), axis[2] * kb),
    ];
    let rb = math::quat_to_mat(qb[0], qb[1], qb[2], qb[3]);
    // Bilinear forms of constraints 2, 3 in (cos t, sin t, 1) × (cos s, sin s, 1).
    let mut m = [[[zero; 3]; 3]; 2];
    for (idx, i) in [1usize, 2].into_iter().enumerate() {
        let mi = math::mat_vec(&rb, math::splat3(x, d.vp[i]));
        let m0 = math::scale(dot(n1, mi), n1);
        let mc = math::sub(mi, m0);
        let ms = cross(n1, mi);
        let y0 = math::scale(dot(w1, w[i]), w1);
        let yc = math::sub(w[i], y0);
        let ys = cross(w[i], w1);
        let ys_ = [yc, ys, y0];
        let ms_ = [mc, ms, m0];
        for j in 0..3 {
            for k in 0..3 {
                m[idx][j][k] = dot(ys_[j], ms_[k]);
            }
        }
        m[idx][2][2] = m[idx][2][2] - c(d.c_a2[i]);
    }
    // Coefficients of U², U, 1 as T-quadratics.
    let (a2, a1, a0) = u_coefficients(&m[0]);
    let (b2, b1, b0) = u_coefficients(&m[1]);
    let xp: [T; 5] = poly_sub(&poly_mul(&a2, &b0), &poly_mul(&a0, &b2));
    let yp: [T; 5] = poly_sub(&poly_mul(&a2, &b1), &poly_mul(&a1, &b2));
    let zp: [T; 5] = poly_sub(&poly_mul(&a1, &b0), &poly_mul(&a0, &b1));
    let res: [T; 9] = poly_sub(&poly_mul(&xp, &xp), &poly_mul(&yp, &zp));
    let mut scale = zero;
    for r in &res {
        scale = scale.max(r.abs());
    }
    let ok = scale.gt(zero) & scale.is_finite();
    let inv = one / scale;
    let mut p = [zero; 9];
    for j in 0..9 {
        p[j] = T::select(ok, res[j] * inv, zero);
    }
    OrientSetup { qb, n1, m, p, ok }
}

/// All complex roots `(re, im)` of the polynomial `p` (lowest degree first, degree `deg` ≥ 1,
/// leading coefficient nonzero) by Aberth–Ehrlich iteration from the circle of `radius`,
/// generic over the lane type: lane by lane the same operations as on one `f64` (each lane's
/// roots freeze on their own, so a batch gives the per-pose roots bit for bit).
///
/// Each root freezes once its step is below 1e-12 of its size (this general-degree version
/// serves the fallback); the iteration ends when every root of every lane has frozen, after
/// at most [`ABERTH_SWEEPS`] sweeps.
#[inline(always)]
pub(crate) fn aberth<T: Real>(p: &[T; 9], deg: usize, radius: T, re: &mut [T; 8], im: &mut [T; 8]) {
    let one = radius.k(1.0);
    let zero = radius.k(0.0);
    // Start on a circle, rotated off the axes (a generic start avoids symmetric stalls).
    for k in 0..deg {
        let ang = std::f64::consts::TAU * (k as f64 + 0.25) / deg as f64 + 0.4;
        re[k] = radius * radius.k(ang.cos());
        im[k] = radius * radius.k(ang.sin());
    }
    let mut done = [!one.true_mask(); 8];
    for _ in 0..ABERTH_SWEEPS {
        let mut all_done = one.true_mask();
        for k in 0..deg {
            let active = !done[k];
            if !T::any(active) {
                continue;
            }
            let (zr, zi) = (re[k], im[k]);
            // p(z) and p'(z) by Horner.
            let (mut vr, mut vi, mut dr, mut di) = (p[deg], zero, zero, zero);
            for j in (0..deg).rev() {
                let (ndr, ndi) = (dr * zr - di * zi + vr, dr * zi + di * zr + vi);
                dr = ndr;
                di = ndi;
                let (nvr, nvi) = (vr * zr - vi * zi + p[j], vr * zi + vi * zr);
                vr = nvr;
                vi = nvi;
            }
            let vzero = (vr * vr + vi * vi).le(zero);
            // The repulsion of the other roots, S = Σ 1/(z - z_j), two terms per division:
            // 1/a = b/(ab) and 1/b = a/(ab) for the squared distances a, b.
            let (mut sr, mut si) = (zero, zero);
            let mut others = [0usize; 7];
            let mut n_others = 0;
            for j in 0..deg {
                if j != k {
                    others[n_others] = j;
                    n_others += 1;
                }
            }
            let mut m = 0;
            while m < n_others {
                let j = others[m];
                let (er, ei) = (zr - re[j], zi - im[j]);
                let a = er * er + ei * ei;
                if m + 1 < n_others {
                    let j2 = others[m + 1];
                    let (fr, fi) = (zr - re[j2], zi - im[j2]);
                    let b = fr * fr + fi * fi;
                    let inv = one / (a * b);
                    let (ia, ib) = (b * inv, a * inv);
                    sr = sr + er * ia + fr * ib;
                    si = si - ei * ia - fi * ib;
                    m += 2;
                } else {
                    let ia = one / a;
                    sr = sr + er * ia;
                    si = si - ei * ia;
                    m += 1;
                }
            }
            // The Aberth step p / (p' - p·S): one division.
            let (qr, qi) = (dr - (vr * sr - vi * si), di - (vr * si + vi * sr));
            let inv = one / (qr * qr + qi * qi);
            let (tr, ti) = ((vr * qr + vi * qi) * inv, (vi * qr - vr * qi) * inv);
            let finite = tr.is_finite() & ti.is_finite();
            let update = active & !vzero & finite;
            re[k] = T::select(update, zr - tr, zr);
            im[k] = T::select(update, zi - ti, zi);
            let small = (tr * tr + ti * ti).lt(radius.k(1e-24) * (one + zr * zr + zi * zi));
            done[k] = done[k] | (active & (vzero | !finite | small));
            all_done = all_done & done[k];
        }
        if !T::any(!all_done) {
            break;
        }
    }
}

/// `CAYLEY[j][k]`: the coefficient of `z^k` in `(1 - z)^j (1 + z)^(8-j)`. With
/// `T = i (1 - z)/(1 + z)`, `(1 + z)^8 p(T) = Σ_j p_j i^j (1 - z)^j (1 + z)^(8-j)`: a real
/// root `T = tan(t/2)` becomes `z = e^{it}` on the unit circle.
const CAYLEY: [[f64; 9]; 9] = {
    const fn binom(n: i64, k: i64) -> i64 {
        if k < 0 || k > n {
            return 0;
        }
        let mut r = 1;
        let mut i = 0;
        while i < k {
            r = r * (n - i) / (i + 1);
            i += 1;
        }
        r
    }
    let mut m = [[0.0; 9]; 9];
    let mut j = 0;
    while j < 9 {
        let mut k = 0;
        while k < 9 {
            let mut sum = 0i64;
            let mut a = 0;
            while a <= k {
                let sign = if a % 2 == 0 { 1 } else { -1 };
                sum += sign * binom(j, a) * binom(8 - j, k - a);
                a += 1;
            }
            m[j as usize][k as usize] = sum as f64;
            k += 1;
        }
        j += 1;
    }
    m
};

/// The resultant in `z = e^{it}` (see [`CAYLEY`]): real and imaginary coefficients.
#[inline(always)]
fn to_circle<T: Real>(p: &[T; 9]) -> ([T; 9], [T; 9]) {
    let zero = p[0].k(0.0);
    let (mut qr, mut qi) = ([zero; 9], [zero; 9]);
    for j in 0..9 {
        // i^j = 1, i, -1, -i, …
        let pj = if j % 4 >= 2 { -p[j] } else { p[j] };
        let q = if j % 2 == 0 { &mut qr } else { &mut qi };
        for k in 0..9 {
            if CAYLEY[j][k] != 0.0 {
                q[k] = pj.mul_add(p[0].k(CAYLEY[j][k]), q[k]);
            }
        }
    }
    (qr, qi)
}

/// One Aberth–Ehrlich update of root `K` of the complex degree-8 polynomial `(pr, pi)` (see
/// [`aberth8`]): the new root (the caller stores it); a root whose step is below
/// [`ABERTH_DONE`] of its size, or that hits a zero or a non-finite step, freezes.
#[inline(always)]
fn aberth_root<T: Real, const K: usize>(
    pr: &[T; 9],
    pi: &[T; 9],
    re: &[T; 8],
    im: &[T; 8],
    done: &mut [T::Mask; 8],
) -> (T, T) {
    let active = !done[K];
    if !T::any(active) {
        return (re[K], im[K]);
    }
    let one = pr[0].k(1.0);
    let zero = pr[0].k(0.0);
    let (zr, zi) = (re[K], im[K]);
    // p(z) and p'(z) by Horner, with fused multiply-adds (the first step written out).
    let mut vr = pr[8].mul_add(zr, (-pi[8]).mul_add(zi, pr[7]));
    let mut vi = pr[8].mul_add(zi, pi[8].mul_add(zr, pi[7]));
    let (mut dr, mut di) = (pr[8], pi[8]);
    for j in (0..7).rev() {
        let ndr = dr.mul_add(zr, (-di).mul_add(zi, vr));
        let ndi = dr.mul_add(zi, di.mul_add(zr, vi));
        dr = ndr;
        di = ndi;
        let nvr = vr.mul_add(zr, (-vi).mul_add(zi, pr[j]));
        let nvi = vr.mul_add(zi, vi.mul_add(zr, pi[j]));
        vr = nvr;
        vi = nvi;
    }
    let vzero = vr.mul_add(vr, vi * vi).le(zero);
    // The repulsion of the other seven roots, S = Σ 1/(z - z_j) = Σ conj(e_j)/|e_j|², with
    // one division per group of four and of three: 1/a = bcd/(abcd), ….
    let mut e = [[zero; 2]; 7];
    let mut a = [zero; 7];
    for m in 0..7 {
        let j = m + usize::from(m >= K);
        e[m] = [zr - re[j], zi - im[j]];
        a[m] = e[m][0].mul_add(e[m][0], e[m][1] * e[m][1]);
    }
    let (ab, cd) = (a[0] * a[1], a[2] * a[3]);
    let inv4 = one / (ab * cd);
    let (cdi, abi) = (cd * inv4, ab * inv4);
    let ef = a[4] * a[5];
    let inv3 = one / (ef * a[6]);
    let gi = a[6] * inv3;
    let ia = [a[1] * cdi, a[0] * cdi, a[3] * abi, a[2] * abi, a[5] * gi, a[4] * gi, ef * inv3];
    let (mut sr, mut si) = (zero, zero);
    for m in 0..7 {
        sr = e[m][0].mul_add(ia[m], sr);
        si = e[m][1].mul_add(ia[m], si);
    }
    let si = -si;
    // The Aberth step p / (p' - p·S): one division.
    let qr = dr - vr.mul_add(sr, -(vi * si));
    let qi = di - vr.mul_add(si, vi * sr);
    let inv = one / qr.mul_add(qr, qi * qi);
    let tr = vr.mul_add(qr, vi * qi) * inv;
    let ti = vi.mul_add(qr, -(vr * qi)) * inv;
    let finite = tr.is_finite() & ti.is_finite();
    let update = active & !vzero & finite;
    let small = tr.mul_add(tr, ti * ti).lt(pr[0].k(ABERTH_DONE * ABERTH_DONE) * (one + zr.mul_add(zr, zi * zi)));
    done[K] = done[K] | (active & (vzero | !finite | small));
    (T::select(update, zr - tr, zr), T::select(update, zi - ti, zi))
}

/// All eight complex roots `(re, im)` of the degree-8 polynomials `(pr, pi)` (complex
/// coefficients, lowest degree first, leading coefficient nonzero) by Aberth–Ehrlich iteration
/// (in two half-sweeps, even roots then odd) from the circle of radius [`START_RADIUS`], lane by lane the same
/// operations as on one `f64`: each lane's roots freeze on their own, so a batch gives the
/// per-pose roots bit for bit. The sweeps end when every root of every lane has frozen, after
/// at most [`ABERTH_SWEEPS`].
#[inline(always)]
fn aberth8<T: Real>(pr: &[T; 9], pi: &[T; 9], re: &mut [T; 8], im: &mut [T; 8]) {
    for k in 0..8 {
        let ang = std::f64::consts::TAU * (k as f64 + 0.25) / 8.0 + 0.4;
        re[k] = pr[0].k(START_RADIUS * ang.cos());
        im[k] = pr[0].k(START_RADIUS * ang.sin());
    }
    let mut done = [!pr[0].true_mask(); 8];
    for _ in 0..ABERTH_SWEEPS {
        // Two half-sweeps, even roots then odd roots: the four updates of a half-sweep are
        // independent (more work in flight than one root after another), and each uses the
        // other half's newest values.
        let even = [
            aberth_root::<T, 0>(pr, pi, re, im, &mut done),
            aberth_root::<T, 2>(pr, pi, re, im, &mut done),
            aberth_root::<T, 4>(pr, pi, re, im, &mut done),
            aberth_root::<T, 6>(pr, pi, re, im, &mut done),
        ];
        for (i, (r, m)) in even.into_iter().enumerate() {
            re[2 * i] = r;
            im[2 * i] = m;
        }
        let odd = [
            aberth_root::<T, 1>(pr, pi, re, im, &mut done),
            aberth_root::<T, 3>(pr, pi, re, im, &mut done),
            aberth_root::<T, 5>(pr, pi, re, im, &mut done),
            aberth_root::<T, 7>(pr, pi, re, im, &mut done),
        ];
        for (i, (r, m)) in odd.into_iter().enumerate() {
            re[2 * i + 1] = r;
            im[2 * i + 1] = m;
        }
        let mut all = done[0];
        for d in &done[1..] {
            all = all & *d;
        }
        if !T::any(!all) {
            break;
        }
    }
}

/// One branch's solutions per lane, slot by slot in root order (not yet compacted).
pub(crate) struct BranchLanes<T: Real> {
    /// The branch's position.
    pub p: V<T>,
    /// Per root slot: the orientation `(w, x, y, z)`, `w ≥ 0`.
    pub q: [[T; 4]; 8],
    /// Per root slot: whether it holds a solution (closes, and is no repeat of an earlier slot).
    pub ok: [T::Mask; 8],
    /// Per root slot: the solution's flags.
    pub st: [T::Bits; 8],
    /// Lanes that must be solved by [`fk_branch_scalar`] instead.
    pub fallback: T::Mask,
}

/// One position branch of all-solution FK per lane (`up` selects it): see the module docs.
#[inline(always)]
pub(crate) fn branch_lanes<T: Real>(g: &Geometry, inp: &[T; 6], up: T::Mask) -> BranchLanes<T> {
    let d = g.derived();
    let x = inp[0];
    let c = |v: f64| x.k(v);
    let (zero, one, nan) = (c(0.0), c(1.0), c(f64::NAN));
    let never = !x.true_mask();
    let (p, st_pos) = position_lanes(d, [inp[0], inp[1], inp[2]], up);
    let (w, min_ua) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
    let live = !p[0].is_nan() & min_ua.ge(c(SINGULAR_EPS));
    let mut out = BranchLanes { p, q: [[nan; 4]; 8], ok: [never; 8], st: [x.zero_bits(); 8], fallback: never };
    if !T::any(live) {
        return out;
    }
    let o = orient_setup(d, &w);
    // The resultant on the unit circle: a real root T is z = e^{it}, and t = π (T = ∞) is
    // z = -1, an ordinary root. Lanes whose z-polynomial loses its leading term (roots at
    // T = ±i, never seen) or whose resultant vanishes go to the fallback.
    let (qr, qi) = to_circle(&o.p);
    let mut big = zero;
    for k in 0..9 {
        big = big.max(qr[k].abs()).max(qi[k].abs());
    }
    let lead_ok = qr[8].abs().max(qi[8].abs()).ge(c(1e-13) * big);
    let solve = live & o.ok & lead_ok;
    out.fallback = live & !solve;
    if !T::any(solve) {
        return out;
    }
    // Lanes that are not solved here carry z^8 - 1 (cheap, well-separated roots).
    let (mut pr, mut pi) = ([zero; 9], [zero; 9]);
    for j in 0..9 {
        let idle = c(match j {
            0 => -1.0,
            8 => 1.0,
            _ => 0.0,
        });
        pr[j] = T::select(solve, qr[j], idle);
        pi[j] = T::select(solve, qi[j], zero);
    }
    let (mut re, mut im) = ([zero; 8], [zero; 8]);
    aberth8(&pr, &pi, &mut re, &mut im);

    let base = st_pos | input_limit_bits(g, inp);
    let mut uw = [[zero; 3]; 3];
    for i in 0..3 {
        let (_, u, _, _, _) = limb_frame(d, i, p);
        uw[i] = cross(u, w[i]);
    }
    let w1 = w[0];
    let n1 = o.n1;
    let lin = |mm: &[[T; 3]; 3], ct: T, st: T| -> [T; 3] {
        let f = |k: usize| ct.mul_add(mm[0][k], st.mul_add(mm[1][k], mm[2][k]));
        [f(0), f(1), f(2)]
    };
    for k in 0..8 {
        let (zr, zi) = (re[k], im[k]);
        // z = e^{i(t + iε)}: a root is a candidate when |ε| = |ln|z|| ≲ REAL_ROOT.
        let r2 = zr.mul_add(zr, zi * zi);
        let real = solve & (r2 - one).abs().le(c(2.0 * REAL_ROOT));
        if !T::any(real) {
            continue;
        }
        let kr = one / T::select(real, r2, one).sqrt();
        let (ct, st) = (T::select(real, zr * kr, one), T::select(real, zi * kr, zero));
        // The angle s about n1 from constraints 2 and 3, linear in (cos s, sin s).
        let [p2, q2, r2] = lin(&o.m[0], ct, st);
        let [p3, q3, r3] = lin(&o.m[1], ct, st);
        let det = p2 * q3 - q2 * p3;
        let norm_prod = (p2.abs() + q2.abs()) * (p3.abs() + q3.abs());
        let pair_ok = det.abs().gt(c(1e-6) * norm_prod) & norm_prod.gt(zero);
        out.fallback = out.fallback | (real & !pair_ok);
        // (cos s, sin s) = sign(det) (a, b) / |(a, b)|, kept unnormalised for the half angle.
        let sgn = T::select(det.lt(zero), -one, one);
        let (a, b) = (sgn * (q2 * r3 - r2 * q3), sgn * (r2 * p3 - p2 * r3));
        let rho = a.mul_add(a, b * b).sqrt();
        // R = R(w1, t) R(n1, s) R_b as quaternions.
        let (g0, g1) = half_angle(ct, st);
        let qt = [g0, g1 * w1[0], g1 * w1[1], g1 * w1[2]];
        let (h0, h1) = half_angle_of(a, b, rho);
        let qs = [h0, h1 * n1[0], h1 * n1[1], h1 * n1[2]];
        let mut q = quat_mul(quat_mul(qt, qs), o.qb);
        // SO(3) Newton on the three closures.
        let mut active = real & pair_ok;
        for _ in 0..POLISH_STEPS {
            if !T::any(active) {
                break;
            }
            let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
            let (f, rows) = closures(d, &r, &w);
            let res = f[0].abs().max(f[1].abs()).max(f[2].abs());
            active = active & res.ge(c(1e-15));
            let (dl, det) = solve3(&rows, [-f[0], -f[1], -f[2]]);
            let len = math::norm(dl);
            active = active & det.abs().ge(c(1e-14)) & len.is_finite();
            // Steps are clamped to 0.5 rad per axis (far candidates stay in their basin).
            let lim = c(0.5);
            let qn = quat_step(q, [dl[0].max(-lim).min(lim), dl[1].max(-lim).min(lim), dl[2].max(-lim).min(lim)]);
            for i in 0..4 {
                q[i] = T::select(active, qn[i], q[i]);
            }
            // After a step below 1e-9 rad the error is ~its square: the lane is done.
            active = active & len.ge(c(POLISH_DONE));
        }
        let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
        let (f, rows) = closures(d, &r, &w);
        let res = f[0].abs().max(f[1].abs()).max(f[2].abs());
        let sign = T::select(q[0].lt(zero), -one, one);
        let q = [q[0] * sign, q[1] * sign, q[2] * sign, q[3] * sign];
        let mut ok = real & pair_ok & res.le(c(FK_ACCEPT_RESIDUAL));
        for j in 0..k {
            let prev = out.q[j];
            let (mut dm, mut dp) = (zero, zero);
            for i in 0..4 {
                dm = dm.max((q[i] - prev[i]).abs());
                dp = dp.max((q[i] + prev[i]).abs());
            }
            ok = ok & !(out.ok[j] & dm.min(dp).lt(c(SAME_SOLUTION)));
        }
        let mut st = base
            | T::bits_if(
                math::det3(rows[0], rows[1], rows[2]).abs().lt(c(SINGULAR_EPS)),
                Status::ORIENTATION_SINGULAR.0,
            );
        for i in 0..3 {
            let v = math::mat_vec(&r, math::splat3(x, d.vp[i]));
            st = st | T::bits_if(dot(v, uw[i]).abs().lt(c(SINGULAR_EPS)), Status::INVERSE_SINGULAR.0);
        }
        out.q[k] = q;
        out.ok[k] = ok;
        out.st[k] = st;
    }
    out
}

impl Geometry {
    /// Every real assembly mode of the inputs: both position branches, all (≤ 8 each)
    /// orientations (model.md §5).
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose};
    /// let g = Geometry::default();
    /// let sol = g.fk_all(&g.ik(&Pose::home()).inputs);
    /// assert_eq!(sol.modes.len(), 16);
    /// assert!(sol.modes.iter().any(|m| m.pose.orientation.angle() < 1e-9));
    /// ```
    pub fn fk_all(&self, inputs: &Inputs) -> FkSolutions {
        let inp = inputs.to_array();
        let mut modes = Vec::with_capacity(16);
        let mut buf = [([0.0; 7], Status::OK); 8];
        for (up, branch) in [(true, Branch::Up), (false, Branch::Down)] {
            let n = fk_branch(self, &inp, up, &mut buf);
            for (x, st) in buf.iter().take(n) {
                let pose = to_pose([x[0], x[1], x[2]], [x[3], x[4], x[5], x[6]]);
                modes.push(AssemblyMode { branch, pose, status: *st });
            }
        }
        let mut status = input_limit_flags(self, &inp);
        if !inp.iter().all(|x| x.is_finite()) {
            status |= Status::INVALID_INPUT;
        }
        if modes.is_empty() {
            status |= Status::NO_ASSEMBLY;
        }
        FkSolutions { modes, status }
    }
}

// ---------------------------------------------------------------------------------------
// The fallback: one input and branch with every special case.

/// Rotation matrix (row-major) about the unit axis `k` by angle `t` (Rodrigues).
fn axis_angle(k: V3, c: f64, s: f64) -> [V3; 3] {
    let t = 1.0 - c;
    [
        [c + t * k[0] * k[0], t * k[0] * k[1] - s * k[2], t * k[0] * k[2] + s * k[1]],
        [t * k[0] * k[1] + s * k[2], c + t * k[1] * k[1], t * k[1] * k[2] - s * k[0]],
        [t * k[0] * k[2] - s * k[1], t * k[1] * k[2] + s * k[0], c + t * k[2] * k[2]],
    ]
}

fn mat_mul(a: &[V3; 3], b: &[V3; 3]) -> [V3; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

/// Newton polish of `R` on the three closures with the exact exponential update.
/// Returns the polished rotation and its residual.
fn polish(d: &Derived, w: &[V3; 3], mut r: [V3; 3]) -> ([V3; 3], f64) {
    for _ in 0..30 {
        let (f, rows) = closures(d, &r, w);
        let res = f[0].abs().max(f[1].abs()).max(f[2].abs());
        if res < 1e-15 {
            return (r, res);
        }
        let (dl, det) = solve3(&rows, [-f[0], -f[1], -f[2]]);
        if !det.is_finite() || det.abs() < 1e-14 {
            return (r, res);
        }
        let len = math::norm(dl);
        if !len.is_finite() {
            return (r, res);
        }
        let len_c = len.min(0.5);
        if len > 0.0 {
            let k = math::scale(1.0 / len, dl);
            r = mat_mul(&axis_angle(k, len_c.cos(), len_c.sin()), &r);
        }
        if len < 1e-16 {
            break;
        }
    }
    let (f, _) = closures(d, &r, w);
    (r, f[0].abs().max(f[1].abs()).max(f[2].abs()))
}

/// The orientations of one set-up branch from the complex roots `(re, im)` of its resultant
/// of degree `deg`: each real(ish) root, and `t = π` (`T = ∞`) when leading terms vanish,
/// gives the angle about `w1`; the second angle follows from constraints 2 and 3, or, where
/// they are near parallel, from each alone (two candidates each); every candidate is polished
/// and kept if it closes. Returns how many were written to `out`.
fn orient_finish(
    d: &Derived,
    w: &[V3; 3],
    o: &OrientSetup<f64>,
    deg: usize,
    re: &[f64; 8],
    im: &[f64; 8],
    out: &mut [[f64; 4]; 8],
) -> usize {
    let rb = math::quat_to_mat(o.qb[0], o.qb[1], o.qb[2], o.qb[3]);
    let (n1, m) = (o.n1, o.m);
    let w1 = w[0];
    let mut ts: [(f64, f64); 9] = [(0.0, 0.0); 9];
    let mut nt = 0;
    for k in 0..deg {
        let (zr, zi) = (re[k], im[k]);
        if zi.abs() <= REAL_ROOT * (1.0 + (zr * zr + zi * zi).sqrt()) {
            let den = 1.0 + zr * zr;
            ts[nt] = ((1.0 - zr * zr) / den, 2.0 * zr / den);
            nt += 1;
        }
    }
    if deg < 8 {
        ts[nt] = (-1.0, 0.0);
        nt += 1;
    }
    let mut count = 0usize;
    let mut push = |r: [V3; 3], out: &mut [[f64; 4]; 8]| {
        let (r, resid) = polish(d, w, r);
        if resid > FK_ACCEPT_RESIDUAL {
            return;
        }
        let q = math::mat_to_quat(&r);
        if !q.iter().all(|x| x.is_finite()) {
            return;
        }
        for o in out.iter().take(count) {
            let dm = (0..4).map(|k| (o[k] - q[k]).abs()).fold(0.0, f64::max);
            let dp = (0..4).map(|k| (o[k] + q[k]).abs()).fold(0.0, f64::max);
            if dm.min(dp) < SAME_SOLUTION {
                return;
            }
        }
        if count < 8 {
            out[count] = q;
            count += 1;
        }
    };
    for &(ct, st) in ts.iter().take(nt) {
        let f = [ct, st, 1.0];
        let lin = |mm: &[[f64; 3]; 3]| -> [f64; 3] {
            std::array::from_fn(|k| f[0] * mm[0][k] + f[1] * mm[1][k] + f[2] * mm[2][k])
        };
        let [p2, q2, r2] = lin(&m[0]);
        let [p3, q3, r3] = lin(&m[1]);
        let det = p2 * q3 - q2 * p3;
        let mut ss: [(f64, f64); 4] = [(0.0, 0.0); 4];
        let mut ns = 0;
        let norm_prod = (p2.abs() + q2.abs()) * (p3.abs() + q3.abs());
        if det.abs() > 1e-6 * norm_prod && norm_prod > 0.0 {
            let c = (-r2 * q3 + q2 * r3) / det;
            let s = (-p2 * r3 + r2 * p3) / det;
            let n = (c * c + s * s).sqrt();
            ss[ns] = (c / n, s / n);
            ns += 1;
        }
        // The two roots of each single equation when the pair is ill-conditioned.
        if ns == 0 {
            for (p, q, r) in [(p2, q2, r2), (p3, q3, r3)] {
                let n = (p * p + q * q).sqrt();
                if n > 0.0 {
                    let base = q.atan2(p);
                    let g = (-r / n).clamp(-1.0, 1.0).acos();
                    for sgn in [1.0, -1.0] {
                        let a = base + sgn * g;
                        ss[ns] = (a.cos(), a.sin());
                        ns += 1;
                    }
                }
            }
        }
        for &(cs, sn) in ss.iter().take(ns) {
            let r = mat_mul(&axis_angle(w1, ct, st), &mat_mul(&axis_angle(n1, cs, sn), &rb));
            push(r, out);
        }
    }
    count
}

/// One branch's assembly modes for one input, every special case handled, written into `out`
/// as `(pose array, status)`; returns how many.
pub(crate) fn fk_branch_scalar(g: &Geometry, inp: &[f64; 6], up: bool, out: &mut [([f64; 7], Status); 8]) -> usize {
    let d = g.derived();
    let (p, st) = position_lanes::<f64>(d, [inp[0], inp[1], inp[2]], up);
    let st = Status(st);
    if st.intersects(Status::NO_ASSEMBLY) {
        return 0;
    }
    let (w, min_ua) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
    if !(min_ua >= SINGULAR_EPS) {
        return 0;
    }
    let o = orient_setup(d, &w);
    let mut deg = if o.p.iter().all(|&c| c == 0.0) { 0 } else { 8 };
    while deg > 0 && o.p[deg].abs() < 1e-13 {
        deg -= 1;
    }
    let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
    if deg > 0 {
        let lead = o.p[deg];
        let bound = o.p[..deg].iter().fold(0.0f64, |a, c| a.max((c / lead).abs()));
        let gm = (o.p[0] / lead).abs().powf(1.0 / deg as f64);
        let radius = if gm > 0.0 && gm.is_finite() { gm } else { 1.0 + bound }.clamp(1e-3, 1e8);
        aberth::<f64>(&o.p, deg, radius, &mut re, &mut im);
    }
    let mut qs = [[0.0; 4]; 8];
    let n = orient_finish(d, &w, &o, deg, &re, &im, &mut qs);
    let base = st | Status(input_limit_bits::<f64>(g, inp));
    let uw: [V3; 3] = std::array::from_fn(|i| {
        let (_, u, _, _, _) = limb_frame(d, i, p);
        cross(u, w[i])
    });
    for k in 0..n {
        let q = qs[k];
        let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
        let (_, rows) = closures(d, &r, &w);
        let mut s = base;
        s.set_if(math::det3(rows[0], rows[1], rows[2]).abs() < SINGULAR_EPS, Status::ORIENTATION_SINGULAR);
        for i in 0..3 {
            let v = math::mat_vec(&r, d.vp[i]);
            s.set_if(dot(v, uw[i]).abs() < SINGULAR_EPS, Status::INVERSE_SINGULAR);
        }
        out[k] = ([p[0], p[1], p[2], q[0], q[1], q[2], q[3]], s);
    }
    n
}

/// One lane's branch result, taken out of the registers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BranchOut {
    pub p: V3,
    pub q: [[f64; 4]; 8],
    pub ok: [bool; 8],
    pub st: [u32; 8],
    pub fallback: bool,
}

/// One branch of one input's assembly modes from its lane's result (`b`), or from the
/// fallback when the lane asks for it, written into `out`; returns how many.
pub(crate) fn emit(g: &Geometry, inp: &[f64; 6], up: bool, b: &BranchOut, out: &mut [([f64; 7], Status); 8]) -> usize {
    if b.fallback {
        return fk_branch_scalar(g, inp, up, out);
    }
    let mut n = 0;
    for k in 0..8 {
        if b.ok[k] {
            let q = b.q[k];
            out[n] = ([b.p[0], b.p[1], b.p[2], q[0], q[1], q[2], q[3]], Status(b.st[k]));
            n += 1;
        }
    }
    n
}

/// One branch's assembly modes for one input through the lane pipeline on `f64` (call it
/// inside a dispatch: see [`fk_branch`]).
#[inline(always)]
pub(crate) fn fk_branch_f64(g: &Geometry, inp: &[f64; 6], up: bool, out: &mut [([f64; 7], Status); 8]) -> usize {
    let b = branch_lanes::<f64>(g, inp, up);
    let b = BranchOut { p: b.p, q: b.q, ok: b.ok, st: b.st, fallback: b.fallback };
    emit(g, inp, up, &b, out)
}

/// One branch's assembly modes for one input through the lane pipeline (`T = f64`), inside
/// a dispatch like the batch, so that its fused multiply-adds are instructions.
pub(crate) fn fk_branch(g: &Geometry, inp: &[f64; 6], up: bool, out: &mut [([f64; 7], Status); 8]) -> usize {
    struct One<'a> {
        g: &'a Geometry,
        inp: &'a [f64; 6],
        up: bool,
        out: &'a mut [([f64; 7], Status); 8],
    }
    impl pulp::WithSimd for One<'_> {
        type Output = usize;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) -> usize {
            fk_branch_f64(self.g, self.inp, self.up, self.out)
        }
    }
    pulp::Arch::new().dispatch(One { g, inp, up, out })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fallback_finds_the_modes_of_the_lane_pipeline() {
        // The fallback serves inputs the lanes hand over (rare: no test input reaches it by
        // chance), so it is checked here against the lanes on ordinary inputs, both branches.
        let g = Geometry::default();
        let poses = crate::sample::sample_poses(60, 9, 150.0, 1.0);
        let mut rng = crate::sample::SplitMix(5);
        let mut compared = 0;
        for (i, pose) in poses.iter().enumerate() {
            let mut x = g.ik(pose).inputs.to_array();
            if i % 2 == 1 {
                for v in &mut x[3..] {
                    *v = rng.uniform(-3.0, 3.0);
                }
            }
            for up in [true, false] {
                let (mut a, mut b) = ([([0.0; 7], Status::OK); 8], [([0.0; 7], Status::OK); 8]);
                let na = fk_branch(&g, &x, up, &mut a);
                let nb = fk_branch_scalar(&g, &x, up, &mut b);
                assert_eq!(na, nb, "input {i} up {up}: {x:?}");
                for (pa, sa) in a.iter().take(na) {
                    let same = b.iter().take(nb).any(|(pb, sb)| {
                        let dp = (0..3).all(|k| (pa[k] - pb[k]).abs() < 1e-9);
                        let dq = (3..7).all(|k| (pa[k] - pb[k]).abs() < 1e-9);
                        dp && dq && sa == sb
                    });
                    assert!(same, "input {i} up {up}: lane mode {pa:?} not found by the fallback");
                }
                compared += na;
            }
        }
        assert!(compared > 300, "{compared}");
    }
}
