"""The report's removal section (study/report_data.py, report_figures.py) on removal.npz files made by the numpy core."""

import json

import numpy as np
import pytest

from drake_polish.errors import InputError
from drake_polish.fileio import write_json
from drake_polish.sim.removal import RemovalGrid, RemovalRecord, polygon_fan, removal_metrics, save_removal
from drake_polish.study.report_data import removal_summary
from drake_polish.study.report_figures import plot_removal_profiles


def _print(path, scale: float, shift: float = 0.0, metrics: bool = True):
    """A moving box's print in removal.npz and, as an evaluation writes them, its removal
    metrics in metrics.json beside it."""
    grid = RemovalGrid.covering((-0.05, 0.05), (-0.03, 0.03), cell=0.0005)
    rec = RemovalRecord(grid=grid, rate_hz=50.0)
    dt = 0.02
    for k in range(100):
        cx = -0.02 + 0.0004 * (k + 0.5) + shift
        box = np.array([[cx - 0.005, -0.01], [cx + 0.005, -0.01], [cx + 0.005, 0.01], [cx - 0.005, 0.01]])
        grid.deposit_triangles(*polygon_fan(box, np.full(4, scale * 1e-9)), dt)
        rec.t.append((k + 0.5) * dt)
        rec.dt.append(dt)
        rec.F_n.append(20.0)
        rec.v.append(2.4)
        rec.centre.append([cx, 0.0])
    save_removal(path, rec)
    if metrics:
        write_json(path.with_name("metrics.json"), dict(removal_metrics(rec), force_rmse_n=1.0))


def test_removal_summary_and_profiles(tmp_path):
    assert removal_summary(tmp_path) is None
    _print(tmp_path / "eval" / "env_00" / "none" / "removal.npz", 1.0)
    _print(tmp_path / "eval" / "env_00" / "pmnn" / "removal.npz", 1.1)
    r = removal_summary(tmp_path)
    assert r["reference"] is None and r["mean"]["none"]["depth_error_rel"] is None
    assert r["mean"]["pmnn"]["volume_m3"] == pytest.approx(1.1 * r["mean"]["none"]["volume_m3"], rel=1e-9)
    _print(tmp_path / "nominal" / "removal.npz", 1.0)
    r = removal_summary(tmp_path)
    assert r["reference"] == "nominal/removal.npz"
    assert r["mean"]["none"]["depth_error_rel"] == pytest.approx(0.0, abs=1e-12)
    assert r["mean"]["pmnn"]["depth_error_rel"] == pytest.approx(0.1, rel=1e-6)  # 10 % deeper everywhere
    assert r["mean"]["pmnn"]["centreline_cov"] == pytest.approx(r["mean"]["none"]["centreline_cov"], rel=1e-9)
    assert r["mean"]["linear"]["volume_m3"] is None
    out = plot_removal_profiles(tmp_path)
    assert out.name == "removal_profiles_env_00.png" and out.stat().st_size > 5000


def test_the_table_reads_metrics_json(tmp_path):
    """The volume and the CoV come from metrics.json (the closed loop's numbers), not the map;
    a map without them is an unfinished evaluation, named."""
    path = tmp_path / "eval" / "env_00" / "none" / "removal.npz"
    _print(path, 1.0)
    metrics = json.loads(path.with_name("metrics.json").read_text())
    write_json(
        path.with_name("metrics.json"), dict(metrics, removal_volume_m3=1.5e-11, removal_centreline_depth_cov=0.25)
    )
    r = removal_summary(tmp_path)["per_environment"]["env_00"]["none"]
    assert r["volume_m3"] == 1.5e-11 and r["centreline_cov"] == 0.25
    assert r["depth_max_m"] == metrics["removal_depth_max_m"]
    _print(tmp_path / "eval" / "env_00" / "pmnn" / "removal.npz", 1.0, metrics=False)
    with pytest.raises(InputError, match="pmnn/metrics.json"):
        removal_summary(tmp_path)


def test_one_shift_per_environment_does_not_forgive_a_lag(tmp_path):
    """The plate moved 2 mm under the path (every controller's track with it) and one
    controller 3 mm behind the others: the environment's shift (the nominal skill's) removes
    the plate's offset for all, and leaves the lagging controller's error; its own best shift
    forgives that too."""
    _print(tmp_path / "nominal" / "removal.npz", 1.0)
    _print(tmp_path / "eval" / "env_00" / "none" / "removal.npz", 1.0, shift=0.002)
    _print(tmp_path / "eval" / "env_00" / "pmnn" / "removal.npz", 1.0, shift=0.002)
    _print(tmp_path / "eval" / "env_00" / "force_pi" / "removal.npz", 1.0, shift=0.005)
    rows = removal_summary(tmp_path)["per_environment"]["env_00"]
    for c in ("none", "pmnn", "force_pi"):
        assert rows[c]["depth_error_rel"] > 0.1  # the 2 mm offset unshifted (0.14)
        assert rows[c]["env_shift_mm"] == pytest.approx([0.0, -2.0])  # (y, x): moved back onto the reference
        assert rows[c]["depth_error_shifted_rel"] == pytest.approx(0.0, abs=1e-9)
    assert rows["pmnn"]["depth_error_env_shifted_rel"] == pytest.approx(0.0, abs=1e-9)
    assert rows["force_pi"]["depth_error_env_shifted_rel"] > 0.1  # its 3 mm lag stays (0.14)
