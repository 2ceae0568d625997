"""The Cartesian DMP skill as a Drake system, a thin adapter over drake_polish.dmp's core."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import ValueProducer

from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.basis import phase, phase_velocity
from drake_polish.dmp.cartesian import CartesianDmp, DmpState
from drake_polish.dmp.scheme import kick
from drake_polish.sim.systems.impedance import MOTION_SIZE
from drake_polish.sim.systems.leaf import LeafSystem

# Discrete state layout (one vector): the pending step and the current output segment.
_Y, _VM, _H, _TD = slice(0, 6), slice(6, 12), 12, 13  # y_k, v_{k-1/2}, pending half step, DMP time t_k
_SY, _SV, _SA, _ST, _STD = slice(14, 20), slice(20, 26), slice(26, 32), 32, 33  # segment y, v, a, start time, DMP time
_GP, _GQ = slice(34, 37), slice(37, 41)  # goal position, goal quaternion
_N = 41


class CartesianDmpSystem(LeafSystem):
    """The Cartesian DMP skill: desired tcp pose, twist and acceleration, and the phase.

    .. pydrake_system::

        name: CartesianDmpSystem
        input_ports:
        - coupling
        output_ports:
        - X_BT_desired
        - V_BT_desired
        - A_BT_desired
        - phase
        - motion

    - ``coupling``: (3,) the position coupling term C of eq. 11 (m, in the transformation
      system's units: tau^2-scaled acceleration, the units of the forcing term and of the
      datasets' `C`). With ``coupling_size=6``: [C_p; C_o], C_o (rad) the orientation coupling
      on e = 2 log(q conj(q_g)) (rotation vector in base). Read at each update and held over
      the step (the feedback models run at the same 50 Hz). Unconnected: zero coupling.
    - ``X_BT_desired``: AbstractValue[RigidTransform], the desired pose of `tcp` in `base`.
    - ``V_BT_desired``: (6,) [w; v] (rad/s, m/s), in base, Drake order.
    - ``A_BT_desired``: (6,) [alpha; a] (rad/s^2, m/s^2), in base.
    - ``phase``: (2,) [s, u], phase and phase velocity u = -tau ds/dt = alpha_s s.
    - ``motion``: (MOTION_SIZE,) the pose, twist and acceleration in one vector, [X_BT as
      [R | p] (3, 4) row-major (12); V (6); A (6)] (the first part of the impedance
      controller's `command`): the one port the watchdog's gate pulls per 500 Hz tick
      (three ports would be three Python calls).

    Discrete update every `period` s (50 Hz default): one step of the same integrator as
    CartesianDmp.rollout / step (forcing term and coupling at the step's start phase), so
    the system reproduces the numpy rollout sample for sample. Between updates the outputs
    are NOT held: they follow the integrator's own trajectory within the step,
    y(t) = y_k + v_k r + a_k r^2 / 2 (r = t - t_k), which reaches y_{k+1} exactly at the next
    update. The 500 Hz impedance controller therefore sees a continuous desired pose (a held
    pose would jump by v * 20 ms every update and show up as force ripple); velocity is
    continuous up to a jump of dt/2 (a_{k+1} - a_k) at an update, acceleration is piecewise
    constant. The phase output follows the DMP clock continuously too, so a 50 Hz reader
    sees s(t_k) exactly at the update instants.

    The outputs depend on time and state only (no direct feedthrough from `coupling`).
    Start the skill with `reset(context, ...)` at an update instant (e.g. t = 0); the default
    context starts at the demonstrated start pose, at rest, with DMP time 0 at t = 0.
    """

    def __init__(
        self,
        dmp: CartesianDmp,
        period: float = 0.02,
        *,
        coupling_size: int = 3,
        tau: float | None = None,
        start_p=None,
        start_q=None,
        goal_p=None,
        goal_q=None,
    ):
        super().__init__()
        if coupling_size not in (3, 6):
            raise ValueError(f"coupling_size must be 3 or 6 (got {coupling_size})")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 (got {period})")
        self._dmp = dmp
        self._period = float(period)
        self._tau = dmp.check_tau(tau, "CartesianDmpSystem")
        dmp.check_dt(self._period, self._tau)
        self._coupling_size = coupling_size
        self._alpha, self._ab = dmp.alpha, dmp.ab

        self._coupling_port = self.DeclareVectorInputPort("coupling", coupling_size)
        self._state_index = self.DeclareDiscreteState(self._initial_state(0.0, start_p, start_q, goal_p, goal_q))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update_step)
        deps = {self.time_ticket(), self.xd_ticket()}
        # The pose, twist, acceleration and motion outputs come from one evaluation per (time,
        # state), cached: the 500 Hz controller (through the watchdog's gate) reads `motion`
        # every 2 ms. The phase, read at 50 Hz, is computed on its own.
        self._motion_cache = self.DeclareCacheEntry(
            "desired tcp motion",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(MOTION_SIZE)), calc=self._calc_motion),
            prerequisites_of_calc=deps,
        )
        cache = {self._motion_cache.ticket()}
        self.DeclareAbstractOutputPort(
            "X_BT_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose, prerequisites_of_calc=cache
        )
        self.DeclareVectorOutputPort("V_BT_desired", 6, self._calc_twist, prerequisites_of_calc=cache)
        self.DeclareVectorOutputPort("A_BT_desired", 6, self._calc_acceleration, prerequisites_of_calc=cache)
        self.DeclareVectorOutputPort("phase", 2, self._calc_phase, prerequisites_of_calc=deps)
        # `motion`, the one read every 2 ms, evaluates the kernel itself: through the cache it
        # would cost a second Python call per tick (the kernel is ~1 us, the calls several).
        self.DeclareVectorOutputPort("motion", MOTION_SIZE, self._calc_motion_vector, prerequisites_of_calc=deps)

    @property
    def dmp(self) -> CartesianDmp:
        return self._dmp

    @property
    def period(self) -> float:
        return self._period

    @property
    def tau(self) -> float:
        return self._tau

    # ---- initial conditions ---------------------------------------------------------------

    def _initial_state(self, time, start_p, start_q, goal_p, goal_q) -> np.ndarray:
        dmp = self._dmp
        gp = dmp.goal_p if goal_p is None else np.asarray(goal_p, float).reshape(3)
        gq = dmp.goal_q if goal_q is None else quat.normalize(np.asarray(goal_q, float).reshape(4))
        if start_p is None and start_q is None and goal_q is None:
            y0 = dmp.start_y.copy()
        else:
            p0 = dmp.start_p if start_p is None else np.asarray(start_p, float).reshape(3)
            q0 = dmp.start_q if start_q is None else quat.normalize(np.asarray(start_q, float).reshape(4))
            y0 = dmp.coordinates(p0, q0, gq)
        x = np.zeros(_N)
        x[_Y] = y0
        x[_SY] = y0
        x[_ST] = time
        x[_GP] = gp
        x[_GQ] = gq
        return x

    def reset(self, context, p=None, q=None, goal_p=None, goal_q=None) -> None:
        """Restarts the skill in `context` at rest at (p, q) (default: the demonstrated start)
        with goal (goal_p, goal_q) (default: demonstrated); DMP time 0 at context time."""
        x = self._initial_state(context.get_time(), p, q, goal_p, goal_q)
        context.get_mutable_discrete_state(self._state_index).SetFromVector(x)

    def set_start(self, context, p, q) -> None:
        """Sets the start pose (tcp in base), keeping the goal held in `context`."""
        x = self._state(context)
        self.reset(context, p, q, goal_p=x[_GP], goal_q=x[_GQ])

    def dmp_state(self, context) -> DmpState:
        """The DMP's state at the context's time (phase, pose, coordinates, velocity)."""
        x = self._state(context)
        y, yd, _ = self._segment(context, x)
        td = self._dmp_time(context, x)
        s = float(phase(td, self._tau, self._dmp.alpha_s))
        return DmpState(t=td, s=s, u=float(phase_velocity(s, self._dmp.alpha_s)), y=y, yd=yd, goal_q=x[_GQ].copy())

    # ---- update ---------------------------------------------------------------------------

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _update_step(self, context, discrete_state):
        x = self._state(context).copy()
        dt = self._period
        f = self._dmp.forcing_term(phase(x[_TD], self._tau, self._dmp.alpha_s))
        c = np.zeros(6)
        if self._coupling_port.HasValue(context):  # unconnected: the nominal skill
            c[: self._coupling_size] = self._coupling_port.Eval(context)
        y = x[_Y].copy()
        v, a = kick(y, x[_VM], x[_H], f, c, np.concatenate([x[_GP], np.zeros(3)]), self._alpha, self._ab, self._tau)
        x[_SY], x[_SV], x[_SA] = y, v, a
        x[_ST], x[_STD] = context.get_time(), x[_TD]
        x[_Y] = y + dt * v + (0.5 * dt * dt) * a
        x[_VM] = v + (0.5 * dt) * a
        x[_H] = 0.5 * dt
        x[_TD] += dt
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(x)

    # ---- outputs --------------------------------------------------------------------------

    def _segment(self, context, x):
        return _segment(x, context.get_time())

    def _dmp_time(self, context, x) -> float:
        return x[_STD] + max(context.get_time() - x[_ST], 0.0)

    def _calc_motion(self, context, value):
        value.set_value(_motion_vector(self._state(context), context.get_time()))

    def _motion(self, context) -> np.ndarray:
        return self._motion_cache.Eval(context)

    def _calc_pose(self, context, output):
        output.set_value(RigidTransform(self._motion(context)[:12].reshape(3, 4)))

    def _calc_twist(self, context, output):
        output.SetFromVector(self._motion(context)[12:18])

    def _calc_acceleration(self, context, output):
        output.SetFromVector(self._motion(context)[18:24])

    def _calc_phase(self, context, output):
        # Read at 50 Hz (sensor, feedback, watchdog): outside the 500 Hz motion kernel.
        s = float(phase(self._dmp_time(context, self._state(context)), self._tau, self._dmp.alpha_s))
        output.SetFromVector([s, float(phase_velocity(s, self._dmp.alpha_s))])

    def _calc_motion_vector(self, context, output):
        output.SetFromVector(_motion_vector(self._state(context), context.get_time()))


@njit(cache=True)
def _segment(x, t):
    """(y, v, a) of the integrator's own trajectory within the step, at time t."""
    r = max(t - x[_ST], 0.0)
    a = x[_SA]
    v = x[_SV] + a * r
    y = x[_SY] + x[_SV] * r + (0.5 * r * r) * a
    return y, v, a


@njit(cache=True)
def _motion_vector(x, t):
    """The `motion` vector (MOTION_SIZE,) at time t: [X_BT as [R | p] (3, 4) row-major; V; A],
    from the segment in the discrete state x (the one 500 Hz evaluation of the skill)."""
    y, v, a = _segment(x, t)
    R = quat.rotation_matrix_single(quat.exp_rotation_vector_times_single(y[3:], x[_GQ]))
    w, wd = quat.rotation_rates_single(y[3:], v[3:], a[3:])
    out = np.empty(MOTION_SIZE)
    for i in range(3):
        for j in range(3):
            out[4 * i + j] = R[i, j]
        out[4 * i + 3] = y[i]
        out[12 + i], out[15 + i], out[18 + i], out[21 + i] = w[i], v[i], wd[i], a[i]
    return out
