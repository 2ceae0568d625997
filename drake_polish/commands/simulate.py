"""drake-polish simulate: run a skill in closed loop (DMP -> impedance controller -> plant,
F/T sensor -> force error -> feedback coupling), after the approach onto the plate
(scenario.approach), and write DIR/log.npz and DIR/metrics.json, DIR/approach.npz (the approach's log: t from
its start, h, lam, mode, touch_down, F_n at the sensor rate) and, with --meshcat-html, a
self-contained Meshcat replay of the skill's part. With scenario.removal.enabled (the
default) also DIR/removal.npz (the Preston removal map, sim/removal.py) and DIR/removal.png
(its heatmap with the contact's path, and the depth along the track's centreline)."""

from __future__ import annotations

import argparse
import json

from drake_polish.commands import add_scenario_arguments, optional_duration, output_directory, scenario_from_args

HELP = "run a skill in closed loop; write log.npz and metrics.json"

# The one-line summary printed after a run (all of them are in metrics.json; the watchdog's
# and the approach's are None when safety or the approach is disabled).
SUMMARY_KEYS = (
    "force_rmse_n",
    "force_rmse_first_half_n",
    "force_max_n",
    "contact_lost_s",
    "watchdog_tripped",
    "watchdog_cause",
    "watchdog_trip_time_s",
    "approach_touch_down",
    "approach_end_offset_m",
    "removal_volume_m3",
    "removal_depth_max_m",
    "removal_centreline_depth_cov",
    "real_time_factor",
    "sim_s",
    "wall_s",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--skill", required=True, metavar="DIR", help="skill directory (from `demonstrate`)")
    parser.add_argument(
        "--feedback",
        default="none",
        metavar="none|FILE",
        help="feedback model checkpoint filling the coupling term, or none (default)",
    )
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="simulated seconds (default: the skill's duration)"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="directory for log.npz and metrics.json")
    parser.add_argument(
        "--meshcat-html",
        default=None,
        metavar="FILE",
        help="also write a self-contained Meshcat replay (HTML) of the run",
    )
    parser.add_argument(
        "--no-removal-png",
        action="store_true",
        help="skip removal.png (the removal map's heatmap and centreline profile)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from drake_polish.dmp import load_skill
    from drake_polish.fileio import write_json
    from drake_polish.scenario import save_scenario
    from drake_polish.sim.closed_loop import save_log, simulate_pass

    scenario = scenario_from_args(args)
    out = output_directory(args.out)
    skill = load_skill(args.skill)
    optional_duration(args.duration)
    feedback = None
    if args.feedback != "none":
        from drake_polish.feedback import load_feedback

        feedback = load_feedback(args.feedback)
    log, metrics, approach = simulate_pass(
        scenario,
        skill,
        feedback=feedback,
        duration=args.duration,
        meshcat_html=args.meshcat_html,
        progress=False if args.no_progress else None,
    )
    metrics["feedback"] = args.feedback
    metrics["skill"] = str(args.skill)
    save_log(out / "log.npz", log)  # and removal.npz, with the removal map on
    if getattr(log, "removal", None) is not None and not args.no_removal_png:
        from drake_polish.sim.removal import plot_removal

        plot_removal(log.removal, out / "removal.png", title=f"Preston removal, {args.feedback}")
    if approach is not None:  # t from the approach's start; the skill starts at its end
        save_log(out / "approach.npz", approach.log)
    write_json(out / "metrics.json", metrics)
    save_scenario(scenario, out / "scenario.yaml")
    print(json.dumps({k: metrics.get(k) for k in SUMMARY_KEYS}))
    return 0
