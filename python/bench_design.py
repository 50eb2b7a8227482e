"""Design evaluation throughput (docs/benchmarks.md, "Design"): designs/s of
`tlpm.design.evaluate` on a 1000-pose task (a 10³ box, one orientation), on a
`dask.distributed.LocalCluster` of one worker process and of two (one thread each, the Rust
pool of each worker held to one thread), in one run; the ratio two / one is the issue's
target (≥ 1.6). Loopback only, no dashboard.

Run: python python/bench_design.py [--designs 4096] [--chunk 256] [--repeats 3]
"""

import argparse
import pathlib
import statistics
import sys
import time

sys.path = [p for p in sys.path if pathlib.Path(p or ".").resolve() != pathlib.Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from distributed import Client, LocalCluster  # noqa: E402

import tlpm  # noqa: E402

TASK = "[positions]\nbox = { min = [-100, -100, 50], max = [100, 100, 200], resolution = 10 }\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--designs", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=256)
    a = ap.parse_args()
    task = tlpm.design.Task.from_toml(TASK)
    rng = np.random.default_rng(1)
    designs = {"L": rng.uniform(220, 380, a.designs), "h": rng.uniform(480, 650, a.designs),
               "alpha2_deg": rng.uniform(70, 110, a.designs)}
    rates = {}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, worker_dashboard_address=None, silence_logs=50,
                          env={"RAYON_NUM_THREADS": "1"}) as lc, Client(lc) as client:
            client.wait_for_workers(workers, timeout=60)
            tlpm.design.evaluate({k: v[:64] for k, v in designs.items()}, task, executor=client, chunk=a.chunk)  # warm
            times = []
            for _ in range(a.repeats):
                t = time.perf_counter()
                tlpm.design.evaluate(designs, task, executor=client, chunk=a.chunk)
                times.append(time.perf_counter() - t)
            rates[workers] = a.designs / statistics.median(times)
    print(f"design evaluate, 1000-pose task, {a.designs} designs in chunks of {a.chunk}: "
          f"1 Dask worker {rates[1]:.0f} designs/s, 2 workers {rates[2]:.0f} designs/s: {rates[2] / rates[1]:.2f}x "
          f"(target >= 1.6; medians of {a.repeats})")


if __name__ == "__main__":
    main()
