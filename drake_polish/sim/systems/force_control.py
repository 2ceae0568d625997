"""The demonstrator's force PI along the workpiece normal (direct force control)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drake_polish.sim.systems.leaf import LeafSystem


def normal_force_command(
    F_d: float, F_n: float, integral: float, kp: float, ki: float, dt: float, integral_limit: float
) -> tuple[float, float]:
    """One PI step: (command, new integral). e = F_d - F_n; command = F_d + kp e + ki int e.

    The integral (N) is clamped to +-integral_limit (anti-windup, e.g. while out of contact).
    """
    e = F_d - F_n
    integral = min(max(integral + ki * e * dt, -integral_limit), integral_limit)
    return F_d + kp * e + integral, integral


class NormalForcePI(LeafSystem):
    """Force PI along the workpiece normal: the normal force the arm should press with.

    .. pydrake_system::

        name: NormalForcePI
        input_ports:
        - F_Tc_B
        - X_BT_desired (follow_tool_axis only)
        output_ports:
        - F_Tc_B_feedforward
        - F_desired

    - ``F_Tc_B``: (6,) [f; tau] N, N m, the measured wrench of the environment on the tool at
      the tcp, in base (the F/T sensor's output).
    - ``F_Tc_B_feedforward``: (6,) [f; tau], n_B * F_cmd: the contact wrench the impedance
      controller's feedforward input should produce (it pushes with -F_cmd n_B). Held
      between the PI's updates.
    - ``F_desired``: (1,) N, the desired normal force F_d(t - t_start).

    F_cmd = F_d + kp (F_d - F_n) + ki int (F_d - F_n) dt with F_n = n_B . f, updated at
    `rate_hz`; `desired_force(t)` is a callable of the pass time t = time - t_start (the
    force before t_start is desired_force(0)).

    follow_tool_axis: on a curved part the normal turns along the pass: n_B is then minus the
    z axis of the commanded tcp pose (``X_BT_desired``: the tool presses along its z), read
    at each update and held with the command (n_B given is the start's), and
    desired_force(t, n) also takes that normal. The feed-forward then also carries the
    measured tangential force f - (n.f) n (the felt's friction, ~mu F_n): uncompensated it
    pushes the tcp back by F_t / K_t (11.7 N / 3000 N/m = 3.9 mm at the shipped settings),
    where a 200 mm cylinder's normal has turned 1.1 deg from the tool's, and the force along
    the local normal runs 0.24 N above the PI's (measured: the curved_convex demonstration).
    """

    def __init__(
        self,
        n_B,
        desired_force,
        kp: float,
        ki: float,
        rate_hz: float,
        t_start: float = 0.0,
        integral_limit: float = 10.0,
        follow_tool_axis: bool = False,
    ):
        super().__init__()
        self._n = np.asarray(n_B, float) / np.linalg.norm(n_B)
        self._F_d = desired_force
        self._kp, self._ki = float(kp), float(ki)
        self._dt = 1.0 / float(rate_hz)
        self._t_start = float(t_start)
        self._limit = float(integral_limit)
        self._F_port = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._follow = bool(follow_tool_axis)
        # state: [integral, F_cmd] (+ the normal n_B (3) and the tangential force f_t (3)
        # when following the tool axis)
        if self._follow:
            self._X_port = self.DeclareAbstractInputPort("X_BT_desired", AbstractValue.Make(RigidTransform()))
            F0 = float(desired_force(0.0, self._n))
            self._state = self.DeclareDiscreteState(np.concatenate([[0.0, F0], self._n, np.zeros(3)]))
        else:
            F0 = float(desired_force(0.0))
            self._state = self.DeclareDiscreteState(np.array([0.0, F0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "F_Tc_B_feedforward", 6, self._calc_feedforward, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort("F_desired", 1, self._calc_desired)

    def desired(self, time: float, n=None) -> float:
        t = max(time - self._t_start, 0.0)
        return float(self._F_d(t, n) if self._follow else self._F_d(t))

    def _normal(self, context) -> np.ndarray:
        if self._follow:
            return context.get_discrete_state(self._state).value()[2:5]
        return self._n

    def _update(self, context, discrete_state):
        integral = context.get_discrete_state(self._state).GetAtIndex(0)
        f = self._F_port.Eval(context)[:3]
        if not self._follow:
            F_n = float(f @ self._n)
            F_cmd, integral = normal_force_command(
                self.desired(context.get_time()), F_n, integral, self._kp, self._ki, self._dt, self._limit
            )
            discrete_state.get_mutable_vector(self._state).SetFromVector([integral, F_cmd])
            return
        n = -self._X_port.Eval(context).rotation().matrix()[:, 2]
        F_n = float(f @ n)
        F_cmd, integral = normal_force_command(
            self.desired(context.get_time(), n), F_n, integral, self._kp, self._ki, self._dt, self._limit
        )
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([[integral, F_cmd], n, f - F_n * n])
        )

    def _calc_feedforward(self, context, output):
        x = context.get_discrete_state(self._state).value()
        out = np.zeros(6)
        out[:3] = x[1] * self._normal(context)
        if self._follow:
            out[:3] += x[5:8]
        output.SetFromVector(out)

    def _calc_desired(self, context, output):
        output.SetAtIndex(0, self.desired(context.get_time(), self._normal(context)))
