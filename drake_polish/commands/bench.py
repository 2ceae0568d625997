"""drake-polish bench: every speed figure of the project in one run (issue #8), as JSON.

Each figure is the median of repeats with its spread (drake_polish/bench/figures.py); a piece not
yet available is reported as {"status": "unavailable", "why": ...}. --markdown also
renders the performance table (drake_polish/bench/perf_table.py) from the same results."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_polish.errors import InputError

HELP = "benchmark the plant, closed loop, removal map, DMP, training, inference and collection; write JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drake_polish.bench import GROUPS

    parser.add_argument("--out", required=True, metavar="FILE.json", help="results file")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: tiny simulations, 10 training epochs (one free-running evaluation, as every 10 in a real run) extrapolated to 3000, few repeats",
    )
    parser.add_argument(
        "--repeats", type=int, default=None, metavar="N", help="repeats per timing (default: 3, quick: 2)"
    )
    parser.add_argument(
        "--skill",
        default=None,
        metavar="DIR",
        help="skill for the closed loop and collection (default: demonstrate one: 25 s, quick: 1 s)",
    )
    parser.add_argument(
        "--feedback",
        default=None,
        metavar="CKPT",
        help="trained PMDRNN checkpoint for closed_loop_rtf (default: a zero-output stand-in of the same size)",
    )
    parser.add_argument(
        "--only",
        nargs="+",
        choices=GROUPS,
        default=None,
        metavar="GROUP",
        help=f"run only these groups ({', '.join(GROUPS)})",
    )
    parser.add_argument(
        "--train-repeats", type=int, default=None, metavar="N", help="full 3000-epoch trainings per model (default 1)"
    )
    parser.add_argument(
        "--train-epochs",
        type=int,
        default=None,
        metavar="N",
        help="epochs actually trained (default 3000; quick: 10); fewer are extrapolated to 3000",
    )
    parser.add_argument(
        "--collect-episodes",
        type=int,
        default=None,
        metavar="N",
        help="episodes per collection timing (default 4, quick: 2)",
    )
    parser.add_argument(
        "--reproduction",
        default=None,
        metavar="RUN_DIR",
        help="a reproduction's run directory: report its wall time from timings.json (nothing is run)",
    )
    parser.add_argument(
        "--markdown",
        default=None,
        metavar="FILE.md",
        help="also write the performance table (drake_polish/bench/perf_table.py)",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.bench import perf_table
    from drake_polish.bench.config import BenchConfig
    from drake_polish.bench.runner import run_bench
    from drake_polish.bench.summary import summary_lines
    from drake_polish.fileio import write_json

    overrides = {}
    for option in ("repeats", "train_repeats", "train_epochs", "collect_episodes"):
        value = getattr(args, option)
        if value is not None:
            if value < 1:
                raise InputError("--" + option.replace("_", "-"), f"must be >= 1 (got {value})")
            overrides[option] = value
    if args.skill is not None:
        if not (Path(args.skill) / "skill.json").is_file():
            raise InputError(args.skill, "is not a skill directory (no skill.json; make one with `demonstrate`)")
        overrides["skill"] = str(Path(args.skill).resolve())
    if args.feedback is not None:
        if not Path(args.feedback).is_file():
            raise InputError(args.feedback, "no such checkpoint file")
        overrides["feedback"] = str(Path(args.feedback).resolve())
    if args.only:
        overrides["only"] = tuple(args.only)
    if args.reproduction is not None:
        overrides["reproduction"] = str(Path(args.reproduction).resolve())
    config = BenchConfig.quick(**overrides) if args.quick else BenchConfig(**overrides)
    results = run_bench(config, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    write_json(args.out, results)
    for line in summary_lines(results):
        print(line)
    print(f"wrote {args.out}")
    if args.markdown:
        perf_table.update_file(args.markdown, perf_table.render(results, source=str(args.out)))
        print(f"wrote {args.markdown}")
    return 0
