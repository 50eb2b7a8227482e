//! [`Calls`]: what every connection to a tlpm service offers, whichever way its bytes travel
//! (shared memory through [`Client`](crate::Client), or the network through
//! `tlpm_remote::RemoteClient`), and the calls built on it once for all of them.

use crate::error::CallError;
use tlpm_core::Geometry;
use tlpm_core::ops::{Kernel, gather_rows, scatter_rows};
use tlpm_wire::{MAX_BATCH, Op};

/// A connection to a tlpm service.
pub trait Calls {
    /// Sends one request (`count ≤ MAX_BATCH` rows of `op.input_cols()` SoA columns) and hands
    /// its response payload (`op.output_len(count)` values, the layout of
    /// [`tlpm_core::ops`]) to `read`.
    fn call_with<R>(
        &mut self,
        op: Op,
        count: usize,
        input: &[f64],
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, CallError>;

    /// The server's geometry.
    fn geometry(&self) -> &Geometry;
}

/// `input` if it holds `count` rows of `op`, else the error that says why not.
pub fn input_of(op: Op, count: usize, input: &[f64]) -> Result<&[f64], CallError> {
    if input.len() == op.input_len(count) {
        Ok(input)
    } else {
        Err(CallError::BadInput { len: input.len(), count, cols: op.input_cols() })
    }
}

/// The op of a run of `n` rows of `kernel`, if `input` and `out` have their lengths, else the
/// error that says which does not.
pub fn run_op(kernel: Kernel, n: usize, input: &[f64], out: &[f64]) -> Result<Op, CallError> {
    let op = Op::of(kernel);
    input_of(op, n, input)?;
    if out.len() != kernel.output_len(n) {
        return Err(CallError::BadInput { len: out.len(), count: n, cols: kernel.output_per_row() });
    }
    Ok(op)
}

/// Runs `n` rows of `kernel` through `conn`, any `n`: the rows go out in chunks of at most
/// [`MAX_BATCH`] and each answer is written into its rows of `out`
/// (`kernel.output_len(n)` values, the layout of [`tlpm_core::ops`]). `chunk` is scratch for
/// the chunks' inputs, kept between calls.
pub fn run_chunked(
    conn: &mut impl Calls,
    kernel: Kernel,
    n: usize,
    input: &[f64],
    out: &mut [f64],
    chunk: &mut Vec<f64>,
) -> Result<(), CallError> {
    let op = run_op(kernel, n, input, out)?;
    if n <= MAX_BATCH {
        return conn.call_with(op, n, input, |resp| out.copy_from_slice(resp));
    }
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + MAX_BATCH).min(n);
        chunk.clear();
        gather_rows(input, n, r0, r1, kernel.input_blocks(), chunk);
        conn.call_with(op, r1 - r0, chunk, |resp| scatter_rows(resp, out, n, r0, r1, kernel.output_blocks()))?;
        r0 = r1;
    }
    Ok(())
}
