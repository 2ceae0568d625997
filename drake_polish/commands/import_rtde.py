"""drake-polish import-rtde: a real UR16e recording (RTDE CSV) as a 50 Hz demonstration record."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = (
    "convert a Universal Robots RTDE recording (UR's record example CSV: timestamp, "
    "actual_TCP_pose_0..5, actual_TCP_force_0..5) into a 50 Hz demonstration record"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "log", metavar="LOG.csv", help="the RTDE recording (text CSV, space-separated as record.py writes it)"
    )
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="directory of demonstration records (demo_NNNN.npz + .json)"
    )
    parser.add_argument(
        "--start",
        type=float,
        default=None,
        metavar="S",
        help="keep samples from S seconds after the first one (crop the approach)",
    )
    parser.add_argument(
        "--end",
        type=float,
        default=None,
        metavar="S",
        help="keep samples up to S seconds after the first one (crop the retreat)",
    )
    parser.add_argument(
        "--negate-force",
        action="store_true",
        help="flip the wrench's sign (the project's wrench is the one applied TO the tool: pressing down gives fz > 0)",
    )
    parser.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="scenario YAML describing the cell, stored with the record (optional)",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.data import rtde
    from drake_polish.errors import InputError

    scenario_text = ""
    if args.scenario is not None:
        from drake_polish.scenario import load_scenario, scenario_to_yaml

        scenario_text = scenario_to_yaml(load_scenario(filename=args.scenario))
    for key in ("start", "end"):
        v = getattr(args, key)
        if v is not None and not v >= 0:
            raise InputError(f"--{key}", f"must be >= 0 (got {v})")
    record = rtde.import_rtde(
        args.log, negate_force=args.negate_force, start=args.start, end=args.end, scenario=scenario_text
    )
    path, written = rtde.write_imported(record, Path(args.out))
    info = record.extra["rtde"]
    verb = "wrote" if written else "already imported as"
    print(
        f"{verb} {path}: {record.n} samples at 50 Hz ({record.t[-1]:.2f} s) from {info['rows_used']} "
        f"rows at {info['median_rate_hz']:.1f} Hz"
    )
    return 0
