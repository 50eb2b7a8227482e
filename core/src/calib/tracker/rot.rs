//! Rotations over the calibration's number type: quaternions, the Cayley (Gibbs) vector that
//! perturbs a frame's orientation smoothly through zero, and 3 × 3 products.

use super::super::dual::Scalar;

/// A row-major 3 × 3 matrix.
pub(crate) type M3<S> = [[S; 3]; 3];

/// The rotation of the unit quaternion `q = [w, x, y, z]`.
pub(crate) fn quat_matrix<S: Scalar>(q: [S; 4]) -> M3<S> {
    let (w, a, b, c) = (q[0], q[1], q[2], q[3]);
    let one = S::c(1.0);
    let two = |x: S| x.scale(2.0);
    [
        [one - two(b * b + c * c), two(a * b - w * c), two(a * c + w * b)],
        [two(a * b + w * c), one - two(a * a + c * c), two(b * c - w * a)],
        [two(a * c - w * b), two(b * c + w * a), one - two(a * a + b * b)],
    ]
}

/// The rotation of the Cayley vector `g`: the quaternion `[1, g/2]` normalised. Smooth at
/// zero (where it is the identity with derivative the cross-product matrix), so a frame's
/// orientation is `R₀ · C(g)` with `g` three free parameters.
pub(crate) fn cayley<S: Scalar>(g: [S; 3]) -> M3<S> {
    let h = g.map(|x| x.scale(0.5));
    let n = (S::c(1.0) + h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
    quat_matrix([S::c(1.0) / n, h[0] / n, h[1] / n, h[2] / n])
}

/// `a · b`.
pub(crate) fn mul<S: Scalar>(a: &M3<S>, b: &M3<S>) -> M3<S> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j]))
}

/// `aᵀ · b`.
pub(crate) fn tmul<S: Scalar>(a: &M3<S>, b: &M3<S>) -> M3<S> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[0][i] * b[0][j] + a[1][i] * b[1][j] + a[2][i] * b[2][j]))
}

/// `a · bᵀ`.
pub(crate) fn mul_t<S: Scalar>(a: &M3<S>, b: &M3<S>) -> M3<S> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][0] * b[j][0] + a[i][1] * b[j][1] + a[i][2] * b[j][2]))
}

/// `a · v`.
pub(crate) fn apply<S: Scalar>(a: &M3<S>, v: [S; 3]) -> [S; 3] {
    std::array::from_fn(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// `aᵀ · v`.
pub(crate) fn apply_t<S: Scalar>(a: &M3<S>, v: [S; 3]) -> [S; 3] {
    std::array::from_fn(|i| a[0][i] * v[0] + a[1][i] * v[1] + a[2][i] * v[2])
}

/// A matrix of constants in the number type.
pub(crate) fn lift<S: Scalar>(a: &M3<f64>) -> M3<S> {
    a.map(|r| r.map(S::c))
}

/// The rotation error vector of `e = R_measᵀ R_pred`: `½ vee(e - eᵀ)`, `sin θ` times the axis
/// (the angle itself for small errors), smooth at zero.
pub(crate) fn vee_error<S: Scalar>(e: &M3<S>) -> [S; 3] {
    [(e[2][1] - e[1][2]).scale(0.5), (e[0][2] - e[2][0]).scale(0.5), (e[1][0] - e[0][1]).scale(0.5)]
}

/// The unit quaternion `[w, x, y, z]` (`w ≥ 0`) of a rotation matrix.
pub(crate) fn matrix_quat(r: &M3<f64>) -> [f64; 4] {
    let t = r[0][0] + r[1][1] + r[2][2];
    let q = if t > 0.0 {
        let s = (t + 1.0).sqrt() * 2.0;
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let s = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
    q.map(|x| x * s)
}

/// The rotation angle (rad) of a rotation matrix.
pub(crate) fn angle(r: &M3<f64>) -> f64 {
    let q = matrix_quat(r);
    2.0 * (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt().atan2(q[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternions_round_trip_and_cayley_is_a_rotation() {
        let q = [0.8f64, 0.2, -0.5, 0.3];
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        let q = q.map(|x| x / n);
        let back = matrix_quat(&quat_matrix(q));
        for k in 0..4 {
            assert!((back[k] - q[k]).abs() < 1e-14, "{back:?} vs {q:?}");
        }
        let c = cayley([0.3, -0.2, 0.9]);
        let i = tmul(&c, &c);
        for a in 0..3 {
            for b in 0..3 {
                assert!((i[a][b] - f64::from(a == b)).abs() < 1e-14);
            }
        }
        let small = cayley([1e-6, 0.0, 0.0]);
        assert!((angle(&small) - 1e-6).abs() < 1e-15 && (vee_error(&small)[0] - 1e-6).abs() < 1e-15);
    }
}
