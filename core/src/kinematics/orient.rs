//! All orientations of one position branch (model.md §5): from the roots of the spherical
//! sub-problem's polynomial ([`crate::resultant`]), each real one turned into a polished
//! orientation. Below [`crate::fk`], which owns positions and tracking.
//!
//! # Two paths, one answer per input
//! - **Lanes** ([`branch_lanes`]): the whole pipeline — R1 axes, resultant in `z = e^{it}`,
//!   Aberth–Ehrlich roots, candidate orientations as quaternions, SO(3) Newton polish, de-duplication and
//!   solution flags — generic over [`Real`], so the batch kernel runs it on a register of
//!   inputs and the per-pose API on one `f64`, with identical bits. Every loop has a fixed
//!   budget and freezes lane by lane, so a lane's result never depends on its neighbours.
//! - **Fallback** ([`fk_branch_scalar`]): the rare inputs the lanes do not take — a
//!   resultant that vanishes or whose `z` form loses its leading term, or a real root where
//!   constraints 2 and 3 are too close to parallel to give the second angle — are solved one
//!   by one in `T = tan(t/2)`, with every special case handled (`t = π` when the degree
//!   drops). Both paths decide this from the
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
use crate::limb::Derived;
use crate::math::{self, V, V3, dot};
use crate::pose::Inputs;
use crate::resultant::{
    OrientSetup, aberth, aberth8, circle_start_lanes, inclusion_radii2, inclusion_radius2, orient_setup,
    reaches_circle, sampled_start, to_circle,
};
use crate::status::Status;

/// Most SO(3) Newton steps that polish one candidate (each lane stops at a residual of
/// 1e-15, after a step below [`POLISH_DONE`] or at a singular system; almost all need one).
const POLISH_STEPS: usize = 12;

/// A polish step (rad) below which the candidate is done (the next would be ~its square).
const POLISH_DONE: f64 = 1e-9;

/// The smallest `|det|` of the closure rows (unit-length rows, so `|det| ≤ 1`) at which a step
/// below [`POLISH_DONE`] is taken as convergence without evaluating the residual after it:
/// the linear solve is then accurate to about 1e-10, so the step leaves a residual of order
/// 1e-18.
const POLISH_WELL_POSED: f64 = 1e-6;

/// A root counts as real and becomes a candidate when the imaginary part of its complex angle
/// is below about this: `| |z|² - 1 | ≤ 2 REAL_ROOT` in the lanes, `|Im T| ≤ REAL_ROOT (1 + |T|)`
/// in the fallback (the polish then decides; generous, so that near-double roots are never
/// lost).
const REAL_ROOT: f64 = 1e-4;

/// Two solutions whose rotations differ by less than twice this angle (rad) are one.
const SAME_SOLUTION: f64 = 2e-7;

/// Whether a test has made the polish refuse every candidate (on its own thread), so that
/// the rule for roots that cannot be certified decides alone; never outside tests.
#[cfg(not(test))]
#[inline(always)]
fn refusing() -> bool {
    false
}
#[cfg(test)]
use tests::refusing;

/// Whether the unit quaternions `a` and `b` (either sign) are one solution: `|a·b|` is the
/// cosine of half the angle between their rotations, and `1 - cos x ≈ x²/2` (unit quaternions
/// from the polish agree to a few 1e-16, well inside the threshold of 2e-14).
#[inline(always)]
fn same_rotation<T: Real>(a: &[T; 4], b: &[T; 4]) -> T::Mask {
    let dot = a[3].mul_add(b[3], a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0])));
    (a[0].k(1.0) - dot.abs()).lt(a[0].k(0.5 * SAME_SOLUTION * SAME_SOLUTION))
}

/// `(cos(a/2), sin(a/2))`, up to a common positive factor, of the angle `a` of the vector
/// `(x, y)` of length `r`: `(r + x, y)`, or `(y, r - x)` when `x < 0` (no cancellation either
/// way). Unnormalised: the candidate's quaternion is normalised once, after the products.
#[inline(always)]
fn half_angle_of<T: Real>(x: T, y: T, r: T) -> (T, T) {
    let pos = x.ge(x.k(0.0));
    (T::select(pos, r + x, y), T::select(pos, y, r - x))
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

/// The flags of an orientation `r` (with the rows of `D` there, and `u_i × w_i` from
/// [`r1_axes`]): `orientation_singular` (det D) and `inverse_singular` (the `b_i`).
#[inline(always)]
fn solution_bits<T: Real>(d: &Derived, r: &[V<T>; 3], rows: &[V<T>; 3], uw: &[V<T>; 3]) -> T::Bits {
    let eps = r[0][0].k(SINGULAR_EPS);
    let mut st = T::bits_if(math::det3(rows[0], rows[1], rows[2]).abs().lt(eps), Status::ORIENTATION_SINGULAR.0);
    for i in 0..3 {
        let v = math::mat_vec(r, math::splat3(r[0][0], d.vp[i]));
        st = st | T::bits_if(dot(v, uw[i]).abs().lt(eps), Status::INVERSE_SINGULAR.0);
    }
    st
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

/// The closures of a candidate rotation: its matrix, the closure rows, values and residual.
#[derive(Clone, Copy)]
struct Closure<T: Real> {
    r: [V<T>; 3],
    rows: [V<T>; 3],
    f: V<T>,
    res: T,
}

/// [`Closure`] at the unit quaternion `q` for the R1 axes `w`.
#[inline(always)]
fn closure_at<T: Real>(d: &Derived, q: &[T; 4], w: &[V<T>; 3]) -> Closure<T> {
    let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
    let (f, rows) = closures(d, &r, w);
    Closure { r, rows, f, res: f[0].abs().max(f[1].abs()).max(f[2].abs()) }
}

/// `new` in the lanes of `m`, else `old`.
#[inline(always)]
fn keep<T: Real>(m: T::Mask, new: &Closure<T>, old: &Closure<T>) -> Closure<T> {
    let mut out = *old;
    for i in 0..3 {
        for j in 0..3 {
            out.r[i][j] = T::select(m, new.r[i][j], old.r[i][j]);
            out.rows[i][j] = T::select(m, new.rows[i][j], old.rows[i][j]);
        }
        out.f[i] = T::select(m, new.f[i], old.f[i]);
    }
    out.res = T::select(m, new.res, old.res);
    out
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
    let (w, min_ua, uw) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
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
    // Aberth starts from the samples of each lane's resultant; idle lanes from the circle.
    let (mut re, mut im) = circle_start_lanes(zero);
    let (mut sr, mut si) = (re, im);
    sampled_start(&o.p, &mut sr, &mut si);
    for k in 0..8 {
        re[k] = T::select(solve, sr[k], re[k]);
        im[k] = T::select(solve, si[k], im[k]);
    }
    aberth8(&pr, &pi, &mut re, &mut im);

    let base = st_pos | input_limit_bits(g, inp);
    let w1 = w[0];
    let n1 = o.n1;
    let lin = |mm: &[[T; 3]; 3], cx: T, cy: T, cn: T| -> [T; 3] {
        let f = |k: usize| cx.mul_add(mm[0][k], cy.mul_add(mm[1][k], cn * mm[2][k]));
        [f(0), f(1), f(2)]
    };
    let mut unsure = [never; 8];
    for k in 0..8 {
        let (zr, zi) = (re[k], im[k]);
        // z = e^{i(t + iε)}: a root is a candidate when |ε| = |ln|z|| ≲ REAL_ROOT, or when
        // its inclusion disk reaches the circle: every root of the polynomial lies in one of
        // the disks, so a real root lies in one that reaches the circle. (Only a root that
        // Aberth left unconverged is outside the band and still reaches the circle. The disk
        // is computed where some lane's root is outside the band, and for a candidate that
        // does not close: a lane's answer never depends on whether it was computed.)
        let r2 = zr.mul_add(zr, zi * zi);
        let band = solve & (r2 - one).abs().le(c(2.0 * REAL_ROOT));
        let reach = if T::any(solve & !band) {
            Some(solve & reaches_circle(zr, zi, inclusion_radius2(&pr, &pi, 8, &re, &im, k)))
        } else {
            None
        };
        let real = band | reach.unwrap_or(never);
        if !T::any(real) {
            continue;
        }
        // (cos t, sin t) = (zx, zy)/zn, kept unnormalised: the constraints are homogeneous in
        // (zx, zy, zn).
        let (zx, zy) = (T::select(real, zr, one), T::select(real, zi, zero));
        let zn = T::select(real, r2, one).sqrt();
        // The angle s about n1 from constraints 2 and 3, linear in (cos s, sin s).
        let [p2, q2, r2] = lin(&o.m[0], zx, zy, zn);
        let [p3, q3, r3] = lin(&o.m[1], zx, zy, zn);
        let det = p2 * q3 - q2 * p3;
        let norm_prod = (p2.abs() + q2.abs()) * (p3.abs() + q3.abs());
        let pair_ok = det.abs().gt(c(1e-6) * norm_prod) & norm_prod.gt(zero);
        out.fallback = out.fallback | (real & !pair_ok);
        // (cos s, sin s) = sign(det) (a, b) / |(a, b)|, kept unnormalised for the half angle.
        let sgn = T::select(det.lt(zero), -one, one);
        let (a, b) = (sgn * (q2 * r3 - r2 * q3), sgn * (r2 * p3 - p2 * r3));
        let rho = a.mul_add(a, b * b).sqrt();
        // R = R(w1, t) R(n1, s) R_b as quaternions.
        let (g0, g1) = half_angle_of(zx, zy, zn);
        let qt = [g0, g1 * w1[0], g1 * w1[1], g1 * w1[2]];
        let (h0, h1) = half_angle_of(a, b, rho);
        let qs = [h0, h1 * n1[0], h1 * n1[1], h1 * n1[2]];
        let q = quat_mul(quat_mul(qt, qs), o.qb);
        let kn = one / q[3].mul_add(q[3], q[2].mul_add(q[2], q[1].mul_add(q[1], q[0] * q[0]))).sqrt();
        let mut q = [q[0] * kn, q[1] * kn, q[2] * kn, q[3] * kn];
        // SO(3) Newton on the three closures. Each lane keeps the rotation, closure rows and
        // residual of its last evaluation while it was polishing (not of later ones made for
        // other lanes, so that a lane's result does not depend on its neighbours).
        let cand = real & pair_ok;
        let mut active = cand;
        let mut conv = never;
        let mut last = Closure {
            r: math::quat_to_mat(one, zero, zero, zero),
            rows: [[zero; 3]; 3],
            f: [zero; 3],
            res: c(f64::INFINITY),
        };
        for _ in 0..POLISH_STEPS {
            if !T::any(active) {
                break;
            }
            let e = closure_at(d, &q, &w);
            last = keep(active, &e, &last);
            let exact = active & e.res.lt(c(1e-15));
            conv = conv | exact;
            active = active & !exact;
            let (dl, det) = solve3(&e.rows, [-e.f[0], -e.f[1], -e.f[2]]);
            // The step's squared length (no square root: only compared).
            let len2 = dot(dl, dl);
            active = active & det.abs().ge(c(1e-14)) & len2.is_finite();
            // Steps are clamped to 0.5 rad per axis (far candidates stay in their basin).
            let lim = c(0.5);
            let qn = quat_step(q, [dl[0].max(-lim).min(lim), dl[1].max(-lim).min(lim), dl[2].max(-lim).min(lim)]);
            for i in 0..4 {
                q[i] = T::select(active, qn[i], q[i]);
            }
            // A step below 1e-9 rad on a well-posed system ends the polish: the residual
            // after it is of the order of its square, far below FK_ACCEPT_RESIDUAL, so it
            // needs no evaluation.
            let small = active & len2.lt(c(POLISH_DONE * POLISH_DONE));
            conv = conv | (small & det.abs().ge(c(POLISH_WELL_POSED)));
            active = active & !small;
        }
        // Lanes that stopped otherwise (the step budget, a near-singular system) are judged
        // by their residual at the rotation they return.
        let judge = cand & !conv;
        if T::any(judge) {
            last = keep(judge, &closure_at(d, &q, &w), &last);
        }
        let Closure { r, rows, res, .. } = last;
        let sign = T::select(q[0].lt(zero), -one, one);
        let q = [q[0] * sign, q[1] * sign, q[2] * sign, q[3] * sign];
        let accepted = if refusing() { never } else { cand & (conv | res.le(c(FK_ACCEPT_RESIDUAL))) };
        let mut ok = accepted;
        for j in 0..k {
            ok = ok & !(out.ok[j] & same_rotation(&q, &out.q[j]));
        }
        // A candidate that does not close but whose disk reaches the circle cannot be told
        // from a real root: it is returned, flagged not_converged, not dropped.
        let failed = cand & !accepted;
        if T::any(failed) {
            let m =
                reach.unwrap_or_else(|| solve & reaches_circle(zr, zi, inclusion_radius2(&pr, &pi, 8, &re, &im, k)));
            unsure[k] = failed & m;
        }
        out.q[k] = q;
        out.ok[k] = ok;
        out.st[k] = base | solution_bits(d, &r, &rows, &uw) | T::bits_if(unsure[k], Status::NOT_CONVERGED.0);
    }
    // The unsure candidates after the certified ones: each is kept unless it repeats a
    // certified solution or an earlier unsure one.
    if (0..8).any(|k| T::any(unsure[k])) {
        let certified = out.ok;
        for k in 0..8 {
            let mut kept = unsure[k];
            for j in 0..8 {
                kept = kept & !(certified[j] & same_rotation(&out.q[k], &out.q[j]));
                if j < k {
                    kept = kept & !(unsure[j] & same_rotation(&out.q[k], &out.q[j]));
                }
            }
            unsure[k] = kept;
            out.ok[k] = out.ok[k] | kept;
        }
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
        status.set_if(modes.iter().any(|m| m.status.contains(Status::NOT_CONVERGED)), Status::NOT_CONVERGED);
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
/// and kept if it closes. A root none of whose candidates closes, but whose inclusion disk
/// reaches the real axis, gives its best candidate flagged unsure (`true` beside it in `out`),
/// after the certified ones. Returns how many were written to `out`.
fn orient_finish(
    d: &Derived,
    w: &[V3; 3],
    o: &OrientSetup<f64>,
    deg: usize,
    re: &[f64; 8],
    im: &[f64; 8],
    out: &mut [([f64; 4], bool); 8],
) -> usize {
    let rb = math::quat_to_mat(o.qb[0], o.qb[1], o.qb[2], o.qb[3]);
    let (n1, m) = (o.n1, o.m);
    let w1 = w[0];
    let rho2 = inclusion_radii2(&o.p, &[0.0; 9], deg, re, im);
    // (cos t, sin t) per candidate angle, and whether its root may be real.
    let mut ts: [(f64, f64, bool); 9] = [(0.0, 0.0, false); 9];
    let mut nt = 0;
    for k in 0..deg {
        let (zr, zi) = (re[k], im[k]);
        let maybe = !(zi * zi > rho2[k] * (1.0 + 1e-12));
        if maybe || zi.abs() <= REAL_ROOT * (1.0 + (zr * zr + zi * zi).sqrt()) {
            let den = 1.0 + zr * zr;
            ts[nt] = ((1.0 - zr * zr) / den, 2.0 * zr / den, maybe);
            nt += 1;
        }
    }
    if deg < 8 {
        ts[nt] = (-1.0, 0.0, false);
        nt += 1;
    }
    let mut count = 0usize;
    let mut doubts = [[0.0; 4]; 8];
    let mut n_doubts = 0;
    for &(ct, st, maybe) in ts.iter().take(nt) {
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
        // The root's best failed candidate (smallest residual), in case none closes.
        let (mut closed, mut best) = (false, ([0.0; 4], f64::INFINITY));
        for &(cs, sn) in ss.iter().take(ns) {
            let r = mat_mul(&axis_angle(w1, ct, st), &mat_mul(&axis_angle(n1, cs, sn), &rb));
            let (r, resid) = polish(d, w, r);
            let q = math::mat_to_quat(&r);
            if !q.iter().all(|x| x.is_finite()) {
                continue;
            }
            if resid > FK_ACCEPT_RESIDUAL || refusing() {
                if resid < best.1 {
                    best = (q, resid);
                }
                continue;
            }
            closed = true;
            if count < 8 && !out.iter().take(count).any(|o| same_rotation(&o.0, &q)) {
                out[count] = (q, false);
                count += 1;
            }
        }
        if maybe && !closed && best.1.is_finite() && n_doubts < 8 {
            doubts[n_doubts] = best.0;
            n_doubts += 1;
        }
    }
    for q in doubts.iter().take(n_doubts) {
        if count < 8 && !out.iter().take(count).any(|o| same_rotation(&o.0, q)) {
            out[count] = (*q, true);
            count += 1;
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
    let (w, min_ua, uw) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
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
    let mut qs = [([0.0; 4], false); 8];
    let n = orient_finish(d, &w, &o, deg, &re, &im, &mut qs);
    let base = st | Status(input_limit_bits::<f64>(g, inp));
    for k in 0..n {
        let (q, unsure) = qs[k];
        let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
        let (_, rows) = closures(d, &r, &w);
        let mut st = base | Status(solution_bits(d, &r, &rows, &uw));
        st.set_if(unsure, Status::NOT_CONVERGED);
        out[k] = ([p[0], p[1], p[2], q[0], q[1], q[2], q[3]], st);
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
    crate::lanes::fused(
        #[inline(always)]
        || fk_branch_f64(g, inp, up, out),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    thread_local! {
        /// Set by a test on its own thread: the polish's acceptance refuses every candidate,
        /// so that the rule for roots that cannot be certified is what decides.
        static REFUSE: Cell<bool> = const { Cell::new(false) };
    }

    pub(super) fn refusing() -> bool {
        REFUSE.with(Cell::get)
    }

    #[test]
    fn roots_that_cannot_be_certified_are_returned_flagged_not_dropped() {
        // With every polish refused, no candidate is certified, so each mode comes back only
        // through the inclusion-disk rule: it must return exactly the certified modes of the
        // normal run (none lost, no complex root let in), each flagged not_converged, in the
        // lanes and in the fallback alike.
        let g = Geometry::default();
        let poses = crate::sample::sample_poses(400, 23, 150.0, 0.8);
        let mut rng = crate::sample::SplitMix(3);
        let (mut compared, mut inputs) = (0, Vec::new());
        for (i, pose) in poses.iter().enumerate() {
            let mut x = g.ik(pose).inputs.to_array();
            if i % 2 == 1 {
                for v in &mut x[3..] {
                    *v = rng.uniform(-3.0, 3.0);
                }
            }
            let inp = Inputs::from_array(x);
            let sure = g.fk_all(&inp);
            REFUSE.with(|r| r.set(true));
            let doubt = g.fk_all(&inp);
            let mut fallback = Vec::new();
            for up in [true, false] {
                let mut b = [([0.0; 7], Status::OK); 8];
                let n = fk_branch_scalar(&g, &x, up, &mut b);
                fallback.extend_from_slice(&b[..n]);
            }
            REFUSE.with(|r| r.set(false));
            assert!(sure.modes.iter().all(|m| !m.status.contains(Status::NOT_CONVERGED)));
            assert_eq!(doubt.modes.len(), sure.modes.len(), "input {i}: {x:?}");
            assert_eq!(fallback.len(), sure.modes.len(), "input {i}: {x:?}");
            for (a, b) in sure.modes.iter().zip(&doubt.modes) {
                assert_eq!(a.pose.to_array(), b.pose.to_array(), "input {i}");
                assert_eq!(b.status, a.status | Status::NOT_CONVERGED, "input {i}");
            }
            for (pose, st) in &fallback {
                assert!(st.contains(Status::NOT_CONVERGED));
                let q = [pose[3], pose[4], pose[5], pose[6]];
                assert!(
                    sure.modes.iter().any(|m| {
                        let a = m.pose.to_array();
                        same_rotation(&[a[3], a[4], a[5], a[6]], &q) && (0..3).all(|k| (a[k] - pose[k]).abs() < 1e-9)
                    }),
                    "input {i}: {pose:?} not among {:?}",
                    sure.modes.iter().map(|m| m.pose.to_array()).collect::<Vec<_>>()
                );
            }
            if !sure.modes.is_empty() {
                assert!(doubt.status.contains(Status::NOT_CONVERGED));
                assert!(!sure.status.contains(Status::NOT_CONVERGED));
            }
            compared += sure.modes.len();
            inputs.push((x, doubt));
        }
        assert!(compared > 2000, "{compared}");
        // The batch kernel under the same refusal: the same flagged slots, and the flag on
        // every input that has a mode.
        let n = inputs.len();
        let mut cols = vec![0.0; 6 * n];
        for (r, (x, _)) in inputs.iter().enumerate() {
            for k in 0..6 {
                cols[k * n + r] = x[k];
            }
        }
        let slots = crate::batch::FK_SLOTS * n;
        let (mut out, mut slot_st, mut st) = (vec![0.0; 7 * slots], vec![0u32; slots], vec![0u32; n]);
        REFUSE.with(|r| r.set(true));
        let total = crate::batch::fk_all(
            &g,
            faer::MatRef::from_column_major_slice(&cols, n, 6),
            faer::MatMut::from_column_major_slice_mut(&mut out, slots, 7),
            &mut slot_st,
            &mut st,
        )
        .unwrap();
        REFUSE.with(|r| r.set(false));
        assert_eq!(total, compared);
        for (r, (_, doubt)) in inputs.iter().enumerate() {
            assert_eq!(Status(st[r]), doubt.status, "row {r}");
            let flagged = slot_st[crate::batch::FK_SLOTS * r..][..crate::batch::FK_SLOTS]
                .iter()
                .filter(|&&s| Status(s).contains(Status::NOT_CONVERGED))
                .count();
            assert_eq!(flagged, doubt.modes.len(), "row {r}");
        }
    }

    #[test]
    fn every_mode_closes_within_the_acceptance_residual() {
        // Most candidates are accepted on a last Newton step below POLISH_DONE, without an
        // evaluation after it: the residual at the returned pose, computed here from scratch,
        // must still be within FK_ACCEPT_RESIDUAL. Inputs of poses near home and, for every
        // other one, wide random rotary inputs.
        let g = Geometry::default();
        let poses = crate::sample::sample_poses(2048, 21, 150.0, 0.6);
        let mut rng = crate::sample::SplitMix(8);
        let (mut modes, mut worst) = (0, 0.0f64);
        for (i, pose) in poses.iter().enumerate() {
            let mut x = g.ik(pose).inputs.to_array();
            if i % 2 == 1 {
                for v in &mut x[3..] {
                    *v = rng.uniform(-3.0, 3.0);
                }
            }
            let inp = Inputs::from_array(x);
            for m in g.fk_all(&inp).modes {
                let c = g.closure_residuals(&inp, &m.pose);
                let r = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                assert!(r <= FK_ACCEPT_RESIDUAL, "input {i}: residual {r:e} of {:?}", m.pose.to_array());
                assert!(!m.status.contains(Status::NOT_CONVERGED), "input {i}: an uncertified mode");
                worst = worst.max(r);
                modes += 1;
            }
        }
        assert!(modes > 10_000, "{modes} modes");
        eprintln!("{modes} modes, worst closure residual {worst:e}");
    }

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
