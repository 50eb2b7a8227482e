"""`tlpm.Local` against the Rust in-process kernel, in one run (docs/benchmarks.md):

- IK at n = 4096: Local.ik's throughput / the Rust kernel's (`Kernel::run` on SoA columns);
- IK at n = 1: Local.ik's time per call minus the Rust kernel's;
- two Python threads each calling Local.ik on 4096-pose batches / one thread, beside the same
  ratio of the Rust kernel alone (two threads at once / one: what the machine allows).

Medians of `--repeats` timings. Run: python python/bench_local.py [--repeats 7]
"""

import argparse
import pathlib
import statistics
import sys
import threading
import time

# The installed package, not the source folder beside this script (it has no native module).
sys.path = [p for p in sys.path if pathlib.Path(p or ".").resolve() != pathlib.Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

import tlpm  # noqa: E402
from tlpm import _native  # noqa: E402


def timed(fn, calls):
    t = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t) / calls


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    c = tlpm.Local()
    rng = np.random.default_rng(7)
    big = np.tile([0.0, 0.0, 100.0, 1.0, 0.0, 0.0, 0.0], (4096, 1))
    big[:, :3] += rng.uniform(-120, 120, (4096, 3))
    one = big[:1].copy()
    out_big, out_one = c.ik(big), c.ik(one)
    rows = []
    for _ in range(a.repeats):
        rust_big = _native.kernel_seconds("ik", 4096, 200, 1)
        py_big = timed(lambda: c.ik(big, out=out_big), 200)
        rust_one = _native.kernel_seconds("ik", 1, 20000, 1)
        py_one = timed(lambda: c.ik(one, out=out_one), 20000)
        py_one_alloc = timed(lambda: c.ik(one), 20000)
        # Two threads, each its own output arrays, against one thread doing the same calls.
        calls = 300
        single = timed(lambda: c.ik(big, out=out_big), calls)
        outs = [c.ik(big), c.ik(big)]
        spans = []

        def work(k):
            t = time.perf_counter()
            for _ in range(calls):
                c.ik(big, out=outs[k])
            spans.append(time.perf_counter() - t)

        t0 = time.perf_counter()
        ts = [threading.Thread(target=work, args=(k,)) for k in range(2)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        both = time.perf_counter() - t0
        # The machine's ceiling: the Rust kernel alone in two threads at once / one (each
        # thread times its own calls; the GIL is released while it runs).
        per = []
        ks = [threading.Thread(target=lambda: per.append(_native.kernel_seconds("ik", 4096, calls, 1)))
              for _ in range(2)]
        for t in ks:
            t.start()
        for t in ks:
            t.join()
        rust_two = rust_big / statistics.mean(per) * 2
        rows.append((rust_big, py_big, rust_one, py_one, py_one_alloc, (2 * calls * single) / both, rust_two))
    med = [statistics.median(col) for col in zip(*rows)]
    rust_big, py_big, rust_one, py_one, py_one_alloc, scaling, rust_two = med
    print(f"ik n=4096: Rust kernel {4096 / rust_big / 1e6:.1f} M poses/s, Local.ik {4096 / py_big / 1e6:.1f} M poses/s: "
          f"ratio {rust_big / py_big:.2f} (target >= 0.9)")
    print(f"ik n=1: Rust kernel {rust_one * 1e6:.3f} us, Local.ik {py_one * 1e6:.3f} us with out=, "
          f"{py_one_alloc * 1e6:.3f} us allocating: +{(py_one - rust_one) * 1e6:.3f} / +{(py_one_alloc - rust_one) * 1e6:.3f} us (target <= 1)")
    print(f"two threads / one, n=4096: {scaling:.2f}x (target >= 1.7); the Rust kernel alone in two threads: "
          f"{rust_two:.2f}x")
    print(f"(medians of {a.repeats} runs; per run: " + "; ".join(
        f"{r[1] and r[0] / r[1]:.2f} {1e6 * (r[3] - r[2]):.2f}us {r[5]:.2f}x/{r[6]:.2f}x" for r in rows) + ")")


if __name__ == "__main__":
    main()
