"""numpy client for `tlpm-server`, the shared-memory kinematics server of the TLPM robot.

>>> import numpy as np, tlpm
>>> with tlpm.Client("tlpm") as c:                       # doctest: +SKIP
...     l, phi, status = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
>>> with tlpm.RemoteClient("tcp/127.0.0.1:7447") as c:   # doctest: +SKIP
...     l, phi, status = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
"""

from ._protocol import MAX_BATCH, PROTOCOL_VERSION, ErrorCode, Op, Status
from .client import (
    CheckResult,
    Client,
    FkSolutions,
    JacobianResult,
    NoServer,
    ProtocolError,
    Refused,
    ServerGone,
    Timeout,
    TlpmError,
)
from .remote import GatewayGone, NoGateway, RemoteClient

__all__ = [
    "MAX_BATCH",
    "PROTOCOL_VERSION",
    "CheckResult",
    "Client",
    "ErrorCode",
    "FkSolutions",
    "GatewayGone",
    "JacobianResult",
    "NoGateway",
    "NoServer",
    "Op",
    "ProtocolError",
    "Refused",
    "RemoteClient",
    "ServerGone",
    "Status",
    "Timeout",
    "TlpmError",
]
