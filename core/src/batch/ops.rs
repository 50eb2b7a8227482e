//! The operations of the service, named once: each [`Kernel`] states its input and output
//! columns and runs the batch kernel over flat structure-of-arrays buffers in the response
//! layout that the server writes into shared memory, the client library hands back, the
//! workspace analysis reads and the command line prints (`docs/protocol.md` lists the same
//! columns).
//!
//! The layout of `n` rows is column after column (`n` values each), the status of each row
//! last as an `f64` holding the [`Status`](crate::Status) bits:
//!
//! | kernel | input columns | output |
//! |---|---|---|
//! | [`Kernel::Ik`] | pose (7) | `l1..3, phi1..3`, status (7) |
//! | [`Kernel::FkAll`] | inputs (6) | 16 slots per row × (pose, slot status) (8), then the row status |
//! | [`Kernel::FkTrack`] | inputs (6), hint pose (7) | pose, status (8) |
//! | [`Kernel::Jacobian`] | pose (7) | `J` row-major, `det_jdir, det_d, det_b, cond_jdir, cond_orient`, status (42) |
//! | [`Kernel::Check`] | pose (7) | `θ1 ×3, θ2 ×3, Dz ×3, Ds ×3, Dzs ×3, angle_ok, distance_ok`, status (18) |
//!
//! Adding an operation starts here: a variant, its columns in [`Kernel::input_blocks`] and
//! [`Kernel::output_blocks`], and its kernel call in [`Kernel::run`] (see `docs/adding-an-op.md`).
//!
//! ```
//! use tlpm_core::ops::{Kernel, Scratch};
//! use tlpm_core::Geometry;
//! let g = Geometry::default();
//! let home = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
//! let mut out = vec![0.0; Kernel::Ik.output_len(1)];
//! Kernel::Ik.run(&g, 1, &home, &mut out, &mut Scratch::default());
//! assert!(out[..6].iter().all(|v| v.abs() < 1e-9)); // the home inputs
//! assert_eq!(out[6], 0.0); // status ok
//! ```

pub mod view;

use crate::batch::{self, CHECK_COLS, FK_SLOTS, IK_COLS, INPUT_COLS, JACOBIAN_COLS, POSE_COLS};
use crate::fk::TrackParams;
use crate::frame::map_pose_columns;
use crate::geometry::Geometry;
use faer::{MatMut, MatRef};

/// A block of SoA columns: `rows` rows per request row, `cols` columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Block {
    /// Rows per request row (16 for the slots of all-solution FK, else 1).
    pub rows: usize,
    /// Columns.
    pub cols: usize,
}

/// What a caller may choose for one call beyond its rows, on every road (in process, through
/// the server and the gateway, from C and Python): today the working modes of IK. The default
/// asks for nothing (the geometry's configured behaviour). A value is valid by construction:
/// [`Options::with_modes`] and [`Options::from_bits`] check what they are given.
///
/// ```
/// use tlpm_core::ops::{Kernel, Options};
/// let o = Options::with_modes([1, -1, 1]).unwrap();
/// assert_eq!(Options::from_bits(o.to_bits()), Ok(o));
/// assert!(Options::with_modes([1, 2, 1]).is_err());
/// assert!(Kernel::Ik.accepts(&o) && !Kernel::Jacobian.accepts(&o));
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Options {
    modes: Option<[i8; 3]>,
}

/// Why [`Options`] could not be made, or do not fit a kernel.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OptionsError {
    /// A working mode other than +1 or −1.
    #[error("each working mode must be 1 or -1, found {0:?}")]
    BadModes([i8; 3]),
    /// Bits that no option uses (a newer client, or a corrupted request).
    #[error("unknown option bits {0:#x}")]
    UnknownBits(u32),
    /// The option is not one of the kernel's (working modes are IK's only).
    #[error("{kernel} takes no option `{option}`")]
    NotForKernel {
        /// The kernel's name.
        kernel: &'static str,
        /// The option's name.
        option: &'static str,
    },
}

impl Options {
    /// No option: every kernel as the geometry configures it.
    pub const NONE: Options = Options { modes: None };

    /// IK in the working modes `σ_i = modes[i]` (each +1 or −1) instead of the geometry's; φ is
    /// still measured from the configured modes' home angles.
    pub fn with_modes(modes: [i8; 3]) -> Result<Options, OptionsError> {
        if modes.iter().any(|m| m.abs() != 1) {
            return Err(OptionsError::BadModes(modes));
        }
        Ok(Options { modes: Some(modes) })
    }

    /// Every valid option set: none, and each of the eight working-mode choices (for tests
    /// that run every op with every option).
    pub fn each() -> impl Iterator<Item = Options> {
        std::iter::once(Options::NONE).chain((0..8).map(|b| Options::from_bits(1 | b << 1).expect("valid bits")))
    }

    /// The working modes asked for, if any.
    pub fn modes(&self) -> Option<[i8; 3]> {
        self.modes
    }

    /// Whether nothing is asked for.
    pub fn is_none(&self) -> bool {
        self.modes.is_none()
    }

    /// The wire form (the request header's `options` word, `docs/protocol.md`): bit 0 set when
    /// working modes are given, bit `1 + i` set when limb `i`'s mode is −1; the other bits 0.
    pub fn to_bits(&self) -> u32 {
        match self.modes {
            None => 0,
            Some(m) => (0..3).fold(1, |b, i| if m[i] < 0 { b | 1 << (1 + i) } else { b }),
        }
    }

    /// The options of a wire word ([`Options::to_bits`]); a bit that no option uses is an error.
    pub fn from_bits(bits: u32) -> Result<Options, OptionsError> {
        if bits & !0xf != 0 || (bits & 1 == 0 && bits != 0) {
            return Err(OptionsError::UnknownBits(bits));
        }
        if bits == 0 {
            return Ok(Options::NONE);
        }
        Ok(Options { modes: Some(std::array::from_fn(|i| if bits & 1 << (1 + i) != 0 { -1 } else { 1 })) })
    }
}

/// One batch operation of the model in the service layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Inverse kinematics (model.md §4).
    Ik,
    /// Every assembly mode (§5).
    FkAll,
    /// Tracking forward kinematics from a hint pose (§5).
    FkTrack,
    /// Jacobians, determinants, condition numbers (§6).
    Jacobian,
    /// Joint angles and link distances (§7).
    Check,
}

impl Kernel {
    /// Every kernel.
    pub const ALL: [Kernel; 5] = [Kernel::Ik, Kernel::FkAll, Kernel::FkTrack, Kernel::Jacobian, Kernel::Check];

    /// A short name (`ik`, `fk_all`, `fk_track`, `jacobian`, `check`).
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Ik => "ik",
            Kernel::FkAll => "fk_all",
            Kernel::FkTrack => "fk_track",
            Kernel::Jacobian => "jacobian",
            Kernel::Check => "check",
        }
    }

    /// The input blocks, in order.
    pub fn input_blocks(self) -> &'static [Block] {
        match self {
            Kernel::Ik | Kernel::Jacobian | Kernel::Check => &[Block { rows: 1, cols: POSE_COLS }],
            Kernel::FkAll => &[Block { rows: 1, cols: INPUT_COLS }],
            Kernel::FkTrack => &[Block { rows: 1, cols: INPUT_COLS + POSE_COLS }],
        }
    }

    /// The output blocks, in order (the statuses included).
    pub fn output_blocks(self) -> &'static [Block] {
        match self {
            Kernel::Ik => &[Block { rows: 1, cols: IK_COLS + 1 }],
            Kernel::FkAll => &[Block { rows: FK_SLOTS, cols: POSE_COLS + 1 }, Block { rows: 1, cols: 1 }],
            Kernel::FkTrack => &[Block { rows: 1, cols: POSE_COLS + 1 }],
            Kernel::Jacobian => &[Block { rows: 1, cols: JACOBIAN_COLS + 1 }],
            Kernel::Check => &[Block { rows: 1, cols: CHECK_COLS + 1 }],
        }
    }

    /// Whether `opts` are options of this kernel (working modes are IK's only).
    pub fn accepts(self, opts: &Options) -> bool {
        self.check(opts).is_ok()
    }

    /// [`Kernel::accepts`], with the reason.
    pub fn check(self, opts: &Options) -> Result<(), OptionsError> {
        match (self, opts.modes) {
            (Kernel::Ik, _) | (_, None) => Ok(()),
            (k, Some(_)) => Err(OptionsError::NotForKernel { kernel: k.name(), option: "modes" }),
        }
    }

    /// Input values per row.
    pub fn input_cols(self) -> usize {
        values_per_row(self.input_blocks())
    }

    /// Output values per row.
    pub fn output_per_row(self) -> usize {
        values_per_row(self.output_blocks())
    }

    /// Output length for `n` rows.
    pub fn output_len(self, n: usize) -> usize {
        self.output_per_row() * n
    }

    /// Rows below which [`Kernel::run_split`] keeps a batch on one thread: about 150 µs of
    /// kernel work per half. A hand-off to a sleeping thread costs tens of µs on a VM (30–40
    /// µs on the 2-core VM without guest halt polling; `cargo bench --bench wake` in the
    /// repository measures it), and a waiting client may hold the other core: measured on the
    /// 2-core VM, splitting 4096 IK
    /// rows (≈90 µs) made the service time worse (105 → 157 µs), splitting 65 536 rows made it
    /// better (2.3 → 1.7 ms).
    pub fn min_split_rows(self) -> usize {
        match self {
            Kernel::Ik => 6144,
            Kernel::FkTrack => 2048,
            Kernel::Jacobian | Kernel::Check => 1024,
            Kernel::FkAll => 40,
        }
    }

    /// A rough service time per row on one core (ns), for a caller deciding how long to poll.
    pub fn ns_per_row(self) -> u64 {
        match self {
            Kernel::Ik => 30,
            Kernel::FkTrack => 100,
            Kernel::Check => 120,
            Kernel::Jacobian => 150,
            Kernel::FkAll => 4_000,
        }
    }

    /// Runs `n` rows of `input` (`n × input_cols()` SoA values) into `out`
    /// (`output_len(n)` values) on this thread.
    ///
    /// # Panics
    /// If `input` or `out` has another length.
    pub fn run(self, g: &Geometry, n: usize, input: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        self.run_split_with(g, &Options::NONE, n, input, out, scratch, usize::MAX, &Serial);
    }

    /// [`Kernel::run`], with batches above [`Kernel::min_split_rows`] halved by rows with
    /// `rayon::join` on the current rayon pool (when it has more than one thread). Each row is
    /// computed by the same kernel code whichever half it falls in, so the result equals
    /// [`Kernel::run`] bit for bit.
    pub fn run_split(
        self,
        g: &Geometry,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
        scratch: &mut Scratch,
    ) {
        let split = if rayon::current_num_threads() > 1 { self.min_split_rows() } else { usize::MAX };
        self.run_split_with(g, opts, n, input, out, scratch, split, &RayonJoin);
    }

    /// [`Kernel::run`], with batches of at least `2 * min_rows` rows halved by rows (again and
    /// again while the halves are that large) and each pair of halves run by `join`: the
    /// caller's threads instead of rayon's (the server keeps its own, warm between batches).
    /// Equals [`Kernel::run`] bit for bit, as [`Kernel::run_split`] does.
    #[allow(clippy::too_many_arguments)]
    pub fn run_split_with(
        self,
        g: &Geometry,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
        scratch: &mut Scratch,
        min_rows: usize,
        join: &dyn Join,
    ) {
        self.run_rows_with(g, opts, n, 0..n, input, out, scratch, min_rows, join);
    }

    /// [`Kernel::run_split_with`] on the rows `rows` of an `n`-row batch only: writes those rows
    /// of every output column (and their statuses) and leaves the others as they are. Running
    /// every row of a batch so, range after range, equals [`Kernel::run`] bit for bit when each
    /// range starts at a multiple of 8 rows (the widest SIMD lanes stay aligned as in one run).
    /// The server answers a large batch so, a range at a time, and serves small requests
    /// between the ranges.
    ///
    /// This is the one road of every call, whoever makes it: the frames are applied here, and
    /// the options (`opts`) are honoured here, so no caller reaches a kernel around them.
    ///
    /// # Panics
    /// If `input` or `out` has another length than `n` rows need, `rows` is not within `n`, or
    /// `opts` are not this kernel's ([`Kernel::check`]).
    #[allow(clippy::too_many_arguments)]
    pub fn run_rows_with(
        self,
        g: &Geometry,
        opts: &Options,
        n: usize,
        rows: std::ops::Range<usize>,
        input: &[f64],
        out: &mut [f64],
        scratch: &mut Scratch,
        min_rows: usize,
        join: &dyn Join,
    ) {
        // (At least one row per half: a zero would halve single rows forever.)
        let split = min_rows.max(1);
        assert_eq!(input.len(), n * self.input_cols(), "{} input length", self.name());
        assert_eq!(out.len(), self.output_len(n), "{} output length", self.name());
        assert!(rows.start <= rows.end && rows.end <= n, "{} rows {rows:?} of {n}", self.name());
        if let Err(e) = self.check(opts) {
            panic!("{e}");
        }
        let frames = g.frames();
        if !frames.is_identity() {
            // World TCP poses in, platform poses in the base frame to the kernel; the kernel's
            // poses and Jacobians back to the world TCP (the frame module's per-row code, so
            // that a row's bits do not depend on the batch it came in).
            let mut moved = std::mem::take(&mut scratch.frame_input);
            moved.resize(input.len(), 0.0);
            self.poses_to_platform(g, n, rows.clone(), input, &mut moved);
            self.run_base_frame(g, opts, n, rows.clone(), &moved, out, scratch, split, join);
            self.results_to_world(g, n, rows, &moved, out);
            scratch.frame_input = moved;
            return;
        }
        self.run_base_frame(g, opts, n, rows, input, out, scratch, split, join);
    }

    /// Rows `rows` of `input` into the same rows of `moved` (of the same length), their pose
    /// columns turned from TCP poses in the world frame into platform poses in the base frame.
    fn poses_to_platform(self, g: &Geometry, n: usize, rows: std::ops::Range<usize>, input: &[f64], moved: &mut [f64]) {
        for c in 0..self.input_cols() {
            moved[c * n + rows.start..c * n + rows.end].copy_from_slice(&input[c * n + rows.start..c * n + rows.end]);
        }
        let first = match self {
            Kernel::Ik | Kernel::Jacobian | Kernel::Check => 0,
            Kernel::FkTrack => INPUT_COLS,
            Kernel::FkAll => return,
        };
        let f = g.frames();
        map_pose_columns(&mut moved[first * n..(first + POSE_COLS) * n], n, rows, |w| f.platform_from_world(w));
    }

    /// The outputs of rows `rows` (poses, Jacobians) turned from the base frame's platform to
    /// the world frame's TCP; `input` holds the platform poses the kernel computed with.
    fn results_to_world(self, g: &Geometry, n: usize, rows: std::ops::Range<usize>, input: &[f64], out: &mut [f64]) {
        let f = g.frames();
        let poses_to_world = |cols: &mut [f64], len: usize, rows: std::ops::Range<usize>| {
            map_pose_columns(cols, len, rows, |p| f.world_from_platform(p));
        };
        match self {
            Kernel::Ik | Kernel::Check => {}
            Kernel::FkTrack => poses_to_world(&mut out[..POSE_COLS * n], n, rows),
            Kernel::FkAll => {
                let slots = FK_SLOTS * n;
                poses_to_world(&mut out[..POSE_COLS * slots], slots, FK_SLOTS * rows.start..FK_SLOTS * rows.end);
            }
            Kernel::Jacobian => {
                for r in rows {
                    let p: [f64; POSE_COLS] = std::array::from_fn(|c| input[c * n + r]);
                    let mut j: [f64; 36] = std::array::from_fn(|c| out[c * n + r]);
                    f.jacobian_to_world(&p, &mut j);
                    for (c, v) in j.into_iter().enumerate() {
                        out[c * n + r] = v;
                    }
                }
            }
        }
    }

    /// [`Kernel::run_rows_with`] in the base frame: the kernels themselves.
    #[allow(clippy::too_many_arguments)]
    fn run_base_frame(
        self,
        g: &Geometry,
        opts: &Options,
        n: usize,
        rows: std::ops::Range<usize>,
        input: &[f64],
        out: &mut [f64],
        scratch: &mut Scratch,
        split: usize,
        join: &dyn Join,
    ) {
        let (r0, m) = (rows.start, rows.end - rows.start);
        scratch.status.resize(n, 0);
        let st = &mut scratch.status[rows.clone()];
        let shapes = "shapes follow from the kernel's blocks";
        match self {
            Kernel::Ik | Kernel::Jacobian | Kernel::Check => {
                let k = self.output_per_row() - 1;
                let (cols, status) = out.split_at_mut(k * n);
                let pm = MatRef::from_column_major_slice(input, n, POSE_COLS).subrows(r0, m);
                let om = MatMut::from_column_major_slice_mut(cols, n, k).subrows_mut(r0, m);
                split_rows(pm, None, om, 1, st, None, split, join, &|x, _, o, _, s| {
                    match (self, opts.modes) {
                        (Kernel::Ik, None) => batch::ik(g, x, o, s),
                        (Kernel::Ik, Some(m)) => batch::ik_with_modes(g, x, o, s, m),
                        (Kernel::Jacobian, _) => batch::jacobian(g, x, o, s),
                        _ => batch::check(g, x, o, s),
                    }
                    .expect(shapes);
                });
                statuses_to_f64(st, &mut status[rows]);
            }
            Kernel::FkTrack => {
                let (cols, status) = out.split_at_mut(POSE_COLS * n);
                let (inp, hints) = input.split_at(INPUT_COLS * n);
                let xm = MatRef::from_column_major_slice(inp, n, INPUT_COLS).subrows(r0, m);
                let hm = MatRef::from_column_major_slice(hints, n, POSE_COLS).subrows(r0, m);
                let om = MatMut::from_column_major_slice_mut(cols, n, POSE_COLS).subrows_mut(r0, m);
                split_rows(xm, Some(hm), om, 1, st, None, split, join, &|x, h, o, _, s| {
                    let h = h.expect("tracking FK has hints");
                    batch::fk_track(g, x, h, &TrackParams::default(), o, s).expect(shapes);
                });
                statuses_to_f64(st, &mut status[rows]);
            }
            Kernel::FkAll => {
                let slots = FK_SLOTS * n;
                let slot_rows = FK_SLOTS * r0..FK_SLOTS * rows.end;
                scratch.slot_status.resize(slots, 0);
                let (poses, rest) = out.split_at_mut(POSE_COLS * slots);
                let (slot_out, status) = rest.split_at_mut(slots);
                let xm = MatRef::from_column_major_slice(input, n, INPUT_COLS).subrows(r0, m);
                let om = MatMut::from_column_major_slice_mut(poses, slots, POSE_COLS)
                    .subrows_mut(FK_SLOTS * r0, FK_SLOTS * m);
                let slot_st = Some(&mut scratch.slot_status[slot_rows.clone()]);
                split_rows(xm, None, om, FK_SLOTS, st, slot_st, split, join, &|x, _, o, ss, s| {
                    batch::fk_all(g, x, o, ss.expect("slot statuses"), s).expect(shapes);
                });
                statuses_to_f64(&scratch.slot_status[slot_rows.clone()], &mut slot_out[slot_rows]);
                statuses_to_f64(&scratch.status[rows.clone()], &mut status[rows]);
            }
        }
    }
}

fn values_per_row(blocks: &[Block]) -> usize {
    blocks.iter().map(|b| b.rows * b.cols).sum()
}

/// Status buffers reused across calls (no allocation per call once warmed up).
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    status: Vec<u32>,
    slot_status: Vec<u32>,
    /// The input with its poses in the base frame, when the geometry has frames.
    frame_input: Vec<f64>,
}

/// Writes status words as the `f64` values of the response layout.
pub fn statuses_to_f64(st: &[u32], out: &mut [f64]) {
    for (o, s) in out.iter_mut().zip(st) {
        *o = *s as f64;
    }
}

/// Rows `r0..r1` of the SoA `blocks` of an `n`-row buffer `full`, appended to `out` as a
/// compact `(r1 - r0)`-row buffer of the same layout.
pub fn gather_rows(full: &[f64], n: usize, r0: usize, r1: usize, blocks: &[Block], out: &mut Vec<f64>) {
    let start = out.len();
    out.resize(start + values_per_row(blocks) * (r1 - r0), 0.0);
    gather_rows_into(full, n, r0, r1, blocks, &mut out[start..]);
}

/// [`gather_rows`] into `out`, which holds exactly the `(r1 - r0)`-row buffer (a loaned
/// request, say).
///
/// # Panics
/// If `out` has another length.
pub fn gather_rows_into(full: &[f64], n: usize, r0: usize, r1: usize, blocks: &[Block], out: &mut [f64]) {
    let m = r1 - r0;
    assert_eq!(out.len(), values_per_row(blocks) * m, "gathered rows' length");
    let (mut base, mut obase) = (0, 0);
    for b in blocks {
        for c in 0..b.cols {
            let col = base + c * b.rows * n;
            out[obase + c * b.rows * m..obase + (c + 1) * b.rows * m]
                .copy_from_slice(&full[col + b.rows * r0..col + b.rows * r1]);
        }
        base += b.cols * b.rows * n;
        obase += b.cols * b.rows * m;
    }
}

/// The inverse of [`gather_rows`]: writes a compact `(r1 - r0)`-row `chunk` into rows
/// `r0..r1` of the `n`-row buffer `full`.
pub fn scatter_rows(chunk: &[f64], full: &mut [f64], n: usize, r0: usize, r1: usize, blocks: &[Block]) {
    let m = r1 - r0;
    let (mut base, mut cbase) = (0, 0);
    for b in blocks {
        for c in 0..b.cols {
            let col = base + c * b.rows * n;
            full[col + b.rows * r0..col + b.rows * r1]
                .copy_from_slice(&chunk[cbase + c * b.rows * m..cbase + (c + 1) * b.rows * m]);
        }
        base += b.cols * b.rows * n;
        cbase += b.cols * b.rows * m;
    }
}

/// The kernel call on one row range: input rows, hint rows, output rows (`per_row` output rows
/// per input row), per-output-row statuses, per-input-row statuses.
type RangeKernel<'k> =
    dyn Fn(MatRef<'_, f64>, Option<MatRef<'_, f64>>, MatMut<'_, f64>, Option<&mut [u32]>, &mut [u32]) + Sync + 'k;

/// Halves the row range until it is below `min_rows`, running the halves with `join`.
#[allow(clippy::too_many_arguments)]
fn split_rows(
    x: MatRef<'_, f64>,
    h: Option<MatRef<'_, f64>>,
    out: MatMut<'_, f64>,
    per_row: usize,
    st: &mut [u32],
    out_st: Option<&mut [u32]>,
    min_rows: usize,
    join: &dyn Join,
    kernel: &RangeKernel<'_>,
) {
    let n = st.len();
    if n / 2 < min_rows {
        kernel(x, h, out, out_st, st);
        return;
    }
    // A multiple of 8 rows: every SIMD width's lanes stay full in the first half.
    let mid = (n / 2 + 7) & !7;
    let (x1, x2) = (x.subrows(0, mid), x.subrows(mid, n - mid));
    let (h1, h2) = (h.map(|h| h.subrows(0, mid)), h.map(|h| h.subrows(mid, n - mid)));
    let (o1, o2) = out.split_at_row_mut(mid * per_row);
    let (s1, s2) = st.split_at_mut(mid);
    let (os1, os2) = match out_st {
        Some(os) => {
            let (a, b) = os.split_at_mut(mid * per_row);
            (Some(a), Some(b))
        }
        None => (None, None),
    };
    let mut first = Some((x1, h1, o1, s1, os1));
    let mut second = Some((x2, h2, o2, s2, os2));
    join.join(
        &mut || {
            if let Some((x, h, o, s, os)) = first.take() {
                split_rows(x, h, o, per_row, s, os, min_rows, join, kernel);
            }
        },
        &mut || {
            if let Some((x, h, o, s, os)) = second.take() {
                split_rows(x, h, o, per_row, s, os, min_rows, join, kernel);
            }
        },
    );
}

/// How a split batch's two halves are run: both calls must have returned when `join` returns
/// (each exactly once), on whatever threads. [`Kernel::run_split_with`] takes one.
pub trait Join: Sync {
    /// Runs `a` and `b`, possibly at the same time, and returns when both are done.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send));
}

/// [`Join`] on the calling thread: `a`, then `b`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Join for Serial {
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        a();
        b();
    }
}

/// [`Join`] by `rayon::join` on the current rayon pool.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayonJoin;

impl Join for RayonJoin {
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        rayon::join(a, b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{pose_columns, sample_poses};

    /// The column counts agree with the batch kernels' constants.
    #[test]
    fn kernels_state_their_columns() {
        let per_row: Vec<(usize, usize)> = Kernel::ALL.iter().map(|k| (k.input_cols(), k.output_per_row())).collect();
        assert_eq!(per_row, [(7, 7), (6, 129), (13, 8), (7, 42), (7, 18)]);
    }

    /// Gathering rows and scattering them back restores the buffer, for the two-block layout.
    #[test]
    fn gather_then_scatter_is_the_identity() {
        let k = Kernel::FkAll;
        let n = 5;
        let full: Vec<f64> = (0..k.output_len(n)).map(|i| i as f64).collect();
        let mut back = vec![f64::NAN; full.len()];
        for (r0, r1) in [(0, 2), (2, 5)] {
            let mut chunk = Vec::new();
            gather_rows(&full, n, r0, r1, k.output_blocks(), &mut chunk);
            assert_eq!(chunk.len(), k.output_len(r1 - r0));
            let mut into = vec![f64::NAN; chunk.len()];
            gather_rows_into(&full, n, r0, r1, k.output_blocks(), &mut into);
            assert_eq!(into, chunk);
            scatter_rows(&chunk, &mut back, n, r0, r1, k.output_blocks());
        }
        assert_eq!(back, full);
    }

    /// Every kernel writes every value of its output, whatever was there before: the server
    /// answers into shared memory that is not cleared first (it holds an earlier response), so
    /// a value left unwritten would leak another caller's answer. Each kernel runs twice on
    /// the same rows (valid poses, rows with NaN, rows out of reach, non-unit quaternions,
    /// rotary inputs off their limits), into a buffer of zeros and into one of a NaN sentinel
    /// that no kernel computes; the two results must agree bit for bit, on one thread and
    /// split over two.
    #[test]
    fn kernels_write_every_output_value() {
        let g = Geometry::default();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let sentinel = f64::from_bits(0x7ff8_dead_beef_0001);
        for n in [1, 7, 9, 64, 2_051, 13_001] {
            let mut poses = pose_columns(&sample_poses(n, 23, 150.0, 0.4));
            // Bad rows: a NaN coordinate, a pose far out of reach, a quaternion of length 2.
            for (r, (col, v)) in [(0, f64::NAN), (2, 5_000.0), (3, 2.0)].into_iter().enumerate() {
                if 3 * r + 1 < n {
                    poses[col * n + 3 * r + 1] = v;
                }
            }
            let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
            Kernel::Ik.run(&g, n, &poses, &mut ik, &mut Scratch::default());
            let mut rotary = ik[..6 * n].to_vec();
            // Rotary inputs: the IK's (with its failed rows' NaNs), one far off the limits.
            if n > 4 {
                rotary[3 * n + 4] = 3.0;
            }
            for k in Kernel::ALL {
                let input: Vec<f64> = match k {
                    Kernel::Ik | Kernel::Jacobian | Kernel::Check => poses.clone(),
                    Kernel::FkAll => rotary.clone(),
                    Kernel::FkTrack => rotary.iter().chain(&poses).copied().collect(),
                };
                if k == Kernel::FkAll && n > 2_051 {
                    continue;
                }
                let run = |fill: f64, split: bool| {
                    let mut out = vec![fill; k.output_len(n)];
                    if split {
                        two.install(|| k.run_split(&g, &Options::NONE, n, &input, &mut out, &mut Scratch::default()));
                    } else {
                        k.run(&g, n, &input, &mut out, &mut Scratch::default());
                    }
                    out
                };
                for split in [false, true] {
                    let (a, b) = (run(0.0, split), run(sentinel, split));
                    let unwritten = a.iter().zip(&b).position(|(x, y)| x.to_bits() != y.to_bits());
                    assert_eq!(unwritten, None, "{k:?}, n = {n}, split {split}: a value is left unwritten");
                    assert!(!b.iter().any(|v| v.to_bits() == sentinel.to_bits()), "{k:?}: sentinel kept");
                }
            }
        }
    }

    /// A batch split over two threads gives the same bits as on one thread, for every kernel
    /// (sizes above each kernel's split threshold, odd so that the halves are uneven).
    #[test]
    fn split_batches_equal_the_single_thread_result() {
        let g = Geometry::default();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for (k, n) in [
            (Kernel::Ik, 13_001),
            (Kernel::Jacobian, 2_051),
            (Kernel::Check, 2_051),
            (Kernel::FkTrack, 4_099),
            (Kernel::FkAll, 83),
        ] {
            assert!(n / 2 >= k.min_split_rows(), "{k:?} would not split");
            let poses = pose_columns(&sample_poses(n, 5, 120.0, 0.3));
            let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
            Kernel::Ik.run(&g, n, &poses, &mut ik, &mut Scratch::default());
            let input: Vec<f64> = match k {
                Kernel::Ik | Kernel::Jacobian | Kernel::Check => poses.clone(),
                Kernel::FkAll => ik[..6 * n].to_vec(),
                Kernel::FkTrack => ik[..6 * n].iter().chain(&poses).copied().collect(),
            };
            let run = |pool: &rayon::ThreadPool| {
                let mut out = vec![0.0; k.output_len(n)];
                pool.install(|| k.run_split(&g, &Options::NONE, n, &input, &mut out, &mut Scratch::default()));
                out
            };
            let (a, b) = (run(&one), run(&two));
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{k:?}: split result differs");
            assert!(a[a.len() - n..].contains(&0.0), "{k:?}: some rows are valid");
        }
    }

    /// A batch run range after range (ranges starting at multiples of 8 rows, the last one
    /// ragged, some split over two threads) gives the same bits as one run, for every kernel.
    #[test]
    fn row_ranges_equal_one_run() {
        let g = Geometry::default();
        let n = 1_003;
        let poses = pose_columns(&sample_poses(n, 9, 120.0, 0.3));
        let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
        Kernel::Ik.run(&g, n, &poses, &mut ik, &mut Scratch::default());
        for k in Kernel::ALL {
            let input: Vec<f64> = match k {
                Kernel::Ik | Kernel::Jacobian | Kernel::Check => poses.clone(),
                Kernel::FkAll => ik[..6 * n].to_vec(),
                Kernel::FkTrack => ik[..6 * n].iter().chain(&poses).copied().collect(),
            };
            let mut whole = vec![0.0; k.output_len(n)];
            k.run(&g, n, &input, &mut whole, &mut Scratch::default());
            let mut ranged = vec![f64::NAN; k.output_len(n)];
            let mut scratch = Scratch::default();
            let mut r0 = 0;
            for (i, len) in [8usize, 96, 400, 16, 480].into_iter().cycle().enumerate() {
                let r1 = (r0 + len).min(n);
                let min = if i % 2 == 0 { 64 } else { usize::MAX };
                k.run_rows_with(&g, &Options::NONE, n, r0..r1, &input, &mut ranged, &mut scratch, min, &RayonJoin);
                r0 = r1;
                if r0 == n {
                    break;
                }
            }
            assert!(whole.iter().zip(&ranged).all(|(x, y)| x.to_bits() == y.to_bits()), "{k:?}: ranged result differs");
        }
    }
}
