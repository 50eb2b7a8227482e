"""`tlpm.RemoteClient` through a real `tlpm-gateway` (Zenoh over 127.0.0.1, scouting off):
the same answers as the shared-memory `tlpm.Client`, bit for bit, and the errors."""

import json
import struct
import threading
import time

import numpy as np
import pytest

import tlpm
from tlpm._protocol import MAGIC, PROTOCOL_VERSION

from conftest import VECTORS, free_port


@pytest.mark.parametrize("transport", ["tcp", "unixsock-stream"])
def test_remote_answers_equal_the_local_client_bit_for_bit(make_server, make_gateway, transport, tmp_path):
    vec = json.loads((VECTORS / "default" / "ik.json").read_text())
    srv = make_server(vec["geometry"])
    endpoint = f"unixsock-stream/{tmp_path}/gw.sock" if transport == "unixsock-stream" else None
    gw = make_gateway(srv.service, endpoint=endpoint)
    poses = np.array([k["pose"] for k in vec["cases"]] + [[np.nan, 0, 0, 1, 0, 0, 0]])
    with tlpm.Client(srv.service) as local, tlpm.RemoteClient(gw.endpoint, srv.service) as remote:
        assert remote.info()["fingerprint"] == local.info()["fingerprint"]
        assert remote.info()["geometry"] == local.info()["geometry"]
        for a, b in zip(remote.ik(poses), local.ik(poses)):
            assert np.array_equal(a, b, equal_nan=True)
        l, phi, st = local.ik(poses)
        joints = np.concatenate([l, phi], axis=1)[:-1]
        for a, b in zip(remote.fk(joints), local.fk(joints)):
            assert np.array_equal(a, b, equal_nan=True)
        for a, b in zip(remote.fk(joints, poses[:-1]), local.fk(joints, poses[:-1])):
            assert np.array_equal(a, b, equal_nan=True)
        for a, b in zip(remote.jacobian(poses), local.jacobian(poses)):
            assert np.array_equal(a, b, equal_nan=True)
        for a, b in zip(remote.check(poses), local.check(poses)):
            assert np.array_equal(a, b, equal_nan=True)
        assert tlpm.Status.INVALID_INPUT in tlpm.Status(int(st[-1]))


def test_no_gateway_and_no_server_are_clear_errors(make_gateway):
    with pytest.raises(tlpm.NoGateway, match="no tlpm-gateway answers"):
        tlpm.RemoteClient(f"tcp/127.0.0.1:{free_port()}")
    with pytest.raises(tlpm.NoGateway, match="no tlpm-gateway answers"):
        tlpm.RemoteClient("unixsock-stream//nonexistent/tlpm/gw.sock")
    gw = make_gateway("pytest-nobody-here")
    with pytest.raises(tlpm.NoServer, match="reaches no tlpm-server"):
        tlpm.RemoteClient(gw.endpoint, "pytest-nobody-here")
    with pytest.raises(tlpm.NoGateway, match="no gateway there serves"):
        tlpm.RemoteClient(gw.endpoint, "another")


def test_malformed_bytes_get_an_error_reply(server, make_gateway):
    gw = make_gateway(server.service)
    with tlpm.RemoteClient(gw.endpoint, server.service) as c:
        reply = c.call_bytes(b"\x01\x02\x03")
        magic, _version, _op, error = struct.unpack_from("<4I", reply)
        assert magic == MAGIC and error == tlpm.ErrorCode.BAD_LENGTH
        bad_magic = struct.pack("<4I3Q2I", 0xDEAD, PROTOCOL_VERSION, 1, 1, 5, 0, 0, 0, 0) + bytes(56)
        assert struct.unpack_from("<4I", c.call_bytes(bad_magic))[3] == tlpm.ErrorCode.BAD_MAGIC
        # Still serving.
        assert c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))[2][0] == 0


def test_a_killed_gateway_is_reported_within_a_second(server, make_gateway):
    gw = make_gateway(server.service)
    c = tlpm.RemoteClient(gw.endpoint, server.service)
    pose = np.array([[1, 2, 3, 1, 0, 0, 0.0]])
    failed = {}

    def call():
        try:
            while True:
                c.ik(pose)
        except tlpm.TlpmError as e:
            failed["at"], failed["error"] = time.monotonic(), e

    t = threading.Thread(target=call)
    t.start()
    time.sleep(0.3)
    killed = time.monotonic()
    gw.kill9()
    t.join(timeout=5)
    assert not t.is_alive(), "the call hung after the gateway was killed"
    assert isinstance(failed["error"], (tlpm.GatewayGone, tlpm.Timeout)), failed
    assert failed["at"] - killed < 1.0
    c.close()
