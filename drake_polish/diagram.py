"""The closed polishing loop as one Drake Diagram, and its simulation.

    CartesianDmpSystem --X_BT_desired, V_BT_desired, A_BT_desired--> CartesianImpedanceController
          ^  phase                                     F_expected --^ (force feedforward)  | tau
          |     \\                                                                          v
     coupling    ForceError <-- F_Tc_B -- FtSensor (50 Hz) <-- reaction forces -- MultibodyPlant
          |        | dF                                                         ^  + SceneGraph
    FeedbackCoupling (or zero coupling)                   WheelFriction --------+ (felt friction)

Three lines for a user:

    from drake_polish.diagram import simulate_polishing
    skill = load_skill("runs/skill")
    log, metrics = simulate_polishing(load_scenario(NOMINAL_SCENARIO), skill)

`build_polishing_diagram` returns the Diagram and a `PolishingHandles` with every system and
logger by name; `simulate_polishing` runs it from the skill's start pose (tcp_ik of the DMP's
first pose, at rest) and returns the log dict and the metrics dict (LOG_KEYS, metrics.py).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_polish import metrics as _metrics
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario
from drake_polish.station import Station, add_station, tcp_ik
from drake_polish.systems.ft_sensor import FtSensor
from drake_polish.systems.impedance import CartesianImpedanceController
from drake_polish.systems.wheel_friction import WheelFriction

# What a log.npz holds (all at the skill/sensor rate, 50 Hz by default):
LOG_KEYS = {
    "t": "(n,) s",
    "p": "(n, 3) m, tcp position in base (measured)",
    "q": "(n, 4) [w, x, y, z], tcp orientation in base (measured)",
    "wrench": "(n, 6) [fx, fy, fz, tx, ty, tz] N, N m, the F/T sensor's F_Tc_B",
    "F_n": "(n,) N, normal contact force n_B . f",
    "F_expected": "(n, 6) the skill's expected wrench at the phase",
    "F_n_expected": "(n,) N, its normal component (the tracking reference)",
    "dF": "(n, 6) wrench - F_expected as the feedback model saw it",
    "p_desired": "(n, 3) m, the skill's desired tcp position",
    "q_desired": "(n, 4) the skill's desired tcp orientation",
    "coupling": "(n, 3) the coupling term C fed to the DMP",
    "phase": "(n, 2) [s, u]",
    "joint_positions": "(n, 6) rad",
    "joint_velocities": "(n, 6) rad/s",
    "tau": "(n, 6) N m, the controller's joint torques",
    "n_B": "(3,) the normal the force is measured along",
}


# -- shared physics ------------------------------------------------------------------------
@dataclass
class PhysicsHandles:
    station: Station
    ft_sensor: FtSensor
    friction: WheelFriction


def add_polishing_physics(builder: DiagramBuilder, scenario: Scenario) -> PhysicsHandles:
    """The station with the felt's friction applied and the 50 Hz F/T sensor connected."""
    station = add_station(builder, scenario)
    plant = station.plant
    friction = builder.AddSystem(WheelFriction(station))
    friction.set_name("wheel_friction")
    builder.Connect(plant.get_contact_results_output_port(), friction.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), friction.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    friction.GetInputPort("body_spatial_velocities"))
    builder.Connect(friction.GetOutputPort("applied_spatial_force"),
                    plant.get_applied_spatial_force_input_port())
    ft = add_ft_sensor(builder, station, scenario, name="ft_sensor")
    return PhysicsHandles(station=station, ft_sensor=ft, friction=friction)


def add_ft_sensor(builder, station, scenario, name, period=None) -> FtSensor:
    """An FtSensor wired to the plant (period None: the scenario's rate; 0: direct feedthrough)."""
    ft = builder.AddSystem(FtSensor(station, scenario.sensor, seed=scenario.random_seed, period=period))
    ft.set_name(name)
    builder.Connect(station.plant.get_reaction_forces_output_port(), ft.GetInputPort("reaction_forces"))
    builder.Connect(station.plant.get_body_poses_output_port(), ft.GetInputPort("body_poses"))
    return ft


def nominal_normal(station: Station) -> np.ndarray:
    """The plate's nominal outward normal in base: the direction the skill presses along and
    the force is measured along (a perturbed plate's tilt of ~1 degree is the robot's
    unknown; cos(1 deg) = 0.99985)."""
    return np.asarray(station.X_BS_nominal.rotation().col(2), float)


class PoseVector(LeafSystem):
    """RigidTransform -> [p (3), q (4) [w, x, y, z]] for logging.

    .. pydrake_system::

        name: PoseVector
        input_ports:
        - X
        output_ports:
        - pose
    """

    def __init__(self):
        super().__init__()
        self._X = self.DeclareAbstractInputPort("X", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        X = self._X.Eval(context)
        output.SetFromVector(np.concatenate([X.translation(), X.rotation().ToQuaternion().wxyz()]))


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
    if n > 1:  # one hemisphere: consecutive quaternions of a smooth motion
        flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
        sign = np.cumprod(np.where(flips, -1.0, 1.0))
        q[1:] *= sign[:, None]
    return p, q


# -- simulation helpers --------------------------------------------------------------------
def advance_with_progress(simulator: Simulator, t_end: float, progress: bool | None = None,
                          label: str = "simulating", chunk: float = 0.5) -> float:
    """AdvanceTo(t_end) in chunks, showing simulated time / total when the run is long
    (progress None: a tqdm bar on a terminal for runs longer than 3 s). Returns wall s."""
    t0 = simulator.get_context().get_time()
    show = (t_end - t0 > 3.0 and sys.stderr.isatty()) if progress is None else bool(progress)
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=round(t_end - t0, 3), unit="sim s", desc=label, leave=False,
                   bar_format="{desc}: {n:.1f}/{total:.1f} sim s |{bar}| {elapsed}<{remaining}")
    start = time.perf_counter()
    t = t0
    while t < t_end - 1e-12:
        t_next = min(t + chunk, t_end)
        simulator.AdvanceTo(t_next)
        if bar is not None:
            bar.update(round(t_next - t, 3))
        t = t_next
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    return wall
