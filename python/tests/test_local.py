"""`tlpm.Local` (the native module) against the real server and the CLI: every vector set
(framed included) bit for bit through `tlpm.Client`, IK against `tlpm ik --local`, working
modes, the workspace and map reports against the commands' `--json`, bad input, `out=`, the
GIL released, and the geometry's loading and errors."""

import json
import math
import pickle
import subprocess
import threading
import time

import numpy as np
import pytest

import tlpm
from conftest import BIN_DIR, VECTORS, geometry_toml

SETS = ["default", "alt", "perlimb", "framed"]


def vector_geometry(vset):
    """The geometry dict of a set (`framed`: perlimb's with world and tool frames)."""
    name = "perlimb" if vset == "framed" else vset
    g = json.loads((VECTORS / name / "ik.json").read_text())["geometry"]
    if vset == "framed":
        base = [3.0, -2.0, 5.0, math.cos(0.02), math.sin(0.02), 0.0, 0.0]
        tool = [1.5, 0.5, 4.0, math.cos(0.01), 0.0, 0.0, math.sin(0.01)]
        g = dict(g, frame={"base_in_world": {"position": base[:3], "orientation": base[3:]},
                           "tool": {"position": tool[:3], "orientation": tool[3:]}})
    return name, g


def vector_inputs(name):
    """The poses and joint values of every case of a set's four files."""
    load = lambda f: json.loads((VECTORS / name / f).read_text())["cases"]
    poses = [k["pose"] for f in ("ik.json", "jacobian.json", "interference.json") for k in load(f)]
    inputs = [k["l"] + k["phi"] for k in load("fk.json")]
    return np.array(poses, dtype=np.float64), np.array(inputs, dtype=np.float64)


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == np.float64:
        return a.shape == b.shape and np.array_equal(a.view(np.uint64), np.ascontiguousarray(b).view(np.uint64))
    return a.shape == b.shape and np.array_equal(a, b)


def results_equal(x, y):
    return all(same_bits(a, b) for a, b in zip(x, y)) and len(x) == len(y)


@pytest.mark.parametrize("vset", SETS)
def test_local_equals_the_client_bit_for_bit_on_every_vector_set(make_server, tmp_path, vset):
    name, gdict = vector_geometry(vset)
    srv = make_server(gdict)
    g = tlpm.Geometry.from_toml(geometry_toml(gdict, tmp_path))
    poses, inputs = vector_inputs(name)
    with tlpm.Client(srv.service) as c, tlpm.Local(g) as loc:
        assert c.info()["fingerprint"] == loc.info()["fingerprint"] == int(g.fingerprint, 16)
        assert c.info()["geometry"] == loc.info()["geometry"]
        # World TCP poses of the framed set: the vector poses taken through the frames would be
        # the exact ones; the vector poses themselves test the same road.
        assert results_equal(c.ik(poses), loc.ik(poses))
        assert results_equal(c.ik(poses, modes=(1, -1, 1)), loc.ik(poses, modes=(1, -1, 1)))
        assert results_equal(c.fk(inputs), loc.fk(inputs))
        hints = c.fk(inputs).poses[:, 0, :].copy()
        assert results_equal(c.fk(inputs, hint=hints), loc.fk(inputs, hint=hints))
        assert results_equal(c.jacobian(poses), loc.jacobian(poses))
        assert results_equal(c.check(poses), loc.check(poses))
        st = loc.ik(poses)[2]
        assert (st == 0).any(), "some poses are reachable"


def test_local_ik_equals_the_cli_and_modes_honour_frames(tmp_path):
    """Against `tlpm ik --local` (the Rust in-process path) on the framed geometry, with and
    without `--modes`: the CSV's shortest round-trip floats parse back to the same bits."""
    _, gdict = vector_geometry("framed")
    text = geometry_toml(gdict, tmp_path)
    path = tmp_path / "framed.toml"
    path.write_text(text)
    g = tlpm.Geometry.load(str(path))
    assert g.fingerprint == tlpm.Geometry.from_toml(g.to_toml()).fingerprint
    info = subprocess.run([str(BIN_DIR / "tlpm"), "info", "--local", "--geometry", str(path), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert json.loads(info.stdout)["fingerprint"] == g.fingerprint
    poses, _ = vector_inputs("perlimb")
    csv = "x,y,z,qw,qx,qy,qz\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in poses) + "\n"
    for modes in (None, (1, -1, 1)):
        args = [str(BIN_DIR / "tlpm"), "ik", "--local", "--geometry", str(path)]
        if modes:
            args.append("--modes=" + ",".join(map(str, modes)))
        out = subprocess.run(args, input=csv, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        rows = [line.split(",") for line in out.stdout.splitlines()[1:]]
        want = np.array([[float(v) for v in r[:6]] for r in rows])
        l, phi, st = tlpm.Local(g).ik(poses, modes=modes)
        got = np.hstack([l, phi])
        assert np.array_equal(np.isnan(got), np.isnan(want))
        assert same_bits(np.where(np.isnan(got), 0, got), np.where(np.isnan(want), 0, want)), modes
        assert [str(tlpm.Status(int(s))) for s in st] == [r[6] for r in rows]


def test_the_workspace_and_a_map_equal_the_commands_json(tmp_path):
    g = tlpm.Geometry.default()
    args = ["--resolution", "24", "--tilt-deg", "10", "--tilt-dirs", "4", "--kappa-max", "80"]
    out = subprocess.run([str(BIN_DIR / "tlpm"), "workspace", "--local", "--json", *args],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    want = json.loads(out.stdout)
    w = tlpm.workspace(g, resolution=24, tilt_deg=10, tilt_dirs=4, kappa_max=80, cells=True)
    assert w.report == want
    assert w.usable_volume_m3 == want["usable_volume_m3"] and w.gci == want["gci"]
    assert w.cell_class.shape == (24, 24, 24) and int(w.usable.sum()) == want["usable_cells"]
    assert int(w.reachable.sum()) == want["reachable_cells"] and len(w.x) == 24
    assert np.isnan(w.kappa_jdir[~w.reachable]).all()
    margs = ["--plane", "z=0", "--index", "kappa-jdir", "--resolution", "30", "--gci-resolution", "12"]
    out = subprocess.run([str(BIN_DIR / "tlpm"), "map", "--local", "--json", *margs],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    m = tlpm.map_plane(g, plane="z=0", index="kappa-jdir", resolution=30, gci_resolution=12)
    assert m.report == json.loads(out.stdout)
    assert m.values.shape == (30, 30) and int(m.usable.sum()) == m.usable_cells
    with pytest.raises(ValueError, match="resolution"):
        tlpm.workspace(g, resolution=0)
    with pytest.raises(ValueError, match="unit quaternion"):
        tlpm.workspace(g, resolution=5, orientation=(1, 1, 0, 0))
    with pytest.raises(ValueError, match="unknown axis"):
        tlpm.map_plane(g, plane="w=3")
    with pytest.raises(ValueError, match="unknown index"):
        tlpm.map_plane(g, index="nope")


def test_bad_input_is_a_clear_error_and_bad_rows_get_their_status():
    c = tlpm.Local()
    p = np.array([[10.0, 20.0, 30.0, 1, 0, 0, 0], [np.nan, 0, 0, 1, 0, 0, 0], [0, 0, 0, 2.0, 0, 0, 0]])
    with pytest.raises(TypeError, match="float64"):
        c.ik(p.astype(np.float32))
    with pytest.raises(TypeError, match="numpy array"):
        c.ik(p.tolist())
    with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
        c.ik(p[:, :6].copy())
    with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
        c.ik(p[0])
    with pytest.raises(ValueError, match="C-contiguous"):
        c.ik(np.asfortranarray(p))
    with pytest.raises(ValueError, match="C-contiguous"):
        c.jacobian(np.tile(p, (1, 2))[:, ::2])
    with pytest.raises(ValueError, match="rows for 3 inputs"):
        c.fk(np.zeros((3, 6)), hint=p[:2].copy())
    with pytest.raises(ValueError, match="1 or -1"):
        c.ik(p, modes=(1, 2, 1))
    with pytest.raises((TypeError, ValueError)):
        c.ik(p, modes=(1, 1))
    l, phi, st = c.ik(p)
    assert st[0] == 0 and tlpm.Status.INVALID_INPUT in tlpm.Status(int(st[1]))
    assert tlpm.Status.INVALID_INPUT in tlpm.Status(int(st[2])) and np.isnan(l[1]).all()
    empty = c.ik(np.zeros((0, 7)))
    assert [a.shape for a in empty] == [(0, 3), (0, 3), (0,)]
    # A geometry file: missing, garbled, a bad value (its key named).
    with pytest.raises(tlpm.GeometryError, match="cannot read") as e:
        tlpm.Geometry.load("/nonexistent/robot.toml")
    assert e.value.key == ""
    with pytest.raises(tlpm.GeometryError) as e:
        tlpm.Geometry.from_toml("L = [1, 2")
    assert isinstance(e.value, tlpm.TlpmError)
    with pytest.raises(tlpm.GeometryError, match="`r1`") as e:
        tlpm.Geometry.from_toml("r1 = -5.0")
    assert e.value.key == "r1"


def test_out_reuses_the_arrays_and_checks_them():
    c = tlpm.Local()
    rng = np.random.default_rng(3)
    p = np.tile([0.0, 0.0, 100.0, 1.0, 0.0, 0.0, 0.0], (50, 1)) + np.hstack([rng.normal(0, 30, (50, 3)), np.zeros((50, 4))])
    first = c.ik(p)
    again = c.ik(p * 0.5 + np.array([0, 0, 0, 0.5, 0, 0, 0]), out=first)
    assert all(a is b for a, b in zip(first, again))
    assert results_equal(again, c.ik(p * 0.5 + np.array([0, 0, 0, 0.5, 0, 0, 0])))
    jr = c.jacobian(p)
    assert c.jacobian(p, out=jr).J is jr.J
    with pytest.raises(ValueError, match="shape"):
        c.ik(p[:10].copy(), out=first)
    with pytest.raises(TypeError, match="dtype"):
        c.ik(p, out=(first[0], first[1], first[2].astype(np.int64)))
    with pytest.raises(ValueError, match="3 arrays"):
        c.ik(p, out=first[:2])


def test_calls_release_the_gil():
    """While a native call computes, another Python thread runs: a counting thread advances
    during one all-solution FK call of 3000 rows (several ms) and during a workspace sample.
    With the GIL held it could not advance at all. (The two-thread throughput is measured in
    python/bench_local.py, not here.)"""
    c = tlpm.Local()
    inputs = np.zeros((3000, 6))
    state = {"count": 0, "stop": False}

    def count():
        while not state["stop"]:
            state["count"] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.01)
        for call in (lambda: c.fk(inputs), lambda: tlpm.workspace(resolution=30)):
            before = state["count"]
            call()
            advanced = state["count"] - before
            assert advanced > 100, f"the other thread advanced {advanced} times during the call"
    finally:
        state["stop"] = True
        t.join()


def test_geometry_pickles_and_compares():
    g = tlpm.Geometry.from_toml("L = 280.0\nmodes = [1, -1, 1]\n")
    back = pickle.loads(pickle.dumps(g))
    assert back == g and back.fingerprint == g.fingerprint and hash(back) == hash(g)
    assert g != tlpm.Geometry.default()
    assert tlpm.Local(g).info()["geometry"]["modes"] == [1, -1, 1]
