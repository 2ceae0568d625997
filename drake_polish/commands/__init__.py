"""Subcommands of drake-polish, and the arguments they share."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from drake_polish.errors import InputError
from drake_polish.scenario import NOMINAL_SCENARIO, Scenario, load_scenario


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario", default=str(NOMINAL_SCENARIO), help="scenario YAML (default: models/scenarios/nominal.yaml)"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="YAML",
        help='override keys with a YAML string, e.g. --set "perturbation: {normal_offset: 0.001}"',
    )


def add_config_set_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config-set",
        dest="config_overrides",
        action="append",
        default=[],
        metavar="YAML",
        help='override reproduce-config keys, e.g. --config-set "{epochs: 100}"',
    )


def add_scheduler_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler, e.g. tcp://HOST:8786, instead of local processes (its workers need "
        "drake_polish installed and the run's directories at the same paths)",
    )


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    scenario = load_scenario(filename=args.scenario)
    for data in args.overrides:
        scenario = load_scenario(data=data, defaults=scenario)
    return scenario


def output_directory(path) -> Path:
    """--out DIR: refuses an existing file of that name (the directory itself may exist)."""

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out must be a directory (a file of that name exists)")
    return out


def optional_duration(value: float | None) -> float | None:
    """--duration S: None (the skill's own) or a finite positive number of seconds."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError("--duration", f"must be > 0 (got {value})")
    return value
