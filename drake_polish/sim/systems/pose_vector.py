"""PoseVector: a RigidTransform port as a [p, q] vector, so that a pose can be logged."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drake_polish.sim.systems.leaf import LeafSystem


class PoseVector(LeafSystem):
    """RigidTransform -> [p (3), q (4) [w, x, y, z]] for logging.

    .. pydrake_system::

        name: PoseVector
        input_ports:
        - X
        output_ports:
        - pose
    """

    def __init__(self):
        super().__init__()
        self._X = self.DeclareAbstractInputPort("X", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        X = self._X.Eval(context)
        output.SetFromVector(np.concatenate([X.translation(), X.rotation().ToQuaternion().wxyz()]))
