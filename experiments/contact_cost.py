"""Where the closed loop's C++ time goes: cProfile self time of AdvanceTo (the plant step,
contact, solver and the framework's dispatch to the Python systems) per simulated second of
the nominal pass, in contact and with the wheel clear of the plate, with the felt friction
off and the spindle stopped (issue 18).

    .venv/bin/python experiments/contact_cost.py --skill runs/full/skill [--seconds 3] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time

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
    """CPU s and AdvanceTo's C++ self time (s) per simulated s over `seconds` after 0.1 s."""
    sim, _handles, _approach = start_pass(scenario, skill)
    sim.Initialize()
    sim.AdvanceTo(0.1)
    profile = cProfile.Profile()
    cpu = time.process_time()
    profile.enable()
    sim.AdvanceTo(0.1 + seconds)
    profile.disable()
    cpu = time.process_time() - cpu
    stats = pstats.Stats(profile).stats
    cxx = sum(v[2] for k, v in stats.items() if "AdvanceTo" in k[2])
    return {"cpu_s_per_sim_s": cpu / seconds, "advance_to_self_s_per_sim_s": cxx / seconds}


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
