//! Row-major numpy arrays in and out of the structure-of-arrays kernels: each op's input
//! arrays are read chunk by chunk into SoA columns (in a thread's scratch, small enough to stay
//! in cache), the chunk runs on the one road of every call ([`Kernel::run_split_with`], frames
//! and options applied there), and its output columns are written straight into the caller's
//! result arrays. Chunks start at multiples of 8 rows, so the answer equals one run of the whole
//! batch bit for bit (`tlpm_core::ops`); batches large enough to split run their chunks on the
//! rayon pool, as the Rust `Local` splits them.

use rayon::prelude::*;
use std::cell::RefCell;
use tlpm_core::Geometry;
use tlpm_core::ops::{Kernel, Options, Scratch, Serial};

/// One input array: `(n, cols)` row-major `f64`.
#[derive(Clone, Copy)]
pub struct Source {
    /// The first value.
    pub ptr: *const f64,
    /// Values per row.
    pub cols: usize,
}

/// How an output column is stored.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// As it is.
    F64,
    /// A status word (`u32`).
    U32,
    /// A flag (`1.0` is true).
    Bool,
}

/// One output array: columns `first..first + cols` of output block `block`, row-major
/// `(rows of that block, cols)` of `kind`.
#[derive(Clone, Copy)]
pub struct Sink {
    /// The output block (0, or 1 for all-solution FK's row statuses).
    pub block: usize,
    /// Its first column.
    pub first: usize,
    /// Columns (values per row of the array).
    pub cols: usize,
    /// The element type.
    pub kind: Kind,
    /// The first element.
    pub ptr: *mut u8,
}

/// Pointers handed to the threads that run the chunks.
struct Arrays<'a> {
    sources: &'a [Source],
    sinks: &'a [Sink],
}

// SAFETY: the pointers address numpy buffers that the caller keeps alive (it holds references
// to the arrays) for the whole call; each chunk reads its own rows of the sources and writes
// its own rows of the sinks, so the threads never write the same memory.
#[allow(unsafe_code)]
unsafe impl Send for Arrays<'_> {}
// SAFETY: as above.
#[allow(unsafe_code)]
unsafe impl Sync for Arrays<'_> {}

/// The scratch of one thread: SoA input and output of one chunk, the kernel's buffers.
#[derive(Default)]
struct Buffers {
    input: Vec<f64>,
    out: Vec<f64>,
    scratch: Scratch,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

/// Rows per chunk of `k`: about 64 KB of SoA input and output, a multiple of 8.
pub fn chunk_rows(k: Kernel) -> usize {
    let per_row = k.input_cols() + k.output_per_row();
    ((8192 / per_row) & !7).max(8)
}

/// Runs `n` rows of `k` with `opts` from `sources` (their columns in the kernel's input order)
/// into `sinks`.
///
/// # Safety
/// Every source points to `n × cols` readable `f64`, every sink to `rows × cols` writable
/// elements of its kind (`rows` = `n` times the block's rows per request row), none
/// overlapping a sink, and all stay valid for the call.
#[allow(unsafe_code)]
pub unsafe fn run(g: &Geometry, k: Kernel, opts: &Options, n: usize, sources: &[Source], sinks: &[Sink]) {
    let arrays = Arrays { sources, sinks };
    let step = chunk_rows(k);
    let chunks = n.div_ceil(step);
    let one = |c: usize| {
        let r0 = c * step;
        let r1 = (r0 + step).min(n);
        BUFFERS.with(|b| {
            let mut b = b.borrow_mut();
            // SAFETY: the caller's contract, for rows r0..r1.
            unsafe { run_chunk(g, k, opts, r0, r1, &arrays, &mut b) };
        });
    };
    if n >= 2 * k.min_split_rows() && rayon::current_num_threads() > 1 {
        (0..chunks).into_par_iter().for_each(one);
    } else {
        (0..chunks).for_each(one);
    }
}

/// Rows `r0..r1`: gathered, run, scattered.
///
/// # Safety
/// As [`run`], for those rows.
#[allow(unsafe_code)]
unsafe fn run_chunk(g: &Geometry, k: Kernel, opts: &Options, r0: usize, r1: usize, a: &Arrays<'_>, b: &mut Buffers) {
    let m = r1 - r0;
    let Buffers { input, out, scratch } = b;
    input.resize(k.input_cols() * m, 0.0);
    out.resize(k.output_len(m), 0.0);
    let mut col = 0;
    for s in a.sources {
        for r in 0..m {
            // SAFETY: row r0 + r of an (n, cols) source.
            let row = unsafe { std::slice::from_raw_parts(s.ptr.add((r0 + r) * s.cols), s.cols) };
            for (c, v) in row.iter().enumerate() {
                input[(col + c) * m + r] = *v;
            }
        }
        col += s.cols;
    }
    k.run_split_with(g, opts, m, input, out, scratch, usize::MAX, &Serial);
    let blocks = k.output_blocks();
    for s in a.sinks {
        let base: usize = blocks[..s.block].iter().map(|b| b.rows * b.cols * m).sum();
        let rows = blocks[s.block].rows;
        let len = rows * m;
        let (first_row, cols) = (r0 * rows, s.cols);
        // The sink's columns, interleaved row by row: the writes run straight through the
        // caller's array (the chunk's columns are in cache).
        let columns = &out[base + s.first * len..base + (s.first + cols) * len];
        match s.kind {
            Kind::F64 => {
                // SAFETY: rows first_row..first_row + len of the (rows, cols) sink.
                let dst =
                    unsafe { std::slice::from_raw_parts_mut((s.ptr as *mut f64).add(first_row * cols), len * cols) };
                interleave(columns, len, dst, |v| v);
            }
            Kind::U32 => {
                // SAFETY: as above; statuses are whole numbers below 2^32.
                let dst =
                    unsafe { std::slice::from_raw_parts_mut((s.ptr as *mut u32).add(first_row * cols), len * cols) };
                interleave(columns, len, dst, |v| v as u32);
            }
            Kind::Bool => {
                // SAFETY: as above.
                let dst =
                    unsafe { std::slice::from_raw_parts_mut((s.ptr as *mut bool).add(first_row * cols), len * cols) };
                interleave(columns, len, dst, |v| v != 0.0);
            }
        }
    }
}

/// Writes `cols = dst.len() / len` columns of `len` values each (`columns`, one after the
/// other) into `dst` row by row (`dst[r * cols + j] = columns[j * len + r]`).
#[inline]
fn interleave<T>(columns: &[f64], len: usize, dst: &mut [T], conv: impl Fn(f64) -> T) {
    let cols = columns.len() / len.max(1);
    match cols {
        1 => dst.iter_mut().zip(columns).for_each(|(d, &v)| *d = conv(v)),
        3 => {
            let (a, rest) = columns.split_at(len);
            let (b, c) = rest.split_at(len);
            for (((row, &x), &y), &z) in dst.chunks_exact_mut(3).zip(a).zip(b).zip(c) {
                row[0] = conv(x);
                row[1] = conv(y);
                row[2] = conv(z);
            }
        }
        _ => {
            for (r, row) in dst.chunks_exact_mut(cols).enumerate() {
                for (j, d) in row.iter_mut().enumerate() {
                    *d = conv(columns[j * len + r]);
                }
            }
        }
    }
}
