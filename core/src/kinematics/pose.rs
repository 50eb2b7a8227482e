//! Poses and actuator inputs, with input validation.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Tolerance on `| |q| - 1 |` beyond which a quaternion is invalid input (cli-contract.md).
pub const QUAT_NORM_TOL: f64 = 1e-6;

/// A platform pose: the position of `p` (mm, fixed frame) and the orientation `R`
/// (MCS → FCS) as a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position of the platform point `p` in millimetres.
    pub position: Vector3<f64>,
    /// Orientation of the platform frame.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// The home pose: `p = 0`, `R = I`.
    pub fn home() -> Pose {
        Pose { position: Vector3::zeros(), orientation: UnitQuaternion::identity() }
    }

    /// A pose from a position and an orientation.
    pub fn new(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Pose {
        Pose { position, orientation }
    }

    /// The wire / CSV form `[x, y, z, qw, qx, qy, qz]`, scalar first, with `qw ≥ 0`.
    pub fn to_array(&self) -> [f64; 7] {
        let q = self.orientation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        let p = self.position;
        [p.x, p.y, p.z, s * q.w, s * q.i, s * q.j, s * q.k]
    }

    /// Reads `[x, y, z, qw, qx, qy, qz]`; `None` when a component is not finite or the
    /// quaternion's norm is off by more than [`QUAT_NORM_TOL`] (it is never silently
    /// normalised beyond that; within it, it is renormalised).
    ///
    /// ```
    /// use tlpm_core::Pose;
    /// let p = Pose::from_array([1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    /// assert_eq!(p.to_array(), [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]);
    /// assert!(Pose::from_array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]).is_none());
    /// ```
    pub fn from_array(a: [f64; 7]) -> Option<Pose> {
        if !pose_is_valid(&a) {
            return None;
        }
        let q = Quaternion::new(a[3], a[4], a[5], a[6]);
        Some(Pose { position: Vector3::new(a[0], a[1], a[2]), orientation: UnitQuaternion::from_quaternion(q) })
    }
}

/// True when every component is finite and the quaternion is unit within [`QUAT_NORM_TOL`].
#[inline(always)]
pub fn pose_is_valid(a: &[f64; 7]) -> bool {
    let n2 = a[3] * a[3] + a[4] * a[4] + a[5] * a[5] + a[6] * a[6];
    let finite = a.iter().all(|x| x.is_finite());
    finite && (n2.sqrt() - 1.0).abs() <= QUAT_NORM_TOL
}

/// The six actuator inputs: prismatic lengths `l_i` (mm, relative to `l_i0`) and rotary
/// angles `φ_i` (rad, relative to home).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inputs {
    /// Prismatic inputs `l_1, l_2, l_3`.
    pub l: [f64; 3],
    /// Rotary inputs `φ_1, φ_2, φ_3`.
    pub phi: [f64; 3],
}

impl Inputs {
    /// The wire / CSV form `[l1, l2, l3, phi1, phi2, phi3]`.
    pub fn to_array(&self) -> [f64; 6] {
        [self.l[0], self.l[1], self.l[2], self.phi[0], self.phi[1], self.phi[2]]
    }

    /// From `[l1, l2, l3, phi1, phi2, phi3]`.
    pub fn from_array(a: [f64; 6]) -> Inputs {
        Inputs { l: [a[0], a[1], a[2]], phi: [a[3], a[4], a[5]] }
    }
}
