"""FeedbackCoupling: the learned force-feedback model as a 50 Hz discrete Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from drake_polish.feedback.inference import NumpyFeedback


class FeedbackCoupling(LeafSystem):
    """The coupling term C of the position DMP from the force error, by a feedback model.

    .. pydrake_system::

        name: FeedbackCoupling
        input_ports:
        - dF
        - phase
        output_ports:
        - coupling
        - fault_count

    - ``dF`` (6): F_measured - F_expected(s), [fx, fy, fz, tx, ty, tz], N and N m, at the
      tcp, expressed in ``base``.
    - ``phase`` (2): [s, u], the DMP's phase and phase velocity (dimensionless).
    - ``coupling`` (3): C, the position coupling term in the units of the transformation
      system's right-hand side (m/s^2 scaled by tau^2, as the forcing term), in ``base``;
      each component clamped to [-coupling_limit, coupling_limit].
    - ``fault_count`` (1): number of updates skipped because an input (or the model's
      output) was NaN or infinite; such an update holds the last output and model memory.

    Discrete state, updated every ``period`` s from t = 0: the model's recurrent memory
    (PMDRNN: GRU memory h, C_{t-1}, C_{t-2}; none for PMNN and the linear model), the held
    output C (zero before the first update) and the fault count. The model's own memory keeps
    its unclamped outputs (the fed-back C_{t-1}, C_{t-2} are the model's predictions, as in
    training); the clamp only bounds what the skill receives.

    `model` is a numpy model (feedback.inference.load_feedback(path)): no torch per step.
    """

    def __init__(self, model: NumpyFeedback, period: float = 0.02, coupling_limit: float = np.inf):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        if not coupling_limit > 0:
            raise ValueError(f"coupling_limit must be > 0 (got {coupling_limit})")
        self._model = model
        self._limit = float(coupling_limit)
        self._dF = self.DeclareVectorInputPort("dF", 6)
        self._phase = self.DeclareVectorInputPort("phase", 2)
        self._n_memory = model.state_size
        self._memory = None
        if self._n_memory > 0:
            self._memory = self.DeclareDiscreteState(BasicVector(model.initial_state()))
        self._C = self.DeclareDiscreteState(3)
        self._faults = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_coupling)
        self.DeclareStateOutputPort("coupling", self._C)
        self.DeclareStateOutputPort("fault_count", self._faults)

    @property
    def model(self) -> NumpyFeedback:
        return self._model

    def _update_coupling(self, context, discrete_state):
        dF = self._dF.Eval(context)
        s, u = self._phase.Eval(context)
        memory = (context.get_discrete_state(self._memory).value()
                  if self._memory is not None else np.zeros(0))
        C = None
        if np.all(np.isfinite(dF)) and np.isfinite(s) and np.isfinite(u):
            C, memory = self._model.step(dF, s, u, memory)
            if not (np.all(np.isfinite(C)) and np.all(np.isfinite(memory))):
                C = None
        if C is None:  # hold output and memory; count the fault
            faults = context.get_discrete_state(self._faults).GetAtIndex(0)
            discrete_state.get_mutable_vector(self._faults).SetAtIndex(0, faults + 1.0)
            return EventStatus.Succeeded()
        discrete_state.get_mutable_vector(self._C).SetFromVector(np.clip(C, -self._limit, self._limit))
        if self._memory is not None:
            discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)
        return EventStatus.Succeeded()
