"""The tlpm wire protocol (docs/protocol.md): headers, ops, error codes, INFO layout.

The tables (op numbers, columns, per-row costs, error codes, status flags, limits) are read
from the native module, which takes them from the Rust crates (`tlpm info --json` prints the
same): nothing here is a copy that could drift.
"""

import ctypes
import enum
import json

from . import _native

_TABLES = json.loads(_native.info_json())["protocol"]

MAGIC = _TABLES["magic"]
PROTOCOL_VERSION = _TABLES["version"]
MAX_BATCH = _TABLES["max_batch"]
FK_SLOTS = _TABLES["fk_slots"]
INFO_LEN = _TABLES["info_len"]
YIELD_EARLY_NS = _TABLES["yield_early_ns"]


class RequestHeader(ctypes.Structure):
    """`TlpmRequestHeader`: 48 bytes, little-endian, no padding. `cpu`: the sender's CPU
    plus one (0: unknown), so that the server polls for a periodic caller on another CPU;
    `options`: the call's options (protocol 5: bit 0 working modes given, bit 1 + i limb i's
    mode is -1)."""

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("op", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("fingerprint", ctypes.c_uint64),
        ("wake_id", ctypes.c_uint64),
        ("cpu", ctypes.c_uint32),
        ("options", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name the Rust side declares."""
        return "TlpmRequestHeader"


class ResponseHeader(ctypes.Structure):
    """`TlpmResponseHeader`: 40 bytes."""

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("op", ctypes.c_uint32),
        ("error", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("queued", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("fingerprint", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name the Rust side declares."""
        return "TlpmResponseHeader"


assert ctypes.sizeof(RequestHeader) == _TABLES["request_header_bytes"]
assert ctypes.sizeof(ResponseHeader) == _TABLES["response_header_bytes"]

_OPS = {o["value"]: o for o in _TABLES["ops"]}


class _OpBase(enum.IntEnum):
    @property
    def input_cols(self) -> int:
        """Input columns per row."""
        return _OPS[self.value]["input_cols"]

    @property
    def ns_per_row(self) -> int:
        """A rough service time per row on one core (ns)."""
        return _OPS[self.value]["ns_per_row"]

    def output_len(self, n: int) -> int:
        """Response payload length (f64 values) for `n` rows."""
        o = _OPS[self.value]
        return o["output_per_row"] * n if o["output_per_row"] else o["output_len_1"]


#: Operations, with their wire values (IK = 1 …, INFO).
Op = _OpBase("Op", [(o["name"].upper(), o["value"]) for o in _TABLES["ops"]], module=__name__)

#: Request-level outcome in the response header (OK = 0, BAD_MAGIC …).
ErrorCode = enum.IntEnum("ErrorCode", [(c["name"].upper(), c["value"]) for c in _TABLES["error_codes"]], module=__name__)


class _StatusBase(enum.IntFlag):
    def __str__(self) -> str:
        """The contract's spelling: `ok`, or the set flags' names joined by `|`."""
        names = [m.name.lower() for m in type(self) if m.value and self.value & m.value == m.value]
        known = sum(m.value for m in type(self))
        unknown = self.value & ~known
        if unknown:
            names.append(f"unknown_0x{unknown:x}")
        return "|".join(names) or "ok"


#: Per-row flags of the status column (names as in docs/cli.md).
Status = _StatusBase(
    "Status", [("OK", 0)] + [(f["name"].upper(), f["value"]) for f in _TABLES["status_flags"]], module=__name__
)


#: The request header's options word for `modes=` (None: no options; else three values of
#: ±1, `ValueError` otherwise), from the Rust encoding through the native module.
modes_options = _native.options_bits


# The INFO payload: the 56 geometry values in the TOML contract's key order, every per-limb
# key as its 3 values (mm, radians, modes as ±1), then the encoder offsets l_offset (mm) and
# phi_offset (rad), then the world and tool frames base_in_world and tool (x, y, z in mm, qw, qx,
# qy, qz each), the fingerprint's low and high 32 bits, the largest batch.
GEOMETRY_KEYS = [
    ("L", 3), ("h", 3), ("eta1", 3), ("eta2", 3), ("alpha1", 3), ("alpha2", 3), ("beta2", 3),
    ("l_min", 1), ("l_max", 1), ("phi_min", 1), ("phi_max", 1), ("theta1_min", 1), ("theta1_max", 1),
    ("theta2_min", 1), ("theta2_max", 1), ("a", 1), ("d_tip", 1), ("r1", 1), ("r2", 1), ("modes", 3),
    ("l_offset", 3), ("phi_offset", 3), ("base_in_world", 7), ("tool", 7),
]
PARAM_VALUES = sum(k for _, k in GEOMETRY_KEYS)
assert PARAM_VALUES == 56 and INFO_LEN == PARAM_VALUES + 3


MAX_SERVICE_NAME = 64


def check_service_name(name: str) -> None:
    """Raises ValueError unless `name` is 1 to 64 ASCII letters, digits, `_`, `-`, `.`,
    starting with a letter, digit or `_` (the rule of the Rust client and server)."""
    if not isinstance(name, str) or not 1 <= len(name) <= MAX_SERVICE_NAME:
        raise ValueError(f"{name!r}: a service name has 1 to {MAX_SERVICE_NAME} characters")
    bad = [c for c in name if not (c.isascii() and (c.isalnum() or c in "_-."))]
    if bad:
        raise ValueError(f"{name!r}: {bad[0]!r} is not allowed in a service name (letters, digits, _, - and . only)")
    if name[0] in "-.":
        raise ValueError(f"{name!r}: a service name starts with a letter, a digit or _")


def service_name(name: str) -> str:
    """The request-response service of `name`."""
    return f"tlpm/{name}"


def request_event_name(name: str) -> str:
    """The event service on which clients tell the server a request is waiting."""
    return f"tlpm/{name}/requests"


def wake_service_name(name: str) -> str:
    """The event service on which the server wakes the client that asked."""
    return f"tlpm/{name}/wake"


def wake_listener_name(wake_id: int) -> str:
    """The listener port name of the client with `wake_id`."""
    return f"tlpm-client-{wake_id:016x}"
