"""The examples/ scripts run as a user would run them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("script", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_example_has_a_command_line(script):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--help"], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stderr


@pytest.mark.slow
def test_closed_loop_example_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "closed_loop.py"), "--duration", "1.0"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "normal force RMSE" in proc.stdout
