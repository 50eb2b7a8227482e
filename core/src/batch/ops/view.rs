//! Named columns over the service layout: each kernel's output (and the pose input) as a view
//! of borrowed column slices, so that no caller writes a literal column offset.
//!
//! A view is built from a flat buffer of `n` rows in the layout of [`crate::ops`] and costs
//! nothing beyond splitting the slice; `view.status(r)` reads a row's [`Status`].
//!
//! ```
//! use tlpm_core::ops::{Kernel, Scratch, view::IkOut};
//! use tlpm_core::Geometry;
//! let home = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
//! let mut out = vec![0.0; Kernel::Ik.output_len(1)];
//! Kernel::Ik.run(&Geometry::default(), 1, &home, &mut out, &mut Scratch::default());
//! let ik = IkOut::new(&out, 1);
//! assert!(ik.l[0][0].abs() < 1e-9 && ik.status(0).is_ok());
//! ```

use crate::batch::FK_SLOTS;
use crate::ops::Kernel;
use crate::status::Status;

/// `K` consecutive columns of `rows` values each, starting at column `first`.
fn cols<const K: usize>(buf: &[f64], rows: usize, first: usize) -> [&[f64]; K] {
    std::array::from_fn(|k| &buf[(first + k) * rows..(first + k + 1) * rows])
}

/// The status word stored as an `f64` in a status column.
fn status_of(col: &[f64], r: usize) -> Status {
    Status(col[r] as u32)
}

/// Panics unless `buf` holds `n` rows of `kernel`'s output.
fn check_len(buf: &[f64], n: usize, kernel: Kernel) {
    assert_eq!(buf.len(), kernel.output_len(n), "{} output of {n} rows", kernel.name());
}

/// `n` poses as 7 structure-of-arrays columns (`x, y, z` in mm, `qw, qx, qy, qz`): the input
/// of IK, the Jacobian and the check, the hint block of tracking FK, and the pose block of both
/// FK outputs.
#[derive(Clone, Copy, Debug)]
pub struct PoseCols<'a> {
    /// `x, y, z` (mm).
    pub position: [&'a [f64]; 3],
    /// `qw, qx, qy, qz`.
    pub quaternion: [&'a [f64]; 4],
}

impl<'a> PoseCols<'a> {
    /// The 7 columns of `rows` rows each, starting at the start of `buf`.
    pub fn new(buf: &'a [f64], rows: usize) -> Self {
        PoseCols { position: cols(buf, rows, 0), quaternion: cols(buf, rows, 3) }
    }

    /// Row `r` as `[x, y, z, qw, qx, qy, qz]`.
    pub fn row(&self, r: usize) -> [f64; 7] {
        std::array::from_fn(|c| if c < 3 { self.position[c][r] } else { self.quaternion[c - 3][r] })
    }
}

/// [`Kernel::Ik`]'s output: the prismatic strokes `l1..3` (mm), the rotary inputs `phi1..3`
/// (rad) and the status of each row.
#[derive(Clone, Copy, Debug)]
pub struct IkOut<'a> {
    /// `l1, l2, l3` (mm).
    pub l: [&'a [f64]; 3],
    /// `phi1, phi2, phi3` (rad).
    pub phi: [&'a [f64]; 3],
    /// The row statuses ([`Status`] bits as `f64`).
    pub status: &'a [f64],
}

impl<'a> IkOut<'a> {
    /// The view of `n` rows of IK output.
    ///
    /// # Panics
    /// If `out` has another length than [`Kernel::output_len`].
    pub fn new(out: &'a [f64], n: usize) -> Self {
        check_len(out, n, Kernel::Ik);
        IkOut { l: cols(out, n, 0), phi: cols(out, n, 3), status: cols::<1>(out, n, 6)[0] }
    }

    /// Row `r`'s six inputs `[l1, l2, l3, phi1, phi2, phi3]`.
    pub fn inputs(&self, r: usize) -> [f64; 6] {
        std::array::from_fn(|c| if c < 3 { self.l[c][r] } else { self.phi[c - 3][r] })
    }

    /// Row `r`'s status.
    pub fn status(&self, r: usize) -> Status {
        status_of(self.status, r)
    }
}

/// [`Kernel::FkAll`]'s output: [`FK_SLOTS`] assembly-mode slots per row (slots `0..8` on the
/// up branch, `8..16` on the down branch), each a pose and a slot status, then a status per row.
#[derive(Clone, Copy, Debug)]
pub struct FkAllOut<'a> {
    /// Rows of the request.
    pub n: usize,
    /// The slots' poses: `16 n` rows, row `16 r + s` is slot `s` of request row `r`.
    pub pose: PoseCols<'a>,
    /// The slots' statuses (`16 n` values; [`Status::NO_ASSEMBLY`] marks an empty slot).
    pub slot_status: &'a [f64],
    /// The row statuses (`n` values).
    pub status: &'a [f64],
}

impl<'a> FkAllOut<'a> {
    /// The view of `n` rows of all-solution FK output.
    ///
    /// # Panics
    /// If `out` has another length than [`Kernel::output_len`].
    pub fn new(out: &'a [f64], n: usize) -> Self {
        check_len(out, n, Kernel::FkAll);
        let slots = FK_SLOTS * n;
        let (poses, rest) = out.split_at(7 * slots);
        let (slot_status, status) = rest.split_at(slots);
        FkAllOut { n, pose: PoseCols::new(poses, slots), slot_status, status }
    }

    /// Slot `s` of row `r`: its pose and its status.
    pub fn slot(&self, r: usize, s: usize) -> ([f64; 7], Status) {
        let k = FK_SLOTS * r + s;
        (self.pose.row(k), status_of(self.slot_status, k))
    }

    /// Row `r`'s status.
    pub fn status(&self, r: usize) -> Status {
        status_of(self.status, r)
    }
}

/// [`Kernel::FkTrack`]'s output: the pose tracked from each row's hint, and its status.
#[derive(Clone, Copy, Debug)]
pub struct FkTrackOut<'a> {
    /// The poses.
    pub pose: PoseCols<'a>,
    /// The row statuses.
    pub status: &'a [f64],
}

impl<'a> FkTrackOut<'a> {
    /// The view of `n` rows of tracking FK output.
    ///
    /// # Panics
    /// If `out` has another length than [`Kernel::output_len`].
    pub fn new(out: &'a [f64], n: usize) -> Self {
        check_len(out, n, Kernel::FkTrack);
        FkTrackOut { pose: PoseCols::new(out, n), status: cols::<1>(out, n, 7)[0] }
    }

    /// Row `r`'s status.
    pub fn status(&self, r: usize) -> Status {
        status_of(self.status, r)
    }
}

/// [`Kernel::Jacobian`]'s output: `J` (6×6, row-major: column `6 i + j` holds `J[i][j]`), the
/// determinants of `J_dir`, `D` and `B`, the condition numbers of `J_dir` and of the
/// orientation block, and the status of each row.
#[derive(Clone, Copy, Debug)]
pub struct JacobianOut<'a> {
    /// `J`'s 36 entries, row-major.
    pub j: [&'a [f64]; 36],
    /// `det(J_dir)`.
    pub det_jdir: &'a [f64],
    /// `det(D)`.
    pub det_d: &'a [f64],
    /// `det(B)`.
    pub det_b: &'a [f64],
    /// `κ(J_dir)`.
    pub cond_jdir: &'a [f64],
    /// `κ` of the orientation block.
    pub cond_orient: &'a [f64],
    /// The row statuses.
    pub status: &'a [f64],
}

impl<'a> JacobianOut<'a> {
    /// The view of `n` rows of Jacobian output.
    ///
    /// # Panics
    /// If `out` has another length than [`Kernel::output_len`].
    pub fn new(out: &'a [f64], n: usize) -> Self {
        check_len(out, n, Kernel::Jacobian);
        let [det_jdir, det_d, det_b, cond_jdir, cond_orient, status] = cols(out, n, 36);
        JacobianOut { j: cols(out, n, 0), det_jdir, det_d, det_b, cond_jdir, cond_orient, status }
    }

    /// Row `r`'s `J`, row-major.
    pub fn j_row_major(&self, r: usize) -> [f64; 36] {
        std::array::from_fn(|k| self.j[k][r])
    }

    /// Row `r`'s 41 values: `J` row-major, then the three determinants and two condition
    /// numbers (the CLI's and the C ABI's row).
    pub fn row(&self, r: usize) -> [f64; 41] {
        let tail = [self.det_jdir, self.det_d, self.det_b, self.cond_jdir, self.cond_orient];
        std::array::from_fn(|k| if k < 36 { self.j[k][r] } else { tail[k - 36][r] })
    }

    /// Row `r`'s status.
    pub fn status(&self, r: usize) -> Status {
        status_of(self.status, r)
    }
}

/// [`Kernel::Check`]'s output: the universal joints' angles `θ1` and `θ2` (rad), the link
/// distances `Dz`, `Ds`, `Dzs` (mm) per limb, whether every angle and every distance is within
/// its limit (1.0 or 0.0), and the status of each row.
#[derive(Clone, Copy, Debug)]
pub struct CheckOut<'a> {
    /// `θ1` of each limb.
    pub theta1: [&'a [f64]; 3],
    /// `θ2` of each limb.
    pub theta2: [&'a [f64]; 3],
    /// `Dz` of each limb.
    pub dz: [&'a [f64]; 3],
    /// `Ds` of each limb.
    pub ds: [&'a [f64]; 3],
    /// `Dzs` of each limb.
    pub dzs: [&'a [f64]; 3],
    /// 1.0 where every joint angle is within its range.
    pub angle_ok: &'a [f64],
    /// 1.0 where every link distance is above the link diameter.
    pub distance_ok: &'a [f64],
    /// The row statuses.
    pub status: &'a [f64],
}

impl<'a> CheckOut<'a> {
    /// The view of `n` rows of interference-check output.
    ///
    /// # Panics
    /// If `out` has another length than [`Kernel::output_len`].
    pub fn new(out: &'a [f64], n: usize) -> Self {
        check_len(out, n, Kernel::Check);
        let [angle_ok, distance_ok, status] = cols(out, n, 15);
        CheckOut {
            theta1: cols(out, n, 0),
            theta2: cols(out, n, 3),
            dz: cols(out, n, 6),
            ds: cols(out, n, 9),
            dzs: cols(out, n, 12),
            angle_ok,
            distance_ok,
            status,
        }
    }

    /// Row `r`'s 15 measures: `θ1 ×3, θ2 ×3, Dz ×3, Ds ×3, Dzs ×3`.
    pub fn measures(&self, r: usize) -> [f64; 15] {
        let groups = [self.theta1, self.theta2, self.dz, self.ds, self.dzs];
        std::array::from_fn(|k| groups[k / 3][k % 3][r])
    }

    /// Row `r`'s status.
    pub fn status(&self, r: usize) -> Status {
        status_of(self.status, r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each view's columns tile its kernel's output exactly, in the documented order.
    #[test]
    fn views_tile_the_output() {
        let n = 3;
        let buf = |k: Kernel| (0..k.output_len(n)).map(|i| i as f64).collect::<Vec<f64>>();
        let first = |s: &[f64]| s[0] as usize / n;
        let ik = buf(Kernel::Ik);
        let v = IkOut::new(&ik, n);
        assert_eq!((first(v.l[0]), first(v.phi[2]), first(v.status)), (0, 5, 6));
        let jac = buf(Kernel::Jacobian);
        let v = JacobianOut::new(&jac, n);
        assert_eq!((first(v.j[35]), first(v.det_jdir), first(v.cond_orient), first(v.status)), (35, 36, 40, 41));
        let chk = buf(Kernel::Check);
        let v = CheckOut::new(&chk, n);
        assert_eq!((first(v.dzs[2]), first(v.angle_ok), first(v.distance_ok), first(v.status)), (14, 15, 16, 17));
        let tr = buf(Kernel::FkTrack);
        let v = FkTrackOut::new(&tr, n);
        assert_eq!((first(v.pose.quaternion[3]), first(v.status)), (6, 7));
        let fk = buf(Kernel::FkAll);
        let v = FkAllOut::new(&fk, n);
        let slots = FK_SLOTS * n;
        assert_eq!(v.slot_status[0] as usize, 7 * slots);
        assert_eq!(v.status[0] as usize, 8 * slots);
        assert_eq!(v.slot(1, 2).0[0] as usize, FK_SLOTS + 2);
    }
}
