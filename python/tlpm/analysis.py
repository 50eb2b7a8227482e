"""Workspace analysis and plane maps in process: the numbers of `tlpm workspace --json` and
`tlpm map --json`, from the same Rust functions, with the cells as numpy arrays."""

from __future__ import annotations

import json
from typing import Optional, Sequence

import numpy as np

from . import _native


class WorkspaceReport:
    """A workspace sample (docs/guide.md, "Workspace"): every number of `tlpm workspace --json`
    as an attribute (`reachable_volume_m3`, `usable_volume_m3`, `gci`, `bounds_mm`, …; `report`
    holds them as the command's dict), the grid (`x`, `y`, `z`: the cell centres, mm), and with
    `cells=True` the cells as (nz, ny, nx) arrays: `cell_class` (class bits), `reachable`,
    `usable`, `kappa_jdir`, `kappa_orient`."""

    def __init__(self, report: dict, n, bounds, cells):
        self.report = report
        for k, v in report.items():
            setattr(self, k, v)
        self.x, self.y, self.z = (
            np.array([b[0] + (i + 0.5) * (b[1] - b[0]) / m for i in range(m)]) for b, m in zip(bounds, n)
        )
        shape = (n[2], n[1], n[0])
        if cells is not None:
            cls, kj, ko = cells
            self.cell_class = np.frombuffer(bytes(cls), dtype=np.uint8).reshape(shape)
            self.reachable = (self.cell_class & 1) != 0
            self.usable = (self.cell_class & 2) != 0
            self.kappa_jdir = np.asarray(kj, dtype=np.float64).reshape(shape)
            self.kappa_orient = np.asarray(ko, dtype=np.float64).reshape(shape)

    def __repr__(self) -> str:
        return (
            f"WorkspaceReport(reachable_volume_m3={self.reachable_volume_m3!r}, "
            f"usable_volume_m3={self.usable_volume_m3!r}, gci={self.gci!r})"
        )


def workspace(
    geometry: Optional[_native.Geometry] = None,
    *,
    resolution: int = 100,
    orientation: Optional[Sequence[float]] = None,
    rpy_deg: Optional[Sequence[float]] = None,
    tilt_deg: float = 0.0,
    tilt_dirs: int = 8,
    kappa_max: float = 100.0,
    cells: bool = False,
) -> WorkspaceReport:
    """The reachable and usable workspace of `geometry` (default: the embedded one) on a
    `resolution`³ grid at `orientation` (a unit quaternion qw, qx, qy, qz) or `rpy_deg`, and
    each of `tilt_dirs` tilts of `tilt_deg` from it; usable means κ ≤ `kappa_max` and no
    interference at every orientation. The same validation and numbers as `tlpm workspace
    --local --json` with those flags (`ValueError` for a bad option). The GIL is released
    while it computes."""
    g = geometry if geometry is not None else _native.Geometry.default()
    text, n, bounds, kept = _native.workspace_report(
        g,
        int(resolution),
        None if orientation is None else [float(v) for v in orientation],
        None if rpy_deg is None else [float(v) for v in rpy_deg],
        float(tilt_deg),
        int(tilt_dirs),
        float(kappa_max),
        bool(cells),
    )
    return WorkspaceReport(json.loads(text), n, bounds, kept)


class PlaneMap:
    """A map of one index over a plane (docs/guide.md, "Maps"): every number of `tlpm map
    --json` as an attribute (`plane_gci`, `gci`, `index_min`, …; `report` the dict), the cell
    centres `h` and `v` along the plane's two axes (mm), and (n, n) arrays indexed [v, h]:
    `values` (the index), `reachable`, `usable`, `det_d`, `det_b`, `status`."""

    def __init__(self, report: dict, bounds, reachable, usable, values, det_d, det_b, status):
        self.report = report
        for k, v in report.items():
            setattr(self, k, v)
        n = report["resolution"]
        self.h, self.v = (np.array([b[0] + (i + 0.5) * (b[1] - b[0]) / n for i in range(n)]) for b in bounds)
        self.reachable = np.asarray(reachable, dtype=bool).reshape(n, n)
        self.usable = np.asarray(usable, dtype=bool).reshape(n, n)
        self.values = np.asarray(values, dtype=np.float64).reshape(n, n)
        self.det_d = np.asarray(det_d, dtype=np.float64).reshape(n, n)
        self.det_b = np.asarray(det_b, dtype=np.float64).reshape(n, n)
        self.status = np.asarray(status, dtype=np.uint32).reshape(n, n)

    def __repr__(self) -> str:
        return f"PlaneMap(plane={self.plane!r}, index={self.index!r}, plane_gci={self.plane_gci!r})"


def map_plane(
    geometry: Optional[_native.Geometry] = None,
    *,
    plane: str = "y=0",
    index: str = "dexterity",
    resolution: int = 200,
    gci_resolution: int = 50,
    orientation: Optional[Sequence[float]] = None,
    rpy_deg: Optional[Sequence[float]] = None,
    kappa_max: float = 100.0,
) -> PlaneMap:
    """The map of `index` (`dexterity`, `kappa-jdir`, … as `tlpm map --index`) over `plane`
    (`x=V`, `y=V` or `z=V`, mm) at one orientation: the numbers of `tlpm map --local --json`
    with those flags, and the cells as arrays. The GIL is released while it computes."""
    g = geometry if geometry is not None else _native.Geometry.default()
    out = _native.map_report(
        g,
        str(plane),
        str(index),
        int(resolution),
        int(gci_resolution),
        None if orientation is None else [float(v) for v in orientation],
        None if rpy_deg is None else [float(v) for v in rpy_deg],
        float(kappa_max),
    )
    return PlaneMap(json.loads(out[0]), *out[1:])
