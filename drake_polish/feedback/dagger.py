"""DAgger for the feedback models (Ross, Gordon, Bagnell, AISTATS 2011): a model's own
closed-loop rollout, labelled by an expert coupling, as training pairs.

A rollout of model M in a training environment visits states of its own: the force error
dF_t under its own correction and, for the PMDRNN, its own outputs C_{t-1}, C_{t-2} fed back.
The expert labels every visited sample with the coupling it applies at that phase, C*(s_t),
a phase-indexed coupling of that environment (`PhaseCoupling`: the paper's target from the
corrected demonstration, or the ILC-converged coupling; study/dagger.py says which is used).
The aggregate of the paper's open-loop pairs and every iteration's loop pairs is what the
next model trains on.

Why this can reach what the open-loop pairs cannot: on those, the PMDRNN is taught with its
inputs C_{t-1}, C_{t-2} read from the target itself (teacher forcing), so the only map it can
learn from them is "carry on the target" (C_t ~ C_{t-1}), and dF there is the nominal
skill's error, never the error under a correction. In its own rollouts C_{t-1} is whatever
it applied and dF what that left, and the label is still C*: a model that fits these pairs
has to raise its output while the force error persists and hold it once the error is gone,
which is integral action. The static models (linear, PMNN) see the same closed-loop dF, so
the comparison under one method isolates the recurrence.

`LoopPairs` has what training.py reads of a TrainingEpisode (t, dF, s, u, C) and
`C_fed_back`, the sequence the PMDRNN's C_{t-1}, C_{t-2} are read from (data.Padded).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.feedback.ilc import PhaseCoupling
from drake_polish.fileio import read_json, write_json, write_npz

ROLLOUT_ARRAYS = ("t", "dF", "s", "u", "C_fed_back")


@dataclass(eq=False)
class Rollout:
    """One closed-loop pass of a model at the 50 Hz samples: t (n,) s, dF (n, 6) N / N m,
    s, u (n,) the phase, C_fed_back (n, 3) the coupling the model output at each
    sample (what its next steps read back). `metrics` are the pass's (force RMSE, ...)."""

    t: np.ndarray
    dF: np.ndarray
    s: np.ndarray
    u: np.ndarray
    C_fed_back: np.ndarray
    metrics: dict = field(default_factory=dict)


@dataclass(eq=False)
class LoopPairs:
    """A rollout's samples labelled by the expert: C (n, 3) = C*(s_t); the rest the rollout's."""

    t: np.ndarray
    dF: np.ndarray
    s: np.ndarray
    u: np.ndarray
    C: np.ndarray
    C_fed_back: np.ndarray
    path: Path | None = None


def rollout_of_log(log: dict, model, metrics: dict | None = None) -> Rollout:
    """The Rollout of a closed-loop log (sim.closed_loop: t, dF, phase) of `model` (a numpy
    feedback model): C_fed_back is the model run over the logged dF, which is the sequence it
    produced in the loop (it read the same dF in the same order from the same initial state;
    tests/feedback/test_dagger.py checks it against the logged coupling)."""
    phase = np.asarray(log["phase"], dtype=float)
    dF = np.asarray(log["dF"], dtype=float)
    s, u = phase[:, 0], phase[:, 1]
    return Rollout(
        t=np.asarray(log["t"], dtype=float),
        dF=dF,
        s=s,
        u=u,
        C_fed_back=np.asarray(model.rollout(dF, s, u), dtype=float),
        metrics=dict(metrics or {}),
    )


def label(rollout: Rollout, expert: PhaseCoupling, path=None) -> LoopPairs:
    """The rollout's samples with the expert's coupling at their phases as the target."""
    return LoopPairs(rollout.t, rollout.dF, rollout.s, rollout.u, expert.at(rollout.s), rollout.C_fed_back, path)


def save_rollout(path, rollout: Rollout) -> Path:
    """<stem>.npz, then <stem>.json (its metrics): the sidecar, last, marks it finished."""
    path = Path(path).with_suffix(".npz")
    write_npz(path, {k: getattr(rollout, k) for k in ROLLOUT_ARRAYS})
    write_json(path.with_suffix(".json"), rollout.metrics)
    return path


def rollout_finished(path) -> bool:
    path = Path(path).with_suffix(".npz")
    return path.is_file() and path.with_suffix(".json").is_file()


def load_rollout(path) -> Rollout:
    path = Path(path).with_suffix(".npz")
    if not rollout_finished(path):
        raise InputError(path, "no finished rollout here (the .npz and its .json sidecar)")
    try:
        with np.load(path) as d:
            arrays = {k: np.asarray(d[k], dtype=float) for k in ROLLOUT_ARRAYS}
    except (OSError, KeyError, ValueError) as err:
        raise InputError(path, f"not a rollout file ({err})") from err
    n = arrays["t"].shape[0]
    expected = {"t": (n,), "dF": (n, 6), "s": (n,), "u": (n,), "C_fed_back": (n, 3)}
    for k, shape in expected.items():
        if arrays[k].shape != shape:
            raise InputError(path, f"{k} has shape {arrays[k].shape}, expected {shape}", key=k)
    return Rollout(**arrays, metrics=read_json(path.with_suffix(".json")))
