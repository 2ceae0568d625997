"""Installable anywhere: the wheel built from the project, installed (not editable) into a
fresh venv, runs from a directory outside the checkout, with the models it ships.

The venv gets no dependencies of its own: a .pth line names the running interpreter's
site-packages (drake, torch, numpy, ... as installed for the tests), since
`--system-site-packages` would reach only the base interpreter's. A path from a .pth line is
appended after the venv's own site-packages and its own .pth files are not run, so the
editable install of the checkout that may live there stays out of the way: the test checks
that the drake_polish imported is the installed one.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _project_site_packages() -> list[str]:
    dirs = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()]
    return list(dict.fromkeys(d for d in dirs if os.path.isdir(d)))


@pytest.mark.slow
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    # Build from a copy of what the wheel is made of, so nothing is written into the checkout
    # and nothing else of it (tests, analysis/, the top-level models link) can be reached.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(REPO / name, src / name)
    shutil.copytree(
        REPO / "drake_polish", src / "drake_polish", ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyc")
    )
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--wheel-dir",
            str(wheels),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (wheel,) = wheels.glob("drake_polish-*.whl")

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(purelib, "project_dependencies.pth").write_text("\n".join(_project_site_packages()) + "\n")
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert install.returncode == 0, install.stdout[-3000:] + install.stderr[-3000:]

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}

    def run(*argv, timeout=600):
        proc = subprocess.run(
            [str(a) for a in argv], capture_output=True, text=True, cwd=elsewhere, env=env, timeout=timeout
        )
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        return proc

    where = run(
        python,
        "-c",
        "import drake_polish, drake_polish.scenario as s; print(drake_polish.__file__); print(s.NOMINAL_SCENARIO)",
    ).stdout.split()
    assert Path(where[0]).resolve().is_relative_to(venv.resolve()), where  # the installed package
    assert Path(where[1]).is_file() and Path(where[1]).resolve().is_relative_to(venv.resolve())
    for part in (
        "package.xml",
        "ur16e/ur16e.urdf",
        "ur10e/ur10e.urdf",
        "ur5e/ur5e.urdf",
        "tool/tool.sdf",
        "workpiece/workpiece.sdf",
    ):
        assert (Path(where[1]).parents[1] / part).is_file(), part

    cli = venv / "bin" / "drake-polish"
    assert "--skill" in run(cli, "simulate", "--help").stdout
    press = run(cli, "press", "--depth", "0.00125", "--duration", "1.0")
    contact = json.loads(press.stdout.strip().splitlines()[-1])
    assert 15.0 < contact["normal_force_n"] < 30.0
    assert "half spaces are not currently supported" not in press.stderr
