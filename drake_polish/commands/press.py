"""drake-polish press: hold the spinning felt wheel pressed into the plate and report the
steady contact.

The arm holds the tcp over the plate centre with the plant's implicit joint PD (SAP) plus
gravity feed-forward; a slow integral loop on the tcp pose moves the joint targets until the
*measured* tcp pose (so the depth, from the kinematics) or, along the normal, the measured
normal force reaches the target, so joint compliance biases neither depth nor tilt. The felt's friction comes from
WheelFriction, the force reading from FtSensor.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_polish.commands import add_scenario_arguments, scenario_from_args
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario
from drake_polish.sim.physics import add_ft_sensor, add_sampled_ft_sensor
from drake_polish.sim.station import Station, add_station, tcp_ik
from drake_polish.sim.systems.ft_sensor import FtSensor
from drake_polish.sim.systems.wheel_friction import WheelFriction, connect_wheel_friction

HELP = "hold the wheel pressed into the plate (--depth or --force) and print the steady contact as JSON"

# Joint PD of the hold (N m/rad, N m s/rad): stiff, implicit in the SAP-based solvers.
HOLD_KP = np.array([1e5, 1e5, 5e4, 1e4, 1e4, 1e4])
HOLD_KD = np.array([2e3, 2e3, 1e3, 1e2, 1e2, 1e2])
# Integral gains of the outer loop (time constant ~20 ms with the felt's ~26 N/mm).
DEPTH_GAIN = 50.0  # 1/s
FORCE_GAIN = 2e-3  # m/(N s)
# press --hold: the step indentation's arm gains scale (the arm then yields ~1 um at 45 N, not
# ~0.1 mm, so the hub's depth is a clean step; the SAP solver treats the stiff PD implicitly).
STEP_STIFFNESS_SCALE = 100.0
CALIBRATED_DEPTH = 0.00125  # m: 22 N with the calibrated felt (models/tool/README.md)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--depth", type=float, metavar="METRES", help="depth of the wheel rim below the plate surface, e.g. 0.00125"
    )
    target.add_argument("--force", type=float, metavar="NEWTONS", help="normal force to hold, e.g. 22")
    parser.add_argument(
        "--duration",
        type=float,
        default=3.0,
        metavar="SECONDS",
        help="longest simulated time before giving up on a steady state (default 3)",
    )
    parser.add_argument(
        "--hold",
        type=float,
        default=None,
        metavar="S",
        help="a step indentation (to --depth, or the calibrated depth) held S seconds "
        "instead of the search for a steady state; with --trace",
    )
    parser.add_argument(
        "--trace",
        default=None,
        metavar="FILE.csv",
        help="with --hold: write t and the normal force at the plant rate, and the F/T "
        "samples (their normal force, empty between samples)",
    )
    add_scenario_arguments(parser)


def run(args: argparse.Namespace) -> int:
    scenario = scenario_from_args(args)
    if args.depth is not None and not (0.0 <= args.depth <= 0.005):
        raise InputError("--depth", f"must be between 0 and 0.005 m (got {args.depth})")
    if args.force is not None and not (0.0 < args.force <= 100.0):
        raise InputError("--force", f"must be between 0 and 100 N (got {args.force})")
    if not args.duration > 0:
        raise InputError("--duration", "must be > 0")
    if args.hold is not None:
        if not args.hold > 0:
            raise InputError("--hold", "must be > 0")
        if args.force is not None:
            raise InputError("--hold", "a step indentation is held at a depth (--depth), not a force")
        trace = press_trace(scenario, args.depth, args.hold)
        if args.trace:
            write_trace(args.trace, trace)
        print(json.dumps(trace_summary(trace)))
        return 0
    if args.trace:
        raise InputError("--trace", "needs --hold")
    result = press(scenario, depth=args.depth, force=args.force, max_time=args.duration)
    print(
        json.dumps(
            {
                k: result[k]
                for k in ("depth_mm", "normal_force_n", "friction_force_n", "spindle_torque_nm", "real_time_factor")
            }
        )
    )
    return 0


class PressHold(LeafSystem):
    """The press's hold: joint targets q_d = q0 + J0^-1 xi, with xi a small tcp twist offset
    [w; v] (base) integrated until the measured tcp pose equals the target (depth mode) or
    until, along the plate normal, the measured normal force equals the target (force mode),
    the other five directions still holding the pose. q0 and the tcp Jacobian J0 are taken
    at the target pose (force mode: at the calibrated depth); offsets are ~0.1 mm, so the
    linearisation error is negligible and the integral removes it anyway.

    .. pydrake_system::

        name: PressHold
        input_ports:
        - plant_state
        - F_Tc_B
        output_ports:
        - desired_state

    plant_state: the plant's [q; v]; F_Tc_B: the F/T wrench [f; tau] (N, N m) in base;
    desired_state: the arm's [q_d (6); v_d = 0 (6)] for the plant's PD actuators.
    """

    def __init__(self, station: Station, period: float, depth: float | None, force: float | None):
        super().__init__()
        self._station = station
        self._depth, self._force = depth, force
        plant = station.plant
        self._context = plant.CreateDefaultContext()
        self._d0 = CALIBRATED_DEPTH if depth is None else depth
        self._X_BT_target = station.X_BT_home(-self._d0)
        self._q0 = tcp_ik(station, self._X_BT_target, station.q_home)
        plant.SetPositions(self._context, station.arm, self._q0)
        self._arm_v = plant.GetVelocitiesFromArray(station.arm, np.arange(plant.num_velocities(), dtype=float)).astype(
            int
        )
        self._J0 = self._tcp_jacobian()
        self._n = station.n_B
        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._wrench_port = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._xi = self.DeclareDiscreteState(6)
        self._period = period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_offset)
        self.DeclareVectorOutputPort(
            "desired_state", 12, self._calc_desired_state, prerequisites_of_calc={self.xd_ticket()}
        )

    def _tcp_jacobian(self) -> np.ndarray:
        st = self._station
        return st.plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, st.tcp_frame, np.zeros(3), st.base_frame, st.base_frame
        )[:, self._arm_v]

    @property
    def q_start(self) -> np.ndarray:
        return self._q0

    def q_command(self, xi) -> np.ndarray:
        return self._q0 + np.linalg.solve(self._J0, xi)

    def gravity_feedforward(self) -> np.ndarray:
        plant = self._station.plant
        plant.SetPositions(self._context, self._station.arm, self._q0)
        tau_g = plant.CalcGravityGeneralizedForces(self._context)
        return -plant.GetVelocitiesFromArray(self._station.arm, tau_g)

    def _pose_error(self, context) -> np.ndarray:
        """[e_w; e_p] (base): the rotation vector and translation from the measured tcp pose
        to the target."""
        st = self._station
        st.plant.SetPositionsAndVelocities(self._context, self._state_port.Eval(context))
        X = st.plant.CalcRelativeTransform(self._context, st.base_frame, st.tcp_frame)
        aa = (self._X_BT_target.rotation() @ X.rotation().inverse()).ToAngleAxis()
        return np.concatenate([aa.axis() * aa.angle(), self._X_BT_target.translation() - X.translation()])

    def _update_offset(self, context, discrete_state):
        xi = context.get_discrete_state(self._xi).value().copy()
        rate = DEPTH_GAIN * self._pose_error(context)
        if self._force is not None:
            # Along the normal, press deeper (-n) while the force is short of the target.
            Fn = float(self._n @ self._wrench_port.Eval(context)[:3])
            rate[3:] -= self._n * (self._n @ rate[3:])
            rate[3:] -= self._n * FORCE_GAIN * (self._force - Fn)
        discrete_state.set_value(self._xi, xi + self._period * rate)

    def _calc_desired_state(self, context, output):
        xi = context.get_discrete_state(self._xi).value()
        output.SetFromVector(np.concatenate([self.q_command(xi), np.zeros(6)]))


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
    from drake_polish.sim.wrench import shift_wrench, spatial_force_to_wrench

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
    from drake_polish.sim.wrench import shift_wrench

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
    from drake_polish.fileio import write_text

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
