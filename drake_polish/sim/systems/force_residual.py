"""ForceResidual: a phase-indexed force added to the impedance controller's force feed-forward,
the task-space residual beside the DMP's coupling term (feedback/ilc.py's `ilc_residual`)."""

from __future__ import annotations

import numpy as np

from drake_polish.sim.systems.leaf import LeafSystem


class ForceResidual(LeafSystem):
    """F_Tc_B_feedforward = F_expected + [R(s); 0]: the skill's feed-forward wrench plus a
    force residual indexed by the skill's phase.

    .. pydrake_system::

        name: ForceResidual
        input_ports:
        - F_expected
        - phase
        output_ports:
        - F_Tc_B_feedforward

    - ``F_expected``: (6,) [f; tau] N, N m, the feed-forward before the residual (ForceError's
      F_expected, the convention of the measured wrench F_Tc_B: the contact wrench on the tool
      the controller should produce), or zeros when the controller takes none.
    - ``phase``: (2,) [s, u], the skill's phase and phase velocity.
    - ``F_Tc_B_feedforward``: (6,) the same wrench with R(s) (N, in base) added to its force.

    `residual` is a callable s -> (3,) (a PhaseProfile's `at`), evaluated whenever the 500 Hz
    controller reads the output: the DMP's phase is a function of time, so R(s) follows it
    between the skill's 50 Hz samples (F_expected is held over them, ForceError's sampling).
    No state of its own.
    """

    def __init__(self, residual):
        super().__init__()
        self._residual = residual
        self._F_port = self.DeclareVectorInputPort("F_expected", 6)
        self._phase_port = self.DeclareVectorInputPort("phase", 2)
        tickets = {self.input_port_ticket(p.get_index()) for p in (self._F_port, self._phase_port)}
        self.DeclareVectorOutputPort("F_Tc_B_feedforward", 6, self._calc_feedforward, prerequisites_of_calc=tickets)

    def residual(self, s: float) -> np.ndarray:
        """(3,) N in base at the phase s."""
        return np.asarray(self._residual(float(s)), float).reshape(3)

    def _calc_feedforward(self, context, output):
        F = np.array(self._F_port.Eval(context), dtype=float)
        F[:3] += self.residual(self._phase_port.Eval(context)[0])
        output.SetFromVector(F)
