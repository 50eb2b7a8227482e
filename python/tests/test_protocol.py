"""The Python client's protocol tables agree with the wire crate: every op's number, name,
columns and service cost, the error codes, the status flags, the header sizes and the
constants, as `tlpm info --json` prints them from the Rust side. A change on one side only
fails here."""

import ctypes
import json
import subprocess

import pytest

from conftest import BIN_DIR
from tlpm import _protocol as p
from tlpm import client as c


@pytest.fixture(scope="module")
def wire():
    exe = BIN_DIR / "tlpm"
    if not exe.exists():
        pytest.fail(f"{exe} is missing: run `cargo build --release` first (or set TLPM_BIN_DIR)")
    out = subprocess.run([str(exe), "info", "--local", "--json"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)["protocol"]


def test_constants_and_headers(wire):
    assert (p.MAGIC, p.PROTOCOL_VERSION, p.MAX_BATCH, p.FK_SLOTS, p.INFO_LEN) == (
        wire["magic"], wire["version"], wire["max_batch"], wire["fk_slots"], wire["info_len"])
    assert ctypes.sizeof(p.RequestHeader) == wire["request_header_bytes"]
    assert ctypes.sizeof(p.ResponseHeader) == wire["response_header_bytes"]
    assert c._YIELD_EARLY_NS == wire["yield_early_ns"]


def test_ops_columns_and_costs(wire):
    assert sorted(op.value for op in p.Op) == sorted(o["value"] for o in wire["ops"])
    for o in wire["ops"]:
        op = p.Op(o["value"])
        assert op.name.lower() == o["name"], o
        assert op.input_cols == o["input_cols"], o
        assert op.output_len(1) == o["output_len_1"], o
        if o["name"] != "info":
            assert op.output_len(5) == 5 * o["output_per_row"], o
        assert c._SPIN_NS_PER_ROW[op.value] == o["ns_per_row"], o


def test_error_codes_and_status_flags(wire):
    assert {e.value: e.name.lower() for e in p.ErrorCode} == {e["value"]: e["name"] for e in wire["error_codes"]}
    assert {s.value: s.name.lower() for s in p.Status if s.value} == {
        f["value"]: f["name"] for f in wire["status_flags"]}
