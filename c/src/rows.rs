//! The C caller's row-major arrays of one call, and their transposition to and from the
//! service's structure-of-arrays columns ([`tlpm_core::ops`]), chunk by chunk.

use crate::Fail;
use tlpm_core::batch::{CHECK_COLS, FK_SLOTS, INPUT_COLS, JACOBIAN_COLS, POSE_COLS};
use tlpm_core::ops::Kernel;

/// The operations of the ABI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `tlpm_ik`.
    Ik,
    /// `tlpm_fk_all`.
    FkAll,
    /// `tlpm_fk_track`.
    FkTrack,
    /// `tlpm_jacobian`.
    Jacobian,
    /// `tlpm_check`.
    Check,
}

/// The arrays of one call of `n` rows: inputs (values per row each), `f64` outputs and
/// status outputs, as slices over the caller's memory.
pub struct Layout<'a> {
    kind: Kind,
    ins: [&'a [f64]; 2],
    outs: std::cell::RefCell<Outs<'a>>,
}

/// The output arrays (fixed arrays: a call allocates nothing; unused ones empty).
struct Outs<'a> {
    values: [&'a mut [f64]; 2],
    statuses: [&'a mut [u32]; 2],
}

impl Kind {
    /// Values per row of each input array.
    fn inputs(self) -> &'static [usize] {
        match self {
            Kind::Ik | Kind::Jacobian | Kind::Check => &[POSE_COLS],
            Kind::FkAll => &[INPUT_COLS],
            Kind::FkTrack => &[INPUT_COLS, POSE_COLS],
        }
    }

    /// Values per row of each `f64` output array, then of each status array.
    fn outputs(self) -> (&'static [usize], &'static [usize]) {
        match self {
            Kind::Ik => (&[3, 3], &[1]),
            Kind::FkAll => (&[FK_SLOTS * POSE_COLS], &[FK_SLOTS, 1]),
            Kind::FkTrack => (&[POSE_COLS], &[1]),
            Kind::Jacobian => (&[JACOBIAN_COLS], &[1]),
            Kind::Check => (&[CHECK_COLS], &[1]),
        }
    }
}

impl Layout<'_> {
    /// The slices of `n` rows over the caller's pointers (`ins` in order; `outs`: the `f64`
    /// arrays, then the status arrays, in the order of the C signature). A NULL pointer is an
    /// argument error, unless `n` is 0.
    ///
    /// # Safety
    /// Each non-NULL pointer points to at least its array's number of values for `n` rows
    /// (inputs readable, outputs writable), valid and unaliased for the returned lifetime, the
    /// outputs overlapping neither each other nor the inputs.
    pub unsafe fn new<'a>(kind: Kind, n: usize, ins: &[*const f64], outs: &[*mut u8]) -> Result<Layout<'a>, Fail> {
        let (vals, stats) = kind.outputs();
        debug_assert_eq!((ins.len(), outs.len()), (kind.inputs().len(), vals.len() + stats.len()));
        if let Some(k) = ins.iter().map(|p| p.is_null()).chain(outs.iter().map(|p| p.is_null())).position(|b| b)
            && n > 0
        {
            return Err(Fail::arg(format!("array argument {} (counting from 1) is NULL", k + 1)));
        }
        let len = |per_row: usize| per_row.checked_mul(n).ok_or_else(|| Fail::arg(format!("n = {n} is too large")));
        let mut in_slices: [&[f64]; 2] = [&[], &[]];
        for (k, (&p, &w)) in ins.iter().zip(kind.inputs()).enumerate() {
            let l = len(w)?;
            if n > 0 {
                // SAFETY: non-NULL (checked above) and `l` readable values by the contract.
                in_slices[k] = unsafe { std::slice::from_raw_parts(p, l) };
            }
        }
        let mut values: [&mut [f64]; 2] = [&mut [], &mut []];
        for (k, (&p, &w)) in outs.iter().zip(vals).enumerate() {
            let l = len(w)?;
            if n > 0 {
                // SAFETY: non-NULL, `l` writable `f64`s, unaliased by the contract.
                values[k] = unsafe { std::slice::from_raw_parts_mut(p.cast::<f64>(), l) };
            }
        }
        let mut statuses: [&mut [u32]; 2] = [&mut [], &mut []];
        for (k, (&p, &w)) in outs[vals.len()..].iter().zip(stats).enumerate() {
            let l = len(w)?;
            if n > 0 {
                // SAFETY: non-NULL, `l` writable `u32`s, unaliased by the contract.
                statuses[k] = unsafe { std::slice::from_raw_parts_mut(p.cast::<u32>(), l) };
            }
        }
        Ok(Layout { kind, ins: in_slices, outs: std::cell::RefCell::new(Outs { values, statuses }) })
    }
}

impl Layout<'_> {
    /// IK of `n` rows through the per-pose API (the same bits as the batch kernel, and
    /// cheaper below a register's width of rows); `false` if this is not an IK call.
    pub fn ik_per_pose(&self, g: &tlpm_core::Geometry, n: usize) -> bool {
        if self.kind != Kind::Ik {
            return false;
        }
        let mut outs = self.outs.borrow_mut();
        let Outs { values, statuses } = &mut *outs;
        let [l, phi] = values;
        for r in 0..n {
            let row: [f64; POSE_COLS] = std::array::from_fn(|c| self.ins[0][r * POSE_COLS + c]);
            // The TCP pose in the world frame to the platform pose, as the batch path does.
            let s = g.ik_array(&g.frames().platform_from_world(&row));
            let (inputs, status) = (s.inputs.to_array(), s.status.0);
            l[3 * r..3 * r + 3].copy_from_slice(&inputs[..3]);
            phi[3 * r..3 * r + 3].copy_from_slice(&inputs[3..]);
            statuses[0][r] = status;
        }
        true
    }

    /// The service kernel of the call.
    pub fn kernel(&self) -> Kernel {
        self.kind.kernel()
    }

    /// Writes rows `r0..r1` of the inputs into `buf` as `r1 - r0` rows of SoA columns (the
    /// input arrays' columns one after the other).
    pub fn fill(&self, r0: usize, r1: usize, buf: &mut [f64]) {
        let m = r1 - r0;
        let mut col0 = 0;
        for (a, &w) in self.ins.iter().zip(self.kind.inputs()) {
            let rows = &a[r0 * w..r1 * w];
            // Column by column: contiguous writes, strided reads, no bounds checks.
            for c in 0..w {
                let col = &mut buf[(col0 + c) * m..(col0 + c + 1) * m];
                for (d, &v) in col.iter_mut().zip(rows.iter().skip(c).step_by(w)) {
                    *d = v;
                }
            }
            col0 += w;
        }
    }

    /// Writes the SoA answer `resp` of rows `r0..r1` into those rows of the outputs.
    pub fn read(&self, r0: usize, r1: usize, resp: &[f64]) {
        let m = r1 - r0;
        let mut outs = self.outs.borrow_mut();
        let Outs { values, statuses } = &mut *outs;
        let st = |x: f64| x as u32;
        match self.kind {
            Kind::FkAll => {
                let slots = FK_SLOTS * m;
                let poses = &mut values[0][r0 * FK_SLOTS * POSE_COLS..r1 * FK_SLOTS * POSE_COLS];
                for (k, row) in poses.chunks_exact_mut(POSE_COLS).enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v = resp[c * slots + k];
                    }
                }
                let (slot_st, rest) = resp[POSE_COLS * slots..].split_at(slots);
                for (o, &v) in statuses[0][r0 * FK_SLOTS..r1 * FK_SLOTS].iter_mut().zip(slot_st) {
                    *o = st(v);
                }
                for (o, &v) in statuses[1][r0..r1].iter_mut().zip(rest) {
                    *o = st(v);
                }
            }
            _ => {
                // Columns of the f64 arrays one after the other, then the row status.
                let (vals, _) = self.kind.outputs();
                let mut col0 = 0;
                for (a, &w) in values.iter_mut().zip(vals) {
                    let rows = &mut a[r0 * w..r1 * w];
                    for c in 0..w {
                        let col = &resp[(col0 + c) * m..(col0 + c + 1) * m];
                        for (d, &v) in rows.iter_mut().skip(c).step_by(w).zip(col) {
                            *d = v;
                        }
                    }
                    col0 += w;
                }
                for (o, &v) in statuses[0][r0..r1].iter_mut().zip(&resp[col0 * m..]) {
                    *o = st(v);
                }
            }
        }
    }
}
