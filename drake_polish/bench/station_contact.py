"""Cost of the station's contact geometry: real-time factor of the static press (1 ms
lagged plant + the Python FtSensor, WheelFriction and hold systems) for a half-space vs a
box workpiece and a 1 mm vs 2 mm felt resolution hint, plus the press without contact; each
also as `plant_only` (no Python system in the loop, no felt friction).

    .venv/bin/python drake_polish/bench/station_contact.py [--sim-time 2.0] [--out FILE.json]

Timings depend on the machine's load; run it on a quiet machine and report the load.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.press import CALIBRATED_DEPTH, HOLD_KD, HOLD_KP, build_press
from drake_polish.sim.station import add_station, tcp_ik, with_overrides


def real_time_factor(scenario, depth: float, sim_time: float) -> tuple[float, float]:
    rig = build_press(scenario, depth=depth)
    simulator = Simulator(rig.diagram)
    context = simulator.get_mutable_context()
    plant_context = rig.station.plant.GetMyContextFromRoot(context)
    rig.station.plant.SetPositions(plant_context, rig.station.arm, rig.hold.q_start)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)  # past start-up transients and first-evaluation costs
    return _timed_advance(simulator, rig.station.plant, plant_context, 0.05 + sim_time)


def _pd_rig(scenario, desired):
    """(simulator, plant, plant_context): the station's arm under the plant's implicit joint
    PD (sim.press.HOLD_KP/KD) to a [q; v] source, gravity fed forward at the start q0, no felt
    friction, no Python system; started at q0, initialised and advanced 0.05 s past start-up.
    desired(station) -> (q0, the source system)."""
    builder = DiagramBuilder()
    station = add_station(builder, scenario, joint_pd_gains=(HOLD_KP, HOLD_KD))
    plant = station.plant
    q0, desired_system = desired(station)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, station.arm, q0)
    tau_g = -plant.GetVelocitiesFromArray(station.arm, plant.CalcGravityGeneralizedForces(ctx))
    desired = builder.AddSystem(desired_system)
    builder.Connect(desired.get_output_port(), plant.get_desired_state_input_port(station.arm))
    ff = builder.AddSystem(ConstantVectorSource(tau_g))
    builder.Connect(ff.get_output_port(), plant.get_actuation_input_port(station.arm))
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(plant_context, station.arm, q0)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)
    return simulator, plant, plant_context


def plant_only_hold(scenario, depth: float):
    """(simulator, plant, plant_context): the station holding the wheel `depth` into the plate
    with no Python system in the loop (_pd_rig at constant targets)."""

    def desired(station):
        q = tcp_ik(station, station.X_BT_home(-depth), station.q_home)
        return q, ConstantVectorSource(np.concatenate([q, np.zeros(6)]))

    return _pd_rig(scenario, desired)


def _timed_advance(simulator, plant, plant_context, end: float) -> tuple[float, float, int]:
    """(wall-clock RTF, CPU-time RTF, hydroelastic contacts at the end) of advancing from the
    simulator's time to `end`."""
    start = simulator.get_context().get_time()
    wall, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(end)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return (
        (end - start) / wall,
        (end - start) / cpu,
        plant.get_contact_results_output_port().Eval(plant_context).num_hydroelastic_contacts(),
    )


def plant_only_real_time_factor(scenario, depth: float, sim_time: float) -> tuple[float, float, int]:
    """The same hold with no Python system in the loop (plant_only_hold): the cost of the
    plant and its contact geometry alone."""
    simulator, plant, plant_context = plant_only_hold(scenario, depth)
    return _timed_advance(simulator, plant, plant_context, 0.05 + sim_time)


def plant_only_following_real_time_factor(scenario, t, q) -> tuple[float, float, int]:
    """(wall-clock RTF, CPU-time RTF, contacts at the end): the plant alone (_pd_rig) following
    a closed loop's recorded joint path q (n, 6) at times t (n,) (its log: the arm in contact,
    sliding over the plate) through a C++ TrajectorySource: the plant's own cost under the
    loop's motion and contact, which the static hold (plant_only_real_time_factor) does not
    show. Timed from 0.05 s after the start to the end."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    path = PiecewisePolynomial.CubicShapePreserving(t - t[0], q.T, zero_end_point_derivatives=True)
    rig = _pd_rig(scenario, lambda _station: (q[0], TrajectorySource(path, output_derivative_order=1)))  # [q; v]
    return _timed_advance(*rig, float(t[-1] - t[0]))


def best_of(repeat: int, scenario, depth: float, sim_time: float, fn=None) -> tuple[float, float, int]:
    """(wall-clock RTF, CPU-time RTF, contacts), the best of `repeat` runs: the least
    disturbed by other load. The CPU-time RTF (simulated time / this process's CPU time) is
    what the machine would give unloaded, up to cache effects."""
    fn = fn or real_time_factor
    runs = [fn(scenario, depth, sim_time) for _ in range(repeat)]
    return max(r[0] for r in runs), max(r[1] for r in runs), runs[0][2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=2.0)
    parser.add_argument("--repeat", type=int, default=3, help="runs per setting; the best is kept")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    nominal = load_scenario(NOMINAL_SCENARIO)
    rows = []
    for half_space in (True, False):
        for hint in (0.001, 0.002):
            s = with_overrides(nominal, wheel={"resolution_hint": hint}, workpiece={"use_half_space": half_space})
            for rig, fn in (("press", real_time_factor), ("plant_only", plant_only_real_time_factor)):
                rtf, rtf_cpu, n = best_of(args.repeat, s, CALIBRATED_DEPTH, args.sim_time, fn)
                rows.append(
                    {
                        "rig": rig,
                        "workpiece": "half_space" if half_space else "box",
                        "resolution_hint_m": hint,
                        "contact": True,
                        "real_time_factor": rtf,
                        "cpu_real_time_factor": rtf_cpu,
                        "contacts": n,
                    }
                )
                print(json.dumps(rows[-1]))
    # The same rig with the wheel held 10 mm above the plate: the cost without contact.
    for rig, fn in (("press", real_time_factor), ("plant_only", plant_only_real_time_factor)):
        rtf, rtf_cpu, n = best_of(args.repeat, nominal, -0.010, args.sim_time, fn)
        rows.append(
            {
                "rig": rig,
                "workpiece": "half_space",
                "resolution_hint_m": 0.001,
                "contact": False,
                "real_time_factor": rtf,
                "cpu_real_time_factor": rtf_cpu,
                "contacts": n,
            }
        )
        print(json.dumps(rows[-1]))
    report = {"load_average": os.getloadavg(), "cpu_count": os.cpu_count(), "sim_time_s": args.sim_time, "rows": rows}
    if args.out:
        write_json(args.out, report)


if __name__ == "__main__":
    main()
