"""A linear surrogate of the closed loop, to fine-tune a feedback model on the force error it
leaves (TrainingConfig.experimental.surrogate; not the paper's method).

Why: the paper's pairs are open loop (the nominal run's dF, the demonstrator's C), while
deployed the model's own coupling shrinks the dF it reads (config.py,
ExperimentalTrainingConfig.closed_loop_residual). Here the model runs inside a model of that
loop and is trained by BPTT on the force error that is left, the objective the skill is
judged by; a recurrent model may then learn the integral-like action no pair teaches
(Sutanto et al. fine-tune feedback models on the real loop by reinforcement learning; this
is the cheap, model-based counterpart).

The surrogate, per episode (50 Hz samples k):

    y_k   = D(C_0 .. C_{k-1})           the DMP's position response to the coupling: the
                                        transformation system with f = 0, g = 0 (it is
                                        linear), in the skill's own discretisation
                                        (dmp.scheme.leapfrog)
    dF_k  = dF_nom_k + y_k @ K_G        the force error the model reads at k
    C_k   = model(dF_k, s_k, u_k, memory)

dF_nom is the episode's dF (the nominal run, no feedback). K_G (3, 6) (N or N m per m: the
impedance controller and the felt in series) is identified by least squares on the training
episodes, where the demonstrator's correction removes the nominal run's error:
dF_nom + D(C*) @ K_G ~ 0 (the demonstrator's own force error is ~0.02 N). The r2 of that fit
says how linear the loop is (experiments/replay_target.py checks it in Drake). Like the
Drake loop (sim/systems/sampling.py), the model's C_k acts on the DMP's step k; `delay`
samples more model a configured latency (scenario skill.coupling_delay_samples).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from drake_polish.dmp.scheme import leapfrog
from drake_polish.errors import InputError
from drake_polish.feedback.data import Padded

NORMAL_CHANNEL = 2  # F_z of dF: the plate's normal (up to the sampled tilt), the tracked force


def phase_time_constant(t, s, alpha_s: float, source="episode") -> float:
    """tau of the canonical system s = exp(-alpha_s t / tau), from an episode's samples."""
    t, s = np.asarray(t, dtype=float), np.asarray(s, dtype=float)
    ok = s > 0
    if ok.sum() < 2 or not np.all(np.isfinite(s[ok])) or not s[ok][0] > s[ok][-1]:
        raise InputError(str(source), "the phase s does not decay over the episode: no DMP time constant", key="s")
    return float(alpha_s * (t[ok][-1] - t[ok][0]) / math.log(s[ok][0] / s[ok][-1]))


def episode_timing(episodes, alpha_s: float) -> tuple[float, float]:
    """(tau, dt) shared by the episodes: the DMP's time constant from each one's phase and the
    sample period; InputError naming the first episode that disagrees."""
    ref = None
    for i, ep in enumerate(episodes):
        where = getattr(ep, "path", None) or f"episodes[{i}]"
        t = np.asarray(ep.t, dtype=float)
        timing = (phase_time_constant(t, ep.s, alpha_s, where), float(np.median(np.diff(t))))
        if ref is None:
            ref = timing
        elif not np.allclose(timing, ref, rtol=1e-3):
            raise InputError(
                where,
                f"tau, dt = {timing[0]:.4g} s, {timing[1]:.4g} s differ from the first "
                f"episode's {ref[0]:.4g} s, {ref[1]:.4g} s: one surrogate loop needs one skill",
            )
    return ref


class DmpResponse:
    """The position deviation y (B, 3) of the transformation system under a coupling, stepped
    one 50 Hz sample at a time; works on numpy arrays and torch tensors alike."""

    def __init__(self, tau: float, alpha: float, dt: float, like):
        self.tau, self.alpha, self.ab, self.dt = tau, alpha, alpha * alpha / 4.0, dt
        self.y = like * 0.0
        self.v_minus = like * 0.0
        self.h = 0.0  # rest start: no pending half step

    def advance(self, C):
        """Applies C over one step; returns y at the next sample."""
        self.y, self.v_minus, _, _ = leapfrog(
            self.y, self.v_minus, self.h, 0.0, C, 0.0, self.alpha, self.ab, self.tau, self.dt
        )
        self.h = 0.5 * self.dt
        return self.y


def dmp_response(C: np.ndarray, tau: float, alpha: float, dt: float) -> np.ndarray:
    """y (..., T, 3): the deviation at each sample under the coupling sequence C (..., T, 3),
    y_k depending on C_0 .. C_{k-1}."""
    C = np.asarray(C, dtype=float)
    D = DmpResponse(tau, alpha, dt, C[..., 0, :])
    y = np.empty_like(C)
    for k in range(C.shape[-2]):
        y[..., k, :] = D.y
        D.advance(C[..., k, :])
    return y


def identify_force_response(C, dF, mask, tau: float, alpha: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(K_G (3, 6), r2 (6,)): least squares of -dF ~ D(C) @ K_G over the masked samples of
    episodes C (E, T, 3), dF (E, T, 6), mask (E, T); r2 per dF channel."""
    y = dmp_response(C, tau, alpha, dt)
    m = np.asarray(mask) > 0
    Y, target = y[m], -np.asarray(dF, dtype=float)[m]
    K_G, *_ = np.linalg.lstsq(Y, target, rcond=None)
    var = target.var(axis=0)
    r2 = 1.0 - (target - Y @ K_G).var(axis=0) / np.where(var > 0, var, 1.0)
    return K_G, r2


def identify_from_episodes(episodes, alpha: float, alpha_s: float, skip_start_s: float = 0.0) -> dict:
    """The surrogate of a set of episodes (objects with t, dF, s, u, C): {"K_G", "r2", "tau",
    "dt", "data"} with K_G and r2 of identify_force_response, tau and dt of episode_timing,
    and the episodes stacked (data.Padded, skip_start_s masked)."""
    tau, dt = episode_timing(episodes, alpha_s)
    data = Padded.stack(episodes, skip_start_s)
    K_G, r2 = identify_force_response(data.C, data.dF, data.mask, tau, alpha, dt)
    return {"K_G": K_G, "r2": r2, "tau": tau, "dt": dt, "data": data}


def closed_loop(
    model, dF_nom: torch.Tensor, G: torch.Tensor, K_G: torch.Tensor, tau: float, alpha: float, dt: float, delay: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """(dF (B, T, 6), C (B, T, 3)): the model run in the surrogate loop on the nominal force
    errors dF_nom (B, T, 6) with phase modulation G (B, T, N); differentiable (BPTT). The
    model steps on each sample's dF; the DMP receives its output `delay` samples later
    (zero before), C being the coupling the DMP receives."""
    B, T, _ = dF_nom.shape
    state = model.initial_state((B,))
    D = DmpResponse(tau, alpha, dt, torch.zeros(B, 3, dtype=dF_nom.dtype))
    pending = [torch.zeros(B, 3, dtype=dF_nom.dtype)] * delay
    dFs, Cs = [], []
    for k in range(T):
        dF = dF_nom[:, k] + D.y @ K_G
        out, state = model.step_modulated(dF, G[:, k], state)
        pending.append(out)
        C = pending.pop(0)
        dFs.append(dF)
        Cs.append(C)
        D.advance(C)
    return torch.stack(dFs, 1), torch.stack(Cs, 1)


def normal_force_sse(dF: torch.Tensor, mask: torch.Tensor, scale: float) -> torch.Tensor:
    """Sum over the masked samples of (dF_z / scale)^2: the loss of the fine-tune."""
    return (((dF[..., NORMAL_CHANNEL] / scale) ** 2) * mask).sum()
