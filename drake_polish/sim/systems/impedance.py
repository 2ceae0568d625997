"""Cartesian impedance control of the tcp at the UR16e's 500 Hz control rate.

The law (explicit, evaluated once per control period and held):

    F = [ R (K_r o e_r,T + D_r o (w_d - w)_T) ;  K_t o e_p + D_t o (v_d - v) ]   (Drake [tau; f])
    tau = J^T (F - F_ff) + g(q) + M qdd_d + N (K_n (q_n - q) - D_n v) + tau_vlim

with e_p = p_d - p (base frame), e_r the rotation vector of R_d R^T (base frame; the hot path
computes it in the compiled kernel as Drake's RotationMatrix.ToAngleAxis does, equal to
2 log(q_d conj(q)) of drake_polish.dmp.quaternion which `orientation_error` uses),
translational gains per base axis,
rotational gains per tcp axis (the wheel's spin axis is tcp x = wrist 3's axis, the
weakest one), F_ff the expected contact wrench (the environment's wrench on the tool, the
same convention as the F/T sensor's `F_Tc_B`, so the controller pushes with -F_ff),
qdd_d the joint acceleration that realises A_BT_desired (only when that port is connected),
N = I - J^T J^{+T} the null-space projector of the task (zero for the 6-D task of the
6-joint UR16e away from singularities; it acts when the damped pseudo-inverse gives way near
one), and tau_vlim a viscous barrier that holds each joint below its published speed limit.
The result is saturated at the published effort limits.

Speed: the law after Drake's kinematics is one numba kernel (`_law`): in the loop every call
follows the plant's contact step, which leaves the CPU caches cold, and there each numpy or
pybind call costs 4-10x its warm time (drake_polish/bench/closed_loop_speed.py measures both).

Stability of the explicit law at 2 ms: the reflected rotor inertia in models/ur16e (0.1 kg m^2
per joint) brings the largest eigenvalue of J M^-1 J^T from ~670 to ~10 in the polishing
pose, so D * lambda_max * dt ~ 0.3 for the translational D = 150 N s/m (explicit damping is
stable below 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from drake_polish.dmp import quaternion as quat
from drake_polish.sim.systems.leaf import LeafSystem

# The controller's bundled command (its `command` input port): [X_BT as [R | p] (3, 4)
# row-major; V_BT (6) [w; v]; A_BT (6) [alpha; a]; F_ff (6) [f; tau]]. MOTION_SIZE is its
# first part, the skill's desired motion (CartesianDmpSystem's `motion` output).
_CX, _CV, _CA, _CF = slice(0, 12), slice(12, 18), slice(18, 24), slice(24, 30)
MOTION_SIZE, COMMAND_SIZE = 24, 30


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
        return cls(
            np.asarray(config.translational_stiffness, float),
            np.asarray(config.translational_damping, float),
            np.asarray(config.rotational_stiffness, float),
            np.asarray(config.rotational_damping, float),
            float(config.nullspace_stiffness),
            float(config.nullspace_damping),
        )


def impedance_wrench(gains: ImpedanceGains, p, R, V, p_d, R_d, V_d, e_r=None, R_BG=None) -> np.ndarray:
    """The impedance wrench F_B = [tau; f] (Drake order) the arm applies at the tcp.

    p, p_d (3,) m in base; R, R_d (3, 3) R_BT; V, V_d (6,) [w; v] in base.
    e_r (3,): the orientation error R_d R^T as a rotation vector in base (computed from R, R_d
    when not given). R_BG (3, 3): the frame whose axes the translational gains act along
    (base when None).
    """
    if e_r is None:
        e_r = orientation_error(R_d, R)  # R_d is only needed here
    F = np.empty(6)
    _wrench(
        _gain_table(gains),
        _f64(R, (3, 3)),
        _f64(p, 3),
        _f64(V, 6),
        _f64(p_d, 3),
        _f64(V_d, 6),
        _f64(e_r, 3),
        R_BG is not None,
        _IDENTITY3 if R_BG is None else _f64(R_BG, (3, 3)),
        F,
    )
    return F


_IDENTITY3 = np.eye(3)


def _f64(a, shape) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, float).reshape(shape))


def _gain_table(gains: ImpedanceGains) -> np.ndarray:
    """(4, 3) rows K_t, D_t, K_r, D_r: the kernels' gain argument."""
    return np.ascontiguousarray(
        np.stack([np.broadcast_to(np.asarray(a, float), (3,)) for a in (gains.K_t, gains.D_t, gains.K_r, gains.D_r)])
    )


# -- the compiled law ------------------------------------------------------------------------
# compute_torque runs at 500 Hz right after the plant's contact step has evicted the CPU
# caches, where each distinct numpy routine costs 5-10x its warm time (np.linalg.solve ~60 us
# cold, ~5 us warm): the law after Drake's kinematics is one compiled call (plain loops, no
# fastmath: IEEE arithmetic, the same values as the numpy statement to rounding).
@njit(cache=True)
def _wrench(G, R, p, V, p_d, V_d, e_r, use_RG, R_G, F):
    """impedance_wrench into F (6,): G the (4, 3) gain table, R = R_BT, R_G the gains' frame."""
    m = np.empty(3)
    f = np.empty(3)
    for i in range(3):
        m[i] = G[2, i] * (R[0, i] * e_r[0] + R[1, i] * e_r[1] + R[2, i] * e_r[2]) + G[3, i] * (
            R[0, i] * (V_d[0] - V[0]) + R[1, i] * (V_d[1] - V[1]) + R[2, i] * (V_d[2] - V[2])
        )
        if use_RG:
            f[i] = G[0, i] * (
                R_G[0, i] * (p_d[0] - p[0]) + R_G[1, i] * (p_d[1] - p[1]) + R_G[2, i] * (p_d[2] - p[2])
            ) + G[1, i] * (R_G[0, i] * (V_d[3] - V[3]) + R_G[1, i] * (V_d[4] - V[4]) + R_G[2, i] * (V_d[5] - V[5]))
        else:
            f[i] = G[0, i] * (p_d[i] - p[i]) + G[1, i] * (V_d[3 + i] - V[3 + i])
    for i in range(3):
        F[i] = R[i, 0] * m[0] + R[i, 1] * m[1] + R[i, 2] * m[2]
        F[3 + i] = (R_G[i, 0] * f[0] + R_G[i, 1] * f[1] + R_G[i, 2] * f[2]) if use_RG else f[i]


@njit(cache=True)
def _saturate(tau, tau_max):
    out = np.empty_like(tau)
    for j in range(tau.shape[0]):
        out[j] = min(max(tau[j], -tau_max[j]), tau_max[j])
    return out


@njit(cache=True)
def _rotation_vector(R_d, R, e):
    """e (3,) = the rotation vector of R_d R^T (angle * axis, angle in [0, pi]): the
    quaternion of R_d R^T (Shepperd's method), then 2 atan2(|v|, |w|) v / |v| with the sign
    of w, as Drake's RotationMatrix.ToAngleAxis (Eigen's AngleAxis of the quaternion)."""
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = R_d[i, 0] * R[j, 0] + R_d[i, 1] * R[j, 1] + R_d[i, 2] * R[j, 2]
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    if tr >= M[0, 0] and tr >= M[1, 1] and tr >= M[2, 2]:
        s = 2.0 * np.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s, (M[1, 0] - M[0, 1]) / s
    elif M[0, 0] >= M[1, 1] and M[0, 0] >= M[2, 2]:
        s = 2.0 * np.sqrt(1.0 + M[0, 0] - M[1, 1] - M[2, 2])
        w, x, y, z = (M[2, 1] - M[1, 2]) / s, 0.25 * s, (M[0, 1] + M[1, 0]) / s, (M[0, 2] + M[2, 0]) / s
    elif M[1, 1] >= M[2, 2]:
        s = 2.0 * np.sqrt(1.0 + M[1, 1] - M[0, 0] - M[2, 2])
        w, x, y, z = (M[0, 2] - M[2, 0]) / s, (M[0, 1] + M[1, 0]) / s, 0.25 * s, (M[1, 2] + M[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + M[2, 2] - M[0, 0] - M[1, 1])
        w, x, y, z = (M[1, 0] - M[0, 1]) / s, (M[0, 2] + M[2, 0]) / s, (M[1, 2] + M[2, 1]) / s, 0.25 * s
    n = np.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        e[0] = e[1] = e[2] = 0.0
        return
    k = 2.0 * np.arctan2(n, abs(w)) / n
    if w < 0.0:
        k = -k
    e[0], e[1], e[2] = k * x, k * y, k * z


@njit(cache=True)
def _law(
    J,
    x,
    X,
    X_d,
    V_d,
    F_ff,
    use_F,
    ff_torque,
    g_q,
    use_A,
    A_d,
    Jdv,
    M,
    gains,
    use_RG,
    R_G,
    K_n,
    D_n,
    damping2,
    q_post,
    v_margin,
    v_gain,
):
    """tau (n,) of the impedance law (module docstring) from Drake's J (6, n), g(q), M, the
    bias acceleration Jdv = Jdot v, the tcp pose X = [R | p] (3, 4) and the desired one X_d."""
    n = J.shape[1]
    nq = x.shape[0] - n
    V = np.zeros(6)
    for i in range(6):
        acc = 0.0
        for j in range(n):
            acc += J[i, j] * x[nq + j]
        V[i] = acc
    R, p, p_d = X[:, :3], X[:, 3], X_d[:, 3]
    e_r = np.empty(3)
    _rotation_vector(X_d[:, :3], R, e_r)
    F = np.empty(6)
    _wrench(gains, R, p, V, p_d, V_d, e_r, use_RG, R_G, F)
    if use_F:
        # F_ff is [f; tau] on the tool; the arm applies its negative, in Drake order [tau; f].
        for i in range(3):
            F[3 + i] -= F_ff[i]
            if ff_torque:
                F[i] -= F_ff[3 + i]
    tau = np.empty(n)
    for j in range(n):
        acc = 0.0
        for i in range(6):
            acc += J[i, j] * F[i]
        tau[j] = acc - g_q[j]
    use_N = K_n > 0.0 or D_n > 0.0
    if use_A or use_N:
        # One damped least-squares factorisation (Cholesky of J J^T + l^2 I) serves the
        # acceleration feedforward M J^+ a_rhs and the null-space term N y = y - J^T (J^+)^T y.
        L = np.zeros((6, 6))
        for i in range(6):
            for j in range(i + 1):
                s = 0.0
                for k in range(n):
                    s += J[i, k] * J[j, k]
                if i == j:
                    s += damping2
                for k in range(j):
                    s -= L[i, k] * L[j, k]
                L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
        y = np.empty(n)
        for j in range(n):
            y[j] = K_n * (q_post[j] - x[j]) - D_n * x[nq + j]
        for term in range(2):
            if term == 0 and not use_A:
                continue
            if term == 1 and not use_N:
                continue
            b = np.empty(6)
            if term == 0:
                for i in range(6):
                    b[i] = A_d[i] - Jdv[i]
            else:
                for i in range(6):
                    acc = 0.0
                    for k in range(n):
                        acc += J[i, k] * y[k]
                    b[i] = acc
            z = np.empty(6)
            for i in range(6):  # L w = b, then L^T z = w
                s = b[i]
                for k in range(i):
                    s -= L[i, k] * z[k]
                z[i] = s / L[i, i]
            for i in range(5, -1, -1):
                s = z[i]
                for k in range(i + 1, 6):
                    s -= L[k, i] * z[k]
                z[i] = s / L[i, i]
            Jz = np.empty(n)
            for j in range(n):
                acc = 0.0
                for i in range(6):
                    acc += J[i, j] * z[i]
                Jz[j] = acc
            if term == 0:  # M qdd_d, qdd_d = J^T z
                for j in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += M[j, k] * Jz[k]
                    tau[j] += acc
            else:
                for j in range(n):
                    tau[j] += y[j] - Jz[j]
    for j in range(n):  # speed barrier (speed_limit_torque) above 0.8 v_max
        v = x[nq + j]
        excess = abs(v) - v_margin[j]
        if excess > 0.0:
            tau[j] += -v_gain[j] * excess * (1.0 if v > 0.0 else -1.0)
    return tau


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
    J_pinv = J.T @ np.linalg.inv(JJt + damping**2 * np.eye(JJt.shape[0]))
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
        - command (optional)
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
    - ``command`` (optional): (COMMAND_SIZE,) the four commands above in one vector
      [X_BT as [R | p] (3, 4) row-major (12); V (6); A (6); F_ff (6)],
      what SafeCommand outputs: one port to pull per tick instead of four. When connected it
      replaces X_BT_desired, V_BT_desired, A_BT_desired and F_Tc_B_feedforward (A is used
      as the connected A_BT_desired would be, F_ff always).
    - ``tau``: (nv,) N m joint torques for the plant's actuation input, recomputed every
      period (and at initialisation) and held in between.

    `torque_hook(tau, context) -> tau`, if given, is applied before saturation: the place
    for a later safety layer (force watchdog, issue #9) to scale or replace the command.
    """

    def __init__(
        self,
        plant,
        frame_T,
        config,
        frame_B=None,
        model_instance=None,
        q_posture=None,
        velocity_limits=None,
        effort_limits=None,
        R_BG=None,
        feedforward_torque=False,
        torque_hook=None,
        gains_in_desired_frame: bool = False,
    ):
        super().__init__()
        self._plant = plant
        self._frame_T = frame_T
        self._frame_B = plant.world_frame() if frame_B is None else frame_B
        self._ctx = plant.CreateDefaultContext()  # owned: kinematics without the diagram's context
        self._gains = ImpedanceGains.from_config(config)
        # Translational gains act along the axes of frame G (base unless given: the
        # demonstrator releases the plate normal, so its gains live in the plate frame).
        self._R_BG = None if R_BG is None else np.asarray(R_BG, float).reshape(3, 3)
        # ... or along the desired tcp pose's axes, turning with it (gains_in_desired_frame:
        # the demonstrator on a curved part releases the tool's z, the local normal).
        self._gains_follow = bool(gains_in_desired_frame)
        self._ff_torque = bool(feedforward_torque)
        # The controlled model's state (the plant's whole state when model_instance is None).
        self._instance = model_instance
        if model_instance is None:
            nq, nv = plant.num_positions(), plant.num_velocities()
        else:
            nq, nv = plant.num_positions(model_instance), plant.num_velocities(model_instance)
        if nv != plant.num_velocities():
            raise ValueError(
                "CartesianImpedanceController: the controlled model must hold all of "
                "the plant's velocities (the arm is the only free model)"
            )
        self._nq, self._nv = nq, nv
        self._q_posture = (
            np.asarray(q_posture, float) if q_posture is not None else plant.GetPositions(self._ctx).copy()
        )
        self._v_max = (
            np.asarray(velocity_limits, float)
            if velocity_limits is not None
            else np.asarray(plant.GetVelocityUpperLimits(), float)
        )
        self._tau_max = (
            np.asarray(effort_limits, float)
            if effort_limits is not None
            else np.asarray(plant.GetEffortUpperLimits(), float)
        )
        if not np.all(np.isfinite(self._v_max)) or not np.all(np.isfinite(self._tau_max)):
            raise ValueError("CartesianImpedanceController needs finite velocity and effort limits")
        # Speed barrier: strong enough to stop a joint (tau_max per 10 % of v_max).
        self._v_gain = self._tau_max / (0.1 * self._v_max)
        self._torque_hook = torque_hook
        self.period = 1.0 / float(config.rate_hz)

        self._X_port = self.DeclareAbstractInputPort("X_BT_desired", AbstractValue.Make(RigidTransform())).get_index()
        self._V_port = self.DeclareVectorInputPort("V_BT_desired", 6).get_index()
        self._A_port = self.DeclareVectorInputPort("A_BT_desired", 6).get_index()
        self._F_port = self.DeclareVectorInputPort("F_Tc_B_feedforward", 6).get_index()
        self._x_port = self.DeclareVectorInputPort("estimated_state", nq + nv).get_index()
        self._cmd_in = self.DeclareVectorInputPort("command", COMMAND_SIZE)
        self._X_in, self._V_in, self._A_in, self._F_in, self._x_in = (
            self.get_input_port(i) for i in (self._X_port, self._V_port, self._A_port, self._F_port, self._x_port)
        )
        self._use_A = bool(getattr(config, "acceleration_feedforward", True))
        self._tau_state = self.DeclareDiscreteState(nv)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update_tau)
        self.DeclareInitializationDiscreteUpdateEvent(self._update_tau)
        self.DeclareStateOutputPort("tau", self._tau_state)
        self._zero3 = np.zeros(3)
        self._pinv_damping = 1e-6  # (1e-3)^2: damped least squares
        self._v_margin = 0.8 * self._v_max
        # The compiled law's constant arguments.
        self._gain_table = _gain_table(self._gains)
        self._K_n, self._D_n = float(self._gains.K_n), float(self._gains.D_n)
        self._R_G = _IDENTITY3 if self._R_BG is None else np.ascontiguousarray(self._R_BG)
        self._zero6 = np.zeros(6)
        self._zero_nn = np.zeros((nv, nv))

    # -- the law ------------------------------------------------------------------------
    def compute_torque(self, x, X_BT_d: RigidTransform, V_d, A_d=None, F_ff=None) -> np.ndarray:
        """tau for plant state x; the pure computation behind the discrete update."""
        return self._torque(x, X_BT_d.GetAsMatrix34(), V_d, A_d, F_ff)

    def _torque(self, x, X_d, V_d, A_d, F_ff) -> np.ndarray:
        """compute_torque with the desired pose as [R | p] (3, 4)."""
        plant, ctx, B, T = self._plant, self._ctx, self._frame_B, self._frame_T
        x = np.asarray(x, float)
        if self._instance is None:
            plant.SetPositionsAndVelocities(ctx, x)
        else:
            plant.SetPositionsAndVelocities(ctx, self._instance, x)
        X = plant.CalcRelativeTransform(ctx, B, T).GetAsMatrix34()
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, T, self._zero3, B, B)
        use_A = A_d is not None
        if use_A:
            Jdv = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, T, self._zero3, B, B).get_coeffs()
            M = plant.CalcMassMatrix(ctx)
        else:
            A_d, Jdv, M = self._zero6, self._zero6, self._zero_nn
        use_F = F_ff is not None
        # Each pybind call costs several us here (cold caches): poses go in as [R | p] (3, 4),
        # and the orientation error (the rotation vector of R_d R^T, what Drake's
        # RotationMatrix.ToAngleAxis gives) is computed in the kernel.
        return _law(
            J,
            x,
            X,
            X_d,
            np.asarray(V_d, float),
            np.asarray(F_ff, float) if use_F else self._zero6,
            use_F,
            self._ff_torque,
            plant.CalcGravityGeneralizedForces(ctx),
            use_A,
            np.asarray(A_d, float),
            Jdv,
            M,
            self._gain_table,
            self._R_BG is not None or self._gains_follow,
            np.ascontiguousarray(X_d[:, :3]) if self._gains_follow else self._R_G,
            self._K_n,
            self._D_n,
            self._pinv_damping,
            self._q_posture,
            self._v_margin,
            self._v_gain,
        )

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """tau clipped to the effort limits (np.clip(tau, -tau_max, tau_max))."""
        return _saturate(np.asarray(tau, float), self._tau_max)

    # -- Drake plumbing -----------------------------------------------------------------
    def _update_tau(self, context, discrete_state):
        x = self._x_in.Eval(context)
        if self._cmd_in.HasValue(context):  # the bundled command: one port, one pull
            c = self._cmd_in.Eval(context)
            tau = self._torque(x, c[_CX].reshape(3, 4), c[_CV], c[_CA] if self._use_A else None, c[_CF])
        else:
            X_d = self._X_in.Eval(context)
            V_d = self._V_in.Eval(context)
            A_d = self._A_in.Eval(context) if (self._use_A and self._A_in.HasValue(context)) else None
            F_ff = self._F_in.Eval(context) if self._F_in.HasValue(context) else None
            tau = self._torque(x, X_d.GetAsMatrix34(), V_d, A_d, F_ff)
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
