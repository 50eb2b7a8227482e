//! Batch kernels over structure-of-arrays columns.
//!
//! Every kernel takes its inputs as an `n × k` [`MatRef`] and writes its outputs into an
//! `n × m` [`MatMut`] plus a status slice of length `n`, so that a server can run them in
//! place on shared memory. Each column must be contiguous (unit row stride: the SoA layout
//! `MatRef::from_column_major_slice` gives); the column stride is free.
//!
//! The loops run inside a [`pulp::Arch::dispatch`]: the body is compiled once per
//! instruction set (AVX-512 / AVX2+FMA / scalar) and the best one available is picked at run
//! time, so the branch-free kernel functions (`core/src/math.rs`) are vectorised by the
//! compiler without `target-cpu=native`. The per-pose API runs the very same kernel
//! functions, so batch results equal per-pose results bit for bit. Kernels never allocate.
//!
//! Column layouts (constants below name the widths):
//! - poses: `x, y, z, qw, qx, qy, qz`; inputs: `l1, l2, l3, phi1, phi2, phi3`;
//! - [`ik`] → `l1, l2, l3, phi1, phi2, phi3`;
//! - [`fk_position`] → `x, y, z` of one branch;
//! - [`fk_track`] → a pose;
//! - [`fk_all`] → `16 n` pose rows: input `r`'s up-branch solutions in rows `16r .. 16r+8`,
//!   down-branch in `16r+8 .. 16r+16`, unused slots NaN with status `no_assembly`;
//! - [`jacobian`] → `J` row-major (36), `det_jdir, det_d, det_b, cond_jdir, cond_orient`;
//! - [`check`] → `theta1_1..3, theta2_1..3, dz_12, dz_23, dz_31, ds_…, dzs_…, angle_ok,
//!   distance_ok` (the two booleans as 1.0 / 0.0).

pub(crate) mod lanes;
pub mod ops;

use crate::fk::{TrackParams, position_raw, track_raw};
use crate::geometry::Geometry;
use crate::interference::check_lanes;
use crate::jacobian::jacobian_lanes;
use crate::lanes::{Lane, LaneBits, LaneMask, MAX_LANES, Real};
use crate::status::Status;
use faer::{MatMut, MatRef};
use pulp::{Arch, Simd, WithSimd};
use std::fmt;

/// Columns of a pose.
pub const POSE_COLS: usize = 7;
/// Columns of the six inputs.
pub const INPUT_COLS: usize = 6;
/// Output columns of [`ik`].
pub const IK_COLS: usize = 6;
/// Output columns of [`fk_position`].
pub const FK_POSITION_COLS: usize = 3;
/// Output rows of [`fk_all`] per input row.
pub const FK_SLOTS: usize = 16;
/// Output columns of [`jacobian`].
pub const JACOBIAN_COLS: usize = 41;
/// Output columns of [`check`].
pub const CHECK_COLS: usize = 17;

/// Why a batch call was refused (nothing was written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BatchError {
    /// A matrix has the wrong shape.
    Shape {
        /// Which argument.
        what: &'static str,
        /// Expected rows and columns.
        expected: (usize, usize),
        /// Actual rows and columns.
        found: (usize, usize),
    },
    /// A column of the named argument is not contiguous.
    NotContiguous {
        /// Which argument.
        what: &'static str,
    },
}

impl fmt::Display for BatchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BatchError::Shape { what, expected, found } => {
                write!(f, "{what}: expected {}×{}, found {}×{}", expected.0, expected.1, found.0, found.1)
            }
            BatchError::NotContiguous { what } => {
                write!(f, "{what}: columns must be contiguous (structure of arrays)")
            }
        }
    }
}

impl std::error::Error for BatchError {}

fn shape(what: &'static str, nrows: usize, ncols: usize, rows: usize, cols: usize) -> Result<(), BatchError> {
    if nrows == rows && ncols == cols {
        Ok(())
    } else {
        Err(BatchError::Shape { what, expected: (rows, cols), found: (nrows, ncols) })
    }
}

fn in_cols<'a, const K: usize>(m: MatRef<'a, f64>, what: &'static str, n: usize) -> Result<[&'a [f64]; K], BatchError> {
    shape(what, m.nrows(), m.ncols(), n, K)?;
    let mut ok = true;
    let cols = std::array::from_fn(|j| match m.col(j).try_as_col_major() {
        Some(c) => c.as_slice(),
        None => {
            ok = false;
            &[][..]
        }
    });
    if ok { Ok(cols) } else { Err(BatchError::NotContiguous { what }) }
}

fn out_cols<'a, const K: usize>(
    m: MatMut<'a, f64>,
    what: &'static str,
    n: usize,
) -> Result<[&'a mut [f64]; K], BatchError> {
    shape(what, m.nrows(), m.ncols(), n, K)?;
    let mut ok = true;
    let mut it = m.col_iter_mut();
    let cols = std::array::from_fn(|_| match it.next().and_then(|c| c.try_as_col_major_mut()) {
        Some(c) => c.as_slice_mut(),
        None => {
            ok = false;
            &mut [][..]
        }
    });
    if ok { Ok(cols) } else { Err(BatchError::NotContiguous { what }) }
}

/// One row of a batch kernel: `I` + `J` input values → `O` outputs and a status.
/// Implementations are `#[inline(always)]` so that the body is compiled inside the SIMD
/// dispatch with the chosen instruction set.
trait RowKernel<const I: usize, const J: usize, const O: usize> {
    fn row(&self, a: &[f64; I], b: &[f64; J]) -> ([f64; O], Status);

    /// One register of rows at once; by default the scalar row lane by lane (kernels with a
    /// lane-generic implementation override it).
    #[inline(always)]
    fn row_simd<S: Simd>(&self, simd: S, a: &[Lane<S>; I], b: &[Lane<S>; J]) -> ([Lane<S>; O], LaneBits<S>) {
        let w = Lane::<S>::WIDTH;
        let mut xa = [[0.0f64; 16]; I];
        let mut xb = [[0.0f64; 16]; J];
        for k in 0..I {
            a[k].store(&mut xa[k][..w]);
        }
        for k in 0..J {
            b[k].store(&mut xb[k][..w]);
        }
        let mut o = [[0.0f64; 16]; O];
        let mut st = [0u32; 16];
        for l in 0..w {
            let x: [f64; I] = std::array::from_fn(|k| xa[k][l]);
            let y: [f64; J] = std::array::from_fn(|k| xb[k][l]);
            let (r, s) = self.row(&x, &y);
            for k in 0..O {
                o[k][l] = r[k];
            }
            st[l] = s.0;
        }
        (std::array::from_fn(|k| Lane::load(simd, &o[k][..w])), LaneBits::load(simd, &st[..w]))
    }
}

/// A row-wise kernel run over SoA columns inside a SIMD dispatch.
struct Rows<'a, const I: usize, const J: usize, const O: usize, F> {
    a: [&'a [f64]; I],
    b: [&'a [f64]; J],
    out: [&'a mut [f64]; O],
    st: &'a mut [u32],
    f: F,
}

impl<const I: usize, const J: usize, const O: usize, F> WithSimd for Rows<'_, I, J, O, F>
where
    F: RowKernel<I, J, O>,
{
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Rows { a, b, mut out, st, f } = self;
        let n = st.len();
        let a = a.map(|c| &c[..n]);
        let b = b.map(|c| &c[..n]);
        for c in out.iter_mut() {
            assert_eq!(c.len(), n);
        }
        // Full registers of rows through the lane kernel, the tail row by row.
        let w = Lane::<S>::WIDTH;
        let full = n / w * w;
        let mut base = 0;
        while base < full {
            let xa: [Lane<S>; I] = std::array::from_fn(|k| Lane::load(simd, &a[k][base..base + w]));
            let xb: [Lane<S>; J] = std::array::from_fn(|k| Lane::load(simd, &b[k][base..base + w]));
            let (yo, so) = f.row_simd(simd, &xa, &xb);
            for k in 0..O {
                yo[k].store(&mut out[k][base..base + w]);
            }
            so.store(&mut st[base..base + w]);
            base += w;
        }
        for r in full..n {
            let x: [f64; I] = std::array::from_fn(|k| a[k][r]);
            let y: [f64; J] = std::array::from_fn(|k| b[k][r]);
            let (o, s) = f.row(&x, &y);
            for k in 0..O {
                out[k][r] = o[k];
            }
            st[r] = s.0;
        }
    }
}

/// Runs a row kernel with the best instruction set of this CPU (or scalar if `scalar`).
fn run<const I: usize, const J: usize, const O: usize, F>(rows: Rows<'_, I, J, O, F>, scalar: bool)
where
    F: RowKernel<I, J, O>,
{
    if scalar {
        rows.with_simd(pulp::Scalar::new());
    } else {
        Arch::new().dispatch(rows);
    }
}

/// Checks the shapes of a pose-input kernel's arguments and runs it.
fn run_on_poses<const O: usize, K: RowKernel<POSE_COLS, 0, O>>(
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    kernel: K,
    scalar: bool,
) -> Result<(), BatchError> {
    let n = status.len();
    let a = in_cols::<POSE_COLS>(poses, "poses", n)?;
    let out = out_cols::<O>(out, "out", n)?;
    run(Rows { a, b: [], out, st: status, f: kernel }, scalar);
    Ok(())
}

/// Whether the dispatched kernels run without vector instructions (for baselines in
/// benchmarks). Defaults to false: the best instruction set is used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dispatch {
    /// Force the scalar instruction set.
    pub scalar: bool,
}

/// The instruction set the dispatched kernels use on this CPU (`"x86-64-v4"`,
/// `"x86-64-v3"`, or `"scalar"`).
pub fn instruction_set() -> &'static str {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    match Arch::new() {
        Arch::V4(_) => "x86-64-v4 (AVX-512)",
        Arch::V3(_) => "x86-64-v3 (AVX2+FMA)",
        _ => "scalar",
    }
    #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
    "native"
}

/// Batch IK (model.md §4): `poses` n×7 → `out` n×6 (`l`, `φ`), `status` n.
///
/// ```
/// use faer::Mat;
/// use tlpm_core::{Geometry, Pose, batch};
/// let g = Geometry::default();
/// let mut poses = Mat::<f64>::zeros(2, 7);
/// poses[(0, 3)] = 1.0; // the home pose
/// poses[(1, 2)] = 50.0; poses[(1, 3)] = 1.0;
/// let mut out = Mat::<f64>::zeros(2, 6);
/// let mut status = [0u32; 2];
/// batch::ik(&g, poses.as_ref(), out.as_mut(), &mut status).unwrap();
/// let one = g.ik_array(&[0.0, 0.0, 50.0, 1.0, 0.0, 0.0, 0.0]);
/// assert_eq!(out[(1, 0)], one.inputs.l[0]);
/// assert_eq!(status, [0, one.status.0]);
/// ```
pub fn ik(g: &Geometry, poses: MatRef<'_, f64>, out: MatMut<'_, f64>, status: &mut [u32]) -> Result<(), BatchError> {
    ik_with(g, poses, out, status, Dispatch::default())
}

/// [`ik`] with an explicit [`Dispatch`].
pub fn ik_with(
    g: &Geometry,
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    d: Dispatch,
) -> Result<(), BatchError> {
    run_on_poses(poses, out, status, IkKernel(g, g.derived().sigma), d.scalar)
}

/// [`ik`] with other working modes `σ_i ∈ {+1, -1}` (φ still measured from the configured
/// modes' home angles).
pub fn ik_with_modes(
    g: &Geometry,
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    modes: [i8; 3],
) -> Result<(), BatchError> {
    let sigma = crate::limb::sigma_of(modes);
    run_on_poses(poses, out, status, IkKernel(g, sigma), false)
}

/// Batch position FK of one branch: `inputs` n×3 (`l`) or n×6 (only `l` is read) →
/// `out` n×3, `status` n (`no_assembly`, `position_singular`).
pub fn fk_position(
    g: &Geometry,
    inputs: MatRef<'_, f64>,
    up: bool,
    out: MatMut<'_, f64>,
    status: &mut [u32],
) -> Result<(), BatchError> {
    let n = status.len();
    let inputs = inputs.subcols(0, inputs.ncols().min(3));
    let a = in_cols::<3>(inputs, "inputs", n)?;
    let out = out_cols::<FK_POSITION_COLS>(out, "out", n)?;
    run(Rows { a, b: [], out, st: status, f: PositionKernel(g, up) }, false);
    Ok(())
}

/// Batch tracking FK: `inputs` n×6, `hints` n×7 → `out` n×7, `status` n.
pub fn fk_track(
    g: &Geometry,
    inputs: MatRef<'_, f64>,
    hints: MatRef<'_, f64>,
    params: &TrackParams,
    out: MatMut<'_, f64>,
    status: &mut [u32],
) -> Result<(), BatchError> {
    fk_track_with(g, inputs, hints, params, out, status, Dispatch::default())
}

/// [`fk_track`] with an explicit [`Dispatch`].
pub fn fk_track_with(
    g: &Geometry,
    inputs: MatRef<'_, f64>,
    hints: MatRef<'_, f64>,
    params: &TrackParams,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    d: Dispatch,
) -> Result<(), BatchError> {
    let n = status.len();
    let a = in_cols::<INPUT_COLS>(inputs, "inputs", n)?;
    let b = in_cols::<POSE_COLS>(hints, "hints", n)?;
    let out = out_cols::<POSE_COLS>(out, "out", n)?;
    run(Rows { a, b, out, st: status, f: TrackKernel(g, params) }, d.scalar);
    Ok(())
}

/// Batch all-solution FK: `inputs` n×6 → `out` (16n)×7 and `slot_status` 16n (see the
/// module docs for the slot layout), `status` n (the input's flags; `no_assembly` when it
/// has no solution). Returns the total number of solutions.
pub fn fk_all(
    g: &Geometry,
    inputs: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    slot_status: &mut [u32],
    status: &mut [u32],
) -> Result<usize, BatchError> {
    let n = status.len();
    let a = in_cols::<INPUT_COLS>(inputs, "inputs", n)?;
    let out = out_cols::<POSE_COLS>(out, "out", FK_SLOTS * n)?;
    shape("slot_status", slot_status.len(), 1, FK_SLOTS * n, 1)?;
    let mut rows = FkAllRows { g, a, out, slot_status, status, total: 0 };
    Arch::new().dispatch(&mut rows);
    Ok(rows.total)
}

/// The rows of [`fk_all`] inside a SIMD dispatch: per register of inputs and branch, the
/// whole pipeline in lanes (`orient::branch_lanes`), then per input the slots compacted, or
/// the fallback where a lane asks for it.
struct FkAllRows<'a> {
    g: &'a Geometry,
    a: [&'a [f64]; INPUT_COLS],
    out: [&'a mut [f64]; POSE_COLS],
    slot_status: &'a mut [u32],
    status: &'a mut [u32],
    total: usize,
}

/// Lane masks as 0/1 per lane.
#[inline(always)]
fn mask_flags<S: Simd>(m: LaneMask<S>) -> [bool; MAX_LANES] {
    let s = m.0;
    let mut tmp = [0.0f64; MAX_LANES];
    Lane(s, s.select_f64s(m.1, s.splat_f64s(1.0), s.splat_f64s(0.0))).to_lanes(&mut tmp);
    tmp.map(|v| v != 0.0)
}

impl FkAllRows<'_> {
    /// Writes `modes` into the eight slots of one branch from row `row0`, and marks the slots
    /// after them unused (NaN, `no_assembly`).
    #[inline(always)]
    fn write_slots(&mut self, row0: usize, modes: &[([f64; 7], Status)]) {
        for (slot, (pose, st)) in modes.iter().enumerate() {
            for k in 0..7 {
                self.out[k][row0 + slot] = pose[k];
            }
            self.slot_status[row0 + slot] = st.0;
        }
        self.fill_unused(row0, modes.len());
    }

    /// Marks the slots `c..8` of one branch from row `row0` unused (NaN, `no_assembly`).
    #[inline(always)]
    fn fill_unused(&mut self, row0: usize, c: usize) {
        for k in 0..7 {
            self.out[k][row0 + c..row0 + 8].fill(f64::NAN);
        }
        self.slot_status[row0 + c..row0 + 8].fill(Status::NO_ASSEMBLY.0);
    }
}

impl WithSimd for &mut FkAllRows<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let n = self.status.len();
        let w = Lane::<S>::WIDTH;
        let mut r0 = 0;
        while r0 < n {
            let m = w.min(n - r0);
            // Idle lanes of a ragged tail repeat the first row (discarded).
            let xs: [[f64; 6]; 16] =
                std::array::from_fn(|l| std::array::from_fn(|k| self.a[k][r0 + if l < m { l } else { 0 }]));
            let inp: [Lane<S>; 6] = std::array::from_fn(|k| {
                let col: [f64; 16] = std::array::from_fn(|l| xs[l][k]);
                Lane::load(simd, &col[..w])
            });
            let mut counts = [0usize; 16];
            for (half, up) in [(0usize, true), (1, false)] {
                if m == 1 {
                    // A lone row costs less on f64 than as a register of copies (same bits).
                    let mut buf = [([0.0; 7], Status::OK); 8];
                    let c = crate::orient::fk_branch_f64(self.g, &xs[0], up, &mut buf);
                    self.write_slots(FK_SLOTS * r0 + 8 * half, &buf[..c]);
                    counts[0] += c;
                    continue;
                }
                let t = inp[0].true_mask();
                let b = crate::orient::branch_lanes(self.g, &inp, if up { t } else { !t });
                // The register's slots taken out of the lanes: per lane a word of the slots that
                // hold a solution (bit s for slot s, summed as exact powers of two), and the
                // values, then written row by row.
                let zero = inp[0].k(0.0);
                let mut word = zero;
                for (slot, ok) in b.ok.iter().enumerate() {
                    word = word + Lane::select(*ok, inp[0].k(f64::from(1u32 << slot)), zero);
                }
                let mut words = [0.0f64; MAX_LANES];
                word.to_lanes(&mut words);
                let fb = mask_flags(b.fallback);
                // The slots that some lane uses.
                let used = words[..m].iter().fold(0u32, |a, &v| a | v as u32);
                let mut px = [[0.0f64; MAX_LANES]; 3];
                // (Slot 8 stands for an unused slot: NaN, no_assembly.)
                let mut qx = [[[f64::NAN; MAX_LANES]; 4]; 9];
                let mut stx = [[Status::NO_ASSEMBLY.0; MAX_LANES]; 9];
                if used != 0 {
                    for k in 0..3 {
                        b.p[k].to_lanes(&mut px[k]);
                    }
                    for slot in 0..8 {
                        if used >> slot & 1 != 0 {
                            for k in 0..4 {
                                b.q[slot][k].to_lanes(&mut qx[slot][k]);
                            }
                            b.st[slot].store(&mut stx[slot][..w]);
                        }
                    }
                }
                let mut buf = [([0.0; 7], Status::OK); 8];
                for l in 0..m {
                    let row0 = FK_SLOTS * (r0 + l) + 8 * half;
                    if fb[l] {
                        let c = crate::orient::fk_branch_scalar(self.g, &xs[l], up, &mut buf);
                        self.write_slots(row0, &buf[..c]);
                        counts[l] += c;
                        continue;
                    }
                    // The lane's solutions compacted, straight from the registers' slots: its
                    // slots in order, then slot 8 for the unused rows.
                    let mut bits = words[l] as u32;
                    let c = bits.count_ones() as usize;
                    let mut order = [8usize; 8];
                    for o in order.iter_mut().take(c) {
                        *o = bits.trailing_zeros() as usize;
                        bits &= bits - 1;
                    }
                    for k in 0..3 {
                        let col = &mut self.out[k][row0..row0 + 8];
                        for (j, v) in col.iter_mut().enumerate() {
                            *v = if j < c { px[k][l] } else { f64::NAN };
                        }
                    }
                    for k in 0..4 {
                        let col = &mut self.out[3 + k][row0..row0 + 8];
                        for (v, &slot) in col.iter_mut().zip(&order) {
                            *v = qx[slot][k][l];
                        }
                    }
                    for (s, &slot) in self.slot_status[row0..row0 + 8].iter_mut().zip(&order) {
                        *s = stx[slot][l];
                    }
                    counts[l] += c;
                }
            }
            for l in 0..m {
                let x = &xs[l];
                let mut st = crate::fk::input_limit_flags(self.g, x);
                st.set_if(!x.iter().all(|v| v.is_finite()), Status::INVALID_INPUT);
                st.set_if(counts[l] == 0, Status::NO_ASSEMBLY);
                // An unsure mode (a root that could not be certified) marks its input too.
                let slots = &self.slot_status[FK_SLOTS * (r0 + l)..FK_SLOTS * (r0 + l + 1)];
                st.set_if(slots.iter().any(|&s| s & Status::NOT_CONVERGED.0 != 0), Status::NOT_CONVERGED);
                self.status[r0 + l] = st.0;
                self.total += counts[l];
            }
            r0 += m;
        }
    }
}

/// Batch Jacobian: `poses` n×7 → `out` n×41 (`J` row-major, then `det_jdir, det_d, det_b,
/// cond_jdir, cond_orient`), `status` n.
pub fn jacobian(
    g: &Geometry,
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
) -> Result<(), BatchError> {
    jacobian_with(g, poses, out, status, Dispatch::default())
}

/// [`jacobian`] with an explicit [`Dispatch`].
pub fn jacobian_with(
    g: &Geometry,
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    d: Dispatch,
) -> Result<(), BatchError> {
    run_on_poses(poses, out, status, JacobianKernel(g), d.scalar)
}

/// Batch interference check: `poses` n×7 → `out` n×17, `status` n.
pub fn check(g: &Geometry, poses: MatRef<'_, f64>, out: MatMut<'_, f64>, status: &mut [u32]) -> Result<(), BatchError> {
    check_with(g, poses, out, status, Dispatch::default())
}

/// [`check`] with an explicit [`Dispatch`].
pub fn check_with(
    g: &Geometry,
    poses: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    status: &mut [u32],
    d: Dispatch,
) -> Result<(), BatchError> {
    run_on_poses(poses, out, status, CheckKernel(g), d.scalar)
}

struct IkKernel<'a>(&'a Geometry, [f64; 3]);
impl RowKernel<POSE_COLS, 0, IK_COLS> for IkKernel<'_> {
    #[inline(always)]
    fn row(&self, x: &[f64; 7], _: &[f64; 0]) -> ([f64; IK_COLS], Status) {
        let r = crate::ik::ik_raw(self.0, x, self.1);
        ([r.l[0], r.l[1], r.l[2], r.phi[0], r.phi[1], r.phi[2]], r.status)
    }
    #[inline(always)]
    fn row_simd<S: Simd>(&self, _: S, x: &[Lane<S>; 7], _: &[Lane<S>; 0]) -> ([Lane<S>; IK_COLS], LaneBits<S>) {
        let (l, phi, st) = crate::ik::ik_lanes(self.0, x, self.1);
        ([l[0], l[1], l[2], phi[0], phi[1], phi[2]], st)
    }
}

struct PositionKernel<'a>(&'a Geometry, bool);
impl RowKernel<3, 0, FK_POSITION_COLS> for PositionKernel<'_> {
    #[inline(always)]
    fn row(&self, x: &[f64; 3], _: &[f64; 0]) -> ([f64; 3], Status) {
        let (p, st) = position_raw(self.0.derived(), *x, self.1);
        (p, st)
    }
    #[inline(always)]
    fn row_simd<S: Simd>(&self, _: S, x: &[Lane<S>; 3], _: &[Lane<S>; 0]) -> ([Lane<S>; 3], LaneBits<S>) {
        let t = x[0].true_mask();
        let up = if self.1 { t } else { !t };
        crate::fk::position_lanes(self.0.derived(), *x, up)
    }
}

struct TrackKernel<'a>(&'a Geometry, &'a TrackParams);
impl RowKernel<INPUT_COLS, POSE_COLS, POSE_COLS> for TrackKernel<'_> {
    #[inline(always)]
    fn row(&self, x: &[f64; 6], h: &[f64; 7]) -> ([f64; 7], Status) {
        let r = track_raw(self.0, x, h, self.1);
        (r.pose, r.status)
    }
    #[inline(always)]
    fn row_simd<S: Simd>(&self, _: S, x: &[Lane<S>; 6], h: &[Lane<S>; 7]) -> ([Lane<S>; 7], LaneBits<S>) {
        crate::fk::track_lanes(self.0, x, h, self.1)
    }
}

struct JacobianKernel<'a>(&'a Geometry);
impl JacobianKernel<'_> {
    #[inline(always)]
    fn pack<T: Real>(&self, x: &[T; 7]) -> ([T; JACOBIAN_COLS], T::Bits) {
        let r = jacobian_lanes::<T, false>(self.0, x, self.0.derived().sigma);
        let mut o = [r.det_jdir; JACOBIAN_COLS];
        o[..36].copy_from_slice(&r.j);
        o[37] = r.det_d;
        o[38] = r.det_b;
        o[39] = r.cond_jdir;
        o[40] = r.cond_orient;
        (o, r.status)
    }
}
impl RowKernel<POSE_COLS, 0, JACOBIAN_COLS> for JacobianKernel<'_> {
    #[inline(always)]
    fn row(&self, x: &[f64; 7], _: &[f64; 0]) -> ([f64; JACOBIAN_COLS], Status) {
        let (o, st) = self.pack(x);
        (o, Status(st))
    }
    #[inline(always)]
    fn row_simd<S: Simd>(&self, _: S, x: &[Lane<S>; 7], _: &[Lane<S>; 0]) -> ([Lane<S>; JACOBIAN_COLS], LaneBits<S>) {
        self.pack(x)
    }
}

struct CheckKernel<'a>(&'a Geometry);
impl CheckKernel<'_> {
    #[inline(always)]
    fn pack<T: Real>(&self, x: &[T; 7]) -> ([T; CHECK_COLS], T::Bits) {
        let (v, angle_ok, distance_ok, st) = check_lanes(self.0, x, self.0.derived().sigma);
        let (one, zero) = (x[0].k(1.0), x[0].k(0.0));
        let mut o = [zero; CHECK_COLS];
        for k in 0..15 {
            o[k] = v[k / 3][k % 3];
        }
        o[15] = T::select(angle_ok, one, zero);
        o[16] = T::select(distance_ok, one, zero);
        (o, st)
    }
}
impl RowKernel<POSE_COLS, 0, CHECK_COLS> for CheckKernel<'_> {
    #[inline(always)]
    fn row(&self, x: &[f64; 7], _: &[f64; 0]) -> ([f64; CHECK_COLS], Status) {
        let (o, st) = self.pack(x);
        (o, Status(st))
    }
    #[inline(always)]
    fn row_simd<S: Simd>(&self, _: S, x: &[Lane<S>; 7], _: &[Lane<S>; 0]) -> ([Lane<S>; CHECK_COLS], LaneBits<S>) {
        self.pack(x)
    }
}
