"""The report's removal section (study/report.py) on removal.npz files made by the numpy core."""

import numpy as np
import pytest

from drake_polish.sim.removal import RemovalGrid, RemovalRecord, polygon_fan, save_removal
from drake_polish.study.report import plot_removal_profiles, removal_summary


def _print(path, scale: float, shift: float = 0.0):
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
