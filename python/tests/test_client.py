"""The Python client against the real `tlpm-server`: reference vectors on both public
geometries, input validation, flags, chunking, the iceoryx2 Python traps, server gone."""

import ctypes
import json
import math
import subprocess
import threading
import time

import iceoryx2 as iox2
import numpy as np
import pytest

import tlpm
from tlpm._protocol import MAGIC, PROTOCOL_VERSION, RequestHeader, ResponseHeader, service_name

from conftest import VECTORS

SETS = ["default", "alt", "perlimb"]


def vectors(name, file):
    return json.loads((VECTORS / name / file).read_text())


def angdiff(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("vset", SETS)
def test_ik_matches_the_reference_vectors(make_server, vset):
    vec = vectors(vset, "ik.json")
    srv = make_server(vec["geometry"])
    with tlpm.Client(srv.service) as c:
        cases = vec["cases"]
        l, phi, st = c.ik(np.array([k["pose"] for k in cases]))
        assert l.shape == (len(cases), 3) and phi.shape == (len(cases), 3) and st.shape == (len(cases),)
        for i, k in enumerate(cases):
            flags = tlpm.Status(int(st[i]))
            assert np.max(np.abs(l[i] - k["l"])) <= 1e-7, i
            if k["orientation_reachable"]:
                assert np.max(angdiff(phi[i], np.array(k["phi"]))) <= 1e-9, i
                assert tlpm.Status.UNREACHABLE not in flags
            else:
                assert tlpm.Status.UNREACHABLE in flags
            assert (tlpm.Status.OUT_OF_STROKE in flags) == (not k["stroke_ok"]), i


def quat_close(a, b, tol):
    return min(np.max(np.abs(a - b)), np.max(np.abs(a + b))) <= tol


@pytest.mark.parametrize("vset", SETS)
def test_fk_all_finds_every_reference_solution(make_server, vset):
    vec = vectors(vset, "fk.json")
    srv = make_server(vec["geometry"])
    with tlpm.Client(srv.service) as c:
        cases = vec["cases"]
        sol = c.fk(np.array([k["l"] + k["phi"] for k in cases]))
        assert sol.poses.shape == (len(cases), 16, 7) and sol.slot_status.shape == (len(cases), 16)
        for i, k in enumerate(cases):
            used = [s for s in range(16) if not sol.slot_status[i, s] & tlpm.Status.NO_ASSEMBLY]
            assert len(used) == len(k["solutions"]), i
            for want in k["solutions"]:
                slots = range(0, 8) if want["branch"] == "up" else range(8, 16)
                hits = [
                    s
                    for s in slots
                    if s in used
                    and np.max(np.abs(sol.poses[i, s, :3] - want["pose"][:3])) <= 1e-6
                    and quat_close(sol.poses[i, s, 3:], np.array(want["pose"][3:]), 1e-7)
                ]
                assert hits, f"case {i}: solution {want} not found"
            if not k["solutions"]:
                assert sol.status[i] & tlpm.Status.NO_ASSEMBLY


@pytest.mark.parametrize("vset", SETS)
def test_jacobian_matches_the_reference_vectors(make_server, vset):
    vec = vectors(vset, "jacobian.json")
    srv = make_server(vec["geometry"])
    with tlpm.Client(srv.service) as c:
        cases = vec["cases"]
        jr = c.jacobian(np.array([k["pose"] for k in cases]))
        assert jr.J.shape == (len(cases), 6, 6)
        for i, k in enumerate(cases):
            if "J" in k:
                J = np.array(k["J"])
                assert np.max(np.abs(jr.J[i] - J)) <= 1e-6 * np.max(np.abs(J)), i
            for got, key in ((jr.det_jdir, "det_Jdir"), (jr.det_d, "det_D"), (jr.det_b, "det_B")):
                assert abs(got[i] - k[key]) <= 1e-6 * max(1.0, abs(k[key])), (i, key)
            if abs(k["det_Jdir"]) > 1e-6:
                assert abs(jr.cond_jdir[i] - k["cond_Jdir"]) <= 1e-6 * k["cond_Jdir"], i


@pytest.mark.parametrize("vset", SETS)
def test_check_matches_the_reference_vectors(make_server, vset):
    vec = vectors(vset, "interference.json")
    srv = make_server(vec["geometry"])
    with tlpm.Client(srv.service) as c:
        cases = vec["cases"]
        r = c.check(np.array([k["pose"] for k in cases]))
        for i, k in enumerate(cases):
            assert np.max(angdiff(r.theta1[i], np.array(k["theta1"]))) <= 1e-9, i
            assert np.max(angdiff(r.theta2[i], np.array(k["theta2"]))) <= 1e-9, i
            for got, key in ((r.dz, "Dz"), (r.ds, "Ds"), (r.dzs, "Dzs")):
                assert np.max(np.abs(got[i] - k[key])) <= 1e-7, (i, key)
            assert bool(r.angle_ok[i]) == k["angle_ok"] and bool(r.distance_ok[i]) == k["distance_ok"], i


@pytest.mark.parametrize("vset", ["alt", "perlimb"])
def test_info_states_the_servers_geometry(make_server, vset):
    vec = vectors(vset, "ik.json")
    srv = make_server(vec["geometry"])
    with tlpm.Client(srv.service) as c:
        info = c.info()
        g = info["geometry"]
        for key, want in vec["geometry"].items():
            # A scalar in the vector file is every limb's value; INFO lists all three.
            assert np.allclose(g[key], want, rtol=1e-12, atol=1e-12), key
        assert info["max_batch"] == tlpm.MAX_BATCH and info["protocol_version"] == 5
        assert info["fingerprint"] != 0
        if vset == "perlimb":
            assert g["L"] == [300.0, 310.0, 295.0] and g["l_offset"] == [1.5, -2.0, 0.5]


def test_frames_reach_the_python_client_and_its_answers_equal_the_cli(make_server, tmp_path):
    """A served geometry with world and tool frames: INFO states them, and IK of world TCP
    poses through the Python client equals `tlpm ik --local` with the same file, bit for bit."""
    from conftest import BIN_DIR, geometry_toml
    vec = vectors("default", "ik.json")
    base = [120.0, -40.0, 300.0, math.cos(0.3), 0.0, 0.0, math.sin(0.3)]
    tool = [0.0, 5.0, 60.0, math.cos(0.05), math.sin(0.05), 0.0, 0.0]
    geometry = dict(vec["geometry"], frame={
        "base_in_world": {"position": base[:3], "orientation": base[3:]},
        "tool": {"position": tool[:3], "orientation": tool[3:]},
    })
    srv = make_server(geometry)
    path = tmp_path / "framed.toml"
    path.write_text(geometry_toml(geometry, tmp_path))
    poses = np.array([[120.0 + dx, -40.0 + dy, 360.0 + dz, math.cos(0.3), 0.0, 0.0, math.sin(0.3)]
                      for dx, dy, dz in [(0, 0, 0), (20, -10, 5), (-30, 15, 40), (1e4, 0, 0)]])
    with tlpm.Client(srv.service) as c:
        g = c.info()["geometry"]
        assert g["base_in_world"] == base and g["tool"] == tool
        l, phi, st = c.ik(poses)
    csv = "x,y,z,qw,qx,qy,qz\n" + "".join(",".join(repr(float(x)) for x in p) + "\n" for p in poses)
    out = subprocess.run([str(BIN_DIR / "tlpm"), "ik", "--local", "--geometry", str(path)], input=csv,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = [line.split(",") for line in out.stdout.strip().splitlines()[1:]]
    assert len(rows) == len(poses)
    for i, r in enumerate(rows[:3]):
        assert [float(x) for x in r[:6]] == list(l[i]) + list(phi[i]), i
    assert not st[:3].any() and st[3] != 0


def test_tracking_fk_returns_the_pose_from_a_nearby_hint(server):
    with tlpm.Client(server.service) as c:
        poses = np.array([[10.0, -20.0, 30.0, 1, 0, 0, 0], [0, 0, 50, math.cos(0.1), math.sin(0.1), 0, 0]])
        l, phi, st = c.ik(poses)
        assert not st.any()
        hint = poses.copy()
        hint[:, :3] += 0.5
        got, st = c.fk(np.ascontiguousarray(np.hstack([l, phi])), hint=hint)
        assert not st.any()
        assert np.max(np.abs(got[:, :3] - poses[:, :3])) < 1e-8
        assert all(quat_close(got[i, 3:], poses[i, 3:], 1e-9) for i in range(2))


def test_bad_rows_are_flagged_and_the_rest_answered(server):
    with tlpm.Client(server.service) as c:
        poses = np.array([[0, 0, 0, 1, 0, 0, 0], [np.nan, 0, 0, 1, 0, 0, 0], [0, 0, 0, 2, 0, 0, 0], [0, 0, np.inf, 1, 0, 0, 0]])
        l, phi, st = c.ik(poses)
        assert tlpm.Status(int(st[0])) == tlpm.Status.OK
        for i in (1, 2, 3):
            assert tlpm.Status.INVALID_INPUT in tlpm.Status(int(st[i])), i
        assert np.all(np.abs(l[0]) < 1e-12)
        assert str(tlpm.Status(int(st[1]))) == "invalid_input"
        assert str(tlpm.Status(0)) == "ok"
        assert str(tlpm.Status.OUT_OF_STROKE | tlpm.Status.UNREACHABLE) == "out_of_stroke|unreachable"


def test_inputs_are_validated_with_clear_errors(server):
    with tlpm.Client(server.service) as c:
        with pytest.raises(TypeError, match="numpy array"):
            c.ik([[0, 0, 0, 1, 0, 0, 0]])
        with pytest.raises(TypeError, match="float64"):
            c.ik(np.zeros((2, 7), dtype=np.float32))
        with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
            c.ik(np.zeros((2, 6)))
        with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
            c.jacobian(np.zeros(7))
        with pytest.raises(ValueError, match="C-contiguous"):
            c.check(np.zeros((7, 4)).T)
        with pytest.raises(ValueError, match="rows"):
            c.fk(np.zeros((2, 6)), hint=np.zeros((3, 7)))
        # The connection still works after refused inputs.
        l, phi, st = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
        assert st[0] == 0
        # An empty batch is an empty answer.
        l, phi, st = c.ik(np.zeros((0, 7)))
        assert l.shape == (0, 3) and st.shape == (0,)


def test_batches_above_the_wire_limit_are_chunked_and_equal_small_calls(server):
    rng = np.random.default_rng(3)
    n = 2 * tlpm.MAX_BATCH + 5
    poses = np.zeros((n, 7))
    poses[:, :3] = rng.uniform(-100, 100, (n, 3))
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = rng.uniform(0, 0.3, n)
    poses[:, 3] = np.cos(ang / 2)
    poses[:, 4:] = axis * np.sin(ang / 2)[:, None]
    with tlpm.Client(server.service) as c:
        l, phi, st = c.ik(poses)
        assert l.shape == (n, 3)
        for i in (0, tlpm.MAX_BATCH - 1, tlpm.MAX_BATCH, 2 * tlpm.MAX_BATCH, n - 1):
            l1, phi1, st1 = c.ik(np.ascontiguousarray(poses[i : i + 1]))
            assert np.array_equal(l1[0], l[i]) and np.array_equal(phi1[0], phi[i]) and st1[0] == st[i], i


def test_a_foreign_geometry_fingerprint_is_refused(server):
    with tlpm.Client(server.service) as c:
        c._fingerprint ^= 1
        with pytest.raises(tlpm.Refused) as e:
            c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
        assert e.value.code == tlpm.ErrorCode.GEOMETRY_MISMATCH


def test_the_iceoryx2_python_slice_traps_exist_and_the_client_avoids_them(server):
    """iceoryx2 0.10 Python: a response's `Slice.len()` (and its memoryview) counts bytes,
    not f64 (#1533), and `PendingResponse.payload()` raises for slice payloads. The client
    reads the element count from the sample header and never calls `PendingResponse.payload`;
    this test shows both traps on the raw API, then the client's right answer."""
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    svc = (
        node.service_builder(iox2.ServiceName.new(service_name(server.service)))
        .request_response(iox2.Slice[ctypes.c_double], iox2.Slice[ctypes.c_double])
        .request_header(RequestHeader)
        .response_header(ResponseHeader)
        .open()
    )
    port = svc.client_builder().initial_max_slice_len(64).create()
    n = 3
    req = port.loan_slice_uninit(7 * n)
    h = req.user_header().contents
    h.magic, h.version, h.op, h.count, h.sequence, h.fingerprint, h.wake_id = MAGIC, PROTOCOL_VERSION, 1, n, 1, 0, 0
    h.cpu, h.options = 0, 0
    cols = np.frombuffer((ctypes.c_double * (7 * n)).from_address(req.payload_ptr))
    cols[:] = 0.0
    cols[3 * n : 4 * n] = 1.0  # qw = 1
    pending = req.assume_init().send()
    with pytest.raises(AttributeError):
        pending.payload()
    deadline = time.time() + 5
    resp = None
    while resp is None and time.time() < deadline:
        resp = pending.receive()
    assert resp is not None
    assert resp.header.number_of_elements == 7 * n
    assert resp.payload().len() in (7 * n, 8 * 7 * n)  # 8 × (bytes) in iceoryx2 0.10
    if resp.payload().len() == 7 * n:
        pytest.fail("iceoryx2 #1533 is fixed in this version: the workaround can go")
    resp.delete()
    with tlpm.Client(server.service) as c:
        l, phi, st = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]] * n))
        assert l.shape == (n, 3) and st.shape == (n,) and not st.any()


def test_a_waiting_client_releases_the_gil_and_does_not_burn_cpu(server):
    """A long FK-all request (tens of thousands of rows, a fraction of a second of server work)
    waits on the wake-up listener: another thread keeps running meanwhile, and the waiting
    thread's own CPU time is a small part of the wall time."""
    n = 30_000
    inputs = np.zeros((n, 6))
    inputs[:, :3] = 500.0 + (np.arange(n) % 97)[:, None] * 0.5
    out = {}

    def call():
        with tlpm.Client(server.service) as c:
            t0, c0 = time.perf_counter(), time.thread_time()
            out["sol"] = c.fk(inputs)
            out["wall"], out["cpu"] = time.perf_counter() - t0, time.thread_time() - c0

    th = threading.Thread(target=call)
    th.start()
    ticks = 0
    while th.is_alive():
        ticks += 1
        time.sleep(0.001)
    th.join()
    assert out["sol"].status.shape == (n,)
    assert out["wall"] > 0.05, f"the request took only {out['wall']} s: too short to tell"
    assert ticks >= 0.5 * out["wall"] / 0.0011, f"main thread ran only {ticks} times in {out['wall']:.3f} s"
    assert out["cpu"] < out["wall"] / 3, f"the waiting thread used {out['cpu']:.3f} s CPU in {out['wall']:.3f} s"


def test_no_server_is_a_clear_error():
    with pytest.raises(tlpm.NoServer, match="no tlpm-server"):
        tlpm.Client("pytest-nobody-serves-this")
    for bad in ["bad\x00name", "a/b", "", "-x", "n" * 65]:
        with pytest.raises(ValueError, match="service name"):
            tlpm.Client(bad)


def test_a_killed_server_is_reported_within_a_second(make_server):
    srv = make_server()
    c = tlpm.Client(srv.service)
    c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
    srv.kill9()
    t0 = time.perf_counter()
    with pytest.raises(tlpm.ServerGone):
        c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
    assert time.perf_counter() - t0 < 1.0
    c.close()


def test_the_op_table_matches_the_rust_one():
    """`tlpm info` states each op's number and columns from the Rust kernels' one table; the
    Python protocol module must agree with it."""
    from conftest import BIN_DIR
    from tlpm._protocol import Op

    out = subprocess.run([str(BIN_DIR / "tlpm"), "info", "--local"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = [l.split() for l in out.stdout.splitlines() if l.startswith("# op ")]
    names = {"ik": Op.IK, "fk_all": Op.FK_ALL, "fk_track": Op.FK_TRACK, "jacobian": Op.JACOBIAN, "check": Op.CHECK}
    assert len(rows) == len(names)
    for r in rows:
        op = names[r[2]]
        assert int(r[4].rstrip(":")) == op.value
        assert int(r[5]) == op.input_cols
        assert int(r[8]) * 3 == op.output_len(3)


def test_unfinished_segments_are_removed_only_when_empty_and_old(tmp_path):
    """An empty segment older than a second goes (iceoryx2 would wait on it forever); a young
    empty one, a sized one and another prefix's stay."""
    import os

    old_empty = tmp_path / "iox2_leftover.dynamic"
    young_empty = tmp_path / "iox2_creating.dynamic"
    sized = tmp_path / "iox2_live.dynamic"
    other = tmp_path / "other_empty"
    for p in (old_empty, young_empty, other):
        p.write_bytes(b"")
    sized.write_bytes(b"x" * 64)
    past = time.time() - 5
    for p in (old_empty, sized, other):
        os.utime(p, (past, past))
    from tlpm.client import remove_unfinished_segments

    assert remove_unfinished_segments(str(tmp_path)) == 1
    assert not old_empty.exists()
    assert young_empty.exists() and sized.exists() and other.exists()


@pytest.mark.parametrize("level", [None, "Error", "Warn", "Info"])
def test_iceoryx2_never_warns_of_a_missing_config(level):
    """tlpm runs on iceoryx2's defaults by design: the first client loads the configuration
    with iceoryx2's logging off, then sets the level from IOX2_LOG_LEVEL (else errors only)."""
    import os
    import sys

    env = {k: v for k, v in os.environ.items() if k != "IOX2_LOG_LEVEL"}
    if level:
        env["IOX2_LOG_LEVEL"] = level
    code = "import tlpm\ntry:\n    tlpm.Client('nosuch-config-warning')\nexcept tlpm.NoServer:\n    print('no server')\n"
    o = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert o.stdout.strip() == "no server", o.stderr
    assert "No config file was loaded" not in o.stderr, o.stderr
