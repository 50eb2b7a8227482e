//! `tlpm.Local`: the clients' calls on the kernels in this process, and the kernels' timing.

use crate::arrays::{result, rows_in};
use crate::geometry::Geometry;
use crate::rows::{self, Kind, Sink, Source};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyTuple, PyType};
use std::sync::Arc;
use tlpm_core::ops::{Kernel, Options};

/// The calls of `tlpm.Client` (`ik`, `fk`, `jacobian`, `check`) on the batch kernels in this
/// process: the same arguments and the same results, bit for bit, with no server. Inputs are
/// `(n, k)` float64 C-contiguous arrays (else `TypeError` or `ValueError`); a bad row gets its
/// status flags and the rest are answered. Each call releases the GIL while it computes, so
/// threads calling one `Local` (or several) run at once; `out=` takes the result of an earlier
/// call of the same size and writes into its arrays instead of allocating.
#[pyclass(module = "tlpm._native", name = "Local", frozen, subclass)]
pub struct Kernels {
    g: Arc<tlpm_core::Geometry>,
}

/// The named result types of the package, handed over once by the package (its `_types`
/// module calls [`set_result_types`] when it is imported), so that this module imports nothing
/// of the package.
static FK_SOLUTIONS: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static JACOBIAN_RESULT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CHECK_RESULT: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn result_type<'py>(
    py: Python<'py>,
    cell: &'static PyOnceLock<Py<PyType>>,
    name: &str,
) -> PyResult<Bound<'py, PyType>> {
    cell.get(py)
        .map(|t| t.bind(py).clone())
        .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err(format!("{name} is not set: import tlpm first")))
}

/// Sets the named result types (`FkSolutions`, `JacobianResult`, `CheckResult`) that `fk`,
/// `jacobian` and `check` return; the first call wins.
#[pyfunction]
pub fn set_result_types(
    py: Python<'_>,
    fk_solutions: Bound<'_, PyType>,
    jacobian_result: Bound<'_, PyType>,
    check_result: Bound<'_, PyType>,
) {
    let _ = FK_SOLUTIONS.set(py, fk_solutions.unbind());
    let _ = JACOBIAN_RESULT.set(py, jacobian_result.unbind());
    let _ = CHECK_RESULT.set(py, check_result.unbind());
}

/// One result array to make (or reuse): its name, shape and element type, and the output
/// columns it receives.
struct Want {
    name: &'static str,
    shape: Shape,
    kind: Kind,
    block: usize,
    first: usize,
    cols: usize,
}

/// An array shape of one to three dimensions (no allocation per call).
#[derive(Clone, Copy)]
struct Shape {
    dims: [usize; 3],
    ndim: usize,
}

impl Shape {
    fn of(dims: &[usize]) -> Shape {
        let mut d = [0; 3];
        d[..dims.len()].copy_from_slice(dims);
        Shape { dims: d, ndim: dims.len() }
    }

    fn dims(&self) -> &[usize] {
        &self.dims[..self.ndim]
    }
}

fn want(name: &'static str, shape: &[usize], kind: Kind, block: usize, first: usize, cols: usize) -> Want {
    Want { name, shape: Shape::of(shape), kind, block, first, cols }
}

/// The arrays handed to the kernels' threads.
struct Job<'a> {
    sources: &'a [Source],
    sinks: Vec<Sink>,
}

// SAFETY: the pointers address numpy buffers kept alive by the call's references to their
// arrays for as long as the job runs (see `rows::run`).
#[allow(unsafe_code)]
unsafe impl Send for Job<'_> {}

impl Kernels {
    /// Runs `n` rows of `k` from `sources` into new (or `out`'s) arrays described by `wants`,
    /// the GIL released; returns the arrays.
    #[allow(clippy::too_many_arguments)]
    fn call<'py>(
        &self,
        py: Python<'py>,
        k: Kernel,
        opts: &Options,
        n: usize,
        sources: &[Source],
        wants: &[Want],
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Vec<Bound<'py, PyAny>>> {
        // `out`: the tuple (or named tuple) an earlier call returned.
        let reuse = match out {
            None => None,
            Some(o) => {
                let t = o.cast::<PyTuple>().map_err(|_| {
                    PyTypeError::new_err("out must be the result of an earlier call (a tuple of arrays)")
                })?;
                if t.len() != wants.len() {
                    return Err(PyValueError::new_err(format!(
                        "out must hold {} arrays (the result of an earlier call), got {}",
                        wants.len(),
                        t.len()
                    )));
                }
                Some(t)
            }
        };
        let mut arrays = Vec::with_capacity(wants.len());
        let mut sinks = Vec::with_capacity(wants.len());
        for (i, w) in wants.iter().enumerate() {
            let given = reuse.map(|t| t.get_borrowed_item(i)).transpose()?;
            let given = given.as_deref();
            let (a, ptr) = match w.kind {
                Kind::F64 => result::<f64>(py, w.name, w.shape.dims(), given)?,
                Kind::U32 => result::<u32>(py, w.name, w.shape.dims(), given)?,
                Kind::Bool => result::<bool>(py, w.name, w.shape.dims(), given)?,
            };
            if reuse.is_some() && arrays.iter().any(|b: &Bound<'py, PyAny>| b.is(&a)) {
                return Err(PyValueError::new_err("out: the same array twice"));
            }
            arrays.push(a);
            sinks.push(Sink { block: w.block, first: w.first, cols: w.cols, kind: w.kind, ptr });
        }
        let job = Job { sources, sinks };
        let g = &*self.g;
        py.detach(move || {
            let job = job;
            // SAFETY: the sources were checked to hold n rows of their columns, the sinks were
            // made or checked with their shapes; `arrays` and the inputs' references keep
            // them alive until this returns.
            #[allow(unsafe_code)]
            unsafe {
                rows::run(g, k, opts, n, job.sources, &job.sinks)
            };
        });
        Ok(arrays)
    }
}

/// `modes=` as options: `None`, or a sequence of three ints each 1 or -1 (anything else is a
/// `ValueError`), for `Local` and the clients alike.
fn modes_options(modes: Option<&Bound<'_, PyAny>>) -> PyResult<Options> {
    let Some(m) = modes else { return Ok(Options::NONE) };
    let bad = || {
        let shown = m.repr().map(|r| r.to_string()).unwrap_or_default();
        PyValueError::new_err(format!("modes: give three working modes, each 1 or -1, got {shown}"))
    };
    let values: Vec<i8> = m
        .try_iter()
        .map_err(|_| bad())?
        .map(|v| v.and_then(|v| v.extract::<i64>()).ok().and_then(|v| i8::try_from(v).ok()).ok_or_else(bad))
        .collect::<PyResult<_>>()?;
    let three: [i8; 3] = values.try_into().map_err(|_| bad())?;
    Options::with_modes(three).map_err(|_| bad())
}

/// The request header's options word of `modes=` (0: none), checked as `Local.ik` checks it:
/// the clients send what the Rust encoding gives (`Options::to_bits`).
#[pyfunction]
#[pyo3(signature = (modes=None))]
pub fn options_bits(modes: Option<&Bound<'_, PyAny>>) -> PyResult<u32> {
    Ok(modes_options(modes)?.to_bits())
}

#[pymethods]
impl Kernels {
    /// The kernels of `geometry` (default: the embedded one).
    #[new]
    #[pyo3(signature = (geometry=None))]
    fn new(geometry: Option<PyRef<'_, Geometry>>) -> Kernels {
        let g = geometry.map_or_else(|| Arc::new(tlpm_core::Geometry::default()), |g| g.inner.clone());
        Kernels { g }
    }

    /// The geometry the calls use.
    #[getter]
    fn geometry(&self) -> Geometry {
        Geometry { inner: self.g.clone() }
    }

    /// Inverse kinematics of (n, 7) poses `x y z qw qx qy qz` (the TCP in the world frame) →
    /// `(l (n, 3), phi (n, 3), status (n,) uint32)`. `modes=(1, -1, 1)` computes other working
    /// modes than the geometry's.
    #[pyo3(signature = (poses, modes=None, out=None))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
        modes: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let opts = modes_options(modes)?;
        let (p, n) = rows_in("poses", poses, 7, None)?;
        let wants = [
            want("l", &[n, 3], Kind::F64, 0, 0, 3),
            want("phi", &[n, 3], Kind::F64, 0, 3, 3),
            want("status", &[n], Kind::U32, 0, 6, 1),
        ];
        let r = self.call(py, Kernel::Ik, &opts, n, &[Source { ptr: p, cols: 7 }], &wants, out)?;
        PyTuple::new(py, r)
    }

    /// Forward kinematics of (n, 6) joint values `l1 l2 l3 phi1 phi2 phi3`. Without `hint`:
    /// every assembly mode, as `FkSolutions` (poses (n, 16, 7), slot_status (n, 16), status
    /// (n,)). With an (n, 7) `hint` pose per row: tracking FK from it, `(poses (n, 7), status
    /// (n,))`.
    #[pyo3(signature = (inputs, hint=None, out=None))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        inputs: &Bound<'py, PyAny>,
        hint: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (x, n) = rows_in("inputs", inputs, 6, None)?;
        let opts = Options::NONE;
        match hint {
            None => {
                let slots = tlpm_core::batch::FK_SLOTS;
                let wants = [
                    want("poses", &[n, slots, 7], Kind::F64, 0, 0, 7),
                    want("slot_status", &[n, slots], Kind::U32, 0, 7, 1),
                    want("status", &[n], Kind::U32, 1, 0, 1),
                ];
                let r = self.call(py, Kernel::FkAll, &opts, n, &[Source { ptr: x, cols: 6 }], &wants, out)?;
                result_type(py, &FK_SOLUTIONS, "FkSolutions")?.call1(PyTuple::new(py, r)?)
            }
            Some(h) => {
                let (hp, _) = rows_in("hint", h, 7, Some(n))?;
                let wants = [want("poses", &[n, 7], Kind::F64, 0, 0, 7), want("status", &[n], Kind::U32, 0, 7, 1)];
                let sources = [Source { ptr: x, cols: 6 }, Source { ptr: hp, cols: 7 }];
                let r = self.call(py, Kernel::FkTrack, &opts, n, &sources, &wants, out)?;
                Ok(PyTuple::new(py, r)?.into_any())
            }
        }
    }

    /// The Jacobian and singularity measures of (n, 7) poses, as `JacobianResult` (J (n, 6,
    /// 6), det_jdir, det_d, det_b, cond_jdir, cond_orient (n,), status (n,)).
    #[pyo3(signature = (poses, out=None))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (p, n) = rows_in("poses", poses, 7, None)?;
        let names = ["det_jdir", "det_d", "det_b", "cond_jdir", "cond_orient"];
        let mut wants = vec![want("J", &[n, 6, 6], Kind::F64, 0, 0, 36)];
        wants.extend(names.iter().enumerate().map(|(k, name)| want(name, &[n], Kind::F64, 0, 36 + k, 1)));
        wants.push(want("status", &[n], Kind::U32, 0, 41, 1));
        let r = self.call(py, Kernel::Jacobian, &Options::NONE, n, &[Source { ptr: p, cols: 7 }], &wants, out)?;
        result_type(py, &JACOBIAN_RESULT, "JacobianResult")?.call1(PyTuple::new(py, r)?)
    }

    /// Link interference of (n, 7) poses, as `CheckResult` (theta1, theta2, dz, ds, dzs (n,
    /// 3), angle_ok, distance_ok (n,) bool, status (n,)).
    #[pyo3(signature = (poses, out=None))]
    fn check<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (p, n) = rows_in("poses", poses, 7, None)?;
        let names = ["theta1", "theta2", "dz", "ds", "dzs"];
        let mut wants: Vec<Want> =
            names.iter().enumerate().map(|(k, name)| want(name, &[n, 3], Kind::F64, 0, 3 * k, 3)).collect();
        wants.push(want("angle_ok", &[n], Kind::Bool, 0, 15, 1));
        wants.push(want("distance_ok", &[n], Kind::Bool, 0, 16, 1));
        wants.push(want("status", &[n], Kind::U32, 0, 17, 1));
        let r = self.call(py, Kernel::Check, &Options::NONE, n, &[Source { ptr: p, cols: 7 }], &wants, out)?;
        result_type(py, &CHECK_RESULT, "CheckResult")?.call1(PyTuple::new(py, r)?)
    }
}

/// Seconds per call of the Rust in-process kernel (`Kernel::run` on SoA columns, one thread),
/// the median of `repeats` timings of `calls` calls each, on `n` sample poses (IK, Jacobian,
/// check) or their IK's inputs (FK): the baseline of `python/bench_local.py`.
#[pyfunction]
pub fn kernel_seconds(py: Python<'_>, op: &str, n: usize, calls: usize, repeats: usize) -> PyResult<f64> {
    let k = tlpm_core::ops::Kernel::ALL
        .into_iter()
        .find(|k| k.name() == op)
        .ok_or_else(|| PyValueError::new_err(format!("unknown op {op:?}")))?;
    Ok(py.detach(move || {
        let g = tlpm_core::Geometry::default();
        let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(n, 7, 120.0, 0.3));
        let mut scratch = tlpm_core::ops::Scratch::default();
        let mut ik = vec![0.0; Kernel::Ik.output_len(n)];
        Kernel::Ik.run(&g, n, &poses, &mut ik, &mut scratch);
        let input: Vec<f64> = match k {
            Kernel::Ik | Kernel::Jacobian | Kernel::Check => poses.clone(),
            Kernel::FkAll => ik[..6 * n].to_vec(),
            Kernel::FkTrack => ik[..6 * n].iter().chain(&poses).copied().collect(),
        };
        let mut out = vec![0.0; k.output_len(n)];
        let mut times: Vec<f64> = (0..repeats.max(1))
            .map(|_| {
                let t = std::time::Instant::now();
                for _ in 0..calls.max(1) {
                    k.run(&g, n, std::hint::black_box(&input), &mut out, &mut scratch);
                }
                t.elapsed().as_secs_f64() / calls.max(1) as f64
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    }))
}
