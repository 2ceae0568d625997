"""Demonstration records and training episodes: what the datasets are made of, on disk.

Two kinds of file, both an ``.npz`` of arrays plus a JSON sidecar of the same stem (the npz
is written first, the sidecar last, each atomically; a file pair counts as finished only when
both exist, which is what resume relies on):

Training episode (``episode_NNNN.npz`` + ``episode_NNNN.json``), the feedback models' data:
    t   (n,)    s, sampled at 50 Hz (the skill loop's rate)
    dF  (n, 6)  N / N m, F_actual - F_expected(s), [fx, fy, fz, tx, ty, tz] in `base`
    s   (n,)    phase of the nominal skill, in (0, 1]
    u   (n,)    phase velocity u = -tau ds/dt >= 0
    C   (n, 3)  target position coupling term (units of the transformation system's
                right-hand side: m/s^2 scaled by tau^2, as the forcing term)
    sidecar {"format": "drake_polish.episode", "version": 1, "seed", "dataset",
             "perturbation": {...}, "scenario": "<yaml>",
             "skill": "<path from the episode's directory>", ...extra keys}

Demonstration record (``demo_NNNN.npz`` + ``demo_NNNN.json``), a (simulated or real)
demonstration of the polishing skill:
    t       (n,)    s, 50 Hz
    p       (n, 3)  m, tcp position in `base`
    q       (n, 4)  tcp orientation in `base`, unit quaternion [w, x, y, z]
    wrench  (n, 6)  N / N m, contact wrench on the tool, [fx, fy, fz, tx, ty, tz] in `base`
    sidecar {"format": "drake_polish.demonstration", "version": 1, "seed",
             "perturbation": {...}, "scenario": "<yaml>", "source": "...", ...extra keys}

Loading validates everything (time strictly increasing at 50 Hz within 1 %, finite values,
consistent shapes, phase in range, unit quaternions) and raises InputError naming the file
and the problem.
"""

from __future__ import annotations

import dataclasses
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import read_json, to_jsonable, write_json, write_npz
from drake_polish.scenario import PerturbationConfig

SAMPLE_RATE_HZ = 50.0  # the skill loop's rate, the paper's data rate
RATE_TOLERANCE = 0.01  # every time step within 1 % of 1 / SAMPLE_RATE_HZ
QUATERNION_NORM_TOLERANCE = 1e-3  # | |q| - 1 | allowed on load (float32 recordings pass)

EPISODE_FORMAT = "drake_polish.episode"
EPISODE_VERSION = 1
EPISODE_ARRAYS = ("t", "dF", "s", "u", "C")
EPISODE_KEYS = ("seed", "dataset", "perturbation", "scenario", "skill")

DEMONSTRATION_FORMAT = "drake_polish.demonstration"
DEMONSTRATION_VERSION = 1
DEMONSTRATION_ARRAYS = ("t", "p", "q", "wrench")
DEMONSTRATION_KEYS = ("seed", "perturbation", "scenario", "source")


def episode_filename(index: int) -> str:
    """``episode_NNNN.npz`` for episode `index` (the sidecar is the same stem + .json)."""
    return f"episode_{int(index):04d}.npz"


def demonstration_filename(index: int) -> str:
    return f"demo_{int(index):04d}.npz"


def sidecar_path(path: str | os.PathLike) -> Path:
    """The JSON sidecar beside an npz (accepts either file's path)."""
    return Path(path).with_suffix(".json")


def npz_path(path: str | os.PathLike) -> Path:
    return Path(path).with_suffix(".npz")


def is_complete(path: str | os.PathLike) -> bool:
    """True when both the npz and its sidecar exist (the sidecar is written last)."""
    return npz_path(path).is_file() and sidecar_path(path).is_file()


class _ArraysEqual:
    """A record of float arrays (the names in ARRAYS, converted on construction) and
    metadata; equality of the arrays (exact) and the metadata, `path` not compared."""

    ARRAYS: tuple[str, ...] = ()

    def __post_init__(self):
        for name in self.ARRAYS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=float))

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.t.shape[0]

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        for f in dataclasses.fields(self):
            if f.name == "path":
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True


# ---------------------------------------------------------------------------------------
# Training episode


@dataclass(eq=False)
class TrainingEpisode(_ArraysEqual):
    """One perturbed environment's training sample for the feedback models (50 Hz).

    `extra` holds further sidecar keys (index, path start/end, timings, ...): kept on a
    round trip, never required.
    """

    ARRAYS = EPISODE_ARRAYS  # no annotation: a class constant, not a field

    t: np.ndarray  # (n,) s
    dF: np.ndarray  # (n, 6) N, N m; [fx, fy, fz, tx, ty, tz]
    s: np.ndarray  # (n,)
    u: np.ndarray  # (n,)
    C: np.ndarray  # (n, 3)
    seed: int = 0
    dataset: int = 0
    perturbation: dict = field(default_factory=dict)
    scenario: str = ""
    skill: str = ""  # the skill's directory, from the episode's directory (or absolute)
    extra: dict = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)  # where it was loaded from

    @property
    def skill_dir(self) -> Path | None:
        """The skill's directory of a loaded episode (None if it records none)."""
        if not self.skill:
            return None
        return Path(self.path).parent / self.skill if self.path is not None else Path(self.skill)

    def metadata(self) -> dict:
        meta = dict(self.extra)
        meta.update(
            format=EPISODE_FORMAT,
            version=EPISODE_VERSION,
            seed=int(self.seed),
            dataset=int(self.dataset),
            perturbation=to_jsonable(self.perturbation),
            scenario=str(self.scenario),
            skill=str(self.skill),
        )
        return meta


def validate_episode(ep: TrainingEpisode, source: str | os.PathLike = "episode") -> None:
    """Raises InputError(source, problem) unless `ep` is a well-formed 50 Hz episode."""
    n = _check_time(ep.t, source)
    _check_array(ep.dF, (n, 6), "dF", source)
    _check_array(ep.s, (n,), "s", source)
    _check_array(ep.u, (n,), "u", source)
    _check_array(ep.C, (n, 3), "C", source)
    if np.any(ep.s <= 0.0) or np.any(ep.s > 1.0):
        bad = int(np.flatnonzero((ep.s <= 0.0) | (ep.s > 1.0))[0])
        raise InputError(source, f"phase s must be in (0, 1] (sample {bad}: {ep.s[bad]:.6g})", key="s")
    if np.any(ep.u < 0.0):
        bad = int(np.flatnonzero(ep.u < 0.0)[0])
        raise InputError(source, f"phase velocity u must be >= 0 (sample {bad}: {ep.u[bad]:.6g})", key="u")


def save_episode(path: str | os.PathLike, ep: TrainingEpisode) -> Path:
    """Validates and writes `ep` as ``<stem>.npz`` + ``<stem>.json``, each atomically.

    The sidecar is written after the arrays, so a crash never leaves a sidecar whose
    arrays are missing. Returns the npz path.
    """
    path = npz_path(path)
    validate_episode(ep, path)
    _write_pair(path, {name: getattr(ep, name) for name in EPISODE_ARRAYS}, ep.metadata())
    return path


def load_episode(path: str | os.PathLike) -> TrainingEpisode:
    """Reads and validates one episode (give the npz or the json path)."""
    path = npz_path(path)
    arrays, meta = _read_pair(path, EPISODE_ARRAYS, EPISODE_FORMAT, EPISODE_VERSION, EPISODE_KEYS)
    _check_int(meta, "seed", path)
    _check_int(meta, "dataset", path)
    if not isinstance(meta["perturbation"], dict):
        raise InputError(sidecar_path(path), "must be an object", key="perturbation")
    extra = {k: v for k, v in meta.items() if k not in EPISODE_KEYS + ("format", "version")}
    ep = TrainingEpisode(
        **arrays,
        seed=meta["seed"],
        dataset=meta["dataset"],
        perturbation=meta["perturbation"],
        scenario=str(meta["scenario"]),
        skill=str(meta["skill"]),
        extra=extra,
        path=path,
    )
    validate_episode(ep, path)
    return ep


def _finished_pairs(directory: str | os.PathLike, stem: str) -> list[Path]:
    """The finished `<stem>_NNNN.npz` files (each with its sidecar) in `directory`, sorted."""
    return sorted(p for p in Path(directory).glob(f"{stem}_*.npz") if sidecar_path(p).is_file())


def _load_directory(directory: str | os.PathLike, stem: str, loader, what: str, plural: str) -> list:
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(directory, f"no such {what} directory")
    paths = _finished_pairs(directory, stem)
    if not paths:
        raise InputError(directory, f"no {plural} ({stem}_NNNN.npz + .json) in this directory")
    return [loader(p) for p in paths]


def episode_paths(directory: str | os.PathLike) -> list[Path]:
    """The finished episodes (npz with its sidecar) in `directory`, sorted by name."""
    return _finished_pairs(directory, "episode")


def load_episodes(directory: str | os.PathLike) -> list[TrainingEpisode]:
    """All finished episodes in `directory`, sorted by file name.

    Raises InputError for a missing directory or one without any episode.
    """
    return _load_directory(directory, "episode", load_episode, "episode", "training episodes")


# ---------------------------------------------------------------------------------------
# Demonstration record


@dataclass(eq=False)
class DemonstrationRecord(_ArraysEqual):
    """A demonstration of the polishing skill: tcp pose and contact wrench at 50 Hz.

    `source` says where it came from ("simulation", "rtde:<file>"); `extra` holds further
    sidecar keys (path start/end, dataset, ...).
    """

    ARRAYS = DEMONSTRATION_ARRAYS

    t: np.ndarray  # (n,) s
    p: np.ndarray  # (n, 3) m, p_B_tcp
    q: np.ndarray  # (n, 4) [w, x, y, z], R_B_tcp
    wrench: np.ndarray  # (n, 6) N, N m; [fx, fy, fz, tx, ty, tz]
    seed: int | None = None
    perturbation: dict = field(default_factory=dict)
    scenario: str = ""
    source: str = "simulation"
    extra: dict = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)

    def metadata(self) -> dict:
        meta = dict(self.extra)
        meta.update(
            format=DEMONSTRATION_FORMAT,
            version=DEMONSTRATION_VERSION,
            seed=None if self.seed is None else int(self.seed),
            perturbation=to_jsonable(self.perturbation),
            scenario=str(self.scenario),
            source=str(self.source),
        )
        return meta


def validate_demonstration(rec: DemonstrationRecord, source: str | os.PathLike = "demonstration") -> None:
    n = _check_time(rec.t, source)
    _check_array(rec.p, (n, 3), "p", source)
    _check_array(rec.q, (n, 4), "q", source)
    _check_array(rec.wrench, (n, 6), "wrench", source)
    err = np.abs(np.linalg.norm(rec.q, axis=1) - 1.0)
    if np.any(err > QUATERNION_NORM_TOLERANCE):
        bad = int(np.argmax(err))
        raise InputError(
            source,
            f"quaternions must be unit length within {QUATERNION_NORM_TOLERANCE:g} "
            f"(sample {bad}: |q| = {np.linalg.norm(rec.q[bad]):.6g})",
            key="q",
        )


def save_demonstration(path: str | os.PathLike, rec: DemonstrationRecord) -> Path:
    """Validates and writes `rec` as ``<stem>.npz`` + ``<stem>.json`` (atomically)."""
    path = npz_path(path)
    validate_demonstration(rec, path)
    _write_pair(path, {name: getattr(rec, name) for name in DEMONSTRATION_ARRAYS}, rec.metadata())
    return path


def load_demonstration(path: str | os.PathLike) -> DemonstrationRecord:
    path = npz_path(path)
    arrays, meta = _read_pair(
        path, DEMONSTRATION_ARRAYS, DEMONSTRATION_FORMAT, DEMONSTRATION_VERSION, DEMONSTRATION_KEYS
    )
    if meta["seed"] is not None:
        _check_int(meta, "seed", path)
    if not isinstance(meta["perturbation"], dict):
        raise InputError(sidecar_path(path), "must be an object", key="perturbation")
    extra = {k: v for k, v in meta.items() if k not in DEMONSTRATION_KEYS + ("format", "version")}
    rec = DemonstrationRecord(
        **arrays,
        seed=meta["seed"],
        perturbation=meta["perturbation"],
        scenario=str(meta["scenario"]),
        source=str(meta["source"]),
        extra=extra,
        path=path,
    )
    validate_demonstration(rec, path)
    return rec


def demonstration_paths(directory: str | os.PathLike) -> list[Path]:
    return _finished_pairs(directory, "demo")


def load_demonstrations(directory: str | os.PathLike) -> list[DemonstrationRecord]:
    return _load_directory(directory, "demo", load_demonstration, "demonstration", "demonstration records")


# ---------------------------------------------------------------------------------------
# Perturbed environments and the two datasets


@dataclass
class PerturbationRanges:
    """Where the perturbed environments are drawn from (uniform unless said otherwise).

    The paper's uncertainty is the workpiece's pose relative to robot and tool; the felt's
    stiffness and friction vary too in a real cell (wear, paste). Each field bounds the
    matching field of scenario.PerturbationConfig.
    """

    normal_offset: tuple[float, float] = (-0.002, 0.002)  # m, + raises the plate
    tilt: float = math.radians(1.0)  # rad, |tilt| about the plate's x and y, each axis
    lateral_shift: float = 0.005  # m, |shift| in x and y, each axis
    modulus_scale: tuple[float, float] = (0.8, 1.25)  # log-uniform
    friction_scale: tuple[float, float] = (0.8, 1.2)

    def sample(self, rng: np.random.Generator) -> PerturbationConfig:
        lo, hi = self.modulus_scale
        return PerturbationConfig(
            normal_offset=float(rng.uniform(*self.normal_offset)),
            tilt=[float(v) for v in rng.uniform(-self.tilt, self.tilt, size=2)],
            lateral_shift=[float(v) for v in rng.uniform(-self.lateral_shift, self.lateral_shift, size=2)],
            modulus_scale=float(np.exp(rng.uniform(np.log(lo), np.log(hi)))),
            friction_scale=float(rng.uniform(*self.friction_scale)),
        )

    def validate(self, source="perturbation ranges") -> None:
        for key in ("normal_offset", "modulus_scale", "friction_scale"):
            lo, hi = getattr(self, key)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InputError(source, f"must be a finite range lo <= hi (got {lo}, {hi})", key=key)
        if self.modulus_scale[0] <= 0 or self.friction_scale[0] < 0:
            raise InputError(source, "scales must be positive", key="modulus_scale")
        for key in ("tilt", "lateral_shift"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(source, f"must be a finite bound >= 0 (got {v})", key=key)


DATASETS = (1, 2)


@dataclass
class DatasetConfig:
    """One dataset of training episodes.

    dataset 1: each episode's polishing path is the nominal path translated over the plate
    (different start and end points); dataset 2: every episode keeps the nominal path (the
    same start and end points). The first `nominal_episodes` episodes run in the nominal
    environment (no perturbation: their target coupling is about zero), the others in an
    environment drawn from `ranges`. Episode i has seed `seed + i`; its environment and path
    are drawn from that seed alone, so any episode can be regenerated by itself.
    """

    dataset: int = 1
    episodes: int = 24
    nominal_episodes: int = 3
    seed: int = 0
    ranges: PerturbationRanges = field(default_factory=PerturbationRanges)
    # dataset 1: |translation| of the path's start and end points in the plate's x, y (m)
    path_shift: tuple[float, float] = (0.03, 0.02)
    duration: float | None = None  # s of skill execution per episode; None: the whole skill

    def validate(self, source="dataset") -> None:
        if self.dataset not in DATASETS:
            raise InputError(source, f"must be 1 or 2 (got {self.dataset})", key="dataset")
        if self.episodes < 1:
            raise InputError(source, f"must be >= 1 (got {self.episodes})", key="episodes")
        if not 0 <= self.nominal_episodes <= self.episodes:
            raise InputError(source, f"must be in [0, episodes] (got {self.nominal_episodes})", key="nominal_episodes")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise InputError(source, f"must be > 0 (got {self.duration})", key="duration")
        if len(self.path_shift) != 2 or min(self.path_shift) < 0:
            raise InputError(source, "must be 2 numbers >= 0", key="path_shift")
        self.ranges.validate()

    def episode_seed(self, index: int) -> int:
        return int(self.seed) + int(index)

    def is_nominal(self, index: int) -> bool:
        return index < self.nominal_episodes

    def sample(self, index: int) -> tuple[PerturbationConfig, tuple[float, float]]:
        """(perturbation, path offset [dx, dy] in the plate's frame, m) of episode `index`."""
        rng = np.random.default_rng(self.episode_seed(index))
        # Draw both always, so episode i's path does not depend on whether it is nominal.
        perturbation = self.ranges.sample(rng)
        offset = rng.uniform(-1.0, 1.0, size=2) * np.asarray(self.path_shift, dtype=float)
        if self.is_nominal(index):
            perturbation = PerturbationConfig()
        if self.dataset == 2:
            offset = np.zeros(2)
        return perturbation, (float(offset[0]), float(offset[1]))


# ---------------------------------------------------------------------------------------
# Shared helpers


def _check_time(t: np.ndarray, source) -> int:
    if t.ndim != 1:
        raise InputError(source, f"must have shape (n,) (got {t.shape})", key="t")
    n = t.shape[0]
    if n < 2:
        raise InputError(source, f"needs at least 2 samples (got {n})", key="t")
    if not np.all(np.isfinite(t)):
        raise InputError(source, "contains non-finite values", key="t")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        bad = int(np.flatnonzero(dt <= 0.0)[0])
        raise InputError(
            source,
            f"time must be strictly increasing (sample {bad + 1}: {t[bad + 1]:.6g} s after {t[bad]:.6g} s)",
            key="t",
        )
    nominal = 1.0 / SAMPLE_RATE_HZ
    off = np.abs(dt - nominal) > RATE_TOLERANCE * nominal
    if np.any(off):
        bad = int(np.flatnonzero(off)[0])
        raise InputError(
            source,
            f"must be sampled at {SAMPLE_RATE_HZ:g} Hz within {RATE_TOLERANCE:.0%} (step {bad}: dt = {dt[bad]:.6g} s)",
            key="t",
        )
    return n


def _check_array(a: np.ndarray, shape: tuple, name: str, source) -> None:
    if a.shape != shape:
        raise InputError(source, f"must have shape {_shape_str(shape)} (got {a.shape})", key=name)
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InputError(source, f"contains non-finite values (at index {tuple(int(i) for i in bad)})", key=name)


def _shape_str(shape: tuple) -> str:
    return (
        "(" + ", ".join("n" if i == 0 else str(d) for i, d in enumerate(shape)) + ("," if len(shape) == 1 else "") + ")"
    )


def _check_int(meta: dict, key: str, path: Path) -> None:
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(sidecar_path(path), f"must be an integer (got {v!r})", key=key)


def _write_pair(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    # Float64 arrays first, the sidecar last: a pair counts as finished only when both exist.
    write_npz(path, {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()})
    write_json(sidecar_path(path), meta)


def _read_pair(
    path: Path, names: tuple[str, ...], fmt: str, version: int, keys: tuple[str, ...]
) -> tuple[dict[str, np.ndarray], dict]:
    side = sidecar_path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    if not side.is_file():
        raise InputError(side, f"missing sidecar for {path.name} (an unfinished write?)")
    meta = read_json(side)
    if not isinstance(meta, dict):
        raise InputError(side, "must be a JSON object")
    if meta.get("format") != fmt:
        raise InputError(side, f"format must be {fmt!r} (got {meta.get('format')!r})", key="format")
    if meta.get("version") != version:
        raise InputError(
            side, f"unsupported version {meta.get('version')!r} (this reader knows {version})", key="version"
        )
    for key in keys:
        if key not in meta:
            raise InputError(side, "missing key", key=key)
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [n for n in names if n not in data.files]
            if missing:
                raise InputError(path, f"missing array(s) {', '.join(missing)}", key=missing[0])
            arrays = {n: np.asarray(data[n]) for n in names}
    except InputError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise InputError(path, f"not a readable npz file ({' '.join(str(err).split())})") from None
    for n, a in arrays.items():
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise InputError(path, f"must be a real numeric array (got dtype {a.dtype})", key=n)
    return arrays, meta
