"""drake-polish press: hold the spinning felt wheel pressed into the plate and report the
steady contact (the rig and its runs: drake_polish/sim/press.py; the hold:
drake_polish/sim/systems/press_hold.py)."""

from __future__ import annotations

import argparse
import json

from drake_polish.commands import add_scenario_arguments, scenario_from_args
from drake_polish.errors import InputError

HELP = "hold the wheel pressed into the plate (--depth or --force) and print the steady contact as JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--depth", type=float, metavar="METRES", help="depth of the wheel rim below the plate surface, e.g. 0.00125"
    )
    target.add_argument("--force", type=float, metavar="NEWTONS", help="normal force to hold, e.g. 22")
    parser.add_argument(
        "--duration",
        type=float,
        default=3.0,
        metavar="SECONDS",
        help="longest simulated time before giving up on a steady state (default 3)",
    )
    parser.add_argument(
        "--hold",
        type=float,
        default=None,
        metavar="S",
        help="a step indentation (to --depth, or the calibrated depth) held S seconds "
        "instead of the search for a steady state; with --trace",
    )
    parser.add_argument(
        "--trace",
        default=None,
        metavar="FILE.csv",
        help="with --hold: write t and the normal force at the plant rate, and the F/T "
        "samples (their normal force, empty between samples)",
    )
    add_scenario_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from drake_polish.sim.press import press, press_trace, trace_summary, write_trace

    scenario = scenario_from_args(args)
    if args.depth is not None and not (0.0 <= args.depth <= 0.005):
        raise InputError("--depth", f"must be between 0 and 0.005 m (got {args.depth})")
    if args.force is not None and not (0.0 < args.force <= 100.0):
        raise InputError("--force", f"must be between 0 and 100 N (got {args.force})")
    if not args.duration > 0:
        raise InputError("--duration", "must be > 0")
    if args.hold is not None:
        if not args.hold > 0:
            raise InputError("--hold", "must be > 0")
        if args.force is not None:
            raise InputError("--hold", "a step indentation is held at a depth (--depth), not a force")
        trace = press_trace(scenario, args.depth, args.hold)
        if args.trace:
            write_trace(args.trace, trace)
        print(json.dumps(trace_summary(trace)))
        return 0
    if args.trace:
        raise InputError("--trace", "needs --hold")
    result = press(scenario, depth=args.depth, force=args.force, max_time=args.duration)
    print(
        json.dumps(
            {
                k: result[k]
                for k in ("depth_mm", "normal_force_n", "friction_force_n", "spindle_torque_nm", "real_time_factor")
            }
        )
    )
    return 0
