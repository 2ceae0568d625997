"""drake-polish reproduce: the paper's whole study into one run directory."""

from __future__ import annotations

import argparse
import time

from drake_polish.commands import add_config_set_argument, add_scheduler_argument

HELP = (
    "reproduce the paper: collect datasets 1 and 2, train PMNN/PMDRNN/linear, evaluate five "
    "controllers on held-out environments, write figures and report"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="run directory (e.g. runs/NAME); re-running resumes")
    parser.add_argument(
        "--quick", action="store_true", help="fewer episodes and epochs (the `make demo` sizes); nothing else changes"
    )
    parser.add_argument("--config", default=None, help="a ReproduceConfig YAML (sizes, seeds, controllers)")
    add_config_set_argument(parser)
    parser.add_argument(
        "--scenario", default=None, help="nominal scenario YAML (default: models/scenarios/nominal.yaml)"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="YAML",
        help="override scenario keys with a YAML string",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="local processes for collection, training, evaluation (default 2)"
    )
    add_scheduler_argument(parser)
    parser.add_argument(
        "--closed-loop",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="also train each arch in the loop by METHOD (dagger, dagger_ilc, dagger_pi2: DAgger labelled by the "
        "demonstrator, ILC or PI2; pi2_gain: the model's output gains learned by PI2; pi2_pi: gains and "
        "integral rates; pi2_io: and input gains; pi2_fi: gains and an integrator on the normal-force error; "
        "pi2_i: that integrator alone; pi2_np: the static normal-force map in the linear map's place, a "
        "normal-force PI, for linear only): controllers "
        "<arch>_<method> beside the paper's five, and the ILC ceiling; may be added to a finished run",
    )
    parser.add_argument(
        "--until",
        choices=("demonstrate", "collect", "train"),
        default=None,
        help="stop after this stage, without a report: `--until collect` leaves the skill, the datasets and the "
        "held-out environments, all that gain-search, dagger and ilc read; re-run without it to go on",
    )
    parser.add_argument(
        "--meshcat-html",
        default=None,
        metavar="FILE",
        help="also write a Meshcat replay of the PMDRNN run on the first held-out environment",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.study.layout import ReproduceConfig, load_config, validate_config
    from drake_polish.study.reproduce import reproduce

    base = ReproduceConfig.quick_settings() if args.quick else ReproduceConfig.full_settings()
    config = load_config(filename=args.config, defaults=base)
    for data in args.config_overrides:
        config = load_config(data=data, defaults=config)
    if args.scenario:
        config.scenario = args.scenario
    if args.overrides:
        config.scenario_overrides = list(config.scenario_overrides) + list(args.overrides)
    if args.workers is not None:
        config.workers = args.workers
    if args.closed_loop is not None:
        config.closed_loop = list(args.closed_loop)
        validate_config(config, "--closed-loop")
    start = time.perf_counter()
    report = reproduce(config, args.out, meshcat_html=args.meshcat_html, scheduler=args.scheduler, until=args.until)
    if report is None:
        print(f"stopped after the {args.until} stage ({time.perf_counter() - start:.0f} s): {args.out}")
        print("re-run without --until to go on to the report")
        return 0
    rm = report["force_rmse_n"]
    diverged = report.get("training_diverged") or {}

    def error(d, arch, v):
        return f"diverged (epoch {diverged[d][arch]['epoch']})" if arch in diverged.get(d, {}) else f"{v:.4g}"

    print(
        "training error (final): "
        + "; ".join(
            f"{d}: PMNN {error(d, 'pmnn', row['pmnn'])}, PMDRNN {error(d, 'pmdrnn', row['pmdrnn'])}"
            for d, row in report["training_error"].items()
        )
    )
    print(
        "force RMSE on held-out environments [N]: " + ", ".join(f"{c} {v:.3f}" for c, v in rm.items() if v is not None)
    )
    print(f"reproduction took {time.perf_counter() - start:.0f} s")
    print(f"report: {report['run_dir']}/report.md (and report.json)")
    return 0
