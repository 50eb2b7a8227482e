//! [`Transport`]: what a connection to a tlpm service must offer (send one request, wait for
//! its answer), and what is built on it once for every transport: copied calls
//! ([`Transport::call_copy`]) and any number of rows in chunks of at most [`MAX_BATCH`], two
//! in flight ([`run_pipelined`]), which is how each transport implements
//! [`Connection::run`](tlpm_core::conn::Connection::run).
//!
//! [`Client`](crate::Client) (shared memory) and `tlpm_remote::RemoteClient` (Zenoh) implement
//! it; a new transport implements [`Transport`] and forwards `Connection::run` to
//! [`run_pipelined`].

use crate::error::CallError;
use tlpm_core::ops::{Kernel, Options, gather_rows_into, scatter_rows};
use tlpm_wire::{MAX_BATCH, Op};

/// One request out, its answer back.
pub trait Transport {
    /// A request sent whose answer is still to be collected.
    type Ticket;
    /// The transport's error: the common [`CallError`]s and its own.
    type Error: From<CallError>;

    /// Sends `count ≤ MAX_BATCH` rows of `op` with the options `opts` (in the request header):
    /// `fill` writes every value of the `op.input_len(count)` SoA input (the slice is not
    /// cleared: it may hold an earlier request's values). Returns once the request is out.
    fn submit(
        &mut self,
        op: Op,
        opts: &Options,
        count: usize,
        fill: impl FnOnce(&mut [f64]),
    ) -> Result<Self::Ticket, Self::Error>;

    /// Waits for the answer to `ticket`, checks it and hands its payload
    /// (`op.output_len(count)` values, the layout of [`tlpm_core::ops`]) to `read`.
    fn collect<R>(&mut self, ticket: Self::Ticket, read: impl FnOnce(&[f64]) -> R) -> Result<R, Self::Error>;

    /// One request of `count` rows copied from `input`; its answer handed to `read`.
    fn call_copy<R>(
        &mut self,
        op: Op,
        count: usize,
        input: &[f64],
        read: impl FnOnce(&[f64]) -> R,
    ) -> Result<R, Self::Error> {
        let input = input_of(op, count, input)?;
        let ticket = self.submit(op, &Options::NONE, count, |buf| buf.copy_from_slice(input))?;
        self.collect(ticket, read)
    }

    /// One request of `count` rows copied from `input`; its answer as a new vector.
    fn call(&mut self, op: Op, count: usize, input: &[f64]) -> Result<Vec<f64>, Self::Error> {
        self.call_copy(op, count, input, <[f64]>::to_vec)
    }
}

/// `input` if it holds `count ≤ MAX_BATCH` rows of `op`, else the error that says why not.
pub fn input_of(op: Op, count: usize, input: &[f64]) -> Result<&[f64], CallError> {
    if count > MAX_BATCH {
        Err(CallError::TooLarge(count))
    } else if input.len() == op.input_len(count) {
        Ok(input)
    } else {
        Err(CallError::BadInput { len: input.len(), count, cols: op.input_cols() })
    }
}

/// Runs `n` rows of `kernel` with the options `opts` through `t`, any `n` (options that are not
/// the kernel's are refused before anything is sent): `input` holds `n × kernel.input_cols()`
/// SoA values, `out` gets `kernel.output_len(n)`. The rows go out in chunks of at most
/// [`MAX_BATCH`], two in flight: the next chunk is gathered straight into its request while
/// the other side computes the last, and each answer is scattered into its rows of `out`
/// while the other side computes the next. On an error the rows of `out` not yet answered are
/// left as they were. `n = 0` sends nothing.
pub fn run_pipelined<T: Transport + ?Sized>(
    t: &mut T,
    kernel: Kernel,
    opts: &Options,
    n: usize,
    input: &[f64],
    out: &mut [f64],
) -> Result<(), T::Error> {
    let op = Op::of(kernel);
    kernel.check(opts).map_err(CallError::BadOptions)?;
    if input.len() != kernel.input_cols() * n {
        return Err(CallError::BadInput { len: input.len(), count: n, cols: kernel.input_cols() }.into());
    }
    if out.len() != kernel.output_len(n) {
        return Err(CallError::BadInput { len: out.len(), count: n, cols: kernel.output_per_row() }.into());
    }
    run_rows(
        t,
        op,
        opts,
        n,
        |r0, r1, buf| gather_rows_into(input, n, r0, r1, kernel.input_blocks(), buf),
        |r0, r1, resp| scatter_rows(resp, out, n, r0, r1, kernel.output_blocks()),
    )
}

/// The chunk loop of [`run_pipelined`] for any layout of the caller's rows: `fill(r0, r1, buf)`
/// writes every value of rows `r0..r1` as one request's SoA input, `read(r0, r1, resp)` takes
/// that request's answer. Chunks of at most [`MAX_BATCH`] rows, two in flight; `n = 0` sends
/// nothing. (The C ABI fills from and reads into row-major arrays so, with no copy between.)
pub fn run_rows<T: Transport + ?Sized>(
    t: &mut T,
    op: Op,
    opts: &Options,
    n: usize,
    mut fill: impl FnMut(usize, usize, &mut [f64]),
    mut read: impl FnMut(usize, usize, &[f64]),
) -> Result<(), T::Error> {
    let mut open: Option<(T::Ticket, usize, usize)> = None;
    for r0 in (0..n).step_by(MAX_BATCH) {
        let r1 = (r0 + MAX_BATCH).min(n);
        let next = t.submit(op, opts, r1 - r0, |buf| fill(r0, r1, buf))?;
        if let Some((ticket, a, b)) = open.replace((next, r0, r1)) {
            t.collect(ticket, |resp| read(a, b, resp))?;
        }
    }
    if let Some((ticket, a, b)) = open {
        t.collect(ticket, |resp| read(a, b, resp))?;
    }
    Ok(())
}
