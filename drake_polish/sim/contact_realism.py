"""The contact realism options (issue 19): a viscoelastic felt mount, the wheel's runout, the
F/T sensor's low-pass filter and quantisation, and the loop's command latency. Every option
is off by default (scenario.felt, scenario.runout, scenario.sensor.filter_*, resolution,
scenario.controller.command_delay_cycles), and then nothing here is added to a diagram.

Felt mount: the hydroelastic felt (its instantaneous stiffness) in series with one or two
Kelvin-Voigt stages, each a prismatic joint along the wheel's radial axis (wheel z, towards
the tcp) whose actuator carries implicit PD gains (stiffness k_i, damping c_i; SAP-based
approximations, `lagged` included, treat them implicitly): hub (spindle) -> stage 1 ->
intermediate body -> stage 2 -> felt. The stiffnesses and dampings are derived from the
configured modulus ratio, relaxation times and shares at the calibration point (depth
delta0, force F_cal of the ideal felt), with the contact law F = E c delta^1.5:

- long term, the force at delta0 stays F_cal: the felt's modulus becomes r E0 and the mount's
  total compliance C = (delta0 - delta_c) / F_cal with delta_c = delta0 r^(-2/3), so a step
  indentation to delta0 gives F(0+) / F(long) = r;
- the first stage relaxes share w1 of F(0+) - F(long) with the second locked: F_mid =
  F0 - w1 (F0 - F_cal), delta_mid = delta0 (F_mid / F0)^(2/3), 1/k1 = (delta0 - delta_mid) /
  F_mid, 1/k2 = C - 1/k1;
- relaxation times tau_i = c_i / (k_i + k_env,i) (at constant indentation; not retardation times): k_env,1 the contact's tangent stiffness
  1.5 F / delta at the end of the fast phase, k_env,2 the contact in series with stage 1 at
  the long-term point.

Runout: the eccentricity e rotating at the spindle frequency moves stage 1's set point,
q1_d = e cos(theta), theta the spindle's angle (2 pi f t + phi from the first diagram on), v1_d
its derivative, from a C++ LinearSystem with the angle as state (spindle_runout) into the
plant's desired-state input of the tool (with the PD law k (q_d - q) + c (v_d - v), that is exactly a
rigid offset of the felt by q_d plus the Kelvin-Voigt deformation). With the felt mount off,
one stiff stage (runout.mount_stiffness, critically damped on the felt's mass) carries it
and the felt modulus is raised so that the long-term press is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RealDiscreteLyapunovEquation
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    PrismaticJoint,
    SpatialInertia,
)
from pydrake.systems.primitives import (
    ConstantVectorSource,
    DiscreteTimeDelay,
    LinearSystem,
)

# The ideal felt's press at its calibration depth (models/tool/README.md, `press --depth 0.00125`).
FELT_MASS = 0.010  # kg, tool.sdf


@dataclass
class MountParameters:
    """The felt mount's stages (hub side first) and what they predict."""

    stiffness: list  # N/m per stage
    damping: list  # N s/m per stage
    modulus: float  # Pa, the felt's hydroelastic modulus (instantaneous)
    modulus_ratio: float  # predicted F(0+) / F(long) of a step to calibration_depth
    time_constants: list  # s per stage, predicted relaxation times (at constant indentation)
    shares: list  # of F(0+) - F(long), per stage
    calibration_depth: float
    calibration_force: float
    contact_stiffness: float  # N/m, the felt's tangent stiffness at the long-term point
    stage_mass: float = 0.002
    runout: float = 0.0  # m, eccentricity (0: none)
    runout_phase: float = 0.0
    spindle_hz: float = 0.0
    joints: list = field(default_factory=list)
    reflected_inertia: list = field(default_factory=list)  # kg per stage (near_rigid_mass)

    @property
    def long_term_force(self) -> float:
        return self.calibration_force


def mount_parameters(scenario) -> MountParameters | None:
    """The mount for this scenario (None when neither the felt dynamics nor the runout is on)."""
    felt, runout, w = scenario.felt, scenario.runout, scenario.wheel
    if not (felt.enabled or runout.enabled):
        return None
    E0 = w.hydroelastic_modulus * scenario.perturbation.modulus_scale
    d0, F = felt.calibration_depth, felt.calibration_force
    if felt.enabled:
        r = felt.modulus_ratio
        taus = list(felt.relaxation_times)
        shares = list(felt.relaxation_shares)
        dc = d0 * r ** (-2.0 / 3.0)
        C = (d0 - dc) / F
        F0 = r * F
        if len(taus) == 1:
            compliances = [C]
            k_env = [1.5 * F / dc]
        else:
            F_mid = F0 - shares[0] * (F0 - F)
            d_mid = d0 * (F_mid / F0) ** (2.0 / 3.0)
            C1 = (d0 - d_mid) / F_mid
            compliances = [C1, C - C1]
            k1 = 1.0 / C1
            kc_inf = 1.5 * F / dc
            k_env = [1.5 * F_mid / d_mid, kc_inf * k1 / (kc_inf + k1)]
        k = [1.0 / c for c in compliances]
        c = [tau * (ki + ke) for tau, ki, ke in zip(taus, k, k_env)]
        E = r * E0
        kc = 1.5 * F / dc
    else:  # runout only: one stiff stage, critically damped on the felt
        km = runout.mount_stiffness
        dc = d0 - F / km
        r = (d0 / dc) ** 1.5
        E = r * E0
        k = [km]
        c = [2.0 * math.sqrt(km * FELT_MASS)]
        kc = 1.5 * F / dc
        taus = [c[0] / (km + kc)]
        shares = [1.0]
    return MountParameters(
        stiffness=k,
        damping=c,
        modulus=E,
        modulus_ratio=r,
        time_constants=taus,
        shares=shares,
        calibration_depth=d0,
        calibration_force=F,
        contact_stiffness=kc,
        stage_mass=felt.stage_mass,
        runout=runout.eccentricity if runout.enabled else 0.0,
        runout_phase=runout.phase,
        spindle_hz=w.spindle_rpm / 60.0,
    )


# SAP's PD-controller constraint clamps its gains in the "near-rigid regime" (Drake's
# sap_pd_controller_constraint.cc, beta = 0.1 hard-coded, not the plant's
# sap_near_rigid_threshold): when its regularisation 1 / (dt (dt Kp + Kd)) falls below
# beta^2 / (4 pi^2) w, w the Delassus estimate of the joint's dof (~1 / its generalized mass
# M_ii), both gains are scaled down to dt (dt Kp + Kd) = 4 pi^2 / (beta^2 w). At 1 ms and the
# 10 g felt that caps Kd at ~4e4 N s/m, so the slow stage's 1e6 N s/m acted as ~4e4 (and its
# stiffness scaled by the same factor, ~2.7e3 N/m). The cure: a reflected inertia on the
# stage's actuator (JointActuator rotor inertia, gear ratio 1: a generalized mass on the
# stage's relative coordinate only, kg) so that M_ii exceeds NEAR_RIGID_MARGIN times the
# threshold; its inertial time m / c (~5e-7 s on the slow stage) is far below any time scale
# of the contact.
SAP_NEAR_RIGID_BETA = 0.1
NEAR_RIGID_MARGIN = 2.0


def near_rigid_mass(stiffness: float, damping: float, dt: float) -> float:
    """The generalized mass (kg) below which SAP clamps a PD actuator with these gains."""
    return SAP_NEAR_RIGID_BETA**2 / (4.0 * math.pi**2) * dt * (dt * stiffness + damping)


def add_felt_mount(plant, tool, wheel_body, mount: MountParameters):
    """Replaces the spindle-to-wheel weld by the mount's prismatic stages (before Finalize).
    Returns the hub-fixed frame at the wheel's nominal pose (where the felt's centre sits when
    the mount is undeformed)."""
    weld = plant.GetJointByName("spindle_to_wheel", tool)
    hub = weld.parent_body()
    X_HW = weld.frame_on_parent().GetFixedPoseInBodyFrame() @ weld.frame_on_child().GetFixedPoseInBodyFrame().inverse()
    plant.RemoveJoint(weld)
    wheel_nominal = plant.AddFrame(FixedOffsetFrame("wheel_nominal", hub.body_frame(), X_HW))
    parent = wheel_nominal
    n = len(mount.stiffness)
    for i in range(n):
        if i < n - 1:
            child = plant.AddRigidBody(
                f"felt_stage_{i + 1}", tool, SpatialInertia.SolidSphereWithMass(mount.stage_mass, 0.005)
            )
            child_frame = child.body_frame()
        else:
            child_frame = wheel_body.body_frame()
        joint = plant.AddJoint(PrismaticJoint(f"felt_mount_{i + 1}", parent, child_frame, [0.0, 0.0, 1.0]))
        actuator = plant.AddJointActuator(f"felt_mount_{i + 1}", joint)
        actuator.set_controller_gains(PdControllerGains(p=mount.stiffness[i], d=mount.damping[i]))
        outboard = (n - 1 - i) * mount.stage_mass + wheel_body.default_mass()
        reflected = max(
            0.0, NEAR_RIGID_MARGIN * near_rigid_mass(mount.stiffness[i], mount.damping[i], plant.time_step()) - outboard
        )
        if reflected > 0:  # the stage's generalized mass, so that SAP keeps the gains as given
            actuator.set_default_rotor_inertia(reflected)
            actuator.set_default_gear_ratio(1.0)
        mount.reflected_inertia.append(reflected)
        mount.joints.append(joint)
        parent = child_frame
    return wheel_nominal


def spindle_runout(mount: MountParameters, dt: float) -> LinearSystem:
    """The runout's set point for the mount's stages, [q_d; v_d] (2 n), from the spindle's
    angle theta as its state: x = [cos theta, sin theta], rotated by omega dt at each plant
    step dt (a Drake C++ discrete LinearSystem; the rotation is exact, so the angle does not
    drift), q1_d = e cos theta, v1_d = -e omega sin theta, the other stages' zero. The state
    starts at theta = runout_phase; the spindle's angle is state, not a function of diagram
    time, so a skill loop started where its approach ended carries it (diagram.hand_over:
    the wheel keeps turning, its set point and rate continuous). At t_k the plant steps on
    theta(t_k), the update then advances it to theta(t_k + dt): e cos(omega t_k + phi)
    exactly, as a Sine of time would give."""
    n = len(mount.stiffness)
    omega = 2.0 * math.pi * mount.spindle_hz
    c, s = math.cos(omega * dt), math.sin(omega * dt)
    C = np.zeros((2 * n, 2))
    C[0, 0], C[n, 1] = mount.runout, -mount.runout * omega
    system = LinearSystem(np.array([[c, -s], [s, c]]), np.zeros((2, 0)), C, np.zeros((2 * n, 0)), dt)
    system.configure_default_state([math.cos(mount.runout_phase), math.sin(mount.runout_phase)])
    return system


def connect_mount_set_point(builder, plant, tool, mount: MountParameters):
    """The tool's desired state [q_d; v_d] for the mount's PD stages: zero, or with runout
    stage 1's set point from the spindle's angle (spindle_runout). The tool's actuation input
    is fed zero. Returns the source system (named "runout" with runout)."""
    n = len(mount.stiffness)
    if mount.runout > 0:
        source = builder.AddNamedSystem("runout", spindle_runout(mount, plant.time_step()))
    else:
        source = builder.AddNamedSystem("felt_mount_set_point", ConstantVectorSource(np.zeros(2 * n)))
    builder.Connect(source.get_output_port(0), plant.get_desired_state_input_port(tool))
    zero = builder.AddNamedSystem("felt_mount_actuation", ConstantVectorSource(np.zeros(n)))
    builder.Connect(zero.get_output_port(0), plant.get_actuation_input_port(tool))
    return source


# -- the F/T sensor's low-pass filter ----------------------------------------------------------


def butterworth(order: int, cutoff_hz: float, dt: float):
    """A discrete Butterworth low-pass (bilinear transform, pre-warped cut-off, unit DC gain)
    as a SISO state space (A, B, C, D) in controllable canonical form."""
    wc = 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)
    k = np.arange(order)
    p = wc * np.exp(1j * math.pi * (2 * k + order + 1) / (2 * order))
    z_poles = (1 + p * dt / 2) / (1 - p * dt / 2)
    a = np.real(np.poly(z_poles))  # denominator, a[0] = 1
    b = np.real(np.poly(-np.ones(order)))
    b = b * (a.sum() / b.sum())  # unit DC gain
    n = order
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (b[1:] - b[0] * a[1:]).reshape(1, n)
    D = np.array([[b[0]]])
    return A, B, C, D


def lowpass(u, order: int, cutoff_hz: float, dt: float, at_rest: bool = True) -> np.ndarray:
    """The samples u (n, ...) one per step dt through butterworth(order, cutoff_hz, dt), each
    column alone; at_rest: the filter starts at the steady state of u[0] (else at zero)."""
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    u = np.asarray(u, float)
    flat = u.reshape(u.shape[0], -1)
    x = np.linalg.solve(np.eye(A.shape[0]) - A, B) @ flat[:1] if at_rest else np.zeros((A.shape[0], flat.shape[1]))
    y = np.empty_like(flat)
    for k, uk in enumerate(flat):
        y[k] = (C @ x)[0] + D[0, 0] * uk
        x = A @ x + B @ uk[None, :]
    return y.reshape(u.shape)


def mimo_filter(order: int, cutoff_hz: float, dt: float, channels: int):
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    I = np.eye(channels)
    return np.kron(I, A), np.kron(I, B), np.kron(I, C), np.kron(I, D)


def reaction_filter(sensor, dt: float):
    """(A, B, C, D) of the sensor's low-pass on the F/T weld's reaction (6 channels, each
    butterworth(sensor.filter_order, sensor.filter_cutoff_hz, dt))."""
    return mimo_filter(sensor.filter_order, sensor.filter_cutoff_hz, dt, 6)


@dataclass
class SensorFilter:
    """The sensor's plant-rate low-pass: WeldReaction (the F/T weld's reaction as a vector) into
    a discrete LinearSystem (reaction_filter) that outputs its state, which the FtSensor turns
    into the filtered reaction at each sample (FtSensor.filtered_reaction)."""

    system: object  # the LinearSystem
    reaction: object  # the WeldReaction feeding it


class NoiseFilter:
    """The sensor's noise as its filtered output carries it: white noise per plant step dt
    through the sensor's filter, sampled every N = period / dt steps, scaled so that the
    samples' standard deviation is sigma per channel whatever dt is (sigma is what the
    sensor's output shows, the value a data sheet or a rig's log gives; the filter only
    colours it). Generated exactly (in distribution) at the sample rate: with the unit-noise
    filter state x at a sample and that step's white value u0, the sample is
    (sigma / g) (C x + D u0) and the state N steps later A^N x + A^(N-1) B u0 + w,
    w ~ N(0, sum_{i=1}^{N-1} A^(N-1-i) B B^T (.)^T); g = sqrt(C P C^T + D^2) is the filter's
    stationary output std for unit white input (P = A P A^T + B B^T; the impulse response's
    energy, sqrt(sum h_i^2)).
    Channels independent; the initial state stationary."""

    def __init__(self, order: int, cutoff_hz: float, dt: float, period: float, sigma):
        A, B, C, D = butterworth(order, cutoff_hz, dt)
        N = int(round(period / dt))
        self.n = A.shape[0]
        self.C, self.D = C[0], float(D[0, 0])
        self.AN = np.linalg.matrix_power(A, N)
        self.G = (np.linalg.matrix_power(A, N - 1) @ B)[:, 0]
        # The noise the state gathers over the N - 1 steps after a sample, and the stationary
        # covariance P = A P A^T + B B^T (Drake's solver takes A^T X A - X + Q = 0).
        Q = sum(v @ v.T for v in (np.linalg.matrix_power(A, N - 1 - i) @ B for i in range(1, N)))
        P = RealDiscreteLyapunovEquation(A.T, B @ B.T)
        self.gain = math.sqrt(float(self.C @ P @ self.C) + self.D**2)
        self.sigma = np.asarray(sigma, float) / self.gain  # per plant step, before the filter
        self.LQ = np.linalg.cholesky(Q + 1e-15 * np.eye(self.n))
        self.LP = np.linalg.cholesky(P + 1e-15 * np.eye(self.n))

    def initial_state(self, rng) -> np.ndarray:
        return (self.LP @ rng.standard_normal((self.n, 6))).T.reshape(-1)  # (6 n,) unit-sigma states

    def step(self, x: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
        """(noise sample (6,), next state (6 n,)) from the state (6 n,)."""
        X = x.reshape(6, self.n)
        u0 = rng.standard_normal(6)
        y = self.sigma * (X @ self.C + self.D * u0)
        X_next = X @ self.AN.T + np.outer(u0, self.G) + (self.LQ @ rng.standard_normal((self.n, 6))).T
        return y, X_next.reshape(-1)


# -- the command latency ----------------------------------------------------------------------


def connect_torque(builder, scenario, torque_port, actuation_port):
    """The controller's torque into the arm, controller.command_delay_cycles = n control cycles
    late when n > 0. Measured with the plant (tests/sim/test_contact_realism.py): the impedance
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
