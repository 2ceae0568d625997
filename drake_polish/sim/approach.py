"""The approach before the skill (scenario.approach): from rest `clearance` above the
skill's start pose, descend with the force feed-forward ramping in, touch down (or reach the
start pose) and settle, in a small diagram of its own (`build_approach_diagram`: the same
station, friction and impedance controller as the skill's loop, an ApproachCommand instead
of the DMP, the watchdog and its gate). `run_approach` simulates it on the skill loop's
sample grid; closed_loop.hand_over starts the skill's diagram where it ended.

`cached_approach` returns an approach already simulated in this process for the same
scenario and skill: the approach is deterministic (the sensor's noise is keyed by its seed and
sample index) and feedback-free (the coupling, the force PI and the residual start at the
skill's start), so every trial of a closed-loop study in one environment starts from the
same hand-over; a gain search repeats it for every sample and iteration.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_polish.errors import InputError
from drake_polish.scenario import Scenario, scenario_to_yaml
from drake_polish.sim import metrics as _metrics
from drake_polish.sim.physics import (
    FRICTION_PERIOD,
    PhysicsHandles,
    add_ft_sensor,
    add_impedance_controller,
    add_polishing_physics,
    pressing_normal,
    skill_start_pose,
)
from drake_polish.sim.station import tcp_ik
from drake_polish.sim.systems.approach import ApproachCommand, ApproachCore
from drake_polish.sim.systems.impedance import CartesianImpedanceController
from drake_polish.sim.systems.watchdog import WatchdogCore


@dataclass
class ApproachHandles:
    """Named parts of a built approach diagram (build_approach_diagram)."""

    physics: PhysicsHandles
    approach: object  # systems.approach.ApproachCommand
    controller: CartesianImpedanceController
    loggers: dict  # name -> VectorLogSink at the sensor rate
    X_BT_start: RigidTransform  # the skill's start pose
    q_lift: np.ndarray  # joint positions at the approach's start (clearance above X_BT_start)
    n_B: np.ndarray
    safety: object = None  # watchdog.SafetyHandles (None with safety.enabled false)

    @property
    def plant(self):
        return self.physics.station.plant


def normal_stiffness(controller_config, n_B) -> float:
    """N/m, the impedance stiffness along n_B (translational gains act along base axes)."""
    K = np.asarray(controller_config.translational_stiffness, float)
    n = np.asarray(n_B, float) / np.linalg.norm(n_B)
    return float(n @ (K * n))


def build_approach_diagram(scenario: Scenario, skill, friction_period: float = FRICTION_PERIOD):
    """The approach's loop: the station and friction as in the skill's loop, an ApproachCommand
    (fed by a direct, controller-rate F/T reading) commanding the skill's impedance controller
    (scenario.controller, also before a force-PI pass: the PI takes over at the skill's start),
    and the ForceWatchdog + SafeCommand gate on the 50 Hz sensor (safety.enabled).
    The F/T sensor here has the scenario's noise, bias and random dropout but not its
    injected `faults`: those are timed from the skill's start. Returns (diagram, ApproachHandles).
    """
    if getattr(skill, "expected_force", None) is None:
        raise InputError("skill", "has no expected force profile (F_expected); refit it with `demonstrate`")
    scenario_a = dataclasses.replace(scenario, sensor=dataclasses.replace(scenario.sensor, faults=[]))
    builder = DiagramBuilder()
    physics = add_polishing_physics(builder, scenario_a, friction_period)
    st = physics.station
    X0 = skill_start_pose(skill)
    n_B = pressing_normal(st, X0)
    F_start = np.asarray(skill.expected_force(1.0), float).reshape(6)
    c = scenario.controller
    core = ApproachCore(
        scenario.approach, float(F_start[:3] @ n_B), normal_stiffness(c, n_B), feedforward=c.force_feedforward
    )
    approach = builder.AddSystem(ApproachCommand(core, X0, n_B, F_start, period=1.0 / c.rate_hz))
    approach.set_name("approach")
    fast = add_ft_sensor(builder, st, scenario_a, name="ft_sensor_fast", period=0.0)
    builder.Connect(fast.GetOutputPort("F_Tc_B"), approach.GetInputPort("F_Tc_B"))
    ff_port = approach.GetOutputPort("F_Tc_B_feedforward") if c.force_feedforward else None
    # The watchdog without a phase: before the skill s = 1, a contact lost after touch-down counts.
    ctrl, safety = add_impedance_controller(builder, scenario, physics, approach, ff_port, skill=skill)
    period = 1.0 / scenario.skill.rate_hz
    sinks = {}
    for name, port in (
        ("status", approach.GetOutputPort("status")),
        ("wrench", physics.ft_sensor.GetOutputPort("F_Tc_B")),
    ):
        sinks[name] = LogVectorOutput(port, builder, period)
        sinks[name].set_name(f"log_approach_{name}")
    diagram = builder.Build()
    diagram.set_name("polishing_approach")
    try:
        q0 = tcp_ik(st, X0, st.q_home)
        q_lift = tcp_ik(st, approach.pose_at(core.clearance), q0)
    except RuntimeError as err:
        raise InputError("skill", f"start pose or the approach above it out of the arm's reach ({err})") from None
    ctrl.set_q_posture(q0)
    return diagram, ApproachHandles(
        physics=physics,
        approach=approach,
        controller=ctrl,
        loggers=sinks,
        X_BT_start=X0,
        q_lift=q_lift,
        n_B=n_B,
        safety=safety,
    )


@dataclass
class ApproachResult:
    """A finished approach (run_approach): where the skill starts and what happened."""

    diagram: object
    handles: ApproachHandles
    context: object  # the approach's root context at the hand-over (time t_end)
    t_end: float  # s, the approach's length: the skill starts at this time of its clock
    X_BT_end: RigidTransform  # the commanded pose at the hand-over: the skill's start pose
    tripped: bool  # the watchdog stopped the approach
    metrics: dict
    # t (s from the approach's start), h (m), lam, mode, touch_down, F_n (N; the 50 Hz
    # sensor's sample of the row's instant), at the sensor rate
    log: dict
    wall_s: float = 0.0  # wall-clock s of its simulation (not in the metrics: they are deterministic)


def run_approach(scenario: Scenario, skill, friction_period: float = FRICTION_PERIOD) -> ApproachResult:
    """Simulates the approach (build_approach_diagram) from rest `clearance` above the skill's
    start pose until it has settled (or the watchdog stopped it), in steps of the skill's
    period so that it ends on the skill loop's sample grid.

    The metrics: approach_enabled, approach_s (descent + settle), approach_descent_s,
    approach_touch_down (bool), approach_touch_down_s (from the approach's start),
    approach_end_offset_m (the skill's start pose above the demonstrated one along the
    normal: ~0 for the nominal plate, ~the plate's raise after a touch-down),
    approach_max_normal_force_n (max of the direct reading), approach_end_force_n,
    approach_tripped.
    """
    diagram, h = build_approach_diagram(scenario, skill, friction_period)
    plant = h.plant
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), h.physics.station.arm, h.q_lift)
    sim.Initialize()
    core = h.approach.core
    actx = h.approach.GetMyContextFromRoot(ctx)
    period = 1.0 / scenario.skill.rate_hz
    cfg = scenario.approach
    k_max = int(math.ceil((cfg.clearance / cfg.speed + cfg.settle_time + 1.0) / period))
    start = time.perf_counter()
    tripped = False
    k = 0
    while k < k_max:
        k += 1
        t = k * period
        sim.AdvanceTo(t)
        if h.safety is not None:
            wd = h.safety.watchdog
            if WatchdogCore.tripped(wd.state(wd.GetMyContextFromRoot(ctx))):
                command = h.safety.command
                if command.latched_pose(command.GetMyContextFromRoot(ctx)) is not None:
                    tripped = True
                    break
                continue
        if core.done(h.approach.state(actx), t):
            break
    t_end = k * period
    x = h.approach.state(actx)
    h_end = core.profile(x, t_end)[0]
    X_end = h.approach.pose_at(h_end)
    if tripped:
        command = h.safety.command
        X_end = command.latched_pose(command.GetMyContextFromRoot(ctx))
    m = {"approach_enabled": True, "approach_s": float(t_end)}
    m.update(core.metrics(x))
    m["approach_end_offset_m"] = float((X_end.translation() - h.X_BT_start.translation()) @ h.n_B)
    m["approach_tripped"] = bool(tripped)
    wall = time.perf_counter() - start
    logs = {name: sink.FindLog(ctx) for name, sink in h.loggers.items()}
    status = logs["status"].data().T
    n = status.shape[0]
    wrench = logs["wrench"].data().T[:n]
    log = {
        "t": logs["status"].sample_times()[:n],
        "h": status[:, 0],
        "lam": status[:, 1],
        "mode": status[:, 2],
        "touch_down": status[:, 3],
        "F_n": _metrics.normal_force(wrench, h.n_B),
    }
    return ApproachResult(
        diagram=diagram,
        handles=h,
        context=ctx,
        t_end=float(t_end),
        X_BT_end=X_end,
        tripped=tripped,
        metrics=m,
        log=log,
        wall_s=wall,
    )


# Approaches kept per process (cached_approach): ~3.5 MB each on the nominal station; a
# study's training and validation environments (up to ~25 at full size) fit.
APPROACH_CACHE_SIZE = 32
_APPROACHES: OrderedDict[str, ApproachResult] = OrderedDict()


def approach_key(scenario: Scenario, skill, friction_period: float = FRICTION_PERIOD) -> str | None:
    """What the approach depends on, as a digest: the scenario's YAML (every section), the
    skill's DMP and expected-force arrays, the friction period. None for a skill without
    arrays (not cached). A workpiece mesh enters by its path, not its bytes."""
    dmp, force = getattr(skill, "dmp", None), getattr(skill, "expected_force", None)
    if not hasattr(dmp, "to_arrays") or not hasattr(force, "to_arrays"):
        return None
    h = hashlib.sha256(scenario_to_yaml(scenario).encode())
    h.update(repr(float(friction_period)).encode())
    for prefix, arrays in (("dmp", dmp.to_arrays()), ("expected_force", force.to_arrays())):
        for name in sorted(arrays):
            a = np.ascontiguousarray(arrays[name], dtype=float)
            h.update(f"{prefix}.{name}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def cached_approach(scenario: Scenario, skill, friction_period: float = FRICTION_PERIOD) -> ApproachResult:
    """run_approach, or the result of the same approach run before in this process (the
    same object: read it, never advance its context). Least recently used beyond
    APPROACH_CACHE_SIZE are dropped."""
    key = approach_key(scenario, skill, friction_period)
    if key is None:
        return run_approach(scenario, skill, friction_period)
    if key in _APPROACHES:
        _APPROACHES.move_to_end(key)
        return _APPROACHES[key]
    result = run_approach(scenario, skill, friction_period)
    _APPROACHES[key] = result
    while len(_APPROACHES) > APPROACH_CACHE_SIZE:
        _APPROACHES.popitem(last=False)
    return result


def clear_approach_cache() -> None:
    """Forgets every cached approach (cached_approach)."""
    _APPROACHES.clear()
