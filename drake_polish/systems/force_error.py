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
    - ``dF``: (6,) N, N m, F_measured - F_expected(s), the feedback models' input.
    - ``F_expected``: (6,) N, N m, the skill's expected wrench at phase s (the same
      convention as F_measured); also the impedance controller's force feedforward.

    `expected_force` is a callable s -> (6,) (the skill's ExpectedForce). Both outputs are
    direct feedthrough without state, cached on their inputs: F_expected is recomputed only
    when the (50 Hz) phase changes, however often the 500 Hz controller reads it.
    """

    def __init__(self, expected_force):
        super().__init__()
        self._expected_force = expected_force
        self._F_port = self.DeclareVectorInputPort("F_measured", 6)
        self._phase_port = self.DeclareVectorInputPort("phase", 2)
        phase_ticket = {self.input_port_ticket(self._phase_port.get_index())}
        self.DeclareVectorOutputPort("dF", 6, self._calc_dF)
        self._F_expected_port = self.DeclareVectorOutputPort(
            "F_expected", 6, self._calc_F_expected, prerequisites_of_calc=phase_ticket)

    def expected(self, s: float) -> np.ndarray:
        return np.asarray(self._expected_force(float(s)), float).reshape(6)

    def _calc_F_expected(self, context, output):
        s = self._phase_port.Eval(context)[0]
        output.SetFromVector(self.expected(s))

    def _calc_dF(self, context, output):
        F = self._F_port.Eval(context)
        F_exp = self._F_expected_port.Eval(context)
        output.SetFromVector(F - F_exp)
