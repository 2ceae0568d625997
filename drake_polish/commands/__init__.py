"""Subcommands of drake-polish, and the arguments they share."""

from __future__ import annotations

import argparse

from drake_polish.scenario import NOMINAL_SCENARIO, Scenario, load_scenario


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=str(NOMINAL_SCENARIO),
                        help="scenario YAML (default: models/scenarios/nominal.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help='override keys with a YAML string, e.g. --set "perturbation: {normal_offset: 0.001}"')


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    scenario = load_scenario(filename=args.scenario)
    for data in args.overrides:
        scenario = load_scenario(data=data, defaults=scenario)
    return scenario
