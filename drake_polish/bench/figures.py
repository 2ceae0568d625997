"""The benchmark's figures: a median and spread of repeated measurements (figure), or
{"status": "unavailable", "why": ...} when the piece it measures is missing (Unavailable,
need, bench_module)."""

from __future__ import annotations

import importlib
import statistics


class Unavailable(Exception):
    """A piece the figure needs is not there (yet)."""


def unavailable(why: str) -> dict:
    return {"status": "unavailable", "why": why}


def paired_ratio(numerators, denominators) -> float:
    """The median of each pair's ratio a_r / b_r (repeat r measured side by side, sharing the
    machine's state of the moment), not the ratio of the medians (which a machine whose speed
    drifts between repeats swings)."""
    pairs = list(zip(numerators, denominators, strict=True))
    if not pairs:
        raise ValueError("no pairs")
    return statistics.median(float(a) / float(b) for a, b in pairs)


def figure(samples, unit: str, **extra) -> dict:
    """Median and spread of repeated measurements."""
    xs = [float(x) for x in samples]
    if not xs:
        raise ValueError("no samples")
    med = statistics.median(xs)
    lo, hi = min(xs), max(xs)
    out = {
        "median": med,
        "spread": {"min": lo, "max": hi, "rel": (hi - lo) / med if med else float("nan")},
        "unit": unit,
        "repeats": len(xs),
        "samples": xs,
    }
    out.update(extra)
    return out


def is_figure(value) -> bool:
    return isinstance(value, dict) and "median" in value


def bench_module(name: str):
    """drake_polish.bench.<name>, imported when its group runs (a benchmark that cannot
    import, e.g. for an optional package, makes its figures unavailable rather than the run
    fail), or Unavailable."""
    try:
        return importlib.import_module(f"drake_polish.bench.{name}")
    except ImportError as err:
        raise Unavailable(f"drake_polish.bench.{name} not importable ({err})") from None


def need(module: str, attr: str | None = None):
    """Imports module (and attr from it) or raises Unavailable naming what is missing."""
    try:
        mod = importlib.import_module(module)
    except ImportError as err:
        raise Unavailable(f"{module} not importable ({err})") from None
    if attr is None:
        return mod
    if not hasattr(mod, attr):
        raise Unavailable(f"{module}.{attr} does not exist yet")
    return getattr(mod, attr)


def rig_figure(runs, scenario, sim_s: float, rig: str) -> dict:
    """The figure of a plant-only rig's runs, each (wall-clock RTF, CPU-time RTF, contacts)."""
    return figure(
        [r[0] for r in runs],
        "x real time",
        cpu_time=figure([r[1] for r in runs], "x real time (CPU time)"),
        sim_s=sim_s,
        contacts=int(runs[0][2]),
        time_step=float(scenario.plant_config.time_step),
        resolution_hint_m=float(scenario.wheel.resolution_hint),
        rig=rig,
    )
