"""The press: the spinning felt wheel held pressed into the plate (`drake-polish press`), its
steady contact (press) and a step indentation's force trace (press_trace).

The rig (build_press): the station with the stiff joint PD of the hold (HOLD_KP, HOLD_KD),
sim/systems/press_hold.py's PressHold moving the joint targets, the felt's friction from
WheelFriction, the force reading from FtSensor (direct at the plant rate, and as the skill's
loop sees it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_polish.fileio import write_text
from drake_polish.scenario import Scenario
from drake_polish.sim.physics import add_ft_sensor, add_sampled_ft_sensor
from drake_polish.sim.station import Station, add_station
from drake_polish.sim.systems.ft_sensor import FtSensor
from drake_polish.sim.systems.press_hold import CALIBRATED_DEPTH, PressHold
from drake_polish.sim.systems.wheel_friction import WheelFriction, connect_wheel_friction
from drake_polish.sim.wrench import shift_wrench, spatial_force_to_wrench

# Joint PD of the hold (N m/rad, N m s/rad): stiff, implicit in the SAP-based solvers.
HOLD_KP = np.array([1e5, 1e5, 5e4, 1e4, 1e4, 1e4])
HOLD_KD = np.array([2e3, 2e3, 1e3, 1e2, 1e2, 1e2])
# press --hold: the step indentation's arm gains scale (the arm then yields ~1 um at 45 N, not
# ~0.1 mm, so the hub's depth is a clean step; the SAP solver treats the stiff PD implicitly).
STEP_STIFFNESS_SCALE = 100.0


@dataclass
class PressRig:
    diagram: object
    station: Station
    hold: PressHold
    ft_fast: FtSensor  # direct feed-through (plant step rate)
    ft: FtSensor  # as the skill loop sees it (scenario sensor rate, noise, bias)
    friction: WheelFriction
    # build_press(log=True): "fast" (plant rate) and "samples" (F/T rate) F_Tc_B, "sensor_frame"
    # (F/T rate) F_So_S
    loggers: dict = None


def build_press(
    scenario: Scenario, depth: float | None = None, force: float | None = None, log: bool = False, stiff: bool = False
) -> PressRig:
    """stiff: the arm's hold gains x STEP_STIFFNESS_SCALE (Kd x its square root), for a step
    indentation that the arm's compliance does not smear (press_trace)."""
    builder = DiagramBuilder()
    kp, kd = (HOLD_KP * STEP_STIFFNESS_SCALE, HOLD_KD * np.sqrt(STEP_STIFFNESS_SCALE)) if stiff else (HOLD_KP, HOLD_KD)
    station = add_station(builder, scenario, joint_pd_gains=(kp, kd))
    plant = station.plant
    friction = builder.AddNamedSystem("wheel_friction", WheelFriction(station))
    connect_wheel_friction(builder, plant, friction)
    builder.Connect(friction.GetOutputPort("applied_spatial_force"), plant.get_applied_spatial_force_input_port())
    hold = builder.AddNamedSystem("press_hold", PressHold(station, scenario.plant_config.time_step, depth, force))
    ft_fast = add_ft_sensor(builder, station, scenario, name="ft_sensor_fast", period=0.0)
    ft, _ = add_sampled_ft_sensor(builder, station, scenario)  # filtered as configured
    loggers = {}
    if log:
        loggers["fast"] = LogVectorOutput(ft_fast.GetOutputPort("F_Tc_B"), builder, scenario.plant_config.time_step)
        loggers["samples"] = LogVectorOutput(ft.GetOutputPort("F_Tc_B"), builder, ft.period)
        loggers["sensor_frame"] = LogVectorOutput(ft.GetOutputPort("F_So_S"), builder, ft.period)
    builder.Connect(plant.get_state_output_port(), hold.GetInputPort("plant_state"))
    builder.Connect(ft_fast.GetOutputPort("F_Tc_B"), hold.GetInputPort("F_Tc_B"))
    builder.Connect(hold.GetOutputPort("desired_state"), plant.get_desired_state_input_port(station.arm))
    gravity = builder.AddNamedSystem("gravity_feedforward", ConstantVectorSource(hold.gravity_feedforward()))
    builder.Connect(gravity.get_output_port(), plant.get_actuation_input_port(station.arm))
    return PressRig(builder.Build(), station, hold, ft_fast, ft, friction, loggers)


def contact_wrench_at_tcp(station: Station, plant_context, friction_force_W=None) -> dict:
    """The wheel's contact force (from the contact results) and the wheel's total external
    wrench at the tcp, in base, [f; tau]: contact plus the applied friction (at each
    centroid). What the F/T sensor must read in a static press."""
    plant = station.plant
    results = plant.get_contact_results_output_port().Eval(plant_context)
    p_WTc = plant.CalcRelativeTransform(plant_context, plant.world_frame(), station.tcp_frame).translation()
    wheel_ids = set(station.wheel_geometry_ids)
    w = np.zeros(6)
    f_contact = np.zeros(3)
    centroids = []
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        sign = 1.0 if surface.id_M() in wheel_ids else -1.0 if surface.id_N() in wheel_ids else 0.0
        if sign == 0.0:
            continue
        w_c = sign * spatial_force_to_wrench(info.F_Ac_W())
        f_contact += w_c[:3]
        centroids.append(surface.centroid())
        w += shift_wrench(w_c, p_WTc - surface.centroid())
    return {"f_contact_W": f_contact, "w_contact_Tc_W": w, "centroids": centroids, "p_WTc": p_WTc}


def press(
    scenario: Scenario,
    depth: float | None = None,
    force: float | None = None,
    max_time: float = 3.0,
    settle_window: float = 0.1,
    force_tolerance: float = 0.01,
) -> dict:
    """Simulates the press until the normal force changes by less than `force_tolerance` N
    over `settle_window` s (and the target is met), and returns the steady contact."""
    if (depth is None) == (force is None):
        raise ValueError("give exactly one of depth, force")
    rig = build_press(scenario, depth, force)
    station, plant = rig.station, rig.station.plant
    simulator = Simulator(rig.diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, station.arm, rig.hold.q_start)
    simulator.Initialize()
    n = station.n_B
    wall = time.perf_counter()
    last = None
    t = 0.0
    steady = False
    while t < max_time - 1e-9:
        t = min(t + settle_window, max_time)
        simulator.AdvanceTo(t)
        Fn = float(n @ contact_wrench_at_tcp(station, plant_context)["f_contact_W"])
        on_target = (
            abs(station.depth(plant_context) - depth) < 2e-6 if force is None else abs(Fn - force) < 5 * force_tolerance
        )
        if last is not None and abs(Fn - last) < force_tolerance and on_target and t >= 0.3:
            steady = True
            break
        last = Fn
    wall = time.perf_counter() - wall
    contact = contact_wrench_at_tcp(station, plant_context)
    f_fric = rig.friction.GetOutputPort("friction_force_W").Eval(rig.friction.GetMyContextFromRoot(context))
    torque = rig.friction.GetOutputPort("spindle_load_torque").Eval(rig.friction.GetMyContextFromRoot(context))[0]
    ft = rig.ft_fast.GetOutputPort("F_Tc_B").Eval(rig.ft_fast.GetMyContextFromRoot(context))
    w_expected = contact["w_contact_Tc_W"].copy()
    for c in contact["centroids"]:
        # WheelFriction applies its force at each centroid; with one contact that is the total.
        w_expected += shift_wrench(
            np.concatenate([f_fric / len(contact["centroids"]), np.zeros(3)]), contact["p_WTc"] - c
        )
    return {
        "depth_mm": 1e3 * station.depth(plant_context),
        "normal_force_n": float(n @ contact["f_contact_W"]),
        "friction_force_n": float(np.linalg.norm(f_fric)),
        "spindle_torque_nm": float(torque),
        "real_time_factor": t / wall,
        "sim_time_s": t,
        "steady": steady,
        "ft_wrench": ft,
        "expected_wrench": w_expected,
        "friction_force_W": f_fric,
        "n_B": n,
    }


def press_trace(scenario: Scenario, depth: float | None, hold: float) -> dict:
    """A step indentation: the arm starts with the hub at `depth` (None: the calibrated
    depth) and the felt mount undeformed, and holds it `hold` s. Returns the plant-rate normal
    force (t, Fn: the direct F/T reading along the plate normal, noiseless) and the F/T
    samples (t_samples, Fn_samples: what the skill loop reads, with noise, filter and
    quantisation; W_samples the whole F_Tc_B, S_samples the sensor's own F_So_S)."""
    depth = CALIBRATED_DEPTH if depth is None else depth
    rig = build_press(scenario, depth, None, log=True, stiff=True)
    station, plant = rig.station, rig.station.plant
    simulator = Simulator(rig.diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyContextFromRoot(context), station.arm, rig.hold.q_start)
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(hold)
    wall = time.perf_counter() - wall
    n = station.n_B
    fast = rig.loggers["fast"].FindLog(context)
    samples = rig.loggers["samples"].FindLog(context)
    t, Fn = fast.sample_times(), n @ fast.data()[:3]
    keep = t > 0  # the plant's reaction forces exist from its first step on
    ts, Fs = samples.sample_times(), n @ samples.data()[:3]
    keep_s = ts > 0
    return {
        "t": t[keep],
        "Fn": Fn[keep],
        "t_samples": ts[keep_s],
        "Fn_samples": Fs[keep_s],
        "W_samples": samples.data()[:, keep_s],
        "S_samples": rig.loggers["sensor_frame"].FindLog(context).data()[:, keep_s],
        "depth": depth,
        "hold": hold,
        "real_time_factor": hold / wall,
    }


def write_trace(path, trace: dict) -> None:
    """CSV: t, normal_force (plant rate), ft_sample_normal_force (at the samples' instants, else
    empty)."""
    samples = {round(float(t), 9): float(f) for t, f in zip(trace["t_samples"], trace["Fn_samples"])}
    lines = ["t,normal_force,ft_sample_normal_force"]
    for t, f in zip(trace["t"], trace["Fn"]):
        s = samples.get(round(float(t), 9))
        lines.append(f"{t:.6f},{f:.6f}," + ("" if s is None else f"{s:.6f}"))
    write_text(path, "\n".join(lines) + "\n")


def trace_summary(trace: dict) -> dict:
    t, F = trace["t"], trace["Fn"]
    tail = t >= t[-1] - 0.1
    return {
        "depth_mm": 1e3 * trace["depth"],
        "hold_s": trace["hold"],
        "first_force_n": float(F[0]),
        "final_force_n": float(np.mean(F[tail])),
        "samples": int(trace["t_samples"].size),
        "real_time_factor": trace["real_time_factor"],
    }
