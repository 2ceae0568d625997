"""The project's benchmarks (issue #8) as functions, measured side by side in one run.

Every figure is a dict

    {"median": x, "spread": {"min", "max", "rel"}, "unit": "...", "repeats": n,
     "samples": [...], ...}

(rel = (max - min) / median), or {"status": "unavailable", "why": "..."} when the piece
it measures is missing (an optional package, an analysis script, a trained model) so the
command stays useful while the project grows. A piece that exists is measured for real:
its failure is reported as {"status": "error", "why": ...}, never hidden.

The groups (bench.GROUPS) are one module each under drake_polish/bench/groups/; the figures'
format is drake_polish/bench/figures.py, the configuration bench/config.py, the goals
bench/goals.py and the text summary bench/summary.py. The measurements reuse their authors'
code: the DMP side by side with movement_primitives is drake_polish/bench/dmp.py, the
plant-only rig drake_polish/bench/station_contact.py, the collection throughput
drake_polish/bench/collect.py; the closed loop is sim.closed_loop.simulate_polishing and the
training feedback.training.train.

    from drake_polish.bench.config import BenchConfig
    from drake_polish.bench.runner import run_bench
    results = run_bench(BenchConfig.quick())     # or BenchConfig() for the full run

Timings are wall clock. On a shared machine they are contaminated by the other load:
results["machine"] records the load average before and after each figure.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
import traceback
from importlib import metadata
from pathlib import Path
from typing import Callable

import drake_polish
from drake_polish.bench import GROUPS
from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import Unavailable, unavailable
from drake_polish.bench.goals import evaluate_goals
from drake_polish.bench.groups.closed_loop import bench_closed_loop, closed_loop_vs_plant
from drake_polish.bench.groups.collect import bench_collect
from drake_polish.bench.groups.dmp import DMP_FIGURES, bench_dmp
from drake_polish.bench.groups.inference import bench_inference
from drake_polish.bench.groups.plant import bench_plant_only
from drake_polish.bench.groups.removal import bench_removal_map
from drake_polish.bench.groups.training import bench_training
from drake_polish.bench.inputs import prepare_skill

FORMAT = "drake_polish.bench"
VERSION = 1


# The checkout this package runs from (an editable install's): the docs name runs relative to it.
CHECKOUT = Path(drake_polish.__file__).resolve().parents[1]


def checkout_relative(path, root: Path = CHECKOUT) -> str:
    """path relative to the checkout when it lies inside it (runs/demo/timings.json), else as
    given: what the results and docs/performance.md name, never the machine's own layout."""
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return str(path)


def reproduction_wall_time(run_dir, root: Path = CHECKOUT) -> dict:
    """The reproduction's wall time from a run directory's timings.json (study/reproduce.py's
    stages, s): the stages, their sum and the last invocation's total, and the file, relative
    to the checkout `root` when inside it. Nothing is run."""
    path = Path(run_dir) / "timings.json"
    if not path.is_file():
        raise Unavailable(f"{path} does not exist (run `drake-polish reproduce` or `make demo` first)")
    timings = json.loads(path.read_text())
    stages = {k: float(v) for k, v in timings.items() if not k.startswith("total")}
    return {
        "stages_s": stages,
        "stages_sum_s": float(sum(stages.values())),
        "last_invocation_s": float(timings["total (this invocation)"])
        if "total (this invocation)" in timings
        else None,
        "unit": "s",
        "source": checkout_relative(path, root),
        "note": "wall time per stage as recorded by the run (a resumed run records only the stages it redid)",
    }


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    commit = None
    try:
        commit = (
            subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"],
                cwd=Path(__file__).parent,
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "load_average_start": list(os.getloadavg()),
        "git_commit": commit,
        "versions": {
            "python": platform.python_version(),
            "drake": _version("drake"),
            "torch": _version("torch"),
            "numpy": _version("numpy"),
            "numba": _version("numba"),
            "movement_primitives": _version("movement_primitives"),
            "drake_polish": drake_polish.__version__,
        },
    }


def run_bench(config: BenchConfig, log: Callable[[str], None] | None = None) -> dict:
    """Runs the selected groups; returns the results dict (format drake_polish.bench v1)."""
    log = log or (lambda msg: None)
    selected = config.only or GROUPS
    for name in selected:
        if name not in GROUPS:
            raise ValueError(f"unknown benchmark group {name!r} (one of {', '.join(GROUPS)})")
    results = {
        "format": FORMAT,
        "version": VERSION,
        "quick": config.quick_mode,
        "config": dataclasses.asdict(config),
        "machine": machine_info(),
        "figures": {},
        "runs": {},
    }
    figures = results["figures"]
    own_scratch = config.scratch is None
    scratch = Path(tempfile.mkdtemp(prefix="drake_polish_bench_") if own_scratch else config.scratch)
    scratch.mkdir(parents=True, exist_ok=True)
    skill: dict = {}

    def get_skill():
        if "dir" not in skill:
            skill["dir"], skill["info"] = prepare_skill(config, scratch)
            results["skill"] = skill["info"]
        return skill["dir"]

    plan = {
        "plant": (("plant_only_rtf", "plant_only_rtf_pressed"), lambda: bench_plant_only(config)),
        "closed_loop": (
            (
                "closed_loop_rtf",
                "closed_loop_rtf_no_feedback",
                "closed_loop_rtf_coarse_contact",
                "plant_only_rtf_following",
                "plant_only_rtf_pressed_paired",
                "closed_loop_pairs",
                "closed_loop_profile",
            ),
            lambda: bench_closed_loop(config, get_skill()),
        ),
        "removal": (("closed_loop_removal_map",), lambda: bench_removal_map(config, get_skill())),
        "dmp": (tuple(n for n, *_ in DMP_FIGURES), lambda: bench_dmp(config)),
        "training": (
            ("pmnn_train_s", "pmnn_epoch_ms", "pmdrnn_train_s", "pmdrnn_epoch_ms"),
            lambda: bench_training(config),
        ),
        "inference": (("inference_us_per_step",), lambda: bench_inference(config)),
        "collect": (
            ("collect_episodes_per_min", "collect_episodes_per_cpu_hour", "collect_dask_episodes_per_min"),
            lambda: bench_collect(config, get_skill(), scratch),
        ),
    }
    try:
        for name in GROUPS:
            if name not in selected:
                continue
            keys, fn = plan[name]
            log(f"bench {name} ...")
            start = time.perf_counter()
            load0 = os.getloadavg()
            try:
                figures.update(fn())
                status = "ok"
            except Unavailable as err:
                for k in keys:
                    figures[k] = unavailable(str(err))
                status = "unavailable"
            except Exception as err:  # a piece that exists but fails: visible, not fatal
                why = f"{type(err).__name__}: {err}"
                for k in keys:
                    figures[k] = {"status": "error", "why": why}
                results["runs"].setdefault("tracebacks", {})[name] = traceback.format_exc()
                status = "error"
            results["runs"][name] = {
                "status": status,
                "wall_s": time.perf_counter() - start,
                "load_average_before": list(load0),
                "load_average_after": list(os.getloadavg()),
            }
            log(f"bench {name}: {status} in {results['runs'][name]['wall_s']:.1f} s")
    finally:
        if own_scratch:
            shutil.rmtree(scratch, ignore_errors=True)
    ratio = closed_loop_vs_plant(figures)
    if ratio is not None:
        figures["closed_loop_vs_plant"] = ratio
    if config.reproduction is not None:
        try:
            figures["reproduction_wall_s"] = reproduction_wall_time(config.reproduction)
        except Unavailable as err:
            figures["reproduction_wall_s"] = unavailable(str(err))
    results["machine"]["load_average_end"] = list(os.getloadavg())
    results["goals"] = evaluate_goals(results)
    return results
