"""`tlpm.Local`: the clients' calls on the kernels in this process (no server)."""

from __future__ import annotations

from typing import Optional

from . import _native
from .client import _Calls


class Local(_native.Local):
    """The calls of `tlpm.Client` on the batch kernels in this process: `Local(geometry)`
    (default: the embedded geometry), then `ik`, `fk`, `jacobian`, `check` and `info` with the
    same arguments and results as the client, bit for bit, and no server.

    Inputs are (n, k) float64 C-contiguous arrays (else `TypeError` or `ValueError`); bad rows
    get their status flags and the rest are answered. Each call releases the GIL while it
    computes: threads run at once. `out=` takes the result of an earlier call of the same size
    and writes into its arrays (a loop that does not allocate).
    """

    def __init__(self, geometry: Optional[_native.Geometry] = None):
        # (`_native.Local.__new__` took the geometry.)
        super().__init__()
        self._info = _Calls()
        self._info.name = None
        self._info._load_info(self.geometry._info_payload())

    def info(self) -> dict:
        """The geometry (mm, radians), fingerprint, largest batch and protocol version, as
        `Client.info()` describes a server's (`service` is None: no service)."""
        return self._info.info()

    def close(self) -> None:
        """Nothing to release (for symmetry with the clients)."""

    def __enter__(self) -> "Local":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
