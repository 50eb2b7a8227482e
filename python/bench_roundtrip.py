"""Round trips from Python next to the Rust client, in the same run, against one server.

    python python/bench_roundtrip.py [--bin-dir target/release] [--json]

Starts a private `tlpm-server`, then measures, after a warm-up:
- `python-ik` for n = 1 and 4096 (`tlpm.Client.ik`: validation, one copy in, one copy out);
- `python-raw` for n = 1: the bare iceoryx2 Python calls of one request (loan, header,
  send, notify, poll, release; no numpy, no checks), the floor for any Python client;
- `python-ik-periodic` for n = 1: one call every `--period-us` (absolute deadlines, as a
  controller calls; 3 000 calls after 50 to let the server learn the rhythm);
- the Rust client's `server-ik` / `server-ik-in-place` (`tlpm bench --json`).
Prints p50/p99/p99.9 in µs and the Python/Rust ratio of the p50s.
"""

import argparse
import ctypes
import json
import pathlib
import subprocess
import sys
import time
import uuid

import numpy as np

import tlpm
from tlpm._protocol import MAGIC, PROTOCOL_VERSION, RequestHeader


def percentiles(t):
    t = sorted(t)
    q = lambda p: t[min(len(t) - 1, int(len(t) * p))]  # noqa: E731
    return {"p50_ns": q(0.5), "p99_ns": q(0.99), "p999_ns": q(0.999), "max_ns": t[-1]}


def time_calls(f, iters):
    for _ in range(iters // 10 + 1):
        f()
    pc = time.perf_counter_ns
    out = []
    for _ in range(iters):
        t0 = pc()
        f()
        out.append(pc() - t0)
    return out


def periodic_calls(f, period_s, calls, warm=50):
    """Round trips of `f()` called every `period_s` on absolute deadlines."""
    pc = time.perf_counter_ns
    out = []
    start = time.perf_counter()
    for k in range(warm + calls):
        wait = start + k * period_s - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        t0 = pc()
        f()
        if k >= warm:
            out.append(pc() - t0)
    return out


def raw_call(c):
    """One IK request of one pose with the bare iceoryx2 calls (the client's ports)."""
    req = c._loan(7)
    cols = np.frombuffer((ctypes.c_double * 7).from_address(req.payload_ptr))
    cols[:] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    c._sequence += 1
    h = RequestHeader.from_address(req.user_header_ptr)
    h.magic, h.version, h.op, h.count = MAGIC, PROTOCOL_VERSION, 1, 1
    h.sequence, h.fingerprint, h.wake_id = c._sequence, 0, c.wake_id
    h.cpu, h.options = 0, 0
    pending = getattr(req, "__assume_init")().send()
    c._notifier.notify()
    while (resp := pending.receive()) is None:
        pass
    resp.delete()
    pending.delete()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin-dir", default=str(pathlib.Path(__file__).resolve().parents[1] / "target" / "release"))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--period-us", default="1000,10000", help="periods of the periodic case (µs, comma-separated; empty: none)")
    ap.add_argument("--calls", type=int, default=3000, help="calls per periodic case")
    a = ap.parse_args()
    bin_dir = pathlib.Path(a.bin_dir)
    service = f"pybench-{uuid.uuid4().hex[:8]}"
    srv = subprocess.Popen(
        [str(bin_dir / "tlpm-server"), "--service", service, "--stats-secs", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert srv.stdout.readline().startswith("ready")
        rows = []
        with tlpm.Client(service) as c:
            for n, iters in ((1, 20_000), (4096, 1_000)):
                iters = max(10, int(iters * a.scale))
                poses = np.zeros((n, 7))
                poses[:, 3] = 1.0
                poses[:, :3] = np.linspace(-50, 50, n)[:, None]
                rows.append({"name": "python-ik", "batch": n, **percentiles(time_calls(lambda: c.ik(poses), iters))})
                if n == 1:
                    rows.append({"name": "python-raw", "batch": 1, **percentiles(time_calls(lambda: raw_call(c), iters))})
                    for p in [int(v) for v in a.period_us.split(",") if v.strip()]:
                        t = periodic_calls(lambda: c.ik(poses), p * 1e-6, a.calls)
                        rows.append({"name": "python-ik-periodic", "batch": 1, "period_us": p, **percentiles(t)})
        rust = subprocess.run(
            [str(bin_dir / "tlpm"), "bench", "--service", service, "--sizes", "1,4096", "--json", "--scale", str(a.scale)],
            capture_output=True,
            text=True,
            check=True,
        )
        for r in json.loads(rust.stdout):
            if r["name"] in ("server-ik", "server-ik-in-place"):
                rows.append({k: r[k] for k in ("name", "batch", "p50_ns", "p99_ns", "p999_ns", "max_ns")})
    finally:
        srv.terminate()
        srv.wait()
    for r in rows:
        r.setdefault("period_us", 0)
        r["poses_per_s"] = r["batch"] / (r["p50_ns"] * 1e-9) if r["period_us"] == 0 else 1e6 / r["period_us"]
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'name':<20} {'batch':>6} {'period':>7} {'p50_us':>9} {'p99_us':>9} {'p999_us':>9} {'poses/s':>12}")
    for r in rows:
        print(
            f"{r['name']:<20} {r['batch']:>6} {r['period_us']:>7} {r['p50_ns'] / 1e3:>9.2f} {r['p99_ns'] / 1e3:>9.2f} "
            f"{r['p999_ns'] / 1e3:>9.2f} {r['poses_per_s']:>12.0f}"
        )
    by = {(r["name"], r["batch"]): r["p50_ns"] for r in rows}
    for n in (1, 4096):
        if ("python-ik", n) in by and ("server-ik", n) in by:
            print(f"n={n}: python-ik p50 / rust server-ik p50 = {by[('python-ik', n)] / by[('server-ik', n)]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
