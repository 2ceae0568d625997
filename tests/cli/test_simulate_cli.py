"""`demonstrate`, `simulate` and `diagram` from the command line; the force metrics."""

import json

import numpy as np
import pytest

from drake_polish.cli import main
from drake_polish.scenario import package_path
from drake_polish.sim.closed_loop import LOG_KEYS
from drake_polish.sim.metrics import force_metrics, normal_force, timing_metrics

pytestmark = pytest.mark.slow  # demonstrate and simulate through the command line


def test_force_metrics_numbers():
    t = np.arange(10) * 0.1
    F_ref = np.full(10, 20.0)
    F = F_ref.copy()
    F[:5] += 2.0  # first half 2 N too high
    F[9] = 0.5  # one sample out of contact
    m = force_metrics(t, F, F_ref)
    assert m["force_rmse_first_half_n"] == pytest.approx(2.0)
    assert m["force_rmse_second_half_n"] == pytest.approx(np.sqrt(19.5**2 / 5))
    assert m["force_rmse_n"] == pytest.approx(np.sqrt((5 * 4 + 19.5**2) / 10))
    assert m["force_max_n"] == 22.0
    assert m["contact_lost_s"] == pytest.approx(0.1)
    assert timing_metrics(5.0, 2.0)["real_time_factor"] == 2.5
    w = np.array([[1.0, 2.0, 3.0, 0, 0, 0]])
    assert normal_force(w, [0, 0, 1])[0] == 3.0
    with pytest.raises(ValueError):
        force_metrics(t, F[:3], F_ref)


@pytest.fixture(scope="module")
def skill_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("skill")
    assert main(["demonstrate", "--duration", "2", "--out", str(out), "--no-progress"]) == 0
    return out


def test_demonstrate_writes_the_skill_and_the_demonstration(skill_dir, capsys):
    for name in (
        "skill.npz",
        "skill.json",
        "demonstration.npz",
        "demonstration.json",
        "scenario.yaml",
        "demonstration_summary.json",
    ):
        assert (skill_dir / name).is_file(), name
    from drake_polish.data.datasets import load_demonstration
    from drake_polish.dmp import load_skill

    skill = load_skill(skill_dir)
    assert skill.expected_force is not None
    assert skill.dmp.tau == pytest.approx(2.0)
    rec = load_demonstration(skill_dir / "demonstration.npz")
    assert rec.t.shape == (101,)
    summary = json.loads((skill_dir / "demonstration_summary.json").read_text())
    assert summary["demonstrator"]["force_rmse_n"] < 0.07  # measured 0.023 N: ~3x


def _simulate(skill_dir, out, *args) -> int:
    """drake-polish simulate --skill SKILL --out OUT ARGS..., its exit code."""
    return main(["simulate", "--skill", str(skill_dir), "--out", str(out), *args])


def test_simulate_writes_log_and_metrics(skill_dir, tmp_path, capsys):
    out = tmp_path / "run"
    assert _simulate(skill_dir, out, "--feedback", "none", "--duration", "1", "--no-progress") == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "force_rmse_n",
        "force_rmse_first_half_n",
        "force_max_n",
        "contact_lost_s",
        "real_time_factor",
        "sim_s",
        "wall_s",
    ):
        assert np.isfinite(metrics[key]), key
        assert printed[key] == metrics[key]
    assert metrics["sim_s"] == 1.0
    assert metrics["force_rmse_n"] < 0.25  # measured 0.082 N (1 s of the 2 s skill): ~3x
    with np.load(out / "log.npz") as log:
        assert set(log.files) == set(LOG_KEYS)
        for key in log.files:
            assert np.all(np.isfinite(log[key])), key
        assert log["t"].shape == (51,)
        assert log["joint_positions"].shape == (51, 6)


def _one_line_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if not line.startswith(("WARNING:drake", "INFO:drake"))]
    assert len(err) == 1, err
    return err[0]


def test_bad_skill_directory_exit_code_2(tmp_path, capsys):
    assert main(["simulate", "--skill", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "no such skill directory" in _one_line_error(capsys)
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "skill.json").write_text("{not json")
    assert main(["simulate", "--skill", str(tmp_path / "broken"), "--out", str(tmp_path / "o")]) == 2
    assert "skill.json" in _one_line_error(capsys)
    assert not (tmp_path / "o").exists()


def test_bad_scenario_exit_code_2(skill_dir, tmp_path, capsys):
    assert _simulate(skill_dir, tmp_path / "o", "--set", "plant_config: {time_step: -0.001}") == 2
    assert "time_step" in _one_line_error(capsys)
    assert _simulate(skill_dir, tmp_path / "o", "--scenario", str(tmp_path / "missing.yaml")) == 2
    assert "no such scenario file" in _one_line_error(capsys)
    assert _simulate(skill_dir, tmp_path / "o", "--duration", "-1") == 2
    assert "--duration" in _one_line_error(capsys)


def test_diagram_command_writes_graphviz(tmp_path, capsys):
    out = tmp_path / "loop.dot"
    assert main(["diagram", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("digraph") and "impedance" in text and "force_error" in text
    assert main(["diagram", "--out", str(tmp_path / "loop.txt")]) == 2
    _one_line_error(capsys)


def _unpack_msgpack(data: bytes):
    """The msgpack subset Meshcat's messages use (maps, arrays, strings, numbers, bools,
    nil, bin/ext as bytes): the replay's recorded animation without a msgpack dependency."""
    import struct

    def read(i):
        b = data[i]
        i += 1
        if b <= 0x7F:
            return b, i
        if b >= 0xE0:
            return b - 0x100, i
        if 0x80 <= b <= 0x8F:
            return read_map(i, b & 0x0F)
        if 0x90 <= b <= 0x9F:
            return read_array(i, b & 0x0F)
        if 0xA0 <= b <= 0xBF:
            n = b & 0x1F
            return data[i : i + n].decode(), i + n
        fixed = {0xC0: None, 0xC2: False, 0xC3: True}
        if b in fixed:
            return fixed[b], i
        scalars = {
            0xCA: ">f",
            0xCB: ">d",
            0xCC: ">B",
            0xCD: ">H",
            0xCE: ">I",
            0xCF: ">Q",
            0xD0: ">b",
            0xD1: ">h",
            0xD2: ">i",
            0xD3: ">q",
        }
        if b in scalars:
            fmt = scalars[b]
            return struct.unpack_from(fmt, data, i)[0], i + struct.calcsize(fmt)
        sized = {
            0xC4: (">B", "bin"),
            0xC5: (">H", "bin"),
            0xC6: (">I", "bin"),
            0xD9: (">B", "str"),
            0xDA: (">H", "str"),
            0xDB: (">I", "str"),
            0xDC: (">H", "array"),
            0xDD: (">I", "array"),
            0xDE: (">H", "map"),
            0xDF: (">I", "map"),
            0xC7: (">B", "ext"),
            0xC8: (">H", "ext"),
            0xC9: (">I", "ext"),
        }
        if b in sized:
            fmt, kind = sized[b]
            n = struct.unpack_from(fmt, data, i)[0]
            i += struct.calcsize(fmt)
            if kind == "array":
                return read_array(i, n)
            if kind == "map":
                return read_map(i, n)
            if kind == "ext":
                i += 1  # the type byte
            raw = data[i : i + n]
            return (raw.decode() if kind == "str" else raw), i + n
        if 0xD4 <= b <= 0xD8:  # fixext 1..16
            n = 1 << (b - 0xD4)
            return data[i + 1 : i + 1 + n], i + 1 + n
        raise ValueError(f"msgpack byte 0x{b:02x} at {i - 1}")

    def read_array(i, n):
        out = []
        for _ in range(n):
            v, i = read(i)
            out.append(v)
        return out, i

    def read_map(i, n):
        out = {}
        for _ in range(n):
            k, i = read(i)
            v, i = read(i)
            out[k] = v
        return out, i

    value, end = read(0)
    assert end == len(data), "trailing bytes"
    return value


def test_meshcat_replay_is_written_with_contact_forces(skill_dir, tmp_path):
    """The self-contained replay holds a recorded animation of the whole run: at 30 fps, one
    frame per 1/30 s from the start of the pass to its end (the run's log), every tracked
    robot link and the contact-force arrows in it."""
    import base64
    import re

    html = tmp_path / "replay.html"
    assert (
        _simulate(skill_dir, tmp_path / "run", "--duration", "0.3", "--meshcat-html", str(html), "--no-progress") == 0
    )
    text = html.read_text()
    assert "<script src=" not in text  # self-contained
    blobs = [base64.b64decode(b) for b in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", text)]
    animation = [b for b in blobs if b"set_animation" in b]
    assert len(animation) == 1, "no recorded animation" if not animation else "more than one"
    message = _unpack_msgpack(animation[0])
    assert message["type"] == "set_animation"
    clips = {a["path"]: a["clip"] for a in message["animations"]}
    assert {clip["fps"] for clip in clips.values()} == {30.0}
    assert any("contact_forces" in path for path in clips)  # the contact arrows are part of the replay
    with np.load(tmp_path / "run" / "log.npz") as log:
        t = log["t"]
    # The frames of the arm's last link and the wheel: consecutive, from the pass's start to its end.
    links = [p for p in clips if p.endswith(("/wrist_3_link", "/wheel"))]
    assert len(links) == 2, sorted(clips)
    for path in links:
        (track,) = [tr for tr in clips[path]["tracks"] if tr["name"] == ".position"]
        frames = [k["time"] for k in track["keys"]]
        assert frames == list(range(frames[0], frames[-1] + 1)), path  # one key per frame, no gap
        assert frames[0] <= 1  # recording from the first publish after t = 0
        fps = clips[path]["fps"]
        assert abs(frames[-1] / fps - t[-1]) <= 1.0 / fps + 1e-9, (path, frames[-1], t[-1])
        assert len(frames) >= round((t[-1] - t[0]) * fps)


def test_demonstrate_and_simulate_on_a_curved_part(tmp_path):
    """The commands on models/scenarios/curved_convex.yaml: the skill demonstrated there, its
    pass without feedback, the metrics along the local normal and the tool's angle to it."""
    scenario = str(package_path("models/scenarios/curved_convex.yaml"))
    skill = tmp_path / "skill"
    assert main(["demonstrate", "--scenario", scenario, "--duration", "2", "--out", str(skill), "--no-progress"]) == 0
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", scenario, "--skill", str(skill), "--out", str(out), "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # a 2 s pass (the goal, <= 0.1 N, is on longer ones: tests/sim/test_curved_pass.py): 0.17 N measured
    assert metrics["force_rmse_n"] < 0.3 and metrics["tool_to_normal_max_deg"] < 1.0
    with np.load(out / "log.npz") as log:
        assert log["n_B"].shape == (log["t"].size, 3)
    assert (out / "removal.png").is_file()
