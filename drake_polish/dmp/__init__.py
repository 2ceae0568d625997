"""Cartesian DMPs in pure numpy (no Drake, no torch)."""

from drake_polish.dmp.basis import PhaseKernels, phase, phase_velocity  # noqa: F401
