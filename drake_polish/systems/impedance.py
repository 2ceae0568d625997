"""Cartesian impedance control of the tcp at the UR16e's 500 Hz control rate.

The law (explicit, evaluated once per control period and held):

    F = [ R (K_r o e_r,T + D_r o (w_d - w)_T) ;  K_t o e_p + D_t o (v_d - v) ]   (Drake [tau; f])
    tau = J^T (F - F_ff) + g(q) + M qdd_d + N (K_n (q_n - q) - D_n v) + tau_vlim

with e_p = p_d - p (base frame), e_r the rotation vector of R_d R^T (base frame; the hot path
takes it from Drake's AngleAxis, equal to 2 log(q_d conj(q)) of drake_polish.dmp.quaternion
which `orientation_error` uses), translational gains per base axis,
rotational gains per tcp axis (the wheel's spin axis is tcp x = wrist 3's axis, the
weakest one), F_ff the expected contact wrench (the environment's wrench on the tool, the
same convention as the F/T sensor's `F_Tc_B`, so the controller pushes with -F_ff),
qdd_d the joint acceleration that realises A_BT_desired (only when that port is connected),
N = I - J^T J^{+T} the null-space projector of the task (zero for the 6-D task of the
6-joint UR16e away from singularities; it acts when the damped pseudo-inverse gives way near
one), and tau_vlim a viscous barrier that holds each joint below its published speed limit.
The result is saturated at the published effort limits.

Stability of the explicit law at 2 ms: the reflected rotor inertia in models/ur16e (0.1 kg m^2
per joint) brings the largest eigenvalue of J M^-1 J^T from ~670 to ~10 in the polishing
pose, so D * lambda_max * dt ~ 0.3 for the translational D = 150 N s/m (explicit damping is
stable below 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_polish.dmp import quaternion as quat


@dataclass
class ImpedanceGains:
    """Per-axis gains: translational along base axes, rotational about tcp axes."""

    K_t: np.ndarray  # (3,) N/m
    D_t: np.ndarray  # (3,) N s/m
    K_r: np.ndarray  # (3,) N m/rad
    D_r: np.ndarray  # (3,) N m s/rad
    K_n: float = 0.0  # null-space posture stiffness, N m/rad
    D_n: float = 0.0  # null-space posture damping, N m s/rad

    @classmethod
    def from_config(cls, config) -> "ImpedanceGains":
        return cls(np.asarray(config.translational_stiffness, float),
                   np.asarray(config.translational_damping, float),
                   np.asarray(config.rotational_stiffness, float),
                   np.asarray(config.rotational_damping, float),
                   float(config.nullspace_stiffness), float(config.nullspace_damping))


def impedance_wrench(gains: ImpedanceGains, p, R, V, p_d, R_d, V_d, e_r=None, R_BG=None) -> np.ndarray:
    """The impedance wrench F_B = [tau; f] (Drake order) the arm applies at the tcp.

    p, p_d (3,) m in base; R, R_d (3, 3) R_BT; V, V_d (6,) [w; v] in base.
    e_r (3,): the orientation error R_d R^T as a rotation vector in base (computed from R, R_d
    when not given). R_BG (3, 3): the frame whose axes the translational gains act along
    (base when None).
    """
    if e_r is None:
        e_r = orientation_error(R_d, R)  # R_d is only needed here
    RT = R.T
    e_r_T = RT @ e_r
    de_r_T = RT @ (V_d[:3] - V[:3])
    m_T = gains.K_r * e_r_T + gains.D_r * de_r_T
    F = np.empty(6)
    F[:3] = R @ m_T
    if R_BG is None:
        F[3:] = gains.K_t * (p_d - p) + gains.D_t * (V_d[3:] - V[3:])
    else:
        F[3:] = R_BG @ (gains.K_t * (R_BG.T @ (p_d - p)) + gains.D_t * (R_BG.T @ (V_d[3:] - V[3:])))
    return F


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """e = 2 log(q_d * conj(q)): the rotation vector (base frame) taking R to R_d."""
    q = RotationMatrix(R).ToQuaternion().wxyz()
    q_d = RotationMatrix(R_d).ToQuaternion().wxyz()
    return quaternion_error(q_d, q)


def quaternion_error(q_d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """2 log(q_d * conj(q)) (shortest rotation), the rotation vector from q to q_d in base."""
    return quat.rotation_vector(quat.product(q_d, quat.conjugate(q)))


def nullspace_projector(J: np.ndarray, damping: float = 1e-3) -> np.ndarray:
    """N = I - J^T (J^+)^T with a damped least-squares pseudo-inverse J^+.

    For a square, well-conditioned J (6-D task, 6 joints) N is ~0; near a singularity the
    damped inverse lets the posture term act in the lost directions.
    """
    n = J.shape[1]
    JJt = J @ J.T
    J_pinv = J.T @ np.linalg.inv(JJt + damping ** 2 * np.eye(JJt.shape[0]))
    return np.eye(n) - J.T @ J_pinv.T


def speed_limit_torque(v: np.ndarray, v_max: np.ndarray, gain: np.ndarray, margin: float = 0.8) -> np.ndarray:
    """Viscous barrier: -gain * (|v| - margin*v_max) sign(v) for joints above margin*v_max."""
    excess = np.abs(v) - margin * v_max
    return np.where(excess > 0.0, -gain * excess * np.sign(v), 0.0)


class CartesianImpedanceController(LeafSystem):
    """Cartesian impedance controller of a plant frame (the tcp), 500 Hz discrete.

    .. pydrake_system::

        name: CartesianImpedanceController
        input_ports:
        - X_BT_desired
        - V_BT_desired
        - A_BT_desired (optional)
        - F_Tc_B_feedforward (optional)
        - estimated_state
        output_ports:
        - tau

    - ``X_BT_desired``: AbstractValue[RigidTransform], the desired tcp pose in base.
    - ``V_BT_desired``: (6,) [w; v] desired tcp spatial velocity in base (rad/s, m/s).
    - ``A_BT_desired``: (6,) [alpha; a] desired tcp spatial acceleration (rad/s^2, m/s^2);
      when unconnected no acceleration feedforward is applied.
    - ``F_Tc_B_feedforward``: (6,) [f; tau] the contact wrench the environment is expected to
      exert on the tool at the tcp, in base (N, N m; the F/T sensor's convention: pressing
      down gives fz > 0). The controller adds -J^T of its force part (and of its torque part
      with feedforward_torque=True), so it reaches the expected force without a
      steady-state spring deflection. Unconnected: zero.
    - ``estimated_state``: (nq + nv,) the plant state (the arm is the only free model).
    - ``tau``: (nv,) N m joint torques for the plant's actuation input, recomputed every
      period (and at initialisation) and held in between.

    `torque_hook(tau, context) -> tau`, if given, is applied before saturation: the place
    for a later safety layer (force watchdog, issue #9) to scale or replace the command.
    """

    def __init__(self, plant, frame_T, config, frame_B=None, model_instance=None, q_posture=None,
                 velocity_limits=None, effort_limits=None, R_BG=None, feedforward_torque=False,
                 torque_hook=None):
        super().__init__()
        self._plant = plant
        self._frame_T = frame_T
        self._frame_B = plant.world_frame() if frame_B is None else frame_B
        self._ctx = plant.CreateDefaultContext()  # owned: kinematics without the diagram's context
        self._gains = ImpedanceGains.from_config(config)
        # Translational gains act along the axes of frame G (base unless given: the
        # demonstrator releases the plate normal, so its gains live in the plate frame).
        self._R_BG = None if R_BG is None else np.asarray(R_BG, float).reshape(3, 3)
        self._ff_torque = bool(feedforward_torque)
        # The controlled model's state (the plant's whole state when model_instance is None).
        self._instance = model_instance
        if model_instance is None:
            nq, nv = plant.num_positions(), plant.num_velocities()
        else:
            nq, nv = plant.num_positions(model_instance), plant.num_velocities(model_instance)
        if nv != plant.num_velocities():
            raise ValueError("CartesianImpedanceController: the controlled model must hold all of "
                             "the plant's velocities (the arm is the only free model)")
        self._nq, self._nv = nq, nv
        self._q_posture = (np.asarray(q_posture, float) if q_posture is not None
                           else plant.GetPositions(self._ctx).copy())
        self._v_max = (np.asarray(velocity_limits, float) if velocity_limits is not None
                       else np.asarray(plant.GetVelocityUpperLimits(), float))
        self._tau_max = (np.asarray(effort_limits, float) if effort_limits is not None
                         else np.asarray(plant.GetEffortUpperLimits(), float))
        if not np.all(np.isfinite(self._v_max)) or not np.all(np.isfinite(self._tau_max)):
            raise ValueError("CartesianImpedanceController needs finite velocity and effort limits")
        # Speed barrier: strong enough to stop a joint (tau_max per 10 % of v_max).
        self._v_gain = self._tau_max / (0.1 * self._v_max)
        self._torque_hook = torque_hook
        self.period = 1.0 / float(config.rate_hz)

        self._X_port = self.DeclareAbstractInputPort(
            "X_BT_desired", AbstractValue.Make(RigidTransform())).get_index()
        self._V_port = self.DeclareVectorInputPort("V_BT_desired", 6).get_index()
        self._A_port = self.DeclareVectorInputPort("A_BT_desired", 6).get_index()
        self._F_port = self.DeclareVectorInputPort("F_Tc_B_feedforward", 6).get_index()
        self._x_port = self.DeclareVectorInputPort("estimated_state", nq + nv).get_index()
        self._X_in, self._V_in, self._A_in, self._F_in, self._x_in = (
            self.get_input_port(i) for i in (self._X_port, self._V_port, self._A_port, self._F_port, self._x_port))
        self._use_A = bool(getattr(config, "acceleration_feedforward", True))
        self._tau_state = self.DeclareDiscreteState(nv)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update_tau)
        self.DeclareInitializationDiscreteUpdateEvent(self._update_tau)
        self.DeclareStateOutputPort("tau", self._tau_state)
        self._zero3 = np.zeros(3)
        self._eye_n = np.eye(nv)
        self._pinv_damping2 = 1e-6 * np.eye(6)  # (1e-3)^2: damped least squares
        self._v_margin = 0.8 * self._v_max

    # -- the law ------------------------------------------------------------------------
    def compute_torque(self, x, X_BT_d: RigidTransform, V_d, A_d=None, F_ff=None) -> np.ndarray:
        """tau for plant state x; the pure computation behind the discrete update."""
        plant, ctx = self._plant, self._ctx
        if self._instance is None:
            plant.SetPositionsAndVelocities(ctx, x)
        else:
            plant.SetPositionsAndVelocities(ctx, self._instance, x)
        q, v = x[:self._nq], x[self._nq:]
        X = plant.CalcRelativeTransform(ctx, self._frame_B, self._frame_T)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frame_T,
                                              self._zero3, self._frame_B, self._frame_B)
        V = J @ v
        R = X.rotation()
        # Orientation error R_d R^T as a rotation vector (Drake's C++ AngleAxis: the same map
        # as 2 log(q_d conj(q)) of drake_polish.dmp.quaternion, ~10x cheaper per call here).
        aa = (X_BT_d.rotation() @ R.inverse()).ToAngleAxis()
        e_r = aa.axis() * aa.angle()
        F = impedance_wrench(self._gains, X.translation(), R.matrix(), V, X_BT_d.translation(),
                             None, V_d, e_r, self._R_BG)
        if F_ff is not None:
            # F_ff is [f; tau] on the tool; the arm applies its negative, in Drake order [tau; f].
            F[3:] -= F_ff[:3]
            if self._ff_torque:
                F[:3] -= F_ff[3:]
        tau = J.T @ F - plant.CalcGravityGeneralizedForces(ctx)
        g = self._gains
        need_pinv = A_d is not None or g.K_n > 0.0 or g.D_n > 0.0
        if need_pinv:
            # One damped least-squares factorisation serves the acceleration feedforward and
            # the null-space projector: Jp_T = (J J^T + l^2 I)^-1 J, J^+ = Jp_T^T.
            Jp_T = np.linalg.solve(J @ J.T + self._pinv_damping2, J)
        if A_d is not None:
            # qdd_d from A_d = J qdd + Jdot v, torque M qdd_d.
            Jdv = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, self._frame_T,
                                                    self._zero3, self._frame_B,
                                                    self._frame_B).get_coeffs()
            tau += plant.CalcMassMatrix(ctx) @ (Jp_T.T @ (A_d - Jdv))
        if g.K_n > 0.0 or g.D_n > 0.0:
            N = self._eye_n - J.T @ Jp_T
            tau += N @ (g.K_n * (self._q_posture - q) - g.D_n * v)
        if np.any(np.abs(v) > self._v_margin):
            tau += speed_limit_torque(v, self._v_max, self._v_gain)
        return tau

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        return np.clip(tau, -self._tau_max, self._tau_max)

    # -- Drake plumbing -----------------------------------------------------------------
    def _update_tau(self, context, discrete_state):
        x = self._x_in.Eval(context)
        X_d = self._X_in.Eval(context)
        V_d = self._V_in.Eval(context)
        A_d = self._A_in.Eval(context) if (self._use_A and self._A_in.HasValue(context)) else None
        F_ff = self._F_in.Eval(context) if self._F_in.HasValue(context) else None
        tau = self.compute_torque(x, X_d, V_d, A_d, F_ff)
        if self._torque_hook is not None:
            tau = self._torque_hook(tau, context)
        discrete_state.set_value(self._tau_state, self.saturate(tau))

    @property
    def gains(self) -> ImpedanceGains:
        return self._gains

    @property
    def q_posture(self) -> np.ndarray:
        return self._q_posture

    def set_q_posture(self, q) -> None:
        self._q_posture = np.asarray(q, float).copy()
