"""Optimal design from Python: the design indices of a task for given designs, and the
multi-objective search of a design space, as `tlpm design evaluate` and `tlpm design optimize`
compute them (the same Rust code; docs/design.md in the repository).

Both run in this process on every core (`executor=None`), or send each generation out in
chunks to a `concurrent.futures.Executor` or a `dask.distributed.Client`. The result is the
same either way: evaluating a design is a pure function of it, and every random draw of the
search is made here, in order. A chunk whose future fails (a worker killed, a lost
connection) is submitted again, up to `retries` times.

>>> import tlpm
>>> task = tlpm.design.Task.from_toml('''
... [positions]
... box = { min = [-50, -50, 50], max = [50, 50, 150], resolution = 3 }''')
>>> r = tlpm.design.evaluate({"L": [280.0, 320.0]}, task)
>>> r["status"]
['ok', 'ok']
"""

from __future__ import annotations

import math
import os
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

#: A design task (docs/design.md, "Task file"): `Task.load(path)`, `Task.from_toml(text, dir)`.
#: It pickles with its poses, so a cluster's workers need no file.
Task = _native.DesignTask

#: The thirteen design indices, in the order of `tlpm design evaluate`'s columns.
INDEX_NAMES: List[str] = list(_native.design_index_names())

TaskLike = Union[str, "os.PathLike[str]", Task]


def _task(task: TaskLike) -> Task:
    if isinstance(task, Task):
        return task
    if isinstance(task, (str, os.PathLike)):
        return Task.load(os.fspath(task))
    raise TypeError(f"task must be a tlpm.design.Task or a task file's path, got {type(task).__name__}")


def _evaluate_chunk(task, geometry, keys, rows):
    """What a worker runs: the indices of `rows` (a list per design), in order."""
    return _native.evaluate_designs(task, geometry, list(keys), [list(map(float, r)) for r in rows])


def _is_dask(executor) -> bool:
    return type(executor).__module__.startswith("distributed") or hasattr(executor, "scheduler_info")


def _workers(executor) -> int:
    if _is_dask(executor):
        try:
            return max(1, len(executor.scheduler_info()["workers"]))
        except Exception:  # noqa: BLE001 (an unreachable scheduler shows at submit)
            return 1
    return max(1, int(getattr(executor, "_max_workers", 0) or os.cpu_count() or 1))


def _run(executor, task, geometry, keys, rows, chunk: Optional[int], retries: int):
    """Every row's result, in order: in process, or in chunks through `executor`."""
    if executor is None:
        return _native.evaluate_designs(task, geometry, list(keys), [list(map(float, r)) for r in rows])
    n = len(rows)
    if n == 0:
        return []
    size = chunk if chunk else max(1, math.ceil(n / (4 * _workers(executor))))
    spans = [(i, min(n, i + size)) for i in range(0, n, size)]
    dask = _is_dask(executor)

    def submit(a, b):
        args = (_evaluate_chunk, task, geometry, list(keys), [list(r) for r in rows[a:b]])
        return executor.submit(*args, pure=False) if dask else executor.submit(*args)

    futures = [submit(a, b) for a, b in spans]
    out: List[Any] = []
    for (a, b), fut in zip(spans, futures):
        tries = 0
        while True:
            try:
                part = fut.result()
                break
            except Exception:
                tries += 1
                if tries > retries:
                    raise
                fut = submit(a, b)
        if len(part) != b - a:
            raise RuntimeError(f"a worker answered {len(part)} designs for {b - a}")
        out.extend(part)
    return out


def _designs(designs) -> Tuple[List[str], List[List[float]]]:
    if isinstance(designs, tuple) and len(designs) == 2 and not isinstance(designs[0], str):
        keys, rows = designs
        keys = [str(k) for k in keys]
        arr = np.asarray(rows, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != len(keys):
            raise ValueError(f"designs: the rows must have shape (n, {len(keys)}), got {arr.shape}")
        return keys, arr.tolist()
    if isinstance(designs, Mapping) or hasattr(designs, "columns"):
        keys = [str(k) for k in (designs.keys() if isinstance(designs, Mapping) else designs.columns)]
        cols = [np.asarray(designs[k], dtype=np.float64).reshape(-1) for k in keys]
        if len({len(c) for c in cols}) > 1:
            raise ValueError("designs: every key needs one value per design")
        n = len(cols[0]) if cols else 0
        return keys, [[float(c[i]) for c in cols] for i in range(n)]
    raise TypeError("designs must be a mapping key -> values (a dict, a DataFrame) or (keys, rows)")


def evaluate(
    designs,
    task: TaskLike,
    *,
    geometry: Optional[_native.Geometry] = None,
    executor=None,
    chunk: Optional[int] = None,
    retries: int = 3,
) -> Dict[str, Any]:
    """The design indices of each design on `task`, as `tlpm design evaluate` writes them.

    `designs` maps scalar geometry keys (the `tlpm sweep` keys; degrees for `_deg` keys) to
    one value per design (a dict of sequences, a pandas DataFrame), or is `(keys, rows)`.
    The keys not named come from `geometry` (default: the embedded one). Returns a dict:
    each key's values, one float64 array per index the task gives (NaN where not defined),
    and `status` (`"ok"`, or `"invalid: …"` naming the key of an impossible design; its
    indices are NaN and the rest are answered). Unknown or non-scalar keys raise
    `ValueError`. `executor`: see the module's docstring.
    """
    t = _task(task)
    g = geometry if geometry is not None else _native.Geometry.default()
    keys, rows = _designs(designs)
    results = _run(executor, t, g, keys, rows, chunk, retries)
    names = list(t.index_names)
    where = [INDEX_NAMES.index(n) for n in names]
    out: Dict[str, Any] = {k: np.array([r[i] for r in rows], dtype=np.float64) for i, k in enumerate(keys)}
    for n, w in zip(names, where):
        out[n] = np.array([r[w] if isinstance(r, list) else math.nan for r in results], dtype=np.float64)
    out["status"] = ["ok" if isinstance(r, list) else f"invalid: {r[1]}" for r in results]
    return out


class OptimizeResult(NamedTuple):
    """A finished search: the front (a dict of arrays: the varied keys and every index, one
    entry per feasible Pareto design, best first objective first), the history (a dict of
    arrays: generation, evaluations, feasible, hypervolume, best_<objective>), the knee's
    geometry `best` (best.toml's; None without a feasible design) and the knee's values."""

    front: Dict[str, np.ndarray]
    history: Dict[str, np.ndarray]
    best: Optional[_native.Geometry]
    knee: Optional[Dict[str, float]]


def optimize(
    space: Union[str, "os.PathLike[str]"],
    task: TaskLike,
    *,
    minimize: Sequence[str] = (),
    maximize: Sequence[str] = (),
    constraints: Sequence[str] = (),
    population: int = 64,
    generations: int = 50,
    seed: int = 1,
    geometry: Optional[_native.Geometry] = None,
    executor=None,
    chunk: Optional[int] = None,
    retries: int = 3,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    progress: Optional[Callable[[int, float, int], None]] = None,
) -> OptimizeResult:
    """`tlpm design optimize` from Python: the space file `space`, `task`, the objectives
    (`minimize`, `maximize`: index names), `constraints` ("INDEX>=VALUE", "INDEX<=VALUE"),
    the search's `population`, `generations` and `seed`, and `geometry` instead of the
    space's base. Each generation's designs are evaluated in this process on every core, or
    in chunks through `executor` (a `concurrent.futures.Executor` or a
    `dask.distributed.Client`). With `out`, writes the command's files there (front.csv,
    history.csv, front.png, best.toml), byte for byte those of the command with the same
    arguments; without a feasible design that raises `ValueError` with the command's
    message. `progress(generation, hypervolume, feasible)` after each generation."""
    t = _task(task)
    opt = _native.DesignOptimizer(
        os.fspath(space), t, [str(m) for m in minimize], [str(m) for m in maximize],
        [str(c) for c in constraints], int(population), int(generations), int(seed), geometry,
    )
    keys, base = opt.keys, opt.base
    while not opt.done:
        xs = opt.ask()
        opt.tell(_run(executor, t, base, keys, xs, chunk, retries))
        if progress is not None:
            g, _, feasible, hv, _ = opt.history()[-1]
            progress(g, hv, feasible)
    if out is not None:
        opt.write(os.fspath(out))
    objectives = opt.objectives()
    hist = opt.history()
    history = {
        "generation": np.array([h[0] for h in hist]),
        "evaluations": np.array([h[1] for h in hist]),
        "feasible": np.array([h[2] for h in hist]),
        "hypervolume": np.array([h[3] for h in hist], dtype=np.float64),
    }
    for k, (name, _) in enumerate(objectives):
        history[f"best_{name}"] = np.array([h[4][k] for h in hist], dtype=np.float64)
    members = opt.front()
    first, maxi = INDEX_NAMES.index(objectives[0][0]), objectives[0][1]
    members.sort(key=lambda m: -m[1][first] if maxi else m[1][first])
    front: Dict[str, np.ndarray] = {k: np.array([m[0][i] for m in members], dtype=np.float64) for i, k in enumerate(keys)}
    for n in t.index_names:
        w = INDEX_NAMES.index(n)
        front[n] = np.array([m[1][w] for m in members], dtype=np.float64)
    kn = opt.knee()
    knee = None if kn is None else dict(zip(keys, kn[0]))
    return OptimizeResult(front, history, None if kn is None else kn[1], knee)
