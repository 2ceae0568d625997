"""Cost of the station's contact geometry: real-time factor of the static press (1 ms
lagged plant + the Python FtSensor, WheelFriction and hold systems) for a half-space vs a
box workpiece and a 1 mm vs 2 mm felt resolution hint, plus the press without contact.

    .venv/bin/python analysis/bench_station_contact.py [--sim-time 2.0] [--out FILE.json]

Timings depend on the machine's load; run it on a quiet machine and report the load.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_polish.commands.press import CALIBRATED_DEPTH, build_press
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.station import with_overrides


def real_time_factor(scenario, depth: float, sim_time: float) -> tuple[float, float]:
    rig = build_press(scenario, depth=depth)
    simulator = Simulator(rig.diagram)
    context = simulator.get_mutable_context()
    plant_context = rig.station.plant.GetMyContextFromRoot(context)
    rig.station.plant.SetPositions(plant_context, rig.station.arm, rig.hold.q_command(rig.hold._d0))
    simulator.Initialize()
    simulator.AdvanceTo(0.05)  # past start-up transients and first-evaluation costs
    wall = time.perf_counter()
    simulator.AdvanceTo(0.05 + sim_time)
    wall = time.perf_counter() - wall
    results = rig.station.plant.get_contact_results_output_port().Eval(plant_context)
    return sim_time / wall, results.num_hydroelastic_contacts()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=2.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    nominal = load_scenario(NOMINAL_SCENARIO)
    rows = []
    for half_space in (True, False):
        for hint in (0.001, 0.002):
            s = with_overrides(nominal, wheel={"resolution_hint": hint}, workpiece={"use_half_space": half_space})
            rtf, n = real_time_factor(s, CALIBRATED_DEPTH, args.sim_time)
            rows.append({"workpiece": "half_space" if half_space else "box", "resolution_hint_m": hint,
                         "contact": True, "real_time_factor": rtf, "contacts": n})
            print(json.dumps(rows[-1]))
    # The same rig with the wheel held 10 mm above the plate: the cost without contact.
    rtf, n = real_time_factor(nominal, -0.010, args.sim_time)
    rows.append({"workpiece": "half_space", "resolution_hint_m": 0.001, "contact": False,
                 "real_time_factor": rtf, "contacts": n})
    print(json.dumps(rows[-1]))
    report = {"load_average": os.getloadavg(), "cpu_count": os.cpu_count(), "sim_time_s": args.sim_time,
              "rows": rows}
    if args.out:
        from drake_polish.fileio import write_json

        write_json(args.out, report)


if __name__ == "__main__":
    main()
