"""drake-polish simulate: run a skill in closed loop (DMP -> impedance controller -> plant,
F/T sensor -> force error -> feedback coupling) and write DIR/log.npz and DIR/metrics.json
(and, with --meshcat-html, a self-contained Meshcat replay)."""

from __future__ import annotations

import argparse
import json

from drake_polish.commands import add_scenario_arguments, optional_duration, output_directory, scenario_from_args

HELP = "run a skill in closed loop; write log.npz and metrics.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--skill", required=True, metavar="DIR", help="skill directory (from `demonstrate`)")
    parser.add_argument("--feedback", default="none", metavar="none|FILE",
                        help="feedback model checkpoint filling the coupling term, or none (default)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds (default: the skill's duration)")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory for log.npz and metrics.json")
    parser.add_argument("--meshcat-html", default=None, metavar="FILE",
                        help="also write a self-contained Meshcat replay (HTML) of the run")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from drake_polish.diagram import save_log, simulate_polishing
    from drake_polish.dmp import load_skill
    from drake_polish.fileio import write_json
    from drake_polish.scenario import save_scenario

    scenario = scenario_from_args(args)
    out = output_directory(args.out)
    skill = load_skill(args.skill)
    optional_duration(args.duration)
    feedback = None
    if args.feedback != "none":
        from drake_polish.feedback import load_feedback

        feedback = load_feedback(args.feedback)
    log, metrics = simulate_polishing(scenario, skill, feedback=feedback, duration=args.duration,
                                      meshcat_html=args.meshcat_html,
                                      progress=False if args.no_progress else None)
    metrics["feedback"] = args.feedback
    metrics["skill"] = str(args.skill)
    save_log(out / "log.npz", log)
    write_json(out / "metrics.json", metrics)
    save_scenario(scenario, out / "scenario.yaml")
    print(json.dumps({k: metrics[k] for k in ("force_rmse_n", "force_rmse_first_half_n", "force_max_n",
                                              "contact_lost_s", "real_time_factor", "sim_s", "wall_s")}))
    return 0
