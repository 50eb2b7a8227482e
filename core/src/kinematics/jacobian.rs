//! Velocity kinematics and singularity measures (model.md §6).

use crate::geometry::Geometry;
use crate::ik::{SINGULAR_EPS, limb_status, pose_matrix};
use crate::lanes::{Real, kept};
use crate::limb::{Derived, LimbIk, limb_ik_mode};
use crate::math::{self, V, cross, dot};
use crate::pose::Pose;
use crate::status::Status;
use nalgebra::Matrix6;

/// `gᵢ = vᵢᵀ ∂wᵢ/∂p` at fixed `ψᵢ` (row 3+i of `A`, first block), by vector–Jacobian
/// products of `u = d/ρ`, `e1 = (a×u)/|a×u|`, `e2 = u×e1`.
#[inline(always)]
pub(crate) fn grad_w_dot_v<T: Real>(d: &Derived, i: usize, k: &LimbIk<T>) -> V<T> {
    let c = |v: f64| k.rho.k(v);
    let (u, e1) = (k.u, k.e1);
    let (inv_rho, inv_cn) = (k.inv_rho, k.inv_cn);
    let ua = math::splat3(k.rho, d.ua[i]);
    let v = k.v;
    let gu = u_vjp(u, inv_rho, v);
    let g1 = e1_vjp(u, e1, ua, inv_rho, inv_cn, v);
    let g2 = math::sub(e1_vjp(u, e1, ua, inv_rho, inv_cn, cross(v, u)), u_vjp(u, inv_rho, cross(v, e1)));
    let (a, b, c1) = (c(d.s_a1[i]) * k.cos_psi, c(d.s_a1[i]) * k.sin_psi, c(d.c_a1[i]));
    let w = [c1, a, b];
    [dot(w, [gu[0], g1[0], g2[0]]), dot(w, [gu[1], g1[1], g2[1]]), dot(w, [gu[2], g1[2], g2[2]])]
}

/// `(∂u/∂p)ᵀ y = (y - (u·y) u) / ρ`.
#[inline(always)]
fn u_vjp<T: Real>(u: V<T>, inv_rho: T, y: V<T>) -> V<T> {
    math::scale(inv_rho, math::sub(y, math::scale(dot(u, y), u)))
}

/// `(∂e1/∂p)ᵀ y = (∂u/∂p)ᵀ (((y - (e1·y) e1) × a) / |a × u|)`.
#[inline(always)]
fn e1_vjp<T: Real>(u: V<T>, e1: V<T>, ua: V<T>, inv_rho: T, inv_cn: T, y: V<T>) -> V<T> {
    let yp = math::sub(y, math::scale(dot(e1, y), e1));
    u_vjp(u, inv_rho, math::scale(inv_cn, cross(yp, ua)))
}

/// `M⁻¹` from the cofactor rows of `M` and `det M`: `M⁻¹[r][c] = cof[c][r] / det`.
#[inline(always)]
fn inverse_from_cofactors<T: Real>(cof: &[V<T>; 3], det: T) -> [V<T>; 3] {
    let k = det.k(1.0) / det;
    [
        [cof[0][0] * k, cof[1][0] * k, cof[2][0] * k],
        [cof[0][1] * k, cof[1][1] * k, cof[2][1] * k],
        [cof[0][2] * k, cof[1][2] * k, cof[2][2] * k],
    ]
}

/// Largest eigenvalue of a symmetric 3×3 matrix (the trigonometric closed form,
/// branch-free): `q + 2p cos φ` with `φ = acos(det(S - qI) / 2p³) / 3`.
#[inline(always)]
fn sym3_max_eig<T: Real>(s: [V<T>; 3]) -> T {
    let k = |v: f64| s[0][0].k(v);
    let (s01, s02, s12) = (s[0][1], s[0][2], s[1][2]);
    let p1 = s01.mul_add(s01, s02.mul_add(s02, s12 * s12));
    let q = (s[0][0] + s[1][1] + s[2][2]) * k(1.0 / 3.0);
    let (a, b, c) = (s[0][0] - q, s[1][1] - q, s[2][2] - q);
    let p2 = k(2.0).mul_add(p1, a.mul_add(a, b.mul_add(b, c * c)));
    let p = (p2 * k(1.0 / 6.0)).sqrt();
    let pos = p.gt(k(0.0));
    // det(S - qI) / 2p³, with 2p³ = p p2 / 3: one division, no scaled copy of S.
    let det = math::det3([a, s01, s02], [s01, b, s12], [s02, s12, c]);
    let r = (k(3.0) * det / T::select(pos, p * p2, k(1.0))).max(k(-1.0)).min(k(1.0));
    let (_, cphi) = math::sincos(math::acos(r) * k(1.0 / 3.0));
    T::select(pos, (k(2.0) * p).mul_add(cphi, q), q)
}

/// Largest singular value of the matrix with rows `m`.
#[inline(always)]
fn sigma_max<T: Real>(m: &[V<T>; 3]) -> T {
    let g = [
        [dot(m[0], m[0]), dot(m[0], m[1]), dot(m[0], m[2])],
        [dot(m[1], m[0]), dot(m[1], m[1]), dot(m[1], m[2])],
        [dot(m[2], m[0]), dot(m[2], m[1]), dot(m[2], m[2])],
    ];
    sym3_max_eig(g).max(m[0][0].k(0.0)).sqrt()
}

/// 2-norm condition number `σ_max/σ_min = σ_max(M) σ_max(adj M) / |det M|` of the 3×3
/// matrix with rows `m`: both factors are largest singular values, which the closed form
/// gets to a relative error of about √ε at worst (where their two largest singular values
/// nearly coincide), so the result stays accurate near a singularity: within 1e-8 plus the
/// `ε σ1/σ3` that rounding M itself costs, tested. Near a double singularity (σ2 ≪ σ1) the
/// determinant's own rounding grows the error to about `ε σ1²/(σ2 σ3)`. ∞ when singular.
#[inline(always)]
pub(crate) fn cond3<T: Real>(m: &[V<T>; 3]) -> T {
    let cof = [cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1])];
    let det = dot(m[0], cof[0]);
    sigma_max(m) * sigma_max(&cof) / det.abs()
}

/// Raw output of the Jacobian kernel, per lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JacobianRaw<T: Real> {
    /// `J = A⁻¹B`, row-major.
    pub j: [T; 36],
    /// `J⁻¹ = B⁻¹A`, row-major.
    pub j_inv: [T; 36],
    /// `A`, row-major.
    pub a: [T; 36],
    /// Diagonal of `B`.
    pub b: [T; 6],
    pub det_jdir: T,
    pub det_d: T,
    pub det_b: T,
    pub cond_jdir: T,
    pub cond_orient: T,
    pub status: T::Bits,
}

/// The Jacobian kernel (branch-free, lane-generic): A, B, J, J⁻¹, determinants, condition
/// numbers. `A` and `J⁻¹` are filled only when `FULL` (the batch, which returns neither,
/// leaves them zero and saves their 72 registers of stores).
#[inline(always)]
pub(crate) fn jacobian_lanes<T: Real, const FULL: bool>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> JacobianRaw<T> {
    let d = g.derived();
    let c = |v: f64| x[0].k(v);
    let zero = c(0.0);
    // The limbs one at a time, their IK flags gathered on the way: holding all three limbs'
    // solutions at once (an array of them, as this kernel once did) cost a 4 KB copy per
    // register and spills.
    let (r, valid) = pose_matrix(x);
    let p = [x[0], x[1], x[2]];
    let mut ik_status = zero.zero_bits();
    let mut reachable = zero.true_mask();
    let mut jdir = [[zero; 3]; 3];
    let mut gm = [[zero; 3]; 3];
    let mut dm = [[zero; 3]; 3];
    let mut b = [zero; 3];
    for i in 0..3 {
        let k = &limb_ik_mode(d, i, p, &r, sigma[i]);
        ik_status = ik_status | limb_status(g, i, k);
        reachable = reachable & k.reachable;
        jdir[i] = k.u;
        gm[i] = grad_w_dot_v(d, i, k);
        dm[i] = cross(k.v, k.w);
        b[i] = k.b;
    }
    let cof_j = [cross(jdir[1], jdir[2]), cross(jdir[2], jdir[0]), cross(jdir[0], jdir[1])];
    let det_jdir = dot(jdir[0], cof_j[0]);
    let cof_d = [cross(dm[1], dm[2]), cross(dm[2], dm[0]), cross(dm[0], dm[1])];
    let det_d = dot(dm[0], cof_d[0]);
    let det_b = b[0] * b[1] * b[2];
    let jinv3 = inverse_from_cofactors(&cof_j, det_jdir);
    let dinv = inverse_from_cofactors(&cof_d, det_d);
    // Lower-left block: -D⁻¹ G Jdir⁻¹.
    let mut gj = [[zero; 3]; 3];
    for rr in 0..3 {
        for cc in 0..3 {
            gj[rr][cc] = dot(gm[rr], [jinv3[0][cc], jinv3[1][cc], jinv3[2][cc]]);
        }
    }
    let ib = [c(1.0) / b[0], c(1.0) / b[1], c(1.0) / b[2]];
    let mut j = [zero; 36];
    let mut j_inv = [zero; 36];
    let mut a = [zero; 36];
    for rr in 0..3 {
        for cc in 0..3 {
            j[rr * 6 + cc] = jinv3[rr][cc];
            j[(3 + rr) * 6 + cc] = -dot(dinv[rr], [gj[0][cc], gj[1][cc], gj[2][cc]]);
            j[(3 + rr) * 6 + 3 + cc] = dinv[rr][cc] * b[cc];
            if FULL {
                a[rr * 6 + cc] = jdir[rr][cc];
                a[(3 + rr) * 6 + cc] = gm[rr][cc];
                a[(3 + rr) * 6 + 3 + cc] = dm[rr][cc];
                j_inv[rr * 6 + cc] = jdir[rr][cc];
                j_inv[(3 + rr) * 6 + cc] = gm[rr][cc] * ib[rr];
                j_inv[(3 + rr) * 6 + 3 + cc] = dm[rr][cc] * ib[rr];
            }
        }
    }
    let cond_jdir = cond3(&jdir);
    let scaled = [math::scale(ib[0], dm[0]), math::scale(ib[1], dm[1]), math::scale(ib[2], dm[2])];
    let cond_orient = cond3(&scaled);
    let eps = c(SINGULAR_EPS);
    let jdir_ok = det_jdir.abs().ge(eps);
    let d_ok = det_d.abs().ge(eps);
    let mut st = ik_status;
    st = st | T::bits_if(!jdir_ok, Status::POSITION_SINGULAR.0);
    st = st | T::bits_if(!d_ok, Status::ORIENTATION_SINGULAR.0);
    // J is written only where A is regular; J⁻¹ only where B is regular too.
    let a_ok = valid & jdir_ok & d_ok;
    let b_ok = valid & det_b.abs().ge(c(SINGULAR_EPS * SINGULAR_EPS * SINGULAR_EPS)) & reachable;
    for k in 0..36 {
        j[k] = kept(a_ok, j[k]);
        if FULL {
            j_inv[k] = kept(b_ok, j_inv[k]);
            a[k] = kept(valid, a[k]);
        }
    }
    let one = c(1.0);
    let mut bd = [one, one, one, b[0], b[1], b[2]];
    for v in bd.iter_mut() {
        *v = kept(valid, *v);
    }
    let status = T::select_bits(valid, st, T::bits_if(valid | !valid, Status::INVALID_INPUT.0));
    JacobianRaw {
        j,
        j_inv,
        a,
        b: bd,
        det_jdir: kept(valid, det_jdir),
        det_d: kept(valid, det_d),
        det_b: kept(valid, det_b),
        cond_jdir: kept(valid, cond_jdir),
        cond_orient: kept(valid, cond_orient),
        status,
    }
}

/// Velocity kinematics and singularity measures at one pose (model.md §6).
#[derive(Clone, Debug, PartialEq)]
pub struct JacobianInfo {
    /// `A` of `A [ṗ; ω] = B [l̇; φ̇]`.
    pub a: Matrix6<f64>,
    /// `B = diag(1, 1, 1, b_1, b_2, b_3)`, `b_i = -v_i·(u_i × w_i)`.
    pub b: Matrix6<f64>,
    /// Forward Jacobian `J = A⁻¹B` (input rates → twist), `None` where `A` is singular.
    pub j: Option<Matrix6<f64>>,
    /// Inverse Jacobian `J⁻¹ = B⁻¹A` (twist → input rates), `None` where `B` is singular.
    pub j_inv: Option<Matrix6<f64>>,
    /// `det J_dir = det[u_iᵀ]`.
    pub det_jdir: f64,
    /// `det D = det[(v_i × w_i)ᵀ]`.
    pub det_d: f64,
    /// `det B = b_1 b_2 b_3`.
    pub det_b: f64,
    /// 2-norm condition number of `J_dir`.
    pub cond_jdir: f64,
    /// 2-norm condition number of the orientation block `D⁻¹ diag(b)`.
    pub cond_orient: f64,
    /// IK flags plus `position_singular`, `orientation_singular`, `inverse_singular`.
    pub status: Status,
}

impl Geometry {
    /// Jacobians and singularity measures at `pose` with the configured modes.
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose};
    /// let g = Geometry::default();
    /// let jac = g.jacobian(&Pose::home());
    /// let (j, ji) = (jac.j.unwrap(), jac.j_inv.unwrap());
    /// assert!((j * ji - nalgebra::Matrix6::identity()).norm() < 1e-12);
    /// ```
    pub fn jacobian(&self, pose: &Pose) -> JacobianInfo {
        self.jacobian_array(&pose.to_array())
    }

    /// [`Geometry::jacobian`] of a raw `[x, y, z, qw, qx, qy, qz]` array (validated here: NaN,
    /// infinities and non-unit quaternions give `invalid_input`); the batch kernel's exact
    /// per-pose counterpart.
    pub fn jacobian_array(&self, pose: &[f64; 7]) -> JacobianInfo {
        let raw = crate::lanes::fused(
            #[inline(always)]
            || jacobian_lanes::<f64, true>(self, pose, self.derived().sigma),
        );
        let m = |x: &[f64; 36]| Matrix6::from_row_slice(x);
        let ok = |x: &[f64; 36]| x.iter().all(|v| v.is_finite()).then(|| m(x));
        JacobianInfo {
            a: m(&raw.a),
            b: Matrix6::from_diagonal(&nalgebra::Vector6::from_row_slice(&raw.b)),
            j: ok(&raw.j),
            j_inv: ok(&raw.j_inv),
            det_jdir: raw.det_jdir,
            det_d: raw.det_d,
            det_b: raw.det_b,
            cond_jdir: raw.cond_jdir,
            cond_orient: raw.cond_orient,
            status: Status(raw.status),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::SplitMix;
    use nalgebra::{Matrix3, Rotation3, Vector3};

    fn rotation(rng: &mut SplitMix) -> Matrix3<f64> {
        let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal());
        Rotation3::new(axis.normalize() * rng.uniform(0.0, 3.0)).into_inner()
    }

    #[test]
    fn cond3_matches_the_singular_values_up_to_near_singular_matrices() {
        // M = U diag(1, σ2, σ3) Vᵀ with σ2 ≥ 0.01 and σ3 from σ2 down to 1e-10 σ2,
        // against the exact σ1/σ3 = 1/σ3 of the construction. The rounding of M itself moves
        // σ3 by about ε σ1, a relative error of about ε/σ3 that no method can undo: hence the
        // tolerance's second term. The closed form's acos loses half the digits where the two
        // largest singular values of M (or of adj M) nearly coincide, hence its first term
        // (the measured worst is 3e-9); nalgebra's SVD is measured alongside for the report.
        let mut rng = SplitMix(11);
        let (mut worst, mut worst_svd) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            let s2 = 10f64.powf(rng.uniform(-2.0, 0.0));
            let s3 = s2 * 10f64.powf(rng.uniform(-10.0, 0.0));
            let m = rotation(&mut rng) * Matrix3::from_diagonal(&Vector3::new(1.0, s2, s3)) * rotation(&mut rng);
            let rows = [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]);
            let want = 1.0 / s3;
            let tol = 1e-8 + 1e-15 * want;
            let err = (cond3(&rows) - want).abs() / want;
            let sv = m.singular_values();
            let err_svd = (sv.max() / sv.min() - want).abs() / want;
            worst = worst.max(err / tol);
            worst_svd = worst_svd.max(err_svd / tol);
        }
        assert!(worst <= 1.0, "worst error {worst} × tolerance (SVD: {worst_svd})");
        eprintln!("cond3: worst error {worst:.3} × tolerance (nalgebra SVD: {worst_svd:.3})");
        // Exactly singular: infinite; the identity: 1.
        assert!(cond3(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]).is_infinite());
        assert_eq!(cond3(&[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]), 1.0);
    }
}
