"""FeedbackCoupling: the learned force-feedback model as a 50 Hz discrete Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from drake_polish.feedback.inference import NumpyFeedback
from drake_polish.safety import coupling_limit_flags, limit_coupling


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
        - limit_count

    - ``dF`` (6): F_measured - F_expected(s), [fx, fy, fz, tx, ty, tz], N and N m, at the
      tcp, expressed in ``base``.
    - ``phase`` (2): [s, u], the DMP's phase and phase velocity (dimensionless).
    - ``coupling`` (3): C, the position coupling term in the units of the transformation
      system's right-hand side (m/s^2 scaled by tau^2, as the forcing term), in ``base``;
      each component clamped to [-coupling_limit, coupling_limit], then bounded by
      drake_polish.safety.limit_coupling: |C - C_prev| <= max_rate * period and
      |C| <= max_norm (SafetyConfig.max_coupling_rate, max_coupling_norm; inf: none).
    - ``fault_count`` (1): number of updates skipped because an input (or the model's
      output) was NaN or infinite; such an update holds the last output and model memory.
    - ``limit_count`` (2): updates whose output the size bound, and the rate bound, changed.

    Discrete state, updated every ``period`` s from t = 0: the model's recurrent memory
    (PMDRNN: GRU memory h, C_{t-1}, C_{t-2}; none for PMNN and the linear model), the held
    output C (zero before the first update) and the fault count. The model's own memory keeps
    its unclamped outputs (the fed-back C_{t-1}, C_{t-2} are the model's predictions, as in
    training); the clamp only bounds what the skill receives.

    `model` is a numpy model (feedback.inference.load_feedback(path)): no torch per step.
    """

    def __init__(self, model: NumpyFeedback, period: float = 0.02, coupling_limit: float = np.inf,
                 max_norm: float = np.inf, max_rate: float = np.inf):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        if not coupling_limit > 0:
            raise ValueError(f"coupling_limit must be > 0 (got {coupling_limit})")
        if not (max_norm > 0 and max_rate > 0):
            raise ValueError(f"max_norm and max_rate must be > 0 (got {max_norm}, {max_rate})")
        self._model = model
        self._limit = float(coupling_limit)
        self._period = float(period)
        self._max_norm, self._max_rate = float(max_norm), float(max_rate)
        self._dF = self.DeclareVectorInputPort("dF", 6)
        self._phase = self.DeclareVectorInputPort("phase", 2)
        self._n_memory = model.state_size
        self._memory = None
        if self._n_memory > 0:
            self._memory = self.DeclareDiscreteState(BasicVector(model.initial_state()))
        self._C = self.DeclareDiscreteState(3)
        self._faults = self.DeclareDiscreteState(1)
        self._limited = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_coupling)
        self.DeclareStateOutputPort("coupling", self._C)
        self.DeclareStateOutputPort("fault_count", self._faults)
        self.DeclareStateOutputPort("limit_count", self._limited)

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
        C = np.clip(C, -self._limit, self._limit)
        if np.isfinite(self._max_norm) or np.isfinite(self._max_rate):
            C_prev = context.get_discrete_state(self._C).value()
            C_safe = limit_coupling(C, C_prev, self._max_norm, self._max_rate, self._period)
            size, rate = coupling_limit_flags(C, C_prev, C_safe, self._max_norm, self._max_rate, self._period)
            if size or rate:
                counts = context.get_discrete_state(self._limited).value() + [float(size), float(rate)]
                discrete_state.get_mutable_vector(self._limited).SetFromVector(counts)
            C = C_safe
        discrete_state.get_mutable_vector(self._C).SetFromVector(C)
        if self._memory is not None:
            discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)
        return EventStatus.Succeeded()
