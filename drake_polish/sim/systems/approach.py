"""The approach before a polishing skill: descend onto the plate, touch down, settle.

A skill is demonstrated in contact, so its first pose is ~1.25 mm inside the nominal plate.
Started there at rest, a plate raised beyond what the skill expects is met with a deep
initial penetration (a plate 6 mm higher: 4.75 mm inside it, 72 N at the first sample)
before any controller can act. The approach starts clear of the plate instead:

    1. descend: at rest `clearance` above the skill's start pose along the plate's nominal
       normal n_B, the commanded pose descends at `speed` toward the start pose while the
       force feed-forward ramps in with the descent (fraction lam = 1 - h / clearance of the
       skill's expected wrench at s = 1, h the commanded height above the start pose);
    2. the descent ends when the commanded pose reaches the start pose (h = 0, lam = 1), or
       earlier at touch-down: the measured normal force reaches the threshold
       touch_down_force_ratio x F_n_expected(s = 1) (at least touch_down_min_force) -- the
       plate is higher than the skill expects;
    3. settle for `settle_time`: in its first half the rest of the feed-forward ramps in
       (lam -> 1) while, after a touch-down, the commanded pose lifts by
       (F_td - F_n + (1 - lam) F_n) / K_n (ApproachCore.settle_lift; K_n the impedance stiffness
       along n_B), a smoothstep in both, so the press the controller commands goes from the
       touch-down force F_td to the skill's expected start force F_n and the command ends on
       the tool's own pressed pose; the second half holds still.
    4. the skill starts from the pose where the approach ended (a DMP started from another
       start state y0 with the same goal: CartesianDmpSystem.set_start), with the full
       feed-forward F_expected(s = 1): command and press are continuous at the hand-over.

The pure numpy `ApproachCore` holds the logic (commanded height, its rates and the
feed-forward fraction as functions of (state, time), and the touch-down decision per force
sample); `ApproachCommand` is its LeafSystem, fed by a direct (500 Hz) F/T reading, with the
same command ports as CartesianDmpSystem plus the feed-forward, so a ForceWatchdog's
SafeCommand can gate it exactly as it gates the skill (diagram.build_approach_diagram,
diagram.run_approach).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, ValueProducer

from drake_polish.scenario import ApproachConfig
from drake_polish.sim.systems.leaf import LeafSystem

DESCEND, SETTLE = 0.0, 1.0
# State vector layout (ApproachCore.update's x).
_MODE, _T_MODE, _H_MODE, _LAM_MODE = 0, 1, 2, 3  # mode, its start time, h and lam then
_TOUCH_DOWN, _T_TOUCH = 4, 5  # touched down (1/0), when (nan before)
_MAX_F, _F_LAST = 6, 7  # largest and latest normal force read (N)
_F_TOUCH = 8  # the normal force that triggered the touch-down (N)
STATE_SIZE = 9


def smoothstep(r: float) -> tuple[float, float, float]:
    """S(r) = 3 r^2 - 2 r^3 on [0, 1] (clamped), and dS/dr, d2S/dr2: a ramp at rest at both ends."""
    if r <= 0.0:
        return 0.0, 0.0, 0.0
    if r >= 1.0:
        return 1.0, 0.0, 0.0
    return r * r * (3.0 - 2.0 * r), 6.0 * r * (1.0 - r), 6.0 - 12.0 * r


class ApproachCore:
    """The approach's commanded height and feed-forward fraction (pure numpy).

    config: ApproachConfig. F_start_n: N, the skill's expected normal force at s = 1.
    K_n: N/m, the impedance controller's stiffness along the normal (n_B^T diag(K_t) n_B).
    feedforward: whether the controller takes the force feed-forward (ControllerConfig.
    force_feedforward); without it lam stays 0 and nothing lifts.
    The state starts at time t0 = 0 (`initial_state(t0)` for another start).
    """

    def __init__(self, config: ApproachConfig, F_start_n: float, K_n: float, feedforward: bool = True):
        if not (config.speed > 0 and config.clearance >= 0 and config.settle_time >= 0):
            raise ValueError(f"approach: speed > 0, clearance >= 0, settle_time >= 0 (got {config})")
        self.config = config
        self.clearance = float(config.clearance)
        self.speed = float(config.speed)
        self.settle_time = float(config.settle_time)
        self.ramp_time = 0.5 * self.settle_time
        self.feedforward = bool(feedforward)
        self.F_start_n = float(F_start_n)
        self.threshold = max(float(config.touch_down_force_ratio) * self.F_start_n, float(config.touch_down_min_force))
        self.K_n = float(K_n)

    def initial_state(self, t0: float = 0.0) -> np.ndarray:
        x = np.zeros(STATE_SIZE)
        x[_MODE], x[_T_MODE], x[_H_MODE] = DESCEND, t0, self.clearance
        x[_LAM_MODE] = 0.0
        x[_T_TOUCH] = np.nan
        x[_MAX_F] = -np.inf
        return x

    def settle_lift(self, x: np.ndarray) -> float:
        """m, how far the settle lifts the command after a touch-down. The controller presses
        with lam F_start + K_n (h_tool - h) (h_tool the tool's height, held by the plate); the
        lift takes that from the touch-down force F_td to F_start while lam ramps to 1:
        lift = (F_td - F_start + (1 - lam) F_start) / K_n. 0 after reaching the start pose
        (lam is 1 there) or without a stiffness."""
        if not x[_TOUCH_DOWN] or self.K_n <= 0:
            return 0.0
        rest = 1.0 - x[_LAM_MODE] if self.feedforward else 0.0
        return float((x[_F_TOUCH] - self.F_start_n + rest * self.F_start_n) / self.K_n)

    def profile(self, x: np.ndarray, t: float) -> tuple[float, float, float, float]:
        """(h m, dh/dt m/s, d2h/dt2 m/s^2, lam) of the command at time t."""
        r = t - x[_T_MODE]
        if x[_MODE] == DESCEND:
            h = max(x[_H_MODE] - self.speed * max(r, 0.0), 0.0)
            lam = (1.0 - h / self.clearance if self.clearance > 0 else 1.0) if self.feedforward else 0.0
            return h, (-self.speed if h > 0 else 0.0), 0.0, lam
        lam0 = x[_LAM_MODE]
        rest = 1.0 - lam0 if self.feedforward else 0.0
        if self.ramp_time > 0:
            S, dS, ddS = smoothstep(r / self.ramp_time)
            dS, ddS = dS / self.ramp_time, ddS / self.ramp_time**2
        else:
            S, dS, ddS = 1.0, 0.0, 0.0
        lift = self.settle_lift(x)
        return x[_H_MODE] + S * lift, dS * lift, ddS * lift, (lam0 + S * rest if self.feedforward else 0.0)

    def update(self, x: np.ndarray, t: float, F_n: float) -> np.ndarray:
        """The state after the normal force sample F_n (N) at time t."""
        x = x.copy()
        if math.isfinite(F_n):
            x[_MAX_F] = max(x[_MAX_F], F_n)
            x[_F_LAST] = F_n
        if x[_MODE] != DESCEND:
            return x
        h, _, _, lam = self.profile(x, t)
        touched = math.isfinite(F_n) and F_n >= self.threshold
        if touched or h <= 0.0:
            x[_MODE], x[_T_MODE], x[_H_MODE], x[_LAM_MODE] = SETTLE, t, h, lam
            if touched:
                x[_TOUCH_DOWN], x[_T_TOUCH], x[_F_TOUCH] = 1.0, t, F_n
        return x

    def done(self, x: np.ndarray, t: float) -> bool:
        """Settled: the skill may start at time t."""
        return bool(x[_MODE] == SETTLE and t >= x[_T_MODE] + self.settle_time - 1e-9)

    def end_time(self, x: np.ndarray) -> float:
        """When the settle ends (inf while descending)."""
        return float(x[_T_MODE] + self.settle_time) if x[_MODE] == SETTLE else math.inf

    @staticmethod
    def metrics(x: np.ndarray) -> dict:
        """The touch-down and the approach's force as JSON-able metrics (times in s from the
        approach's start)."""
        return {
            "approach_touch_down": bool(x[_TOUCH_DOWN]),
            "approach_touch_down_s": None if math.isnan(x[_T_TOUCH]) else float(x[_T_TOUCH]),
            "approach_descent_s": float(x[_T_MODE]) if x[_MODE] == SETTLE else None,
            "approach_max_normal_force_n": float(x[_MAX_F]) if math.isfinite(x[_MAX_F]) else None,
            "approach_end_force_n": float(x[_F_LAST]),
            "approach_touch_down_force_n": float(x[_F_TOUCH]) if x[_TOUCH_DOWN] else None,
        }


class ApproachCommand(LeafSystem):
    """The approach's commands for the impedance controller: descent, touch-down, settle.

    .. pydrake_system::

        name: ApproachCommand
        input_ports:
        - F_Tc_B
        output_ports:
        - X_BT_desired
        - V_BT_desired
        - A_BT_desired
        - F_Tc_B_feedforward
        - status

    Input:
      F_Tc_B (6): the F/T reading [f; tau] (N, N m) on the tool at the tcp in base (a direct,
        controller-rate FtSensor: touch-down is detected within one update); F_n = n_B . f.
    Outputs (functions of time and state; the state changes at the updates):
      X_BT_desired: RigidTransform, the skill's start pose X_BT_start lifted by h along n_B.
      V_BT_desired (6): [w; v] in base, [0; dh/dt n_B] (m/s).
      A_BT_desired (6): [alpha; a] in base, [0; d2h/dt2 n_B] (m/s^2).
      F_Tc_B_feedforward (6): lam times F_start, the skill's expected wrench at s = 1 ([f; tau],
        N, N m: the environment's wrench on the tool the controller should meet).
      status (4): [h (m), lam, mode (0 descend, 1 settle), touched down (0/1)].

    Discrete update every `period` s (the controller's 500 Hz) from t = 0: ApproachCore.update
    with the current reading.
    """

    def __init__(self, core: ApproachCore, X_BT_start: RigidTransform, n_B, F_start, period: float = 0.002):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        n_B = np.asarray(n_B, float)
        if n_B.shape != (3,) or not np.isfinite(n_B).all() or np.linalg.norm(n_B) == 0:
            raise ValueError(f"n_B must be a nonzero 3-vector (got {n_B})")
        self._core = core
        self._n = n_B / np.linalg.norm(n_B)
        self._X0 = RigidTransform(X_BT_start)
        self._F_start = np.asarray(F_start, float).reshape(6)
        self._wrench = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._state = self.DeclareDiscreteState(BasicVector(core.initial_state()))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        # One profile evaluation per (time, state) serves all five outputs (the controller and
        # the gate read them together at 500 Hz).
        self._profile_cache = self.DeclareCacheEntry(
            "profile",
            ValueProducer(allocate=lambda: AbstractValue.Make((0.0, 0.0, 0.0, 0.0)), calc=self._calc_profile),
            {self.xd_ticket(), self.time_ticket()},
        )
        deps = {self._profile_cache.ticket()}
        self.DeclareAbstractOutputPort(
            "X_BT_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_X, prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort("V_BT_desired", 6, self._calc_V, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("A_BT_desired", 6, self._calc_A, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("F_Tc_B_feedforward", 6, self._calc_F, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", 4, self._calc_status, prerequisites_of_calc=deps)

    @property
    def core(self) -> ApproachCore:
        return self._core

    @property
    def n_B(self) -> np.ndarray:
        return self._n

    def state(self, context) -> np.ndarray:
        """The ApproachCore state in a (sub)context of this system."""
        return context.get_discrete_state(self._state).value().copy()

    def pose_at(self, h: float) -> RigidTransform:
        """The start pose lifted by h (m) along n_B."""
        return RigidTransform(self._X0.rotation(), self._X0.translation() + h * self._n)

    def _calc_profile(self, context, value):
        value.set_value(self._core.profile(context.get_discrete_state(self._state).value(), context.get_time()))

    def _profile(self, context):
        return self._profile_cache.Eval(context)

    def _update(self, context, discrete_state):
        f = self._wrench.Eval(context)
        F_n = float(f[0] * self._n[0] + f[1] * self._n[1] + f[2] * self._n[2])
        x = context.get_discrete_state(self._state).value()
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._core.update(x, context.get_time(), F_n))

    def _calc_X(self, context, output):
        output.set_value(self.pose_at(self._profile(context)[0]))

    def _calc_V(self, context, output):
        V = np.zeros(6)
        V[3:] = self._profile(context)[1] * self._n
        output.SetFromVector(V)

    def _calc_A(self, context, output):
        A = np.zeros(6)
        A[3:] = self._profile(context)[2] * self._n
        output.SetFromVector(A)

    def _calc_F(self, context, output):
        output.SetFromVector(self._profile(context)[3] * self._F_start)

    def _calc_status(self, context, output):
        x = context.get_discrete_state(self._state).value()
        h, _, _, lam = self._profile(context)
        output.SetFromVector([h, lam, x[_MODE], x[_TOUCH_DOWN]])
