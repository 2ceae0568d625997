"""Each 500 Hz system of the closed loop evaluates once per tick (issue 18 item 1), and the
felt friction's state-port path equals its body-port path.

Counted on the calcs themselves over a short pass: the DMP's bundled motion (the one port
the watchdog's gate pulls from it, computed by that port itself; its pose, twist and
acceleration share a cache entry for their 50 Hz readers), the gate's one command
computation and the one port the controller pulls from the gate, and the friction's one
calculation (the applied forces, computed by their port; the cache entry serves the
other outputs)."""

from __future__ import annotations

import collections

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_polish.scenario import Scenario
from drake_polish.sim.closed_loop import build_polishing_diagram, drawing_skill
from drake_polish.sim.press import CALIBRATED_DEPTH, HOLD_KD, HOLD_KP
from drake_polish.sim.station import add_station, tcp_ik
from drake_polish.sim.systems import dmp_system, impedance, watchdog, wheel_friction

TICK = 0.002
COUNTED = {
    dmp_system.CartesianDmpSystem: (
        "_calc_motion",
        "_calc_pose",
        "_calc_twist",
        "_calc_acceleration",
        "_calc_motion_vector",
    ),
    watchdog.SafeCommand: ("_calc_command", "_stopped"),
    impedance.CartesianImpedanceController: ("_update_tau",),
    wheel_friction.WheelFriction: ("_calc_friction", "_calc_applied_forces"),
}


@pytest.fixture(scope="module")
def counts():
    seen = collections.Counter()
    saved = []

    def counted(cls, name):
        f = getattr(cls, name)
        saved.append((cls, name, f))

        def g(self, *args):
            seen[f"{cls.__name__}.{name}"] += 1
            return f(self, *args)

        setattr(cls, name, g)

    for cls, names in COUNTED.items():
        for name in names:
            counted(cls, name)
    try:
        scenario = Scenario()
        diagram, h = build_polishing_diagram(scenario, drawing_skill(scenario), loggers=True)
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), h.station.arm, h.q_start)
        sim.Initialize()
        sim.AdvanceTo(0.1)
        seen.clear()
        duration = 0.2
        sim.AdvanceTo(0.1 + duration)
    finally:
        for cls, name, f in saved:
            setattr(cls, name, f)
    ticks = round(duration / TICK) + 1  # both ends of the window are ticks
    return {k: v / ticks for k, v in seen.items()}


def test_one_evaluation_per_tick(counts):
    # The controller's update, once per tick.
    assert counts["CartesianImpedanceController._update_tau"] == pytest.approx(1.0)
    # The DMP: the gate pulls its one bundled port, once per tick; the cached motion and the
    # three single ports only for their 50 Hz readers.
    assert counts["CartesianDmpSystem._calc_motion_vector"] <= 1.0
    assert counts["CartesianDmpSystem._calc_motion"] <= 0.15
    for name in ("_calc_twist", "_calc_acceleration"):
        assert counts.get(f"CartesianDmpSystem.{name}", 0.0) == 0.0, name
    assert counts.get("CartesianDmpSystem._calc_pose", 0.0) <= 0.1  # the desired-pose logger, 50 Hz
    # The gate: one command per tick (it was four outputs, each reading the stop).
    assert counts["SafeCommand._calc_command"] <= 1.0
    assert counts["SafeCommand._stopped"] <= 1.15  # the command and the 50 Hz latch update (was 4.1)
    # The friction: one calculation per tick (2 ms hold), by the applied forces' port; the
    # cache entry of the other outputs is not read in the loop.
    assert counts["WheelFriction._calc_applied_forces"] <= 1.0
    assert counts.get("WheelFriction._calc_friction", 0.0) == 0.0


def test_state_path_equals_body_port_path():
    """The same pressed contact, two WheelFriction systems: the friction from the plant's
    state vector (own kinematics) equals the one from the body pose and velocity ports."""
    scenario = Scenario()
    builder = DiagramBuilder()
    st = add_station(builder, scenario, joint_pd_gains=(HOLD_KP, HOLD_KD))
    plant = st.plant
    q = tcp_ik(st, st.X_BT_home(-CALIBRATED_DEPTH), st.q_home)
    # A moving hold (the wheel's own velocity enters the slip velocity): the targets slide.
    target = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.full(6, 0.02)])))
    builder.Connect(target.get_output_port(), plant.get_desired_state_input_port(st.arm))
    systems = {}
    for name, state in (("ports", False), ("state", True)):
        fr = systems[name] = builder.AddSystem(wheel_friction.WheelFriction(st))
        builder.Connect(plant.get_contact_results_output_port(), fr.GetInputPort("contact_results"))
        if state:
            builder.Connect(plant.get_state_output_port(), fr.GetInputPort("state"))
        else:
            builder.Connect(plant.get_body_poses_output_port(), fr.GetInputPort("body_poses"))
            builder.Connect(plant.get_body_spatial_velocities_output_port(), fr.GetInputPort("body_spatial_velocities"))
    sim = Simulator(builder.Build())
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), st.arm, q)
    sim.Initialize()
    checked = 0
    for k in range(1, 21):
        sim.AdvanceTo(0.005 * k)
        out = {}
        for name, fr in systems.items():
            fc = fr.GetMyContextFromRoot(ctx)
            out[name] = (
                fr.GetOutputPort("friction_force_W").Eval(fc).copy(),
                fr.GetOutputPort("spindle_load_torque").Eval(fc).copy(),
                [
                    (int(f.body_index), f.p_BoBq_B.copy(), f.F_Bq_W.get_coeffs().copy())
                    for f in fr.GetOutputPort("applied_spatial_force").Eval(fc)
                ],
            )
        (f0, t0, a0), (f1, t1, a1) = out["ports"], out["state"]
        np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(t1, t0, rtol=0, atol=1e-12)
        assert len(a0) == len(a1)
        for (b0, p0, F0), (b1, p1, F1) in zip(a0, a1):
            assert b0 == b1
            np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-12)
            np.testing.assert_allclose(F1, F0, rtol=0, atol=1e-9)
        checked += np.linalg.norm(f0) > 1.0
    assert checked >= 15  # pressed: there was friction to compare
