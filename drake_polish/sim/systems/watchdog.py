"""The force watchdog that stops a polishing pass, and the gate that applies the stop.

A robot pressing a spinning felt wheel into a part must fail safe: when the normal force
exceeds its limit (or is about to), when the contact is lost for too long, or when the F/T
sensor stops giving valid samples, the pass stops: the commanded pose freezes where the skill
was and retracts along the plate's normal, and the force feed-forward is cut.

    FtSensor --F_Tc_B, sample_valid--> ForceWatchdog --stop, retract_offset--> SafeCommand
    CartesianDmpSystem --phase------------^          X_BT_desired, V, A, F_ff --^  | commanded
                                                                                 v
                                                              CartesianImpedanceController

`WatchdogCore` is the pure numpy logic (a numpy rollout and the LeafSystem share it).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector

from drake_polish.scenario import SafetyConfig
from drake_polish.sim.systems.impedance import COMMAND_SIZE, MOTION_SIZE
from drake_polish.sim.systems.leaf import LeafSystem

# Why a pass was stopped (the `cause` entry of the watchdog's events).
TRIP_CAUSES = ("none", "max_normal_force", "contact_lost", "sensor_invalid")

# State vector layout (WatchdogCore.update's x).
_TRIPPED, _TRIP_TIME, _CAUSE = 0, 1, 2
_F_PREV, _HAS_PREV = 3, 4
_CONTACT_TIME = 5  # first valid sample in contact (nan before)
_LOST_SINCE = 6  # first sample of the current contact loss (nan while in contact)
_INVALID_SINCE = 7  # first invalid sample of the current run of them (nan while valid)
_MAX_F = 8  # the largest valid normal force seen
_LOSS_EVENTS = 9  # contact losses (of any length) after the first contact
_LONGEST_LOSS = 10  # s
STATE_SIZE = 11


class WatchdogCore:
    """The watchdog's decisions, sample by sample (pure numpy).

    config: SafetyConfig. period: the sample period (s) the inputs arrive at.
    s_end: the phase at which the pass ends (exp(-alpha_s) at t = tau); contact losses are
    only checked while s > s_end (past the pass the skill may leave the plate).
    prediction_samples: the force check extrapolates the last two valid samples this many
    samples ahead, so a rising force trips before it crosses the limit (2: chosen when the
    watchdog read each sample one tick late; kept, a margin for the retraction to act);
    only once the contact has settled, `settle_s` after the
    first contact (a touch-down rises steeply and settles: a pass on a plate raised 6 mm
    touches down at 48 N and settles at 40 N; extrapolated, it would trip).
    """

    def __init__(
        self,
        config: SafetyConfig,
        period: float,
        s_end: float = 0.0,
        prediction_samples: float = 2.0,
        settle_s: float = 0.2,
    ):
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        self.config = config
        self.period = float(period)
        self.s_end = float(s_end)
        self.prediction_samples = float(prediction_samples)
        self.settle_s = float(settle_s)

    def initial_state(self) -> np.ndarray:
        x = np.zeros(STATE_SIZE)
        x[[_TRIP_TIME, _CONTACT_TIME, _LOST_SINCE, _INVALID_SINCE]] = np.nan
        x[_MAX_F] = -np.inf
        return x

    def update(self, x: np.ndarray, t: float, F_n: float, valid: bool, s: float) -> np.ndarray:
        """The state after the sample (t, F_n, valid) at phase s."""
        c = self.config
        x = x.copy()
        if not c.enabled or x[_TRIPPED]:
            return x
        cause = 0
        valid = bool(valid) and math.isfinite(F_n)
        if not valid:
            if math.isnan(x[_INVALID_SINCE]):
                x[_INVALID_SINCE] = t
            # The run of invalid samples spans from its first one to this one, plus the
            # period the last valid value covered.
            if t - x[_INVALID_SINCE] + self.period > c.max_sensor_invalid_s + 1e-9:
                cause = TRIP_CAUSES.index("sensor_invalid")
        else:
            x[_INVALID_SINCE] = np.nan
            x[_MAX_F] = max(x[_MAX_F], F_n)
            in_contact = F_n >= c.contact_threshold
            if in_contact and math.isnan(x[_CONTACT_TIME]):
                x[_CONTACT_TIME] = t
            predicted = F_n
            # Extrapolate only in settled contact: touch-down (from free air, or from the
            # sensor's zero before its first sample) is a transient that rises steeply and
            # settles; only the limit itself applies to it.
            settled = not math.isnan(x[_CONTACT_TIME]) and t - x[_CONTACT_TIME] >= self.settle_s - 1e-9
            if x[_HAS_PREV] and x[_F_PREV] >= c.contact_threshold and settled:
                predicted = F_n + self.prediction_samples * max(F_n - x[_F_PREV], 0.0)
            if F_n > c.max_normal_force or predicted > c.max_normal_force:
                cause = TRIP_CAUSES.index("max_normal_force")
            x[_F_PREV], x[_HAS_PREV] = F_n, 1.0
            if in_contact:
                x[_LOST_SINCE] = np.nan
            elif not math.isnan(x[_CONTACT_TIME]) and s > self.s_end:
                if math.isnan(x[_LOST_SINCE]):
                    x[_LOST_SINCE] = t
                    x[_LOSS_EVENTS] += 1
                lost = t - x[_LOST_SINCE] + self.period
                x[_LONGEST_LOSS] = max(x[_LONGEST_LOSS], lost)
                if lost > c.max_contact_loss_s + 1e-9 and not cause:
                    cause = TRIP_CAUSES.index("contact_lost")
        if cause:
            x[_TRIPPED], x[_TRIP_TIME], x[_CAUSE] = 1.0, t, cause
        return x

    def retract_distance(self, x: np.ndarray, t: float) -> float:
        """How far (m) along the normal the commanded pose has retracted at time t."""
        if not x[_TRIPPED]:
            return 0.0
        c = self.config
        return float(min(c.retract_distance, c.retract_speed * max(t - x[_TRIP_TIME], 0.0)))

    def retract_speed(self, x: np.ndarray, t: float) -> float:
        c = self.config
        return c.retract_speed if x[_TRIPPED] and self.retract_distance(x, t) < c.retract_distance else 0.0

    @staticmethod
    def shift_time(x: np.ndarray, dt: float) -> np.ndarray:
        """The state with its times moved by dt (s): a state carried into a simulation whose
        clock starts elsewhere (diagram.run_approach hands a trip on to the skill's run)."""
        x = np.asarray(x, float).copy()
        idx = [_TRIP_TIME, _CONTACT_TIME, _LOST_SINCE, _INVALID_SINCE]
        x[idx] = x[idx] + dt  # nan (not happened) stays nan
        return x

    @staticmethod
    def tripped(x: np.ndarray) -> bool:
        return bool(x[_TRIPPED])

    @staticmethod
    def metrics(x: np.ndarray) -> dict:
        """The watchdog's events as JSON-able run metrics (times in s of simulated time;
        None where the event did not happen)."""

        def time(v):
            return None if math.isnan(v) else float(v)

        return {
            "watchdog_tripped": bool(x[_TRIPPED]),
            "watchdog_trip_time_s": time(x[_TRIP_TIME]),
            "watchdog_cause": TRIP_CAUSES[int(x[_CAUSE])],
            "watchdog_first_contact_s": time(x[_CONTACT_TIME]),
            "watchdog_contact_losses": int(x[_LOSS_EVENTS]),
            "watchdog_longest_contact_loss_s": float(x[_LONGEST_LOSS]),
            "watchdog_max_normal_force_n": None if not np.isfinite(x[_MAX_F]) else float(x[_MAX_F]),
        }


class ForceWatchdog(LeafSystem):
    """Trips a polishing pass on excessive normal force, lost contact or a silent sensor.

    .. pydrake_system::

        name: ForceWatchdog
        input_ports:
        - F_Tc_B
        - sample_valid
        - phase
        output_ports:
        - stop
        - retract_offset
        - retract_velocity
        - events

    Inputs:
      F_Tc_B (6): the F/T sensor's wrench on the tool at the tcp in base, [f; tau], N, N m;
        the normal force is F_n = n_B . f.
      sample_valid (1): the sensor's flag (1 fresh, 0 held); unconnected: always valid.
      phase (2): the DMP's [s, u]; unconnected: s = 1 (contact losses always checked).
    Outputs:
      stop (1): 1.0 from the trip on, else 0.0.
      retract_offset (3): m, in base, n_B times the retraction so far (0 until the trip, then
        growing at retract_speed up to retract_distance): add it to the commanded position.
      retract_velocity (3): m/s, in base, its rate (n_B retract_speed while it grows, else 0).
      events (STATE_SIZE): the WatchdogCore state (trip flag, time, cause, ...), for metrics
        via `metrics(context)`.

    Discrete state updated every `period` s from t = period (the sensor's sample instants;
    the update reads the sample taken at its own instant, systems/sampling.py).
    n_B (3): the plate's outward normal in base (the diagram's nominal normal).
    """

    def __init__(self, config: SafetyConfig, n_B, period: float = 0.02, s_end: float = 0.0):
        super().__init__()
        self._core = WatchdogCore(config, period, s_end)
        n_B = np.asarray(n_B, float)
        if n_B.shape != (3,) or not np.isfinite(n_B).all() or np.linalg.norm(n_B) == 0:
            raise ValueError(f"n_B must be a nonzero 3-vector (got {n_B})")
        self._n_B = n_B / np.linalg.norm(n_B)
        self._wrench = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._valid = self.DeclareVectorInputPort("sample_valid", 1)
        self._phase = self.DeclareVectorInputPort("phase", 2)
        self._state = self.DeclareDiscreteState(BasicVector(self._core.initial_state()))
        # The trip flag again, on its own: `stop`, read by the gate every 2 ms, is then a state
        # output port (copied in C++, no Python call).
        self._stop_state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, period, self._update)
        self.DeclareStateOutputPort("stop", self._stop_state)
        self.DeclareVectorOutputPort(
            "retract_offset", 3, self._calc_offset, prerequisites_of_calc={self.xd_ticket(), self.time_ticket()}
        )
        self.DeclareVectorOutputPort(
            "retract_velocity", 3, self._calc_velocity, prerequisites_of_calc={self.xd_ticket(), self.time_ticket()}
        )
        self.DeclareStateOutputPort("events", self._state)

    @property
    def core(self) -> WatchdogCore:
        return self._core

    @property
    def n_B(self) -> np.ndarray:
        return self._n_B

    def metrics(self, context) -> dict:
        """The watchdog's events in a (sub)context of this system, as run metrics."""
        return WatchdogCore.metrics(context.get_discrete_state(self._state).value())

    def state(self, context) -> np.ndarray:
        """The WatchdogCore state in a (sub)context of this system."""
        return context.get_discrete_state(self._state).value().copy()

    def set_state(self, context, x) -> None:
        x = np.asarray(x, float)
        context.get_mutable_discrete_state(self._state).SetFromVector(x)
        context.get_mutable_discrete_state(self._stop_state).SetAtIndex(0, x[_TRIPPED])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        f = self._wrench.Eval(context)
        valid = self._valid.Eval(context)[0] > 0.5 if self._valid.HasValue(context) else True
        s = self._phase.Eval(context)[0] if self._phase.HasValue(context) else 1.0
        F_n = float(f[0] * self._n_B[0] + f[1] * self._n_B[1] + f[2] * self._n_B[2])
        x = self._core.update(x, context.get_time(), F_n, valid, s)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
        discrete_state.get_mutable_vector(self._stop_state).SetAtIndex(0, x[_TRIPPED])

    def _calc_offset(self, context, output):
        x = context.get_discrete_state(self._state).value()
        output.SetFromVector(self._n_B * self._core.retract_distance(x, context.get_time()))

    def _calc_velocity(self, context, output):
        x = context.get_discrete_state(self._state).value()
        output.SetFromVector(self._n_B * self._core.retract_speed(x, context.get_time()))


class SafeCommand(LeafSystem):
    """Applies a watchdog's stop to the commands of the impedance controller.

    .. pydrake_system::

        name: SafeCommand
        input_ports:
        - X_BT_desired
        - V_BT_desired
        - A_BT_desired
        - F_Tc_B_feedforward
        - stop
        - retract_offset
        - retract_velocity
        - desired_motion (optional)
        output_ports:
        - command

    Before a stop every input passes through (X: RigidTransform of the tcp in base; V, A:
    (6) [w; v] in base; F_Tc_B_feedforward: (6) [f; tau], N, N m, unconnected = zero).
    From the stop on: the pose is the desired pose latched at the first update that sees the
    stop (every `period` s; until then the live desired pose) plus retract_offset (m, base),
    the velocity the retraction's (retract_velocity, m/s in base; unconnected = zero), the
    acceleration zero, and the force feed-forward zero (the arm stops pushing).

    desired_motion (impedance.MOTION_SIZE): X, V and A in one vector (CartesianDmpSystem's
    `motion`); connected, it replaces X_BT_desired, V_BT_desired and A_BT_desired.
    command (impedance.COMMAND_SIZE): the four commanded values in one vector, the layout
    of the controller's `command` input [X as [R | p] (3, 4) row-major (12); V (6); A (6);
    F_ff (6)], computed once per (time, input): the controller's one pull per tick.
    """

    def __init__(self, period: float = 0.02):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        self._X = self.DeclareAbstractInputPort("X_BT_desired", AbstractValue.Make(RigidTransform()))
        self._V = self.DeclareVectorInputPort("V_BT_desired", 6)
        self._A = self.DeclareVectorInputPort("A_BT_desired", 6)
        self._F = self.DeclareVectorInputPort("F_Tc_B_feedforward", 6)
        self._stop = self.DeclareVectorInputPort("stop", 1)
        self._offset = self.DeclareVectorInputPort("retract_offset", 3)
        self._retract_v = self.DeclareVectorInputPort("retract_velocity", 3)
        self._motion = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
        # [latched, p (3), R (9 row-major)]
        self._latch = self.DeclareDiscreteState(13)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_latch)
        self.DeclareVectorOutputPort(
            "command",
            COMMAND_SIZE,
            self._calc_command,
            prerequisites_of_calc={self.all_input_ports_ticket(), self.xd_ticket()},
        )

    def _stopped(self, context) -> bool:
        return self._stop.Eval(context)[0] > 0.5

    def latched_pose(self, context) -> RigidTransform | None:
        """The pose latched at the stop in a (sub)context of this system (None before)."""
        x = context.get_discrete_state(self._latch).value()
        return RigidTransform(RotationMatrix(x[4:13].reshape(3, 3)), x[1:4]) if x[0] else None

    def _desired_pose(self, context) -> np.ndarray:
        """The desired pose as [R | p] (3, 4)."""
        if self._motion.HasValue(context):
            return self._motion.Eval(context)[:12].reshape(3, 4)
        return self._X.Eval(context).GetAsMatrix34()

    def _update_latch(self, context, discrete_state):
        x = context.get_discrete_state(self._latch).value()
        if x[0] or not self._stopped(context):
            return
        X = self._desired_pose(context)
        discrete_state.get_mutable_vector(self._latch).SetFromVector(np.concatenate([[1.0], X[:, 3], X[:, :3].ravel()]))

    def _calc_command(self, context, output):
        c = np.zeros(COMMAND_SIZE)
        if not self._stopped(context):
            if self._motion.HasValue(context):
                c[:MOTION_SIZE] = self._motion.Eval(context)
            else:
                c[0:12] = self._X.Eval(context).GetAsMatrix34().reshape(12)
                c[12:18] = self._V.Eval(context)
                c[18:24] = self._A.Eval(context)
            if self._F.HasValue(context):
                c[24:30] = self._F.Eval(context)
        else:  # latched (or, until the latch's update, live) pose plus the retraction
            x = context.get_discrete_state(self._latch).value()
            X = np.empty((3, 4))
            if x[0]:
                X[:, :3], X[:, 3] = x[4:13].reshape(3, 3), x[1:4]
            else:
                X[:] = self._desired_pose(context)
            X[:, 3] = X[:, 3] + self._offset.Eval(context)
            c[0:12] = X.reshape(12)
            if self._retract_v.HasValue(context):
                c[15:18] = self._retract_v.Eval(context)
        output.SetFromVector(c)


# -- wiring into a closed loop --------------------------------------------------------------
class SafetyHandles:
    """The safety systems of a loop (see add_safety): the watchdog and the command gate, and
    the ports a controller takes its commands from."""

    def __init__(self, watchdog: ForceWatchdog, command: SafeCommand):
        self.watchdog = watchdog
        self.command = command

    def command_ports(self) -> dict:
        """Controller input name -> the gated output port to connect it to: the bundled
        command (the controller's `command` input replaces its four single ones)."""
        return {"command": self.command.GetOutputPort("command")}

    def metrics(self, root_context) -> dict:
        return self.watchdog.metrics(self.watchdog.GetMyContextFromRoot(root_context))


def add_safety(
    builder,
    config: SafetyConfig,
    ft_sensor,
    phase_port,
    n_B,
    period: float,
    s_end: float,
    *,
    motion_port=None,
    X_port=None,
    V_port=None,
    A_port=None,
    F_ff_port=None,
) -> SafetyHandles:
    """Adds a ForceWatchdog (fed by the F/T sensor's F_Tc_B and sample_valid and the skill's
    phase; phase_port None: s = 1) and a SafeCommand gating the skill's commands and the
    force feed-forward F_ff_port (None: no feed-forward). The commands: `motion_port`, X, V
    and A in one (impedance.MOTION_SIZE) vector (CartesianDmpSystem's `motion`: one pull per
    tick), or X_port, V_port and A_port. Connect `handles.command_ports()` to the controller."""
    if (motion_port is None) == (X_port is None or V_port is None or A_port is None):
        raise ValueError("add_safety: give motion_port or X_port, V_port and A_port")
    watchdog = builder.AddSystem(ForceWatchdog(config, n_B, period=period, s_end=s_end))
    watchdog.set_name("force_watchdog")
    builder.Connect(ft_sensor.GetOutputPort("F_Tc_B"), watchdog.GetInputPort("F_Tc_B"))
    builder.Connect(ft_sensor.GetOutputPort("sample_valid"), watchdog.GetInputPort("sample_valid"))
    if phase_port is not None:
        builder.Connect(phase_port, watchdog.GetInputPort("phase"))
    command = builder.AddSystem(SafeCommand(period=period))
    command.set_name("safe_command")
    if motion_port is not None:
        builder.Connect(motion_port, command.GetInputPort("desired_motion"))
    else:
        builder.Connect(X_port, command.GetInputPort("X_BT_desired"))
        builder.Connect(V_port, command.GetInputPort("V_BT_desired"))
        builder.Connect(A_port, command.GetInputPort("A_BT_desired"))
    if F_ff_port is not None:
        builder.Connect(F_ff_port, command.GetInputPort("F_Tc_B_feedforward"))
    for name in ("stop", "retract_offset", "retract_velocity"):
        builder.Connect(watchdog.GetOutputPort(name), command.GetInputPort(name))
    return SafetyHandles(watchdog, command)
