//! Forward kinematics (model.md §5): six inputs → every assembly mode, or the one tracked
//! from a hint pose.
//!
//! # Layout
//! - position FK: closed form, two mirror branches ([`Geometry::fk_position`]);
//! - all orientations: the spherical-mechanism resultant of degree 8 in `T = tan(t/2)`,
//!   roots by Aberth–Ehrlich iteration, each real root polished by Newton on SO(3) and
//!   de-duplicated, in SIMD lanes (the `orient` module; [`Geometry::fk_all`]);
//! - tracking: Newton on the closures from a hint, fixed iteration count, branch-free
//!   ([`Geometry::fk_track`]).

use crate::geometry::Geometry;
use crate::ik::{SINGULAR_EPS, pose_matrix};
use crate::lanes::{Real, kept};
use crate::limb::{Derived, limb_frame, r1_axis};
use crate::math::{self, V, V3, cross, dot};
use crate::pose::{Inputs, Pose};
use crate::status::Status;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Closure residual below which a polished candidate is accepted as a solution.
pub const FK_ACCEPT_RESIDUAL: f64 = 1e-11;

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
    ([kept(ok, x), kept(ok, y), kept(ok, z)], st)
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
/// `ψ = φ + φ_offset + ψ_home`), the smallest `|a_i × u_i|`, and `u_i × w_i` (the part of the
/// inverse-singularity test that every orientation at `p` shares; unused results cost nothing
/// once inlined).
#[inline(always)]
pub(crate) fn r1_axes<T: Real>(d: &Derived, p: V<T>, phi: [T; 3]) -> ([V<T>; 3], T, [V<T>; 3]) {
    let kc = |v: f64| p[0].k(v);
    let z = kc(0.0);
    let mut w = [[z; 3]; 3];
    let mut uw = [[z; 3]; 3];
    let mut min_ua = kc(f64::INFINITY);
    for i in 0..3 {
        let (_, u, e1, e2, cn) = limb_frame(d, i, p);
        let (s, c) = math::sincos(phi[i] + kc(d.psi_zero[i]));
        w[i] = r1_axis(d, i, u, e1, e2, c, s);
        uw[i] = cross(u, w[i]);
        min_ua = min_ua.min(cn);
    }
    (w, min_ua, uw)
}

/// Closure residuals `(R v_i')·w_i - cos α2` and the rows `(v_i × w_i)ᵀ` of `D`.
#[inline(always)]
pub(crate) fn closures<T: Real>(d: &Derived, r: &[V<T>; 3], w: &[V<T>; 3]) -> ([T; 3], [V<T>; 3]) {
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
pub(crate) fn quat_step<T: Real>(q: [T; 4], dl: V<T>) -> [T; 4] {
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
    let (w, min_ua, _) = r1_axes(d, p, [inp[3], inp[4], inp[5]]);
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
    let pose = [
        kept(good, p[0]),
        kept(good, p[1]),
        kept(good, p[2]),
        kept(good, s * q[0]),
        kept(good, s * q[1]),
        kept(good, s * q[2]),
        kept(good, s * q[3]),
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

/// Converts a quaternion array `(w, x, y, z)` and a position to a [`Pose`].
pub(crate) fn to_pose(p: V3, q: [f64; 4]) -> Pose {
    Pose::new(Vector3::new(p[0], p[1], p[2]), UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3])))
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
        let raw = crate::lanes::fused(
            #[inline(always)]
            || track_raw(self, &inputs.to_array(), &hint.to_array(), params),
        );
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
        crate::lanes::fused(
            #[inline(always)]
            || {
                let (w, _, _) = r1_axes(d, p, inputs.phi);
                let r = math::quat_to_mat(a[3], a[4], a[5], a[6]);
                closures(d, &r, &w).0
            },
        )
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
