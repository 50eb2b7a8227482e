"""The tlpm wire protocol (docs/protocol.md): headers, ops, error codes, INFO layout."""

import ctypes
import enum

MAGIC = int.from_bytes(b"TLPM", "little")
PROTOCOL_VERSION = 4
MAX_BATCH = 65_536
FK_SLOTS = 16


class RequestHeader(ctypes.Structure):
    """`TlpmRequestHeader`: 48 bytes, little-endian, no padding. `cpu`: the sender's CPU
    plus one (0: unknown), so that the server polls for a periodic caller on another CPU."""

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("op", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("fingerprint", ctypes.c_uint64),
        ("wake_id", ctypes.c_uint64),
        ("cpu", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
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


assert ctypes.sizeof(RequestHeader) == 48 and ctypes.sizeof(ResponseHeader) == 40


class Op(enum.IntEnum):
    """Operations, with their wire values."""

    IK = 1
    FK_ALL = 2
    FK_TRACK = 3
    JACOBIAN = 4
    CHECK = 5
    INFO = 6

    @property
    def input_cols(self) -> int:
        """Input columns per row."""
        return {Op.IK: 7, Op.JACOBIAN: 7, Op.CHECK: 7, Op.FK_ALL: 6, Op.FK_TRACK: 13, Op.INFO: 0}[self]

    def output_len(self, n: int) -> int:
        """Response payload length (f64 values) for `n` rows."""
        if self is Op.INFO:
            return INFO_LEN
        per_row = {Op.IK: 7, Op.FK_TRACK: 8, Op.JACOBIAN: 42, Op.CHECK: 18}
        if self is Op.FK_ALL:
            return FK_SLOTS * n * 8 + n
        return per_row[self] * n


class ErrorCode(enum.IntEnum):
    """Request-level outcome in the response header."""

    OK = 0
    BAD_MAGIC = 1
    BAD_VERSION = 2
    UNKNOWN_OP = 3
    BAD_LENGTH = 4
    TOO_LARGE = 5
    GEOMETRY_MISMATCH = 6
    INTERNAL = 7
    BUSY = 8  # from a tlpm-gateway: its queue is full
    NO_SERVER = 9  # from a tlpm-gateway: no tlpm-server behind it


class Status(enum.IntFlag):
    """Per-row flags of the status column (names as in cli-contract.md)."""

    OK = 0
    INVALID_INPUT = 1 << 0
    OUT_OF_STROKE = 1 << 1
    ANGLE_OUT_OF_RANGE = 1 << 2
    UNREACHABLE = 1 << 3
    U_JOINT_SINGULAR = 1 << 4
    POSITION_SINGULAR = 1 << 5
    ORIENTATION_SINGULAR = 1 << 6
    INVERSE_SINGULAR = 1 << 7
    NO_ASSEMBLY = 1 << 8
    NOT_CONVERGED = 1 << 9
    INTERFERENCE = 1 << 10

    def __str__(self) -> str:
        """The contract's spelling: `ok`, or the set flags' names joined by `|`."""
        names = [m.name.lower() for m in Status if m.value and self.value & m.value == m.value]
        unknown = self.value & ~((1 << 11) - 1)
        if unknown:
            names.append(f"unknown_0x{unknown:x}")
        return "|".join(names) or "ok"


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
INFO_LEN = PARAM_VALUES + 3
assert PARAM_VALUES == 56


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
