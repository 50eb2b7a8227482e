//! Link interference (model.md §7): joint angles and link distances.

use crate::geometry::Geometry;
use crate::ik::ik_full;
use crate::lanes::{Real, kept};
use crate::math::{self, angle_about, segment_distance};
use crate::pose::Pose;
use crate::status::Status;

/// Raw output of the interference kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interference {
    /// R1 joint angles `θ_i1 = angle(u_i → v_i about w_i)`.
    pub theta1: [f64; 3],
    /// R2 joint angles `θ_i2 = angle(w_i → n about v_i)`, `n = R e_z`.
    pub theta2: [f64; 3],
    /// Tube–tube distances `D_z` for the pairs (1,2), (2,3), (3,1).
    pub dz: [f64; 3],
    /// Link L_i3–L_j3 distances `D_s`.
    pub ds: [f64; 3],
    /// Cross distances `D_zs = min(dist(L_i2, L_j3), dist(L_j2, L_i3))`.
    pub dzs: [f64; 3],
    /// Every θ inside its open interval.
    pub angle_ok: bool,
    /// Every distance above the link side `a`.
    pub distance_ok: bool,
    /// IK flags plus `interference` when `!angle_ok || !distance_ok`.
    pub status: Status,
}

/// Raw interference output per lane: `(θ1, θ2, Dz, Ds, Dzs, angle_ok, distance_ok, status)`.
pub(crate) type CheckLanes<T> = ([[T; 3]; 5], <T as Real>::Mask, <T as Real>::Mask, <T as Real>::Bits);

/// The interference kernel (branch-free, lane-generic).
#[inline(always)]
pub(crate) fn check_lanes<T: Real>(g: &Geometry, x: &[T; 7], sigma: [f64; 3]) -> CheckLanes<T> {
    let d = g.derived();
    let gp = g.params();
    let c = |v: f64| x[0].k(v);
    let zero = c(0.0);
    let (limbs, r, ik_status, valid) = ik_full(g, x, sigma);
    let p = [x[0], x[1], x[2]];
    let n = [r[0][2], r[1][2], r[2][2]];
    let mut theta1 = [zero; 3];
    let mut theta2 = [zero; 3];
    let mut l2 = [[[zero; 3]; 2]; 3];
    let mut l3 = [[[zero; 3]; 2]; 3];
    let mut angle_ok = x[0].true_mask();
    for i in 0..3 {
        let k = &limbs[i];
        theta1[i] = angle_about(k.u, k.v, k.w);
        theta2[i] = angle_about(k.w, n, k.v);
        angle_ok = angle_ok & theta1[i].gt(c(gp.theta1_min)) & theta1[i].lt(c(gp.theta1_max));
        angle_ok = angle_ok & theta2[i].gt(c(gp.theta2_min)) & theta2[i].lt(c(gp.theta2_max));
        l2[i] = [math::splat3(x[0], d.q[i]), math::sub(p, math::scale(c(gp.d_tip), k.u))];
        l3[i] = [math::add(p, math::scale(c(gp.r1), k.w)), math::add(p, math::scale(c(gp.r2), k.v))];
    }
    let mut dz = [zero; 3];
    let mut ds = [zero; 3];
    let mut dzs = [zero; 3];
    let mut distance_ok = x[0].true_mask();
    let a = c(gp.a);
    for (k, (i, j)) in [(0usize, 1usize), (1, 2), (2, 0)].into_iter().enumerate() {
        dz[k] = segment_distance(l2[i][0], l2[i][1], l2[j][0], l2[j][1]);
        ds[k] = segment_distance(l3[i][0], l3[i][1], l3[j][0], l3[j][1]);
        let c1 = segment_distance(l2[i][0], l2[i][1], l3[j][0], l3[j][1]);
        let c2 = segment_distance(l2[j][0], l2[j][1], l3[i][0], l3[i][1]);
        dzs[k] = c1.min(c2);
        // NaN-aware: a NaN distance (unreachable limb) is not "ok".
        distance_ok = distance_ok & dz[k].gt(a) & ds[k].gt(a) & c1.gt(a) & c2.gt(a);
    }
    let st = ik_status | T::bits_if(!(angle_ok & distance_ok), Status::INTERFERENCE.0);
    let mut v = [theta1, theta2, dz, ds, dzs];
    for row in v.iter_mut() {
        for e in row.iter_mut() {
            *e = kept(valid, *e);
        }
    }
    let status = T::select_bits(valid, st, T::bits_if(valid | !valid, Status::INVALID_INPUT.0));
    (v, valid & angle_ok, valid & distance_ok, status)
}

/// The interference kernel for one pose.
#[inline(always)]
pub(crate) fn check_raw(g: &Geometry, x: &[f64; 7], sigma: [f64; 3]) -> Interference {
    let ([theta1, theta2, dz, ds, dzs], angle_ok, distance_ok, status) = check_lanes::<f64>(g, x, sigma);
    Interference { theta1, theta2, dz, ds, dzs, angle_ok, distance_ok, status: Status(status) }
}

impl Geometry {
    /// Joint angles and link distances at `pose` (model.md §7).
    ///
    /// ```
    /// use tlpm_core::{Geometry, Pose};
    /// let c = Geometry::default().check(&Pose::home());
    /// assert!(c.angle_ok && c.distance_ok && c.status.is_ok());
    /// assert!((c.theta2[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    /// ```
    pub fn check(&self, pose: &Pose) -> Interference {
        self.check_array(&pose.to_array())
    }

    /// [`Geometry::check`] of a raw `[x, y, z, qw, qx, qy, qz]` array (validated here); the
    /// batch kernel's exact per-pose counterpart.
    pub fn check_array(&self, pose: &[f64; 7]) -> Interference {
        crate::lanes::fused(
            #[inline(always)]
            || check_raw(self, pose, self.derived().sigma),
        )
    }
}
