"""Training variants in closed loop: retrain the feedback models with other data, settings or
seeds and run them on a reproduction's held-out environments.

    .venv/bin/python analysis/ablation.py runs/full --out runs/full/ablation/seeds \
        [--data runs/full/dataset1 [more episode directories ...]] [--archs pmnn pmdrnn] \
        [--seeds 0 1 2] [--set "{grad_clip: 0.0}"] [--scenario-set "skill: {coupling_delay_samples: 2}"] \
        [--workers 2 | --scheduler tcp://HOST:8786]

For a `drake-polish reproduce` run directory (its skill/, scenario.yaml, eval/<env>/
scenario.yaml): trains every arch on the episodes of --data (default RUN/dataset1, the
closed-loop dataset) once per training seed (the seed of the split, the initialisation and
the batches), as the run trained them (TrainingConfig's defaults, the paper's settings,
the run's epochs from RUN/reproduce.yaml: 300 for a --quick run) unless --set overrides
keys (YAML, as `drake-polish train --config`), then runs each model on each of
the run's held-out environments exactly as the reproduction's evaluation does
(reproduce.evaluate_one). Writes OUT/seed_<k>/<arch>.pt, <arch>_history.json,
eval/<env>/<arch>/{log.npz, metrics.json}, and OUT/ablation.json, OUT/ablation.md: per arch
and seed the training errors and the mean closed-loop force RMSE (whole pass, first half),
then the spread over seeds. Finished trainings and evaluations are kept on a re-run of the
same variant (OUT/ablation_config.json: --data, --set, --scenario-set, the epochs); a re-run
with other ones is refused (use another --out).
--scenario-set: scenario keys (YAML) applied over every held-out environment's scenario for
the evaluation only (OUT/scenarios/<env>.yaml), e.g. a loop delay; training is unchanged.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_polish.commands import add_scheduler_argument
from drake_polish.errors import exit_code
from drake_polish.study.ablation import run_ablation
from drake_polish.study.layout import ARCHS


def main(argv=None) -> int:
    return exit_code("ablation", _main, argv)


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a reproduce run directory (skill/, scenario.yaml, eval/)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--data",
        type=Path,
        nargs="+",
        default=None,
        help="episode directories to train on (default: the run's closed-loop dataset, RUN/dataset1)",
    )
    p.add_argument("--archs", nargs="+", default=["pmnn", "pmdrnn"], choices=ARCHS)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--set", dest="overrides", default="", help='TrainingConfig keys as YAML, e.g. "{epochs: 300}"')
    p.add_argument(
        "--scenario-set",
        dest="scenario_overrides",
        default="",
        help="scenario keys as YAML over every held-out environment's scenario, for the evaluation only",
    )
    p.add_argument("--workers", type=int, default=2)
    add_scheduler_argument(p)
    args = p.parse_args(argv)
    run_ablation(
        args.run,
        args.out,
        data=args.data,
        archs=args.archs,
        seeds=args.seeds,
        overrides=args.overrides,
        scenario_overrides=args.scenario_overrides,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    print(args.out / "ablation.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
