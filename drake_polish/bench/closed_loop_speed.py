"""Where the closed loop's time goes, and what the felt's resolution hint costs (issue #8).

    .venv/bin/python drake_polish/bench/closed_loop_speed.py resolution --skill DIR [--duration 25] [--out F.json]
    .venv/bin/python drake_polish/bench/closed_loop_speed.py cold --skill DIR [--calls 300]

`resolution`: the closed loop of the benchmark (stand-in PMDRNN feedback, 1 ms plant step)
over the pass at the 1 mm and the 2 mm felt resolution hint: real-time factor (wall and CPU
time) and the normal force's deviation from the 1 mm run (max and RMS, N and % of the mean
force), plus the number of contact polygons (the discrete contact pairs the solver sees).

`cold`: the 500 Hz Python systems' cost per call as they run in the loop, i.e. right after a
plant step with contact (each timed call follows 2 ms of a C++-only plant stepping with the
wheel pressed into the plate, which evicts the CPU caches), and warm (back-to-back calls).
In the loop every Python call runs cold: the warm figure alone understates it 2-5x.

The machine is shared: state the load (printed) with any figure; compare figures taken in
the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_polish.bench.inputs import standin_pmdrnn
from drake_polish.bench.station_contact import plant_only_hold
from drake_polish.dmp import load_skill
from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import build_polishing_diagram, simulate_polishing
from drake_polish.sim.press import CALIBRATED_DEPTH
from drake_polish.sim.station import add_station, tcp_ik, with_overrides


def _closed_loop(scenario, skill, model, duration):
    start = time.process_time()
    log, m = simulate_polishing(scenario, skill, feedback=model, duration=duration, progress=False)
    return log, m, time.process_time() - start


def contact_polygons(scenario) -> int:
    """Faces of the wheel-plate contact surface with the wheel pressed to the calibrated depth."""
    builder = DiagramBuilder()
    st = add_station(builder, scenario)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    st.plant.SetPositions(
        st.plant.GetMyContextFromRoot(ctx), st.arm, tcp_ik(st, st.X_BT_home(-CALIBRATED_DEPTH), st.q_home)
    )
    query = st.scene_graph.get_query_output_port().Eval(st.scene_graph.GetMyContextFromRoot(ctx))
    return sum(s.num_faces() for s in query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon))


def resolution(args) -> dict:
    nominal = load_scenario(NOMINAL_SCENARIO)
    skill = load_skill(args.skill)
    model = standin_pmdrnn(skill)
    rows, reference = [], None
    for hint in args.resolution:
        s = with_overrides(nominal, wheel={"resolution_hint": hint})
        load0 = os.getloadavg()[0]
        log, m, cpu = _closed_loop(s, skill, model, args.duration)
        F = np.asarray(log["F_n"], float)
        row = {
            "resolution_hint_m": hint,
            "contact_polygons": contact_polygons(s),
            "real_time_factor": m["real_time_factor"],
            "cpu_real_time_factor": m.get("cpu_real_time_factor"),
            "force_mean_n": float(F.mean()),
            "force_rmse_n": m["force_rmse_n"],
            "load_average_1min": [load0, os.getloadavg()[0]],
        }
        if reference is None:
            reference = F
        else:
            n = min(F.size, reference.size)
            d = F[:n] - reference[:n]
            row.update(
                force_max_dev_n=float(np.abs(d).max()),
                force_rms_dev_n=float(np.sqrt(np.mean(d * d))),
                force_max_dev_pct=float(100 * np.abs(d).max() / reference.mean()),
                force_rms_dev_pct=float(100 * np.sqrt(np.mean(d * d)) / reference.mean()),
                force_mean_dev_n=float(d.mean()),
            )
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {
        "what": "closed loop (stand-in PMDRNN), 1 ms plant step, felt resolution hint",
        "duration_s": args.duration,
        "rows": rows,
    }


def _evictor(scenario):
    """A C++-only station (joint PD in the plant, constant targets) with the wheel pressed in:
    drake_polish/bench/station_contact.py's plant-only hold."""
    return plant_only_hold(scenario, CALIBRATED_DEPTH)[0]


def cold_and_warm(calls: dict, evictor, n: int) -> dict:
    """us per call of each callable: cold (after 2 ms of the evictor's plant) and warm."""
    cold = {k: 0.0 for k in calls}
    names = list(calls)
    for i in range(n):
        for k in names[i % len(names) :] + names[: i % len(names)]:
            evictor.AdvanceTo(evictor.get_context().get_time() + 0.002)
            start = time.perf_counter()
            calls[k]()
            cold[k] += time.perf_counter() - start
    out = {}
    for k, f in calls.items():
        f()
        start = time.perf_counter()
        for _ in range(n):
            f()
        out[k] = {"cold_us": 1e6 * cold[k] / n, "warm_us": 1e6 * (time.perf_counter() - start) / n}
    return out


class _Sink:
    def set_value(self, value):
        self.value = value


def per_call_costs(diagram, handles, root_context, scenario, calls: int = 300) -> dict:
    """us per call, cold and warm, of the loop's 500 Hz Python work on its state in
    root_context: the controller's law (compute_torque on its current inputs) and the felt
    friction (WheelFriction's calculation)."""
    ctrl, fr = handles.controller, handles.physics.friction
    cc = ctrl.GetMyContextFromRoot(root_context)
    fc = fr.GetMyContextFromRoot(root_context)
    command = ctrl.GetInputPort("command")
    if command.HasValue(cc):  # the watchdog's gate's bundled command (impedance.COMMAND_SIZE layout)
        c = command.Eval(cc)
        inputs = [
            ctrl.GetInputPort("estimated_state").Eval(cc),
            RigidTransform(c[0:12].reshape(3, 4)),
            c[12:18],
            c[18:24],
            c[24:30],
        ]
    else:
        inputs = [
            ctrl.GetInputPort(n).Eval(cc)
            for n in ("estimated_state", "X_BT_desired", "V_BT_desired", "A_BT_desired", "F_Tc_B_feedforward")
        ]
    sink = _Sink()
    work = {
        "CartesianImpedanceController.compute_torque": lambda: ctrl.compute_torque(*inputs),
        "WheelFriction._calc_friction": lambda: fr._calc_friction(fc, sink),
    }
    out = cold_and_warm(work, _evictor(scenario), calls)
    out["method"] = (
        "cold: each timed call follows 2 ms of a C++-only plant stepping with the wheel pressed "
        "into the plate (as in the loop); warm: back-to-back calls"
    )
    return out


def cold(args) -> dict:
    """per_call_costs on the benchmark's loop at t = 1 s."""
    scenario = load_scenario(NOMINAL_SCENARIO)
    skill = load_skill(args.skill)
    diagram, h = build_polishing_diagram(scenario, skill, standin_pmdrnn(skill), loggers=False)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), h.station.arm, h.q_start)
    sim.Initialize()
    sim.AdvanceTo(1.0)
    load0 = os.getloadavg()[0]
    out = per_call_costs(diagram, h, ctx, scenario, args.calls)
    for k, v in out.items():
        if isinstance(v, dict):
            print(f"{k:46s} cold {v['cold_us']:7.1f} us  warm {v['warm_us']:7.1f} us", flush=True)
    return {"calls": args.calls, "per_call": out, "load_average_1min": [load0, os.getloadavg()[0]]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("resolution", "cold"))
    ap.add_argument("--skill", required=True)
    ap.add_argument("--duration", type=float, default=25.0)
    ap.add_argument("--resolution", type=float, nargs="+", default=[0.001, 0.002])
    ap.add_argument("--calls", type=int, default=300)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    report = resolution(args) if args.what == "resolution" else cold(args)
    report["load_average"] = os.getloadavg()
    report["cpu_count"] = os.cpu_count()
    if args.out:
        write_json(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
