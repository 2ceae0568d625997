"""The force error of the skill loop: dF = F_measured - F_expected(s)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class ForceError(LeafSystem):
    """dF = F_measured - F_expected(s), and F_expected(s) itself.

    .. pydrake_system::

        name: ForceError
        input_ports:
        - F_measured
        - phase
        output_ports:
        - dF
        - F_expected

    - ``F_measured``: (6,) [fx, fy, fz, tx, ty, tz] N, N m, the F/T sensor's `F_Tc_B`
      (the environment's wrench on the tool at the tcp, in base).
    - ``phase``: (2,) [s, u], the skill's phase and phase velocity.
    - ``dF``: (6,) N, N m, F_measured - F_expected, the feedback models' input.
    - ``F_expected``: (6,) N, N m, the skill's expected wrench (the same convention as
      F_measured); also the impedance controller's force feedforward.

    `expected_force` is a callable s -> (6,) (the skill's ExpectedForce).

    period > 0 (the skill/sensor rate): F_expected is sampled like the sensor, a discrete
    state updated every `period` s from t = 0 with F_expected(s(t_k)) and held, so it is
    evaluated 50 times a second however often the 500 Hz controller reads it, and a reader
    updating at t_k sees F_expected(s(t_{k-1})) next to the sensor's sample of t_{k-1}: dF
    pairs force and expectation of the same instant. period = 0: direct feedthrough of the
    current phase (no state).
    """

    def __init__(self, expected_force, period: float = 0.0):
        super().__init__()
        if not period >= 0:
            raise ValueError(f"period must be >= 0 (got {period})")
        self._expected_force = expected_force
        self._F_port = self.DeclareVectorInputPort("F_measured", 6)
        self._phase_port = self.DeclareVectorInputPort("phase", 2)
        if period > 0:
            self._state = self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_expected)
            self.DeclareInitializationDiscreteUpdateEvent(self._update_expected)
            prerequisites = {self.xd_ticket()}
        else:
            self._state = None
            prerequisites = {self.input_port_ticket(self._phase_port.get_index())}
        self.DeclareVectorOutputPort("dF", 6, self._calc_dF)
        self._F_expected_port = self.DeclareVectorOutputPort(
            "F_expected", 6, self._calc_F_expected, prerequisites_of_calc=prerequisites)

    def expected(self, s: float) -> np.ndarray:
        return np.asarray(self._expected_force(float(s)), float).reshape(6)

    def _update_expected(self, context, discrete_state):
        s = self._phase_port.Eval(context)[0]
        discrete_state.get_mutable_vector(self._state).SetFromVector(self.expected(s))

    def _calc_F_expected(self, context, output):
        if self._state is not None:
            output.SetFromVector(context.get_discrete_state(self._state).value())
        else:
            output.SetFromVector(self.expected(self._phase_port.Eval(context)[0]))

    def _calc_dF(self, context, output):
        F = self._F_port.Eval(context)
        F_exp = self._F_expected_port.Eval(context)
        output.SetFromVector(F - F_exp)
