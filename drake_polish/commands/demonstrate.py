"""drake-polish demonstrate: record the simulated nominal demonstration (the paper's Fig. 5
pass at a desired force within 20-25 N), fit the skill (Cartesian DMP + F_expected) and save
both in DIR (skill.npz/.json, demonstration.npz/.json, scenario.yaml,
demonstration_summary.json)."""

from __future__ import annotations

import argparse
import json

from drake_polish.commands import add_scenario_arguments, optional_duration, output_directory, scenario_from_args
from drake_polish.errors import InputError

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


def check_sensor_rate(args: argparse.Namespace, scenario) -> None:
    """The demonstration is saved in the dataset format, sampled at datasets.SAMPLE_RATE_HZ:
    another sensor.rate_hz is refused before the simulation (it failed after it, with
    scenario.yaml already written into --out)."""
    from drake_polish.data.datasets import RATE_TOLERANCE, SAMPLE_RATE_HZ
    from drake_polish.scenario import load_scenario

    rate = float(scenario.sensor.rate_hz)
    if abs(rate - SAMPLE_RATE_HZ) <= RATE_TOLERANCE * SAMPLE_RATE_HZ:
        return
    from_file = float(load_scenario(filename=args.scenario).sensor.rate_hz)
    source = "--set" if args.overrides and from_file != rate else args.scenario
    raise InputError(
        source,
        f"must be {SAMPLE_RATE_HZ:g} Hz, the rate demonstrations and datasets are recorded at (got {rate:g})",
        key="sensor.rate_hz",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.sim.demonstrator import demonstrate_skill

    scenario = scenario_from_args(args)
    output_directory(args.out)
    optional_duration(args.duration)
    check_sensor_rate(args, scenario)
    summary = demonstrate_skill(
        scenario, args.out, duration=args.duration, progress=False if args.no_progress else None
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
