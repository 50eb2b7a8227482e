"""tlpm: kinematics of the TLPM parallel robot, in this process (`tlpm.Local`, the native
module) or through a `tlpm-server` (`tlpm.Client`, shared memory) or its gateway
(`tlpm.RemoteClient`, Zenoh), with the same calls and the same answers, bit for bit.

>>> import numpy as np, tlpm
>>> with tlpm.Local(tlpm.Geometry.default()) as c:
...     l, phi, status = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
>>> int(status[0])
0
>>> with tlpm.Client("tlpm") as c:                       # doctest: +SKIP
...     l, phi, status = c.ik(np.array([[0, 0, 0, 1, 0, 0, 0.0]]))
"""

from ._native import (
    CalibrationError,
    DivergedError,
    Geometry,
    GeometryError,
    RegistrationError,
    TargetsError,
    TlpmError,
    TooFewRowsError,
)
from ._protocol import MAX_BATCH, PROTOCOL_VERSION, ErrorCode, Op, Status
from ._types import CheckResult, FkSolutions, JacobianResult
from .analysis import PlaneMap, WorkspaceReport, map_plane, workspace
from .calibration import CalibrationResult, Residuals, ValidationResult, calibrate, validate
from . import design  # noqa: E402 (tlpm.design: the design indices and the search)
from .client import Client, NoServer, ProtocolError, Refused, ServerGone, Timeout
from .local import Local
from .remote import GatewayGone, NoGateway, RemoteClient

__all__ = [
    "MAX_BATCH",
    "PROTOCOL_VERSION",
    "CalibrationError",
    "CalibrationResult",
    "CheckResult",
    "Client",
    "DivergedError",
    "ErrorCode",
    "FkSolutions",
    "GatewayGone",
    "Geometry",
    "GeometryError",
    "JacobianResult",
    "Local",
    "NoGateway",
    "NoServer",
    "Op",
    "PlaneMap",
    "ProtocolError",
    "Refused",
    "RegistrationError",
    "RemoteClient",
    "Residuals",
    "ServerGone",
    "Status",
    "TargetsError",
    "Timeout",
    "TlpmError",
    "TooFewRowsError",
    "ValidationResult",
    "WorkspaceReport",
    "calibrate",
    "map_plane",
    "validate",
    "workspace",
]
