"""Import a real UR16e recording: Universal Robots' RTDE CSV -> a 50 Hz demonstration record.

The format is what UR's own RTDE client library writes with its record example
(examples/record.py with rtde/csv_writer.py, text mode): one header row, then one row per
sample, fields separated by a single space (csv_writer's default delimiter); a scalar field
is one column under its own name, a vector field VECTOR6D `name` is six columns
`name_0 .. name_5`. Comma- or tab-separated files (a spreadsheet's re-save) are read too.

Columns used (any other column is ignored):
    timestamp                    s, the controller's time (strictly increasing)
    actual_TCP_pose_0 .. _2      m, TCP position in the robot's base frame
    actual_TCP_pose_3 .. _5      rad, TCP orientation as a rotation vector (angle * axis)
    actual_TCP_force_0 .. _5     N, N m, [fx, fy, fz, tx, ty, tz] at the TCP in base

The recording (125 or 500 Hz, possibly with skipped samples) is resampled to 50 Hz:
positions and wrench linearly, orientation by slerp between neighbouring samples. Set the
controller's TCP to the felt wheel's contact point (the project's `tcp` frame). The
project's wrench convention is the wrench the environment applies to the tool (pressing down
on a plate gives fz > 0); `negate_force=True` flips a recording that has the opposite sign.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
from pathlib import Path

import numpy as np

from drake_polish.data import datasets as ds
from drake_polish.dmp import quaternion as quat
from drake_polish.errors import InputError

TIME_COLUMN = "timestamp"
POSE_COLUMNS = tuple(f"actual_TCP_pose_{i}" for i in range(6))
FORCE_COLUMNS = tuple(f"actual_TCP_force_{i}" for i in range(6))
REQUIRED_COLUMNS = (TIME_COLUMN,) + POSE_COLUMNS + FORCE_COLUMNS
MAX_GAP_S = 0.1  # a hole longer than this in the recording is refused (interpolating it would invent data)


def read_rtde_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads the required columns of an RTDE recording: {column name: (n,) float array}.

    Raises InputError naming the file and the column for a missing column, and the file,
    column and line for a value that is not a finite number.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such RTDE recording")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(
            path, "not a text CSV (a --binary RTDE recording is not supported; record without --binary)"
        ) from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise InputError(path, "empty file: expected a header row (timestamp actual_TCP_pose_0 ...)")
    header_line = lines[0]
    delimiter = "," if "," in header_line else "\t" if "\t" in header_line else " "
    reader = csv.reader(io.StringIO(text), delimiter=delimiter, skipinitialspace=True)
    header = [h.strip() for h in next(reader)]
    header = [h for h in header if h] if delimiter == " " else header
    index = {name: i for i, name in enumerate(header)}
    missing = [c for c in REQUIRED_COLUMNS if c not in index]
    if missing:
        raise InputError(
            path,
            f"missing column(s) {', '.join(missing)} (the recipe must output "
            "timestamp, actual_TCP_pose and actual_TCP_force)",
            key=missing[0],
        )
    columns = {c: [] for c in REQUIRED_COLUMNS}
    for line_no, row in enumerate(reader, start=2):
        if delimiter == " ":
            row = [v for v in row if v != ""]
        if not row:
            continue  # a trailing blank line
        if len(row) != len(header):
            raise InputError(path, f"line {line_no} has {len(row)} fields, the header has {len(header)}")
        for c in REQUIRED_COLUMNS:
            raw = row[index[c]]
            try:
                value = float(raw)
            except ValueError:
                raise InputError(path, f"line {line_no}: not a number ({raw!r})", key=c) from None
            if not math.isfinite(value):
                raise InputError(path, f"line {line_no}: not finite ({raw!r})", key=c)
            columns[c].append(value)
    if len(columns[TIME_COLUMN]) < 2:
        raise InputError(path, "needs at least 2 samples")
    return {c: np.asarray(v, dtype=float) for c, v in columns.items()}


def resample(
    t: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    wrench: np.ndarray,
    rate_hz: float = ds.SAMPLE_RATE_HZ,
    source="recording",
):
    """Resamples a pose + wrench recording to `rate_hz` from its first sample.

    Returns (t (m,) from 0, p (m, 3), q (m, 4) [w, x, y, z] unit, wrench (m, 6)).
    Position and wrench are interpolated linearly; orientation by slerp along the shorter
    arc between neighbouring samples.
    """
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        bad = int(np.flatnonzero(dt <= 0.0)[0])
        raise InputError(
            source,
            f"time must be strictly increasing (sample {bad + 1}: {t[bad + 1]!r} after {t[bad]!r})",
            key=TIME_COLUMN,
        )
    if np.any(dt > MAX_GAP_S):
        bad = int(np.argmax(dt))
        raise InputError(
            source,
            f"a {dt[bad]:.3f} s gap after t = {t[bad] - t[0]:.3f} s (more than {MAX_GAP_S} s of missing samples)",
            key=TIME_COLUMN,
        )
    n_out = int(math.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    if n_out < 2:
        raise InputError(source, f"shorter than two samples at {rate_hz:g} Hz", key=TIME_COLUMN)
    t_out = np.arange(n_out) / rate_hz
    tr = t - t[0]
    p_out = np.column_stack([np.interp(t_out, tr, p[:, i]) for i in range(3)])
    w_out = np.column_stack([np.interp(t_out, tr, wrench[:, i]) for i in range(6)])
    # Slerp: q = q_i * exp(a * log(q_i^-1 q_{i+1})), a in [0, 1]; `log` picks the shorter arc.
    i = np.clip(np.searchsorted(tr, t_out, side="right") - 1, 0, len(tr) - 2)
    a = np.clip((t_out - tr[i]) / (tr[i + 1] - tr[i]), 0.0, 1.0)
    q = quat.normalize(q)
    rel = quat.log(quat.product(quat.conjugate(q[i]), q[i + 1]))
    q_out = quat.normalize(quat.product(q[i], quat.exp(a[:, None] * rel)))
    return t_out, p_out, quat.make_continuous(q_out), w_out


def import_rtde(
    path: str | os.PathLike,
    *,
    negate_force: bool = False,
    start: float | None = None,
    end: float | None = None,
    scenario: str = "",
) -> ds.DemonstrationRecord:
    """An RTDE recording as a 50 Hz demonstration record (not yet written).

    start / end crop the recording (s from its first sample) before resampling, to keep only
    the polishing pass. `scenario` is stored as the record's scenario text, if known.
    """
    path = Path(path)
    cols = read_rtde_csv(path)
    t = cols[TIME_COLUMN]
    keep = np.ones_like(t, dtype=bool)
    if start is not None:
        keep &= t - t[0] >= start
    if end is not None:
        keep &= t - t[0] <= end
    if keep.sum() < 2:
        raise InputError(path, f"fewer than 2 samples between --start {start} and --end {end}")
    t_full0 = t[0]
    t = t[keep]
    pose = np.column_stack([cols[c] for c in POSE_COLUMNS])[keep]
    wrench = np.column_stack([cols[c] for c in FORCE_COLUMNS])[keep]
    if negate_force:
        wrench = -wrench
    q = quat.from_rotation_vector(pose[:, 3:])
    t_out, p_out, q_out, w_out = resample(t, pose[:, :3], q, wrench, source=path)
    raw_dt = np.diff(t)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return ds.DemonstrationRecord(
        t=t_out,
        p=p_out,
        q=q_out,
        wrench=w_out,
        seed=None,
        perturbation={},
        scenario=scenario,
        source=f"rtde:{path.name}",
        extra={
            "rtde": {
                "file": str(path.resolve()),
                "sha256": digest,
                "rows": int(len(cols[TIME_COLUMN])),
                "rows_used": int(len(t)),
                "median_rate_hz": float(1.0 / np.median(raw_dt)),
                "start_timestamp": float(t[0]),
                "first_timestamp": float(t_full0),
                "negate_force": bool(negate_force),
            }
        },
    )


def write_imported(record: ds.DemonstrationRecord, out_dir: str | os.PathLike) -> tuple[Path, bool]:
    """Writes `record` as the next demo_NNNN in `out_dir`; a recording already imported there
    (same file content, same options) is not written twice. Returns (path, written)."""
    out_dir = Path(out_dir)
    mine = record.extra["rtde"]
    existing = ds.demonstration_paths(out_dir) if out_dir.is_dir() else []
    for p in existing:
        try:
            other = ds.load_demonstration(p).extra.get("rtde", {})
        except InputError:
            continue
        if all(other.get(k) == mine[k] for k in ("sha256", "rows_used", "start_timestamp", "negate_force")):
            return p, False
    used = {int(p.stem.split("_")[1]) for p in existing if p.stem.split("_")[1].isdigit()}
    index = next(i for i in range(len(used) + 1) if i not in used)
    return ds.save_demonstration(out_dir / ds.demonstration_filename(index), record), True
