"""Bad inputs everywhere a user can give one, table-driven, through the CLI.

Each case makes one bad file (or argument) next to good ones, runs `drake-polish ...` in
process (drake_polish.cli.main) and checks: exit code 2; stderr is exactly one line naming
the file (or argument) and the problem; no traceback; nothing written under the case's
output path. A few cases also run the real console entry point in a subprocess.
"""

import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

from drake_polish.cli import main
from drake_polish.data import datasets as ds
from drake_polish.dmp import save_skill
from drake_polish.feedback.checkpoint import save_checkpoint
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.models import build_model
from drake_polish.scenario import Scenario
from drake_polish.sim.closed_loop import drawing_skill

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """Good inputs the bad ones are made from: a skill, a model file, an episode directory
    and an RTDE recording."""
    root = tmp_path_factory.mktemp("good")
    skill = drawing_skill(Scenario())
    save_skill(root / "skill", skill.dmp, skill.expected_force, meta={"test": True})
    model = build_model(FeedbackConfig(arch="linear", n_basis=skill.dmp.n_basis, alpha_s=skill.dmp.alpha_s))
    save_checkpoint(root / "model.pt", model)
    n = 100
    t = np.arange(n) / ds.SAMPLE_RATE_HZ
    s = np.exp(-t / 2.0)
    episodes = root / "episodes"
    for i in range(2):
        ds.save_episode(
            episodes / ds.episode_filename(i),
            ds.TrainingEpisode(t=t, dF=np.full((n, 6), 0.1 * i), s=s, u=s, C=np.zeros((n, 3)), seed=i, dataset=1),
        )
    rate = 125.0
    tt = np.arange(400) / rate
    header = ["timestamp"] + [f"actual_TCP_pose_{i}" for i in range(6)] + [f"actual_TCP_force_{i}" for i in range(6)]
    rows = [[f"{v:.6f}" for v in [tk, 0.55, 0.0, 0.1, np.pi, 0.0, 0.0, 0, 0, 22.0, 0, 0, 0]] for tk in tt]
    csv = root / "rtde.csv"
    csv.write_text("\n".join([" ".join(header)] + [" ".join(r) for r in rows]) + "\n")
    return root


class _Evil:
    """A pickle that runs code when unpickled: it would create `marker`."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def _copy_tree(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _rewrite_npz(path: Path, **changes):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


@dataclass
class Case:
    """make(good, tmp) -> (argv, out, expected): the arguments, the output path that must stay
    empty, and words the one-line message must contain (the file or argument, the problem)."""

    name: str
    make: Callable


def _simulate(good, tmp, skill=None, feedback="none", extra=()):
    out = tmp / "out"
    argv = [
        "simulate",
        "--skill",
        str(skill or good / "skill"),
        "--feedback",
        str(feedback),
        "--duration",
        "0.1",
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]
    return argv, out


def scenario_unknown_key(good, tmp):
    f = tmp / "bad.yaml"
    f.write_text("wheel:\n  radius: 0.0125\n  colour: red\n")
    return (*_simulate(good, tmp, extra=["--scenario", str(f)]), ["bad.yaml", "wheel.colour"])


def scenario_wrong_type(good, tmp):
    f = tmp / "typed.yaml"
    f.write_text("sensor:\n  rate_hz: fast\n")
    return (*_simulate(good, tmp, extra=["--scenario", str(f)]), ["typed.yaml", "sensor.rate_hz"])


def scenario_not_yaml(good, tmp):
    f = tmp / "broken.yaml"
    f.write_text("wheel: {radius: [0.01\n")
    return (*_simulate(good, tmp, extra=["--scenario", str(f)]), ["broken.yaml", "YAML"])


def scenario_impossible_value(good, tmp):
    f = tmp / "neg.yaml"
    f.write_text("plant_config:\n  time_step: -0.001\n")
    return (*_simulate(good, tmp, extra=["--scenario", str(f)]), ["neg.yaml", "plant_config.time_step", "> 0"])


def scenario_missing(good, tmp):
    return (*_simulate(good, tmp, extra=["--scenario", str(tmp / "nope.yaml")]), ["nope.yaml", "no such"])


def scenario_bad_fault(good, tmp):
    return (
        *_simulate(good, tmp, extra=["--set", "sensor: {faults: [{kind: gremlin, start: 1}]}"]),
        ["--set", "sensor.faults[0].kind", "gremlin"],
    )


def scenario_bad_safety(good, tmp):
    return (
        *_simulate(good, tmp, extra=["--set", "safety: {max_normal_force: -5}"]),
        ["--set", "safety.max_normal_force"],
    )


def skill_missing(good, tmp):
    return (*_simulate(good, tmp, skill=tmp / "no_skill"), ["no_skill", "no such skill directory"])


def skill_json_corrupt(good, tmp):
    d = _copy_tree(good / "skill", tmp / "skill")
    (d / "skill.json").write_text('{"format": "drake_polish.skill", "version": 1, ')
    return (*_simulate(good, tmp, skill=d), ["skill.json", "not valid JSON"])


def skill_npz_truncated(good, tmp):
    d = _copy_tree(good / "skill", tmp / "skill")
    data = (d / "skill.npz").read_bytes()
    (d / "skill.npz").write_bytes(data[: len(data) // 2])
    return (*_simulate(good, tmp, skill=d), ["skill.npz"])


def skill_nan_weights(good, tmp):
    d = _copy_tree(good / "skill", tmp / "skill")
    with np.load(d / "skill.npz") as data:
        w = data["dmp.w_p"].copy() if "dmp.w_p" in data.files else None
        key = "dmp.w_p" if w is not None else next(k for k in data.files if k.startswith("dmp.w"))
        w = data[key].copy()
    w.flat[0] = np.nan
    _rewrite_npz(d / "skill.npz", **{key: w})
    return (*_simulate(good, tmp, skill=d), ["skill.npz", "NaN"])


def skill_future_version(good, tmp):
    d = _copy_tree(good / "skill", tmp / "skill")
    text = (d / "skill.json").read_text().replace('"version": 1', '"version": 99')
    (d / "skill.json").write_text(text)
    return (*_simulate(good, tmp, skill=d), ["skill.json", "99"])


def _collect(good, tmp, skill):
    # Two workers: a skill that only failed inside them would break the pool (exit 1).
    out = tmp / "out"
    return [
        "collect",
        "--dataset",
        "2",
        "--episodes",
        "2",
        "--workers",
        "2",
        "--skill",
        str(skill),
        "--out",
        str(out),
        "--no-progress",
    ], out


def skill_collect_not_a_skill(good, tmp):
    d = tmp / "not_a_skill"
    d.mkdir()
    (d / "notes.txt").write_text("not a skill\n")
    return (*_collect(good, tmp, d), ["not_a_skill", "skill.json", "no such file"])


def skill_collect_no_expected_force(good, tmp):
    skill = drawing_skill(Scenario())
    d = save_skill(tmp / "skill", skill.dmp, None)
    return (*_collect(good, tmp, d), ["skill.npz", "no expected force profile"])


def skill_collect_demonstration_missing(good, tmp):
    import json

    d = _copy_tree(good / "skill", tmp / "skill")
    info = json.loads((d / "skill.json").read_text())
    info["meta"]["demonstration"] = "gone.npz"  # the reference of every episode's target
    (d / "skill.json").write_text(json.dumps(info))
    return (*_collect(good, tmp, d), ["gone.npz", "no such file"])


def checkpoint_garbage(good, tmp):
    f = tmp / "garbage.pt"
    f.write_bytes(b"\x00not a torch file" * 10)
    return (*_simulate(good, tmp, feedback=f), ["garbage.pt", "not a readable model file"])


def checkpoint_code(good, tmp):
    """A model file whose pickle would run code: weights_only refuses it, nothing runs."""
    f = tmp / "evil.pt"
    marker = tmp / "pwned"
    torch.save({"meta": "{}", "state_dict": {}, "payload": _Evil(marker)}, f)
    argv, out = _simulate(good, tmp, feedback=f)
    return argv, out, ["evil.pt", "not a readable model file"], marker


def checkpoint_foreign(good, tmp):
    f = tmp / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, f)
    return (*_simulate(good, tmp, feedback=f), ["foreign.pt", "not a drake_polish model file"])


def checkpoint_wrong_shapes(good, tmp):
    f = tmp / "shapes.pt"
    obj = torch.load(good / "model.pt", weights_only=True)
    obj["state_dict"] = {
        k: torch.zeros(v.shape[0] + 1, *v.shape[1:]) if v.ndim else v for k, v in obj["state_dict"].items()
    }
    torch.save(obj, f)
    return (*_simulate(good, tmp, feedback=f), ["shapes.pt", "do not fit"])


def _train(good, tmp, data):
    out = tmp / "model_out.pt"
    return ["train", "--arch", "linear", "--data", str(data), "--out", str(out), "--epochs", "1", "--no-progress"], out


def dataset_empty(good, tmp):
    d = tmp / "empty"
    d.mkdir()
    return (*_train(good, tmp, d), ["empty", "no training episodes"])


def dataset_nan(good, tmp):
    d = _copy_tree(good / "episodes", tmp / "episodes")
    path = d / ds.episode_filename(1)
    with np.load(path) as data:
        dF = data["dF"].copy()
    dF[5, 2] = np.nan
    _rewrite_npz(path, dF=dF)
    return (*_train(good, tmp, d), ["episode_0001.npz", "dF", "non-finite"])


def dataset_sidecar_version(good, tmp):
    d = _copy_tree(good / "episodes", tmp / "episodes")
    side = d / "episode_0000.json"
    side.write_text(side.read_text().replace('"version": 1', '"version": 7'))
    return (*_train(good, tmp, d), ["episode_0000.json", "version"])


def dataset_not_npz(good, tmp):
    d = _copy_tree(good / "episodes", tmp / "episodes")
    (d / "episode_0001.npz").write_text("t,dF\n0,1\n")
    return (*_train(good, tmp, d), ["episode_0001.npz", "npz"])


def dataset_wrong_rate(good, tmp):
    d = _copy_tree(good / "episodes", tmp / "episodes")
    with np.load(d / "episode_0000.npz") as data:
        t = data["t"] * 2.0  # 25 Hz
    _rewrite_npz(d / "episode_0000.npz", t=t)
    return (*_train(good, tmp, d), ["episode_0000.npz", "50 Hz"])


def _import(good, tmp, csv):
    out = tmp / "demos"
    return ["import-rtde", str(csv), "--out", str(out)], out


def _bad_csv(good, tmp, name, edit):
    lines = (good / "rtde.csv").read_text().splitlines()
    lines = edit(lines)
    f = tmp / name
    f.write_text("\n".join(lines) + "\n")
    return f


def rtde_missing_column(good, tmp):
    def drop_force(lines):
        return [" ".join(line.split()[:7]) for line in lines]

    f = _bad_csv(good, tmp, "noforce.csv", drop_force)
    return (*_import(good, tmp, f), ["noforce.csv", "missing column", "actual_TCP_force_0"])


def rtde_not_a_number(good, tmp):
    def corrupt(lines):
        row = lines[10].split()
        row[3] = "abc"
        lines[10] = " ".join(row)
        return lines

    f = _bad_csv(good, tmp, "nan.csv", corrupt)
    return (*_import(good, tmp, f), ["nan.csv", "line 11", "not a number"])


def rtde_time_backwards(good, tmp):
    def swap(lines):
        lines[20], lines[21] = lines[21], lines[20]
        return lines

    f = _bad_csv(good, tmp, "backwards.csv", swap)
    return (*_import(good, tmp, f), ["backwards.csv", "increasing"])


def rtde_binary(good, tmp):
    f = tmp / "binary.csv"
    f.write_bytes(bytes(range(256)) * 4)
    return (*_import(good, tmp, f), ["binary.csv"])


def rtde_short_row(good, tmp):
    def cut(lines):
        lines[30] = " ".join(lines[30].split()[:5])
        return lines

    f = _bad_csv(good, tmp, "short.csv", cut)
    return (*_import(good, tmp, f), ["short.csv", "line 31", "fields"])


def cli_negative_duration(good, tmp):
    argv, out = _simulate(good, tmp)
    argv[argv.index("--duration") + 1] = "-1"
    return argv, out, ["--duration", "> 0"]


def cli_nan_duration(good, tmp):
    argv, out = _simulate(good, tmp)
    argv[argv.index("--duration") + 1] = "nan"
    return argv, out, ["--duration", "> 0"]


def cli_not_a_float(good, tmp):
    argv, out = _simulate(good, tmp)
    argv[argv.index("--duration") + 1] = "soon"
    return argv, out, ["--duration", "invalid float value", "soon"]


def cli_press_depth(good, tmp):
    return ["press", "--depth", "0.5"], tmp / "nothing", ["--depth", "0.005"]


def cli_diagram_suffix(good, tmp):
    out = tmp / "loop.txt"
    return ["diagram", "--out", str(out)], out, ["loop.txt", ".svg"]


def cli_unknown_command(good, tmp):
    return ["polish-everything"], tmp / "nothing", ["invalid choice", "polish-everything"]


def cli_missing_required(good, tmp):
    return ["simulate", "--out", str(tmp / "o")], tmp / "o", ["--skill", "required"]


def cli_sweep_negative_seed(good, tmp):
    return ["sweep", "--out", str(tmp / "o"), "--seeds", "-1"], tmp / "o", ["--seeds", ">= 0", "-1"]


def cli_train_epochs(good, tmp):
    argv, out = _train(good, tmp, good / "episodes")
    argv[argv.index("--epochs") + 1] = "-3"
    return argv, out, ["epochs"]


def _train_config(good, tmp, name, text):
    argv, out = _train(good, tmp, good / "episodes")
    f = tmp / name
    if text is not None:
        f.write_text(text)
    return [*argv, "--config", str(f)], out


def cli_train_config_not_yaml(good, tmp):
    return (*_train_config(good, tmp, "train_broken.yaml", "epochs: [1\n"), ["train_broken.yaml", "while parsing"])


def cli_train_config_unknown_key(good, tmp):
    return (*_train_config(good, tmp, "train_unknown.yaml", "epochz: 3\n"), ["train_unknown.yaml", "epochz"])


def cli_train_config_moved_key(good, tmp):
    """A key of TrainingConfig.experimental at the top level: the file, the key, where it went."""
    return (
        *_train_config(good, tmp, "train_moved.yaml", "keep_best: true\n"),
        ["train_moved.yaml", "keep_best", "experimental: {keep_best: ...}"],
    )


def cli_train_config_wrong_type(good, tmp):
    return (*_train_config(good, tmp, "train_typed.yaml", "epochs: many\n"), ["train_typed.yaml", "many"])


def cli_train_config_bad_value(good, tmp):
    return (
        *_train_config(good, tmp, "train_arch.yaml", "model: {arch: magic}\n"),
        ["train_arch.yaml", "model.arch", "magic"],
    )


def cli_train_config_missing(good, tmp):
    return (*_train_config(good, tmp, "train_nope.yaml", None), ["train_nope.yaml", "no such training config file"])


def _demonstrate(good, tmp, extra=()):
    # --duration 2: a case that is not refused up front simulates 4 s, not the default 27.
    out = tmp / "skill_out"
    return ["demonstrate", "--out", str(out), "--duration", "2", "--no-progress", *extra], out


def scenario_demonstrate_missing(good, tmp):
    return (*_demonstrate(good, tmp, ["--scenario", str(tmp / "nope.yaml")]), ["nope.yaml", "no such scenario file"])


def scenario_demonstrate_not_yaml(good, tmp):
    f = tmp / "broken.yaml"
    f.write_text("demonstrator: {force_mean: [22\n")
    return (*_demonstrate(good, tmp, ["--scenario", str(f)]), ["broken.yaml", "not valid YAML"])


def scenario_demonstrate_set_not_yaml(good, tmp):
    return (*_demonstrate(good, tmp, ["--set", "demonstrator: {force_mean: [22"]), ["--set", "not valid YAML"])


def scenario_demonstrate_set_unknown_key(good, tmp):
    return (*_demonstrate(good, tmp, ["--set", "demonstrator: {speed: 3}"]), ["--set", "demonstrator.speed"])


def scenario_demonstrate_set_impossible(good, tmp):
    return (
        *_demonstrate(good, tmp, ["--set", "demonstrator: {force_mean: -5}"]),
        ["--set", "demonstrator.force_mean", "> 0"],
    )


def scenario_demonstrate_sensor_rate(good, tmp):
    # Refused up front: it used to fail after the simulation, with scenario.yaml written.
    return (*_demonstrate(good, tmp, ["--set", "sensor: {rate_hz: 100}"]), ["--set", "sensor.rate_hz", "50 Hz"])


def cli_demonstrate_duration_zero(good, tmp):
    argv, out = _demonstrate(good, tmp)
    argv[argv.index("--duration") + 1] = "0"
    return argv, out, ["--duration", "> 0"]


def cli_demonstrate_duration_negative(good, tmp):
    argv, out = _demonstrate(good, tmp)
    argv[argv.index("--duration") + 1] = "-2"
    return argv, out, ["--duration", "> 0"]


def cli_demonstrate_duration_nan(good, tmp):
    argv, out = _demonstrate(good, tmp)
    argv[argv.index("--duration") + 1] = "nan"
    return argv, out, ["--duration", "> 0"]


def cli_demonstrate_out_is_a_file(good, tmp):
    argv, _ = _demonstrate(good, tmp)
    f = tmp / "taken"
    f.write_text("not a directory\n")
    argv[argv.index("--out") + 1] = str(f)
    return argv, tmp / "nothing", ["taken", "--out", "must be a directory"]


def cli_ilc_run_without_environments(good, tmp):
    """A run directory whose reproduction has not got to its held-out environments yet."""
    run = tmp / "run"
    shutil.copytree(good / "skill", run / "skill")
    out = tmp / "ilc"
    return ["ilc", "--run", str(run), "--out", str(out)], out, ["run", "no held-out environments", "--until collect"]


def cli_gain_search_run_missing(good, tmp):
    """--run names no run directory: refused before --out is made."""
    out = tmp / "search"
    argv = ["gain-search", "--run", str(tmp / "no_run"), "--out", str(out), "--archs", "linear"]
    return argv, out, ["no_run", "reproduce.yaml", "no such reproduce config"]


def cli_dagger_run_missing(good, tmp):
    out = tmp / "dagger"
    return ["dagger", "--run", str(tmp / "no_run"), "--out", str(out)], out, ["no_run", "no such reproduce config"]


CASES = [
    Case(f.__name__, f)
    for f in (
        scenario_unknown_key,
        scenario_wrong_type,
        scenario_not_yaml,
        scenario_impossible_value,
        scenario_missing,
        scenario_bad_fault,
        scenario_bad_safety,
        skill_missing,
        skill_json_corrupt,
        skill_npz_truncated,
        skill_nan_weights,
        skill_future_version,
        skill_collect_not_a_skill,
        skill_collect_no_expected_force,
        skill_collect_demonstration_missing,
        checkpoint_garbage,
        checkpoint_code,
        checkpoint_foreign,
        checkpoint_wrong_shapes,
        dataset_empty,
        dataset_nan,
        dataset_sidecar_version,
        dataset_not_npz,
        dataset_wrong_rate,
        rtde_missing_column,
        rtde_not_a_number,
        rtde_time_backwards,
        rtde_binary,
        rtde_short_row,
        cli_negative_duration,
        cli_nan_duration,
        cli_not_a_float,
        cli_press_depth,
        cli_diagram_suffix,
        cli_unknown_command,
        cli_missing_required,
        cli_sweep_negative_seed,
        cli_train_epochs,
        cli_train_config_not_yaml,
        cli_train_config_unknown_key,
        cli_train_config_moved_key,
        cli_train_config_wrong_type,
        cli_train_config_bad_value,
        cli_train_config_missing,
        scenario_demonstrate_missing,
        scenario_demonstrate_not_yaml,
        scenario_demonstrate_set_not_yaml,
        scenario_demonstrate_set_unknown_key,
        scenario_demonstrate_set_impossible,
        scenario_demonstrate_sensor_rate,
        cli_demonstrate_duration_zero,
        cli_demonstrate_duration_negative,
        cli_demonstrate_duration_nan,
        cli_demonstrate_out_is_a_file,
        cli_ilc_run_without_environments,
        cli_gain_search_run_missing,
        cli_dagger_run_missing,
    )
]


def _run_main(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors
        return exc.code


def _params(cases):
    return [pytest.param(c, id=c.name) for c in cases]


@pytest.mark.parametrize("case", _params(CASES))
def test_bad_input(case, good, tmp_path, capsys):
    made = case.make(good, tmp_path)
    argv, out, expected = made[:3]
    marker = made[3] if len(made) > 3 else None
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = _run_main(argv)
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2, f"exit code {code}; stderr: {err}"
    assert len(err.splitlines()) == 1, f"not one line:\n{err}"
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    for word in expected:
        assert word in err, f"{word!r} not in {err!r}"
    assert not out.exists() or (out.is_dir() and not any(out.iterdir())), f"partial output: {list(out.rglob('*'))}"
    after = sorted(p.name for p in tmp_path.rglob("*"))
    assert before == after, f"files appeared: {set(after) - set(before)}"  # no temporaries left
    if marker is not None:
        assert not marker.exists(), "the model file's pickle ran code"


def test_enough_distinct_cases():
    kinds = {c.name.split("_")[0] for c in CASES}
    assert kinds == {"scenario", "skill", "checkpoint", "dataset", "rtde", "cli"}
    assert len(CASES) >= 15


@pytest.mark.slow  # a fresh interpreter (pydrake, torch) per case
@pytest.mark.parametrize(
    "case",
    _params(
        [
            c
            for c in CASES
            if c.name
            in (
                "scenario_unknown_key",
                "skill_npz_truncated",
                "checkpoint_code",
                "cli_not_a_float",
                "skill_collect_not_a_skill",
                "cli_train_config_not_yaml",
            )
        ]
    ),
)
def test_console_script_in_a_subprocess(case, good, tmp_path):
    """The installed entry point behaves the same (exit 2, one line, no traceback)."""
    made = case.make(good, tmp_path)
    argv, out, expected = made[:3]
    proc = subprocess.run(
        [sys.executable, "-m", "drake_polish.cli", *argv], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for word in expected:
        assert word in proc.stderr
    assert not out.exists() or not any(out.iterdir())
    if len(made) > 3:
        assert not made[3].exists()
