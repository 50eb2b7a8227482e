//! [`Connection`]: the one way to run the model's batch operations, whichever runs them: the
//! kernels in this process ([`Local`]), a `tlpm-server` through shared memory
//! (`tlpm_client::Client`), or a server behind a `tlpm-gateway` (`tlpm_remote::RemoteClient`).
//! The command line, the workspace analysis, the benchmarks and the C ABI are written once
//! against it.
//!
//! Every implementation answers in the layout of [`crate::ops`] and gives the same bits for the
//! same rows; the typed calls ([`Connection::ik`] and the others) hand back views with named
//! columns ([`crate::ops::view`]).
//!
//! ```
//! use tlpm_core::conn::{Connection, Local};
//! use tlpm_core::Geometry;
//! let mut c = Local::new(Geometry::default());
//! let mut out = Vec::new();
//! let ik = c.ik(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 1, &mut out).unwrap();
//! assert!(ik.status(0).is_ok());
//! ```

use crate::geometry::Geometry;
use crate::ops::view::{CheckOut, FkAllOut, FkTrackOut, IkOut, JacobianOut};
use crate::ops::{Kernel, Options, Scratch};

/// A way to run the batch operations of one geometry.
///
/// Implementors write [`Connection::run`] (any number of rows: a transport chunks them); the
/// typed calls are provided on top of it.
pub trait Connection {
    /// Why a batch could not be run (a lost server, a refused request …).
    type Error: std::error::Error + 'static;

    /// The geometry the operations use (for a server: the one it serves).
    fn geometry(&self) -> &Geometry;

    /// Where the operations run: `in process`, `through service `NAME``, ….
    fn describe(&self) -> String;

    /// Whether the operations run in this process.
    fn in_process(&self) -> bool {
        false
    }

    /// Runs `n` rows of `kernel` with the options `opts` (the geometry's defaults where
    /// [`Options::NONE`]): `input` holds `n × kernel.input_cols()` SoA values, `out` gets
    /// `kernel.output_len(n)` values in the layout of [`crate::ops`]. Any `n`, zero included.
    /// On an error the rows not yet answered keep what `out` held.
    ///
    /// # Panics
    /// In-process implementations panic if a length is wrong or `opts` are not the kernel's
    /// ([`Kernel::check`]); transports return an error.
    fn run_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
    ) -> Result<(), Self::Error>;

    /// [`Connection::run_with`] without options.
    fn run(&mut self, kernel: Kernel, n: usize, input: &[f64], out: &mut [f64]) -> Result<(), Self::Error> {
        self.run_with(kernel, &Options::NONE, n, input, out)
    }

    /// [`Connection::run`] into `out`, resized to `kernel.output_len(n)` (its allocation is
    /// kept between calls).
    fn run_vec(&mut self, kernel: Kernel, n: usize, input: &[f64], out: &mut Vec<f64>) -> Result<(), Self::Error> {
        self.run_vec_with(kernel, &Options::NONE, n, input, out)
    }

    /// [`Connection::run_vec`] with options.
    fn run_vec_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut Vec<f64>,
    ) -> Result<(), Self::Error> {
        out.resize(kernel.output_len(n), 0.0);
        self.run_with(kernel, opts, n, input, out)
    }

    /// Inverse kinematics of `n` SoA poses (`x, y, z, qw, qx, qy, qz` columns).
    fn ik<'o>(&mut self, poses: &[f64], n: usize, out: &'o mut Vec<f64>) -> Result<IkOut<'o>, Self::Error> {
        self.ik_with(poses, n, &Options::NONE, out)
    }

    /// [`Connection::ik`] with options (other working modes: [`Options::with_modes`]).
    fn ik_with<'o>(
        &mut self,
        poses: &[f64],
        n: usize,
        opts: &Options,
        out: &'o mut Vec<f64>,
    ) -> Result<IkOut<'o>, Self::Error> {
        self.run_vec_with(Kernel::Ik, opts, n, poses, out)?;
        Ok(IkOut::new(out, n))
    }

    /// Every assembly mode of `n` SoA input rows (`l1..3, phi1..3` columns).
    fn fk_all<'o>(&mut self, inputs: &[f64], n: usize, out: &'o mut Vec<f64>) -> Result<FkAllOut<'o>, Self::Error> {
        self.run_vec(Kernel::FkAll, n, inputs, out)?;
        Ok(FkAllOut::new(out, n))
    }

    /// Tracking FK of `n` rows: the 6 input columns, then the 7 hint-pose columns.
    fn fk_track<'o>(
        &mut self,
        inputs_and_hints: &[f64],
        n: usize,
        out: &'o mut Vec<f64>,
    ) -> Result<FkTrackOut<'o>, Self::Error> {
        self.run_vec(Kernel::FkTrack, n, inputs_and_hints, out)?;
        Ok(FkTrackOut::new(out, n))
    }

    /// Jacobians, determinants and condition numbers of `n` SoA poses.
    fn jacobian<'o>(&mut self, poses: &[f64], n: usize, out: &'o mut Vec<f64>) -> Result<JacobianOut<'o>, Self::Error> {
        self.run_vec(Kernel::Jacobian, n, poses, out)?;
        Ok(JacobianOut::new(out, n))
    }

    /// Joint angles and link distances of `n` SoA poses.
    fn check<'o>(&mut self, poses: &[f64], n: usize, out: &'o mut Vec<f64>) -> Result<CheckOut<'o>, Self::Error> {
        self.run_vec(Kernel::Check, n, poses, out)?;
        Ok(CheckOut::new(out, n))
    }
}

/// The batch kernels in this process, large batches split over the current rayon pool
/// ([`Kernel::run_split`], the same bits as one thread).
#[derive(Clone, Debug, Default)]
pub struct Local {
    geometry: Geometry,
    scratch: Scratch,
}

impl Local {
    /// The kernels of `geometry`.
    pub fn new(geometry: Geometry) -> Self {
        Local { geometry, scratch: Scratch::default() }
    }
}

impl Connection for Local {
    type Error = std::convert::Infallible;

    fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    fn describe(&self) -> String {
        "in process".into()
    }

    fn in_process(&self) -> bool {
        true
    }

    fn run_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
    ) -> Result<(), Self::Error> {
        kernel.run_split(&self.geometry, opts, n, input, out, &mut self.scratch);
        Ok(())
    }
}

impl<C: Connection + ?Sized> Connection for Box<C> {
    type Error = C::Error;

    fn geometry(&self) -> &Geometry {
        (**self).geometry()
    }

    fn describe(&self) -> String {
        (**self).describe()
    }

    fn in_process(&self) -> bool {
        (**self).in_process()
    }

    fn run_with(
        &mut self,
        kernel: Kernel,
        opts: &Options,
        n: usize,
        input: &[f64],
        out: &mut [f64],
    ) -> Result<(), Self::Error> {
        (**self).run_with(kernel, opts, n, input, out)
    }
}

/// A [`Connection`] whose errors are turned into `E` (so that connections of different
/// transports can share one `Box<dyn Connection<Error = E>>`).
#[derive(Debug)]
pub struct ErrInto<C, E> {
    inner: C,
    _error: std::marker::PhantomData<fn() -> E>,
}

impl<C, E> ErrInto<C, E> {
    /// `inner`, its errors converted by `From`.
    pub fn new(inner: C) -> Self {
        ErrInto { inner, _error: std::marker::PhantomData }
    }

    /// The wrapped connection.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C: Connection, E: From<C::Error> + std::error::Error + 'static> Connection for ErrInto<C, E> {
    type Error = E;

    fn geometry(&self) -> &Geometry {
        self.inner.geometry()
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn in_process(&self) -> bool {
        self.inner.in_process()
    }

    fn run_with(&mut self, kernel: Kernel, opts: &Options, n: usize, input: &[f64], out: &mut [f64]) -> Result<(), E> {
        Ok(self.inner.run_with(kernel, opts, n, input, out)?)
    }
}
