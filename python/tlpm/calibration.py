"""Calibration in process: `tlpm calibrate` and `tlpm calibrate --validate` on numpy arrays,
through the command's own pipeline, so that the identified geometry and the report are the
command's `--json`, field for field (docs/calibration.md in the repository)."""

from __future__ import annotations

import json
import os
from typing import Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

#: Reflector targets: a `--targets` file's path, a mapping name -> (x, y, z), or a sequence of
#: (name, (x, y, z)) (mm, platform frame). The measured columns follow this order.
Targets = Union[str, "os.PathLike[str]", Mapping[str, Sequence[float]], Sequence[Tuple[str, Sequence[float]]]]


class Residuals(NamedTuple):
    """Each row's residuals before and after the fit (mm and degrees, `columns` names them)."""

    columns: list  # the residuals' names, e.g. l1_mm ... phi3_deg (inverse) or x_mm ... (forward)
    row: np.ndarray  # (m,) the row numbers (1 = readings[0], as the command numbers a file's rows)
    used: np.ndarray  # (m,) bool: False for an outlier left out of the final fit
    before: np.ndarray  # (m, k) with the nominal geometry (and the registration alone)
    after: np.ndarray  # (m, k) with the identified geometry


class CalibrationResult(NamedTuple):
    """What `calibrate` identified: the complete calibrated `geometry`, the `report` (every
    field of `tlpm calibrate --json`: params, std, nominal, rms_before, rms_after, iterations,
    singular_values, condition, unidentifiable, combinations, fixed, outliers, rows_used,
    rows_rejected, sigma_ratio, fingerprint, residual, frame, targets, and for tracker data
    convention) and the per-row `residuals`."""

    geometry: _native.Geometry
    report: dict
    residuals: Residuals


class ValidationResult(NamedTuple):
    """A validation: the `report` (the fields of `tlpm calibrate --validate --json`: rows_used,
    rows_rejected, the RMS and worst errors, fingerprint), each predicted row's number `row`
    and its errors `errors` (m, k), named by `columns`."""

    report: dict
    columns: list
    row: np.ndarray
    errors: np.ndarray


def _targets(targets: Optional[Targets]):
    if targets is None:
        return None
    if isinstance(targets, (str, os.PathLike)):
        return _native.read_targets(os.fspath(targets))
    items = targets.items() if isinstance(targets, Mapping) else targets
    out = []
    for item in items:
        try:
            name, pos = item
            x, y, z = (float(v) for v in pos)
        except (TypeError, ValueError):
            raise TypeError(f"targets: each target must be (name, (x, y, z)), got {item!r}") from None
        out.append((str(name), (x, y, z)))
    return out


def calibrate(
    readings: np.ndarray,
    measured: np.ndarray,
    *,
    geometry: Optional[_native.Geometry] = None,
    params: str = "all",
    targets: Optional[Targets] = None,
    residual: Optional[str] = None,
    frame: str = "auto",
    sigma_mm: float = 0.01,
    sigma_deg: float = 0.005,
    max_iterations: int = 100,
) -> CalibrationResult:
    """Identifies a built robot's geometry from measurements, as `tlpm calibrate --json` does
    from a file with the same options.

    `readings` is (n, 6) float64 (l1, l2, l3 in mm from home; phi1..phi3 in radians), one row
    per measurement; `measured` is (n, 7) poses (x, y, z mm, qw, qx, qy, qz) or, with
    `targets`, (n, 3 × targets) positions (each target's x, y, z in the tracker's frame, mm).
    Both are C-contiguous float64 (else `TypeError`/`ValueError`). `geometry` is the nominal
    geometry the fit starts from (default: the embedded one); `params`, `residual` (`inverse`
    or `forward`), `frame` (`auto`, `fit`, `nominal`), `sigma_mm`, `sigma_deg` and
    `max_iterations` are the command's `--params`, `--residual`, `--frame`, `--sigma-mm`,
    `--sigma-deg` and `--max-iterations`.

    Rows are numbered from 1 (row 1 is `readings[0]`), as the command numbers a file's data
    rows: a row with a NaN or an unusable value is listed in `report["rows_rejected"]` with the
    reason and the rest are used. A bad option raises `ValueError`; a calibration that gives no
    geometry raises a `CalibrationError`: `TooFewRowsError` (with `usable`, `params`, `needed`,
    `rejected`), `DivergedError`, `RegistrationError` or `TargetsError`. The GIL is released
    while it fits.
    """
    g = geometry if geometry is not None else _native.Geometry.default()
    text, cal, columns, rows, used, before, after = _native.calibrate(
        g,
        readings,
        measured,
        str(params),
        _targets(targets),
        None if residual is None else str(residual),
        str(frame),
        float(sigma_mm),
        float(sigma_deg),
        int(max_iterations),
    )
    k = len(columns)
    res = Residuals(
        list(columns),
        np.asarray(rows, dtype=np.int64),
        np.asarray(used, dtype=bool),
        np.asarray(before, dtype=np.float64).reshape(-1, k),
        np.asarray(after, dtype=np.float64).reshape(-1, k),
    )
    return CalibrationResult(cal, json.loads(text), res)


def validate(
    readings: np.ndarray,
    measured: np.ndarray,
    *,
    geometry: Optional[_native.Geometry] = None,
    targets: Optional[Targets] = None,
    sigma_mm: float = 0.01,
) -> ValidationResult:
    """Predicts each row's measured quantity from its readings with `geometry` (its frames;
    for targets, their positions) and reports the RMS and worst errors, as `tlpm calibrate
    --validate --json` does: fresh measurements checking a calibrated geometry. The arrays
    are as for `calibrate`. Rows that cannot be predicted are in `report["rows_rejected"]`;
    when none can be, `TooFewRowsError`."""
    g = geometry if geometry is not None else _native.Geometry.default()
    text, columns, rows, values = _native.validate(g, readings, measured, _targets(targets), float(sigma_mm))
    k = len(columns)
    return ValidationResult(
        json.loads(text),
        list(columns),
        np.asarray(rows, dtype=np.int64),
        np.asarray(values, dtype=np.float64).reshape(-1, k),
    )
