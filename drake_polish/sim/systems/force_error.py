"""The force error of the skill loop: dF = F_measured - F_expected(s)."""

from __future__ import annotations

import numpy as np

from drake_polish.sim.systems.leaf import LeafSystem
from drake_polish.sim.systems.sampling import sample_due, sample_index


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

    period > 0 (the skill/sensor rate): F_expected is sampled like the sensor, at
    t_k = k period from t = 0, and held (discrete state [next sample index, F_expected]), so
    it is evaluated 50 times a second however often the 500 Hz controller reads it. In the
    tick of its sample it is already F_expected(s(t_k)) (systems/sampling.py), and dF is a
    direct feedthrough of the sensor's sample: at t_k, dF = F(t_k) - F_expected(s(t_k)),
    force and expectation of the same instant, read by the coupling in the same tick.
    period = 0: direct feedthrough of the current phase (no state).
    """

    def __init__(self, expected_force, period: float = 0.0):
        super().__init__()
        if not period >= 0:
            raise ValueError(f"period must be >= 0 (got {period})")
        self._expected_force = expected_force
        self._period = float(period)
        self._F_port = self.DeclareVectorInputPort("F_measured", 6)
        self._phase_port = self.DeclareVectorInputPort("phase", 2)
        phase_ticket = self.input_port_ticket(self._phase_port.get_index())
        if period > 0:
            self._state = self.DeclareDiscreteState(7)  # [next sample index, F_expected (6)]
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_expected)
            prerequisites = {self.time_ticket(), self.xd_ticket(), phase_ticket}
        else:
            self._state = None
            prerequisites = {phase_ticket}
        self.DeclareVectorOutputPort("dF", 6, self._calc_dF)
        self._F_expected_port = self.DeclareVectorOutputPort(
            "F_expected", 6, self._calc_F_expected, prerequisites_of_calc=prerequisites
        )

    def expected(self, s: float) -> np.ndarray:
        return np.asarray(self._expected_force(float(s)), float).reshape(6)

    def _update_expected(self, context, discrete_state):
        k = sample_index(context.get_time(), self._period)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([[k + 1.0], self._F_expected_port.Eval(context)])
        )

    def _calc_F_expected(self, context, output):
        if self._state is not None:
            x = context.get_discrete_state(self._state).value()
            if not sample_due(context.get_time(), self._period, x[0]):
                output.SetFromVector(x[1:])
                return
        output.SetFromVector(self.expected(self._phase_port.Eval(context)[0]))

    def _calc_dF(self, context, output):
        F = self._F_port.Eval(context)
        F_exp = self._F_expected_port.Eval(context)
        output.SetFromVector(F - F_exp)
