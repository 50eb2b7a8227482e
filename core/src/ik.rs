//! Inverse kinematics (model.md §3–§4): pose → six inputs.

use crate::geometry::Geometry;
use crate::lanes::Real;
use crate::limb::{Derived, LimbIk, limb_ik_mode, sigma_of};
use crate::math::{self, V, V3, atan2, cross, dot};
use crate::pose::{Inputs, Pose, QUAT_NORM_TOL};
use crate::status::Status;

/// Threshold on dimensionless singularity measures (`|a_i × u_i|`, `|b_i|`, determinants of
/// unit-row matrices) below which a pose is flagged singular.
pub const SINGULAR_EPS: f64 = 1e-9;

/// `(limbs, R, status bits, valid)` of [`ik_full`].
pub(crate) type IkFull<T> = ([LimbIk<T>; 3], [V<T>; 3], <T as Real>::Bits, <T as Real>::Mask);

/// Full IK of all three limbs at a pose (frames, axes, `b_i`) with the IK status flags, for
/// the Jacobian and interference kernels: `(limbs, R, status bits, valid)`.
#[inline(always)]
pub(crate) fn ik_full<T: Real>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> IkFull<T> {
    let d = g.derived();
    let gp = g.params();
    let c = |v: f64| x[0].k(v);
    let (r, valid) = pose_matrix(x);
    let p = [x[0], x[1], x[2]];
    let limbs =
        [limb_ik_mode(d, 0, p, &r, sigma[0]), limb_ik_mode(d, 1, p, &r, sigma[1]), limb_ik_mode(d, 2, p, &r, sigma[2])];
    let mut st = x[0].zero_bits();
    // Wrapped inputs lie in (-π, π]: with the full range no angle is needed for the flag.
    let full_range = gp.phi_min <= -std::f64::consts::PI && gp.phi_max >= std::f64::consts::PI;
    for (i, k) in limbs.iter().enumerate() {
        let li = k.rho - c(d.l0[i]);
        let stroke_ok = li.ge(c(gp.l_min)) & li.le(c(gp.l_max));
        st = st | T::bits_if(!stroke_ok, Status::OUT_OF_STROKE.0);
        if !full_range {
            let ph = math::wrap_angle(atan2(k.sin_psi, k.cos_psi) - c(d.psi_home[i]));
            let range_ok = ph.ge(c(gp.phi_min)) & ph.le(c(gp.phi_max));
            st = st | T::bits_if(k.reachable & !range_ok, Status::ANGLE_OUT_OF_RANGE.0);
        }
        st = st | T::bits_if(!k.reachable, Status::UNREACHABLE.0);
        st = st | T::bits_if(!k.ua_cross.ge(c(SINGULAR_EPS)), Status::U_JOINT_SINGULAR.0);
        st = st | T::bits_if(k.reachable & k.b.abs().lt(c(SINGULAR_EPS)), Status::INVERSE_SINGULAR.0);
        st = st | T::bits_if(!k.rho.gt(c(0.0)), Status::POSITION_SINGULAR.0);
    }
    (limbs, r, st, valid)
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
    let finite = x.iter().fold(x[0].true_mask(), |acc, v| acc & v.is_finite());
    // |n - 1| ≤ tol  ⇔  (1 - tol)² ≤ n² ≤ (1 + tol)².
    let lo = kc((1.0 - QUAT_NORM_TOL) * (1.0 - QUAT_NORM_TOL));
    let hi = kc((1.0 + QUAT_NORM_TOL) * (1.0 + QUAT_NORM_TOL));
    let valid = finite & n2.ge(lo) & n2.le(hi);
    (math::quat_to_mat_scaled(x[3], x[4], x[5], x[6], kc(2.0) / n2), valid)
}

/// The lean IK of one limb: `(ρ_i, ψ_i, reachable, U joint regular, inverse regular)`.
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
    let ck = (c(d.c_a2[i]) * rho - c(d.c_a1[i]) * dot(dv, v)) * cn;
    let r2 = ak * ak + bk * bk;
    let s2 = r2 - ck * ck;
    let reachable = s2.ge(c(0.0)) & r2.gt(c(0.0));
    let sk = s2.max(c(0.0)).sqrt();
    let sg = c(sigma);
    let psi = atan2(bk * ck + sg * ak * sk, ak * ck - sg * bk * sk);
    let ua_ok = cn.ge(c(SINGULAR_EPS) * rho);
    // |b| = S / K in unscaled units: regular when S_K ≥ eps K.
    let inv_ok = sk.ge(c(SINGULAR_EPS) * rho * cn);
    (rho, psi, reachable, ua_ok, inv_ok)
}

/// IK of one pose `[x, y, z, qw, qx, qy, qz]` per lane with modes `sigma` (model.md §4):
/// `(l, φ, status bits)`. Branch-free and generic over the lane type, so the batch kernels
/// run it on eight poses at once and the per-pose API on one, with identical results.
#[inline(always)]
pub(crate) fn ik_lanes<T: Real>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> ([T; 3], [T; 3], T::Bits) {
    let d = g.derived();
    let gp = g.params();
    let c = |v: f64| x[0].k(v);
    let (r, valid) = pose_matrix(x);
    let p = [x[0], x[1], x[2]];
    let nan = c(f64::NAN);
    let mut l = [nan; 3];
    let mut phi = [nan; 3];
    // Per-flag masks over the three limbs, turned into status bits once at the end.
    let f = !x[0].true_mask();
    let (mut stroke_bad, mut range_bad, mut unreach, mut ua_bad, mut inv_bad, mut rho_bad) = (f, f, f, f, f, f);
    for i in 0..3 {
        let (rho, psi, reachable, ua_ok, inv_ok) = limb_ik_lean(d, i, p, &r, sigma[i]);
        let li = rho - c(d.l0[i]);
        // ψ ∈ [-π, π] and ψ_home ∈ (-π, π]: their difference wraps with two selects.
        let ph = math::wrap_angle_small(psi - c(d.psi_home[i]));
        stroke_bad = stroke_bad | !(li.ge(c(gp.l_min)) & li.le(c(gp.l_max)));
        range_bad = range_bad | (reachable & !(ph.ge(c(gp.phi_min)) & ph.le(c(gp.phi_max))));
        unreach = unreach | !reachable;
        ua_bad = ua_bad | !ua_ok;
        inv_bad = inv_bad | (reachable & !inv_ok);
        rho_bad = rho_bad | !rho.gt(c(0.0));
        l[i] = T::select(valid, d.l_reading(i, li), nan);
        phi[i] = T::select(valid & reachable, d.phi_reading(i, ph), nan);
    }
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
        let raw = ik_raw(self, &pose.to_array(), sigma_of(modes));
        IkSolution { inputs: Inputs { l: raw.l, phi: raw.phi }, status: raw.status }
    }

    /// Inverse kinematics of a raw `[x, y, z, qw, qx, qy, qz]` array (validated here: NaN,
    /// infinities and non-unit quaternions give `invalid_input`).
    pub fn ik_array(&self, pose: &[f64; 7]) -> IkSolution {
        let raw = ik_raw(self, pose, self.derived().sigma);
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
