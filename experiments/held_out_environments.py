"""The start of a reproduction without its study: the skill and the held-out environments.

    .venv/bin/python experiments/held_out_environments.py --out runs/demo [--full]
        [--scenario package://drake_polish/scenarios/realistic.yaml]

Writes what `drake-polish reproduce [--quick]` writes first into RUN (reproduce.yaml,
scenario.yaml, skill/, eval/environments.json and eval/<env>/scenario.yaml) and nothing
else, so that per-environment studies (`drake-polish ilc --run RUN`) can start before, or
without, the collection and training; `drake-polish reproduce` with the same options later
resumes the same directory into the whole study.
"""

from __future__ import annotations

import argparse
import sys

from drake_polish.errors import exit_code


def main(argv=None) -> int:
    return exit_code("held_out_environments", _main, argv)


def _main(argv) -> int:
    from drake_polish.study.layout import ReproduceConfig, held_out_environments
    from drake_polish.study.reproduce import prepare, stage_demonstrate, write_environments

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="the run directory")
    p.add_argument("--full", action="store_true", help="the full run's settings (default: quick)")
    p.add_argument("--scenario", default=None, help="nominal scenario (default: nominal.yaml)")
    args = p.parse_args(argv)
    config = ReproduceConfig.full_settings() if args.full else ReproduceConfig.quick_settings()
    if args.scenario:
        config.scenario = args.scenario
    layout, scenario = prepare(config, args.out)
    stage_demonstrate(config, layout, scenario)
    envs = held_out_environments(config)
    write_environments(config, layout, scenario, envs)
    print(f"{layout.root}: skill/ and {len(envs)} held-out environments")
    return 0


if __name__ == "__main__":
    sys.exit(main())
