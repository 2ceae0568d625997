"""Where the closed loop's C++ time goes: cProfile self time of AdvanceTo (the plant step,
contact, solver and the framework's dispatch to the Python systems) per simulated second of
the nominal pass, in contact and with the wheel clear of the plate, with the felt friction
off and the spindle stopped (issue 18).

    .venv/bin/python experiments/contact_cost.py --skill runs/full/skill [--seconds 3] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys

from drake_polish.bench.profile import CXX_GROUP, profile_advance
from drake_polish.dmp import load_skill
from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import start_pass

SETTINGS = {
    "in contact": "",
    "felt friction off": "{wheel: {friction_coefficient: 0.0}}",
    "spindle stopped": "{wheel: {spindle_rpm: 0.0}}",
    "wheel 20 mm clear": "{perturbation: {normal_offset: -0.02}, approach: {enabled: false}, safety: {enabled: false}}",
}


def advance_cost(scenario, skill, seconds: float) -> dict:
    """CPU s (the profile's total) and AdvanceTo's C++ self time (s) per simulated s over
    `seconds` after the pass's first 0.1 s (bench/profile.py's grouping)."""
    sim, _handles, _approach = start_pass(scenario, skill)
    sim.Initialize()
    sim.AdvanceTo(0.1)
    p = profile_advance(sim, seconds)
    return {
        "cpu_s_per_sim_s": p["profiled_total_s"] / seconds,
        "advance_to_self_s_per_sim_s": p["per_sim_second"][CXX_GROUP],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skill", required=True)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    skill = load_skill(args.skill)
    rows = {}
    for name, override in SETTINGS.items():
        rows[name] = advance_cost(load_scenario(NOMINAL_SCENARIO, data=override), skill, args.seconds)
        print(name, json.dumps(rows[name]), flush=True)
    if args.out:
        write_json(args.out, {"seconds": args.seconds, "skill": args.skill, "settings": SETTINGS, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
