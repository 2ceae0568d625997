"""drake-polish sweep: the study at each of the realistic station's effect combinations."""

from __future__ import annotations

import argparse

from drake_polish.commands import add_scheduler_argument

HELP = (
    "which contact dynamics make recurrence pay off: the reproduction (and more training seeds) "
    "on the ideal station, the felt's viscoelasticity alone, runout + sensing + latency alone, and all"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drake_polish.study.sweep import DEFAULT_POINTS, SWEEP_POINTS

    parser.add_argument(
        "--out", required=True, help="sweep directory (one run directory per point); re-running resumes"
    )
    parser.add_argument(
        "--points",
        nargs="+",
        default=list(DEFAULT_POINTS),
        metavar="POINT",
        help=f"sweep points, of {', '.join(SWEEP_POINTS)} (default: {' '.join(DEFAULT_POINTS)})",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    parser.add_argument("--full", action="store_true", help="the full run's sizes at every point (default: quick)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    add_scheduler_argument(parser)


def run(args: argparse.Namespace) -> int:
    from drake_polish.commands import output_directory
    from drake_polish.study.sweep import SweepConfig, run_sweep, validate_sweep

    config = SweepConfig(
        points=args.points, seeds=args.seeds, quick=not args.full, workers=args.workers, scheduler=args.scheduler
    )
    validate_sweep(config)  # before anything is written
    out = output_directory(args.out)
    run_sweep(config, out)
    print((out / "sweep.md").read_text(), end="")
    print(f"table: {out / 'sweep.md'}, figure: {out / 'sweep.png'}")
    return 0
