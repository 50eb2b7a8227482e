//! Velocity kinematics and singularity measures (model.md §6).

use crate::geometry::{Derived, Geometry};
use crate::ik::{LimbIk, SINGULAR_EPS, ik_full};
use crate::math::{self, V3, cross, dot, sel};
use crate::pose::Pose;
use crate::status::Status;
use nalgebra::Matrix6;

/// `gᵢ = vᵢᵀ ∂wᵢ/∂p` at fixed `ψᵢ` (row 3+i of `A`, first block), by vector–Jacobian
/// products of `u = d/ρ`, `e1 = (a×u)/|a×u|`, `e2 = u×e1`.
#[inline(always)]
pub(crate) fn grad_w_dot_v(d: &Derived, i: usize, k: &LimbIk, cos_psi: f64, sin_psi: f64) -> V3 {
    let (u, e1, rho) = (k.u, k.e1, k.rho);
    let ut = |y: V3| math::scale(1.0 / rho, math::sub(y, math::scale(dot(u, y), u)));
    let e1t = |y: V3| {
        let yp = math::sub(y, math::scale(dot(e1, y), e1));
        ut(math::scale(1.0 / k.ua_cross, cross(yp, d.ua[i])))
    };
    let v = k.v;
    let gu = ut(v);
    let g1 = e1t(v);
    let g2 = math::sub(e1t(cross(v, u)), ut(cross(v, e1)));
    let (a, b) = (d.s_a1 * cos_psi, d.s_a1 * sin_psi);
    [
        d.c_a1 * gu[0] + a * g1[0] + b * g2[0],
        d.c_a1 * gu[1] + a * g1[1] + b * g2[1],
        d.c_a1 * gu[2] + a * g1[2] + b * g2[2],
    ]
}

/// Largest eigenvalue of a symmetric 3×3 matrix (closed form, branch-free).
#[inline(always)]
fn sym3_max_eig(s: [V3; 3]) -> f64 {
    let p1 = s[0][1] * s[0][1] + s[0][2] * s[0][2] + s[1][2] * s[1][2];
    let q = (s[0][0] + s[1][1] + s[2][2]) / 3.0;
    let (a, b, c) = (s[0][0] - q, s[1][1] - q, s[2][2] - q);
    let p2 = a * a + b * b + c * c + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let ip = sel(p > 0.0, 1.0 / p, 0.0);
    let m = [
        [a * ip, s[0][1] * ip, s[0][2] * ip],
        [s[0][1] * ip, b * ip, s[1][2] * ip],
        [s[0][2] * ip, s[1][2] * ip, c * ip],
    ];
    let r = (0.5 * math::det3(m[0], m[1], m[2])).clamp(-1.0, 1.0);
    let (_, cphi) = math::sincos(math::acos(r) / 3.0);
    sel(p > 0.0, q + 2.0 * p * cphi, q)
}

/// Largest singular value of the matrix with rows `m`.
#[inline(always)]
fn sigma_max(m: &[V3; 3]) -> f64 {
    let g = [
        [dot(m[0], m[0]), dot(m[0], m[1]), dot(m[0], m[2])],
        [dot(m[1], m[0]), dot(m[1], m[1]), dot(m[1], m[2])],
        [dot(m[2], m[0]), dot(m[2], m[1]), dot(m[2], m[2])],
    ];
    sym3_max_eig(g).max(0.0).sqrt()
}

/// 2-norm condition number `σ_max/σ_min = σ_max(M) σ_max(adj M) / |det M|` of the 3×3
/// matrix with rows `m` (accurate even when M is nearly singular; ∞ when singular).
#[inline(always)]
pub(crate) fn cond3(m: &[V3; 3]) -> f64 {
    let cof = [cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1])];
    let det = dot(m[0], cof[0]);
    sigma_max(m) * sigma_max(&cof) / det.abs()
}

/// Raw output of the Jacobian kernel for one pose.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JacobianRaw {
    /// `J = A⁻¹B`, row-major.
    pub j: [f64; 36],
    /// `J⁻¹ = B⁻¹A`, row-major.
    pub j_inv: [f64; 36],
    /// `A`, row-major.
    pub a: [f64; 36],
    /// Diagonal of `B`.
    pub b: [f64; 6],
    pub det_jdir: f64,
    pub det_d: f64,
    pub det_b: f64,
    pub cond_jdir: f64,
    pub cond_orient: f64,
    pub status: Status,
}

/// The Jacobian kernel (branch-free): A, B, J, J⁻¹, determinants and condition numbers.
#[inline(always)]
pub(crate) fn jacobian_raw(g: &Geometry, x: &[f64; 7], sigma: [f64; 3]) -> JacobianRaw {
    let d = g.d();
    let (limbs, _, ik_status, valid) = ik_full(g, x, sigma);
    let mut jdir = [[0.0; 3]; 3];
    let mut gm = [[0.0; 3]; 3];
    let mut dm = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for i in 0..3 {
        let k = &limbs[i];
        // cos ψ, sin ψ recovered from w: w = c_a1 u + s_a1 (cos ψ e1 + sin ψ e2).
        let cpsi = dot(k.w, k.e1) / d.s_a1;
        let spsi = dot(k.w, k.e2) / d.s_a1;
        jdir[i] = k.u;
        gm[i] = grad_w_dot_v(d, i, k, cpsi, spsi);
        dm[i] = cross(k.v, k.w);
        b[i] = k.b;
    }
    let cof_j = [cross(jdir[1], jdir[2]), cross(jdir[2], jdir[0]), cross(jdir[0], jdir[1])];
    let det_jdir = dot(jdir[0], cof_j[0]);
    let cof_d = [cross(dm[1], dm[2]), cross(dm[2], dm[0]), cross(dm[0], dm[1])];
    let det_d = dot(dm[0], cof_d[0]);
    let det_b = b[0] * b[1] * b[2];
    // Inverses: M⁻¹[r][c] = cof[c][r] / det.
    let inv = |cof: &[V3; 3], det: f64| {
        let k = 1.0 / det;
        let mut m = [[0.0; 3]; 3];
        for rr in 0..3 {
            for cc in 0..3 {
                m[rr][cc] = cof[cc][rr] * k;
            }
        }
        m
    };
    let jinv3 = inv(&cof_j, det_jdir);
    let dinv = inv(&cof_d, det_d);
    // Lower-left block: -D⁻¹ G Jdir⁻¹.
    let mut gj = [[0.0; 3]; 3];
    for rr in 0..3 {
        for cc in 0..3 {
            gj[rr][cc] = gm[rr][0] * jinv3[0][cc] + gm[rr][1] * jinv3[1][cc] + gm[rr][2] * jinv3[2][cc];
        }
    }
    let mut j = [0.0; 36];
    let mut j_inv = [0.0; 36];
    let mut a = [0.0; 36];
    for rr in 0..3 {
        for cc in 0..3 {
            j[rr * 6 + cc] = jinv3[rr][cc];
            j[rr * 6 + 3 + cc] = 0.0;
            let ll = -(dinv[rr][0] * gj[0][cc] + dinv[rr][1] * gj[1][cc] + dinv[rr][2] * gj[2][cc]);
            j[(3 + rr) * 6 + cc] = ll;
            j[(3 + rr) * 6 + 3 + cc] = dinv[rr][cc] * b[cc];
            a[rr * 6 + cc] = jdir[rr][cc];
            a[rr * 6 + 3 + cc] = 0.0;
            a[(3 + rr) * 6 + cc] = gm[rr][cc];
            a[(3 + rr) * 6 + 3 + cc] = dm[rr][cc];
            let ib = 1.0 / b[rr];
            j_inv[rr * 6 + cc] = jdir[rr][cc];
            j_inv[rr * 6 + 3 + cc] = 0.0;
            j_inv[(3 + rr) * 6 + cc] = gm[rr][cc] * ib;
            j_inv[(3 + rr) * 6 + 3 + cc] = dm[rr][cc] * ib;
        }
    }
    let cond_jdir = cond3(&jdir);
    let scaled = [math::scale(1.0 / b[0], dm[0]), math::scale(1.0 / b[1], dm[1]), math::scale(1.0 / b[2], dm[2])];
    let cond_orient = cond3(&scaled);
    let mut st = ik_status;
    st.set_if(!(det_jdir.abs() >= SINGULAR_EPS), Status::POSITION_SINGULAR);
    st.set_if(!(det_d.abs() >= SINGULAR_EPS), Status::ORIENTATION_SINGULAR);
    // J is written only where A is regular; J⁻¹ only where B is regular too.
    let a_ok = valid & (det_jdir.abs() >= SINGULAR_EPS) & (det_d.abs() >= SINGULAR_EPS);
    let b_ok =
        valid & (det_b.abs() >= SINGULAR_EPS * SINGULAR_EPS * SINGULAR_EPS) & !st.intersects(Status::UNREACHABLE);
    let nan = f64::NAN;
    for k in 0..36 {
        j[k] = sel(a_ok, j[k], nan);
        j_inv[k] = sel(b_ok, j_inv[k], nan);
        a[k] = sel(valid, a[k], nan);
    }
    let bd = [1.0, 1.0, 1.0, b[0], b[1], b[2]].map(|x| sel(valid, x, nan));
    let status = if valid { st } else { Status::INVALID_INPUT };
    JacobianRaw {
        j,
        j_inv,
        a,
        b: bd,
        det_jdir: sel(valid, det_jdir, nan),
        det_d: sel(valid, det_d, nan),
        det_b: sel(valid, det_b, nan),
        cond_jdir: sel(valid, cond_jdir, nan),
        cond_orient: sel(valid, cond_orient, nan),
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
        let raw = jacobian_raw(self, &pose.to_array(), self.d().sigma);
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
            status: raw.status,
        }
    }
}
