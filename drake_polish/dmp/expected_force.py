"""Expected force profile F_expected(s): the nominal demonstration's wrench as a function of phase.

F_expected(s) = sum_i w_i psi_i(s) / sum_j psi_j(s), with the skill's own phase kernels
(basis.PhaseKernels: the same kernels as the forcing term, without the forcing term's factor s,
since the contact force does not vanish as the movement ends). Fitted by ridge regression,
evaluated by phase, so it follows the skill under temporal scaling; past tau it holds its
end value. Wrenches are
[fx, fy, fz, tx, ty, tz] (N, N m) in base, the project's boundary order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_polish.dmp.basis import PhaseKernels, phase
from drake_polish.dmp.checks import check_array, check_times
from drake_polish.errors import InputError


@dataclass(frozen=True)
class ExpectedForce:
    """F_expected(s) -> (..., 6) for phase s of shape (...)."""

    kernels: PhaseKernels
    weights: np.ndarray  # (M, 6)

    @classmethod
    def fit(
        cls,
        t,
        wrench,
        kernels: PhaseKernels,
        tau: float,
        alpha_s: float,
        regularization: float = 1e-8,
        source: str = "nominal demonstration",
    ) -> "ExpectedForce":
        """t (n,) s from the skill's start (phase s(t - t[0]) with the skill's tau, alpha_s);
        wrench (n, 6). Use `for_skill` to take kernels, tau and alpha_s from a CartesianDmp."""
        t = check_times(t, source)
        w = check_array(wrench, (6,), t.shape[0], "wrench", source)
        if not (np.isfinite(tau) and tau > 0):
            raise InputError(source, f"must be > 0 (got {tau})", key="tau")
        X = kernels.normalized(phase(t - t[0], tau, alpha_s))
        A = X.T @ X
        lam = regularization * float(np.trace(A)) / A.shape[0]
        weights = np.linalg.solve(A + lam * np.eye(A.shape[0]), X.T @ w)
        return cls(kernels=kernels, weights=weights)

    @classmethod
    def for_skill(
        cls, dmp, t, wrench, regularization: float | None = None, source: str = "nominal demonstration"
    ) -> "ExpectedForce":
        """Fits with the skill's kernels, tau and alpha_s (and its regularization by default)."""
        reg = dmp.regularization if regularization is None else regularization
        return cls.fit(t, wrench, dmp.kernels, dmp.tau, dmp.alpha_s, reg, source)

    def __call__(self, s) -> np.ndarray:
        # Outside the kernels' span (past tau) hold the end value: the normalised kernels would
        # otherwise fall to 0 once every kernel underflows (~7 spacings past the last centre),
        # and a skill run past tau would "expect" no contact force.
        c = self.kernels.centres
        s = np.clip(np.asarray(s, dtype=float), c.min(), c.max())
        return self.kernels.normalized(s) @ self.weights

    def to_arrays(self) -> dict:
        return dict(weights=self.weights, centres=self.kernels.centres, widths=self.kernels.widths)

    @classmethod
    def from_arrays(cls, arrays, source="skill") -> "ExpectedForce":
        for key in ("weights", "centres", "widths"):
            if key not in arrays:
                raise InputError(source, f"missing array 'expected_force.{key}'")
        c = np.asarray(arrays["centres"], dtype=float)
        w = np.asarray(arrays["widths"], dtype=float)
        W = np.asarray(arrays["weights"], dtype=float)
        if c.ndim != 1 or w.shape != c.shape or W.shape != (c.shape[0], 6):
            raise InputError(source, f"expected_force arrays have inconsistent shapes {c.shape}, {w.shape}, {W.shape}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(w)) and np.all(np.isfinite(W))):
            raise InputError(source, "expected_force arrays contain NaN or inf")
        return cls(kernels=PhaseKernels(centres=c, widths=w), weights=W)
