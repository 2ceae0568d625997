"""drake-polish scaling: the data-scaling study, force tracking against the number of
training episodes (study/scaling.py): one collection, nested training sets, linear / PMNN /
PMDRNN per size and training seed, evaluated on the reproduction's held-out environments
(with --closed-loop also a gain search's column per size and seed); OUT/scaling.{json,md,png}.
Re-running resumes; --scheduler runs it on a Dask cluster."""

from __future__ import annotations

import argparse

from drake_polish.commands import add_config_set_argument, add_scheduler_argument

HELP = "force tracking against the number of training episodes (nested sets, seeds)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="the study's directory; re-running resumes")
    parser.add_argument("--episodes", type=int, nargs="+", default=[6, 19, 48, 96, 192], help="training set sizes")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    parser.add_argument("--dataset", default="dataset1", help="dataset1 (moved paths, default) or dataset2")
    parser.add_argument("--full", action="store_true", help="the full run's epochs (3000; default: quick, 300)")
    parser.add_argument(
        "--closed-loop",
        nargs="+",
        default=[],
        metavar="METHOD",
        help="also a closed-loop column per method (the gain search's: pi2_fi, pi2_np, ...), per size and seed; "
        'iterations and samples: --config-set "{closed_loop_iterations: 3, closed_loop_samples: 8}"; '
        "adding one extends a finished study",
    )
    parser.add_argument(
        "--closed-loop-archs", nargs="+", default=["linear"], help="the closed-loop columns' models (default linear)"
    )
    parser.add_argument(
        "--closed-loop-environments",
        type=int,
        default=6,
        metavar="K",
        help="their passes in the first K training and validation environments at every size (default 6)",
    )
    add_config_set_argument(parser)
    parser.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    parser.add_argument(
        "--table-only",
        action="store_true",
        help="write the table and figure of the sizes finished so far (a stopped or running study); run nothing",
    )
    add_scheduler_argument(parser)


def run(args: argparse.Namespace) -> int:
    from drake_polish.commands import output_directory
    from drake_polish.study.layout import ReproduceConfig, load_config
    from drake_polish.study.scaling import ScalingConfig, run_scaling, table_so_far, validate_scaling
    from drake_polish.study.tasks import Backend

    if args.table_only:
        out = output_directory(args.out)
        table_so_far(out)
        print((out / "scaling.md").read_text(), end="")
        return 0

    base = ReproduceConfig.full_settings() if args.full else ReproduceConfig.quick_settings()
    for data in args.config_overrides:
        base = load_config(data=data, defaults=base)
    if args.closed_loop:
        base.closed_loop = list(args.closed_loop)
    config = ScalingConfig(
        episodes=args.episodes,
        seeds=args.seeds,
        dataset=args.dataset,
        base=base,
        closed_loop_archs=list(args.closed_loop_archs),
        closed_loop_environments=args.closed_loop_environments,
    )
    validate_scaling(config)
    backend = Backend(args.workers, args.scheduler)
    out = output_directory(args.out)
    run_scaling(config, out, backend)
    print((out / "scaling.md").read_text(), end="")
    print(f"table: {out / 'scaling.md'}, figure: {out / 'scaling.png'}")
    return 0
