"""import-rtde: UR's RTDE record-example CSV -> a 50 Hz demonstration record."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from drake_polish.commands import import_rtde as command
from drake_polish.data import datasets as ds
from drake_polish.data import rtde
from drake_polish.dmp import quaternion as quat
from drake_polish.errors import InputError

RATE = 125.0  # record.py's default --frequency


def truth(t):
    """A polishing-like pass: strokes in x, y, a slowly turning tool, a pressing force."""
    p = np.column_stack([0.55 + 0.05 * np.sin(0.8 * t), 0.02 * t, 0.1 + 0.001 * np.cos(t)])
    # Rotation vectors of about 180 degrees about a tilting axis: UR poses near "tool down"
    # sit right where a rotation vector jumps (|r| -> pi flips the axis), a real case.
    angle = np.pi - 0.05 + 0.1 * np.sin(0.5 * t)
    axis = np.column_stack([np.cos(0.2 * t), np.sin(0.2 * t), 0.1 + 0 * t])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # The controller reports |r| <= pi: beyond pi the same rotation is (angle - 2 pi) * axis,
    # so the vector jumps from about +pi*axis to -pi*axis mid-recording.
    angle = np.where(angle > np.pi, angle - 2 * np.pi, angle)
    rv = angle[:, None] * axis
    wrench = np.column_stack([2 * np.sin(t), np.cos(t), 22.5 + 1.5 * np.sin(0.8 * t), 0.1 * t, -0.05 * t, 0 * t])
    return p, rv, wrench


EXTRA_COLUMNS = ["target_q", "actual_TCP_speed"]  # other VECTOR6D fields the recipe may hold


def write_rtde_csv(path, t, p, rv, wrench, delimiter=" ", drop=None, corrupt=None):
    """The file as rtde/csv_writer.py writes it: header `name` / `name_0..5`, one row per sample."""
    header = ["timestamp"]
    for name in ("target_q", "actual_TCP_pose", "actual_TCP_force", "actual_TCP_speed"):
        header += [f"{name}_{i}" for i in range(6)]
    header.append("robot_mode")
    rows = []
    for k in range(len(t)):
        pose = list(p[k]) + list(rv[k])
        row = [t[k]] + [0.1 * k] * 6 + pose + list(wrench[k]) + [0.0] * 6 + [7]
        rows.append([repr(float(v)) if not isinstance(v, int) else str(v) for v in row])
    if drop is not None:
        j = header.index(drop)
        header.pop(j)
        for r in rows:
            r.pop(j)
    if corrupt is not None:
        col, k, value = corrupt
        rows[k][header.index(col)] = value
    lines = [delimiter.join(header)] + [delimiter.join(r) for r in rows]
    path.write_text("\r\n".join(lines) + "\r\n")  # csv.writer's default line terminator
    return path


@pytest.fixture
def recording(tmp_path):
    t = 1234.5 + np.arange(0, 6.0, 1 / RATE)  # the controller's clock does not start at 0
    p, rv, wrench = truth(t - t[0])
    return write_rtde_csv(tmp_path / "robot_data.csv", t, p, rv, wrench), t


def test_import_resamples_to_50_hz(recording):
    path, t_raw = recording
    rec = rtde.import_rtde(path)
    assert rec.source == "rtde:robot_data.csv" and rec.seed is None
    np.testing.assert_allclose(np.diff(rec.t), 0.02, rtol=1e-12)
    assert rec.t[0] == 0.0 and rec.t[-1] == pytest.approx(5.98, abs=1e-9)
    p, rv, wrench = truth(rec.t)
    np.testing.assert_allclose(rec.p, p, atol=2e-5)  # linear interpolation between 8 ms samples
    np.testing.assert_allclose(rec.wrench, wrench, atol=2e-3)
    q_true = quat.from_rotation_vector(rv)
    assert np.max(np.degrees(quat.angle_between(rec.q, q_true))) < 0.01
    assert np.all(np.einsum("ij,ij->i", rec.q[1:], rec.q[:-1]) > 0)  # no sign flips
    ds.validate_demonstration(rec)
    assert rec.extra["rtde"]["median_rate_hz"] == pytest.approx(RATE, rel=1e-6)
    assert rec.extra["rtde"]["first_timestamp"] == t_raw[0]


def test_comma_separated_and_crop(tmp_path):
    t = np.arange(0, 4.0, 1 / 500.0)
    p, rv, wrench = truth(t)
    path = write_rtde_csv(tmp_path / "comma.csv", t, p, rv, wrench, delimiter=",")
    rec = rtde.import_rtde(path, start=1.0, end=3.0, negate_force=True)
    assert rec.n == 101 and rec.t[-1] == pytest.approx(2.0)
    p_true, _, w_true = truth(rec.t + 1.0)
    np.testing.assert_allclose(rec.p, p_true, atol=2e-6)
    np.testing.assert_allclose(rec.wrench, -w_true, atol=1e-3)


def run_command(argv):
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return command.run(parser.parse_args(argv))


def test_command_writes_a_record_once(recording, tmp_path, capsys):
    path, _ = recording
    out = tmp_path / "demos"
    assert run_command([str(path), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    rec = ds.load_demonstration(out / "demo_0000.npz")
    assert rec.n == 300 and rec.source == "rtde:robot_data.csv"
    # Importing the same file again does not duplicate it; a crop is a new record.
    assert run_command([str(path), "--out", str(out)]) == 0
    assert "already imported as" in capsys.readouterr().out
    assert run_command([str(path), "--out", str(out), "--start", "1"]) == 0
    assert [p.name for p in ds.demonstration_paths(out)] == ["demo_0000.npz", "demo_0001.npz"]


@pytest.mark.parametrize("drop", ["timestamp", "actual_TCP_pose_4", "actual_TCP_force_2"])
def test_missing_column_names_file_and_column(tmp_path, drop):
    t = np.arange(0, 1.0, 1 / RATE)
    path = write_rtde_csv(tmp_path / "log.csv", t, *truth(t), drop=drop)
    with pytest.raises(InputError) as err:
        rtde.import_rtde(path)
    assert err.value.key == drop and "missing column" in err.value.problem
    assert "log.csv" in str(err.value)
    out = tmp_path / "out"
    with pytest.raises(InputError, match=drop):
        run_command([str(path), "--out", str(out)])
    assert not out.exists()


@pytest.mark.parametrize(
    "corrupt, key, words",
    [
        (("actual_TCP_force_1", 5, "abc"), "actual_TCP_force_1", "line 7: not a number"),
        (("actual_TCP_pose_0", 3, "nan"), "actual_TCP_pose_0", "not finite"),
        (("timestamp", 10, "0.01"), "timestamp", "strictly increasing"),
    ],
)
def test_malformed_values(tmp_path, corrupt, key, words):
    t = np.arange(0, 1.0, 1 / RATE)
    path = write_rtde_csv(tmp_path / "bad.csv", t, *truth(t), corrupt=corrupt)
    with pytest.raises(InputError) as err:
        rtde.import_rtde(path)
    assert err.value.key == key and words in err.value.problem and "bad.csv" in str(err.value)


def test_file_level_errors(tmp_path):
    with pytest.raises(InputError, match="no such RTDE recording"):
        rtde.import_rtde(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(InputError, match="empty file"):
        rtde.import_rtde(tmp_path / "empty.csv")
    (tmp_path / "binary.csv").write_bytes(b"\x00\xff\xfe\x81" * 20)
    with pytest.raises(InputError, match="binary"):
        rtde.import_rtde(tmp_path / "binary.csv")
    t = np.arange(0, 1.0, 1 / RATE)
    path = write_rtde_csv(tmp_path / "short_row.csv", t, *truth(t))
    lines = path.read_text().splitlines()
    lines[4] = " ".join(lines[4].split()[:-3])
    path.write_text("\n".join(lines))
    with pytest.raises(InputError, match="line 5 has"):
        rtde.import_rtde(path)
    gap = np.concatenate([t[:50], t[80:]])  # 240 ms of samples missing
    path = write_rtde_csv(tmp_path / "gap.csv", gap, *truth(gap))
    with pytest.raises(InputError, match="gap"):
        rtde.import_rtde(path)
