//! The spherical sub-problem of one FK branch as one polynomial (model.md §5), and its roots:
//! the degree-8 resultant in `T = tan(t/2)`, the same polynomial in `z = e^{it}` (real roots on
//! the unit circle), and Aberth–Ehrlich iteration for a register of them, from starts read off
//! samples of each polynomial on the circle ([`sampled_start`]). Below [`crate::orient`], which
//! turns the roots into orientations.

use crate::lanes::{MAX_LANES, Real};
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
/// (in two half-sweeps, even roots then odd) from the eight distinct starts in `(re, im)`
/// ([`sampled_start`] or [`circle_start_lanes`]), lane by lane the same operations as on one
/// `f64`: each lane's roots freeze on their own, so a batch gives the per-pose roots bit for
/// bit. The sweeps end when every root of every lane has frozen, after at most
/// [`ABERTH_SWEEPS`]; returns how many it took.
#[inline(always)]
pub(crate) fn aberth8<T: Real>(pr: &[T; 9], pi: &[T; 9], re: &mut [T; 8], im: &mut [T; 8]) -> usize {
    let mut done = [!pr[0].true_mask(); 8];
    for sweep in 1..=ABERTH_SWEEPS {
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
            return sweep;
        }
    }
    ABERTH_SWEEPS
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

/// Eight points on the circle of radius [`START_RADIUS`], turned off the axes: Aberth's start
/// where the samples give none (see [`sampled_start`]).
const CIRCLE_START: [[f64; 2]; 8] = {
    let mut z = [[0.0; 2]; 8];
    let mut k = 0;
    while k < 8 {
        let (s, c) = const_sin_cos(std::f64::consts::TAU * (k as f64 + 0.25) / 8.0 + 0.4);
        z[k] = [START_RADIUS * c, START_RADIUS * s];
        k += 1;
    }
    z
};

/// [`CIRCLE_START`] in every lane.
#[inline(always)]
pub(crate) fn circle_start_lanes<T: Real>(x: T) -> ([T; 8], [T; 8]) {
    let (mut re, mut im) = ([x; 8], [x; 8]);
    for k in 0..8 {
        re[k] = x.k(CIRCLE_START[k][0]);
        im[k] = x.k(CIRCLE_START[k][1]);
    }
    (re, im)
}

/// `(sin x, cos x)` at compile time, by their Taylor series (for `|x| ≤ 2π`; the tables below
/// are starting points, so their last bits do not matter, only that they are fixed).
const fn const_sin_cos(x: f64) -> (f64, f64) {
    let x = if x > std::f64::consts::PI { x - std::f64::consts::TAU } else { x };
    let (mut s, mut c) = (0.0, 0.0);
    let (mut ts, mut tc) = (x, 1.0);
    let mut n = 0;
    while n < 30 {
        s += ts;
        c += tc;
        let a = (2 * n + 2) as f64;
        ts = -ts * x * x / (a * (a + 1.0));
        tc = -tc * x * x / ((a - 1.0) * a);
        n += 1;
    }
    (s, c)
}

/// Samples of each resultant on the unit circle, for Aberth's starts: `t_k = 2πk / SAMPLES`.
const SAMPLES: usize = 32;
// The per-lane flags over the samples are the bits of a `u32`.
const _: () = assert!(SAMPLES == u32::BITS as usize);

/// The sample spacing in `t`.
const SAMPLE_STEP: f64 = std::f64::consts::TAU / SAMPLES as f64;

/// `SAMPLE_BASIS[k][j] = sin^j(t_k/2) cos^(8-j)(t_k/2)` for `k ≤ SAMPLES / 2`: the resultant's
/// trigonometric form `f(t) = Σ_j p_j sin^j(t/2) cos^(8-j)(t/2)` at `t_k` is
/// `Σ_j p_j SAMPLE_BASIS[k][j]`. It has the real roots of `p(T)`, `T = tan(t/2)`, and on the
/// circle `q(e^{it}) = 2^8 e^{4it} f(t)`.
const SAMPLE_BASIS: [[f64; 9]; SAMPLES / 2 + 1] = {
    let mut b = [[0.0; 9]; SAMPLES / 2 + 1];
    let mut k = 0;
    while k <= SAMPLES / 2 {
        let (s, c) = const_sin_cos(0.5 * SAMPLE_STEP * k as f64);
        let mut j = 0;
        while j < 9 {
            let mut v = 1.0;
            let mut m = 0;
            while m < 8 {
                v *= if m < j { s } else { c };
                m += 1;
            }
            b[k][j] = v;
            j += 1;
        }
        k += 1;
    }
    b
};

/// `HALF_STEPS[m] = e^{i m SAMPLE_STEP / 2}`, for `m` in `0..2 SAMPLES`: the samples (even
/// `m`) and the midpoints between them.
const HALF_STEPS: [[f64; 2]; 2 * SAMPLES] = {
    let mut z = [[0.0; 2]; 2 * SAMPLES];
    let mut m = 0;
    while m < 2 * SAMPLES {
        let (s, c) = const_sin_cos(0.5 * SAMPLE_STEP * m as f64);
        z[m] = [c, s];
        m += 1;
    }
    z
};

/// Where a minimum of `|f|` shows a pair of roots (see [`lane_start`]), the pair's two
/// starts about the parabola's vertex `t_v` and lowest value `m` (in `|f|`, so `m < 0` crosses
/// zero). A real pair (`m < 0`): at the parabola's zeros `t_v ± d` (at least
/// [`PAIR_MIN_SPREAD`] steps apart), 1 % off the circle outwards and inwards. A complex pair
/// (`m ≥ 0`): the parabola's complex zeros `t_v ± i e` are `z = e^{i t_v} e^{∓e}`, so the
/// starts lie at radii `e^{±e}` (`e` within [`PAIR_RADIAL`]), a quarter step apart in angle.
/// Never exactly symmetric about the circle: starts placed symmetrically stay so (the
/// polynomial's symmetry `z ↔ 1/z̄`).
const PAIR_MIN_SPREAD: f64 = 0.05;

/// The range of `e` for a complex pair's starts (see [`PAIR_MIN_SPREAD`]).
const PAIR_RADIAL: (f64, f64) = (0.01, 1.0);

/// `e^{∓i h/4}` for the sample step `h`: a complex pair's two starts' turns.
const QUARTER_TURNS: [[f64; 2]; 2] = {
    let (s, c) = const_sin_cos(0.25 * SAMPLE_STEP);
    [[c, -s], [c, s]]
};

/// About `(cos x, sin x)` for a start's small angle (`|x| ≤ h/2`: within 1e-6; starts need no
/// more).
#[inline(always)]
fn small_turn(x: f64) -> [f64; 2] {
    let x2 = x * x;
    [1.0 - 0.5 * x2, x * (1.0 - x2 * (1.0 / 6.0))]
}

/// About `e^x` for a start's radius (`|x| ≤ 1`: four terms, within 2 %).
#[inline(always)]
fn small_exp(x: f64) -> f64 {
    1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0)))
}

/// The two starts of a pair about a minimum of `|f|` at sample `k`, from `|f|` at samples
/// `k - 1, k, k + 1` (see [`PAIR_MIN_SPREAD`]).
#[inline(always)]
fn pair_at_minimum(k: usize, y0: f64, y1: f64, y2: f64) -> [[f64; 2]; 2] {
    let h = SAMPLE_STEP;
    // The vertex, within half a step of sample k (`den ≥ |y0 - y2|` at a minimum).
    let den = y0 - 2.0 * y1 + y2;
    let curved = den > 0.0;
    let inv = if curved { 1.0 / den } else { 0.0 };
    let off = 0.5 * (y0 - y2) * inv;
    let lowest = y1 - 0.125 * (y0 - y2) * (y0 - y2) * inv;
    let zk = HALF_STEPS[2 * k];
    let c = [zk[0] - zk[1] * off * h, zk[1] + zk[0] * off * h];
    if curved && lowest < 0.0 {
        let d = (h * (-2.0 * lowest * inv).sqrt()).max(PAIR_MIN_SPREAD * h);
        let (a, b) = (small_turn(-d), small_turn(d));
        let (p, q) = (cmul(c, a), cmul(c, b));
        [[p[0] * 1.01, p[1] * 1.01], [q[0] * (1.0 / 1.01), q[1] * (1.0 / 1.01)]]
    } else {
        let e = if curved { h * (2.0 * lowest * inv).sqrt() } else { 0.3 };
        let e = e.clamp(PAIR_RADIAL.0, PAIR_RADIAL.1);
        let (out, inn) = (small_exp(e), small_exp(-e));
        let (p, q) = (cmul(c, QUARTER_TURNS[0]), cmul(c, QUARTER_TURNS[1]));
        [[p[0] * out, p[1] * out], [q[0] * inn, q[1] * inn]]
    }
}

/// The two starts placed in the middle of the longest arc without a start, for roots that
/// neither a sign change nor a minimum of `|f|` shows (complex ones well off the circle):
/// 0.5 rad to either side, 30 % outwards and inwards.
const PAIR_IN_GAP: [[f64; 2]; 2] = {
    let (s, c) = const_sin_cos(0.5);
    [[1.3 * c, -1.3 * s], [c / 1.3, s / 1.3]]
};

/// Complex product.
#[inline(always)]
fn cmul(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]]
}

/// Aberth's eight starts for each lane's resultant `p(T)` (real, lowest degree first), in
/// `z = e^{it}` as [`to_circle`] maps it. The trigonometric form `f` (see [`SAMPLE_BASIS`]) is
/// sampled at [`SAMPLES`] points of the circle (in lanes); then, per lane:
/// - each sign change of `f` between two samples holds a real root: a start on the chord
///   between the two samples, at the zero of the line through them (kept a tenth of the
///   chord away from its ends);
/// - the roots that the sign changes do not show come in pairs (their number is even): two
///   close real roots between two samples, or a complex pair `z, 1/z̄` near the circle, each
///   making a minimum of `|f|` at a sample with no sign change beside it. The deepest such
///   minima (`|f_k| / (|f_{k-1}| + |f_{k+1}|)` smallest) get a pair each, about the vertex of
///   the parabola through the three samples, real or complex as the parabola says
///   ([`pair_at_minimum`]);
/// - any pair still missing goes to the middle of the longest arc of samples without a start
///   ([`PAIR_IN_GAP`]).
///
/// The starts are distinct, and Aberth converges from any distinct starts: they only decide how
/// many sweeps it takes (about 40 % fewer root updates per register on the bench's inputs than
/// from [`CIRCLE_START`], 27–35 % fewer on wider ones). A lane with more than 8 sign changes
/// (rounding on a nearly vanishing `f`) starts on [`CIRCLE_START`]. Each lane's starts depend on
/// its own `p` alone, by the same operations in a register as on one `f64`.
#[inline(always)]
pub(crate) fn sampled_start<T: Real>(p: &[T; 9], re: &mut [T; 8], im: &mut [T; 8]) {
    let x = p[0];
    let zero = x.k(0.0);
    // f at t_k and at t_{-k} = 2π - t_k share their terms: the half angle goes to π - t_k/2,
    // which turns the sign of the cosine, so f(t_{-k}) = E_k - O_k where f(t_k) = E_k + O_k
    // (E and O the terms of even and odd j).
    let mut f = [zero; SAMPLES];
    for k in 0..=SAMPLES / 2 {
        let b = &SAMPLE_BASIS[k];
        let mut even = p[8] * x.k(b[8]);
        for j in [6, 4, 2, 0] {
            even = p[j].mul_add(x.k(b[j]), even);
        }
        let mut odd = p[7] * x.k(b[7]);
        for j in [5, 3, 1] {
            odd = p[j].mul_add(x.k(b[j]), odd);
        }
        f[k] = even + odd;
        if k > 0 && k < SAMPLES / 2 {
            f[SAMPLES - k] = even - odd;
        }
    }
    // Per lane, two words of flags over the samples, summed as exact powers of two: bit k of
    // `neg` is f_k < 0, bit k of `min` is |f_k| ≤ |f_{k±1}|; and `fin`, the sum of f_k · 0,
    // which is 0 exactly when every sample is finite.
    let mut a = [zero; SAMPLES];
    for k in 0..SAMPLES {
        a[k] = f[k].abs();
    }
    let (mut neg, mut min, mut fin) = (zero, zero, zero);
    let mut fl = [[0.0f64; MAX_LANES]; SAMPLES];
    for k in 0..SAMPLES {
        let bit = x.k((1u64 << k) as f64);
        neg = neg + T::select(f[k].lt(zero), bit, zero);
        let low = a[k].le(a[(k + SAMPLES - 1) % SAMPLES]) & a[k].le(a[(k + 1) % SAMPLES]);
        min = min + T::select(low, bit, zero);
        fin = f[k].mul_add(zero, fin);
        f[k].to_lanes(&mut fl[k]);
    }
    let (mut negl, mut minl, mut finl) = ([0.0f64; MAX_LANES], [0.0f64; MAX_LANES], [0.0f64; MAX_LANES]);
    let w = neg.to_lanes(&mut negl);
    min.to_lanes(&mut minl);
    fin.to_lanes(&mut finl);
    let (mut sr, mut si) = ([[0.0f64; MAX_LANES]; 8], [[0.0f64; MAX_LANES]; 8]);
    for l in 0..w {
        let z = lane_start(&fl, l, negl[l] as u32, minl[l] as u32, finl[l] == 0.0);
        for k in 0..8 {
            sr[k][l] = z[k][0];
            si[k][l] = z[k][1];
        }
    }
    for k in 0..8 {
        re[k] = x.load_lanes(&sr[k]);
        im[k] = x.load_lanes(&si[k]);
    }
}

/// One lane's starts (see [`sampled_start`]): `fl[k][l]` is its `f_k`, `neg` and `min` its
/// words of flags, `finite` whether every `f_k` is finite.
fn lane_start(fl: &[[f64; MAX_LANES]; SAMPLES], l: usize, neg: u32, min: u32, finite: bool) -> [[f64; 2]; 8] {
    let f = |k: usize| fl[k % SAMPLES][l];
    // Bit k: f changes sign between samples k and k + 1.
    let change = neg ^ neg.rotate_right(1);
    if !finite || change.count_ones() > 8 {
        return CIRCLE_START;
    }
    let mut z = [[0.0; 2]; 8];
    let mut n = 0;
    let mut bits = change;
    while bits != 0 {
        let k = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let (f0, f1) = (f(k), f(k + 1));
        // (Kept off the samples, so that a root at a sample, where both intervals beside it
        // change sign, gets two distinct starts.)
        let lam = (f0 / (f0 - f1)).clamp(0.1, 0.9);
        let (z0, z1) = (HALF_STEPS[2 * k], HALF_STEPS[(2 * k + 2) % (2 * SAMPLES)]);
        z[n] = [z0[0] + (z1[0] - z0[0]) * lam, z0[1] + (z1[1] - z0[1]) * lam];
        n += 1;
    }
    if n == 8 {
        return z;
    }
    // The deepest minima of |f| with no sign change on either side, best first: the score
    // |f_k| / (|f_{k-1}| + |f_{k+1}|) kept as (numerator, denominator), compared crosswise
    // (an empty place is 1/0).
    let need = (8 - n) / 2;
    let mut best = [(1.0, 0.0, 0usize); 4];
    let below = |a: (f64, f64), b: (f64, f64, usize)| a.0 * b.1 < b.0 * a.1;
    let mut cand = min & !(change | change.rotate_left(1));
    while cand != 0 {
        let k = cand.trailing_zeros() as usize;
        cand &= cand - 1;
        let score = (f(k).abs(), f(k + SAMPLES - 1).abs() + f(k + 1).abs());
        if !(score.1 > 0.0 && below(score, best[need - 1])) {
            continue;
        }
        let mut i = need - 1;
        while i > 0 && below(score, best[i - 1]) {
            best[i] = best[i - 1];
            i -= 1;
        }
        best[i] = (score.0, score.1, k);
    }
    let mut occupied = change;
    for &(_, den, k) in &best[..need] {
        if den == 0.0 {
            break;
        }
        let [a, b] = pair_at_minimum(k, f(k + SAMPLES - 1).abs(), f(k).abs(), f(k + 1).abs());
        z[n] = a;
        z[n + 1] = b;
        n += 2;
        occupied |= 1 << k;
    }
    while n < 8 {
        // The longest run of intervals without a start: `run` keeps the bits k whose next
        // `len` intervals are all free.
        let free = !occupied;
        let (first, len) = if free == u32::MAX {
            (0, SAMPLES)
        } else {
            let (mut run, mut last, mut len) = (free, free, 0);
            while run != 0 {
                last = run;
                run &= run.rotate_right(1);
                len += 1;
            }
            (last.trailing_zeros() as usize, len)
        };
        let centre = HALF_STEPS[(2 * first + len) % (2 * SAMPLES)];
        z[n] = cmul(centre, PAIR_IN_GAP[0]);
        z[n + 1] = cmul(centre, PAIR_IN_GAP[1]);
        n += 2;
        occupied |= 1 << ((first + len / 2) % SAMPLES);
    }
    z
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
            let (mut re, mut im) = circle_start_lanes(0.0);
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

    /// The real polynomial `p(T)` whose resultant form [`to_circle`] has the roots `z`
    /// (each `z` off the circle with its `1/z̄`): `T = i (1 - z)/(1 + z)` is real on the circle
    /// and a conjugate pair for `z, 1/z̄`.
    fn t_poly(roots: &[[f64; 2]; 8]) -> [f64; 9] {
        let t_of = |z: [f64; 2]| {
            // i (1 - z) / (1 + z)
            let (nr, ni) = (z[1], 1.0 - z[0]);
            let (dr, di) = (1.0 + z[0], z[1]);
            let d = dr * dr + di * di;
            [(nr * dr + ni * di) / d, (ni * dr - nr * di) / d]
        };
        let mut p = [0.0; 9];
        p[0] = 1.0;
        let mut deg = 0;
        let mut mul = |f: &[f64]| {
            let mut q = [0.0; 9];
            for (i, &a) in p.iter().enumerate().take(deg + 1) {
                for (j, &b) in f.iter().enumerate() {
                    q[i + j] += a * b;
                }
            }
            p = q;
            deg += f.len() - 1;
        };
        let mut k = 0;
        while k < 8 {
            let (a, b) = (t_of(roots[k]), t_of(roots[k + 1]));
            if (roots[k][0].hypot(roots[k][1]) - 1.0).abs() < 1e-12 {
                mul(&[-a[0], 1.0]);
                mul(&[-b[0], 1.0]);
            } else {
                mul(&[a[0] * a[0] + a[1] * a[1], -2.0 * a[0], 1.0]);
            }
            k += 2;
        }
        p
    }

    fn distinct_and_finite(re: &[f64; 8], im: &[f64; 8]) -> bool {
        (0..8).all(|i| {
            re[i].is_finite() && im[i].is_finite() && (0..i).all(|j| (re[i] - re[j]).hypot(im[i] - im[j]) > 1e-6)
        })
    }

    #[test]
    fn sampled_starts_find_every_root_that_the_circle_start_finds() {
        let mut rng = SplitMix(21);
        let (mut sweeps_circle, mut sweeps_sampled, mut worst, mut unresolved) = (0, 0, 0.0f64, [0, 0]);
        for _ in 0..3000 {
            let roots = sample_roots(&mut rng);
            let p = t_poly(&roots);
            let (pr, pi) = to_circle(&p);
            let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
            sampled_start(&p, &mut re, &mut im);
            assert!(distinct_and_finite(&re, &im), "{p:?}: {re:?} {im:?}");
            let (mut cre, mut cim) = circle_start_lanes(0.0);
            sweeps_sampled += aberth8(&pr, &pi, &mut re, &mut im);
            sweeps_circle += aberth8(&pr, &pi, &mut cre, &mut cim);
            // Every root is resolved: the approximation nearest it is nearer to it than to any
            // other root (the polish then goes to it), except in the closest pairs, where the
            // freeze at a step of 1e-6 can stop short from either start (it leaves about the
            // step's cube over the squared distance to the other root). There the samples'
            // starts must do about as well as the circle's.
            for (i, z) in roots.iter().enumerate() {
                let delta = (0..8)
                    .filter(|&j| j != i)
                    .map(|j| (roots[j][0] - z[0]).hypot(roots[j][1] - z[1]))
                    .fold(f64::INFINITY, f64::min);
                let near = |re: &[f64; 8], im: &[f64; 8]| {
                    (0..8).map(|k| (re[k] - z[0]).hypot(im[k] - z[1])).fold(f64::INFINITY, f64::min)
                };
                let (s, c) = (near(&re, &im), near(&cre, &cim));
                unresolved[0] += usize::from(s >= 0.5 * delta);
                unresolved[1] += usize::from(c >= 0.5 * delta);
                // Only the closest pairs (modes about to merge) can be left unresolved.
                assert!(s < 0.5 * delta || delta < 1e-4, "root {z:?} of {p:?}: {s:e} off, {delta:e} from the next");
                worst = worst.max(s / delta);
            }
        }
        eprintln!(
            "sweeps: {sweeps_sampled} from the samples, {sweeps_circle} from the circle; worst error / δ {worst:e}, unresolved {unresolved:?}"
        );
        assert!(unresolved[0] <= unresolved[1] * 3 / 2 + 5, "{unresolved:?}");
        // And in fewer sweeps (the point of sampling).
        assert!(sweeps_sampled * 10 < sweeps_circle * 8, "{sweeps_sampled} against {sweeps_circle}");
    }

    #[test]
    fn separated_real_roots_get_one_start_each_from_their_sign_changes() {
        let mut rng = SplitMix(22);
        for _ in 0..500 {
            // Eight real roots at least a sample step apart.
            let mut t = [0.0; 8];
            let base = rng.uniform(-3.1, -2.0);
            let mut at = base;
            for tk in &mut t {
                *tk = at;
                at += rng.uniform(1.5, 2.0) * SAMPLE_STEP + rng.uniform(0.0, 0.3);
            }
            let roots = t.map(|t| [t.cos(), t.sin()]);
            let p = t_poly(&roots);
            let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
            sampled_start(&p, &mut re, &mut im);
            for z in &roots {
                let d = (0..8).map(|k| (re[k] - z[0]).hypot(im[k] - z[1])).fold(f64::INFINITY, f64::min);
                assert!(d < SAMPLE_STEP, "root {z:?}: nearest start {d}");
            }
        }
    }

    #[test]
    fn degenerate_samples_still_give_distinct_finite_starts() {
        let nan = f64::NAN;
        let cases: [[f64; 9]; 6] = [
            [0.0; 9],
            [nan; 9],
            [1.0, 2.0, nan, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            [f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            // (T - 1)^8: one root of multiplicity 8 (no sign change at all).
            [1.0, -8.0, 28.0, -56.0, 70.0, -56.0, 28.0, -8.0, 1.0],
            [1e-300, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-300],
        ];
        for p in &cases {
            let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
            sampled_start(p, &mut re, &mut im);
            assert!(distinct_and_finite(&re, &im), "{p:?}: {re:?} {im:?}");
        }
    }
}
