"""The project's LeafSystem base: pydrake's, without its per-step witness lookup.

After every unrestricted update (the discrete plant steps in one, every 1 ms) the Simulator
asks each system for its witness functions. pydrake's LeafSystem trampoline then looks for a
Python override of DoGetWitnessFunctions; pybind11 caches a "not overridden" verdict only
when the attribute it finds is a C++ function, and LeafSystem has no such attribute, so the
lookup (a failing getattr: an AttributeError made and cleared) is repeated for every Python
system at every plant step: ~0.6 us each warm, 3-4 % of the closed loop after the contact
step. A builtin (C++) function under that name is cached as "not overridden" once per class,
and the C++ default (no witness functions) runs, as before. Never called: a system that
needs witness functions overrides the method in Python, as pydrake documents.
"""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem as _DrakeLeafSystem


class LeafSystem(_DrakeLeafSystem):
    """pydrake's LeafSystem, with no witness functions looked up in Python (module docstring)."""

    # Any C++ function marks the override as absent (pybind11's inactive-override cache).
    DoGetWitnessFunctions = len
