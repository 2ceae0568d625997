"""The Cartesian DMP's discretisation (dmp/cartesian.py): the one integrator the rollout,
`step`, the LeafSystem, the fit, the target coupling and the feedback surrogate all share
(`leapfrog`, `kick`), its inverse on a sampled trajectory (`scheme_derivatives`) and the
Savitzky-Golay smoothing a recorded pose may take before it (`smooth`). Central differences /
leapfrog with the damping at the step's own time:

    a_k = (alpha beta (g - y_k) - alpha tau v_k + f(s_k) + C_k) / tau^2,
    v_k = v_{k-1/2} + h_{k-1} a_k               (h_{k-1} = dt_{k-1} / 2; solved for v_k, a_k)
    y_{k+1} = y_k + dt_k v_k + dt_k^2 a_k / 2,  v_{k+1/2} = v_k + dt_k a_k / 2.

f and C are evaluated at the step's start phase s_k = s(t_k): no lead or lag (the scheme is
symmetric, second order, and C_k is what a 50 Hz feedback model provides at t_k). Between
updates the trajectory is the quadratic y_k + v_k r + a_k r^2 / 2, which meets y_{k+1}
exactly. Inverting the same relations gives, for a sampled trajectory,

    a_k = 2 (D+_k - D-_k) / (dt_k + dt_{k-1}),  v_k = D+_k - dt_k a_k / 2   (D+- one-sided
    differences), and C_k = tau^2 a_k - alpha (beta (g - y_k) - tau v_k) - f(s_k),

which is DESIGN.md's target coupling formula with the derivatives the integrator implies, so
a rollout with coupling C(t) gives back C(t) to rounding error. The fit uses the same
derivatives with C = 0, so a rollout at the demonstration's sample times reproduces it up to
the regression residual. k = 0 uses the rest start (v_0 given, no pending half step).
The scheme needs dt sqrt(alpha beta) / tau < 2 for stability; dt above a quarter of that
(0.5) is refused (tau > 0.48 s at 50 Hz with alpha = 48).
"""

from __future__ import annotations

import numpy as np


def scheme_derivatives(t: np.ndarray, y: np.ndarray, v0=0.0):
    """(v, a) at every sample implied by the integrator for the sampled trajectory y (n, d).

    v0 is the velocity at t[0] (the DMP starts from rest: 0). The last sample's (v, a) is not
    determined by the samples (it acts only after them) and repeats the previous one.
    """
    dt = np.diff(t)[:, None]
    d = np.diff(y, axis=0) / dt  # D+_k = d[k], D-_k = d[k-1]
    n = y.shape[0]
    v = np.empty_like(y)
    a = np.empty_like(y)
    a[1:-1] = 2.0 * (d[1:] - d[:-1]) / (dt[1:] + dt[:-1])
    v[1:-1] = d[1:] - 0.5 * dt[1:] * a[1:-1]
    v[0] = v0
    a[0] = 2.0 * (d[0] - v[0]) / dt[0]
    if n > 1:
        v[-1], a[-1] = v[-2], a[-2]
    return v, a


def leapfrog(y, v_minus, h, f, c, g, alpha, ab, tau, dt):
    """One step of the shared integrator from (y_k, v_{k-1/2}) with the pending half step h:
    returns (y_{k+1}, v_{k+1/2}, v_k, a_k); numpy arrays or torch tensors alike. The next
    step's h is dt / 2."""
    v, a = kick(y, v_minus, h, f, c, g, alpha, ab, tau)
    return y + dt * v + (0.5 * dt * dt) * a, v + (0.5 * dt) * a, v, a


def kick(y, v_minus, h, f, c, g, alpha, ab, tau):
    """One step's (v_k, a_k) of the shared integrator: solves
    a = (ab (g - y) - alpha tau v + f + c) / tau^2 with v = v_minus + h a (all (6,) or (..., 6))."""
    force = ab * (g - y) + f + c
    tau2 = tau * tau
    v = (v_minus + (h / tau2) * force) / (1.0 + (h / tau) * alpha)
    a = (force - (alpha * tau) * v) / tau2
    return v, a


def smooth(t: np.ndarray, y: np.ndarray, half_window: float, degree: int = 3) -> np.ndarray:
    """Savitzky-Golay smoothing of y (n, d) along time: a local least-squares polynomial of
    `degree` over +-half_window s (uniform sampling assumed), evaluated at each sample; the
    first and last windows' polynomials serve the ends. A cubic keeps positions, velocities and
    accelerations of smooth motion unbiased (a Gaussian of sigma shifts y by ~sigma^2 ydd / 2,
    5 mm for sigma = 60 ms at 3 m/s^2), while averaging measurement noise before the second
    differences of the target coupling. half_window <= 0 returns y unchanged.
    """
    if not half_window or half_window <= 0.0:
        return y
    n = y.shape[0]
    dt = float(np.mean(np.diff(t)))
    r = min(int(round(half_window / dt)), (n - 1) // 2)
    if r < 1 or 2 * r + 1 <= degree:
        return y
    x = np.arange(-r, r + 1, dtype=float)
    V = np.vander(x, degree + 1, increasing=True)  # (2r+1, degree+1)
    P = np.linalg.pinv(V)  # polynomial coefficients from a window
    out = np.empty_like(y)
    # Interior: the fitted polynomial's value at the centre is a fixed convolution.
    k = P[0][::-1]
    for j in range(y.shape[1]):  # a loop over (at most 6) channels, not over samples
        out[r : n - r, j] = np.convolve(y[:, j], k, mode="valid")
    # Ends: evaluate the first / last window's polynomial at its off-centre samples.
    E = V @ P  # (2r+1, 2r+1): window values -> fitted values at every window position
    out[:r] = (E @ y[: 2 * r + 1])[:r]
    out[n - r :] = (E @ y[n - 2 * r - 1 :])[r + 1 :]
    return out
