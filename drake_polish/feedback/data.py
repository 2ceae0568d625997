"""Training episodes as padded arrays: what the training loop (training.py) and the
closed-loop surrogate (surrogate.py) both read, so that neither imports the other for it."""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_polish.errors import InputError


@dataclasses.dataclass
class Padded:
    """Episodes stacked along axis 0 and zero-padded to a common length (mask marks data)."""

    dF: np.ndarray  # (E, T, 6)
    s: np.ndarray  # (E, T)
    u: np.ndarray  # (E, T)
    C: np.ndarray  # (E, T, 3)
    mask: np.ndarray  # (E, T) 1.0 on samples, 0.0 on padding (and on skipped starts)
    lengths: np.ndarray  # (E,)
    # (E, T, 3) the sequence the PMDRNN's C_{t-1}, C_{t-2} are read from in training: the
    # target C (teacher forcing) unless an episode carries `C_fed_back`, the outputs a model
    # fed back to itself in a closed-loop rollout (DAgger's states, feedback/dagger.py)
    C_in: np.ndarray = None

    @classmethod
    def stack(cls, episodes, skip_start_s: float = 0.0) -> "Padded":
        """skip_start_s > 0: the mask is also 0 on each episode's first skip_start_s seconds
        (counted from its first time stamp t), which the models still run through."""
        lengths = np.array([np.shape(ep.dF)[0] for ep in episodes])
        E, T = len(episodes), int(lengths.max())
        out = cls(
            np.zeros((E, T, 6)),
            np.ones((E, T)),
            np.zeros((E, T)),
            np.zeros((E, T, 3)),
            np.zeros((E, T)),
            lengths,
            np.zeros((E, T, 3)),
        )
        for i, ep in enumerate(episodes):
            n = lengths[i]
            out.dF[i, :n], out.s[i, :n], out.u[i, :n] = ep.dF, ep.s, ep.u
            out.C[i, :n] = ep.C
            fed_back = getattr(ep, "C_fed_back", None)
            out.C_in[i, :n] = ep.C if fed_back is None else fed_back
            out.mask[i, :n] = counted(ep, skip_start_s)
        # padding: u = 0 (G = 0, C = 0) and s = the last phase, so nothing is undefined
        for i, n in enumerate(lengths):
            out.s[i, n:] = out.s[i, n - 1]
        return out


def counted(ep, skip_start_s: float = 0.0) -> np.ndarray:
    """(n,) 1.0 on the samples of an episode that count in the loss, 0.0 on its first
    skip_start_s seconds."""
    n = np.shape(ep.dF)[0]
    if skip_start_s <= 0.0:
        return np.ones(n)
    t = np.asarray(ep.t, dtype=float)
    keep = (t - t[0] >= skip_start_s - 1e-9).astype(float)
    if not keep.any():
        raise InputError(
            str(getattr(ep, "path", None) or "episode"),
            f"skip_start_s = {skip_start_s} leaves no sample of a {t[-1] - t[0]:.3g} s episode",
            key="experimental.skip_start_s",
        )
    return keep
