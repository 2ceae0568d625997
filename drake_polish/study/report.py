"""The reproduction's report: report.json and report.md over a run directory, with its figures.

`build_report(run_dir)` -> dict: the measured values beside the paper's, the ratios, the
paper's claims as checks and the "what differs from the paper" statements;
`write_report(run_dir)` draws the figures, then writes report.json and report.md
(`python analysis/report.py runs/NAME` rebuilds them from the artefacts alone). The pieces:
study/report_data.py reads and measures the run (training curves and errors, the paper's
Fig. 6; closed-loop force tracking and its RMSE, Fig. 7; the datasets, the removal, the
station's effects), study/report_figures.py draws the figures, study/report_text.py writes
the prose.
"""

from __future__ import annotations

import math
import os

import numpy as np

from drake_polish.fileio import write_json, write_text
from drake_polish.scenario import load_scenario
from drake_polish.study.layout import DATASETS, RunLayout
from drake_polish.study.report_data import (
    PAPER,
    dataset_summary,
    diverged_trainings,
    force_tracking,
    mean_metrics,
    read_ablations,
    read_closed_loop,
    read_coupling_dynamics,
    read_diagnostics,
    removal_summary,
    station_effects,
    training_errors,
)
from drake_polish.study.report_figures import (
    figure_paths,
    plot_force_tracking,
    plot_removal_profiles,
    plot_training_curves,
)
from drake_polish.study.report_text import differences, render_markdown

REPORT_FORMAT = "drake_polish.report"
REPORT_VERSION = 1


def build_report(run_dir: str | os.PathLike) -> dict:
    """The report as a JSON-able dict (see module docstring); figures must exist already
    or be made by `write_report`."""
    layout = RunLayout(run_dir)
    envs = layout.read_environments()
    config = layout.read_config()
    errors = training_errors(run_dir)
    tracking = force_tracking(run_dir)

    controllers = layout.controllers()

    def mean_over_envs(key):
        out = {}
        for c in controllers:
            vals = [tracking[e][c][key] for e in tracking if c in tracking[e]]
            out[c] = float(np.mean(vals)) if vals else None
        return out

    rmse = mean_over_envs("force_rmse_n")
    rmse_first = mean_over_envs("force_rmse_first_half_n")
    report = {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "run_dir": str(layout.root),
        "config": config,
        "config_yaml": layout.config.read_text() if layout.config.is_file() else "",
        "station_effects": station_effects(load_scenario(layout.scenario)) if layout.scenario.is_file() else None,
        "closed_loop_dataset": envs.get("closed_loop_dataset"),
        "training_error": {
            d: {a: errors.get(d, {}).get(a, {}).get("train") for a in ("pmnn", "pmdrnn", "linear")} for d in DATASETS
        },
        "validation_error": {
            d: {a: errors.get(d, {}).get(a, {}).get("validation") for a in ("pmnn", "pmdrnn", "linear")}
            for d in DATASETS
        },
        "training_details": errors,
        "training_diverged": diverged_trainings(run_dir),
        "training_error_ratio_pmdrnn_over_pmnn": {
            d: _ratio(errors.get(d, {}).get("pmdrnn", {}).get("train"), errors.get(d, {}).get("pmnn", {}).get("train"))
            for d in DATASETS
        },
        "force_rmse_n": rmse,
        "force_rmse_first_half_n": rmse_first,
        "force_rmse_ratio_pmdrnn_over_pmnn": {
            "whole": _ratio(rmse["pmdrnn"], rmse["pmnn"]),
            "first_half": _ratio(rmse_first["pmdrnn"], rmse_first["pmnn"]),
        },
        "datasets": dataset_summary(run_dir),
        "closed_loop_metrics_mean": mean_metrics(tracking, controllers),
        "controllers": list(controllers),
        "closed_loop": read_closed_loop(layout),
        "per_environment": {
            e: {c: {k: v for k, v in row.items()} for c, row in rows.items()} for e, rows in tracking.items()
        },
        "held_out_environments": envs["environments"],
        "training_seeds": envs.get("training_seeds", {}),
        "paper": {
            "training_error": PAPER["training_error"],
            "force_rmse_n": PAPER["force_rmse_n"],
            "force_rmse_first_half_n": PAPER["force_rmse_first_half_n"],
            "training_error_ratio_pmdrnn_over_pmnn": {
                d: PAPER["training_error"][d]["pmdrnn"] / PAPER["training_error"][d]["pmnn"] for d in DATASETS
            },
            "force_rmse_ratio_pmdrnn_over_pmnn": {
                "whole": PAPER["force_rmse_n"]["pmdrnn"] / PAPER["force_rmse_n"]["pmnn"],
                "first_half": PAPER["force_rmse_first_half_n"]["pmdrnn"] / PAPER["force_rmse_first_half_n"]["pmnn"],
            },
        },
        "figures": {
            name: str(p.relative_to(layout.root)) for name, p in figure_paths(layout, envs).items() if p.is_file()
        },
        "timings_s": layout.read_timings(),
        "coupling_dynamics": read_coupling_dynamics(layout),
        "ablations": read_ablations(layout),
        "diagnostics": read_diagnostics(layout),
        "removal": removal_summary(run_dir),
    }
    report["checks"] = _checks(report)
    report["differences"] = differences(report)
    return report


def write_report(run_dir: str | os.PathLike, figures: bool = True) -> dict:
    """Makes the figures (unless figures=False), then writes report.json and report.md.
    Returns the report dict."""
    layout = RunLayout(run_dir)
    if figures:
        plot_training_curves(run_dir)
        envs = layout.read_environments()["environments"]
        for env in envs:
            plot_force_tracking(run_dir, env["id"])
        plot_removal_profiles(run_dir)
    report = build_report(run_dir)
    write_json(layout.report_json, report)
    write_text(layout.report_md, render_markdown(report))
    return report


def _ratio(a, b):
    if a is None or b is None or not math.isfinite(a) or not math.isfinite(b) or b == 0:
        return None
    return float(a / b)


def _lt(a, b) -> bool | None:
    if a is None or b is None:
        return None
    return bool(a < b)


def _checks(r: dict) -> dict:
    """The paper's claims as booleans over the measured numbers (None: not measured)."""
    te, rm, rf = r["training_error"], r["force_rmse_n"], r["force_rmse_first_half_n"]
    checks = {f"training_error_pmdrnn_below_pmnn_{d}": _lt(te[d]["pmdrnn"], te[d]["pmnn"]) for d in DATASETS}
    checks["force_rmse_pmdrnn_below_pmnn"] = _lt(rm["pmdrnn"], rm["pmnn"])
    checks["force_rmse_pmnn_below_none"] = _lt(rm["pmnn"], rm["none"])
    checks["force_rmse_first_half_pmdrnn_below_pmnn"] = _lt(rf["pmdrnn"], rf["pmnn"])
    per_env = r["per_environment"]
    wins = [
        per_env[e]["pmdrnn"]["force_rmse_n"] < per_env[e]["pmnn"]["force_rmse_n"]
        for e in per_env
        if "pmdrnn" in per_env[e] and "pmnn" in per_env[e]
    ]
    checks["pmdrnn_beats_pmnn_environments"] = f"{sum(wins)}/{len(wins)}"
    return checks
