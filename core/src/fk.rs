//! Forward kinematics (model.md §5): six inputs → every assembly mode, or the one tracked
//! from a hint pose.
//!
//! # Layout
//! - position FK: closed form, two mirror branches ([`Geometry::fk_position`]);
//! - all orientations: the spherical-mechanism resultant of degree 8 in `T = tan(t/2)`,
//!   roots by Aberth–Ehrlich iteration, each root polished by Newton and de-duplicated
//!   ([`Geometry::fk_all`]);
//! - tracking: Newton on the closures from a hint, fixed iteration count, branch-free
//!   ([`Geometry::fk_track`]).

use crate::geometry::Geometry;
use crate::ik::{SINGULAR_EPS, pose_matrix};
use crate::lanes::Real;
use crate::limb::{Derived, limb_frame, r1_axis};
use crate::math::{self, V, V3, cross, dot};
use crate::pose::{Inputs, Pose};
use crate::status::Status;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Position branch of an assembly mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Branch {
    /// `z = -h + √…` (the working branch, above the base plane).
    Up,
    /// `z = -h - √…` (the mirror image in the base plane).
    Down,
}

impl Branch {
    /// `"up"` or `"down"` (the CSV form).
    pub fn as_str(self) -> &'static str {
        match self {
            Branch::Up => "up",
            Branch::Down => "down",
        }
    }
}

/// One assembly mode: a pose that the inputs reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssemblyMode {
    /// Which position branch.
    pub branch: Branch,
    /// The pose.
    pub pose: Pose,
    /// Flags of this solution: input limits (`out_of_stroke`, `angle_out_of_range`) and
    /// singularity (`position_singular`, `orientation_singular`, `inverse_singular`).
    pub status: Status,
}

/// Every real assembly mode of a set of inputs (at most 8 per branch).
#[derive(Clone, Debug, PartialEq)]
pub struct FkSolutions {
    /// The solutions, up branch first.
    pub modes: Vec<AssemblyMode>,
    /// `no_assembly` (with `invalid_input` where the inputs were not finite) when `modes`
    /// is empty, else the input-limit flags.
    pub status: Status,
}

/// Tuning of tracking FK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackParams {
    /// Most Newton iterations (each lane stops once its step is below 1e-10 rad).
    pub iterations: usize,
    /// Closure residual (dimensionless) below which the result counts as converged.
    pub tolerance: f64,
    /// Largest rotation (rad) between hint and result that is accepted; beyond it the
    /// result is reported `not_converged` (Newton has jumped to another assembly mode).
    pub max_rotation: f64,
}

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams { iterations: 12, tolerance: 1e-11, max_rotation: 0.75 }
    }
}

/// Position FK of one branch per lane (model.md §5, §8a): `(p, status bits)`; `l` are the
/// prismatic readings, `up` selects the branch per lane.
#[inline(always)]
pub(crate) fn position_lanes<T: Real>(d: &Derived, l: [T; 3], up: T::Mask) -> (V<T>, T::Bits) {
    let c = |v: f64| l[0].k(v);
    let rho = [c(d.rho0[0]) + l[0], c(d.rho0[1]) + l[1], c(d.rho0[2]) + l[2]];
    let rhs = [c(d.pos_k[0]) - rho[0] * rho[0] + rho[1] * rho[1], c(d.pos_k[1]) - rho[0] * rho[0] + rho[2] * rho[2]];
    let x = c(d.pos_inv[0][0]) * rhs[0] + c(d.pos_inv[0][1]) * rhs[1];
    let y = c(d.pos_inv[1][0]) * rhs[0] + c(d.pos_inv[1][1]) * rhs[1];
    let dx = x - c(d.q[0][0]);
    let dy = y - c(d.q[0][1]);
    let zero = c(0.0);
    let (x, y, z, rad, root) = if d.tilted {
        // (x, y) = (x0, y0) + z g; with s = z + h_1 and e = (x0, y0) - q_1xy - h_1 g, sphere 1
        // is (1 + |g|²) s² + 2 (e·g) s + |e|² - ρ_1² = 0; the larger s is on the upward side.
        let (gx, gy) = (c(d.pos_g[0]), c(d.pos_g[1]));
        let h1 = c(-d.q[0][2]);
        let (ex, ey) = (dx - gx * h1, dy - gy * h1);
        let a = c(1.0) + gx * gx + gy * gy;
        let eg = ex * gx + ey * gy;
        let rad = eg * eg + a * (rho[0] * rho[0] - ex * ex - ey * ey);
        let root = rad.max(zero).sqrt();
        let s = T::select(up, root - eg, -root - eg) / a;
        let z = s - h1;
        (x + gx * z, y + gy * z, z, rad, root)
    } else {
        let rad = rho[0] * rho[0] - dx * dx - dy * dy;
        let root = rad.max(zero).sqrt();
        let h = c(d.q[0][2]);
        (x, y, T::select(up, h + root, h - root), rad, root)
    };
    let ok = rho[0].gt(zero) & rho[1].gt(zero) & rho[2].gt(zero) & rad.ge(zero);
    let mut st = T::bits_if(!ok, Status::NO_ASSEMBLY.0);
    st = st | T::bits_if(root.lt(c(SINGULAR_EPS) * rho[0]), Status::POSITION_SINGULAR.0);
    let nan = c(f64::NAN);
    ([T::select(ok, x, nan), T::select(ok, y, nan), T::select(ok, z, nan)], st)
}

/// Position FK of one branch for one input: `(p, status)`.
#[inline(always)]
pub(crate) fn position_raw(d: &Derived, l: [f64; 3], up: bool) -> (V3, Status) {
    let (p, st) = position_lanes::<f64>(d, l, up);
    (p, Status(st))
}

/// Flags for inputs (readings) whose model values lie outside the stroke or the rotary range,
/// per lane.
#[inline(always)]
pub(crate) fn input_limit_bits<T: Real>(g: &Geometry, inp: &[T; 6]) -> T::Bits {
    let gp = g.params();
    let d = g.derived();
    let c = |v: f64| inp[0].k(v);
    let mut st = inp[0].zero_bits();
    for i in 0..3 {
        let l = if d.l_off[i] != 0.0 { inp[i] + c(d.l_off[i]) } else { inp[i] };
        let l_ok = l.ge(c(gp.l_min)) & l.le(c(gp.l_max));
        st = st | T::bits_if(!l_ok, Status::OUT_OF_STROKE.0);
        let ph = inp[3 + i];
        let ph = if d.phi_off[i] != 0.0 { math::wrap_angle(ph + c(d.phi_off[i])) } else { ph };
        let p_ok = ph.ge(c(gp.phi_min)) & ph.le(c(gp.phi_max));
        st = st | T::bits_if(!p_ok, Status::ANGLE_OUT_OF_RANGE.0);
    }
    st
}

/// Flags for inputs outside the stroke or the rotary range.
#[inline(always)]
pub(crate) fn input_limit_flags(g: &Geometry, inp: &[f64; 6]) -> Status {
    Status(input_limit_bits::<f64>(g, inp))
}

/// R1 axes `w_i` at position `p` for the rotary readings `φ` (absolute
/// `ψ = φ + φ_offset + ψ_home`), and
/// the smallest `|a_i × u_i|`.
#[inline(always)]
pub(crate) fn r1_axes<T: Real>(d: &Derived, p: V<T>, phi: [T; 3]) -> ([V<T>; 3], T) {
    let kc = |v: f64| p[0].k(v);
    let z = kc(0.0);
    let mut w = [[z; 3]; 3];
    let mut min_ua = kc(f64::INFINITY);
    for i in 0..3 {
        let (_, u, e1, e2, cn) = limb_frame(d, i, p);
        let (s, c) = math::sincos(phi[i] + kc(d.psi_zero[i]));
        w[i] = r1_axis(d, i, u, e1, e2, c, s);
        min_ua = min_ua.min(cn);
    }
    (w, min_ua)
}

/// Closure residuals `(R v_i')·w_i - cos α2` and the rows `(v_i × w_i)ᵀ` of `D`.
#[inline(always)]
fn closures<T: Real>(d: &Derived, r: &[V<T>; 3], w: &[V<T>; 3]) -> ([T; 3], [V<T>; 3]) {
    let kc = |v: f64| w[0][0].k(v);
    let z = kc(0.0);
    let mut f = [z; 3];
    let mut rows = [[z; 3]; 3];
    for i in 0..3 {
        let v = math::mat_vec(r, math::splat3(w[0][0], d.vp[i]));
        f[i] = dot(v, w[i]) - kc(d.c_a2[i]);
        rows[i] = cross(v, w[i]);
    }
    (f, rows)
}

/// Solves `M x = b` for the 3×3 matrix with rows `m` by Cramer's rule; returns `(x, det)`.
#[inline(always)]
pub(crate) fn solve3<T: Real>(m: &[V<T>; 3], b: V<T>) -> (V<T>, T) {
    let kc = |v: f64| b[0].k(v);
    let c0 = cross(m[1], m[2]);
    let c1 = cross(m[2], m[0]);
    let c2 = cross(m[0], m[1]);
    let det = dot(m[0], c0);
    let inv = kc(1.0) / det;
    // x = adj(M) b / det, adj(M) columns are c0, c1, c2.
    let x = [
        (c0[0] * b[0] + c1[0] * b[1] + c2[0] * b[2]) * inv,
        (c0[1] * b[0] + c1[1] * b[1] + c2[1] * b[2]) * inv,
        (c0[2] * b[0] + c1[2] * b[1] + c2[2] * b[2]) * inv,
    ];
    (x, det)
}

/// `q ← normalize(q + ½ (0, δ) ⊗ q)`: a first-order retraction of `R ← exp([δ]×) R`.
#[inline(always)]
fn quat_step<T: Real>(q: [T; 4], dl: V<T>) -> [T; 4] {
    let kc = |v: f64| q[0].k(v);
    let h = math::scale(kc(0.5), dl);
    let qv = [q[1], q[2], q[3]];
    let dw = -dot(h, qv);
    let dv = math::add(math::scale(q[0], h), cross(h, qv));
    let n = [q[0] + dw, q[1] + dv[0], q[2] + dv[1], q[3] + dv[2]];
    let k = kc(1.0) / (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]).sqrt();
    [n[0] * k, n[1] * k, n[2] * k, n[3] * k]
}

/// Newton step (rad) below which a tracking lane stops iterating.
const FREEZE_STEP: f64 = 1e-10;

/// Raw output of tracking FK for one input row.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TrackRaw {
    pub pose: [f64; 7],
    pub status: Status,
}

/// Tracking FK per lane (branch-free, generic over the lane type: the batch kernel runs it
/// on eight rows at once, the per-pose API on one, with identical results).
#[inline(always)]
pub(crate) fn track_lanes<T: Real>(g: &Geometry, inp: &[T; 6], hint: &[T; 7], tp: &TrackParams) -> ([T; 7], T::Bits) {
    let d = g.derived();
    let c = |v: f64| inp[0].k(v);
    let (_, hint_ok) = pose_matrix(hint);
    let inputs_ok = inp.iter().fold(inp[0].true_mask(), |a, x| a & x.is_finite());
    let valid = hint_ok & inputs_ok;
    let up = d.above_base([hint[0], hint[1], hint[2]]);
    let (p, mut st) = position_lanes(d, [inp[0], inp[1], inp[2]], up);
    st = st | input_limit_bits(g, inp);
    let (w, min_ua) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
    st = st | T::bits_if(!min_ua.ge(c(SINGULAR_EPS)), Status::U_JOINT_SINGULAR.0);
    let hn = c(1.0) / (hint[3] * hint[3] + hint[4] * hint[4] + hint[5] * hint[5] + hint[6] * hint[6]).sqrt();
    let q0 = [hint[3] * hn, hint[4] * hn, hint[5] * hn, hint[6] * hn];
    let mut q = q0;
    let mut last_step = c(f64::INFINITY);
    // A lane freezes once its step is below FREEZE_STEP (the next would be ~its square): the
    // register stops when every lane has frozen, and a lane's result does not depend on its
    // neighbours, so batch and per-pose results stay identical.
    let mut active = valid;
    for _ in 0..tp.iterations {
        if !T::any(active) {
            break;
        }
        let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
        let (f, rows) = closures(d, &r, &w);
        let (dl, _) = solve3(&rows, [-f[0], -f[1], -f[2]]);
        // Damp steps longer than 0.5 rad (far hints) to keep Newton in its basin.
        let len = math::norm(dl);
        let k = T::select(len.gt(c(0.5)), c(0.5) / len, c(1.0));
        let dl = math::scale(k, dl);
        // A singular step (NaN) leaves q unchanged and stops the lane; the residual test
        // below then fails.
        let finite = dl[0].is_finite() & dl[1].is_finite() & dl[2].is_finite();
        let take = active & finite;
        let qn = quat_step(q, dl);
        for k in 0..4 {
            q[k] = T::select(take, qn[k], q[k]);
        }
        last_step = T::select(active, T::select(finite, len, c(f64::INFINITY)), last_step);
        active = take & len.gt(c(FREEZE_STEP));
    }
    let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
    let (f, rows) = closures(d, &r, &w);
    let res = f[0].abs().max(f[1].abs()).max(f[2].abs());
    let det_d = math::det3(rows[0], rows[1], rows[2]);
    // Rotation between hint and result: 2 acos(|q0·q|).
    let qd = (q0[0] * q[0] + q0[1] * q[1] + q0[2] * q[2] + q0[3] * q[3]).abs().min(c(1.0));
    let rot = c(2.0) * math::acos(qd);
    let converged = res.le(c(tp.tolerance)) & last_step.le(c(1e-6)) & rot.le(c(tp.max_rotation));
    st = st | T::bits_if(!det_d.abs().ge(c(SINGULAR_EPS)), Status::ORIENTATION_SINGULAR.0);
    let assembled = position_ok::<T>(p[0]);
    st = st | T::bits_if(assembled & !converged, Status::NOT_CONVERGED.0);
    let good = valid & assembled & converged;
    let s = T::select(q[0].lt(c(0.0)), c(-1.0), c(1.0));
    let nan = c(f64::NAN);
    let pose = [
        T::select(good, p[0], nan),
        T::select(good, p[1], nan),
        T::select(good, p[2], nan),
        T::select(good, s * q[0], nan),
        T::select(good, s * q[1], nan),
        T::select(good, s * q[2], nan),
        T::select(good, s * q[3], nan),
    ];
    let status = T::select_bits(valid, st, T::bits_if(inp[0].true_mask(), Status::INVALID_INPUT.0));
    (pose, status)
}

/// A position FK lane assembled (its coordinates are not NaN).
#[inline(always)]
fn position_ok<T: Real>(x: T) -> T::Mask {
    !x.is_nan()
}

/// Tracking FK for one input row.
#[inline(always)]
pub(crate) fn track_raw(g: &Geometry, inp: &[f64; 6], hint: &[f64; 7], tp: &TrackParams) -> TrackRaw {
    let (pose, st) = track_lanes::<f64>(g, inp, hint, tp);
    TrackRaw { pose, status: Status(st) }
}

// ---------------------------------------------------------------------------------------
// All orientation solutions of the spherical sub-problem.

/// Polynomial coefficients, lowest degree first.
type Poly<const N: usize> = [f64; N];

fn poly_mul<const A: usize, const B: usize, const C: usize>(a: &Poly<A>, b: &Poly<B>) -> Poly<C> {
    let mut c = [0.0; C];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

fn poly_sub<const N: usize>(a: &Poly<N>, b: &Poly<N>) -> Poly<N> {
    let mut c = *a;
    for (x, y) in c.iter_mut().zip(b) {
        *x -= y;
    }
    c
}

/// The T-quadratic of `c_c cos t + c_s sin t + c_1` times `(1 + T²)`.
fn half_angle_quadratic(c: [f64; 3]) -> Poly<3> {
    [c[0] + c[2], 2.0 * c[1], c[2] - c[0]]
}

/// The radius of the Aberth start circle for `p` (normalised, degree `deg`): the circle of the
/// roots' geometric mean `|p0/pn|^(1/n)` (Cauchy's bound when `p0 = 0`), which puts the starts
/// among the roots rather than far outside them.
pub(crate) fn start_radius(p: &[f64; 9], deg: usize) -> f64 {
    let lead = p[deg];
    let mut bound = 0.0f64;
    for &c in &p[..deg] {
        bound = bound.max((c / lead).abs());
    }
    let gm = (p[0] / lead).abs().powf(1.0 / deg as f64);
    if gm > 0.0 && gm.is_finite() { gm } else { 1.0 + bound }.clamp(1e-3, 1e8)
}

/// All complex roots `(re, im)` of the polynomial `p` (lowest degree first, degree `deg` ≥ 1,
/// leading coefficient nonzero) by Aberth–Ehrlich iteration from the circle of `radius`,
/// generic over the lane type: one register of polynomials (all of degree `deg`) at once,
/// lane by lane the same operations as on one `f64` (each lane's roots freeze on their own,
/// so a batch gives the per-pose roots bit for bit).
///
/// Each root freezes once its step is below 1e-12 of its size (the SO(3) Newton polish that
/// follows supplies the last digits); the iteration ends when every root of every lane has
/// frozen, after at most 100 sweeps.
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
    for _ in 0..100 {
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
            // Converged: `res` is the residual of the `r` returned (no second evaluation).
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

/// Closure residual below which a polished candidate is accepted as a solution.
pub const FK_ACCEPT_RESIDUAL: f64 = 1e-11;

/// The spherical sub-problem of one input and branch reduced to one polynomial: the frame
/// (`R_b`, the cone point `n1`), the bilinear forms of constraints 2 and 3, and their
/// degree-8 resultant in `T = tan(t/2)`, normalised.
pub(crate) struct OrientSetup {
    rb: [V3; 3],
    n1: V3,
    m: [[[f64; 3]; 3]; 2],
    /// The resultant (lowest degree first), scaled to a largest coefficient of 1.
    pub(crate) p: [f64; 9],
    /// Its degree once vanishing leading terms are dropped; 0 when it has no roots to find.
    pub(crate) deg: usize,
}

/// Sets up the spherical sub-problem for the R1 axes `w` (model.md §5).
pub(crate) fn orient_setup(d: &Derived, w: &[V3; 3]) -> OrientSetup {
    // The cone of limb 1 has half-angle α2_1; constraints 2 and 3 close with α2_2, α2_3.
    let (c_a2, s_a2) = (d.c_a2[0], (1.0 - d.c_a2[0] * d.c_a2[0]).max(0.0).sqrt());
    let w1 = w[0];
    // Orthonormal basis (k1, k2) of the plane normal to w1.
    let helper = if w1[0].abs() < 0.6 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let k1 = {
        let c = cross(w1, helper);
        math::scale(1.0 / math::norm(c), c)
    };
    let k2 = cross(w1, k1);
    // A generic point n1 on the cone of half-angle α2 about w1 (keeps t = π off special poses).
    let tau: f64 = 0.917_307_942_216_105;
    let n1 = math::add(math::scale(c_a2, w1), math::scale(s_a2, math::lin2(tau.cos(), k1, tau.sin(), k2)));
    // R_b: a rotation with R_b v1' = n1.
    let v1 = d.vp[0];
    let axis = cross(v1, n1);
    let an = math::norm(axis);
    let cb = dot(v1, n1);
    let rb = if an > 1e-12 {
        axis_angle(math::scale(1.0 / an, axis), cb, an)
    } else if cb > 0.0 {
        [[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]]
    } else {
        let h = if v1[0].abs() < 0.6 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
        let c = cross(v1, h);
        axis_angle(math::scale(1.0 / math::norm(c), c), -1.0, 0.0)
    };
    // Bilinear forms of constraints 2, 3 in (cos t, sin t, 1) × (cos s, sin s, 1).
    let mut m = [[[0.0; 3]; 3]; 2];
    for (idx, i) in [1usize, 2].into_iter().enumerate() {
        let mi = math::mat_vec(&rb, d.vp[i]);
        let m0 = math::scale(dot(n1, mi), n1);
        let mc = math::sub(mi, m0);
        let ms = cross(n1, mi);
        let y0 = math::scale(dot(w1, w[i]), w1);
        let yc = math::sub(w[i], y0);
        let ys = math::scale(-1.0, cross(w1, w[i]));
        let ys_ = [yc, ys, y0];
        let ms_ = [mc, ms, m0];
        for j in 0..3 {
            for k in 0..3 {
                m[idx][j][k] = dot(ys_[j], ms_[k]);
            }
        }
        m[idx][2][2] -= d.c_a2[i];
    }
    // Coefficients of U², U, 1 as T-quadratics.
    let coef = |mm: &[[f64; 3]; 3]| {
        let col = |f: &dyn Fn(usize) -> f64| half_angle_quadratic([f(0), f(1), f(2)]);
        (col(&|j| mm[j][2] - mm[j][0]), col(&|j| 2.0 * mm[j][1]), col(&|j| mm[j][0] + mm[j][2]))
    };
    let (a2, a1, a0) = coef(&m[0]);
    let (b2, b1, b0) = coef(&m[1]);
    let x: Poly<5> = poly_sub(&poly_mul(&a2, &b0), &poly_mul(&a0, &b2));
    let y: Poly<5> = poly_sub(&poly_mul(&a2, &b1), &poly_mul(&a1, &b2));
    let z: Poly<5> = poly_sub(&poly_mul(&a1, &b0), &poly_mul(&a0, &b1));
    let res: Poly<9> = poly_sub(&poly_mul(&x, &x), &poly_mul(&y, &z));
    let scale_c = res.iter().fold(0.0f64, |a, c| a.max(c.abs()));
    let mut p = [0.0; 9];
    let mut deg = 0;
    if scale_c > 0.0 && scale_c.is_finite() {
        p = res.map(|c| c / scale_c);
        deg = 8;
        while deg > 0 && p[deg].abs() < 1e-13 {
            deg -= 1;
        }
    }
    OrientSetup { rb, n1, m, p, deg }
}

/// The orientations from the resultant's complex roots `(re, im)` (the first `setup.deg`):
/// each real(ish) root, and `t = π` (`T = ∞`, for leading terms that vanish), gives the angle
/// about `w1`; the second angle follows from constraints 2 and 3; each candidate is polished
/// by Newton on SO(3) and kept if it closes. Returns how many were written to `out`.
pub(crate) fn orient_finish(
    d: &Derived,
    w: &[V3; 3],
    setup: &OrientSetup,
    re: &[f64; 8],
    im: &[f64; 8],
    out: &mut [[f64; 4]; 8],
) -> usize {
    let OrientSetup { rb, n1, m, .. } = *setup;
    let w1 = w[0];
    let mut ts: [(f64, f64); 9] = [(0.0, 0.0); 9];
    let mut nt = 0;
    for k in 0..setup.deg {
        let (zr, zi) = (re[k], im[k]);
        if zi.abs() <= 1e-4 * (1.0 + (zr * zr + zi * zi).sqrt()) {
            let t = zr;
            let den = 1.0 + t * t;
            ts[nt] = ((1.0 - t * t) / den, 2.0 * t / den);
            nt += 1;
        }
    }
    if setup.deg < 8 {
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
            if dm.min(dp) < 1e-7 {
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
        let lin = |mm: &[[f64; 3]; 3]| {
            let mut o = [0.0; 3];
            for (k, ok) in o.iter_mut().enumerate() {
                *ok = f[0] * mm[0][k] + f[1] * mm[1][k] + f[2] * mm[2][k];
            }
            o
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
        // Also the two roots of each single equation when the pair is ill-conditioned.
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

/// Converts a quaternion array `(w, x, y, z)` and a position to a [`Pose`].
fn to_pose(p: V3, q: [f64; 4]) -> Pose {
    Pose::new(Vector3::new(p[0], p[1], p[2]), UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3])))
}

/// `u_i × w_i` per limb at the position `p`: the part of the inverse-singularity test that
/// every orientation of a branch shares.
fn limb_normals(d: &Derived, p: V3, w: &[V3; 3]) -> [V3; 3] {
    std::array::from_fn(|i| {
        let (_, u, _, _, _) = limb_frame(d, i, p);
        cross(u, w[i])
    })
}

/// Solution flags of an FK orientation: det D and the b_i (`uw`: [`limb_normals`]).
fn orientation_flags(d: &Derived, q: [f64; 4], w: &[V3; 3], uw: &[V3; 3]) -> Status {
    let r = math::quat_to_mat(q[0], q[1], q[2], q[3]);
    let (_, rows) = closures(d, &r, w);
    let mut st = Status::OK;
    st.set_if(math::det3(rows[0], rows[1], rows[2]).abs() < SINGULAR_EPS, Status::ORIENTATION_SINGULAR);
    for i in 0..3 {
        let v = math::mat_vec(&r, d.vp[i]);
        st.set_if(dot(v, uw[i]).abs() < SINGULAR_EPS, Status::INVERSE_SINGULAR);
    }
    st
}

/// One input's branch up to the polynomial: its position, the R1 axes and the resultant.
pub(crate) struct BranchSetup {
    p: V3,
    st: Status,
    w: [V3; 3],
    pub(crate) orient: OrientSetup,
}

/// The setup of one branch, `None` when it has no assembly (no position, or a degenerate R1
/// axis).
pub(crate) fn branch_setup(g: &Geometry, inp: &[f64; 6], up: bool) -> Option<BranchSetup> {
    let d = g.derived();
    let (p, st) = position_raw(d, [inp[0], inp[1], inp[2]], up);
    if st.intersects(Status::NO_ASSEMBLY) {
        return None;
    }
    let (w, min_ua) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
    if !(min_ua >= SINGULAR_EPS) {
        return None;
    }
    Some(BranchSetup { p, st, w, orient: orient_setup(d, &w) })
}

/// The assembly modes of a set-up branch from its resultant's roots `(re, im)`, written into
/// `out` as `(pose array, status)`; returns how many.
pub(crate) fn branch_finish(
    g: &Geometry,
    inp: &[f64; 6],
    b: &BranchSetup,
    re: &[f64; 8],
    im: &[f64; 8],
    out: &mut [([f64; 7], Status); 8],
) -> usize {
    let d = g.derived();
    let mut qs = [[0.0; 4]; 8];
    let n = orient_finish(d, &b.w, &b.orient, re, im, &mut qs);
    let base = b.st | input_limit_flags(g, inp);
    let p = b.p;
    let uw = limb_normals(d, p, &b.w);
    for k in 0..n {
        let q = qs[k];
        out[k] = ([p[0], p[1], p[2], q[0], q[1], q[2], q[3]], base | orientation_flags(d, q, &b.w, &uw));
    }
    n
}

/// The resultant's roots `(re, im)` for one polynomial alone (none when `deg` is 0).
pub(crate) fn scalar_roots(o: &OrientSetup) -> ([f64; 8], [f64; 8]) {
    let (mut re, mut im) = ([0.0; 8], [0.0; 8]);
    if o.deg > 0 {
        aberth::<f64>(&o.p, o.deg, start_radius(&o.p, o.deg), &mut re, &mut im);
    }
    (re, im)
}

/// One branch's assembly modes written into `out` as `(pose array, status)`.
pub(crate) fn fk_branch(g: &Geometry, inp: &[f64; 6], up: bool, out: &mut [([f64; 7], Status); 8]) -> usize {
    let Some(b) = branch_setup(g, inp, up) else { return 0 };
    let (re, im) = scalar_roots(&b.orient);
    branch_finish(g, inp, &b, &re, &im, out)
}

impl Geometry {
    /// Position FK (model.md §5, the paper's Eqs. 3–6) of one branch: `None` when a limb
    /// would be of length ≤ 0 or the spheres do not meet (`no_assembly`).
    ///
    /// ```
    /// use tlpm_core::{Branch, Geometry};
    /// let g = Geometry::default();
    /// let ik = g.ik(&tlpm_core::Pose::new(nalgebra::Vector3::new(100.0, 100.0, 100.0),
    ///     nalgebra::UnitQuaternion::identity()));
    /// let down = g.fk_position(ik.inputs.l, Branch::Down).unwrap();
    /// assert!((down.z + 1280.0).abs() < 1e-9); // the paper's Table 1 mirror solution
    /// ```
    pub fn fk_position(&self, l: [f64; 3], branch: Branch) -> Option<Vector3<f64>> {
        let (p, st) = position_raw(self.derived(), l, branch == Branch::Up);
        (!st.intersects(Status::NO_ASSEMBLY)).then(|| Vector3::new(p[0], p[1], p[2]))
    }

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

    /// Tracking FK: the assembly mode that Newton on the closures reaches from `hint`
    /// (model.md §5). The branch is the hint's side of the base plane. Returns the pose
    /// only when it converged within [`TrackParams::max_rotation`] of the hint; otherwise
    /// the status says why (`not_converged`, `no_assembly`, `invalid_input`, …).
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose, TrackParams};
    /// let g = Geometry::default();
    /// let (pose, status) = g.fk_track(&g.ik(&Pose::home()).inputs, &Pose::home(), &TrackParams::default());
    /// assert!(status.is_ok());
    /// assert!(pose.unwrap().position.norm() < 1e-9);
    /// ```
    pub fn fk_track(&self, inputs: &Inputs, hint: &Pose, params: &TrackParams) -> (Option<Pose>, Status) {
        let raw = track_raw(self, &inputs.to_array(), &hint.to_array(), params);
        let x = raw.pose;
        let ok = x.iter().all(|v| v.is_finite());
        (ok.then(|| to_pose([x[0], x[1], x[2]], [x[3], x[4], x[5], x[6]])), raw.status)
    }
}

impl Geometry {
    /// The three closure residuals `(R v_i')·w_i - cos α2` of `pose` for `inputs` (model.md
    /// §3, §5), with `w_i` built from `φ_i` at the pose's position. Zero for every assembly
    /// mode that the inputs reach (the lengths are checked separately: see
    /// [`Geometry::length_residuals`]).
    pub fn closure_residuals(&self, inputs: &Inputs, pose: &Pose) -> [f64; 3] {
        let d = self.derived();
        let a = pose.to_array();
        let p = [a[0], a[1], a[2]];
        let (w, _) = r1_axes(d, p, inputs.phi);
        let r = math::quat_to_mat(a[3], a[4], a[5], a[6]);
        closures(d, &r, &w).0
    }

    /// `|p - q_i| - l_i0 - l_offset_i - l_i` for each limb: zero when the pose's position matches the
    /// prismatic inputs.
    pub fn length_residuals(&self, inputs: &Inputs, pose: &Pose) -> [f64; 3] {
        let d = self.derived();
        let p = pose.position;
        std::array::from_fn(|i| {
            let q = d.q[i];
            ((p.x - q[0]).powi(2) + (p.y - q[1]).powi(2) + (p.z - q[2]).powi(2)).sqrt() - d.rho0[i] - inputs.l[i]
        })
    }
}
