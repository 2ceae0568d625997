"""The training target: the coupling term C a corrected trajectory asks of the nominal skill,
and the training episode from two recordings in one environment (simulated by the study's
collection, drake_polish/study/collect.py, or real: import-rtde records).

C is the corrected demonstration's target coupling under the nominal skill minus the nominal
demonstration's own (nominal_target_coupling): the difference of the two skills' forcing
terms, about zero in the nominal environment. Dataset 1 moves the path over the plate: the
nominal skill's start and goal move with it (translated_skill; a DMP's rollout translates
with its start and goal).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw

from drake_polish.data import datasets as ds
from drake_polish.dmp import CartesianDmp, Skill, load_skill, phase, phase_velocity
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario


def corrected_target(skill, skill_dir, t, p, smoothing=None) -> tuple[np.ndarray, str]:
    """(C (n, 3), reference): the target position coupling of a corrected trajectory (t, p)
    under `skill` (possibly translated_skill), relative to the skill's nominal demonstration
    when skill_dir holds it (reference "nominal demonstration", else "none").

    The one place the training target is computed: simulated episodes and real recordings
    (episode_from_records) go through it. The target is evaluated on the whole trajectory
    (the derivatives need it) and the reference on the nominal demonstration's own samples;
    both start at rest at the skill's start, on the same 50 Hz grid.

    The first row repeats the second (first_row_held). The formula starts both trajectories
    at rest, so row 0 is 2 tau^2 / dt times the difference of their first displacements (a
    micrometre of it is 0.06 at tau = 25 s and 50 Hz): the start-up of the recording, not a
    response to the force error a model reads, and a spike of ~10x the target's RMS that
    the recurrent models would also be fed back as C_{t-1}, C_{t-2}.
    """
    C = skill.dmp.target_coupling(t, p, smoothing=smoothing)[:, :3]
    reference = nominal_target_coupling(skill_dir, smoothing)
    if reference is not None:
        if C.shape[0] > reference.shape[0]:
            # Past the nominal demonstration there is no residual to remove.
            reference = np.concatenate([reference, np.zeros((C.shape[0] - reference.shape[0], 3))])
        C = C - reference[: C.shape[0]]
    return first_row_held(C), ("none" if reference is None else "nominal demonstration")


def first_row_held(C: np.ndarray) -> np.ndarray:
    """C (n, d) with row 0 replaced by row 1 (see corrected_target)."""
    C = np.array(C, dtype=float)
    if C.shape[0] > 1:
        C[0] = C[1]
    return C


def nominal_target_coupling(skill_dir, smoothing=None) -> np.ndarray | None:
    """The target coupling of the skill's own (nominal) demonstration, (n, 3), or None if
    the skill directory holds no demonstration.

    The DMP reproduces its demonstration only up to the forcing term's fit (a few tenths of
    a mm on a 25 s pass of strokes), and the target formula turns that residual, scaled by
    tau^2, into a coupling of several units in the stroke direction even in the nominal
    environment. Subtracting it leaves the correction the environment asks for:
    C = tau^2 da + alpha tau dv + alpha beta dy of dy = corrected - nominal trajectory (the
    difference of the two skills' forcing terms, paper section 4), about zero in the nominal
    environment. A path moved over the plate (dataset 1) needs no other reference: the
    target formula is invariant to translating the trajectory and the goal together.
    """
    skill = load_skill(skill_dir)
    name = skill.meta.get("demonstration")
    if not name:
        return None
    record = ds.load_demonstration(Path(skill_dir) / name)
    return skill.dmp.target_coupling(record.t, record.p, smoothing=smoothing)[:, :3]


def episode_from_records(
    skill_dir,
    nominal_run: ds.DemonstrationRecord,
    corrected: ds.DemonstrationRecord,
    *,
    seed: int = 0,
    dataset: int = 0,
    offset_B=(0.0, 0.0, 0.0),
    smoothing: float | None = None,
    **extra,
) -> ds.TrainingEpisode:
    """A training episode from two recordings in one (real) environment, e.g. two
    `import-rtde` records of a UR16e: `nominal_run` the nominal skill executed there without
    feedback, `corrected` the corrected demonstration there. Both must start at the skill's
    start (t = 0, crop with import-rtde --start) on the 50 Hz grid.

    dF = nominal_run.wrench - F_expected(s) on the skill's phase s(t); C = corrected_target of
    the corrected trajectory. offset_B: how far (base frame, m) the path was moved from the
    nominal one (dataset 1); the skill's start and goal move with it. smoothing: Gaussian
    sigma (s) before differentiating measured positions (a few samples for a real robot).
    """
    skill = load_skill(skill_dir)
    if skill.expected_force is None:
        raise InputError(skill_dir, "the skill has no expected force profile (F_expected)")
    skill = translated_skill(skill, np.asarray(offset_B, dtype=float))
    for name, rec in (("nominal_run", nominal_run), ("corrected", corrected)):
        ds.validate_demonstration(rec, rec.path or name)
        if abs(rec.t[0]) > 0.5 / ds.SAMPLE_RATE_HZ:
            raise InputError(
                rec.path or name, f"must start at the skill's start, t = 0 (got {rec.t[0]:.3f} s)", key="t"
            )
    C, reference = corrected_target(skill, skill_dir, corrected.t, corrected.p, smoothing)
    n = min(nominal_run.n, C.shape[0])
    t = nominal_run.t[:n]
    s = phase(t, skill.dmp.tau, skill.dmp.alpha_s)
    meta = dict(extra, target_reference=reference, nominal_run=nominal_run.source, corrected=corrected.source)
    return ds.TrainingEpisode(
        t=t,
        dF=nominal_run.wrench[:n] - skill.expected_force(s),
        s=s,
        u=phase_velocity(s, skill.dmp.alpha_s),
        C=C[:n],
        seed=seed,
        dataset=dataset,
        perturbation=dict(corrected.perturbation),
        scenario=corrected.scenario,
        skill=str(Path(skill_dir).resolve()),
        extra=meta,
    )


def plate_offset_B(scenario: Scenario, offset_xy) -> np.ndarray:
    """The path offset [dx, dy] in the nominal plate's frame, as a vector in base."""
    R_BS = RollPitchYaw(scenario.workpiece.rpy_BS).ToRotationMatrix().matrix()
    return R_BS @ np.array([float(offset_xy[0]), float(offset_xy[1]), 0.0])


def translated_skill(skill, offset_B: np.ndarray):
    """The nominal skill with its start and goal moved by offset_B: a DMP is linear in its
    positions, so the rollout is the nominal one translated (dataset 1's moved path)."""
    offset_B = np.asarray(offset_B, dtype=float)
    if not np.any(offset_B):
        return skill
    arrays = skill.dmp.to_arrays()
    arrays["start_p"] = arrays["start_p"] + offset_B
    arrays["goal_p"] = arrays["goal_p"] + offset_B
    start_y = np.array(arrays["start_y"], dtype=float)
    start_y[:3] += offset_B
    arrays["start_y"] = start_y
    return Skill(
        dmp=CartesianDmp.from_arrays(arrays),
        expected_force=skill.expected_force,
        meta=dict(skill.meta, path_offset_B=offset_B.tolist()),
    )
