"""drake-polish collect: a dataset of training episodes, in parallel, resumable."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from drake_polish.commands import add_scenario_arguments, add_scheduler_argument, scenario_from_args

HELP = (
    "collect training episodes (perturbed environments: nominal skill vs demonstrator) "
    "on local processes or a Dask cluster; re-running resumes"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drake_polish.data.datasets import DatasetConfig

    d = DatasetConfig()
    parser.add_argument(
        "--dataset",
        type=int,
        choices=(1, 2),
        required=True,
        help="1: the path's start and end points vary over the plate; 2: they stay",
    )
    parser.add_argument(
        "--episodes", type=int, default=d.episodes, metavar="N", help=f"number of episodes (default {d.episodes})"
    )
    parser.add_argument(
        "--nominal-episodes",
        type=int,
        default=None,
        metavar="K",
        help=f"of which in the nominal environment (default {d.nominal_episodes}, at most N)",
    )
    parser.add_argument("--seed", type=int, default=d.seed, help="episode i has seed SEED + i (default %(default)s)")
    parser.add_argument(
        "--skill", required=True, metavar="DIR", help="the nominal skill (from drake-polish demonstrate)"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="seconds of skill per episode (default: the whole skill)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, metavar="K", help="local worker processes (default: the number of CPUs)"
    )
    add_scheduler_argument(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="episode directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_scenario_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from drake_polish.data.datasets import DatasetConfig
    from drake_polish.errors import InputError
    from drake_polish.study import collect

    scenario = scenario_from_args(args)
    nominal = args.nominal_episodes
    if nominal is None:
        nominal = min(DatasetConfig().nominal_episodes, args.episodes)
    config = DatasetConfig(
        dataset=args.dataset, episodes=args.episodes, nominal_episodes=nominal, seed=args.seed, duration=args.duration
    )
    config.validate("--options")
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError("--workers", f"must be >= 1 (got {workers})")
    out = Path(args.out)
    specs = collect.make_specs(config, scenario, args.skill, out)  # checks the skill: nothing written yet
    collect.write_collection_info(out / collect.COLLECTION_FILE, config, scenario, args.skill, sys.argv)
    summary = collect.run_collection(
        specs,
        workers=min(workers, len(specs)),
        scheduler=args.scheduler,
        progress=not args.no_progress,
        summary_path=out / collect.SUMMARY_FILE,
        report=print,
    )
    return 1 if summary.failures else 0
