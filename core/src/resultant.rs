//! The spherical sub-problem of one FK branch as one polynomial (model.md §5), and its roots:
//! the degree-8 resultant in `T = tan(t/2)`, the same polynomial in `z = e^{it}` (real roots on
//! the unit circle), and Aberth–Ehrlich iteration for a register of them. Below
//! [`crate::orient`], which turns the roots into orientations.

use crate::lanes::Real;
use crate::limb::Derived;
use crate::math::{self, V, cross, dot};

/// An Aberth step below this fraction of its root's size freezes the root: convergence is
/// cubic, so the step taken leaves an error ~its cube, and the polish supplies the rest.
const ABERTH_DONE: f64 = 1e-6;

/// Most Aberth–Ehrlich sweeps.
const ABERTH_SWEEPS: usize = 100;

/// The radius of the Aberth start circle in `z` (real roots lie on the unit circle; a start on
/// it would keep every iterate there, by the polynomial's symmetry `z ↔ 1/z̄`).
const START_RADIUS: f64 = 1.05;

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

/// The spherical sub-problem of one branch reduced to one polynomial, per lane: the frame
/// (`R_b` as a quaternion, the cone point `n1`), the bilinear forms of constraints 2 and 3,
/// and their resultant in `T = tan(t/2)`, scaled to a largest coefficient of 1.
pub(crate) struct OrientSetup<T: Real> {
    pub(crate) qb: [T; 4],
    pub(crate) n1: V<T>,
    pub(crate) m: [[[T; 3]; 3]; 2],
    /// The resultant (lowest degree first).
    pub(crate) p: [T; 9],
    /// Lanes whose resultant is finite and not identically zero.
    pub(crate) ok: T::Mask,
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
pub(crate) fn to_circle<T: Real>(p: &[T; 9]) -> ([T; 9], [T; 9]) {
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
/// [`ABERTH_DONE`] of its size (a zero of `p` gives a zero step), or whose step is not
/// finite, freezes.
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
    // (A root where p = 0 takes a zero step and freezes as small; where p' - pS = 0 too the
    // step is not finite and it freezes unchanged.)
    let finite = tr.is_finite() & ti.is_finite();
    let update = active & finite;
    let small = tr.mul_add(tr, ti * ti).lt(pr[0].k(ABERTH_DONE * ABERTH_DONE) * (one + zr.mul_add(zr, zi * zi)));
    done[K] = done[K] | (active & (!finite | small));
    (T::select(update, zr - tr, zr), T::select(update, zi - ti, zi))
}

/// All eight complex roots `(re, im)` of the degree-8 polynomials `(pr, pi)` (complex
/// coefficients, lowest degree first, leading coefficient nonzero) by Aberth–Ehrlich iteration
/// (in two half-sweeps, even roots then odd) from [`circle_start`], lane by lane the same
/// operations as on one `f64`: each lane's roots freeze on their own, so a batch gives the
/// per-pose roots bit for bit. The sweeps end when every root of every lane has frozen, after
/// at most [`ABERTH_SWEEPS`].
#[inline(always)]
pub(crate) fn aberth8<T: Real>(pr: &[T; 9], pi: &[T; 9], re: &mut [T; 8], im: &mut [T; 8]) {
    let start = circle_start();
    for k in 0..8 {
        re[k] = pr[0].k(start[k][0]);
        im[k] = pr[0].k(start[k][1]);
    }
    let mut done = [!pr[0].true_mask(); 8];
    for _ in 0..ABERTH_SWEEPS {
        // Two half-sweeps, even roots then odd roots: the four updates of a half-sweep are
        // independent (more work in flight than one root after another), and each uses the
        // other half's newest values.
        half_sweep::<T, 0, 2, 4, 6>(pr, pi, re, im, &mut done);
        half_sweep::<T, 1, 3, 5, 7>(pr, pi, re, im, &mut done);
        let mut all = done[0];
        for d in &done[1..] {
            all = all & *d;
        }
        if !T::any(!all) {
            break;
        }
    }
}

/// Updates roots `A, B, C, D` from the same old values (see [`aberth_root`]), then stores them.
#[inline(always)]
fn half_sweep<T: Real, const A: usize, const B: usize, const C: usize, const D: usize>(
    pr: &[T; 9],
    pi: &[T; 9],
    re: &mut [T; 8],
    im: &mut [T; 8],
    done: &mut [T::Mask; 8],
) {
    let new = [
        aberth_root::<T, A>(pr, pi, re, im, done),
        aberth_root::<T, B>(pr, pi, re, im, done),
        aberth_root::<T, C>(pr, pi, re, im, done),
        aberth_root::<T, D>(pr, pi, re, im, done),
    ];
    for (k, (r, m)) in [A, B, C, D].into_iter().zip(new) {
        re[k] = r;
        im[k] = m;
    }
}

/// The relative rounding allowed for in a Horner evaluation of `p`: `|fl(p(z)) - p(z)|` is
/// below this times `Σ |p_j| |z|^j` (the standard bound for degree 8 in complex arithmetic is
/// about `32 ε` = 7e-15).
const HORNER_ROUNDING: f64 = 1e-14;

/// The squared inclusion radius of each root approximation `z_k = (re[k], im[k])` of the
/// complex polynomial `(pr, pi)` of degree `deg` (lowest degree first, leading coefficient
/// nonzero). The radius is `ρ_k = deg (|p(z_k)| + δ_k) / (|p_deg| Π_{j≠k} |z_k - z_j|)`: the
/// Weierstrass correction's length times the degree, with `δ_k` the rounding of `p(z_k)`.
/// It is returned as the bound `ρ_k² ≤ 2 deg² (|p(z_k)|² + δ_k²) / (|p_deg|² Π |z_k - z_j|²)`:
/// one division and one square root (`|z_k|`, for `δ_k`) per root.
///
/// Whatever the approximations, every root of `p` lies in the union of the disks
/// `|z - z_k| ≤ ρ_k`, and a connected group of `m` disks holds exactly `m` roots
/// (Gerschgorin's theorems on the matrix `diag(z) - 1 W^T` whose eigenvalues are the roots:
/// Braess–Hadeler; Bini–Fiorentino, Numer. Algorithms 23, 2000, §3). So a root on the unit
/// circle lies in a disk that reaches the circle, and a disk that does not reach it holds no
/// root on it. Two equal approximations give an infinite radius.
#[inline(always)]
pub(crate) fn inclusion_radii2<T: Real>(pr: &[T; 9], pi: &[T; 9], deg: usize, re: &[T; 8], im: &[T; 8]) -> [T; 8] {
    let mut rho2 = [pr[0].k(f64::INFINITY); 8];
    for (k, r) in rho2.iter_mut().enumerate().take(deg) {
        *r = inclusion_radius2(pr, pi, deg, re, im, k);
    }
    rho2
}

/// The squared inclusion radius of root `k` alone (see [`inclusion_radii2`]).
#[inline(always)]
pub(crate) fn inclusion_radius2<T: Real>(
    pr: &[T; 9],
    pi: &[T; 9],
    deg: usize,
    re: &[T; 8],
    im: &[T; 8],
    k: usize,
) -> T {
    let (zr, zi) = (re[k], im[k]);
    let r2 = zr.mul_add(zr, zi * zi);
    let za = r2.sqrt();
    let (mut vr, mut vi, mut va) = (pr[deg], pi[deg], pr[deg].abs() + pi[deg].abs());
    for j in (0..deg).rev() {
        let nvr = vr.mul_add(zr, (-vi).mul_add(zi, pr[j]));
        let nvi = vr.mul_add(zi, vi.mul_add(zr, pi[j]));
        vr = nvr;
        vi = nvi;
        va = va.mul_add(za, pr[j].abs() + pi[j].abs());
    }
    let mut dist2 = pr[deg].mul_add(pr[deg], pi[deg] * pi[deg]);
    for j in 0..deg {
        if j != k {
            let (er, ei) = (zr - re[j], zi - im[j]);
            dist2 = dist2 * er.mul_add(er, ei * ei);
        }
    }
    let delta = va * pr[0].k(HORNER_ROUNDING);
    pr[0].k(2.0 * (deg * deg) as f64) * vr.mul_add(vr, vi.mul_add(vi, delta * delta)) / dist2
}

/// Whether the disk of squared radius `rho2` about `z = (zr, zi)` reaches the unit circle, by
/// `(|z| - 1)² = (|z|² - 1)² / (|z| + 1)² ≤ ρ²` with `(|z| + 1)² ≤ 2 (|z|² + 1)` (no square
/// root; a NaN radius counts as reaching it).
#[inline(always)]
pub(crate) fn reaches_circle<T: Real>(zr: T, zi: T, rho2: T) -> T::Mask {
    let r2 = zr.mul_add(zr, zi * zi);
    let one = zr.k(1.0);
    let off = r2 - one;
    // The radius with a margin for its own rounding (a few ulps).
    !(off * off).gt(rho2 * (r2 + one) * zr.k(2.0 * (1.0 + 1e-12)))
}

/// Eight points on the circle of radius [`START_RADIUS`], turned off the axes.
fn circle_start() -> [[f64; 2]; 8] {
    std::array::from_fn(|k| {
        let ang = std::f64::consts::TAU * (k as f64 + 0.25) / 8.0 + 0.4;
        [START_RADIUS * ang.cos(), START_RADIUS * ang.sin()]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::SplitMix;

    /// The monic polynomial with the given complex roots (lowest degree first).
    fn from_roots(roots: &[[f64; 2]; 8]) -> ([f64; 9], [f64; 9]) {
        let (mut pr, mut pi) = ([0.0; 9], [0.0; 9]);
        pr[0] = 1.0;
        for (n, r) in roots.iter().enumerate() {
            // p ← p · (z - r), degree n → n + 1.
            for j in (0..=n + 1).rev() {
                let (lr, li) = if j > 0 { (pr[j - 1], pi[j - 1]) } else { (0.0, 0.0) };
                let (cr, ci) = if j <= n { (pr[j], pi[j]) } else { (0.0, 0.0) };
                pr[j] = lr - (r[0] * cr - r[1] * ci);
                pi[j] = li - (r[0] * ci + r[1] * cr);
            }
        }
        (pr, pi)
    }

    /// Roots of the kind the resultant has: some on the unit circle (simple, or in a close
    /// pair), the rest in pairs `z`, `1/z̄` off it.
    fn sample_roots(rng: &mut SplitMix) -> [[f64; 2]; 8] {
        let mut roots = [[0.0; 2]; 8];
        let on = 2 * (rng.uniform(0.0, 4.99) as usize);
        let polar = |r: f64, t: f64| [r * t.cos(), r * t.sin()];
        let mut k = 0;
        while k < on {
            let t = rng.uniform(-3.1, 3.1);
            roots[k] = polar(1.0, t);
            // Every other pair on the circle is a close pair (two modes about to merge).
            let gap = if k % 4 == 0 { 10f64.powf(rng.uniform(-6.0, -2.0)) } else { rng.uniform(0.3, 1.0) };
            roots[k + 1] = polar(1.0, t + gap);
            k += 2;
        }
        while k < 8 {
            let (r, t) = (1.0 + 10f64.powf(rng.uniform(-5.0, 2.0)), rng.uniform(-3.1, 3.1));
            roots[k] = polar(r, t);
            roots[k + 1] = polar(1.0 / r, t);
            k += 2;
        }
        roots
    }

    #[test]
    fn every_root_on_the_circle_lies_in_a_disk_that_reaches_it() {
        // Approximations from exact to poor (a perturbation of 1e-12 to 0.3, and some pairs
        // swapped out for one root twice): whatever they are, each root on the circle must lie
        // in some disk that reaches the circle, with the radius computed from the rounded
        // coefficients.
        let mut rng = SplitMix(11);
        let mut cases = 0;
        for _ in 0..3000 {
            let roots = sample_roots(&mut rng);
            let (pr, pi) = from_roots(&roots);
            let noise = 10f64.powf(rng.uniform(-12.0, -0.5));
            let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
            for k in 0..8 {
                re[k] = roots[k][0] + noise * rng.uniform(-1.0, 1.0);
                im[k] = roots[k][1] + noise * rng.uniform(-1.0, 1.0);
            }
            if rng.uniform(0.0, 1.0) < 0.2 {
                // One root approximated twice, its neighbour not at all.
                re[1] = re[0] + noise * 0.1;
                im[1] = im[0];
            }
            let rho = inclusion_radii2(&pr, &pi, 8, &re, &im);
            for root in roots.iter().filter(|r| (r[0].hypot(r[1]) - 1.0).abs() < 1e-15) {
                let covered = (0..8).any(|k| {
                    let d = (root[0] - re[k]).hypot(root[1] - im[k]);
                    d * d <= rho[k] && reaches_circle(re[k], im[k], rho[k])
                });
                assert!(covered, "root {root:?} of {roots:?} not in a reaching disk: {re:?} {im:?} {rho:?}");
                cases += 1;
            }
        }
        assert!(cases > 5000, "{cases}");
    }

    #[test]
    fn converged_roots_off_the_circle_are_certainly_off_it() {
        // From Aberth's own approximations: each disk holds a root; a root on the circle
        // reaches it; a root off it does not, wherever it is farther off than the rounding of
        // p lets any method tell (the radius that rounding alone gives at the exact root, from
        // its distances to the other roots).
        let mut rng = SplitMix(12);
        let (mut on, mut off, mut too_close) = (0, 0, 0);
        for _ in 0..2000 {
            let roots = sample_roots(&mut rng);
            let (pr, pi) = from_roots(&roots);
            let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
            aberth8(&pr, &pi, &mut re, &mut im);
            let rho = inclusion_radii2(&pr, &pi, 8, &re, &im);
            for k in 0..8 {
                let (z, r) = ([re[k], im[k]], re[k].hypot(im[k]));
                let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                let (near, t) = roots
                    .iter()
                    .map(|&t| (dist(t, z), t))
                    .fold((f64::INFINITY, z), |a, b| if b.0 < a.0 { b } else { a });
                assert!(near * near <= rho[k], "{k}: approximation {near:e} from a root, radius {:e}", rho[k].sqrt());
                let others: f64 = roots.iter().map(|&u| dist(u, t)).filter(|&d| d > 0.0).product();
                let mag: f64 = (0..9).map(|j| pr[j].hypot(pi[j]) * r.powi(j as i32)).sum();
                let floor = 8.0 * HORNER_ROUNDING * mag / others;
                let (rho, floor) = (rho[k].sqrt(), floor * 2.0);
                if (r - 1.0).abs() < 1e-9 {
                    assert!(reaches_circle(re[k], im[k], rho * rho));
                    on += 1;
                } else if (t[0].hypot(t[1]) - 1.0).abs() > 10.0 * floor + 1e-7 {
                    assert!(
                        !reaches_circle(re[k], im[k], rho * rho),
                        "{roots:?}: |z| = {r}, radius {rho:e}, floor {floor:e}"
                    );
                    off += 1;
                } else if (t[0].hypot(t[1]) - 1.0).abs() > 1e-9 {
                    too_close += 1;
                }
            }
        }
        eprintln!("{on} on the circle, {off} certainly off, {too_close} off by less than rounding resolves");
        assert!(on > 4000 && off > 4000 && too_close < off / 10, "{on} {off} {too_close}");
    }
}
