"""PathSource: the demonstrator's desired tcp motion (a PolishingPath, sim/demonstrator.py)
as the X_BT_desired, V_BT_desired, A_BT_desired ports the impedance controller reads."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import ValueProducer

from drake_polish.sim.systems.leaf import LeafSystem


class PathSource(LeafSystem):
    """The demonstrator's desired tcp motion: a PolishingPath at constant orientation R_BT, or
    a SurfacePath with its own (its `rotations(t)`: the tool along a curved part's normal).

    .. pydrake_system::

        name: PathSource
        input_ports:
        output_ports:
        - X_BT_desired
        - V_BT_desired
        - A_BT_desired

    X_BT_desired: RigidTransform (base); V_BT_desired, A_BT_desired: (6,) [w; v] / [alpha; a]
    in base (w = alpha = 0 at constant orientation). The pass time is time - t_start (held at
    the start before it, at the end after it). `path` is a demonstrator.PolishingPath
    (anything whose sample(t) gives p, v, a of shape (n, 3)); one with a `rotations(t)`
    (R (n, 3, 3), w, alpha (n, 3)) sets the orientation, and R_BT is then unused.
    """

    def __init__(self, path, R_BT, t_start: float = 0.0):
        super().__init__()
        self._path = path
        self._R_BT = RotationMatrix(R_BT)
        self._t_start = float(t_start)
        self._zero = np.zeros(3)
        self._rotations = getattr(path, "rotations", None)
        # One path evaluation per time serves all three outputs (the controller reads them
        # together at 500 Hz): (p, v, a, R, w, alpha).
        zero = self._zero
        self._cache = self.DeclareCacheEntry(
            "sample",
            ValueProducer(
                allocate=lambda: AbstractValue.Make((zero,) * 3 + (self._R_BT, zero, zero)), calc=self._calc_sample
            ),
            {self.time_ticket()},
        )
        ticket = {self._cache.ticket()}
        self.DeclareAbstractOutputPort(
            "X_BT_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_X, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort("V_BT_desired", 6, self._calc_V, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("A_BT_desired", 6, self._calc_A, prerequisites_of_calc=ticket)

    def _calc_sample(self, context, value):
        t = context.get_time() - self._t_start
        p, v, a = self._path.sample(t)
        if self._rotations is None:
            value.set_value((p[0], v[0], a[0], self._R_BT, self._zero, self._zero))
            return
        R, w, alpha = self._rotations(t)
        value.set_value((p[0], v[0], a[0], RotationMatrix(R[0]), w[0], alpha[0]))

    def _calc_X(self, context, output):
        sample = self._cache.Eval(context)
        output.get_mutable_value().set(sample[3], sample[0])

    def _calc_V(self, context, output):
        sample = self._cache.Eval(context)
        output.SetFromVector(np.concatenate([sample[4], sample[1]]))

    def _calc_A(self, context, output):
        sample = self._cache.Eval(context)
        output.SetFromVector(np.concatenate([sample[5], sample[2]]))
