"""drake-polish demonstrate: record the simulated nominal demonstration (the paper's Fig. 5
pass at a desired force within 20-25 N), fit the skill (Cartesian DMP + F_expected) and save
both in DIR (skill.npz/.json, demonstration.npz/.json, scenario.yaml,
demonstration_summary.json)."""

from __future__ import annotations

import argparse
import json

from drake_polish.commands import add_scenario_arguments, optional_duration, output_directory, scenario_from_args

HELP = "record the nominal demonstration, fit the skill (DMP + expected force) and save both"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="skill directory to write")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="length of the pass (default: demonstrator.duration, 25 s)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def rate_source(args: argparse.Namespace, scenario) -> str:
    """Where the scenario's sensor.rate_hz came from, for demonstrate_skill's error: --set
    when an override changed it, else the --scenario file."""
    from drake_polish.scenario import load_scenario

    if args.overrides and float(load_scenario(filename=args.scenario).sensor.rate_hz) != float(scenario.sensor.rate_hz):
        return "--set"
    return args.scenario


def run(args: argparse.Namespace) -> int:
    from drake_polish.sim.demonstrator import demonstrate_skill

    scenario = scenario_from_args(args)
    output_directory(args.out)
    optional_duration(args.duration)
    summary = demonstrate_skill(
        scenario,
        args.out,
        duration=args.duration,
        progress=False if args.no_progress else None,
        source=rate_source(args, scenario),
    )
    d, f = summary["demonstrator"], summary["fit"]
    print(
        json.dumps(
            {
                "out": str(args.out),
                "duration_s": summary["duration_s"],
                "demonstrator_force_rmse_n": d["force_rmse_n"],
                "fit_position_rms_mm": f["position_rms_mm"],
                "fit_orientation_rms_deg": f["orientation_rms_deg"],
                "real_time_factor": d["real_time_factor"],
            }
        )
    )
    return 0
