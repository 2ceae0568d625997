"""Canonical system and radial basis functions: the one place the phase kernels live.

The same kernels serve the DMP forcing term (paper eqs. 6-10) and the feedback models'
phase-modulated layer (G_i(s, u), paper eq. 17): import them from here.

Canonical system: tau * ds/dt = -alpha_s * s, s(0) = 1, so s(t) = exp(-alpha_s t / tau).
Phase velocity u := -tau * ds/dt = alpha_s * s (dimensionless; it vanishes as the movement
ends, and so does every phase-modulated term).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def phase(t, tau: float, alpha_s: float):
    """s(t) = exp(-alpha_s t / tau); t in s, any shape."""
    return np.exp(-alpha_s * np.asarray(t, dtype=float) / tau)


def phase_velocity(s, alpha_s: float):
    """u = -tau ds/dt = alpha_s * s."""
    return alpha_s * np.asarray(s, dtype=float)


@dataclass(frozen=True)
class PhaseKernels:
    """M Gaussian kernels psi_i(s) = exp(-h_i (s - c_i)^2) in phase space.

    Centres are evenly spaced in time over [0, tau] (so c_i = exp(-alpha_s * i / (M - 1)),
    denser in s late in the movement); widths follow paper eq. 10 applied to the actual
    spacing: h_i = 1 / (2 (c_{i+1} - c_i)^2), h_M = h_{M-1}.
    """

    centres: np.ndarray  # (M,)
    widths: np.ndarray  # (M,)

    @classmethod
    def evenly_in_time(cls, n_basis: int, alpha_s: float) -> "PhaseKernels":
        if n_basis < 2:
            raise ValueError(f"n_basis must be >= 2 (got {n_basis})")
        centres = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
        spacing = np.diff(centres)
        widths = np.empty(n_basis)
        widths[:-1] = 1.0 / (2.0 * spacing**2)
        widths[-1] = widths[-2]
        return cls(centres=centres, widths=widths)

    @property
    def n_basis(self) -> int:
        return self.centres.shape[0]

    def activations(self, s) -> np.ndarray:
        """psi(s): (..., M) for s of shape (...)."""
        s = np.asarray(s, dtype=float)[..., None]
        return np.exp(-self.widths * (s - self.centres) ** 2)

    def normalized(self, s) -> np.ndarray:
        """psi_i(s) / sum_j psi_j(s): (..., M).

        Computed as a softmax of the log-activations: exact where the plain quotient is
        finite, and still a partition of unity where every psi_i underflows (past tau, s is
        far below the last centre). An epsilon in the denominator would instead make the
        forcing term and the phase-modulated layer vanish there.
        """
        s = np.asarray(s, dtype=float)[..., None]
        log_psi = -self.widths * (s - self.centres) ** 2
        psi = np.exp(log_psi - log_psi.max(axis=-1, keepdims=True))
        return psi / psi.sum(axis=-1, keepdims=True)

    def forcing_features(self, s) -> np.ndarray:
        """psi_i(s) / sum_j psi_j(s) * s: the regressors of the forcing term, (..., M)."""
        return self.normalized(s) * np.asarray(s, dtype=float)[..., None]

    def phase_modulation(self, s, u) -> np.ndarray:
        """G_i(s, u) = psi_i(s) / sum_j psi_j(s) * u (paper eq. 17), (..., M)."""
        return self.normalized(s) * np.asarray(u, dtype=float)[..., None]
