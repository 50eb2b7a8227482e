//! Inverse kinematics (model.md §3–§4): pose → six inputs.

use crate::geometry::Geometry;
use crate::lanes::{Real, fused, kept};
use crate::limb::{Derived, LimbIk, limb_ik_mode, sigma_of};
use crate::math::{self, V, V3, atan2, atan2_nonzero, cross, dot};
use crate::pose::{Inputs, Pose, QUAT_NORM_TOL};
use crate::status::Status;

/// Threshold on dimensionless singularity measures (`|a_i × u_i|`, `|b_i|`, determinants of
/// unit-row matrices) below which a pose is flagged singular.
pub const SINGULAR_EPS: f64 = 1e-9;

/// `(limbs, R, status bits, valid)` of [`ik_full`].
pub(crate) type IkFull<T> = ([LimbIk<T>; 3], [V<T>; 3], <T as Real>::Bits, <T as Real>::Mask);

/// Full IK of all three limbs at a pose (frames, axes, `b_i`) with the IK status flags, for
/// the interference kernel: `(limbs, R, status bits, valid)`. (The Jacobian kernel goes limb
/// by limb instead: holding all three solutions cost it a 4 KB copy per register; the
/// interference kernel measured no better so.)
#[inline(always)]
pub(crate) fn ik_full<T: Real>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> IkFull<T> {
    let d = g.derived();
    let (r, valid) = pose_matrix(x);
    let p = [x[0], x[1], x[2]];
    let limbs =
        [limb_ik_mode(d, 0, p, &r, sigma[0]), limb_ik_mode(d, 1, p, &r, sigma[1]), limb_ik_mode(d, 2, p, &r, sigma[2])];
    let mut st = x[0].zero_bits();
    for (i, k) in limbs.iter().enumerate() {
        st = st | limb_status(g, i, k);
    }
    (limbs, r, st, valid)
}

/// The IK status flags of limb `i`'s solution `k`: stroke, rotary range, reach, singular U
/// joint, `b_i` and position.
#[inline(always)]
pub(crate) fn limb_status<T: Real>(g: &Geometry, i: usize, k: &LimbIk<T>) -> T::Bits {
    let d = g.derived();
    let gp = g.params();
    let c = |v: f64| k.rho.k(v);
    let li = k.rho - c(d.l0[i]);
    let stroke_ok = li.ge(c(gp.l_min)) & li.le(c(gp.l_max));
    let mut st = T::bits_if(!stroke_ok, Status::OUT_OF_STROKE.0);
    // Wrapped inputs lie in (-π, π]: with the full range no angle is needed for the flag.
    let full_range = gp.phi_min <= -std::f64::consts::PI && gp.phi_max >= std::f64::consts::PI;
    if !full_range {
        let ph = math::wrap_angle(atan2(k.sin_psi, k.cos_psi) - c(d.psi_home[i]));
        let range_ok = ph.ge(c(gp.phi_min)) & ph.le(c(gp.phi_max));
        st = st | T::bits_if(k.reachable & !range_ok, Status::ANGLE_OUT_OF_RANGE.0);
    }
    st = st | T::bits_if(!k.reachable, Status::UNREACHABLE.0);
    st = st | T::bits_if(!k.ua_cross.ge(c(SINGULAR_EPS)), Status::U_JOINT_SINGULAR.0);
    st = st | T::bits_if(k.reachable & k.b.abs().lt(c(SINGULAR_EPS)), Status::INVERSE_SINGULAR.0);
    st | T::bits_if(!k.rho.gt(c(0.0)), Status::POSITION_SINGULAR.0)
}

/// Raw IK kernel output for one pose.
#[derive(Clone, Copy, Debug)]
pub(crate) struct IkRaw {
    pub l: [f64; 3],
    pub phi: [f64; 3],
    pub status: Status,
}

/// Validates a pose array and returns its rotation matrix and validity. A quaternion within
/// [`QUAT_NORM_TOL`] of unit norm is renormalised (through the `2/|q|²` form of the matrix,
/// which needs no square root).
#[inline(always)]
pub(crate) fn pose_matrix<T: Real>(x: &[T; 7]) -> ([V<T>; 3], T::Mask) {
    let kc = |v: f64| x[0].k(v);
    let n2 = x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6];
    // Σ x_k·0 is 0 when every component is finite and NaN otherwise (∞·0 = NaN).
    let mut zero_sum = x[0] * kc(0.0);
    for v in &x[1..] {
        zero_sum = v.mul_add(kc(0.0), zero_sum);
    }
    let finite = !zero_sum.is_nan();
    // |n - 1| ≤ tol  ⇔  (1 - tol)² ≤ n² ≤ (1 + tol)².
    let lo = kc((1.0 - QUAT_NORM_TOL) * (1.0 - QUAT_NORM_TOL));
    let hi = kc((1.0 + QUAT_NORM_TOL) * (1.0 + QUAT_NORM_TOL));
    let valid = finite & n2.ge(lo) & n2.le(hi);
    (math::quat_to_mat_scaled(x[3], x[4], x[5], x[6], kc(2.0) / n2), valid)
}

/// The lean IK of one limb: `(ρ_i, ψ_i, reachable, U joint singular, inverse singular)`.
///
/// Every quantity of model.md §4 is scaled by `K = ρ |a × d|` (`d = p - q_i`), which removes
/// all divisions: `A_K = sin α1 ρ (a×d)·v`, `B_K = sin α1 (d × (a×d))·v`,
/// `C_K = (cos α2 ρ - cos α1 d·v) |a×d|`, and `ψ = atan2(B, A) + σ acos(C/r)` is evaluated as
/// the single `atan2(B C + σ A S, A C - σ B S)` with `S = √(A² + B² - C²)` (the same angle:
/// both arguments are `r²` times `sin ψ`, `cos ψ`).
#[inline(always)]
pub(crate) fn limb_ik_lean<T: Real>(
    d: &Derived,
    i: usize,
    p: V<T>,
    r: &[V<T>; 3],
    sigma: f64,
) -> (T, T, T::Mask, T::Mask, T::Mask) {
    let c = |v: f64| p[0].k(v);
    let dv = math::sub(p, math::splat3(p[0], d.q[i]));
    let rho = dot(dv, dv).sqrt();
    let cd = cross(math::splat3(p[0], d.ua[i]), dv);
    let cn = dot(cd, cd).sqrt();
    let v = math::mat_vec(r, math::splat3(p[0], d.vp[i]));
    let ak = c(d.s_a1[i]) * rho * dot(cd, v);
    let bk = c(d.s_a1[i]) * dot(cross(dv, cd), v);
    let ck = c(d.c_a2[i]).mul_add(rho, -(c(d.c_a1[i]) * dot(dv, v))) * cn;
    let r2 = ak.mul_add(ak, bk * bk);
    let s2 = ck.mul_add(-ck, r2);
    let reachable = s2.ge(c(0.0)) & r2.gt(c(0.0));
    let sk = s2.max(c(0.0)).sqrt();
    let (sa, sb) = (c(sigma) * ak, c(sigma) * bk);
    // Where reachable, (y, x) has length r² > 0 (both arguments are r² times sin ψ, cos ψ);
    // elsewhere ψ is not used.
    let psi = atan2_nonzero(bk.mul_add(ck, sa * sk), ak.mul_add(ck, -(sb * sk)));
    let ua_bad = cn.lt(c(SINGULAR_EPS) * rho);
    // |b| = S / K in unscaled units: singular when S_K < eps K.
    let inv_bad = sk.lt(c(SINGULAR_EPS) * rho * cn);
    (rho, psi, reachable, ua_bad, inv_bad)
}

/// IK of one pose `[x, y, z, qw, qx, qy, qz]` per lane with modes `sigma` (model.md §4):
/// `(l, φ, status bits)`. Branch-free and generic over the lane type, so the batch kernels
/// run it on eight poses at once and the per-pose API on one, with identical results.
#[inline(always)]
pub(crate) fn ik_lanes<T: Real>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> ([T; 3], [T; 3], T::Bits) {
    let (r, valid) = pose_matrix(x);
    let p = [x[0], x[1], x[2]];
    // One limb: its two readings and its six flag masks (stroke, range, unreachable, U joint,
    // inverse, position). Called with constant indices so that the three limbs are unrolled.
    #[inline(always)]
    fn limb<T: Real>(
        g: &Geometry,
        p: V<T>,
        r: &[V<T>; 3],
        valid: T::Mask,
        sigma: f64,
        i: usize,
    ) -> (T, T, [T::Mask; 6]) {
        let (d, gp) = (g.derived(), g.params());
        let c = |v: f64| p[0].k(v);
        let (rho, psi, reachable, ua_bad, inv_bad) = limb_ik_lean(d, i, p, r, sigma);
        let li = rho - c(d.l0[i]);
        // ψ ∈ [-π, π] and ψ_home ∈ (-π, π]: their difference wraps with two selects.
        let ph = math::wrap_angle_small(psi - c(d.psi_home[i]));
        // (Written as the bad side of each test: a valid pose has finite ρ and ψ, and an
        // invalid one gets only the invalid_input flag.)
        let flags = [
            li.lt(c(gp.l_min)) | li.gt(c(gp.l_max)),
            reachable & (ph.lt(c(gp.phi_min)) | ph.gt(c(gp.phi_max))),
            !reachable,
            ua_bad,
            reachable & inv_bad,
            rho.le(c(0.0)),
        ];
        (kept(valid, d.l_reading(i, li)), kept(valid & reachable, d.phi_reading(i, ph)), flags)
    }
    let (l0, phi0, f0) = limb(g, p, &r, valid, sigma[0], 0);
    let (l1, phi1, f1) = limb(g, p, &r, valid, sigma[1], 1);
    let (l2, phi2, f2) = limb(g, p, &r, valid, sigma[2], 2);
    let (l, phi) = ([l0, l1, l2], [phi0, phi1, phi2]);
    let any = |k: usize| f0[k] | f1[k] | f2[k];
    let (stroke_bad, range_bad, unreach, ua_bad, inv_bad, rho_bad) = (any(0), any(1), any(2), any(3), any(4), any(5));
    let st = T::bits_if(stroke_bad, Status::OUT_OF_STROKE.0)
        | T::bits_if(range_bad, Status::ANGLE_OUT_OF_RANGE.0)
        | T::bits_if(unreach, Status::UNREACHABLE.0)
        | T::bits_if(ua_bad, Status::U_JOINT_SINGULAR.0)
        | T::bits_if(inv_bad, Status::INVERSE_SINGULAR.0)
        | T::bits_if(rho_bad, Status::POSITION_SINGULAR.0);
    // Invalid input: NaN results and only the invalid_input flag.
    let st = T::select_bits(valid, st, T::bits_if(x[0].true_mask(), Status::INVALID_INPUT.0));
    (l, phi, st)
}

/// [`ik_lanes`] for one pose.
#[inline(always)]
pub(crate) fn ik_raw(g: &Geometry, x: &[f64; 7], sigma: [f64; 3]) -> IkRaw {
    let (l, phi, st) = ik_lanes::<f64>(g, x, sigma);
    IkRaw { l, phi, status: Status(st) }
}

/// The result of inverse kinematics for one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// The six inputs (`φ_i` is NaN for a limb that cannot reach the orientation).
    pub inputs: Inputs,
    /// Flags: `invalid_input`, `out_of_stroke`, `angle_out_of_range`, `unreachable`,
    /// `u_joint_singular`, `inverse_singular`, `position_singular`.
    pub status: Status,
}

impl Geometry {
    /// Inverse kinematics with the configured working modes (model.md §4):
    /// `l_i = |p - q_i| - l_i0`, `φ_i = wrap(atan2(B, A) + σ_i acos(C/r) - ψ_i^home)`.
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose};
    /// let g = Geometry::default();
    /// let s = g.ik(&Pose::home());
    /// assert!(s.status.is_ok());
    /// assert!(s.inputs.l.iter().chain(&s.inputs.phi).all(|x| x.abs() < 1e-12));
    /// ```
    pub fn ik(&self, pose: &Pose) -> IkSolution {
        self.ik_array(&pose.to_array())
    }

    /// Inverse kinematics with other working modes `σ_i ∈ {+1, -1}` (φ still measured from
    /// the configured modes' home angles).
    pub fn ik_with_modes(&self, pose: &Pose, modes: [i8; 3]) -> IkSolution {
        let raw = fused(
            #[inline(always)]
            || ik_raw(self, &pose.to_array(), sigma_of(modes)),
        );
        IkSolution { inputs: Inputs { l: raw.l, phi: raw.phi }, status: raw.status }
    }

    /// Inverse kinematics of a raw `[x, y, z, qw, qx, qy, qz]` array (validated here: NaN,
    /// infinities and non-unit quaternions give `invalid_input`).
    pub fn ik_array(&self, pose: &[f64; 7]) -> IkSolution {
        let raw = fused(
            #[inline(always)]
            || ik_raw(self, pose, self.derived().sigma),
        );
        IkSolution { inputs: Inputs { l: raw.l, phi: raw.phi }, status: raw.status }
    }
}

/// The joint axes of one limb at a pose (model.md §1, §3), for drawing and inspection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimbAxes {
    /// Base point `q_i`.
    pub q: nalgebra::Vector3<f64>,
    /// Limb axis `u_i` (base → `p`).
    pub u: nalgebra::Vector3<f64>,
    /// R1 axis `w_i`.
    pub w: nalgebra::Vector3<f64>,
    /// R2 axis `v_i = R v_i'`.
    pub v: nalgebra::Vector3<f64>,
}

impl Geometry {
    /// The axes of the three limbs at `pose` with the configured modes, or `None` when some
    /// limb cannot reach the orientation (or the pose is invalid or U-joint singular).
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose};
    /// let g = Geometry::default();
    /// let limbs = g.limb_axes(&Pose::home()).unwrap();
    /// // The closure of every limb: w_i · v_i = cos α2.
    /// for l in limbs {
    ///     assert!((l.w.dot(&l.v) - g.params().alpha2[0].cos()).abs() < 1e-12);
    /// }
    /// ```
    pub fn limb_axes(&self, pose: &Pose) -> Option<[LimbAxes; 3]> {
        use nalgebra::Vector3;
        let ik = self.ik(pose);
        if ik.status.intersects(Status(Status::INVALID_INPUT.0 | Status::UNREACHABLE.0 | Status::U_JOINT_SINGULAR.0)) {
            return None;
        }
        let gp = self.params();
        let v3 = |a: V3| Vector3::new(a[0], a[1], a[2]);
        let (q, ua, vp, psi_home) = (self.base_points(), self.u_axes(), self.platform_axes(), self.psi_home());
        let axes = std::array::from_fn(|i| {
            let qi = v3(q[i]);
            let u = (pose.position - qi).normalize();
            let e1 = v3(ua[i]).cross(&u).normalize();
            let e2 = u.cross(&e1);
            let psi = ik.inputs.phi[i] + gp.phi_offset[i] + psi_home[i];
            let w = gp.alpha1[i].cos() * u + gp.alpha1[i].sin() * (psi.cos() * e1 + psi.sin() * e2);
            LimbAxes { q: qi, u, w, v: pose.orientation * v3(vp[i]) }
        });
        Some(axes)
    }
}
