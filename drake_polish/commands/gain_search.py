"""drake-polish gain-search: the feedback models' loop gain learned in closed loop on a run's
training environments (study/gain_search.py): PI2 over the log output gains of the paper's
model (with --integral also the rates of integral action on its output, with --input-gains
also gains on its input channels), each sample rolled out in every training environment;
keeps the best on the validation environments as `<arch>_pi2_gain` (`<arch>_pi2_pi` with
--integral, `<arch>_pi2_io` with both; with --force-integral, integral action on the
normal-force error instead, `<arch>_pi2_fi` (with --zero-map that integrator alone,
`<arch>_pi2_i`; with --static-map the static normal-force map as the map, `linear_pi2_np`);
DIR/<arch>_<method>.pt, loadable by
`simulate --feedback`) and only then evaluates on the run's held-out environments. Writes
DIR/gain_search.{json,md,png}; re-running resumes."""

from __future__ import annotations

import argparse

from drake_polish.commands import add_closed_loop_study_arguments, run_closed_loop_study

HELP = "learn the feedback models' loop gain in closed loop (PI2 over their output gains); evaluate on held-out environments"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_closed_loop_study_arguments(parser, "PI2 iterations (default 3); more than a finished study's extend it")
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help="thetas sampled per iteration, drawn per --seed (default twice the dimension: 6; 12 with --integral, "
        "24 with --input-gains, 8 with --force-integral, 2 with --zero-map)",
    )
    parser.add_argument(
        "--integral",
        action="store_true",
        help="also learn integral action on the model's output (3 rates, 1/s): the method pi2_pi",
    )
    parser.add_argument(
        "--input-gains",
        action="store_true",
        help="with --integral, also gains on the model's 6 input channels: the method pi2_io",
    )
    parser.add_argument(
        "--force-integral",
        action="store_true",
        help="the integral on the normal-force error instead of the model's output (1 rate, 1/s; implies "
        "--integral): the method pi2_fi",
    )
    parser.add_argument(
        "--zero-map",
        action="store_true",
        help="with --force-integral, the paper's model's map zeroed so that the integrator acts alone (1 rate): "
        "the method pi2_i, pi2_fi's control",
    )
    parser.add_argument(
        "--static-map",
        action="store_true",
        help="with --force-integral, the static normal-force map in the linear map's place (--archs linear): "
        "a normal-force PI in the coupling, the method pi2_np, pi2_fi's second control",
    )
    parser.add_argument(
        "--rollout-environments",
        type=int,
        default=0,
        metavar="K",
        help="roll out in the first K training and the first K validation environments only (default 0: all); "
        "the paper's model still trains on all of them",
    )


def run(args: argparse.Namespace) -> int:
    from drake_polish.feedback.gain_search import GainSearchConfig
    from drake_polish.study.gain_search import GainStudyConfig, run_gain_search

    search = GainSearchConfig(
        iterations=args.iterations,
        seed=args.seed,
        integral=args.integral or args.force_integral,
        input_gains=args.input_gains,
        integrand="normal_force" if args.force_integral else "output",
        zero_map=args.zero_map,
        static_map=args.static_map,
    ).with_samples(args.samples)
    config = GainStudyConfig(
        search=search,
        dataset=args.dataset,
        episodes=args.episodes,
        seed=args.seed,
        epochs=args.epochs,
        rollout_environments=args.rollout_environments,
    )
    return run_closed_loop_study(args, config, run_gain_search, "gain_search.md")
