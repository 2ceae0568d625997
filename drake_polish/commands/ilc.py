"""drake-polish ilc: iterative learning control of the coupling in one environment (the
scenario, with --set for its perturbation): trial 0 the nominal skill, then --iterations
trials, each replaying the coupling learnt from the one before (feedback/ilc.py). Writes
DIR/trial_JJ.{npz,json} and DIR/ilc.json (the learning curve); re-running resumes. With
--run RUN instead of --skill: the same on every held-out environment of a reproduction (its
skill, one environment a task, in parallel), DIR/<env>/ and DIR/ilc_ceiling.{json,md,png}.
With --residual, also a phase-indexed force residual in the controller's feed-forward where the
start ramp withholds the coupling (the method ilc_residual: a task-space residual beside the
coupling term). A per-environment result: the ceiling of the DMP + coupling structure there,
not a controller that generalises."""

from __future__ import annotations

import argparse

from drake_polish.commands import (
    add_scenario_arguments,
    add_scheduler_argument,
    optional_duration,
    output_directory,
    scenario_from_args,
)

HELP = "learn the coupling over repeated trials in one environment (ILC); write its learning curve"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--skill", metavar="DIR", help="skill directory (from `demonstrate`): one environment")
    where.add_argument("--run", metavar="RUN", help="a reproduction's directory: every held-out environment")
    parser.add_argument("--iterations", type=int, default=4, help="learning trials after the nominal one (default 4)")
    parser.add_argument("--gain", type=float, default=None, help="learning gain gamma, in (0, 2) (default 0.8)")
    parser.add_argument(
        "--residual",
        action="store_true",
        help="also learn a feed-forward force residual over the first ramp_s (0.5 s), where the DMP, "
        "starting at rest, cannot follow the coupling's correction (the method ilc_residual)",
    )
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="seconds per trial (default: tau)")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory of the trials and ilc.json")
    parser.add_argument("--workers", type=int, default=2, help="with --run: local processes (default 2)")
    add_scheduler_argument(parser)


def run(args: argparse.Namespace) -> int:
    from drake_polish.dmp import load_skill
    from drake_polish.errors import InputError
    from drake_polish.feedback.ilc import IlcConfig
    from drake_polish.study.ilc import run_ilc, run_ilc_ceiling
    from drake_polish.study.tasks import Backend

    out = output_directory(args.out)
    config = IlcConfig(iterations=args.iterations, residual=args.residual)
    if args.gain is not None:
        config.gain = args.gain
    config.validate("--iterations/--gain")
    duration = optional_duration(args.duration)
    if args.run:
        if args.overrides:
            raise InputError("--set", "with --run the environments are the run's own (RUN/eval/<env>/scenario.yaml)")
        run_ilc_ceiling(args.run, out, config, Backend(args.workers, args.scheduler), duration)
        print((out / "ilc_ceiling.md").read_text(), end="")
        return 0
    scenario = scenario_from_args(args)
    skill = load_skill(args.skill)
    result = run_ilc(scenario, skill, config, out, duration=duration, log=print)
    first, last = result["curve"][0], result["curve"][-1]
    print(
        f"force RMSE {first['force_rmse_n']:.3f} -> {last['force_rmse_n']:.3f} N "
        f"(first half {first['force_rmse_first_half_n']:.3f} -> {last['force_rmse_first_half_n']:.3f} N) "
        f"over {len(result['curve']) - 1} trials; {out / 'ilc.json'}"
    )
    return 0
