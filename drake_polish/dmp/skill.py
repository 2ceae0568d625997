"""A skill directory: what `demonstrate` writes and `simulate` reads.

DIR/skill.npz   arrays: the CartesianDmp ("dmp.*") and the ExpectedForce ("expected_force.*"),
                with "format" = "drake_polish.skill" and "version"
DIR/skill.json  {"format": "drake_polish.skill", "version": 1, "meta": {...}, "summary": {...}}
                meta is the caller's (scenario YAML, seeds, demonstration file, ...);
                summary is informational (tau, n_basis, start and goal poses).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.dmp.cartesian import CartesianDmp, read_npz
from drake_polish.dmp.expected_force import ExpectedForce
from drake_polish.errors import InputError
from drake_polish.fileio import write_json, write_npz

SKILL_FORMAT = "drake_polish.skill"
SKILL_VERSION = 1
ARRAYS_FILE = "skill.npz"
META_FILE = "skill.json"


@dataclass
class Skill:
    dmp: CartesianDmp
    expected_force: ExpectedForce | None = None
    meta: dict = field(default_factory=dict)


def save_skill(
    directory: str | os.PathLike,
    dmp: CartesianDmp,
    expected_force: ExpectedForce | None = None,
    meta: dict | None = None,
) -> Path:
    """Writes DIR/skill.npz and DIR/skill.json (each atomically); returns DIR."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    arrays = {f"dmp.{k}": v for k, v in dmp.to_arrays().items()}
    if expected_force is not None:
        arrays.update({f"expected_force.{k}": v for k, v in expected_force.to_arrays().items()})
    write_npz(directory / ARRAYS_FILE, dict(format=np.array(SKILL_FORMAT), version=np.array(SKILL_VERSION), **arrays))
    summary = {
        "tau": dmp.tau,
        "n_basis": dmp.n_basis,
        "alpha_s": dmp.alpha_s,
        "alpha_p": dmp.alpha_p,
        "alpha_e": dmp.alpha_e,
        "start_p": dmp.start_p.tolist(),
        "start_q": dmp.start_q.tolist(),
        "goal_p": dmp.goal_p.tolist(),
        "goal_q": dmp.goal_q.tolist(),
        "expected_force": expected_force is not None,
    }
    try:
        json.dumps(meta or {})
    except TypeError as err:
        raise InputError(directory / META_FILE, f"meta is not JSON-serialisable ({err})") from None
    write_json(
        directory / META_FILE,
        {"format": SKILL_FORMAT, "version": SKILL_VERSION, "meta": meta or {}, "summary": summary},
    )
    return directory


def load_skill(directory: str | os.PathLike) -> Skill:
    """Reads a skill directory (or its skill.npz / skill.json path); InputError naming the
    file and the problem for anything missing or malformed."""
    directory = Path(directory)
    if directory.is_file() and directory.name in (ARRAYS_FILE, META_FILE):
        directory = directory.parent
    if not directory.is_dir():
        raise InputError(directory, "no such skill directory")
    meta_path = directory / META_FILE
    if not meta_path.is_file():
        raise InputError(meta_path, "no such file (not a skill directory?)")
    try:
        info = json.loads(meta_path.read_text())
    except (OSError, ValueError) as err:
        raise InputError(meta_path, f"not valid JSON ({err})") from None
    if not isinstance(info, dict) or info.get("format") != SKILL_FORMAT:
        raise InputError(
            meta_path,
            f"format is {info.get('format') if isinstance(info, dict) else None!r}, expected '{SKILL_FORMAT}'",
        )
    if info.get("version") != SKILL_VERSION:
        raise InputError(
            meta_path, f"format version {info.get('version')!r} is not supported (this code reads {SKILL_VERSION})"
        )
    arrays_path = directory / ARRAYS_FILE
    arrays = read_npz(arrays_path, SKILL_FORMAT, SKILL_VERSION)
    dmp = CartesianDmp.from_arrays(
        {k[4:]: v for k, v in arrays.items() if k.startswith("dmp.")}, source=str(arrays_path)
    )
    ef_arrays = {k[len("expected_force.") :]: v for k, v in arrays.items() if k.startswith("expected_force.")}
    ef = ExpectedForce.from_arrays(ef_arrays, source=str(arrays_path)) if ef_arrays else None
    meta = info.get("meta", {})
    if not isinstance(meta, dict):
        raise InputError(meta_path, "'meta' must be an object")
    return Skill(dmp=dmp, expected_force=ef, meta=meta)
