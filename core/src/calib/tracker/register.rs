//! Closed-form registration: the tracker's frame against the robot's base frame from the
//! nominal geometry's forward kinematics, before any fit (Kabsch's SVD fit of point sets, and
//! for a 6-DOF probe the alternation of rotation means and a linear solve for the offsets).

use super::rot::{M3, apply, mul, mul_t, tmul};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A rigid transform: `x ↦ r x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rigid {
    pub r: M3<f64>,
    pub t: [f64; 3],
}

fn to_m3(m: &Matrix3<f64>) -> M3<f64> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// The rotation nearest (in the Frobenius sense) to `m`: `U diag(1, 1, det) Vᵀ`.
fn project(m: &Matrix3<f64>) -> M3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap_or_else(Matrix3::identity), svd.v_t.unwrap_or_else(Matrix3::identity));
    let d = (u * vt).determinant().signum();
    to_m3(&(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt))
}

/// Kabsch: the rigid `x ↦ R a + t` that best maps points `a` onto `b` (least squares), or why
/// there is none (fewer than three points, or points on a line: no rotation about it is seen).
pub(crate) fn kabsch(a: &[[f64; 3]], b: &[[f64; 3]]) -> Result<Rigid, String> {
    let n = a.len();
    if n < 3 {
        return Err(format!("{n} measured points: at least 3 not on one line are needed"));
    }
    let mean = |v: &[[f64; 3]]| {
        let s = v.iter().fold(Vector3::zeros(), |s, p| s + Vector3::from(*p));
        s / n as f64
    };
    let (ca, cb) = (mean(a), mean(b));
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (Vector3::from(*q) - cb) * (Vector3::from(*p) - ca).transpose();
    }
    let s = h.svd(false, false).singular_values;
    let mut s: Vec<f64> = s.iter().copied().collect();
    s.sort_by(|x, y| y.total_cmp(x));
    if !(s[1] > 1e-9 * s[0] && s[0] > 0.0) {
        return Err("the measured points lie on one line (or on one point): no registration is possible".into());
    }
    let r = project(&h);
    let rt = apply(&r, [ca.x, ca.y, ca.z]);
    Ok(Rigid { r, t: [cb.x - rt[0], cb.y - rt[1], cb.z - rt[2]] })
}

/// The rotation mean (chordal: the projection of the sum) of `rs`.
fn rotation_mean(rs: impl Iterator<Item = M3<f64>>) -> M3<f64> {
    let mut s = Matrix3::zeros();
    for r in rs {
        s += Matrix3::from_fn(|i, j| r[i][j]);
    }
    project(&s)
}

/// The rotation vector (axis × angle, rad) of a rotation matrix.
fn log_vec(r: &M3<f64>) -> Vector3<f64> {
    let q = super::rot::matrix_quat(r);
    let v = Vector3::new(q[1], q[2], q[3]);
    let s = v.norm();
    if s < 1e-300 { v * 2.0 } else { v * (2.0 * s.atan2(q[0]) / s) }
}

/// A 6-DOF probe's registration: the base frame `W` in the tracker frame and the probe's
/// offset `T` on the platform with `M_k ≈ W P_k T` (`P_k` the platform poses from the
/// nominal forward kinematics, `M_k` the measured ones).
///
/// The probe's rotation first, in closed form (hand-eye, `A X = X B`): the relative motions
/// `A = P_jᵀ P_k` and `B = M_jᵀ M_k` are conjugate, `B = R_Tᵀ A R_T`, so their rotation
/// vectors satisfy `log A = R_T log B`, a rotation-only Kabsch fit. Then the base rotation as
/// the mean of `M_k R_Tᵀ P_kᵀ`, and both positions by linear least squares. When the poses
/// share one orientation the probe's rotation stays `t0`'s.
pub(crate) fn register_poses(platform: &[Rigid], measured: &[Rigid], t0: Rigid) -> Result<(Rigid, Rigid), String> {
    let n = platform.len();
    if n < 3 {
        return Err(format!("{n} usable poses: at least 3 are needed to register the frames"));
    }
    let mut tool = t0;
    let mut h = Matrix3::zeros();
    for k in 0..n {
        let j = (k + n / 2) % n;
        let a = log_vec(&tmul(&platform[j].r, &platform[k].r));
        let b = log_vec(&tmul(&measured[j].r, &measured[k].r));
        h += a * b.transpose();
    }
    let sv = h.svd(false, false).singular_values;
    if sv.iter().all(|s| *s > 1e-9 * sv.max()) {
        tool.r = project(&h);
    }
    let r_w = rotation_mean(platform.iter().zip(measured).map(|(p, m)| mul_t(&mul_t(&m.r, &tool.r), &p.r)));
    // m = R_W R_P t + R_W p + w: unknowns t (3) and w (3).
    let (mut ata, mut atb) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
    for (p, m) in platform.iter().zip(measured) {
        let rw_rp = mul(&r_w, &p.r);
        let rw_p = apply(&r_w, p.t);
        for k in 0..3 {
            let mut row = Vector6::zeros();
            for c in 0..3 {
                row[c] = rw_rp[k][c];
            }
            row[3 + k] = 1.0;
            ata += row * row.transpose();
            atb += row * (m.t[k] - rw_p[k]);
        }
    }
    // Damped toward the starting offset: poses of one orientation cannot tell the offset from
    // the base position.
    let scale = ata.trace() / 6.0 * 1e-12;
    let mut prior = Vector6::zeros();
    for c in 0..3 {
        ata[(c, c)] += scale;
        prior[c] = scale * t0.t[c];
    }
    let x = ata.lu().solve(&(atb + prior)).ok_or("the poses do not determine the frames")?;
    tool.t = [x[0], x[1], x[2]];
    Ok((Rigid { r: r_w, t: [x[3], x[4], x[5]] }, tool))
}

#[cfg(test)]
mod tests {
    use super::super::rot::cayley;
    use super::*;

    #[test]
    fn kabsch_recovers_a_transform_and_refuses_a_line() {
        let r = cayley([0.4, -1.1, 2.0]);
        let t = [1200.0, -300.0, 45.0];
        let a: Vec<[f64; 3]> =
            (0..20).map(|k| [(k as f64 * 1.7).sin() * 100.0, (k as f64).cos() * 80.0, k as f64]).collect();
        let b: Vec<[f64; 3]> = a
            .iter()
            .map(|p| {
                let q = apply(&r, *p);
                [q[0] + t[0], q[1] + t[1], q[2] + t[2]]
            })
            .collect();
        let f = kabsch(&a, &b).unwrap();
        for i in 0..3 {
            assert!((f.t[i] - t[i]).abs() < 1e-9);
            for j in 0..3 {
                assert!((f.r[i][j] - r[i][j]).abs() < 1e-12);
            }
        }
        let line: Vec<[f64; 3]> = (0..10).map(|k| [k as f64, 2.0 * k as f64, 0.0]).collect();
        assert!(kabsch(&line, &line).unwrap_err().contains("one line"));
    }
}
