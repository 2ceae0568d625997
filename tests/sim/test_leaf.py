"""The project's LeafSystem base (sim/systems/leaf.py): no per-step witness lookup in Python."""

import importlib
import inspect
import pkgutil

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.framework import LeafSystem as DrakeLeafSystem

import drake_polish.sim.systems as systems
from drake_polish.sim.systems.leaf import LeafSystem


def test_every_system_uses_the_base():
    found = []
    for info in pkgutil.iter_modules(systems.__path__):
        module = importlib.import_module(f"{systems.__name__}.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, DrakeLeafSystem) and cls.__module__ == module.__name__:
                found.append(cls)
                assert issubclass(cls, LeafSystem), f"{cls.__name__} derives from pydrake's LeafSystem directly"
    assert len(found) >= 10


class _Counter(LeafSystem):
    def __init__(self):
        super().__init__()
        self.x = self.DeclareDiscreteState(1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.001, 0.0, self._update)

    def _update(self, context, state):
        v = context.get_discrete_state(self.x).value()
        state.get_mutable_discrete_state().get_mutable_vector(self.x).SetFromVector(v + 1.0)


def test_the_base_simulates_without_witnesses():
    builder = DiagramBuilder()
    counter = builder.AddSystem(_Counter())
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.0105)  # unrestricted updates at 0, 1, ..., 10 ms
    ctx = counter.GetMyContextFromRoot(sim.get_context())
    np.testing.assert_array_equal(ctx.get_discrete_state(counter.x).value(), [11.0])
