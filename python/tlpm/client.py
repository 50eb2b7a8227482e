"""`tlpm.Client`: numpy calls to a `tlpm-server` over iceoryx2 shared memory."""

from __future__ import annotations

import ctypes
import os
import secrets
import time
from typing import Optional, Tuple

import iceoryx2 as iox2
import numpy as np

from ._types import CheckResult, FkSolutions, JacobianResult
from ._native import TlpmError
from ._protocol import (
    check_service_name,
    FK_SLOTS,
    GEOMETRY_KEYS,
    INFO_LEN,
    MAGIC,
    MAX_BATCH,
    PARAM_VALUES,
    PROTOCOL_VERSION,
    ErrorCode,
    Op,
    modes_options,
    RequestHeader,
    ResponseHeader,
    YIELD_EARLY_NS,
    request_event_name,
    service_name,
    wake_listener_name,
    wake_service_name,
)


_sched_getcpu = getattr(ctypes.CDLL(None), "sched_getcpu", None)


def _cpu_plus_one() -> int:
    """The CPU this thread runs on, plus one (0: unknown)."""
    if _sched_getcpu is None:
        return 0
    c = _sched_getcpu()
    return c + 1 if c >= 0 else 0


class NoServer(TlpmError):
    """No tlpm-server serves the service."""


class ServerGone(TlpmError):
    """The server disappeared before answering (detected within about 0.1 s)."""


class Timeout(TlpmError):
    """No answer within the client's timeout."""


class Refused(TlpmError):
    """The server refused the request; `code` is the `ErrorCode`."""

    def __init__(self, code: ErrorCode):
        super().__init__(f"the server refused the request: {code.name}")
        self.code = code


class ProtocolError(TlpmError):
    """The response does not match the request."""


def _rows(name: str, a, cols: int) -> np.ndarray:
    """Validates an (n, cols) float64 C-contiguous array (no conversion: no hidden copy)."""
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a numpy array of shape (n, {cols}), got {type(a).__name__}")
    if a.dtype != np.float64:
        raise TypeError(f"{name} must have dtype float64, got {a.dtype} (use {name}.astype(np.float64))")
    if a.ndim != 2 or a.shape[1] != cols:
        raise ValueError(f"{name} must have shape (n, {cols}), got {a.shape}")
    if not a.flags.c_contiguous:
        raise ValueError(f"{name} must be C-contiguous (use np.ascontiguousarray({name}))")
    return a


def _soa_fill(a: np.ndarray):
    """Writes rows [lo, hi) of the (n, k) array `a` as k SoA columns into the request."""

    def fill(lo, hi, dst):
        if hi - lo == 1:
            dst[:] = a[lo]  # one row: its SoA layout is the row itself
        else:
            np.copyto(dst.reshape(a.shape[1], hi - lo), a[lo:hi].T)

    return fill


_ARRAY_TYPES: dict = {}


def _doubles(ptr: int, n: int) -> np.ndarray:
    """A writable numpy view of `n` f64 at `ptr` (shared memory; valid while its sample
    lives). The ctypes array types are cached per length (creating one costs more than the
    whole view)."""
    t = _ARRAY_TYPES.get(n)
    if t is None:
        t = ctypes.c_double * n
        if len(_ARRAY_TYPES) < 1024:
            _ARRAY_TYPES[n] = t
    return np.frombuffer(t.from_address(ptr))


# Per-op constants keyed by the plain int wire value (hashing an IntEnum member is slower),
# from the native module's tables (the Rust crates' own).
_IN_COLS = {int(op): op.input_cols for op in Op}
_OUT_PER_ROW = {int(op): (op.output_len(1) if op != Op.INFO else 0) for op in Op}
_SPIN_NS_PER_ROW = {int(op): op.ns_per_row for op in Op}
# Expected service time (ns) from which a wait yields its core (the Rust client's
# `YIELD_EARLY_FROM`).
_YIELD_EARLY_NS = YIELD_EARLY_NS


def _raw_method(obj, name: str, public: str):
    """The package's native method `name` if present, else its public wrapper `public`.

    The Python wrappers of iceoryx2 0.10 around `loan_slice_uninit` and `assume_init` inspect
    the payload type with `typing.get_origin` on every call (about 1.5 µs each); the native
    methods underneath do the same work without that.
    """
    return getattr(obj, name, None) or getattr(obj, public)


class _Calls:
    """The typed calls of a connection (`Client` over shared memory, `RemoteClient` through a
    `tlpm-gateway`): each subclass sends one request with `_call`."""

    name: str
    _fingerprint: int = 0
    _max_batch: int = MAX_BATCH

    def _load_info(self, values) -> None:
        """Reads the geometry, fingerprint and batch limit from an INFO payload."""
        self._geometry = {}
        i = 0
        for key, k in GEOMETRY_KEYS:
            v = values[i : i + k]
            self._geometry[key] = [float(x) for x in v] if k > 1 else float(v[0])
            i += k
        self._geometry["modes"] = [int(m) for m in self._geometry["modes"]]
        self._fingerprint = int(values[PARAM_VALUES]) | (int(values[PARAM_VALUES + 1]) << 32)
        self._max_batch = int(values[PARAM_VALUES + 2])

    # -- public calls ---------------------------------------------------------------------

    def info(self) -> dict:
        """The server's geometry (mm, radians), fingerprint, largest batch, protocol version."""
        return {
            "geometry": dict(self._geometry),
            "fingerprint": self._fingerprint,
            "max_batch": self._max_batch,
            "protocol_version": PROTOCOL_VERSION,
            "service": self.name,
        }

    def ik(self, poses: np.ndarray, modes: Optional[Tuple[int, int, int]] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inverse kinematics of (n, 7) poses `x y z qw qx qy qz` → `(l, phi, status)`.
        `modes=(1, -1, 1)` asks for other working modes than the served geometry's."""
        options = modes_options(modes)
        p = _rows("poses", poses, 7)
        n = len(p)
        # One copy out: the (n, 6) joint values, `l` and `phi` are views of it.
        joints, st = np.empty((n, 6)), np.empty(n, dtype=np.uint32)

        def read(lo, hi, out):
            m = hi - lo
            np.copyto(joints[lo:hi], out[: 6 * m].reshape(6, m).T)
            st[lo:hi] = out[6 * m :]

        self._batched(Op.IK, n, _soa_fill(p), read, options)
        return joints[:, :3], joints[:, 3:], st

    def fk(self, inputs: np.ndarray, hint: Optional[np.ndarray] = None):
        """Forward kinematics of (n, 6) joint values `l1 l2 l3 phi1 phi2 phi3`.

        Without `hint`: every assembly mode, as `FkSolutions`. With an (n, 7) `hint` pose per
        row: tracking FK from it, `(poses (n, 7), status (n,))`.
        """
        x = _rows("inputs", inputs, 6)
        n = len(x)
        if hint is None:
            poses = np.empty((n, FK_SLOTS, 7))
            slot_st = np.empty((n, FK_SLOTS), dtype=np.uint32)
            st = np.empty(n, dtype=np.uint32)

            def read_all(lo, hi, out):
                m = hi - lo
                s = FK_SLOTS * m
                poses[lo:hi] = out[: 7 * s].reshape(7, m, FK_SLOTS).transpose(1, 2, 0)
                slot_st[lo:hi] = out[7 * s : 8 * s].reshape(m, FK_SLOTS)
                st[lo:hi] = out[8 * s :]

            self._batched(Op.FK_ALL, n, _soa_fill(x), read_all)
            return FkSolutions(poses, slot_st, st)
        h = _rows("hint", hint, 7)
        if len(h) != n:
            raise ValueError(f"hint has {len(h)} rows for {n} inputs")
        out_p, st = np.empty((n, 7)), np.empty(n, dtype=np.uint32)

        def fill(lo, hi, dst):
            m = hi - lo
            np.copyto(dst[: 6 * m].reshape(6, m), x[lo:hi].T)
            np.copyto(dst[6 * m :].reshape(7, m), h[lo:hi].T)

        def read(lo, hi, out):
            m = hi - lo
            out_p[lo:hi] = out[: 7 * m].reshape(7, m).T
            st[lo:hi] = out[7 * m :]

        self._batched(Op.FK_TRACK, n, fill, read)
        return out_p, st

    def jacobian(self, poses: np.ndarray) -> JacobianResult:
        """The Jacobian and singularity measures of (n, 7) poses."""
        p = _rows("poses", poses, 7)
        n = len(p)
        J = np.empty((n, 6, 6))
        scal = np.empty((5, n))
        st = np.empty(n, dtype=np.uint32)

        def read(lo, hi, out):
            m = hi - lo
            J[lo:hi] = out[: 36 * m].reshape(6, 6, m).transpose(2, 0, 1)
            scal[:, lo:hi] = out[36 * m : 41 * m].reshape(5, m)
            st[lo:hi] = out[41 * m :]

        self._batched(Op.JACOBIAN, n, _soa_fill(p), read)
        return JacobianResult(J, scal[0], scal[1], scal[2], scal[3], scal[4], st)

    def check(self, poses: np.ndarray) -> CheckResult:
        """Link interference of (n, 7) poses."""
        p = _rows("poses", poses, 7)
        n = len(p)
        meas = np.empty((5, n, 3))
        ok = np.empty((2, n), dtype=bool)
        st = np.empty(n, dtype=np.uint32)

        def read(lo, hi, out):
            m = hi - lo
            meas[:, lo:hi] = out[: 15 * m].reshape(5, 3, m).transpose(0, 2, 1)
            ok[:, lo:hi] = out[15 * m : 17 * m].reshape(2, m) != 0.0
            st[lo:hi] = out[17 * m :]

        self._batched(Op.CHECK, n, _soa_fill(p), read)
        return CheckResult(meas[0], meas[1], meas[2], meas[3], meas[4], ok[0], ok[1], st)

    def __enter__(self) -> "_Calls":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _batched(self, op: Op, n: int, fill, read, options: int = 0) -> None:
        """Sends rows [lo, hi) in chunks of at most the server's batch limit."""
        step = self._max_batch
        for lo in range(0, n, step):
            hi = min(n, lo + step)
            self._call(op, hi - lo, fill, read, lo, options)

    def _call(self, op: Op, count: int, fill, read=None, lo: int = 0, options: int = 0):
        raise NotImplementedError


#: Whether iceoryx2's configuration was loaded (quietly) by a first client.
_CONFIG_LOADED = False

#: How old an empty iceoryx2 shared-memory segment must be before
#: `remove_unfinished_segments` removes it (a live creator sizes its segment microseconds
#: after creating it).
UNFINISHED_AFTER_S = 1.0


def remove_unfinished_segments(directory: str = "/dev/shm", prefix: str = "iox2_") -> int:
    """Removes this user's iceoryx2 shared-memory segments that a killed process left
    half-created (empty, older than `UNFINISHED_AFTER_S`); returns how many.

    iceoryx2 0.10 waits forever to open such a segment (its retry loop never times out on a
    zero-length mapping), and connecting, closing and the dead-node cleanup all open them: the
    Rust client does the same before each (`tlpm_wire::nodes::remove_unfinished_segments`;
    docs/realtime.md in the repository)."""
    uid, now, removed = os.geteuid(), time.time(), 0
    try:
        entries = os.scandir(directory)
    except OSError:
        return 0
    with entries:
        for e in entries:
            if not e.name.startswith(prefix):
                continue
            try:
                st = e.stat(follow_symlinks=False)
                if st.st_size == 0 and st.st_uid == uid and now - st.st_mtime >= UNFINISHED_AFTER_S:
                    os.unlink(e.path)
                    removed += 1
            except OSError:
                continue
    return removed


class Client(_Calls):
    """A connection to one tlpm service.

    `Client(service="tlpm")` opens the service, checks that a server is there and asks it for
    its geometry (`info()`). Calls take (n, k) float64 C-contiguous arrays and return arrays
    (statuses as uint32; see `tlpm.Status`). Batches above 65 536 rows are sent in chunks.
    """

    def __init__(self, service: str = "tlpm", *, timeout: float = 10.0, spin_us: float = 50.0):
        check_service_name(service)
        global _CONFIG_LOADED
        if not _CONFIG_LOADED:
            # iceoryx2 warns, on the first use of its configuration, that no config file was
            # loaded (tlpm runs on its defaults by design): that first use with its logging off.
            iox2.set_log_level(iox2.LogLevel.Fatal)
        self.name = service
        self.timeout = timeout
        self.spin_us = spin_us
        self._sequence = 0
        remove_unfinished_segments()
        try:
            self._node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        finally:
            _CONFIG_LOADED = True
            # IOX2_LOG_LEVEL when the user set it, else errors only.
            iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        try:
            sname = iox2.ServiceName.new(service_name(service))
            wname = iox2.ServiceName.new(wake_service_name(service))
            rname = iox2.ServiceName.new(request_event_name(service))
        except Exception as e:
            raise ValueError(f"invalid service name {service!r}: {e}") from None
        try:
            self._service = (
                self._node.service_builder(sname)
                .request_response(iox2.Slice[ctypes.c_double], iox2.Slice[ctypes.c_double])
                .request_header(RequestHeader)
                .response_header(ResponseHeader)
                .open()
            )
        except Exception:
            raise NoServer(f"no tlpm-server answers on service {service!r}") from None
        if self._service.dynamic_config.number_of_servers == 0:
            raise NoServer(f"no tlpm-server answers on service {service!r}")
        self._port = (
            self._service.client_builder()
            .initial_max_slice_len(4096 * 13)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .backpressure_strategy(iox2.BackpressureStrategy.RetryUntilDelivered)
            .create()
        )
        try:
            wake = self._node.service_builder(wname).event().open()
            requests = self._node.service_builder(rname).event().open()
        except Exception:
            raise NoServer(f"service {service!r} has no tlpm wake-up services") from None
        self.wake_id = secrets.randbits(64) or 1
        self._listener = wake.listener_builder().name(iox2.PortName.new(wake_listener_name(self.wake_id))).create()
        self._notifier = requests.notifier_builder().create()
        self._fingerprint = 0
        self._max_batch = MAX_BATCH
        self._loan = _raw_method(self._port, "__loan_slice_uninit", "loan_slice_uninit")
        self._load_info(self._call(Op.INFO, 0, None))

    def close(self) -> None:
        """Releases the ports (also done when the client is garbage-collected)."""
        remove_unfinished_segments()
        for attr in ("_listener", "_notifier", "_port"):
            port = getattr(self, attr, None)
            if port is not None:
                port.delete()
                setattr(self, attr, None)

    # -- the request path -----------------------------------------------------------------

    def _call(self, op: Op, count: int, fill, read=None, lo: int = 0, options: int = 0):
        """One request for rows [lo, lo + count): loans it, `fill(lo, hi, payload)`s its SoA
        payload in shared memory (the one copy in), sends, notifies the server, waits, and
        hands the response payload to `read(lo, hi, payload)` (the one copy out). Without
        `read`, returns a copy of the payload (a float64 array)."""
        port = self._port
        if port is None:
            raise TlpmError("the client is closed")
        if count > MAX_BATCH:
            raise ValueError(f"batch of {count} rows is larger than the limit of {MAX_BATCH}")
        op = int(op)
        n_in = count * _IN_COLS[op]
        req = self._loan(n_in)
        if n_in:
            fill(lo, lo + count, _doubles(req.payload_ptr, n_in))
        self._sequence = seq = self._sequence + 1
        # Written in place (the loaned header is uninitialised: every field is set).
        h = RequestHeader.from_address(req.user_header_ptr)
        h.magic = MAGIC
        h.version = PROTOCOL_VERSION
        h.op = op
        h.count = count
        h.sequence = seq
        h.fingerprint = self._fingerprint
        h.wake_id = self.wake_id
        h.cpu = _cpu_plus_one()
        h.options = options
        pending = _raw_method(req, "__assume_init", "assume_init")().send()
        self._notifier.notify()
        resp = pending.receive()
        if resp is None:
            resp = self._wait(pending, op, count)
        try:
            rh = ResponseHeader.from_address(resp.user_header_ptr)
            if rh.magic != MAGIC or rh.sequence != seq:
                raise ProtocolError(f"response for sequence {rh.sequence} to request {seq}")
            if rh.error != 0:
                code = ErrorCode(rh.error) if rh.error in ErrorCode._value2member_map_ else ErrorCode.INTERNAL
                raise Refused(code)
            # iceoryx2 #1533: the Python `Slice.len()` of a response counts bytes, not f64; the
            # sample header's `number_of_elements` counts elements.
            got = resp.header.number_of_elements
            want = _OUT_PER_ROW[op] * count if op != 6 else INFO_LEN
            if got != want:
                raise ProtocolError(f"{got} values in the response, expected {want}")
            out = _doubles(resp.payload_ptr, want)
            if read is None:
                return out.copy()
            read(lo, lo + count, out)
            return None
        finally:
            resp.delete()
            pending.delete()

    def _wait(self, pending, op: Op, count: int):
        """Polls for the answer for `spin_us` plus the expected service time (at most 5 ms),
        then blocks on the wake-up listener (the GIL is released while blocked), checking
        every 0.1 s that the server is still there."""
        per_row_ns = _SPIN_NS_PER_ROW[op]
        t0 = time.perf_counter()
        budget = t0 + min(self.spin_us * 1e-6 + per_row_ns * count * 1e-9, 5e-3)
        deadline = t0 + self.timeout
        next_check = t0 + 0.1
        receive = pending.receive
        # A batch the server splits with a helper thread: the helper runs on this core only
        # when this caller yields it while it waits.
        give_way = per_row_ns * count >= _YIELD_EARLY_NS
        while True:
            r = receive()
            if r is not None:
                return r
            if give_way:
                os.sched_yield()
            now = time.perf_counter()
            if now >= budget:
                # Consume stale notifications, look once more, then block.
                self._listener.try_wait()
                if pending.has_response:
                    continue
                block = max(min(next_check, deadline) - now, 1e-4)
                self._listener.timed_wait(iox2.Duration.from_secs_f64(block))
                now = time.perf_counter()
            if now >= next_check:
                next_check = now + 0.1
                remove_unfinished_segments()
                self._service.try_cleanup_dead_nodes()
                if self._service.dynamic_config.number_of_servers == 0:
                    raise ServerGone(f"the tlpm-server of {self.name!r} went away before answering")
            if now >= deadline:
                raise Timeout(f"no answer from {self.name!r} within {self.timeout} s")
