"""`tlpm.design` against `tlpm design` (the CLI), in process, through a process pool and on a
real `dask.distributed.LocalCluster` (two worker processes, loopback only, no dashboard), with a
worker killed in the middle of a generation: the same results, byte for byte."""

import concurrent.futures
import csv
import io
import multiprocessing
import os
import pickle
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import tlpm
from conftest import BIN_DIR

TASK = """kappa_max = 100
[positions]
box = { min = [-100, -100, 50], max = [100, 100, 250], resolution = 4 }
[orientations]
tilt_deg = 10
tilt_dirs = 4
"""
SPACE = "[vary]\nL = [220, 380]\nh = [480, 650]\nalpha2_deg = [70, 110]\n"
ARGS = dict(minimize=["stroke"], maximize=["gci_task"], constraints=["task_coverage>=0.5"],
            population=16, generations=5, seed=4)


def cli(*args, env=None):
    out = subprocess.run([str(BIN_DIR / "tlpm"), *map(str, args)], capture_output=True, text=True, timeout=300,
                         env=None if env is None else {**os.environ, **env})
    assert out.returncode == 0, f"tlpm {args}: {out.stderr}"
    return out.stdout


def cli_optimize(tmp_path, name):
    task, space = tmp_path / "task.toml", tmp_path / "space.toml"
    task.write_text(TASK)
    space.write_text(SPACE)
    out = tmp_path / name
    cli("design", "optimize", "--space", space, "--task", task, "--minimize", "stroke", "--maximize", "gci_task",
        "--constraint", "task_coverage>=0.5", "--population", 16, "--generations", 5, "--seed", 4, "--out", out)
    return task, space, out


def files(d):
    return {f: (d / f).read_bytes() for f in ("front.csv", "history.csv", "best.toml")}


def test_evaluate_equals_the_cli(tmp_path):
    (tmp_path / "task.toml").write_text(TASK)
    (tmp_path / "d.csv").write_text("L,h,alpha2_deg\n300,590,90\n250,520,95\n-5,590,90\n280,560,100\n")
    text = cli("design", "evaluate", "--task", tmp_path / "task.toml", "--input", tmp_path / "d.csv")
    rows = list(csv.DictReader(io.StringIO(text)))
    designs = {"L": [300.0, 250.0, -5.0, 280.0], "h": [590.0, 520.0, 590.0, 560.0], "alpha2_deg": [90.0, 95.0, 90.0, 100.0]}
    task = tlpm.design.Task.load(tmp_path / "task.toml")
    got = tlpm.design.evaluate(designs, task)
    assert got["status"][:2] == ["ok", "ok"] and got["status"][2].startswith("invalid: ") and "`L`" in got["status"][2]
    for name in task.index_names:
        want = np.array([float(r[name]) for r in rows])
        assert np.array_equal(got[name], want, equal_nan=True), name
    assert [r["status"] for r in rows] == got["status"]
    # (keys, rows) and a pool of processes give the same; the task pickles with its poses.
    again = pickle.loads(pickle.dumps(task))
    assert len(again) == len(task) == 64 * 5 and again.poses == task.poses
    keys = list(designs)
    arr = np.array([designs[k] for k in keys]).T
    # Spawned workers: a forked child of a process whose Rust thread pool has started would
    # find the pool's threads missing.
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        pooled = tlpm.design.evaluate((keys, arr), task, executor=pool, chunk=1)
    for k in got:
        if k != "status":
            assert np.array_equal(pooled[k], got[k], equal_nan=True), k
    assert pooled["status"] == got["status"]
    with pytest.raises(ValueError, match="not a geometry key"):
        tlpm.design.evaluate({"Q": [1.0]}, task)
    with pytest.raises(ValueError, match="positions"):
        tlpm.design.Task.from_toml("kappa_max = 100")


def test_optimize_in_process_writes_the_clis_files(tmp_path):
    task, space, out = cli_optimize(tmp_path, "cli")
    r = tlpm.design.optimize(space, task, out=tmp_path / "py", **ARGS)
    assert files(out) == files(tmp_path / "py")
    assert r.best == tlpm.Geometry.load(out / "best.toml")
    front = list(csv.DictReader(io.StringIO((out / "front.csv").read_text())))
    assert len(r.front["L"]) == len(front)
    assert np.array_equal(r.front["stroke"], [float(x["stroke"]) for x in front])
    assert list(r.history["generation"]) == list(range(6))
    assert set(r.knee) == {"L", "h", "alpha2_deg"}
    with pytest.raises(ValueError, match="not an index"):
        tlpm.design.optimize(space, task, minimize=["speed"], generations=1, population=8)
    with pytest.raises(ValueError, match="no feasible design"):
        tlpm.design.optimize(space, task, minimize=["stroke"], constraints=["task_coverage>=1.5"],
                             population=8, generations=1, out=tmp_path / "none")


@pytest.fixture
def cluster():
    distributed = pytest.importorskip("distributed")
    lc = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_port=0, worker_dashboard_address=None,
                                  silence_logs=50)
    client = distributed.Client(lc)
    try:
        client.wait_for_workers(2, timeout=60)
        yield client
    finally:
        client.close(timeout=20)
        lc.close(timeout=20)


def test_optimize_on_a_dask_cluster_survives_a_killed_worker(tmp_path, cluster):
    task, space, out = cli_optimize(tmp_path, "cli")
    r = tlpm.design.optimize(space, task, executor=cluster, out=tmp_path / "dask", **ARGS)
    assert files(out) == files(tmp_path / "dask")
    # A worker killed while it evaluates a chunk: the scheduler resubmits the chunk elsewhere
    # (or our retry does), and the files do not change. Chunks of one slow design each (a big
    # task) keep the workers busy long enough to be caught mid-chunk.
    big = tlpm.design.Task.from_toml(TASK.replace("resolution = 4", "resolution = 14"))
    want = tlpm.design.optimize(space, big, out=tmp_path / "big-local", **ARGS)
    pids = cluster.run(os.getpid)
    victim_addr, victim = sorted(pids.items())[0]
    killed = threading.Event()

    def killer():
        deadline = time.time() + 120
        while time.time() < deadline and not killed.is_set():
            busy = cluster.processing()
            if busy.get(victim_addr):
                os.kill(victim, signal.SIGKILL)
                killed.set()
                return
            time.sleep(0.002)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    got = tlpm.design.optimize(space, big, executor=cluster, chunk=1, out=tmp_path / "big-dask", **ARGS)
    t.join(timeout=5)
    assert killed.is_set(), "the worker was killed mid-generation"
    assert files(tmp_path / "big-local") == files(tmp_path / "big-dask")
    assert np.array_equal(got.front["gci_task"], want.front["gci_task"])
    assert r.best is not None
