//! World and tool frames (model.md §2, "World and tool frames"): where the robot's base frame
//! sits in a cell's world frame, and where the tool centre point (TCP) sits on the platform.
//!
//! With frames, the operations of the service ([`crate::ops::Kernel`]) take and return the
//! **TCP pose in the world frame** `T_world = B · P · T`, with `B` the base frame in the world,
//! `P` the platform pose in the base frame (what the kernels compute with) and `T` the TCP in
//! the platform frame. Both default to the identity, and then every operation is exactly the
//! base-frame computation (no arithmetic is added).
//!
//! ```
//! use tlpm_core::frame::{Frames, FrameMap};
//! let f = Frames { base_in_world: [1000.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], tool: [0.0, 0.0, 50.0, 1.0, 0.0, 0.0, 0.0] };
//! let m = FrameMap::new(&f);
//! let home = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
//! assert_eq!(m.world_from_platform(&home), [1000.0, 0.0, 50.0, 1.0, 0.0, 0.0, 0.0]);
//! assert_eq!(m.platform_from_world(&[1000.0, 0.0, 50.0, 1.0, 0.0, 0.0, 0.0]), home);
//! ```

use crate::pose::{Pose, pose_is_valid};

/// The identity transform `[x, y, z, qw, qx, qy, qz]`.
pub const IDENTITY: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

/// Tolerance on `| |q| - 1 |` of a frame's quaternion in a geometry file (tighter than a pose's:
/// a frame is written once, by a calibration or a drawing, and every pose goes through it).
pub const FRAME_QUAT_TOL: f64 = 1e-9;

/// The two frames of a geometry, each `[x, y, z, qw, qx, qy, qz]` (mm, unit quaternion, scalar
/// first), as the geometry file's `[frame]` table gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frames {
    /// The robot's base frame (model.md §2's fixed frame) in the world frame: `B`.
    pub base_in_world: [f64; 7],
    /// The TCP in the platform frame: `T`.
    pub tool: [f64; 7],
}

impl Default for Frames {
    /// Both frames the identity.
    fn default() -> Self {
        Frames { base_in_world: IDENTITY, tool: IDENTITY }
    }
}

/// The geometry file's names of the two frames, in the order of [`Frames::to_values`].
pub const FRAME_KEYS: [&str; 2] = ["base_in_world", "tool"];

impl Frames {
    /// Whether both frames are the identity (then the operations compute in the base frame,
    /// bit for bit as without frames).
    pub fn is_identity(&self) -> bool {
        self.base_in_world == IDENTITY && self.tool == IDENTITY
    }

    /// The 14 values: `base_in_world`, then `tool`.
    pub fn to_values(&self) -> [f64; 14] {
        std::array::from_fn(|k| if k < 7 { self.base_in_world[k] } else { self.tool[k - 7] })
    }

    /// The inverse of [`Frames::to_values`].
    pub fn from_values(v: &[f64; 14]) -> Frames {
        Frames { base_in_world: std::array::from_fn(|k| v[k]), tool: std::array::from_fn(|k| v[7 + k]) }
    }
}

/// [`Frames`] ready to apply: quaternions normalised, the base rotation as a matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMap {
    identity: bool,
    base_p: [f64; 3],
    base_q: [f64; 4],
    base_r: [[f64; 3]; 3],
    tool_p: [f64; 3],
    tool_q: [f64; 4],
}

impl Default for FrameMap {
    fn default() -> Self {
        FrameMap::new(&Frames::default())
    }
}

impl FrameMap {
    /// The transforms of `f` (its quaternions normalised).
    pub fn new(f: &Frames) -> FrameMap {
        let unit = |a: &[f64; 7]| {
            let n = a[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
            [a[3] / n, a[4] / n, a[5] / n, a[6] / n]
        };
        let base_q = unit(&f.base_in_world);
        FrameMap {
            identity: f.is_identity(),
            base_p: [f.base_in_world[0], f.base_in_world[1], f.base_in_world[2]],
            base_q,
            base_r: matrix(base_q),
            tool_p: [f.tool[0], f.tool[1], f.tool[2]],
            tool_q: unit(&f.tool),
        }
    }

    /// Whether both frames are the identity.
    pub fn is_identity(&self) -> bool {
        self.identity
    }

    /// The platform pose in the base frame, `P = B⁻¹ · T_world · T⁻¹`, of the TCP pose in the
    /// world frame `w` (`[x, y, z, qw, qx, qy, qz]`). A pose that is not valid input (a
    /// non-finite value, a quaternion off unit by more than [`crate::pose::QUAT_NORM_TOL`]) is
    /// returned as it is, so that the kernels flag it as they would have.
    pub fn platform_from_world(&self, w: &[f64; 7]) -> [f64; 7] {
        if self.identity || !pose_is_valid(w) {
            return *w;
        }
        let rel = [w[0] - self.base_p[0], w[1] - self.base_p[1], w[2] - self.base_p[2]];
        let in_base = mul_t(&self.base_r, rel);
        let q = qmul(qmul(conj(self.base_q), [w[3], w[4], w[5], w[6]]), conj(self.tool_q));
        let off = rotate(unit(q), self.tool_p);
        [in_base[0] - off[0], in_base[1] - off[1], in_base[2] - off[2], q[0], q[1], q[2], q[3]]
    }

    /// The TCP pose in the world frame, `T_world = B · P · T`, of the platform pose `p` in the
    /// base frame (the quaternion with `qw ≥ 0`, as every pose the service returns). NaN
    /// values (an empty solution slot) stay NaN.
    pub fn world_from_platform(&self, p: &[f64; 7]) -> [f64; 7] {
        if self.identity {
            return *p;
        }
        let qp = [p[3], p[4], p[5], p[6]];
        let off = rotate(unit(qp), self.tool_p);
        let at = mul(&self.base_r, [p[0] + off[0], p[1] + off[1], p[2] + off[2]]);
        let q = qmul(qmul(self.base_q, qp), self.tool_q);
        let s = if q[0] < 0.0 { -1.0 } else { 1.0 };
        [self.base_p[0] + at[0], self.base_p[1] + at[1], self.base_p[2] + at[2], s * q[0], s * q[1], s * q[2], s * q[3]]
    }

    /// [`FrameMap::platform_from_world`] on nalgebra types.
    pub fn platform_pose(&self, world_tcp: &Pose) -> Pose {
        pose_of(self.platform_from_world(&world_tcp.to_array()))
    }

    /// [`FrameMap::world_from_platform`] on nalgebra types.
    pub fn world_tcp_pose(&self, platform: &Pose) -> Pose {
        pose_of(self.world_from_platform(&platform.to_array()))
    }

    /// Turns `j`, the forward Jacobian (row-major 6×6) at the platform pose `p` in the base
    /// frame, mapping input rates to the twist `[ṗ; ω]` of the platform point `p` in the base
    /// frame, into the one mapping them to the twist of the TCP in the world frame:
    /// `ω_w = R_B ω`, `ṫ_w = R_B (ṗ + ω × r)`, `r = R_P t` the TCP's offset from `p`.
    pub fn jacobian_to_world(&self, p: &[f64; 7], j: &mut [f64; 36]) {
        if self.identity {
            return;
        }
        let r = rotate(unit([p[3], p[4], p[5], p[6]]), self.tool_p);
        for c in 0..6 {
            let v = [j[c], j[6 + c], j[12 + c]];
            let w = [j[18 + c], j[24 + c], j[30 + c]];
            let wr = cross(w, r);
            let v = mul(&self.base_r, [v[0] + wr[0], v[1] + wr[1], v[2] + wr[2]]);
            let w = mul(&self.base_r, w);
            for k in 0..3 {
                j[6 * k + c] = v[k];
                j[6 * (3 + k) + c] = w[k];
            }
        }
    }
}

/// Applies `map` in place to rows `rows` of the seven pose columns `cols` (column-major,
/// `len` values per column): the one loop through which the operations and the workspace turn
/// SoA poses between the frames.
pub fn map_pose_columns(
    cols: &mut [f64],
    len: usize,
    rows: std::ops::Range<usize>,
    map: impl Fn(&[f64; 7]) -> [f64; 7],
) {
    for r in rows {
        let p: [f64; 7] = std::array::from_fn(|c| cols[c * len + r]);
        for (c, v) in map(&p).into_iter().enumerate() {
            cols[c * len + r] = v;
        }
    }
}

fn pose_of(a: [f64; 7]) -> Pose {
    let q = nalgebra::Quaternion::new(a[3], a[4], a[5], a[6]);
    Pose::new(nalgebra::Vector3::new(a[0], a[1], a[2]), nalgebra::UnitQuaternion::from_quaternion(q))
}

/// The Hamilton product `a ⊗ b`, scalar first.
fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn conj(q: [f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

fn unit(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The rotation matrix of the unit quaternion `q`.
fn matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    mul(&matrix(q), v)
}

fn mul(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// `mᵀ v`.
fn mul_t(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::sample_frames;

    /// `platform_from_world` undoes `world_from_platform` (to rounding), for random frames.
    #[test]
    fn the_two_maps_are_inverse() {
        for seed in 1..50 {
            let m = FrameMap::new(&sample_frames(seed));
            let p = [12.0, -40.0, 75.0, 0.9, 0.1, -0.3, 0.2];
            let n = (p[3..].iter().map(|x| x * x).sum::<f64>()).sqrt();
            let p = [p[0], p[1], p[2], p[3] / n, p[4] / n, p[5] / n, p[6] / n];
            let back = m.platform_from_world(&m.world_from_platform(&p));
            let s = if back[3] * p[3] < 0.0 { -1.0 } else { 1.0 };
            for k in 0..7 {
                let b = if k < 3 { back[k] } else { s * back[k] };
                assert!((b - p[k]).abs() < 1e-9, "seed {seed}, value {k}: {} against {}", b, p[k]);
            }
        }
    }

    /// A bad pose passes through untouched (the kernels flag it as they would have).
    #[test]
    fn bad_poses_pass_through() {
        let m = FrameMap::new(&sample_frames(3));
        let bad = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0];
        assert_eq!(m.platform_from_world(&bad), bad);
    }
}
