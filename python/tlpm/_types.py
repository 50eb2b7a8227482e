"""The named results of the typed calls, shared by `Local`, `Client` and `RemoteClient`."""

from typing import NamedTuple

import numpy as np

from . import _native


class FkSolutions(NamedTuple):
    """All assembly modes of each input: slot `k < 8` is the up branch, `k >= 8` the down."""

    poses: np.ndarray  # (n, 16, 7): x y z qw qx qy qz per slot
    slot_status: np.ndarray  # (n, 16) uint32; NO_ASSEMBLY marks an unused slot
    status: np.ndarray  # (n,) uint32


class JacobianResult(NamedTuple):
    """The Jacobian `J` (row-major 6×6 per pose), determinants and condition numbers."""

    J: np.ndarray  # (n, 6, 6)
    det_jdir: np.ndarray
    det_d: np.ndarray
    det_b: np.ndarray
    cond_jdir: np.ndarray
    cond_orient: np.ndarray
    status: np.ndarray


class CheckResult(NamedTuple):
    """Interference measures of each pose (pairs ordered 12, 23, 31)."""

    theta1: np.ndarray  # (n, 3)
    theta2: np.ndarray  # (n, 3)
    dz: np.ndarray  # (n, 3)
    ds: np.ndarray  # (n, 3)
    dzs: np.ndarray  # (n, 3)
    angle_ok: np.ndarray  # (n,) bool
    distance_ok: np.ndarray  # (n,) bool
    status: np.ndarray


_native.set_result_types(FkSolutions, JacobianResult, CheckResult)
