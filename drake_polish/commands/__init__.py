"""Subcommands of drake-polish, and the arguments they share."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from drake_polish.errors import InputError
from drake_polish.scenario import NOMINAL_SCENARIO, Scenario, load_scenario
from drake_polish.study.tasks import Backend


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


def add_closed_loop_study_arguments(parser: argparse.ArgumentParser, iterations_help: str) -> None:
    """What the closed-loop studies on a run share (`dagger`, `gain-search`): the run, the
    study's directory, its iterations, the models, the training environments and seed, the
    back end."""
    parser.add_argument("--run", required=True, metavar="RUN", help="a reproduction's or scaling study's directory")
    parser.add_argument("--out", required=True, metavar="DIR", help="the study's directory; re-running resumes")
    parser.add_argument("--iterations", type=int, default=3, help=iterations_help)
    parser.add_argument("--archs", nargs="+", default=None, help="models (default: pmnn pmdrnn linear)")
    parser.add_argument(
        "--dataset", default="dataset1", help="the run's dataset whose environments train (default dataset1)"
    )
    parser.add_argument("--episodes", type=int, default=0, help="its first N episodes (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="training seed: split and initialisation (default 0)")
    parser.add_argument("--epochs", type=int, default=0, help="epochs per training (default: the run's)")
    parser.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    add_scheduler_argument(parser)


def run_closed_loop_study(args: argparse.Namespace, config, run_study, page: str) -> int:
    """The rest of a closed-loop study's command: --archs into `config`, its check, the
    study into --out on the chosen back end, then its page (OUT/`page`) printed."""
    if args.archs:
        config.archs = list(args.archs)
    config.validate("command line")
    out = output_directory(args.out)
    run_study(args.run, out, config, Backend(args.workers, args.scheduler))
    print((out / page).read_text(), end="")
    return 0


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
