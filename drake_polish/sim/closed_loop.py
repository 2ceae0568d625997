"""The closed polishing loop as one Drake Diagram, and its simulation.

    CartesianDmpSystem --X_BT_desired, V_BT_desired, A_BT_desired--> CartesianImpedanceController
          ^  phase                                     F_expected --^ (force feedforward)  | tau
          |     \\                                                                          v
     coupling    ForceError <-- F_Tc_B -- FtSensor (50 Hz) <-- reaction forces -- MultibodyPlant
          |        | dF                                                         ^  + SceneGraph
    FeedbackCoupling (or zero coupling)                   WheelFriction --------+ (felt friction)

Three lines for a user:

    skill = load_skill("runs/skill")
    log, metrics = simulate_polishing(load_scenario(NOMINAL_SCENARIO), skill)

`build_polishing_diagram` returns the Diagram and a `PolishingHandles` with every system and
logger by name; `simulate_polishing` runs it and returns the log dict and the metrics dict
(LOG_KEYS, metrics.py).

The approach (scenario.approach, enabled by default; systems/approach.py): before the skill,
`run_approach` simulates a second, smaller diagram (`build_approach_diagram`: the same
station, friction and impedance controller, an ApproachCommand instead of the DMP, the
watchdog and its gate) from rest `clearance` above the skill's start pose: descend with the
force feed-forward ramping in, touch down (or reach the start pose), settle. `hand_over`
then starts the skill's diagram where the approach ended: the plant's state (and the held
friction) copied over, the DMP started from the approach's end pose with the same goal, all
other systems fresh, at time 0. So the skill's clock, its 50 Hz grid, its logs (t[0] = 0 =
the skill's start), the sensor's fault schedule and the feedback model's memory all start at
the skill's start, exactly as without an approach; the approach reports in the metrics
(approach_*; a watchdog trip during it is carried into the skill's run with a negative time,
and the pass stays stopped). Disabled, the skill starts at rest at its start pose (tcp_ik of
the DMP's first pose), in contact.

With `scenario.safety.enabled` (the default) a ForceWatchdog (fed by the FtSensor's F_Tc_B
and sample_valid and the DMP's phase) and a SafeCommand gate sit between the DMP (and the
force feed-forward) and the controller: a pass that presses past safety.max_normal_force,
loses contact or loses its sensor is stopped and retracts along the normal. `safety_metrics`
adds the watchdog's events, the sensor's fault counts and the joint limit ratios to the
metrics (systems/watchdog.py, systems/ft_sensor.py, safety.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, DiscreteTimeDelay, LogVectorOutput

from drake_polish.dmp import CartesianDmp, ExpectedForce, Skill, fit_parameters
from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.basis import phase
from drake_polish.errors import InputError
from drake_polish.feedback import load_feedback
from drake_polish.fileio import write_npz, write_text
from drake_polish.scenario import Scenario
from drake_polish.sim import metrics as _metrics
from drake_polish.sim.approach import ApproachResult, cached_approach
from drake_polish.sim.demonstrator import PolishingPath, desired_force_profile
from drake_polish.sim.physics import (
    FRICTION_PERIOD,
    PhysicsHandles,
    add_ft_sensor,
    add_impedance_controller,
    add_polishing_physics,
    advance_with_progress,
    pressing_normal,
    sampled_log_rows,
    skill_start_pose,
    surface_normals,
    tcp_poses,
)
from drake_polish.sim.removal import removal_metrics, save_removal
from drake_polish.sim.safety import joint_limit_metrics
from drake_polish.sim.station import Station, perturbed_surface_pose, tcp_ik
from drake_polish.sim.systems.coupling import FeedbackCoupling
from drake_polish.sim.systems.dmp_system import CartesianDmpSystem
from drake_polish.sim.systems.force_control import NormalForcePI
from drake_polish.sim.systems.force_error import ForceError
from drake_polish.sim.systems.force_residual import ForceResidual
from drake_polish.sim.systems.impedance import CartesianImpedanceController
from drake_polish.sim.systems.pose_vector import PoseVector
from drake_polish.sim.systems.removal_map import RemovalMap
from drake_polish.sim.systems.watchdog import WatchdogCore

# What a log.npz holds (all at the skill/sensor rate, 50 Hz by default):
LOG_KEYS = {
    "t": "(n,) s",
    "p": "(n, 3) m, tcp position in base (measured)",
    "q": "(n, 4) [w, x, y, z], tcp orientation in base (measured)",
    "wrench": "(n, 6) [fx, fy, fz, tx, ty, tz] N, N m, the F/T sensor's F_Tc_B",
    "F_n": "(n,) N, normal contact force n_B . f",
    "F_expected": "(n, 6) the skill's expected wrench at the phase",
    "F_n_expected": "(n,) N, its normal component (the tracking reference)",
    "dF": "(n, 6) wrench - F_expected (the coupling reads row k at t_k)",
    "p_desired": "(n, 3) m, the skill's desired tcp position",
    "q_desired": "(n, 4) the skill's desired tcp orientation",
    "coupling": "(n, 3) the coupling term C the DMP's step at t_k uses (from dF[k - skill.coupling_delay_samples])",
    "phase": "(n, 2) [s, u]",
    "joint_positions": "(n, 6) rad",
    "joint_velocities": "(n, 6) rad/s",
    "tau": "(n, 6) N m, the controller's joint torques",
    "n_B": "(3,) the normal the force is measured along; (n, 3) on a curved part, the local one",
    "wrench_true": "(n, 6) the noiseless, fault-free F_Tc_B at the log instants (no sensor faults)",
    "F_n_true": "(n,) N, its normal component: what the safety limit is about",
}


# -- the closed polishing loop -------------------------------------------------------------
@dataclass
class PolishingHandles:
    """Named parts of a built polishing diagram (every system is also named in the diagram)."""

    physics: PhysicsHandles
    skill: object
    dmp: object  # CartesianDmpSystem
    force_error: object  # ForceError
    coupling: object  # FeedbackCoupling or the zero-coupling ConstantVectorSource
    controller: CartesianImpedanceController
    pose_vector: PoseVector
    loggers: dict  # name -> VectorLogSink, all at the sensor rate
    X_BT_start: RigidTransform
    q_start: np.ndarray
    n_B: np.ndarray
    meshcat: object = None
    visualizer: object = None
    force_pi: object = None  # simulate_force_pi's NormalForcePI
    safety: object = None  # watchdog.SafetyHandles (None with safety.enabled false)
    removal: object = None  # RemovalMap (scenario.removal.enabled, with loggers)

    @property
    def station(self) -> Station:
        return self.physics.station

    @property
    def plant(self):
        return self.physics.station.plant


def _resolve_feedback(feedback):
    """None, a NumpyFeedback model, or a checkpoint path (loaded with load_feedback)."""
    if feedback is None or feedback == "none":
        return None
    if isinstance(feedback, (str, bytes)) or hasattr(feedback, "__fspath__"):
        return load_feedback(feedback)
    return feedback


def build_polishing_diagram(
    scenario: Scenario,
    skill,
    feedback=None,
    *,
    meshcat=None,
    force_pi: bool = False,
    loggers: bool = True,
    friction_period: float = FRICTION_PERIOD,
    residual=None,
):
    """The closed loop of a skill in a scenario; returns (diagram, PolishingHandles).

    skill: a drake_polish.dmp.Skill (load_skill(dir)) with its expected force.
    feedback: None (zero coupling), a numpy feedback model (feedback.load_feedback(path)) or
    a checkpoint path; it fills the coupling slot as a FeedbackCoupling fed by the
    ForceError's dF and the skill's phase.
    meshcat: a pydrake Meshcat to visualise in (MeshcatVisualizer + ContactVisualizer).
    force_pi: the baseline instead of a coupling: the demonstrator's controller (no normal
    stiffness, direct force PI along the normal) tracking the skill's expected normal force
    on the skill's path.
    loggers: False leaves out the VectorLogSinks (a cleaner picture; nothing to collect).
    friction_period: see FRICTION_PERIOD.
    residual: None, or a force residual beside the coupling term (a feedback.ilc.PhaseProfile,
    N in base, of the skill's phase) added to the controller's force feed-forward by a
    ForceResidual ("force_residual"); not with force_pi, which commands the force itself.
    """
    if getattr(skill, "expected_force", None) is None:
        raise InputError("skill", "has no expected force profile (F_expected); refit it with `demonstrate`")
    if abs(scenario.sensor.rate_hz - scenario.skill.rate_hz) > 1e-9 * scenario.skill.rate_hz:
        raise InputError(
            "scenario",
            f"sensor.rate_hz ({scenario.sensor.rate_hz}) must equal skill.rate_hz "
            f"({scenario.skill.rate_hz}): the skill loop samples force and phase together",
            key="sensor.rate_hz",
        )
    if residual is not None and force_pi:
        raise InputError("residual", "the force PI commands the feed-forward itself; a residual is the skill's")
    model = _resolve_feedback(feedback)
    builder = DiagramBuilder()
    physics = add_polishing_physics(builder, scenario, friction_period)
    st = physics.station
    plant = st.plant
    # The normal the force is measured and pressed along: the plate's; on a curved part the
    # start pose's (the force PI then follows the skill's tool axis, collect_log the surface).
    n_B = pressing_normal(st, skill_start_pose(skill))
    curved = st.surface is not None
    period = 1.0 / scenario.skill.rate_hz

    dmp = builder.AddSystem(CartesianDmpSystem(skill.dmp, period=period))
    dmp.set_name("dmp")
    force_error = builder.AddSystem(ForceError(skill.expected_force, period=period))
    force_error.set_name("force_error")
    builder.Connect(physics.ft_sensor.GetOutputPort("F_Tc_B"), force_error.GetInputPort("F_measured"))
    builder.Connect(dmp.GetOutputPort("phase"), force_error.GetInputPort("phase"))
    if model is None or force_pi:
        coupling = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
        coupling.set_name("zero_coupling")
    else:
        limits = (
            {"max_norm": scenario.safety.max_coupling_norm, "max_rate": scenario.safety.max_coupling_rate}
            if scenario.safety.enabled
            else {}
        )
        coupling = builder.AddSystem(FeedbackCoupling(model, period=period, **limits))
        coupling.set_name("feedback_coupling")
        builder.Connect(force_error.GetOutputPort("dF"), coupling.GetInputPort("dF"))
        builder.Connect(dmp.GetOutputPort("phase"), coupling.GetInputPort("phase"))
    coupling_port = coupling.get_output_port(0)
    if scenario.skill.coupling_delay_samples > 0 and not isinstance(coupling, ConstantVectorSource):
        # The DMP's update at t_k reads the delay before the delay's own update of t_k, so
        # a buffer of n - 1 steps gives C_{k-n} (measured: tests/test_loop_timing.py).
        delay = builder.AddSystem(DiscreteTimeDelay(period, scenario.skill.coupling_delay_samples - 1, 3))
        delay.set_name("coupling_delay")
        builder.Connect(coupling_port, delay.get_input_port())
        coupling_port = delay.get_output_port()
    builder.Connect(coupling_port, dmp.GetInputPort("coupling"))

    pi = None
    if force_pi:
        d = scenario.demonstrator
        dmp_core = skill.dmp

        def F_d(t, n=n_B):
            s = phase(max(t, 0.0), dmp_core.tau, dmp_core.alpha_s)
            return float(np.asarray(skill.expected_force(s))[:3] @ n)

        pi = builder.AddSystem(
            NormalForcePI(n_B, F_d, d.force_kp, d.force_ki, d.force_rate_hz, follow_tool_axis=curved)
        )
        pi.set_name("force_pi")
        if curved:
            builder.Connect(dmp.GetOutputPort("X_BT_desired"), pi.GetInputPort("X_BT_desired"))
        fast = add_ft_sensor(builder, st, scenario, name="ft_sensor_fast", period=0.0)
        builder.Connect(fast.GetOutputPort("F_Tc_B"), pi.GetInputPort("F_Tc_B"))
    ff_port = None
    if pi is not None:
        ff_port = pi.GetOutputPort("F_Tc_B_feedforward")
    elif scenario.controller.force_feedforward:
        ff_port = force_error.GetOutputPort("F_expected")
    if residual is not None:
        ff_port = _add_force_residual(builder, residual, ff_port, dmp.GetOutputPort("phase"))
    ctrl, safety = add_impedance_controller(
        builder,
        scenario,
        physics,
        dmp,
        ff_port,
        force_pi=force_pi,
        skill=skill,
        phase_port=dmp.GetOutputPort("phase"),
        motion_port=dmp.GetOutputPort("motion"),
    )

    pose_vector = builder.AddSystem(PoseVector())
    pose_vector.set_name("desired_pose")
    builder.Connect(dmp.GetOutputPort("X_BT_desired"), pose_vector.GetInputPort("X"))

    log_period = 1.0 / scenario.sensor.rate_hz
    sources = {
        "wrench": physics.ft_sensor.GetOutputPort("F_Tc_B"),
        "state": plant.get_state_output_port(st.arm),
        "phase": dmp.GetOutputPort("phase"),
        "F_expected": force_error.GetOutputPort("F_expected"),
        "dF": force_error.GetOutputPort("dF"),
        "coupling": coupling_port,
        "desired_pose": pose_vector.GetOutputPort("pose"),
        "tau": ctrl.GetOutputPort("tau"),
    }
    if loggers:  # the noiseless, fault-free wrench: safety checks compare the true force to the limit
        sources["wrench_true"] = add_ft_sensor(builder, st, scenario, name="ft_sensor_true", period=0.0).GetOutputPort(
            "F_Tc_B"
        )
    sinks = {}
    for name, port in sources.items() if loggers else ():
        sinks[name] = LogVectorOutput(port, builder, log_period)
        sinks[name].set_name(f"log_{name}")
    removal = add_removal_map(builder, scenario, st) if loggers and scenario.removal.enabled else None

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, st.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1.0 / 30)
        )
        ContactVisualizer.AddToBuilder(
            builder, plant, meshcat, ContactVisualizerParams(publish_period=1.0 / 30, newtons_per_meter=200.0)
        )

    diagram = builder.Build()
    diagram.set_name("polishing_closed_loop")
    X0 = skill_start_pose(skill)
    try:
        q0 = tcp_ik(st, X0, st.q_home)
    except RuntimeError as err:
        raise InputError("skill", f"start pose out of the arm's reach ({err})") from None
    ctrl.set_q_posture(q0)
    return diagram, PolishingHandles(
        physics=physics,
        skill=skill,
        dmp=dmp,
        force_error=force_error,
        coupling=coupling,
        controller=ctrl,
        pose_vector=pose_vector,
        loggers=sinks,
        X_BT_start=X0,
        q_start=q0,
        n_B=n_B,
        meshcat=meshcat,
        visualizer=visualizer,
        force_pi=pi,
        safety=safety,
        removal=removal,
    )


def _add_force_residual(builder, residual, ff_port, phase_port):
    """The force feed-forward `ff_port` (None: zeros) with the residual added; its port."""
    res = builder.AddSystem(ForceResidual(residual.at))
    res.set_name("force_residual")
    if ff_port is None:
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
        zero.set_name("zero_feedforward")
        ff_port = zero.get_output_port(0)
    builder.Connect(ff_port, res.GetInputPort("F_expected"))
    builder.Connect(phase_port, res.GetInputPort("phase"))
    return res.GetOutputPort("F_Tc_B_feedforward")


def add_removal_map(builder, scenario: Scenario, station: Station) -> RemovalMap:
    """The Preston removal map (scenario.removal) on the plate, fed by the plant."""
    r = scenario.removal
    rate = r.rate_hz if r.rate_hz > 0 else 1.0 / scenario.plant_config.time_step
    removal = builder.AddSystem(
        RemovalMap(station, r.preston_coefficient, r.cell_size, rate, scenario.workpiece.size[:2])
    )
    removal.set_name("removal_map")
    plant = station.plant
    builder.Connect(plant.get_contact_results_output_port(), removal.GetInputPort("contact_results"))
    builder.Connect(plant.get_state_output_port(), removal.GetInputPort("state"))
    return removal


class RunLog(dict):
    """A log dict (LOG_KEYS) that also carries the run's removal record (`removal`, a
    sim.removal.RemovalRecord, or None); save_log writes it as removal.npz beside the log."""

    removal = None


def collect_log(handles: PolishingHandles, context, t_end: float) -> dict:
    """The loggers' records as the LOG_KEYS dict on t = 0, period, ..., t_end (FK of the
    logged joint positions). Row k is the tick of t_k: the sensor's sample of t_k,
    dF[k] = wrench[k] - F_expected[k], and the coupling C[k] the model computed from them
    in the same tick, which the DMP's step at t_k uses."""
    st = handles.station
    logs = {k: v.FindLog(context) for k, v in handles.loggers.items()}
    times = logs["wrench"].sample_times()
    n = sampled_log_rows(times, t_end)
    t = times[:n]
    data = {k: v.data().T[:n] for k, v in logs.items()}
    wrench = data["wrench"]
    nq = st.plant.num_positions(st.arm)
    qj = data["state"][:, :nq]
    p, q = tcp_poses(st, qj)
    n_B = handles.n_B if st.surface is None else surface_normals(st, p)
    desired = data["desired_pose"]
    q_des = quat.make_continuous(desired[:, 3:7])
    return {
        "t": t,
        "p": p,
        "q": q,
        "wrench": wrench,
        "F_n": _metrics.normal_force(wrench, n_B),
        "F_expected": data["F_expected"],
        "F_n_expected": _metrics.normal_force(data["F_expected"], n_B),
        "dF": data["dF"],
        "p_desired": desired[:, :3],
        "q_desired": q_des,
        "coupling": data["coupling"],
        "phase": data["phase"],
        "joint_positions": qj,
        "joint_velocities": data["state"][:, nq:],
        "tau": data["tau"],
        "n_B": np.asarray(n_B, float),
        **(
            {"wrench_true": data["wrench_true"], "F_n_true": _metrics.normal_force(data["wrench_true"], n_B)}
            if "wrench_true" in data
            else {}
        ),
    }


def sensor_reading_rows(F_n) -> np.ndarray:
    """(n,) bool: the rows that hold a sensor reading. Before its first reading (no approach:
    the plant has not stepped yet) the sensor outputs exactly zero, a value no reading takes."""
    return np.asarray(F_n) != 0.0


def polishing_metrics(log: dict) -> dict:
    """metrics.force_metrics of the logged normal force against F_expected's normal part,
    from the sensor's first reading on: t = 0 after an approach (its last reading, carried
    over by hand_over); t = one period without one (before the plant's first step there is
    no reading, and the sensor outputs exactly zero, a value no reading takes). On a curved
    part also tool_to_normal_max_deg: the tool's largest angle to the local normal in contact."""
    valid = sensor_reading_rows(log["F_n"])
    m = _metrics.force_metrics(log["t"][valid], log["F_n"][valid], log["F_n_expected"][valid])
    if np.ndim(log.get("n_B")) == 2:  # a curved part: how well the tool follows its normal in contact
        contact = valid & (log["F_n"] > _metrics.CONTACT_THRESHOLD_N)
        angle = _metrics.tool_to_normal_deg(log["q"][contact], log["n_B"][contact])
        m["tool_to_normal_max_deg"] = float(angle.max()) if angle.size else float("nan")
    return m


# Where the replay's camera opens, from the middle of the skill's path (m, in base = world):
# in front of the plate, on the arm's right and above, so that a 1200 x 800 view shows the
# wheel on the plate (the contact) in its middle, the plate, the tool and the arm's forearm
# and wrist (docs/replay.png).
REPLAY_CAMERA_OFFSET = (0.45, -0.60, 0.22)


def aim_replay_camera(meshcat, skill) -> None:
    """Points Meshcat's camera at the middle of the skill's path (the tool on the plate), from
    REPLAY_CAMERA_OFFSET; SetCameraPose's position and target are part of StaticHtml."""
    target = 0.5 * (np.asarray(skill.dmp.start_p, float) + np.asarray(skill.dmp.goal_p, float))
    meshcat.SetCameraPose(target + np.asarray(REPLAY_CAMERA_OFFSET), target)


def simulate_pass(
    scenario: Scenario,
    skill,
    feedback=None,
    duration: float | None = None,
    meshcat_html=None,
    progress: bool | None = None,
    force_pi: bool = False,
    label: str = "polishing",
    residual=None,
):
    """(log, metrics, approach) of simulate_polishing (force_pi: of simulate_force_pi): the approach (when scenario.approach.enabled, see
    run_approach) and then the skill's closed loop from where it ended, t = 0 at the skill's
    start; approach is the ApproachResult (None when disabled); residual: see
    build_polishing_diagram."""
    meshcat = None
    if meshcat_html is not None:
        meshcat = Meshcat()
        aim_replay_camera(meshcat, skill)
    T = float(skill.dmp.tau if duration is None else duration)
    if not (np.isfinite(T) and T > 0):
        raise InputError("--duration", f"must be > 0 (got {duration})")
    sim, h, approach = start_pass(scenario, skill, feedback, meshcat=meshcat, force_pi=force_pi, residual=residual)
    ctx = sim.get_mutable_context()
    if h.removal is not None:
        h.removal.set_end_time(h.removal.GetMyMutableContextFromRoot(ctx), T)
    sim.Initialize()
    if meshcat is not None:
        # Meshcat-level recording: the robot's poses and the contact-force arrows alike.
        meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=False)
    # Half a log period past T, so that the tick of T is logged whatever the rounding.
    wall, cpu = advance_with_progress(sim, T + 0.5 / scenario.sensor.rate_hz, progress, label=label)
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_text(meshcat_html, meshcat.StaticHtml())
    log = RunLog(collect_log(h, ctx, T))
    m = polishing_metrics(log)
    if h.removal is not None:
        log.removal = h.removal.record(h.removal.GetMyContextFromRoot(ctx))
        m.update(removal_metrics(log.removal))
    m.update(_metrics.timing_metrics(T, wall, cpu))
    m.update(safety_metrics(h, ctx, log))
    m.update(approach.metrics if approach is not None else {"approach_enabled": False})
    m["time_step"] = float(scenario.plant_config.time_step)
    m["resolution_hint"] = float(scenario.wheel.resolution_hint)
    return log, m, approach


def start_pass(scenario: Scenario, skill, feedback=None, meshcat=None, force_pi: bool = False, residual=None):
    """(Simulator, PolishingHandles, ApproachResult or None): the skill's closed loop at its
    start, not yet initialised: the arm at the skill's start pose, or, when
    scenario.approach.enabled, where the approach ended (hand_over)."""
    diagram, h = build_polishing_diagram(
        scenario, skill, feedback, meshcat=meshcat, force_pi=force_pi, residual=residual
    )
    approach = cached_approach(scenario, skill) if scenario.approach.enabled else None
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    h.station.plant.SetPositions(h.station.plant.GetMyMutableContextFromRoot(ctx), h.station.arm, h.q_start)
    if approach is not None:
        hand_over(approach, h, ctx)
    return sim, h, approach


def safety_metrics(handles: PolishingHandles, context, log: dict) -> dict:
    """The run's safety events and fault counts: the watchdog's (trip, its time and cause,
    contact losses), the F/T sensor's faults (per kind: samples, first and last time), the
    true normal force's maximum and the joint torque/speed limit ratios."""
    m = {}
    if handles.safety is not None:
        m.update(handles.safety.metrics(context))
    ft = handles.physics.ft_sensor
    m.update(ft.fault_metrics(ft.GetMyContextFromRoot(context)))
    coupling = handles.coupling
    if coupling.HasOutputPort("limit_count"):
        cc = coupling.GetMyContextFromRoot(context)
        size, rate = coupling.GetOutputPort("limit_count").Eval(cc)
        m["coupling_size_limited_updates"] = int(size)
        m["coupling_rate_limited_updates"] = int(rate)
        m["coupling_fault_updates"] = int(coupling.GetOutputPort("fault_count").Eval(cc)[0])
    if "F_n_true" in log:
        # From the first plant step on (at t = 0 the reaction forces are zero and the tared
        # sensor reads the tool's weight).
        F_true = log["F_n_true"][log["t"] > 1e-9]
        m["true_force_max_n"] = float(np.max(F_true)) if F_true.size else None
    # The arm's limits, the ones the controller saturates at (published UR16e values in
    # models/ur16e), from the controller's model: the plant itself unless a felt mount adds
    # its stages' joints and actuators (then the rigid-tool model, the arm only).
    limits_plant = handles.station.control_plant
    m.update(
        joint_limit_metrics(
            log["tau"],
            log["joint_velocities"],
            limits_plant.GetEffortUpperLimits(),
            limits_plant.GetVelocityUpperLimits(),
        )
    )
    return m


def simulate_polishing(
    scenario: Scenario,
    skill,
    feedback=None,
    duration: float | None = None,
    meshcat_html=None,
    progress: bool | None = None,
    residual=None,
) -> tuple[dict, dict]:
    """Runs the skill (with the feedback model's coupling, or none) in the scenario for
    `duration` s (default: the skill's tau), after the approach (scenario.approach; disabled:
    from the skill's start pose at rest). The log and its t = 0 start at the skill's start;
    the approach's events are the metrics' approach_* entries (run_approach).

    Returns (log, metrics): log as LOG_KEYS (numpy arrays at the sensor rate), metrics with
    force_rmse_n, force_rmse_first_half_n, force_rmse_second_half_n, force_max_n,
    force_max_error_n, force_mean_error_n, contact_lost_s, real_time_factor, sim_s, wall_s
    (the force is the normal contact force against F_expected's normal component).
    meshcat_html: also write a self-contained Meshcat replay of the run to that file.
    residual: a force residual beside the coupling (see build_polishing_diagram).
    """
    return simulate_pass(scenario, skill, feedback, duration, meshcat_html, progress, residual=residual)[:2]


def simulate_force_pi(
    scenario: Scenario, skill, duration: float | None = None, meshcat_html=None, progress: bool | None = None
) -> tuple[dict, dict]:
    """The baseline: the skill's path under the demonstrator's direct force PI tracking the
    skill's expected normal force (no learned coupling). Same log and metrics as
    simulate_polishing."""
    return simulate_pass(scenario, skill, None, duration, meshcat_html, progress, force_pi=True, label="force PI")[:2]


# -- the hand-over from the approach (approach.py) to the skill ------------------------------
def hand_over(approach: ApproachResult, handles: PolishingHandles, context) -> None:
    """Starts the skill's loop (root `context` of build_polishing_diagram, time 0, not yet
    initialised) where the approach ended: the plant's state, the spindle's angle (the runout's
    phase), the held friction, the sensor filter's state and the F/T sensor's reading carried over, the DMP started from the
    approach's end pose (same goal), every other system fresh (force error, coupling memory,
    force PI, the sensor's noise and fault schedule: their clocks start at the skill's start). A watchdog trip during the approach is carried over (its
    times moved onto the skill's clock, so they are negative) with the gate's latched pose:
    the pass stays stopped."""
    a = approach.handles
    # The plant: its discrete state (q, v) only. Its abstract state holds the sampled contact
    # results, whose GeometryIds belong to the approach's SceneGraph (ids are unique per
    # SceneGraph; a ContactVisualizer fails on them). Fresh, they are empty until the skill's
    # first plant step: the friction hold carried over keeps acting until its first sample
    # (FRICTION_PERIOD), and the sensor's sample of t = 0 is the approach's last reading of
    # the same plant state (its reaction forces are those of the step that ended there).
    handles.plant.GetMyMutableContextFromRoot(context).SetDiscreteState(
        a.plant.GetMyContextFromRoot(approach.context).get_discrete_state_vector().value()
    )
    ft_a, ft = a.physics.ft_sensor, handles.physics.ft_sensor
    reading = ft_a.signal(ft_a.GetMyContextFromRoot(approach.context))
    if reading is not None:
        ft.carry_sample(ft.GetMyMutableContextFromRoot(context), reading)
    pairs = []
    if a.physics.station.mount_set_point is not None and handles.station.mount_set_point is not None:
        # The spindle's angle (the runout's phase): the wheel keeps turning through the hand-over.
        pairs.append((a.physics.station.mount_set_point, handles.station.mount_set_point))
    if a.physics.command_delay is not None and handles.physics.command_delay is not None:
        pairs.append((a.physics.command_delay, handles.physics.command_delay))
    if a.physics.friction_hold is not None and handles.physics.friction_hold is not None:
        pairs.append((a.physics.friction_hold, handles.physics.friction_hold))
    if a.physics.sensor_filter is not None and handles.physics.sensor_filter is not None:
        # Its state at t_end has taken the reaction of the step that ended there; the new
        # diagram's first update takes its own first step's (the plant steps first): a copy.
        pairs.append((a.physics.sensor_filter.system, handles.physics.sensor_filter.system))
    if approach.tripped and handles.safety is not None:
        pairs.append((a.safety.command, handles.safety.command))
    for src, dst in pairs:
        dst.GetMyMutableContextFromRoot(context).SetStateAndParametersFrom(src.GetMyContextFromRoot(approach.context))
    if approach.tripped and handles.safety is not None:
        wa, wb = a.safety.watchdog, handles.safety.watchdog
        x = WatchdogCore.shift_time(wa.state(wa.GetMyContextFromRoot(approach.context)), -approach.t_end)
        wb.set_state(wb.GetMyMutableContextFromRoot(context), x)
    X = approach.X_BT_end
    handles.dmp.set_start(
        handles.dmp.GetMyMutableContextFromRoot(context), X.translation(), X.rotation().ToQuaternion().wxyz()
    )


def save_log(path, log: dict) -> None:
    """Writes a log dict as an npz (atomically; equal logs give equal bytes), and a RunLog's
    removal record as removal.npz in the same directory (sim/removal.py REMOVAL_KEYS)."""
    write_npz(path, {k: np.asarray(v) for k, v in log.items()})
    if getattr(log, "removal", None) is not None:
        save_removal(Path(path).with_name("removal.npz"), log.removal)


def load_log(path) -> dict:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def drawing_skill(scenario: Scenario):
    """A skill fitted to the demonstrator's path (kinematics only, constant expected force):
    enough to build and draw the diagram without simulating a demonstration."""
    X_BS, _ = perturbed_surface_pose(scenario)
    d = scenario.demonstrator
    path = PolishingPath(d, X_BS)
    t = np.arange(int(round(d.duration * scenario.skill.rate_hz)) + 1) / scenario.skill.rate_hz
    p, _, _ = path.sample(t)
    R_BT = X_BS.rotation() @ RotationMatrix.MakeXRotation(np.pi)
    q = np.tile(R_BT.ToQuaternion().wxyz(), (t.size, 1))
    dmp = CartesianDmp.fit(t, p, q, **fit_parameters(scenario.skill))
    wrench = np.zeros((t.size, 6))
    wrench[:, :3] = np.outer(desired_force_profile(d)(t), X_BS.rotation().col(2))
    return Skill(dmp=dmp, expected_force=ExpectedForce.for_skill(dmp, t, wrench), meta={"drawing": True})
