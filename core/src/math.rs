//! Branch-free scalar math shared by the per-pose path and the batch kernels.
//!
//! Every function here is written without data-dependent branches or library calls (only
//! `+ - * /`, `sqrt`, fused multiply-adds, `floor`, `ceil`, `abs`, `min`, `max` and selects), so that the batch
//! kernels, compiled inside a [`pulp`] dispatch with AVX2/AVX-512 enabled, are vectorised by
//! the compiler, while the per-pose API runs the *same* functions one pose at a time. That is
//! what makes batch results bit-identical to per-pose results.
//!
//! The transcendental functions are range reductions plus polynomial approximations with
//! errors of a few ulp (tested against `std` below, ≤ 1e-15 absolute): `sincos` with Cephes'
//! coefficients, `atan2` with one division (the ratio) and an 11-term polynomial fitted here at
//! Chebyshev nodes, where Cephes' rational form needs a second. `dot` and `cross` fuse their
//! multiply-adds ([`Real::mul_add`], one rounding on every lane type).

use crate::lanes::Real;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

/// A 3-vector as a plain array (kernels use arrays; the per-pose API converts to nalgebra).
pub type V3 = [f64; 3];

/// Selects `a` where `c` is true, else `b` (compiles to a blend in vector loops).
#[inline(always)]
pub fn sel(c: bool, a: f64, b: f64) -> f64 {
    if c { a } else { b }
}

/// A 3-vector of any [`Real`] lane type.
pub type V<T> = [T; 3];

/// Dot product.
#[inline(always)]
pub fn dot<T: Real>(a: V<T>, b: V<T>) -> T {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// Cross product `a × b`.
#[inline(always)]
pub fn cross<T: Real>(a: V<T>, b: V<T>) -> V<T> {
    [a[1].mul_add(b[2], -(a[2] * b[1])), a[2].mul_add(b[0], -(a[0] * b[2])), a[0].mul_add(b[1], -(a[1] * b[0]))]
}

/// `a + b`.
#[inline(always)]
pub fn add<T: Real>(a: V<T>, b: V<T>) -> V<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline(always)]
pub fn sub<T: Real>(a: V<T>, b: V<T>) -> V<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `k a`.
#[inline(always)]
pub fn scale<T: Real>(k: T, a: V<T>) -> V<T> {
    [k * a[0], k * a[1], k * a[2]]
}

/// Euclidean norm.
#[inline(always)]
pub fn norm<T: Real>(a: V<T>) -> T {
    dot(a, a).sqrt()
}

/// Determinant of the 3×3 matrix with rows `a`, `b`, `c`.
#[inline(always)]
pub fn det3<T: Real>(a: V<T>, b: V<T>, c: V<T>) -> T {
    dot(a, cross(b, c))
}

/// A constant vector broadcast to every lane.
#[inline(always)]
pub fn splat3<T: Real>(proto: T, v: V3) -> V<T> {
    [proto.k(v[0]), proto.k(v[1]), proto.k(v[2])]
}

/// Rotation matrix (row-major, MCS → FCS) of the quaternion `(w, x, y, z)`, assumed unit.
#[inline(always)]
pub fn quat_to_mat<T: Real>(w: T, x: T, y: T, z: T) -> [V<T>; 3] {
    let kc = |v: f64| w.k(v);
    quat_to_mat_scaled(w, x, y, z, kc(2.0))
}

/// Rotation matrix of a quaternion of any nonzero norm, with `s = 2 / |q|²` supplied
/// (equals [`quat_to_mat`] for `s = 2` and a unit quaternion).
#[inline(always)]
pub fn quat_to_mat_scaled<T: Real>(w: T, x: T, y: T, z: T, s: T) -> [V<T>; 3] {
    let kc = |v: f64| w.k(v);
    let one = kc(1.0);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        [one - s * (yy + zz), s * (xy - wz), s * (xz + wy)],
        [s * (xy + wz), one - s * (xx + zz), s * (yz - wx)],
        [s * (xz - wy), s * (yz + wx), one - s * (xx + yy)],
    ]
}

/// `M v` for a row-major 3×3 matrix.
#[inline(always)]
pub fn mat_vec<T: Real>(m: &[V<T>; 3], v: V<T>) -> V<T> {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Unit quaternion `(w, x, y, z)` with `w ≥ 0` of a row-major rotation matrix (Shepperd's
/// method: the four candidate pivots are computed and the largest selected), normalised.
#[inline(always)]
pub fn mat_to_quat(m: &[V3; 3]) -> [f64; 4] {
    let tr = m[0][0] + m[1][1] + m[2][2];
    // Four candidate 4·q_k² values; pick the largest for stability.
    let c0 = 1.0 + tr;
    let c1 = 1.0 + m[0][0] - m[1][1] - m[2][2];
    let c2 = 1.0 - m[0][0] + m[1][1] - m[2][2];
    let c3 = 1.0 - m[0][0] - m[1][1] + m[2][2];
    let s21 = m[2][1] - m[1][2];
    let s02 = m[0][2] - m[2][0];
    let s10 = m[1][0] - m[0][1];
    let a01 = m[0][1] + m[1][0];
    let a02 = m[0][2] + m[2][0];
    let a12 = m[1][2] + m[2][1];
    let mut q = [c0, s21, s02, s10];
    let mut best = c0;
    if c1 > best {
        q = [s21, c1, a01, a02];
        best = c1;
    }
    if c2 > best {
        q = [s02, a01, c2, a12];
        best = c2;
    }
    if c3 > best {
        q = [s10, a02, a12, c3];
    }
    // Scaled to unit length from all four components, not from the pivot alone: a matrix a
    // few ulps off orthogonal (a product of polish steps) still gives a unit quaternion.
    let k = 1.0 / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sign = sel(q[0] < 0.0, -k, k);
    [q[0] * sign, q[1] * sign, q[2] * sign, q[3] * sign]
}

// atan(t) = t + t z P(z), z = t², for |t| ≤ tan(π/8): P interpolates (atan(t)/t - 1)/z at 11
// Chebyshev nodes of [0, tan²(π/8)] (relative error of atan below 1e-17 before rounding), so
// atan costs 11 fused multiply-adds and no division.
const ATAN_P: [f64; 11] = [
    -0.01917688711906226,
    0.03923165829558719,
    -0.0508544973794026,
    0.0585814891280221,
    -0.06664511447381948,
    0.07692183190826087,
    -0.09090904578123903,
    0.11111111015256361,
    -0.14285714284666542,
    0.1999999999999552,
    -0.3333333333333333,
];
/// tan(π/8) = √2 - 1: the ratios above it are reduced by `atan(r) = π/4 + atan((r-1)/(r+1))`.
const TAN_PI_8: f64 = 0.41421356237309503;

/// `atan(t)` for `|t| ≤ tan(π/8)`.
#[inline(always)]
fn atan_core<T: Real>(t: T) -> T {
    let c = |v: f64| t.k(v);
    let z = t * t;
    let mut p = c(ATAN_P[0]);
    for &k in &ATAN_P[1..] {
        p = p.mul_add(z, c(k));
    }
    (t * z).mul_add(p, t)
}

/// Four-quadrant arctangent, branch-free; `atan2(0, 0) = 0`, NaN in → NaN out.
/// Agrees with `f64::atan2` to a few ulp. One division.
#[inline(always)]
pub fn atan2<T: Real>(y: T, x: T) -> T {
    let c = |v: f64| y.k(v);
    // (0, 0) → (0, 1); the selects of the core can hide a NaN in x or y, so it is put back.
    let origin = x.abs().max(y.abs()).le(c(0.0));
    let a = atan2_nonzero(y, T::select(origin, c(1.0), x));
    T::select(x.is_nan() | y.is_nan(), c(f64::NAN), a)
}

/// [`atan2`] for finite `(x, y) ≠ (0, 0)`, without the checks for the other cases (NaN for
/// `(0, 0)`; a NaN in may come out as a number). For kernels whose arguments are finite and
/// nonzero wherever the angle is used.
#[inline(always)]
pub fn atan2_nonzero<T: Real>(y: T, x: T) -> T {
    let c = |v: f64| y.k(v);
    let zero = c(0.0);
    let ax = x.abs();
    let ay = y.abs();
    let mx = ax.max(ay);
    let mn = ax.min(ay);
    // Reduce the ratio mn/mx ∈ [0, 1] to |t| ≤ tan(π/8).
    let big = mn.gt(c(TAN_PI_8) * mx);
    let num = T::select(big, mn - mx, mn);
    let den = T::select(big, mn + mx, mx);
    let t = num / den;
    let a = atan_core(t) + T::select(big, c(FRAC_PI_4), zero);
    let a = T::select(ay.gt(ax), c(FRAC_PI_2) - a, a);
    let a = T::select(x.lt(zero), c(PI) - a, a);
    T::select(y.lt(zero), -a, a)
}

/// Arc cosine for `x ∈ [-1, 1]` (NaN outside), via `atan2(√((1-x)(1+x)), x)`.
#[inline(always)]
pub fn acos<T: Real>(x: T) -> T {
    let kc = |v: f64| x.k(v);
    let one = kc(1.0);
    atan2(((one - x) * (one + x)).sqrt(), x)
}

// Cephes sin/cos coefficients on [-π/4, π/4].
const SIN_C: [f64; 6] = [
    1.589_623_015_765_465_7e-10,
    -2.505_074_776_285_780_7e-8,
    2.755_731_362_138_572_4e-6,
    -1.984126982958954e-4,
    8.333_333_333_322_118e-3,
    -0.1666666666666663,
];
const COS_C: [f64; 6] = [
    -1.135_853_652_138_768_2e-11,
    2.087_570_084_197_473e-9,
    -2.755731417929674e-7,
    2.480_158_728_885_170_5e-5,
    -1.388_888_888_887_305_6e-3,
    0.04166666666666659,
];
// π/2 split in three parts (twice Cephes' π/4 split) for exact range reduction.
const PIO2_1: f64 = 1.570796251296997;
const PIO2_2: f64 = 7.549_789_415_861_596e-8;
const PIO2_3: f64 = 5.390_302_858_158_119e-15;

/// `(sin x, cos x)`, branch-free, accurate to a few ulp for `|x| ≤ 1e5` (the kernels only
/// see angles of a few turns).
#[inline(always)]
pub fn sincos<T: Real>(x: T) -> (T, T) {
    let c = |v: f64| x.k(v);
    let k = (x * c(2.0 / PI) + c(0.5)).floor();
    let r = ((x - k * c(PIO2_1)) - k * c(PIO2_2)) - k * c(PIO2_3);
    let z = r * r;
    let ps =
        ((((c(SIN_C[0]) * z + c(SIN_C[1])) * z + c(SIN_C[2])) * z + c(SIN_C[3])) * z + c(SIN_C[4])) * z + c(SIN_C[5]);
    let pc =
        ((((c(COS_C[0]) * z + c(COS_C[1])) * z + c(COS_C[2])) * z + c(COS_C[3])) * z + c(COS_C[4])) * z + c(COS_C[5]);
    let s = r + r * z * ps;
    let co = c(1.0) - c(0.5) * z + z * z * pc;
    let quadrant = k - c(4.0) * (k * c(0.25)).floor(); // 0, 1, 2 or 3
    let is = |v: f64| quadrant.ge(c(v)) & quadrant.le(c(v));
    let swap = is(1.0) | is(3.0);
    let sin = T::select(swap, co, s);
    let cos = T::select(swap, s, co);
    let sin = T::select(quadrant.ge(c(2.0)), -sin, sin);
    let cos = T::select(is(1.0) | is(2.0), -cos, cos);
    (sin, cos)
}

/// Wraps an angle into (-π, π].
#[inline(always)]
pub fn wrap_angle<T: Real>(a: T) -> T {
    let c = |v: f64| a.k(v);
    let r = a - c(TAU) * ((a - c(PI)) * c(1.0 / TAU)).ceil();
    // The reciprocal's rounding can leave -π (or just above π) at the edges.
    let r = T::select(r.le(c(-PI)), r + c(TAU), r);
    T::select(r.gt(c(PI)), r - c(TAU), r)
}

/// Wraps an angle of `(-3π, 3π]` (a difference of two angles of `[-π, π]`) into (-π, π]
/// with two selects; equals [`wrap_angle`] there.
#[inline(always)]
pub fn wrap_angle_small<T: Real>(a: T) -> T {
    let c = |v: f64| a.k(v);
    let r = T::select(a.gt(c(PI)), a - c(TAU), a);
    T::select(r.le(c(-PI)), r + c(TAU), r)
}

/// Signed angle from `x` to `y` about the unit axis `k`, both projected onto the plane normal
/// to `k` (model.md §7): `atan2(k·(x⊥ × y⊥), x⊥·y⊥)`.
#[inline(always)]
pub fn angle_about<T: Real>(x: V<T>, y: V<T>, k: V<T>) -> T {
    let xp = sub(x, scale(dot(k, x), k));
    let yp = sub(y, scale(dot(k, y), k));
    atan2(dot(k, cross(xp, yp)), dot(xp, yp))
}

/// `x` clamped to `[0, 1]`.
#[inline(always)]
fn clamp01_<T: Real>(zero: T, one: T, x: T) -> T {
    x.max(zero).min(one)
}

/// Minimum distance between the segments `[p0, p1]` and `[q0, q1]`, branch-free (clamped
/// closest-point parameters; degenerate segments handled by the clamps).
#[inline(always)]
pub fn segment_distance<T: Real>(p0: V<T>, p1: V<T>, q0: V<T>, q1: V<T>) -> T {
    let c = |v: f64| p0[0].k(v);
    let (zero, one) = (c(0.0), c(1.0));
    let d1 = sub(p1, p0);
    let d2 = sub(q1, q0);
    let r = sub(p0, q0);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    let cc = dot(d1, r);
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let eps = c(1e-12) * (a * e).max(c(1e-300));
    // s on the infinite lines (0 for parallel segments), clamped.
    let nonpar = denom.gt(eps);
    let s_raw = T::select(nonpar, (b * f - cc * e) / T::select(nonpar, denom, one), zero);
    let s = clamp01_(zero, one, s_raw);
    let e_pos = e.gt(zero);
    let a_pos = a.gt(zero);
    let t_raw = T::select(e_pos, (b * s + f) / T::select(e_pos, e, one), zero);
    let t = clamp01_(zero, one, t_raw);
    // Recompute s for the clamped t.
    let s2 = T::select(a_pos, clamp01_(zero, one, (b * t - cc) / T::select(a_pos, a, one)), zero);
    let s = T::select(t_raw.lt(zero) | t_raw.gt(one), s2, s);
    let c1 = add(p0, scale(s, d1));
    let c2 = add(q0, scale(t, d2));
    norm(sub(c1, c2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(n: usize, lo: f64, hi: f64) -> impl Iterator<Item = f64> {
        (0..=n).map(move |k| lo + (hi - lo) * k as f64 / n as f64)
    }

    #[test]
    fn atan2_matches_std_to_a_few_ulp_on_all_quadrants() {
        let mut worst = 0.0f64;
        for a in sweep(20_000, -PI, PI) {
            for r in [1e-300, 1e-8, 0.3, 1.0, 7.0, 1e12] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 1e-15, "worst atan2 error {worst:e}");
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!(atan2(f64::NAN, 1.0).is_nan());
        assert!(atan2(1.0, f64::NAN).is_nan());
        assert!((atan2(1.0, 0.0) - FRAC_PI_2).abs() < 1e-16);
        assert!((atan2(0.0, -1.0) - PI).abs() < 1e-15);
    }

    #[test]
    fn acos_matches_std_including_the_ends() {
        let mut worst = 0.0f64;
        for x in sweep(200_000, -1.0, 1.0) {
            worst = worst.max((acos(x) - x.acos()).abs());
        }
        assert!(worst < 1e-15, "worst acos error {worst:e}");
        assert!(acos(1.0 + 1e-12).is_nan());
        assert_eq!(acos(1.0), 0.0);
    }

    #[test]
    fn sincos_matches_std_over_several_turns() {
        let mut worst = 0.0f64;
        for x in sweep(400_000, -40.0, 40.0) {
            let (s, c) = sincos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst < 1e-15, "worst sincos error {worst:e}");
    }

    #[test]
    fn wrap_angle_small_agrees_with_wrap_angle() {
        for k in 0..=100_000 {
            let a = -2.0 * PI + 4.0 * PI * k as f64 / 100_000.0;
            assert_eq!(wrap_angle_small(a), wrap_angle(a), "{a}");
        }
    }

    #[test]
    fn wrap_angle_maps_into_the_half_open_interval() {
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(3.0 * PI + 0.25) - (-PI + 0.25)).abs() < 1e-14);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-16);
    }

    #[test]
    fn quaternion_matrix_round_trip() {
        let n = (0.3f64 * 0.3 + 0.5 * 0.5 + 0.1 * 0.1 + 0.8 * 0.8).sqrt();
        let q = [-0.3 / n, 0.5 / n, 0.1 / n, 0.8 / n];
        let m = quat_to_mat(q[0], q[1], q[2], q[3]);
        let back = mat_to_quat(&m);
        for k in 0..4 {
            assert!((back[k] + q[k]).abs() < 1e-15, "{back:?} vs -{q:?}");
        }
    }

    #[test]
    fn segment_distance_of_crossing_parallel_and_point_segments() {
        let d = segment_distance([0., 0., 0.], [1., 0., 0.], [0.5, -1., 2.], [0.5, 1., 2.]);
        assert!((d - 2.0).abs() < 1e-15);
        let d = segment_distance([0., 0., 0.], [1., 0., 0.], [2., 1., 0.], [3., 1., 0.]);
        assert!((d - 2f64.sqrt()).abs() < 1e-15);
        let d = segment_distance([0., 0., 0.], [0., 0., 0.], [3., 4., 0.], [3., 4., 0.]);
        assert!((d - 5.0).abs() < 1e-15);
        let d = segment_distance([0., 0., 0.], [4., 0., 0.], [1., 3., 0.], [2., 3., 0.]);
        assert!((d - 3.0).abs() < 1e-15);
    }
}
