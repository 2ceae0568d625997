"""The felt wheel's mount on the spindle (issue 19), off by default (scenario.felt,
scenario.runout): a viscoelastic felt and the wheel's runout, both as the mount's prismatic
stages between the spindle's hub and the felt. With both off the wheel stays welded to the
spindle and nothing here is added to a diagram. The station (sim/station.py) builds the
stages (mount_parameters, add_felt_mount) and feeds their set point
(connect_mount_set_point); closed_loop.hand_over carries the spindle's angle.

Felt: the hydroelastic felt (its instantaneous stiffness) in series with one or two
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
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    PrismaticJoint,
    SpatialInertia,
)
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

FELT_MASS = 0.010  # kg, the felt body's mass in tool.sdf (what a runout-only stage is damped on)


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
    time, so a skill loop started where its approach ended carries it (closed_loop.hand_over:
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
