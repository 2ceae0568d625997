"""The physics every polishing diagram shares, and the helpers that simulate it.

`add_polishing_physics` adds the station (sim/station.py), the felt's friction
(WheelFriction through a ZeroOrderHold) and the 50 Hz F/T sensor to a DiagramBuilder;
`add_impedance_controller` adds the arm's impedance controller and wires a command source
(the skill's DMP, the approach before it, the demonstrator's path) and the force
feed-forward into it, through the watchdog's gate when a skill's pass is guarded and
scenario.safety is enabled. The closed loop (closed_loop.py), the approach (approach.py) and
the demonstrator (demonstrator.py) are built from these pieces, so they share one plant set-up.

The realistic station's options (issue 19, off by default) that concern this wiring: the F/T
sensor's plant-rate low-pass (add_sensor_filter; its maths in systems/ft_filter.py) and the
command latency (connect_torque). The felt mount and the runout are the station's
(sim/felt_mount.py, built by add_station).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, LinearSystem, ZeroOrderHold
from tqdm import tqdm

from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.basis import phase
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario
from drake_polish.sim.station import Station, add_station
from drake_polish.sim.systems.ft_filter import reaction_filter
from drake_polish.sim.systems.ft_sensor import FtSensor, WeldReaction
from drake_polish.sim.systems.impedance import CartesianImpedanceController
from drake_polish.sim.systems.watchdog import add_safety
from drake_polish.sim.systems.wheel_friction import WheelFriction, connect_wheel_friction


@dataclass
class PhysicsHandles:
    station: Station
    ft_sensor: FtSensor
    friction: WheelFriction
    friction_hold: object = None  # ZeroOrderHold of the friction forces (or None)
    sensor_filter: object = None  # SensorFilter (scenario.sensor.filter_order > 0)
    command_delay: object = None  # DiscreteTimeDelay (scenario.controller.command_delay_cycles > 0)


# The felt's friction is computed at this period and held (ZeroOrderHold) in between; it
# slides at ~2.6 m/s and follows the normal force, which changes over tens of ms, so a 2 ms
# hold costs nothing in accuracy (drake_polish/bench/profile.py) and halves its cost.
# 0 applies it afresh at every plant step. The hold's first sample is at t = period, not 0:
# at t = 0 the plant has no contact results yet, so a loop started in contact keeps the
# friction it was handed over (hand_over) through its first plant steps.
FRICTION_PERIOD = 0.002


def add_polishing_physics(
    builder: DiagramBuilder, scenario: Scenario, friction_period: float = FRICTION_PERIOD
) -> PhysicsHandles:
    """The station with the felt's friction applied and the 50 Hz F/T sensor connected."""
    station = add_station(builder, scenario)
    plant = station.plant
    friction = builder.AddSystem(WheelFriction(station))
    friction.set_name("wheel_friction")
    connect_wheel_friction(builder, plant, friction)  # contact results and the state vector
    applied = plant.get_applied_spatial_force_input_port()
    hold = None
    if friction_period > 0:
        hold = builder.AddSystem(ZeroOrderHold(friction_period, applied.Allocate(), friction_period))
        hold.set_name("friction_hold")
        builder.Connect(friction.GetOutputPort("applied_spatial_force"), hold.get_input_port())
        builder.Connect(hold.get_output_port(), applied)
    else:
        builder.Connect(friction.GetOutputPort("applied_spatial_force"), applied)
    ft, sensor_filter = add_sampled_ft_sensor(builder, station, scenario)
    return PhysicsHandles(
        station=station, ft_sensor=ft, friction=friction, friction_hold=hold, sensor_filter=sensor_filter
    )


def add_sampled_ft_sensor(builder, station, scenario):
    """The skill loop's F/T sensor ("ft_sensor": the scenario's rate, noise and faults) and,
    when scenario.sensor.filter_order > 0, the plant-rate low-pass it samples. Returns
    (sensor, SensorFilter or None)."""
    sensor_filter = add_sensor_filter(builder, station, scenario) if scenario.sensor.filter_order > 0 else None
    return add_ft_sensor(builder, station, scenario, name="ft_sensor", sensor_filter=sensor_filter), sensor_filter


@dataclass
class SensorFilter:
    """The sensor's plant-rate low-pass: WeldReaction (the F/T weld's reaction as a vector) into
    a discrete LinearSystem (reaction_filter) that outputs its state, which the FtSensor turns
    into the filtered reaction at each sample (FtSensor.filtered_reaction)."""

    system: object  # the LinearSystem
    reaction: object  # the WeldReaction feeding it


def add_sensor_filter(builder, station, scenario) -> SensorFilter:
    """The plant-rate Butterworth on the reaction the sensor reads, so that everything it
    measures (contact, the felt's friction, the tool's inertia, which at the runout's 33 Hz is
    a third of the ripple) passes the filter, as on the rig. Drake gives the reaction forces
    only as an abstract port: WeldReaction (a few microseconds of Python per plant step) makes
    the vector the C++ LinearSystem filters; it outputs its state, which the FtSensor reads at
    each sample. The sensor's white noise is filtered exactly (in distribution) by the
    FtSensor itself at its sample rate (NoiseFilter)."""
    dt = scenario.plant_config.time_step
    A, B, _, _ = reaction_filter(scenario.sensor, dt)
    n = A.shape[0]
    lin = builder.AddNamedSystem("ft_filter", LinearSystem(A, B, np.eye(n), np.zeros((n, 6)), dt))
    reaction = builder.AddNamedSystem("ft_weld_reaction", WeldReaction(station))
    builder.Connect(station.plant.get_reaction_forces_output_port(), reaction.get_input_port())
    builder.Connect(reaction.get_output_port(), lin.get_input_port())
    return SensorFilter(system=lin, reaction=reaction)


def add_ft_sensor(builder, station, scenario, name, period=None, sensor_filter=None) -> FtSensor:
    """An FtSensor wired to the plant (period None: the scenario's rate; 0: direct feedthrough),
    sampling `sensor_filter` (SensorFilter) when given."""
    ft = builder.AddSystem(
        FtSensor(station, scenario.sensor, seed=scenario.random_seed, period=period, filtered=sensor_filter is not None)
    )
    ft.set_name(name)
    builder.Connect(station.plant.get_reaction_forces_output_port(), ft.GetInputPort("reaction_forces"))
    builder.Connect(station.plant.get_state_output_port(), ft.GetInputPort("state"))
    if sensor_filter is not None:
        builder.Connect(sensor_filter.system.get_output_port(), ft.GetInputPort("filter_state"))
    return ft


def nominal_normal(station: Station) -> np.ndarray:
    """The plate's nominal outward normal in base: the direction the skill presses along and
    the force is measured along (a perturbed plate's tilt of ~1 degree is the robot's
    unknown; cos(1 deg) = 0.99985)."""
    return surface_normal_of(station.X_BS_nominal)


def surface_normal_of(X_BS: RigidTransform) -> np.ndarray:
    """The z axis of a surface frame S in base (3,). A copy: pydrake's col() is a view into
    the temporary RotationMatrix, freed when this returns."""
    return np.array(X_BS.rotation().col(2), float)


def surface_normals(station: Station, p_B) -> np.ndarray:
    """The nominal workpiece's outward normal in base under tcp positions p_B (n, 3): what the
    force is measured along. The plate: nominal_normal (3,), the same everywhere. A mesh
    workpiece: (n, 3), its top surface's normal below each position (along the nominal
    surface frame's z), so a force metric on a curved part is the local normal force."""
    if station.surface is None:
        return nominal_normal(station)
    X = station.X_BS_nominal
    R_BS = X.rotation().matrix()
    p_S = (np.atleast_2d(np.asarray(p_B, float)) - X.translation()) @ R_BS
    proj = station.surface.project(p_S[:, :2])
    if not proj.inside.all():
        k = int(np.flatnonzero(~proj.inside)[0])
        raise InputError(
            "scenario", f"the tcp left the workpiece's top surface (S xy {p_S[k, :2]} m)", key="workpiece.mesh"
        )
    return proj.n @ R_BS.T


def pressing_normal(station: Station, X_BT: RigidTransform) -> np.ndarray:
    """The outward normal the tool presses along at tcp pose X_BT: on the plate its nominal
    normal (as it was before mesh workpieces, bit for bit), on a mesh workpiece minus the
    tool's z axis (surface.tool_rotations' convention: the tool's z points into the part)."""
    if station.surface is None:
        return nominal_normal(station)
    return -np.array(X_BT.rotation().col(2), float)


def tcp_poses(station: Station, joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of logged joint positions (n, 6): p (n, 3), q (n, 4)."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    n = joint_positions.shape[0]
    p, q = np.empty((n, 3)), np.empty((n, 4))
    for k in range(n):
        plant.SetPositions(ctx, station.arm, joint_positions[k])
        X = plant.CalcRelativeTransform(ctx, station.base_frame, station.tcp_frame)
        p[k] = X.translation()
        q[k] = X.rotation().ToQuaternion().wxyz()
    return p, quat.make_continuous(q)  # one hemisphere: consecutive quaternions of a smooth motion


def advance_with_progress(
    simulator: Simulator, t_end: float, progress: bool | None = None, label: str = "simulating", chunk: float = 0.5
) -> tuple[float, float]:
    """AdvanceTo(t_end) in chunks, showing simulated time / total when the run is long
    (progress None: a tqdm bar on a terminal for runs longer than 3 s).
    Returns (wall s, process CPU s) of the run."""
    t0 = simulator.get_context().get_time()
    show = (t_end - t0 > 3.0 and sys.stderr.isatty()) if progress is None else bool(progress)
    bar = None
    if show:
        bar = tqdm(
            total=round(t_end - t0, 3),
            unit="sim s",
            desc=label,
            leave=False,
            bar_format="{desc}: {n:.1f}/{total:.1f} sim s |{bar}| {elapsed}<{remaining}",
        )
    start, cpu_start = time.perf_counter(), time.process_time()
    t = t0
    while t < t_end - 1e-12:
        t_next = min(t + chunk, t_end)
        simulator.AdvanceTo(t_next)
        if bar is not None:
            bar.update(round(t_next - t, 3))
        t = t_next
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    if bar is not None:
        bar.close()
    return wall, cpu


def skill_start_pose(skill) -> RigidTransform:
    """The DMP's start pose (the demonstration's first sample)."""
    q = np.asarray(skill.dmp.start_q, float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(skill.dmp.start_p, float))


def force_pi_controller_config(scenario: Scenario):
    """The impedance config under a direct force PI along the normal (the demonstrator's and
    the skill's force-PI baseline): no stiffness along the normal (the plate frame's z),
    demonstrator.normal_damping there; the tangent-plane and rotational gains of
    scenario.controller."""
    c = scenario.controller
    K, D = list(c.translational_stiffness), list(c.translational_damping)
    return dataclasses.replace(
        c,
        translational_stiffness=[K[0], K[1], 0.0],
        translational_damping=[D[0], D[1], scenario.demonstrator.normal_damping],
    )


def add_impedance_controller(
    builder,
    scenario: Scenario,
    physics,
    source,
    ff_port=None,
    *,
    force_pi=False,
    skill=None,
    phase_port=None,
    motion_port=None,
):
    """Adds the arm's CartesianImpedanceController (named "impedance"; posture q_home until
    `set_q_posture`) commanded by `source`'s X_BT_desired, V_BT_desired and A_BT_desired
    (the skill's DMP, the approach before it, the demonstrator's path) and the force
    feed-forward `ff_port` (None: none), its torque into the arm (connect_torque).

    force_pi: the gains under a direct force PI along the normal
    (force_pi_controller_config), acting along the nominal plate frame's axes (on a curved
    part along the commanded tool's axes: its z is the local normal). The watchdog retracts
    along pressing_normal at the skill's start pose.
    skill: the pass the watchdog guards. Given, and with scenario.safety.enabled, the
    watchdog's gate sits between source and controller: it stops the pass (retract along the
    normal, no feed-forward) on too much force, lost contact or a silent sensor, reading the
    skill's phase from `phase_port` (None: s = 1, every contact loss counts), and `source`'s
    X, V and A from `motion_port` when given (CartesianDmpSystem's `motion`, the three in one
    vector). None: no watchdog (the demonstrator). Returns (controller, SafetyHandles or
    None)."""
    st = physics.station
    config = force_pi_controller_config(scenario) if force_pi else scenario.controller
    # Under a force PI the released axis is the normal: the nominal plate frame's z, or on a
    # curved part the commanded tool's z, turning with the pass.
    follow = force_pi and st.surface is not None
    R_BG = st.X_BS_nominal.rotation().matrix() if force_pi and not follow else None
    ctrl = builder.AddSystem(
        CartesianImpedanceController(
            st.control_plant,
            st.control_tcp_frame,
            config,
            model_instance=st.arm,
            q_posture=st.q_home,
            R_BG=R_BG,
            gains_in_desired_frame=follow,
        )
    )
    ctrl.set_name("impedance")
    commands = {name: source.GetOutputPort(name) for name in ("X_BT_desired", "V_BT_desired", "A_BT_desired")}
    if ff_port is not None:
        commands["F_Tc_B_feedforward"] = ff_port
    safety = None
    if skill is not None and scenario.safety.enabled:
        tau = skill.dmp.tau
        if motion_port is not None:
            motion = {"motion_port": motion_port}
        else:
            motion = {f"{k}_port": commands[f"{k}_BT_desired"] for k in ("X", "V", "A")}
        safety = add_safety(
            builder,
            scenario.safety,
            physics.ft_sensor,
            phase_port,
            pressing_normal(st, skill_start_pose(skill)),
            1.0 / scenario.skill.rate_hz,
            float(phase(tau, tau, skill.dmp.alpha_s)),
            F_ff_port=ff_port,
            **motion,
        )
        commands = safety.command_ports()
    for name, port in commands.items():
        builder.Connect(port, ctrl.GetInputPort(name))
    builder.Connect(st.plant.get_state_output_port(st.arm), ctrl.GetInputPort("estimated_state"))
    physics.command_delay = connect_torque(
        builder, scenario, ctrl.GetOutputPort("tau"), st.plant.get_actuation_input_port(st.arm)
    )
    return ctrl, safety


def connect_torque(builder, scenario, torque_port, actuation_port):
    """The controller's torque into the arm, controller.command_delay_cycles = n control cycles
    late when n > 0. Measured with the plant (tests/sim/test_physics.py): the impedance
    controller reads the plant's state at each 500 Hz cycle and its torque is a state output,
    so with n = 0 the force over each 1 ms plant step was computed from the state 0 or 1 ms
    before (the 500 Hz hold); with n cycles, 2n or 2n + 1 ms before (realistic.yaml's n = 2:
    4-5 ms, 4.5 ms on average). A same-rate discrete system sampling the torque at t_k reads
    the value before that instant's update, one cycle already; so the delay is Drake's
    DiscreteTimeDelay of n - 1 steps (n = 1: zero steps, a one-cycle hold)."""
    n = scenario.controller.command_delay_cycles
    if n <= 0:
        builder.Connect(torque_port, actuation_port)
        return None
    period = 1.0 / scenario.controller.rate_hz
    delay = builder.AddNamedSystem("command_delay", DiscreteTimeDelay(period, n - 1, torque_port.size()))
    builder.Connect(torque_port, delay.get_input_port())
    builder.Connect(delay.get_output_port(), actuation_port)
    return delay


def sampled_log_rows(times: np.ndarray, t_end: float) -> int:
    """How many rows of a sensor-rate log lie on t = 0, period, ..., t_end. A VectorLogSink
    publishes at t_k before the discrete updates due at t_k, which is the tick in which the
    50 Hz systems output sample k (systems/sampling.py): row k is the sample taken at t_k."""
    n = int(np.count_nonzero(times <= t_end + 1e-9))
    period = float(np.median(np.diff(times))) if times.size > 1 else np.inf
    if n == 0 or times[n - 1] < t_end - period + 1e-9:  # t_end need not lie on the grid
        raise RuntimeError(f"the log ends at {times[n - 1] if n else None} s, before t_end = {t_end} s")
    return n
