"""FeedbackCoupling: the learned force-feedback model as a 50 Hz discrete Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, ValueProducer

from drake_polish.errors import InputError
from drake_polish.feedback.inference import NumpyFeedback
from drake_polish.sim.safety import coupling_limit_flags, limit_coupling
from drake_polish.sim.systems.leaf import LeafSystem
from drake_polish.sim.systems.sampling import sample_due, sample_index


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
      drake_polish.sim.safety.limit_coupling: |C - C_prev| <= max_rate * period and
      |C| <= max_norm (SafetyConfig.max_coupling_rate, max_coupling_norm; inf: none).
    - ``fault_count`` (1): number of updates skipped because an input (or the model's
      output) was NaN or infinite; such an update holds the last output and model memory.
    - ``limit_count`` (2): updates whose output the size bound, and the rate bound, changed.

    Discrete state, updated every ``period`` s from t = 0: the model's recurrent memory
    (PMDRNN: GRU memory h, C_{t-1}, C_{t-2}; none for PMNN and the linear model), the held
    output C (zero before the first update), the fault and limit counts and the next update's
    index. The model's own memory keeps its unclamped outputs (the fed-back C_{t-1}, C_{t-2}
    are the model's predictions, as in training); the clamp only bounds what the skill
    receives. In the tick of an update (t_k, systems/sampling.py) the outputs are already the
    update's result from the dF and phase of t_k, so the DMP's step at t_k uses C_k =
    model(dF_k, s_k, u_k): the pairing of the training data, with no delay from the
    diagram's structure (a real latency is an explicit delay in front of it).

    `model` is a numpy model (feedback.inference.load_feedback(path)): no torch per step.
    """

    def __init__(
        self,
        model: NumpyFeedback,
        period: float = 0.02,
        coupling_limit: float = np.inf,
        max_norm: float = np.inf,
        max_rate: float = np.inf,
    ):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0 (got {period})")
        if not coupling_limit > 0:
            raise ValueError(f"coupling_limit must be > 0 (got {coupling_limit})")
        if not (max_norm > 0 and max_rate > 0):
            raise ValueError(f"max_norm and max_rate must be > 0 (got {max_norm}, {max_rate})")
        learned = getattr(model, "period_s", None)  # an integral's rates hold at their own period only
        if learned is not None and abs(learned - period) > 1e-9 * period:
            raise InputError(
                "feedback model",
                f"its output integral was learned at a {learned} s period, this coupling updates every {period} s",
                key="output_integral.period_s",
            )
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
        self._next = self.DeclareDiscreteState(1)  # index of the next update
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_coupling)
        # The state after the latest due update, computed once per tick for the outputs and
        # the update alike.
        self._latest = self.DeclareCacheEntry(
            "latest update",
            ValueProducer(allocate=lambda: AbstractValue.Make(_Update()), calc=self._calc_latest),
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(), self.all_input_ports_ticket()},
        )
        deps = {self._latest.ticket()}
        self.DeclareVectorOutputPort(
            "coupling", 3, lambda c, o: o.SetFromVector(self._latest.Eval(c).C), prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort(
            "fault_count", 1, lambda c, o: o.SetFromVector(self._latest.Eval(c).faults), prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort(
            "limit_count", 2, lambda c, o: o.SetFromVector(self._latest.Eval(c).limited), prerequisites_of_calc=deps
        )

    @property
    def model(self) -> NumpyFeedback:
        return self._model

    def _stored(self, context) -> "_Update":
        x = _Update()
        x.memory = context.get_discrete_state(self._memory).value().copy() if self._memory is not None else np.zeros(0)
        x.C = context.get_discrete_state(self._C).value().copy()
        x.faults = context.get_discrete_state(self._faults).value().copy()
        x.limited = context.get_discrete_state(self._limited).value().copy()
        x.next = context.get_discrete_state(self._next).GetAtIndex(0)
        return x

    def _calc_latest(self, context, value):
        x = self._stored(context)
        t = context.get_time()
        if sample_due(t, self._period, x.next):
            x.next = sample_index(t, self._period) + 1.0
            self._step(context, x)
        value.set_value(x)

    def _step(self, context, x: "_Update") -> None:
        """One update of the model on the current dF and phase, in place on x."""
        dF = self._dF.Eval(context)
        s, u = self._phase.Eval(context)
        C = None
        if np.all(np.isfinite(dF)) and np.isfinite(s) and np.isfinite(u):
            C, memory = self._model.step(dF, s, u, x.memory)
            if not (np.all(np.isfinite(C)) and np.all(np.isfinite(memory))):
                C = None
        if C is None:  # hold output and memory; count the fault
            x.faults = x.faults + 1.0
            return
        C = np.clip(C, -self._limit, self._limit)
        if np.isfinite(self._max_norm) or np.isfinite(self._max_rate):
            C_safe = limit_coupling(C, x.C, self._max_norm, self._max_rate, self._period)
            size, rate = coupling_limit_flags(C, x.C, C_safe, self._max_norm, self._max_rate, self._period)
            x.limited = x.limited + [float(size), float(rate)]
            C = C_safe
        x.C = np.asarray(C, float)
        x.memory = memory

    def _update_coupling(self, context, discrete_state):
        x = self._latest.Eval(context)
        discrete_state.get_mutable_vector(self._C).SetFromVector(x.C)
        discrete_state.get_mutable_vector(self._faults).SetFromVector(x.faults)
        discrete_state.get_mutable_vector(self._limited).SetFromVector(x.limited)
        discrete_state.get_mutable_vector(self._next).SetAtIndex(0, x.next)
        if self._memory is not None:
            discrete_state.get_mutable_vector(self._memory).SetFromVector(x.memory)
        return EventStatus.Succeeded()


class _Update:
    """FeedbackCoupling's state after one update: memory, C, fault and limit counts, next index."""

    def __init__(self):
        self.memory = np.zeros(0)
        self.C = np.zeros(3)
        self.faults = np.zeros(1)
        self.limited = np.zeros(2)
        self.next = 0.0
