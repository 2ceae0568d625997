"""drake-polish dagger: DAgger of the feedback models on a run's training environments
(study/dagger.py): each iteration rolls the current model out in closed loop in every dataset
environment, labels the states it visited with the expert's coupling and retrains on the
aggregate; keeps the iteration best on the validation environments as `<arch>_dagger`
(DIR/<arch>_dagger.pt, loadable by `simulate --feedback`) and only then evaluates on the
run's held-out environments. Writes DIR/dagger.{json,md,png}; re-running resumes."""

from __future__ import annotations

import argparse

from drake_polish.commands import add_closed_loop_study_arguments, run_closed_loop_study

HELP = "train the feedback models on their own closed-loop rollouts (DAgger); evaluate on held-out environments"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_closed_loop_study_arguments(parser, "DAgger iterations after the paper's model (default 3)")
    parser.add_argument(
        "--labels",
        default="demonstrator",
        choices=("demonstrator", "ilc", "pi2"),
        help="the expert: the corrected demonstration's coupling (default), or ILC's or PI2's in each environment",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.study.dagger import DaggerConfig, run_dagger

    config = DaggerConfig(
        iterations=args.iterations,
        labels=args.labels,
        dataset=args.dataset,
        episodes=args.episodes,
        seed=args.seed,
        epochs=args.epochs,
    )
    return run_closed_loop_study(args, config, run_dagger, "dagger.md")
