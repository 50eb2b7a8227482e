"""`tlpm.calibrate` and `tlpm.validate` against `tlpm calibrate --json` (the CLI's pipeline on
a file): measurements planned and simulated by the CLI, then calibrated both ways, in the base
frame, in a tracker's frame with a 6-DOF probe, and with reflector targets; bad input."""

import json
import subprocess

import numpy as np
import pytest

import tlpm
from conftest import BIN_DIR, REPO

EXAMPLES = REPO / "examples" / "calibration"


def cli(*args):
    out = subprocess.run([str(BIN_DIR / "tlpm"), *map(str, args)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"tlpm {args}: {out.stderr}"
    return out.stdout


def measurements(tmp_path, n, seed, *extra):
    """Plans `n` poses (seed), simulates the truth's measurements of them; returns the file
    and its readings and measured columns as arrays."""
    poses, meas = tmp_path / f"poses-{seed}.csv", tmp_path / f"meas-{seed}{len(extra)}.csv"
    cli("calibrate", "--plan", n, "--seed", seed, "--output", poses)
    cli("calibrate", "--simulate", EXAMPLES / "truth.toml", "--poses", poses, "--output", meas, *extra)
    data = np.loadtxt(meas, delimiter=",", skiprows=1, ndmin=2)
    return meas, np.ascontiguousarray(data[:, :6]), np.ascontiguousarray(data[:, 6:])


def test_a_base_frame_calibration_equals_the_cli(tmp_path):
    path, readings, measured = measurements(tmp_path, 120, 1)
    want = json.loads(cli("calibrate", "--input", path, "--output", tmp_path / "cal.toml", "--json"))
    got = tlpm.calibrate(readings, measured)
    assert got.report == want
    assert got.geometry == tlpm.Geometry.load(tmp_path / "cal.toml")
    assert got.geometry.fingerprint == want["fingerprint"]
    assert got.geometry != tlpm.Geometry.default()
    # The residuals: every row, the after column far smaller than the before one.
    r = got.residuals
    assert r.columns[:3] == ["l1_mm", "l2_mm", "l3_mm"] and r.before.shape == (len(readings), 6)
    assert list(r.row) == list(range(1, len(readings) + 1))
    assert np.sqrt(np.mean(r.after[:, :3] ** 2)) < 0.1 * np.sqrt(np.mean(r.before[:, :3] ** 2))
    # A subset of the parameters, as --params takes it.
    want = json.loads(cli("calibrate", "--input", path, "--params", "l_offset,phi_offset_deg", "--json"))
    assert tlpm.calibrate(readings, measured, params="l_offset,phi_offset_deg").report == want
    # Validation of the calibrated geometry on fresh rows equals the CLI's.
    held, hr, hm = measurements(tmp_path, 40, 9)
    want = json.loads(cli("calibrate", "--validate", "--input", held, "--geometry", tmp_path / "cal.toml", "--json"))
    v = tlpm.validate(hr, hm, geometry=got.geometry)
    assert v.report == want
    assert v.errors.shape == (want["rows_used"], len(v.columns))


def test_a_tracker_frame_and_targets_equal_the_cli(tmp_path):
    path, readings, measured = measurements(tmp_path, 150, 1, "--random-frame", "--seed", "4")
    want = json.loads(cli("calibrate", "--input", path, "--json"))
    got = tlpm.calibrate(readings, measured)
    assert want["frame"]["fitted"] is True and got.report == want
    want = json.loads(cli("calibrate", "--input", path, "--residual", "forward", "--json"))
    assert tlpm.calibrate(readings, measured, residual="forward").report == want
    # Reflector targets: the file, a mapping or a list give the same fit, and the CLI's.
    true_targets = EXAMPLES / "targets-true.toml"
    tpath, tr, tm = measurements(tmp_path, 150, 2, "--random-frame", "--targets", true_targets)
    drawing = EXAMPLES / "targets.toml"
    want = json.loads(cli("calibrate", "--input", tpath, "--targets", drawing, "--json"))
    got = tlpm.calibrate(tr, tm, targets=drawing)
    assert got.report == want and got.geometry.fingerprint == want["fingerprint"]
    listed = tlpm.calibration._native.read_targets(str(drawing))
    assert tlpm.calibrate(tr, tm, targets=dict(listed)).report == want
    assert tlpm.calibrate(tr, tm, targets=listed).report == want
    assert got.residuals.columns[0].endswith("_mm")
    identified = [(t["name"], t["position"]) for t in got.report["targets"]]
    v = tlpm.validate(tr, tm, geometry=got.geometry, targets=identified)
    assert v.report["rows_used"] == len(tr) and v.report["rms_target_mm"] < 0.05


def test_bad_input_is_typed_and_bad_rows_are_listed(tmp_path):
    path, readings, measured = measurements(tmp_path, 120, 1)
    # A NaN row and an impossible row: rejected with reasons, the rest used (as the CLI does
    # with the same rows in its file).
    r, m = readings.copy(), measured.copy()
    r[4, 1] = np.nan
    m[7, :] = [1e6, 0, 0, 1, 0, 0, 0]
    got = tlpm.calibrate(r, m)
    rejected = {e["row"]: e["reason"] for e in got.report["rows_rejected"]}
    assert 5 in rejected and "finite" in rejected[5], rejected
    assert 8 in rejected, rejected
    assert got.report["rows_used"] <= len(r) - 2
    lines = path.read_text().splitlines()
    lines[5] = lines[5].replace(lines[5].split(",")[1], "NaN", 1)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    assert 5 in {e["row"] for e in json.loads(cli("calibrate", "--input", bad, "--json"))["rows_rejected"]}
    # Too few rows: typed, with the counts and the reasons.
    with pytest.raises(tlpm.TooFewRowsError) as e:
        tlpm.calibrate(readings[:5].copy(), measured[:5].copy())
    assert e.value.usable == 5 and e.value.needed > 5 and e.value.params > 0
    assert isinstance(e.value, tlpm.CalibrationError) and isinstance(e.value, tlpm.TlpmError)
    nan = np.full((3, 6), np.nan)
    with pytest.raises(tlpm.TooFewRowsError) as e:
        tlpm.validate(nan, np.zeros((3, 7)))
    assert [row for row, _ in e.value.rejected] == [1, 2, 3]
    # Bad options: ValueError with the command's words.
    for kw, word in [({"params": "nope"}, "--params"), ({"frame": "up"}, "frame"), ({"residual": "side"}, "residual"),
                     ({"sigma_mm": 0.0}, "--sigma-mm"), ({"max_iterations": 0}, "--max-iterations")]:
        with pytest.raises(ValueError, match=word):
            tlpm.calibrate(readings, measured, **kw)
    # Bad targets: typed.
    with pytest.raises(tlpm.TargetsError, match="cannot read"):
        tlpm.calibrate(readings, measured, targets=tmp_path / "none.toml")
    with pytest.raises(tlpm.TargetsError, match="forward"):
        tlpm.calibrate(readings, np.zeros((len(readings), 3)), targets={"t1": (0, 0, 10)}, residual="inverse")
    with pytest.raises(ValueError, match="targets"):
        tlpm.calibrate(readings, np.zeros((len(readings), 6)), targets={"a": (0, 0, 1), "b": (0, 0, 1.0001)})
    with pytest.raises(TypeError, match="targets"):
        tlpm.calibrate(readings, measured, targets=[("t1", 3.0)])
    # Arrays: as the client's rules.
    with pytest.raises(TypeError, match="float64"):
        tlpm.calibrate(readings.astype(np.float32), measured)
    with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
        tlpm.calibrate(readings, measured[:, :6].copy())
    with pytest.raises(ValueError, match="rows"):
        tlpm.calibrate(readings, measured[:-1].copy())
    with pytest.raises(ValueError, match="C-contiguous"):
        tlpm.calibrate(np.asfortranarray(readings), measured)
