"""Fixtures: the real `tlpm-server` binary, one private service per test."""

import json
import os
import pathlib
import queue
import signal
import subprocess
import threading
import uuid

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
VECTORS = REPO / "tests" / "vectors"
BIN_DIR = pathlib.Path(os.environ.get("TLPM_BIN_DIR", REPO / "target" / "release"))


def geometry_toml(geometry, tmp_path):
    """The geometry file of a vector file's `geometry` object, as `tlpm verify --print-geometry`
    writes it (the converter the Rust tests use too)."""
    d = tmp_path / "vector-geometry"
    d.mkdir(exist_ok=True)
    (d / "ik.json").write_text(json.dumps({"geometry": geometry, "cases": []}))
    out = subprocess.run([str(BIN_DIR / "tlpm"), "verify", str(d), "--ops", "ik", "--print-geometry"],
                         capture_output=True, text=True, timeout=60)
    if out.returncode != 0:
        pytest.fail(f"tlpm verify --print-geometry: {out.stderr}")
    return out.stdout


def spawn_ready(cmd, what):
    """Starts `cmd` (standard error discarded) and waits, at most 20 s, for its `ready` line."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l) for l in proc.stdout], daemon=True).start()
    try:
        line = lines.get(timeout=20)
    except queue.Empty:
        proc.kill()
        pytest.fail(f"{what} did not print its ready line")
    assert line.startswith("ready"), line
    return proc


class Server:
    """A running `tlpm-server` on a private service; stopped with SIGTERM (or killed)."""

    def __init__(self, tmp_path, geometry=None, extra=()):
        self.service = f"pytest-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        exe = BIN_DIR / "tlpm-server"
        if not exe.exists():
            pytest.fail(f"{exe} is missing: run `cargo build --release` first (or set TLPM_BIN_DIR)")
        cmd = [str(exe), "--service", self.service, "--stats-secs", "0", *extra]
        if geometry is not None:
            path = tmp_path / "geometry.toml"
            path.write_text(geometry_toml(geometry, tmp_path))
            cmd += ["--geometry", str(path)]
        self.proc = spawn_ready(cmd, "tlpm-server")

    def kill9(self):
        self.proc.kill()
        self.proc.wait()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill9()


@pytest.fixture
def make_server(tmp_path):
    """`make_server(geometry=None, extra=())` starts a server; all are stopped afterwards."""
    servers = []

    def make(geometry=None, extra=()):
        s = Server(tmp_path, geometry, extra)
        servers.append(s)
        return s

    yield make
    for s in servers:
        s.stop()


@pytest.fixture
def server(make_server):
    """A server on the embedded default geometry."""
    return make_server()


def free_port():
    """A free TCP port on 127.0.0.1 (bound and released)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Gateway:
    """A running `tlpm-gateway` for `service` on a loopback port (or on `endpoint`, a
    `unixsock-stream/PATH` say); stopped with SIGTERM."""

    def __init__(self, service, extra=(), endpoint=None):
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        exe = BIN_DIR / "tlpm-gateway"
        cmd = [str(exe), "--service", service, "--listen", self.endpoint, *extra]
        self.proc = spawn_ready(cmd, "tlpm-gateway")

    kill9 = Server.kill9
    stop = Server.stop


@pytest.fixture
def make_gateway():
    """`make_gateway(service, extra=(), endpoint=None)` starts a gateway; all are stopped
    afterwards."""
    gateways = []

    def make(service, extra=(), endpoint=None):
        g = Gateway(service, extra, endpoint)
        gateways.append(g)
        return g

    yield make
    for g in gateways:
        g.stop()
