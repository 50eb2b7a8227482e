"""`tlpm.RemoteClient`: the calls of `tlpm.Client`, through a `tlpm-gateway` over Zenoh.

A query on `tlpm/<service>/call` carries one request's bytes (the 48-byte header, then the
payload's float64s, little-endian); the reply carries the response's (docs/protocol.md, "Over
the network"). Scouting is off: the gateway's endpoint is explicit.
"""

from __future__ import annotations

import json
import time

import numpy as np

from ._protocol import (
    MAGIC,
    MAX_BATCH,
    PROTOCOL_VERSION,
    ErrorCode,
    Op,
    RequestHeader,
    ResponseHeader,
    check_service_name,
    INFO_LEN,
)
from .client import _IN_COLS, _OUT_PER_ROW, _Calls, NoServer, ProtocolError, Refused, ServerGone, Timeout, TlpmError

_REQ = 48
_RESP = 40


class NoGateway(TlpmError):
    """No tlpm-gateway for the service answers at the endpoint."""


class GatewayGone(TlpmError):
    """The gateway went away (or stopped serving the service) before answering."""


def _zenoh():
    try:
        import zenoh
    except ImportError as e:  # pragma: no cover - the dependency is declared
        raise TlpmError("tlpm.RemoteClient needs the eclipse-zenoh package (pip install eclipse-zenoh)") from e
    return zenoh


class RemoteClient(_Calls):
    """A connection to one tlpm service through the gateway at `endpoint` (`tcp/HOST:PORT`, or
    `unixsock-stream/PATH` for a gateway on a Unix socket of this host).

    The same calls as `tlpm.Client` (`ik`, `fk`, `jacobian`, `check`, `info`), the same
    errors, plus `NoGateway` and `GatewayGone`.
    """

    def __init__(self, endpoint: str, service: str = "tlpm", *, timeout: float = 10.0):
        check_service_name(service)
        zenoh = _zenoh()
        self.name = service
        self.endpoint = endpoint
        self.timeout = timeout
        self._sequence = 0
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        try:
            self._session = zenoh.open(conf)
        except Exception as e:
            raise NoGateway(f"no tlpm-gateway answers at {endpoint}: {e}") from None
        self._key = f"tlpm/{service}/call"
        start = time.monotonic()
        while True:
            try:
                values = self._call(Op.INFO, 0, None)
                break
            except GatewayGone:
                # Right after the session opens the gateway's queryable may not be known yet.
                if time.monotonic() - start > 0.5:
                    self.close()
                    raise NoGateway(f"the endpoint {endpoint} answers, but no gateway there serves {service!r}") from None
                time.sleep(0.02)
            except ServerGone:
                self.close()
                raise NoServer(f"the gateway at {endpoint} reaches no tlpm-server on service {service!r}") from None
        self._load_info(values)

    def close(self) -> None:
        """Closes the Zenoh session."""
        s = getattr(self, "_session", None)
        if s is not None:
            s.close()
            self._session = None

    def call_bytes(self, data: bytes, timeout: float | None = None) -> bytes:
        """Sends any bytes as a query and returns the reply's bytes (for tests)."""
        s = self._session
        if s is None:
            raise TlpmError("the client is closed")
        t = self.timeout if timeout is None else timeout
        start = time.monotonic()
        replies = s.get(self._key, payload=data, timeout=t)
        for reply in replies:
            ok = reply.ok
            if ok is not None:
                return ok.payload.to_bytes()
            raise ProtocolError(f"the gateway replied with an error: {reply.err.payload.to_string()}")
        if time.monotonic() - start >= t:
            raise Timeout(f"no answer from the gateway at {self.endpoint} within {t} s")
        raise GatewayGone(f"the tlpm-gateway at {self.endpoint} went away before answering")

    def _call(self, op: Op, count: int, fill, read=None, lo: int = 0, options: int = 0):
        if count > MAX_BATCH:
            raise ValueError(f"batch of {count} rows is larger than the limit of {MAX_BATCH}")
        op = int(op)
        n_in = count * _IN_COLS[op]
        self._sequence = seq = self._sequence + 1
        h = RequestHeader(MAGIC, PROTOCOL_VERSION, op, count, seq, self._fingerprint, 0, 0, options)
        buf = bytearray(_REQ + 8 * n_in)
        buf[:_REQ] = bytes(h)
        if n_in:
            fill(lo, lo + count, np.frombuffer(buf, dtype="<f8", offset=_REQ))
        data = self.call_bytes(bytes(buf))
        if len(data) < _RESP or (len(data) - _RESP) % 8:
            raise ProtocolError(f"a reply of {len(data)} bytes is not a response")
        rh = ResponseHeader.from_buffer_copy(data[:_RESP])
        if rh.magic != MAGIC or rh.sequence != seq:
            raise ProtocolError(f"response for sequence {rh.sequence} to request {seq}")
        if rh.error == ErrorCode.NO_SERVER:
            raise ServerGone(f"the gateway at {self.endpoint} reaches no tlpm-server")
        if rh.error != 0:
            code = ErrorCode(rh.error) if rh.error in ErrorCode._value2member_map_ else ErrorCode.INTERNAL
            raise Refused(code)
        out = np.frombuffer(data, dtype="<f8", offset=_RESP)
        want = _OUT_PER_ROW[op] * count if op != int(Op.INFO) else INFO_LEN
        if len(out) != want:
            raise ProtocolError(f"{len(out)} values in the response, expected {want}")
        if read is None:
            return out.copy()
        read(lo, lo + count, out)
        return None
