"""Iterative learning control (ILC) of the DMP's coupling term, per environment: the ceiling
of the DMP + coupling structure, not a controller that generalises.

A trial runs the skill with a phase-indexed coupling C_j(s) replayed feed-forward
(`PhaseCoupling`, in FeedbackCoupling's slot); its normal-force error e_j = F_n - F_n_expected
(> 0: pressing too hard) gives the next coupling (Gams et al., T-RO 2014, form C <- C + L Q e):

    dy_j    = gamma * ramp(t) * Q(e_j) / k_eff * n        (m, along the plate normal n)
    C_j+1   = C_j + coupling_of_offset(dmp, t, dy_j)

- `coupling_of_offset` is the transformation system's exact discrete inverse (the skill's own
  CartesianDmp.target_coupling, so the DMP's commanded path moves by exactly dy: the DMP's
  lag is inverted, not learned).
- k_eff = K_imp k_c / (K_imp + k_c): the commanded path's offset along n against the force,
  the impedance's stiffness in series with the felt's (`effective_stiffness`).
- Q is zero-phase and its frequency response non-negative: a triangular window (two centred
  moving averages of half the width), Q(w) = sinc^2 in [0, 1].
- ramp(t) takes the update in smoothly over the first `ramp_s`: the DMP starts at rest at
  the skill's start, and an offset there would ask it for a step.

Why it converges (the stability argument for the chosen Q, L): to first order in dy the
force responds as dF_n = -k_eff P(w) n.dy with P the impedance + contact response normalised to
1 at low frequency, so the error map of one trial is e_j+1 = (1 - gamma P Q) e_j. Where
P ~ 1 (the impedance's closed loop is ~10x faster than Q's pass band, < ~2 Hz), the factor
|1 - gamma Q(w)| is < 1 for 0 < gamma < 2 and every w with Q(w) > 0 (Q is real and in
[0, 1]): each trial multiplies the error's learnable part by at most max(|1 - gamma|, 1 -
gamma Q(w)); what Q stops (above ~2 Hz: runout ripple, noise) is left as it is. gamma = 0.8
gives 0.2 per trial in the pass band; gamma > 2 diverges (tests/feedback/test_ilc.py shows
both on a linear surrogate of the loop).

The residual variant (`IlcConfig.residual`, the method `ilc_residual`): the start ramp leaves
the first ~0.5 s to what the coupling cannot move (the ceiling's trials left 0.8-0.9 N RMS in
[0, 1 s] on two environments). There a task-space residual beside the coupling term (Davchev
et al., "Residual learning from demonstration", RA-L 2022) takes the share the ramp withholds:
a phase-indexed force R(s) added to the impedance controller's force feed-forward,

    R_j+1   = R_j - gamma * (1 - ramp(t)) * Q(e_j) / share * n     (N, in base)

with share = k_c / (K_imp + k_c), the contact force a unit of feed-forward adds
(`feedforward_share`; under the impedance's normal stiffness a feed-forward f is the pose offset
f / K_imp along n, without the damping's share of its rate). Coupling and residual together
remove gamma Q(e) at every sample, so the error map and its bound are the coupling's alone.

Settings (IlcConfig) come from the two ILC probes before this module (shared/DESIGN.md,
"ILC probes": gamma 0.8, k_c ~ 28 kN/m the felt's tangent stiffness at the 22.5 N working
point, a 0.5 s smoothing), chosen before any study ran on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_polish.errors import InputError


@dataclass
class IlcConfig:
    """The learning law's settings (see the module docstring)."""

    iterations: int = 4  # trials after the first (nominal) one
    gain: float = 0.8  # gamma: the share of the smoothed error removed per trial
    contact_stiffness: float = 28_000.0  # N/m, k_c: the felt's tangent stiffness near 22.5 N
    smoothing_s: float = 0.5  # s, the support of Q's triangular window
    ramp_s: float = 0.5  # s, the update's smooth take-in after the skill's start
    residual: bool = False  # also a feed-forward force residual where the ramp withholds the coupling

    def validate(self, source="ilc config") -> None:
        if int(self.iterations) < 1:
            raise InputError(source, f"iterations must be >= 1 (got {self.iterations})", key="iterations")
        if not 0.0 < float(self.gain) < 2.0:
            raise InputError(source, f"gain must be in (0, 2): the error map's factor (got {self.gain})", key="gain")
        for key in ("contact_stiffness", "smoothing_s"):
            if not float(getattr(self, key)) > 0.0:
                raise InputError(source, f"{key} must be > 0 (got {getattr(self, key)})", key=key)
        if float(self.ramp_s) < 0.0:
            raise InputError(source, f"ramp_s must be >= 0 (got {self.ramp_s})", key="ramp_s")


def effective_stiffness(k_impedance: float, k_contact: float) -> float:
    """N/m: the commanded offset against the contact force, impedance and felt in series."""
    return float(k_impedance) * float(k_contact) / (float(k_impedance) + float(k_contact))


def feedforward_share(k_impedance: float, k_contact: float) -> float:
    """The contact force a unit of the controller's force feed-forward adds (static; the
    impedance and the felt share the push as springs in parallel on the tool)."""
    return float(k_contact) / (float(k_impedance) + float(k_contact))


def triangular_smoothing(x: np.ndarray, dt: float, support_s: float) -> np.ndarray:
    """Q: x (n, ...) smoothed by a centred triangular window of `support_s` (two centred
    moving averages of half the support; zero phase, frequency response sinc^2 >= 0). The
    ends are averaged over the samples there are (no padding with zeros)."""
    x = np.asarray(x, dtype=float)
    width = max(1, int(round(0.5 * support_s / dt)))
    if width % 2 == 0:
        width += 1  # an odd box is centred on its sample
    box = np.ones(width)
    out = x
    for _ in range(2):
        ones = np.convolve(np.ones(x.shape[0]), box, mode="same")
        out = np.apply_along_axis(lambda c: np.convolve(c, box, mode="same"), 0, out) / (
            ones.reshape((-1,) + (1,) * (x.ndim - 1))
        )
    return out


def start_ramp(t: np.ndarray, ramp_s: float) -> np.ndarray:
    """(n,) 0 -> 1 over [t0, t0 + ramp_s] (half a cosine), 1 after."""
    t = np.asarray(t, dtype=float)
    if ramp_s <= 0.0:
        return np.ones_like(t)
    x = np.clip((t - t[0]) / ramp_s, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def coupling_of_offset(dmp, t: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """(n, 3): the coupling that moves the DMP's position path by dy (n, 3) from rest at t0,
    by the transformation system's exact discrete inverse (the C of a path is affine in it,
    so the difference of two inverses is the offset's own)."""
    t = np.asarray(t, dtype=float)
    dy = np.asarray(dy, dtype=float)
    return dmp.target_coupling(t, dy) - dmp.target_coupling(t, np.zeros_like(dy))


def force_error(F_n: np.ndarray, F_n_expected: np.ndarray) -> np.ndarray:
    """(n,) e = F_n - F_n_expected, zero where the sensor has not read yet (F_n exactly 0)."""
    F_n = np.asarray(F_n, dtype=float)
    return np.where(F_n != 0.0, F_n - np.asarray(F_n_expected, dtype=float), 0.0)


def ilc_update(
    dmp, t: np.ndarray, C: np.ndarray, e: np.ndarray, n_B: np.ndarray, k_eff: float, config: IlcConfig
) -> np.ndarray:
    """C_j+1 (n, 3) from the trial's coupling C_j (n, 3) and normal-force error e_j (n,) on
    its samples t (n,); n_B the plate normal (out of the plate) in base, (3,), or a curved part's
    local normal at each sample, (n, 3)."""
    t = np.asarray(t, dtype=float)
    taken = start_ramp(t, config.ramp_s)
    dy = (config.gain * taken * _smoothed(t, e, config) / k_eff)[:, None] * np.asarray(n_B, dtype=float)
    return np.asarray(C, dtype=float) + coupling_of_offset(dmp, t, dy)


def residual_update(
    t: np.ndarray, R: np.ndarray, e: np.ndarray, n_B: np.ndarray, share: float, config: IlcConfig
) -> np.ndarray:
    """R_j+1 (n, 3), N in base: the trial's feed-forward residual R_j (n, 3) corrected where
    the start ramp withholds the coupling's update (the module docstring); e, n_B as in
    ilc_update, share = feedforward_share."""
    t = np.asarray(t, dtype=float)
    withheld = 1.0 - start_ramp(t, config.ramp_s)
    dR = (-config.gain * withheld * _smoothed(t, e, config) / share)[:, None] * np.asarray(n_B, dtype=float)
    return np.asarray(R, dtype=float) + dR


def _smoothed(t: np.ndarray, e: np.ndarray, config: IlcConfig) -> np.ndarray:
    """Q(e) on the trial's samples t (their median step), the one smoothing both updates use."""
    return triangular_smoothing(e, float(np.median(np.diff(t))), config.smoothing_s)


class PhaseProfile:
    """A (3,) quantity of the skill's phase, replayed from samples (s, X) by linear
    interpolation in s: a trial's coupling or its feed-forward residual."""

    def __init__(self, s, X):
        s, X = np.asarray(s, dtype=float), np.asarray(X, dtype=float)
        if s.ndim != 1 or X.shape != (s.shape[0], 3):
            raise ValueError(f"{type(self).__name__}: s (n,) and values (n, 3) (got {s.shape}, {X.shape})")
        order = np.argsort(s)  # s falls over the pass; np.interp needs it rising
        self._s, self._X = s[order], X[order]

    def at(self, s) -> np.ndarray:
        """(..., 3) at the phases s (...)."""
        s = np.asarray(s, dtype=float)
        return np.stack([np.interp(s, self._s, self._X[:, j]) for j in range(3)], axis=-1)


class PhaseCoupling(PhaseProfile):
    """C(s) replayed from samples (s, C); dF ignored. The interface of the numpy feedback
    models (feedback.inference), so it fills FeedbackCoupling's slot: a feed-forward coupling
    indexed by the skill's own phase."""

    arch = "phase_coupling"
    state_size = 0

    def initial_state(self, batch_shape=()):
        return np.zeros(tuple(batch_shape) + (0,))

    def step(self, dF, s, u, state):
        return self.at(s), state
