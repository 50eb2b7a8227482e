"""Type stubs of `tlpm._native`, the native module (python/src in the repository)."""

from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from ._types import CheckResult, JacobianResult

class TlpmError(Exception):
    """Base class of tlpm's errors."""

class GeometryError(TlpmError):
    """A geometry that cannot be loaded; `key` names the TOML key at fault ('' for the file)."""

    key: str

class CalibrationError(TlpmError):
    """A calibration that gave no geometry."""

class TooFewRowsError(CalibrationError):
    """Too few usable rows: `usable`, `params`, `needed`, and `rejected` [(row, reason)]."""

    usable: int
    params: int
    needed: int
    rejected: List[Tuple[int, str]]

class DivergedError(CalibrationError):
    """The fit did not converge, or not to a geometry."""

class RegistrationError(CalibrationError):
    """The tracker's frame cannot be registered."""

class TargetsError(CalibrationError):
    """Reflector targets that cannot be used."""

class Geometry:
    """A robot's geometry (immutable; pickles as its geometry file)."""

    @staticmethod
    def default() -> "Geometry":
        """The embedded default geometry."""
    @staticmethod
    def load(path: str) -> "Geometry":
        """The geometry file at `path` (GeometryError if missing or invalid)."""
    @staticmethod
    def from_toml(text: str) -> "Geometry":
        """The geometry of a geometry file's text."""
    @property
    def fingerprint(self) -> str:
        """16 hex digits, as `tlpm info` prints them."""
    def to_toml(self) -> str:
        """A complete geometry file (loads back to the same fingerprint)."""
    def _info_payload(self) -> List[float]: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

class Local:
    """The clients' calls on the kernels in this process (see tlpm.Local)."""

    def __init__(self, geometry: Optional[Geometry] = None) -> None: ...
    @property
    def geometry(self) -> Geometry:
        """The geometry the calls use."""
    def ik(
        self,
        poses: np.ndarray,
        modes: Optional[Sequence[int]] = None,
        out: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None,
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, 7) poses -> (l (n, 3), phi (n, 3), status (n,) uint32)."""
    def fk(self, inputs: np.ndarray, hint: Optional[np.ndarray] = None, out: Optional[Any] = None) -> Any:
        """(n, 6) inputs -> FkSolutions; with an (n, 7) hint: (poses (n, 7), status (n,))."""
    def jacobian(self, poses: np.ndarray, out: Optional[JacobianResult] = None) -> JacobianResult:
        """(n, 7) poses -> JacobianResult."""
    def check(self, poses: np.ndarray, out: Optional[CheckResult] = None) -> CheckResult:
        """(n, 7) poses -> CheckResult."""

def info_json(geometry: Optional[Geometry] = None) -> str:
    """`tlpm info --json` of `geometry` (default: the embedded one)."""

def workspace_report(
    geometry: Geometry,
    resolution: int,
    orientation: Optional[List[float]],
    rpy_deg: Optional[List[float]],
    tilt_deg: float,
    tilt_dirs: int,
    kappa_max: float,
    cells: bool,
) -> Tuple[str, List[int], List[List[float]], Optional[Tuple[List[int], List[float], List[float]]]]:
    """The `tlpm workspace --json` report (a JSON string), the grid, and the cells."""

def map_report(
    geometry: Geometry,
    plane: str,
    index: str,
    resolution: int,
    gci_resolution: int,
    orientation: Optional[List[float]],
    rpy_deg: Optional[List[float]],
    kappa_max: float,
) -> Tuple[str, List[List[float]], List[bool], List[bool], List[float], List[float], List[float], List[int]]:
    """The `tlpm map --json` report (a JSON string) and the map's cells."""

def kernel_seconds(op: str, n: int, calls: int, repeats: int) -> float:
    """Seconds per call of the Rust in-process kernel (the benchmark's baseline)."""

def options_bits(modes: Optional[Sequence[int]] = None) -> int:
    """The request header's options word of `modes=` (0: none; ValueError unless three ±1)."""

def set_result_types(fk_solutions: type, jacobian_result: type, check_result: type) -> None:
    """Sets the named result types (the package's `_types` module does, on import)."""

def calibrate(
    geometry: Geometry,
    readings: np.ndarray,
    measured: np.ndarray,
    params: str,
    targets: Optional[List[Tuple[str, Tuple[float, float, float]]]],
    residual: Optional[str],
    frame: str,
    sigma_mm: float,
    sigma_deg: float,
    max_iterations: int,
) -> Tuple[str, Geometry, List[str], List[int], List[bool], List[float], List[float]]:
    """`tlpm calibrate --json` on arrays: the report (JSON), the geometry, the residuals."""

def validate(
    geometry: Geometry,
    readings: np.ndarray,
    measured: np.ndarray,
    targets: Optional[List[Tuple[str, Tuple[float, float, float]]]],
    sigma_mm: float,
) -> Tuple[str, List[str], List[int], List[float]]:
    """`tlpm calibrate --validate --json` on arrays: the report (JSON) and each row's errors."""

def read_targets(path: str) -> List[Tuple[str, Tuple[float, float, float]]]:
    """The targets of a `--targets` file (TargetsError if unreadable or invalid)."""

class DesignTask:
    """A design task (docs/design.md); pickles with its poses."""

    @staticmethod
    def load(path: str) -> "DesignTask":
        """The task file at `path` (ValueError naming the key when it cannot be used)."""
    @staticmethod
    def from_toml(text: str, dir: Optional[str] = None) -> "DesignTask":
        """The task of a task file's text; `dir` resolves a relative `positions.file`."""
    @property
    def poses(self) -> List[Tuple[float, float, float, float, float, float, float]]:
        """The task's poses (base frame)."""
    @property
    def kappa_max(self) -> float:
        """The usable criterion's bound."""
    @property
    def index_names(self) -> List[str]:
        """The indices this task gives."""
    def __len__(self) -> int: ...

def design_index_names() -> List[str]:
    """The thirteen design indices, in order."""

def evaluate_designs(task: DesignTask, geometry: Geometry, keys: List[str], values: List[List[float]]) -> List[Any]:
    """Per design: its thirteen index values, or (key, message) when it is not a robot."""

class DesignOptimizer:
    """The search of `tlpm design optimize` as an ask/tell object."""

    def __init__(
        self,
        space: str,
        task: DesignTask,
        minimize: List[str],
        maximize: List[str],
        constraints: List[str],
        population: int,
        generations: int,
        seed: int,
        geometry: Optional[Geometry] = None,
    ) -> None: ...
    @property
    def task(self) -> DesignTask: ...
    @property
    def base(self) -> Geometry: ...
    @property
    def keys(self) -> List[str]: ...
    @property
    def population(self) -> int: ...
    @property
    def done(self) -> bool: ...
    def ask(self) -> List[List[float]]:
        """The next generation's designs."""
    def tell(self, results: List[Any]) -> None:
        """Their results, in order (as evaluate_designs gives them)."""
    def history(self) -> List[Tuple[int, int, int, float, List[float]]]: ...
    def objectives(self) -> List[Tuple[str, bool]]: ...
    def front(self) -> List[Tuple[List[float], List[float]]]: ...
    def knee(self) -> Optional[Tuple[List[float], Geometry]]: ...
    def infeasibility(self) -> str: ...
    def write(self, dir: str) -> None:
        """The command's files in `dir`."""
