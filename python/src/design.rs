//! `tlpm.design`: the design indices and the search of `tlpm design` (the `tlpm-design`
//! crate) from Python. A task object that pickles with its poses (for cluster workers), the
//! evaluation of a list of designs (the GIL released, every core), and the search as an
//! ask/tell object whose files are the command's.

use crate::geometry::Geometry;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use tlpm_design::indices::{INDEX_NAMES, Indices, index_names};
use tlpm_design::keys::{DesignError, apply, check_keys};
use tlpm_design::nsga2::Settings;
use tlpm_design::optimize::{DesignResult, Run};
use tlpm_design::task::{Tolerance, Volumes};

/// A design task (docs/design.md, "Task file"): `Task.load(path)` or `Task.from_toml(text,
/// dir=".")`. Immutable; pickles with its poses, so a cluster's workers need no file.
#[pyclass(module = "tlpm._native", frozen, name = "DesignTask")]
#[derive(Clone)]
pub struct Task {
    /// The task.
    pub inner: Arc<tlpm_design::Task>,
}

fn task_error(e: tlpm_design::task::TaskError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

#[pymethods]
impl Task {
    /// The task file at `path` (`ValueError` naming the key when it cannot be used).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Task> {
        tlpm_design::Task::from_file(&path).map(|t| Task { inner: Arc::new(t) }).map_err(task_error)
    }

    /// The task of a task file's text; `dir` resolves a relative `positions.file`.
    #[staticmethod]
    #[pyo3(signature = (text, dir=None))]
    fn from_toml(text: &str, dir: Option<PathBuf>) -> PyResult<Task> {
        let dir = dir.unwrap_or_else(|| PathBuf::from("."));
        tlpm_design::Task::from_toml_str(text, &dir).map(|t| Task { inner: Arc::new(t) }).map_err(task_error)
    }

    /// The task's poses, row by row (x y z mm, qw qx qy qz; base frame).
    #[getter]
    fn poses(&self) -> Vec<[f64; 7]> {
        self.inner.poses.clone()
    }

    /// The usable criterion's bound.
    #[getter]
    fn kappa_max(&self) -> f64 {
        self.inner.kappa_max
    }

    /// The indices this task gives (the ten of every task, and those it asks for).
    #[getter]
    fn index_names(&self) -> Vec<&'static str> {
        index_names(&self.inner)
    }

    fn __len__(&self) -> usize {
        self.inner.poses.len()
    }

    fn __repr__(&self) -> String {
        format!("tlpm.design.Task({} poses, kappa_max={})", self.inner.poses.len(), self.inner.kappa_max)
    }

    /// Pickles as its parts (the poses themselves).
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (Vec<f64>, f64, Vec<f64>, bool, Option<usize>, Option<(f64, f64)>))> {
        let t = &self.inner;
        let poses = t.poses.iter().flatten().copied().collect();
        let orient = t.orientations.iter().flat_map(|q| [q.w, q.i, q.j, q.k]).collect();
        let restore = py.get_type::<Task>().getattr("_restore")?;
        Ok((
            restore,
            (
                poses,
                t.kappa_max,
                orient,
                t.from_positions,
                t.volumes.map(|v| v.resolution),
                t.tolerance.map(|x| (x.mm, x.deg)),
            ),
        ))
    }

    /// The task of [`Task::__reduce__`]'s parts.
    #[staticmethod]
    fn _restore(
        poses: Vec<f64>,
        kappa_max: f64,
        orientations: Vec<f64>,
        from_positions: bool,
        volumes: Option<usize>,
        tolerance: Option<(f64, f64)>,
    ) -> Task {
        let orientations = orientations
            .chunks_exact(4)
            .map(|q| nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])))
            .collect();
        Task {
            inner: Arc::new(tlpm_design::Task {
                poses: poses.chunks_exact(7).map(|p| std::array::from_fn(|k| p[k])).collect(),
                kappa_max,
                orientations,
                from_positions,
                volumes: volumes.map(|resolution| Volumes { resolution }),
                tolerance: tolerance.map(|(mm, deg)| Tolerance { mm, deg }),
            }),
        }
    }
}

/// One design's outcome for Python: the thirteen index values, or `(key, message)`.
type Outcome = Result<[f64; 13], (String, String)>;

fn outcome(r: &Result<Indices, DesignError>) -> Outcome {
    match r {
        Ok(ix) => Ok(ix.values),
        Err(e) => Err((e.key.clone(), e.message.clone())),
    }
}

fn to_py<'py>(py: Python<'py>, o: &Outcome) -> PyResult<Bound<'py, PyAny>> {
    match o {
        Ok(v) => Ok(v.to_vec().into_pyobject(py)?.into_any()),
        Err((k, m)) => Ok(PyTuple::new(py, [k, m])?.into_any()),
    }
}

fn from_py(x: &Bound<'_, PyAny>, design: Vec<f64>) -> PyResult<DesignResult> {
    if let Ok((key, message)) = x.extract::<(String, String)>() {
        return Ok(DesignResult { x: design, outcome: Err(DesignError { key, message }) });
    }
    let v: Vec<f64> = x.extract()?;
    let values: [f64; 13] =
        v.try_into().map_err(|_| PyValueError::new_err("a design's result holds 13 index values"))?;
    Ok(DesignResult { x: design, outcome: Ok(Indices { values }) })
}

/// The names of the thirteen design indices, in their order.
#[pyfunction]
pub fn design_index_names() -> Vec<&'static str> {
    INDEX_NAMES.to_vec()
}

/// Evaluates designs (`values`: one row of the `keys`' values per design, file units) on
/// `task` over `geometry`: a list with, per design, its thirteen index values or `(key,
/// message)` when it is not a robot. The GIL is released; the designs run on every core.
#[pyfunction]
pub fn evaluate_designs<'py>(
    py: Python<'py>,
    task: PyRef<'py, Task>,
    geometry: PyRef<'py, Geometry>,
    keys: Vec<String>,
    values: Vec<Vec<f64>>,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let keys = check_keys(&keys).map_err(PyValueError::new_err)?;
    if let Some(bad) = values.iter().find(|v| v.len() != keys.len()) {
        return Err(PyValueError::new_err(format!("a design has {} values for {} keys", bad.len(), keys.len())));
    }
    let (t, g) = (task.inner.clone(), geometry.inner.clone());
    let out: Vec<Outcome> = py.detach(|| {
        values
            .par_iter()
            .map(|v| outcome(&apply(g.params(), &keys, v).map(|g| tlpm_design::evaluate(&g, &t))))
            .collect()
    });
    out.iter().map(|o| to_py(py, o)).collect()
}

/// One generation of the history: generation, evaluations, feasible, hypervolume, the best
/// of each objective.
type HistoryRow = (usize, usize, usize, f64, Vec<f64>);

/// The search of `tlpm design optimize` as an ask/tell object: `ask()` the designs of the
/// next generation, evaluate them anywhere (`evaluate_designs` on `task`, `base`, `keys`),
/// `tell(results)` in the same order. The same seed gives the same search as the command.
#[pyclass(module = "tlpm._native", frozen, name = "DesignOptimizer")]
pub struct Optimizer {
    run: Mutex<Run>,
    task: Task,
    base: Geometry,
    keys: Vec<String>,
}

impl Optimizer {
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, Run>> {
        self.run.lock().map_err(|_| PyRuntimeError::new_err("the optimizer failed in another thread"))
    }
}

#[pymethods]
impl Optimizer {
    /// The search of the space file at `space` for `task`, with the command's objectives,
    /// constraints and settings (`ValueError` with the command's message for bad ones).
    #[new]
    #[pyo3(signature = (space, task, minimize, maximize, constraints, population, generations, seed, geometry=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        space: PathBuf,
        task: PyRef<'_, Task>,
        minimize: Vec<String>,
        maximize: Vec<String>,
        constraints: Vec<String>,
        population: usize,
        generations: usize,
        seed: u64,
        geometry: Option<PyRef<'_, Geometry>>,
    ) -> PyResult<Optimizer> {
        if !(4..=100_000).contains(&population) {
            return Err(PyValueError::new_err(format!("population must be within 4..=100000, found {population}")));
        }
        let base = geometry.map(|g| (*g.inner).clone());
        let space = tlpm_design::Space::from_file(&space, base).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let problem = tlpm::cli::design::problem_of(space, (*task.inner).clone(), &minimize, &maximize, &constraints)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let base = Geometry::of(problem.space.base.clone());
        let keys = problem.space.names().iter().map(|s| s.to_string()).collect();
        let settings = Settings { population, generations, seed, ..Settings::default() };
        Ok(Optimizer { run: Mutex::new(Run::new(problem, settings)), task: task.clone(), base, keys })
    }

    /// The task the designs are evaluated on.
    #[getter]
    fn task(&self) -> Task {
        self.task.clone()
    }

    /// The base geometry (every key not varied).
    #[getter]
    fn base(&self) -> Geometry {
        self.base.clone()
    }

    /// The varied keys.
    #[getter]
    fn keys(&self) -> Vec<String> {
        self.keys.clone()
    }

    /// Designs per generation (as used: even, at least 4).
    #[getter]
    fn population(&self) -> PyResult<usize> {
        Ok(self.lock()?.settings().population)
    }

    /// Whether every generation has run.
    #[getter]
    fn done(&self) -> PyResult<bool> {
        Ok(self.lock()?.done())
    }

    /// The next generation's designs (each the varied keys' values).
    fn ask(&self) -> PyResult<Vec<Vec<f64>>> {
        Ok(self.lock()?.ask())
    }

    /// The results of the last `ask()`'s designs, in its order (each as `evaluate_designs`
    /// gives it).
    fn tell(&self, results: Vec<Bound<'_, PyAny>>) -> PyResult<()> {
        let mut run = self.lock()?;
        let xs = run.ask();
        if xs.len() != results.len() {
            return Err(PyValueError::new_err(format!("{} results for {} designs", results.len(), xs.len())));
        }
        let rs = results.iter().zip(xs).map(|(r, x)| from_py(r, x)).collect::<PyResult<Vec<_>>>()?;
        run.tell(rs);
        Ok(())
    }

    /// The history: per generation `(generation, evaluations, feasible, hypervolume, best
    /// of each objective)`.
    fn history(&self) -> PyResult<Vec<HistoryRow>> {
        Ok(self
            .lock()?
            .history
            .iter()
            .map(|g| (g.generation, g.evaluations, g.feasible, g.hypervolume, g.best.clone()))
            .collect())
    }

    /// The objectives, as `(index, maximize)`.
    fn objectives(&self) -> PyResult<Vec<(&'static str, bool)>> {
        Ok(self.lock()?.problem.objectives.iter().map(|o| (o.index, o.maximize)).collect())
    }

    /// The front (the feasible non-dominated designs found): each design's values and index
    /// values.
    fn front(&self) -> PyResult<Vec<(Vec<f64>, Vec<f64>)>> {
        Ok(self
            .lock()?
            .front()
            .into_iter()
            .map(|r| (r.x.clone(), r.outcome.map(|ix| ix.values.to_vec()).unwrap_or_default()))
            .collect())
    }

    /// best.toml's design (the knee of the front's designs that beat the base design in
    /// every objective, or of the whole front) and its complete geometry; `None` without a
    /// feasible design.
    fn knee(&self) -> PyResult<Option<(Vec<f64>, Geometry)>> {
        let run = self.lock()?;
        let Some(k) = run.best_design() else { return Ok(None) };
        let g = apply(run.problem.space.base.params(), &run.problem.space.keys, &k.x)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Some((k.x, Geometry::of(g))))
    }

    /// Why no design is feasible (the command's exit-1 message).
    fn infeasibility(&self) -> PyResult<String> {
        Ok(self.lock()?.infeasibility())
    }

    /// Writes the command's files (front.csv, history.csv, front.png, best.toml) into `dir`.
    fn write(&self, dir: PathBuf) -> PyResult<()> {
        let run = self.lock()?;
        tlpm::cli::design::write_run(&run, &dir).map(|_| ()).map_err(|e| PyValueError::new_err(e.to_string()))
    }
}
