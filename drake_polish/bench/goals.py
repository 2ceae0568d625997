"""The issue's goals, each against its measured figure."""

from __future__ import annotations

import math

from drake_polish.bench.figures import is_figure
from drake_polish.bench.groups.dmp import DMP_FIGURES


def _median(results: dict, *path):
    node = results.get("figures", {})
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if is_figure(node):
        return node["median"]
    return node if isinstance(node, (int, float)) else None


def evaluate_goals(results: dict) -> list[dict]:
    """The issue's goals, each with the measured value and met (True/False, None: not measured)."""
    goals = []

    def goal(name, figure_path, op, target, text, value=None):
        v = _median(results, *figure_path) if value is None else value
        met = None if v is None or not math.isfinite(v) else bool(op(v, target))
        entry = {"goal": name, "figure": ".".join(figure_path), "target": text, "value": v, "met": met}
        # the same goal on the CPU-time figure, where there is one: what an idle machine would give
        cpu = _median(results, *figure_path, "cpu_time")
        if cpu is not None and math.isfinite(cpu):
            entry["cpu_time_value"], entry["met_on_cpu_time"] = cpu, bool(op(cpu, target))
        goals.append(entry)

    ge, le = (lambda a, b: a >= b), (lambda a, b: a <= b)
    goal("closed loop real-time factor", ("closed_loop_rtf",), ge, 3.0, ">= 3")
    goal("closed loop real-time factor (stretch)", ("closed_loop_rtf",), ge, 5.0, ">= 5")
    ratio = results.get("figures", {}).get("closed_loop_vs_plant") or {}
    goal(
        "closed loop (feedback) / plant-only limit, CPU time",
        ("closed_loop_vs_plant", "with_feedback_over_plant_cpu"),
        ge,
        0.6,
        ">= 0.6",
        value=ratio.get("with_feedback_over_plant_cpu"),
    )
    goal("closed loop (feedback), CPU time real-time factor", ("closed_loop_rtf", "cpu_time"), ge, 3.0, ">= 3")
    removal = results.get("figures", {}).get("closed_loop_removal_map") or {}
    goal(
        "closed loop with the removal map / without, CPU time",
        ("closed_loop_removal_map", "ratio_on_over_off_cpu"),
        le,
        1.10,
        "<= 1.10",
        value=removal.get("ratio_on_over_off_cpu"),
    )
    goal("PMDRNN training, 3000 epochs", ("pmdrnn_train_s",), le, 120.0, "<= 120 s")
    goal("numpy PMDRNN inference", ("inference_us_per_step", "pmdrnn"), le, 50.0, "<= 50 us")
    goal("numpy PMNN inference", ("inference_us_per_step", "pmnn"), le, 50.0, "<= 50 us")
    for name, _key, _scale, _unit in DMP_FIGURES:
        goal(
            f"{name} faster than movement_primitives",
            (name, "ratio_movement_primitives_over_ours"),
            ge,
            1.0,
            "ratio movement_primitives / ours > 1",
        )
    goal("collection, 2 workers vs 1", ("collect_episodes_per_min", "speedup_2_over_1"), ge, 1.7, ">= 1.7x")
    return goals
