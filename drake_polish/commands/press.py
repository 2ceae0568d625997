"""drake-polish press: hold the spinning felt wheel pressed into the plate and report the
steady contact.

The arm holds the tcp over the plate centre with the plant's implicit joint PD (SAP) plus
gravity feed-forward; a slow integral loop moves the commanded depth along the plate normal
until the *measured* depth (from the kinematics) or the measured normal force reaches the
target, so joint compliance does not bias the result. The felt's friction comes from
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
from pydrake.systems.primitives import ConstantVectorSource

from drake_polish.commands import add_scenario_arguments, scenario_from_args
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario
from drake_polish.station import Station, add_station, tcp_ik
from drake_polish.systems.ft_sensor import FtSensor
from drake_polish.systems.wheel_friction import WheelFriction

HELP = "hold the wheel pressed into the plate (--depth or --force) and print the steady contact as JSON"

# Joint PD of the hold (N m/rad, N m s/rad): stiff, implicit in the SAP-based solvers.
HOLD_KP = np.array([1e5, 1e5, 5e4, 1e4, 1e4, 1e4])
HOLD_KD = np.array([2e3, 2e3, 1e3, 1e2, 1e2, 1e2])
# Integral gains of the outer loop (time constant ~20 ms with the felt's ~26 N/mm).
DEPTH_GAIN = 50.0  # 1/s
FORCE_GAIN = 2e-3  # m/(N s)
CALIBRATED_DEPTH = 0.00125  # m: 22 N with the calibrated felt (models/tool/README.md)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--depth", type=float, metavar="METRES",
                        help="depth of the wheel rim below the plate surface, e.g. 0.00125")
    target.add_argument("--force", type=float, metavar="NEWTONS", help="normal force to hold, e.g. 22")
    parser.add_argument("--duration", type=float, default=3.0, metavar="SECONDS",
                        help="longest simulated time before giving up on a steady state (default 3)")
    add_scenario_arguments(parser)


def run(args: argparse.Namespace) -> int:
    scenario = scenario_from_args(args)
    if args.depth is not None and not (0.0 <= args.depth <= 0.005):
        raise InputError("--depth", f"must be between 0 and 0.005 m (got {args.depth})")
    if args.force is not None and not (0.0 < args.force <= 100.0):
        raise InputError("--force", f"must be between 0 and 100 N (got {args.force})")
    if not args.duration > 0:
        raise InputError("--duration", "must be > 0")
    result = press(scenario, depth=args.depth, force=args.force, max_time=args.duration)
    print(json.dumps({k: result[k] for k in
                      ("depth_mm", "normal_force_n", "friction_force_n", "spindle_torque_nm", "real_time_factor")}))
    return 0


class PressHold(LeafSystem):
    """The press's hold: a commanded depth d along the plate normal, integrated towards the
    target depth or force, mapped to joint targets by the tcp Jacobian at the touching pose.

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
        d0 = CALIBRATED_DEPTH if depth is None else depth
        # Linearise about the pose at the start depth: depth changes are ~1 mm, so the
        # second-order error is ~1e-7 m.
        self._q0 = tcp_ik(station, station.X_BT_home(-d0), station.q_home)
        self._d0 = d0
        plant.SetPositions(self._context, station.arm, self._q0)
        arm_v = plant.GetVelocitiesFromArray(station.arm, np.arange(plant.num_velocities(), dtype=float)).astype(int)
        J = plant.CalcJacobianSpatialVelocity(self._context, JacobianWrtVariable.kV, station.tcp_frame,
                                              np.zeros(3), station.base_frame, station.base_frame)[:, arm_v]
        # dq per metre of depth: the tcp moves along -n, orientation fixed.
        self._dq_dd = np.linalg.solve(J, np.concatenate([np.zeros(3), -station.n_B]))
        self._n = station.n_B
        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._wrench_port = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._d = self.DeclareDiscreteState(np.array([d0]))
        self._period = period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_depth)
        self.DeclareVectorOutputPort("desired_state", 12, self._calc_desired_state,
                                     prerequisites_of_calc={self.xd_ticket()})

    def q_command(self, d: float) -> np.ndarray:
        return self._q0 + self._dq_dd * (d - self._d0)

    def gravity_feedforward(self) -> np.ndarray:
        plant = self._station.plant
        plant.SetPositions(self._context, self._station.arm, self._q0)
        tau_g = plant.CalcGravityGeneralizedForces(self._context)
        return -plant.GetVelocitiesFromArray(self._station.arm, tau_g)

    def measured_depth(self, context) -> float:
        x = self._state_port.Eval(context)
        plant = self._station.plant
        plant.SetPositionsAndVelocities(self._context, x)
        return self._station.depth(self._context)

    def _update_depth(self, context, discrete_state):
        d = context.get_discrete_state(self._d).GetAtIndex(0)
        if self._force is None:
            d += self._period * DEPTH_GAIN * (self._depth - self.measured_depth(context))
        else:
            Fn = float(self._n @ self._wrench_port.Eval(context)[:3])
            d += self._period * FORCE_GAIN * (self._force - Fn)
        discrete_state.get_mutable_vector(self._d).SetAtIndex(0, d)

    def _calc_desired_state(self, context, output):
        d = context.get_discrete_state(self._d).GetAtIndex(0)
        output.SetFromVector(np.concatenate([self.q_command(d), np.zeros(6)]))


@dataclass
class PressRig:
    diagram: object
    station: Station
    hold: PressHold
    ft_fast: FtSensor  # direct feed-through (plant step rate)
    ft: FtSensor  # as the skill loop sees it (scenario sensor rate, noise, bias)
    friction: WheelFriction


def build_press(scenario: Scenario, depth: float | None = None, force: float | None = None) -> PressRig:
    builder = DiagramBuilder()
    station = add_station(builder, scenario, joint_pd_gains=(HOLD_KP, HOLD_KD))
    plant = station.plant
    ft_fast = builder.AddNamedSystem("ft_sensor_fast", FtSensor(station, scenario.sensor, period=0.0))
    ft = builder.AddNamedSystem("ft_sensor", FtSensor(station, scenario.sensor, seed=scenario.random_seed))
    friction = builder.AddNamedSystem("wheel_friction", WheelFriction(station))
    hold = builder.AddNamedSystem("press_hold", PressHold(station, scenario.plant_config.time_step, depth, force))
    for sensor in (ft_fast, ft):
        builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
        builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), friction.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), friction.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    friction.GetInputPort("body_spatial_velocities"))
    builder.Connect(friction.GetOutputPort("applied_spatial_force"), plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_state_output_port(), hold.GetInputPort("plant_state"))
    builder.Connect(ft_fast.GetOutputPort("F_Tc_B"), hold.GetInputPort("F_Tc_B"))
    builder.Connect(hold.GetOutputPort("desired_state"), plant.get_desired_state_input_port(station.arm))
    gravity = builder.AddNamedSystem("gravity_feedforward", ConstantVectorSource(hold.gravity_feedforward()))
    builder.Connect(gravity.get_output_port(), plant.get_actuation_input_port(station.arm))
    return PressRig(builder.Build(), station, hold, ft_fast, ft, friction)


def contact_wrench_at_tcp(station: Station, plant_context, friction_force_W=None) -> dict:
    """The wheel's contact force (from the contact results) and the wheel's total external
    wrench at the tcp, in base, [f; tau]: contact plus the applied friction (at each
    centroid). What the F/T sensor must read in a static press."""
    from drake_polish.wrench import shift_wrench, spatial_force_to_wrench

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


def press(scenario: Scenario, depth: float | None = None, force: float | None = None,
          max_time: float = 3.0, settle_window: float = 0.1, force_tolerance: float = 0.01) -> dict:
    """Simulates the press until the normal force changes by less than `force_tolerance` N
    over `settle_window` s (and the target is met), and returns the steady contact."""
    if (depth is None) == (force is None):
        raise ValueError("give exactly one of depth, force")
    rig = build_press(scenario, depth, force)
    station, plant = rig.station, rig.station.plant
    simulator = Simulator(rig.diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, station.arm, rig.hold.q_command(rig.hold._d0))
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
        on_target = (abs(station.depth(plant_context) - depth) < 2e-6 if force is None
                     else abs(Fn - force) < 5 * force_tolerance)
        if last is not None and abs(Fn - last) < force_tolerance and on_target and t >= 0.3:
            steady = True
            break
        last = Fn
    wall = time.perf_counter() - wall
    contact = contact_wrench_at_tcp(station, plant_context)
    f_fric = rig.friction.GetOutputPort("friction_force_W").Eval(rig.friction.GetMyContextFromRoot(context))
    torque = rig.friction.GetOutputPort("spindle_load_torque").Eval(rig.friction.GetMyContextFromRoot(context))[0]
    ft = rig.ft_fast.GetOutputPort("F_Tc_B").Eval(rig.ft_fast.GetMyContextFromRoot(context))
    from drake_polish.wrench import shift_wrench

    w_expected = contact["w_contact_Tc_W"].copy()
    for c in contact["centroids"]:
        # WheelFriction applies its force at each centroid; with one contact that is the total.
        w_expected += shift_wrench(np.concatenate([f_fric / len(contact["centroids"]), np.zeros(3)]),
                                   contact["p_WTc"] - c)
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
