"""Training on synthetic episodes with a known ground truth (feedback/synthetic.py).

Dynamic target (C driven by dF through a second-order system): the loss falls by orders of
magnitude and PMDRNN, run free as deployed, reaches a far lower validation error than the
memoryless PMNN, as the paper claims for dynamic systems. Static target: both fit.
Coarse settings (4 s episodes, 10 phase kernels, 300 epochs) keep the module fast.
"""

import json
import math

import numpy as np
import pytest
import torch

from drake_polish import cli
from drake_polish.data.datasets import episode_filename, save_episode
from drake_polish.errors import InputError
from drake_polish.feedback.checkpoint import load_checkpoint
from drake_polish.feedback.config import ExperimentalTrainingConfig, FeedbackConfig, TrainingConfig
from drake_polish.feedback.pmdrnn_kernel import lanes_available, parameter_arrays, pmdrnn_sse_grad
from drake_polish.feedback.synthetic import synthetic_episodes
from drake_polish.feedback.training import split_episodes, train

EPOCHS = 300


def _config(arch, epochs=EPOCHS, model_recurrence="full", **kw):
    return TrainingConfig(
        model=FeedbackConfig(arch=arch, n_basis=10, recurrence=model_recurrence), epochs=epochs, eval_every=50, **kw
    )


@pytest.fixture(scope="module")
def dynamic():
    # Per-channel scale: this target's channels differ 3x in RMS (1.2, 3.2, 3.7) and the
    # checks below are about every channel's dynamics being learnt. With the default common
    # scale the small channel weighs less: the loss falls to 0.055 of its start in these
    # 300 epochs (below 0.03 with the per-channel scale).
    episodes = synthetic_episodes(30, duration=4.0, target="dynamic", seed=0)
    return {
        arch: train(_config(arch, target_scale="channel"), episodes, progress=False)
        for arch in ("pmdrnn", "pmnn", "linear")
    }


@pytest.fixture(scope="module")
def static():
    episodes = synthetic_episodes(30, duration=4.0, target="static", seed=0)
    return {arch: train(_config(arch), episodes, progress=False) for arch in ("pmdrnn", "pmnn")}


def test_dynamic_target_loss_falls_by_orders_of_magnitude(dynamic):
    _, history = dynamic["pmdrnn"]
    errors = history["train_error"]
    assert len(errors) == EPOCHS and errors[0] > 0.5  # standardised targets: ~1 at the start
    assert errors[-1] < 0.03 * errors[0]
    assert history["final"]["train_error"] < 0.1  # free-running too, not only teacher-forced


def test_pmdrnn_beats_pmnn_on_a_dynamic_system(dynamic):
    pmdrnn = dynamic["pmdrnn"][1]["final"]["val_error"]  # free-running validation
    pmnn = dynamic["pmnn"][1]["final"]["val_error"]
    linear = dynamic["linear"][1]["final"]["val_error"]
    assert pmdrnn < 0.5 * pmnn and pmdrnn < 0.5 * linear
    assert pmdrnn < 0.5


def test_both_fit_a_static_target(static):
    for arch, (model, history) in static.items():
        final = history["final"]
        assert history["train_error"][-1] < 0.1 * history["train_error"][0], arch
        assert final["train_error"] < 0.1 and final["val_error"] < 0.25, (arch, final)


def test_history_records_every_epoch(dynamic):
    _, h = dynamic["pmdrnn"]
    assert h["epoch"] == list(range(1, EPOCHS + 1))
    assert all(v is not None for v in h["val_error_teacher"])
    evaluated = [e for e, v in zip(h["epoch"], h["val_error"]) if v is not None]
    assert evaluated == list(range(50, EPOCHS + 1, 50))
    assert set(h["train_episodes"]).isdisjoint(h["val_episodes"])
    assert len(h["train_episodes"]) + len(h["val_episodes"]) == 30 and len(h["val_episodes"]) == 6
    json.dumps(h)  # serialisable as it is


def test_split_is_by_whole_episodes_and_seeded():
    tr, va = split_episodes(10, 0.2, seed=3)
    assert sorted(tr + va) == list(range(10)) and len(va) == 2
    assert split_episodes(10, 0.2, seed=3) == (tr, va) and split_episodes(10, 0.2, seed=4) != (tr, va)
    assert split_episodes(1, 0.2, 0) == ([0], []) and len(split_episodes(2, 0.01, 0)[1]) == 1


def test_same_seed_same_model():
    episodes = synthetic_episodes(6, duration=2.0, seed=1)
    runs = [train(_config("pmdrnn", epochs=5, seed=s), episodes, progress=False)[0] for s in (0, 0, 1)]
    a, b, c = (m.state_dict() for m in runs)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_free_running_finetune_runs_and_is_recorded():
    episodes = synthetic_episodes(4, duration=1.0, seed=2)
    _, h = train(
        _config("pmdrnn", epochs=3, experimental=ExperimentalTrainingConfig(finetune_epochs=2)),
        episodes,
        progress=False,
    )
    assert h["phase"] == ["teacher"] * 3 + ["free"] * 2 and h["val_error"][-1] is not None


def test_bad_inputs():
    with pytest.raises(InputError, match="no episodes"):
        train(_config("pmnn"), [], progress=False)
    ep = synthetic_episodes(1, duration=1.0)[0]
    ep.dF[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        train(_config("pmnn"), [ep], progress=False)
    with pytest.raises(InputError, match="learning_rate"):
        train(TrainingConfig(learning_rate=-1.0), synthetic_episodes(2, duration=1.0), progress=False)


def test_train_command(tmp_path, capsys):
    data = tmp_path / "data"
    for i, ep in enumerate(synthetic_episodes(5, duration=2.0, seed=4)):
        save_episode(data / episode_filename(i), ep)
    out = tmp_path / "model.pt"
    rc = cli.main(
        [
            "train",
            "--arch",
            "pmdrnn",
            "--data",
            str(data),
            "--out",
            str(out),
            "--epochs",
            "4",
            "--n-basis",
            "8",
            "--finetune-epochs",
            "1",
            "--no-progress",
        ]
    )
    assert rc == 0
    model = load_checkpoint(out, arch="pmdrnn")
    assert model.config.n_basis == 8 and model.meta["training"]["config"]["epochs"] == 4
    history = json.loads((tmp_path / "model.history.json").read_text())
    assert history["config"]["experimental"]["finetune_epochs"] == 1  # the flag's key
    assert history["phase"] == ["teacher"] * 4 + ["free"] and "final" in history
    assert cli.main(["train", "--arch", "pmnn", "--data", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert "no such episode directory" in capsys.readouterr().err


KERNEL_IMPLS = [
    "numba",
    pytest.param(
        "lanes",
        marks=pytest.mark.skipif(
            not lanes_available(), reason="C kernel not built (pip install -e . with a C compiler)"
        ),
    ),
]
# (impl, recurrence): the diagonal recurrence on both kernels too
KERNEL_CASES = [
    ("numba", "full"),
    ("numba", "diagonal"),
    pytest.param(
        "lanes",
        "full",
        marks=pytest.mark.skipif(
            not lanes_available(), reason="C kernel not built (pip install -e . with a C compiler)"
        ),
    ),
    pytest.param(
        "lanes",
        "diagonal",
        marks=pytest.mark.skipif(
            not lanes_available(diagonal=True),
            reason="C kernel without pmdrnn_lanes_diagonal (rebuild: pip install -e .)",
        ),
    ),
]


def _check_fused_against_autograd(data, n_hidden, seed, idx, weighted, impl, recurrence="full"):
    """The fused kernel's loss and gradients (float32) against torch's autograd of the same
    PMDRNN (float64), noisy fed-back inputs; `weighted` passes the mask as per-sample
    error weights (skip_start_s), otherwise the kernel sees only the lengths."""
    from drake_polish.feedback.models import build_model

    torch.manual_seed(seed)
    model = build_model(FeedbackConfig(arch="pmdrnn", n_hidden=n_hidden, n_basis=10, recurrence=recurrence))
    model.set_normalization(data.dF.reshape(-1, 6).mean(0), data.dF.reshape(-1, 6).std(0), [3.0, 2.0, 4.0])
    C_scale = model.C_scale.double().numpy()
    X = ((data.dF - model.dF_mean.double().numpy()) / model.dF_std.double().numpy()).astype(np.float32)
    Y = (data.C / C_scale).astype(np.float32)
    G = model.kernels.phase_modulation(data.s, data.u).astype(np.float32)
    Cin = (Y + np.random.default_rng(seed).normal(size=Y.shape)).astype(np.float32)
    idx = np.array(idx, dtype=np.int64)
    W = {"W": data.mask.astype(np.float32)} if weighted else {}
    out = pmdrnn_sse_grad(
        idx, data.lengths.astype(np.int64), X, Cin[idx], G, Y, *parameter_arrays(model), True, impl=impl, **W
    )
    forward = pmdrnn_sse_grad(
        idx, data.lengths.astype(np.int64), X, Cin[idx], G, Y, *parameter_arrays(model), False, impl=impl, **W
    )
    assert forward[0] == pytest.approx(out[0], rel=1e-12)
    ref = model.double()
    pred = ref(
        torch.tensor(data.dF),
        C_teacher=torch.tensor(Cin * C_scale, dtype=torch.float64),
        G=torch.tensor(G, dtype=torch.float64),
    )
    mask = torch.tensor(data.mask)[..., None]
    loss = (((pred / ref.C_scale - torch.tensor(Y, dtype=torch.float64)) * mask) ** 2).sum()
    loss.backward()
    assert abs(out[0] - loss.item()) <= 1e-5 * loss.item()
    grads = dict(
        zip(
            [
                "input_F.weight",
                "input_F.bias",
                "input_C1.weight",
                "input_C2.weight",
                "gru.input.weight",
                "gru.input.bias",
                "gru.U",
            ],
            out[1:8],
        )
    )
    grads.update({"pm.linear.weight": out[10], "pm.linear.bias": out[11], "out.weight": out[12]})
    for l in range(n_hidden):
        grads[f"hidden.{l}.weight"], grads[f"hidden.{l}.bias"] = out[8][l], out[9][l]
    params = dict(ref.named_parameters())
    assert set(grads) == set(params)
    for name, g in grads.items():
        expected = params[name].grad.numpy()
        assert np.abs(g - expected).max() <= 1e-4 * np.abs(expected).max(), name


@pytest.mark.parametrize("impl,recurrence", KERNEL_CASES)
def test_fused_kernel_has_torch_autograd_gradients(impl, recurrence):
    """The default training backend (pmdrnn_kernel.py, float32; both implementations, both
    recurrences: gU is (3H,) for the diagonal one) against torch's autograd of the PMDRNN
    (float64), with noisy fed-back inputs, unequal lengths, 2 hidden layers; 11 sequences,
    so the C kernel runs one full and one partial group of 8 lanes."""
    from drake_polish.feedback.data import Padded

    episodes = synthetic_episodes(11, duration=2.0, seed=5)
    for i, cut in ((1, 17), (4, 40), (9, 3)):
        for name in ("t", "dF", "s", "u", "C"):
            setattr(episodes[i], name, getattr(episodes[i], name)[:-cut])
    _check_fused_against_autograd(
        Padded.stack(episodes),
        n_hidden=2,
        seed=0,
        idx=[2, 0, 1, 3, 4, 5, 9, 7, 8, 6, 10],
        weighted=False,
        impl=impl,
        recurrence=recurrence,
    )


@pytest.mark.parametrize("impl,recurrence", KERNEL_CASES)
def test_fused_kernel_weights_the_error_per_sample(impl, recurrence):
    """skip_start_s's mask in the fused kernel (a 0/1 weight per sample on the squared
    error, the recurrence still running through the weighted-out samples) against torch's
    autograd of the masked loss."""
    from drake_polish.feedback.data import Padded

    episodes = synthetic_episodes(3, duration=2.0, seed=6)
    for name in ("t", "dF", "s", "u", "C"):
        setattr(episodes[2], name, getattr(episodes[2], name)[:-9])
    data = Padded.stack(episodes, skip_start_s=0.5)
    assert np.all(data.mask[:, :25] == 0) and np.all(data.mask[0, 25:] == 1)
    assert data.mask[2].sum() == data.lengths[2] - 25
    _check_fused_against_autograd(
        data, n_hidden=1, seed=1, idx=[1, 2, 0], weighted=True, impl=impl, recurrence=recurrence
    )


def test_skip_start_leaves_the_start_out_of_loss_and_scale():
    """skip_start_s: what the memoryless models' targets do in the skipped start changes
    neither C_scale nor the trained model; the PMDRNN's backends agree on the masked loss;
    0 (the default) is the unmasked training."""
    episodes = synthetic_episodes(6, duration=2.0, target="static", seed=3)
    spiked = synthetic_episodes(6, duration=2.0, target="static", seed=3)
    for ep in spiked:
        ep.C[:25] += 50.0 * np.sign(np.sin(np.arange(25)))[:, None]  # garbage in the first 0.5 s
    skip = ExperimentalTrainingConfig(skip_start_s=0.5)
    for arch in ("pmnn", "linear"):
        a, ha = train(_config(arch, epochs=5, experimental=skip), episodes, progress=False)
        b, hb = train(_config(arch, epochs=5, experimental=skip), spiked, progress=False)
        np.testing.assert_allclose(a.C_scale.numpy(), b.C_scale.numpy(), rtol=1e-6)
        C = np.concatenate([ep.C[25:] for i, ep in enumerate(episodes) if str(i) in ha["train_episodes"]])
        np.testing.assert_allclose(a.C_scale.double().numpy(), np.full(3, np.sqrt((C**2).mean())), rtol=1e-5)
        assert ha["final"] == pytest.approx(hb["final"], rel=1e-5)
        c, _ = train(_config(arch, epochs=5), spiked, progress=False)
        assert not np.allclose(c.C_scale.numpy(), b.C_scale.numpy())
    fused = train(
        _config("pmdrnn", epochs=2, experimental=skip, teacher_noise=0.0, dtype="float64"), spiked, progress=False
    )[1]
    plain = train(
        _config("pmdrnn", epochs=2, experimental=skip, teacher_noise=0.0, dtype="float64", backend="torch"),
        spiked,
        progress=False,
    )[1]
    assert fused["train_error"] == pytest.approx(plain["train_error"], rel=1e-6)
    assert fused["final"] == pytest.approx(plain["final"], rel=1e-6)
    for bad in (5.0, -1.0):
        with pytest.raises(InputError, match="experimental.skip_start_s"):
            train(
                _config("pmnn", epochs=1, experimental=ExperimentalTrainingConfig(skip_start_s=bad)),
                episodes,
                progress=False,
            )


def test_target_scale_common_or_per_channel():
    """C_scale: one RMS over the three channels by default (the paper's plain sum of squares),
    each channel's own with target_scale "channel"; a bad value names the key."""
    episodes = synthetic_episodes(4, duration=2.0, target="static", seed=5)
    for ep in episodes:
        ep.C[:, 0] *= 10.0  # channels of different size
    common, h = train(_config("pmnn", epochs=1), episodes, progress=False)
    channel, _ = train(_config("pmnn", epochs=1, target_scale="channel"), episodes, progress=False)
    C = np.concatenate([ep.C for i, ep in enumerate(episodes) if str(i) in h["train_episodes"]])
    np.testing.assert_allclose(common.C_scale.double().numpy(), np.full(3, np.sqrt((C**2).mean())), rtol=1e-5)
    np.testing.assert_allclose(channel.C_scale.double().numpy(), np.sqrt((C**2).mean(0)), rtol=1e-5)
    with pytest.raises(InputError, match="target_scale"):
        train(_config("pmnn", epochs=1, target_scale="median"), episodes, progress=False)


@pytest.mark.skipif(not lanes_available(), reason="C kernel not built")
@pytest.mark.parametrize(
    "recurrence",
    [
        "full",
        pytest.param(
            "diagonal",
            marks=pytest.mark.skipif(
                not lanes_available(diagonal=True), reason="C kernel without pmdrnn_lanes_diagonal"
            ),
        ),
    ],
)
def test_c_kernel_pipeline_gives_the_same_bits(monkeypatch, recurrence):
    """DRAKE_POLISH_KERNEL_THREADS=2 (the recurrence and the head as two threads) gives the
    one-thread results bit for bit: every accumulator is summed in the same order."""
    from drake_polish.feedback.data import Padded
    from drake_polish.feedback.models import build_model

    data = Padded.stack(synthetic_episodes(10, duration=3.0, seed=7))
    torch.manual_seed(3)
    model = build_model(FeedbackConfig(arch="pmdrnn", n_basis=10, recurrence=recurrence))
    X = data.dF.astype(np.float32)
    Y = (data.C / 5.0).astype(np.float32)
    G = model.kernels.phase_modulation(data.s, data.u).astype(np.float32)
    idx = np.array([9, 1, 2, 3, 4, 5, 6, 7, 8, 0], dtype=np.int64)
    Cin = np.ascontiguousarray(Y[idx])
    runs = {}
    for threads in ("1", "2"):
        monkeypatch.setenv("DRAKE_POLISH_KERNEL_THREADS", threads)
        runs[threads] = [
            pmdrnn_sse_grad(
                idx, data.lengths.astype(np.int64), X, Cin, G, Y, *parameter_arrays(model), grad, impl="lanes"
            )
            for grad in (True, False)
        ]
    for a, b in zip(runs["1"], runs["2"]):
        assert a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:]))


@pytest.mark.skipif(not lanes_available(), reason="C kernel not built")
@pytest.mark.parametrize(
    "recurrence",
    [
        "full",
        pytest.param(
            "diagonal",
            marks=pytest.mark.skipif(
                not lanes_available(diagonal=True), reason="C kernel without pmdrnn_lanes_diagonal"
            ),
        ),
    ],
)
def test_training_on_either_kernel_agrees(monkeypatch, recurrence):
    """The fused backend on the C kernel (free-running validation by the kernel, float32)
    and on the numba fallback (numpy validation, float64) train alike."""
    episodes = synthetic_episodes(12, duration=2.0, seed=8)
    cfg = TrainingConfig(model=FeedbackConfig(arch="pmdrnn", n_basis=10, recurrence=recurrence), epochs=3, eval_every=1)
    fast = train(cfg, episodes, progress=False)[1]
    monkeypatch.setenv("DRAKE_POLISH_NUMBA_KERNEL", "1")
    slow = train(cfg, episodes, progress=False)[1]
    assert fast["train_error"] == pytest.approx(slow["train_error"], rel=1e-4)
    assert fast["val_error"] == pytest.approx(slow["val_error"], rel=1e-4)
    assert fast["final"] == pytest.approx(slow["final"], rel=1e-4)


def test_diagonal_recurrence_trains_on_every_backend():
    """recurrence "diagonal": a short training lowers the loss (fused backend, float32: the C
    kernel where built), and the three backends (fused, here float64 so on numba; torch;
    reference) give the same training; the model and its history record the recurrence."""
    episodes = synthetic_episodes(10, duration=2.0, target="dynamic", seed=9)
    model, h = train(_config("pmdrnn", epochs=100, model_recurrence="diagonal"), episodes, progress=False)
    assert model.gru.U.shape == (60,) and h["config"]["model"]["recurrence"] == "diagonal"
    assert h["n_parameters"] == model.n_parameters()
    assert h["train_error"][-1] < 0.25 * h["train_error"][0] and h["final"]["train_error"] < 0.5
    runs = {
        b: train(
            _config("pmdrnn", epochs=2, dtype="float64", backend=b, teacher_noise=0.0, model_recurrence="diagonal"),
            episodes,
            progress=False,
        )[1]
        for b in ("fused", "torch", "reference")
    }  # no noise: the backends draw it differently
    for b in ("torch", "reference"):
        assert runs[b]["train_error"] == pytest.approx(runs["fused"]["train_error"], rel=1e-6), b
        assert runs[b]["final"] == pytest.approx(runs["fused"]["final"], rel=1e-6), b


def test_diagonal_runs_on_numba_with_an_older_c_library(monkeypatch):
    """A C library built before pmdrnn_lanes_diagonal existed: the full recurrence keeps the
    C kernel, the diagonal one trains on the numba kernel (the same as forcing numba) and an
    explicit impl="lanes" says why it cannot."""
    from drake_polish.feedback import pmdrnn_kernel

    lanes_available()  # loads the library's entry points
    monkeypatch.setattr(
        pmdrnn_kernel, "_lanes_fns", {k: v for k, v in (pmdrnn_kernel._lanes_fns or {}).items() if k == "full"}
    )
    assert not lanes_available(diagonal=True)
    episodes = synthetic_episodes(6, duration=1.0, seed=10)
    cfg = _config("pmdrnn", epochs=2, model_recurrence="diagonal")
    cfg.eval_every = 1
    old = train(cfg, episodes, progress=False)[1]
    monkeypatch.setenv("DRAKE_POLISH_NUMBA_KERNEL", "1")
    numba = train(cfg, episodes, progress=False)[1]
    for key in ("train_error", "val_error_teacher", "val_error", "grad_norm"):
        assert old[key] == numba[key], key
    assert old["final"] == numba["final"]
    monkeypatch.delenv("DRAKE_POLISH_NUMBA_KERNEL")
    if lanes_available():
        z = np.zeros((1, 3, 6), np.float32)
        args = [
            np.zeros(1, np.int64),
            np.full(1, 3, np.int64),
            z,
            np.zeros((1, 3, 3), np.float32),
            np.zeros((1, 3, 2), np.float32),
            np.zeros((1, 3, 3), np.float32),
        ]
        weights = [
            np.zeros(s, np.float32)
            for s in ((2, 6), 2, (2, 3), (2, 3), (6, 2), 6, 6, (0, 2, 2), (0, 2), (2, 2), 2, (3, 2))
        ]
        with pytest.raises(RuntimeError, match="pmdrnn_lanes_diagonal"):
            pmdrnn_sse_grad(*args, *weights, False, impl="lanes")


def test_recurrence_is_validated_and_settable_from_yaml():
    """The ablation's --set "{model: {recurrence: diagonal}}" (load_training_config over the
    run's config keeps its other keys); a bad value is an InputError naming the key."""
    from drake_polish.feedback.config import load_training_config

    base = _config("pmdrnn", epochs=7)
    config = load_training_config(data="{model: {recurrence: diagonal}}", defaults=base)
    assert config.model.recurrence == "diagonal" and config.model.n_basis == 10 and config.epochs == 7
    assert TrainingConfig().model.recurrence == "full"
    with pytest.raises(InputError, match="model.recurrence") as err:
        load_training_config(data="{model: {recurrence: sparse}}", defaults=base)
    assert "--set" in str(err.value) and "full, diagonal" in str(err.value)
    with pytest.raises(InputError, match="model.recurrence"):
        train(
            _config("pmdrnn", epochs=1, model_recurrence="Diagonal"),
            synthetic_episodes(2, duration=1.0),
            progress=False,
        )


def test_input_scale_per_group_or_per_channel():
    """dF's scale: one for the forces and one for the torques by default, so a torque that
    barely varies stays small; each channel's own std with input_scale "channel", one for all
    six with "common"."""
    episodes = synthetic_episodes(4, duration=2.0, target="static", seed=5)
    for ep in episodes:
        ep.dF[:, 5] *= 1e-3  # a torque channel that barely varies
    group, h = train(_config("pmnn", epochs=1), episodes, progress=False)
    channel, _ = train(_config("pmnn", epochs=1, input_scale="channel"), episodes, progress=False)
    dF = np.concatenate([ep.dF for i, ep in enumerate(episodes) if str(i) in h["train_episodes"]])
    std = dF.std(0)
    expected = np.repeat([np.sqrt((std[:3] ** 2).mean()), np.sqrt((std[3:] ** 2).mean())], 3)
    np.testing.assert_allclose(group.dF_std.double().numpy(), expected, rtol=1e-5)
    np.testing.assert_allclose(channel.dF_std.double().numpy(), std, rtol=1e-5)
    common, _ = train(_config("pmnn", epochs=1, input_scale="common"), episodes, progress=False)
    np.testing.assert_allclose(common.dF_std.double().numpy(), np.full(6, np.sqrt((std**2).mean())), rtol=1e-5)
    scaled = (dF - group.dF_mean.double().numpy()) / group.dF_std.double().numpy()
    assert scaled[:, 5].std() < 0.01 * scaled[:, 3].std()
    with pytest.raises(InputError, match="input_scale"):
        train(_config("pmnn", epochs=1, input_scale="minmax"), episodes, progress=False)


def test_linear_ridge_is_chosen_on_the_validation_episodes():
    """C_z = 0.2 dF_z + r, and a torque channel that barely varies and carries r in the
    training episodes but -r in the validation ones (a spurious cue): plain least squares
    gives it a huge gain, the ridge chosen on the validation episodes (ridge < 0, the
    default) shrinks it and keeps C_z's gain on dF_z."""
    episodes = synthetic_episodes(10, duration=4.0, target="static", seed=2)
    _, val = split_episodes(10, 0.2, 0)
    for i, ep in enumerate(episodes):
        r = 0.3 * ep.dF[:, 1] / ep.dF[:, 1].std()
        ep.C[:] = 0.0
        ep.C[:, 2] = 0.2 * ep.dF[:, 2] + r
        ep.dF[:, :2] = 0.0
        ep.dF[:, 3:] = 0.0
        ep.dF[:, 5] = (-1e-3 if i in val else 1e-3) * r
    plain, hp = train(_config("linear", ridge=1e-9), episodes, progress=False)
    auto, h = train(_config("linear"), episodes, progress=False)
    assert abs(plain.K[2, 5].item()) > 500.0  # fits the cue
    assert h["ridge"] > 1e-9 and len(h["ridge_search"]["val_error"]) == 10
    assert abs(auto.K[2, 5].item()) < 0.1 * abs(plain.K[2, 5].item())
    assert auto.K[2, 2].item() == pytest.approx(0.2, abs=0.02)
    assert h["final"]["val_error"] < 0.5 * hp["final"]["val_error"]
    _, h1 = train(_config("linear"), episodes[:1], progress=False)  # no validation episode
    assert h1["ridge"] == 1e-9 and "ridge_search" not in h1


def test_keep_best_restores_the_epoch_with_the_lowest_validation_error():
    """keep_best: all epochs run and are recorded, and the returned model is the one of the
    epoch with the lowest free-running validation error (the final errors are its)."""
    episodes = synthetic_episodes(6, duration=2.0, target="static", seed=4)
    for arch in ("pmnn", "pmdrnn"):
        cfg = _config(arch, epochs=40, experimental=ExperimentalTrainingConfig(keep_best=True))
        cfg.eval_every = 5
        _, h = train(cfg, episodes, progress=False)
        val = np.array([np.inf if v is None else v for v in h["val_error"]])
        assert len(h["epoch"]) == 40
        assert h["best_epoch"] == h["epoch"][int(np.argmin(val))]
        assert h["final"]["val_error"] == pytest.approx(val.min(), rel=1e-3)
        # This run's validation error is lowest before the last epoch (so keeping the best
        # one changes the model; with the best epoch last there would be nothing to check).
        assert h["best_epoch"] < h["epoch"][-1], (arch, h["best_epoch"])
        cfg.experimental.keep_best = False
        _, h_last = train(cfg, episodes, progress=False)
        assert "best_epoch" not in h_last
        # The same epochs ran (restoring the best is done after training), and the model
        # returned without keep_best is the last epoch's, worse than the best one.
        assert h_last["val_error"] == h["val_error"]
        assert h_last["final"]["val_error"] == pytest.approx(h["val_error"][-1], rel=1e-3)
        assert h["final"]["val_error"] < h_last["final"]["val_error"]


def test_gradient_clipping_caps_the_step_and_records_the_norms(monkeypatch):
    """grad_clip scales a batch's gradient down to that norm before Adam's step; the history
    records each epoch's largest norm before clipping."""
    episodes = synthetic_episodes(6, duration=2.0, target="static", seed=4)
    seen = []
    original = torch.nn.utils.clip_grad_norm_

    def spy(parameters, max_norm, *args, **kwargs):
        parameters = list(parameters)
        total = original(parameters, max_norm, *args, **kwargs)
        seen.append((float(total), float(torch.sqrt(sum((p.grad**2).sum() for p in parameters))), max_norm))
        return total

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", spy)
    for arch in ("pmnn", "pmdrnn"):
        seen.clear()
        _, free = train(_config(arch, epochs=3, grad_clip=0.0), episodes, progress=False)
        assert all(math.isinf(m) for _, _, m in seen)
        seen.clear()
        _, clipped = train(_config(arch, epochs=3, grad_clip=1e-3), episodes, progress=False)
        assert len(clipped["grad_norm"]) == 3
        # one step per epoch here (5 training episodes, batches of 8): the first step starts
        # from the same model in both runs, so its norm before clipping is the same
        assert clipped["grad_norm"][0] == pytest.approx(free["grad_norm"][0], rel=1e-6)
        assert clipped["grad_norm"][0] == pytest.approx(seen[0][0], rel=1e-6) and seen[0][0] > 1e-3
        assert all(after == pytest.approx(1e-3, rel=1e-4) for before, after, _ in seen if before > 1e-3)
    with pytest.raises(InputError, match="grad_clip"):
        train(_config("pmnn", epochs=1, grad_clip=-1.0), episodes, progress=False)


def test_closed_loop_residual_trains_on_scaled_force_errors():
    """closed_loop_residual r: the models are trained on (r dF, C), so the deployed model
    (reading the raw dF) gives the full correction already at r times the force error:
    linear K / r, and a network's output on r dF is the r = 1 network's on dF. The error
    measures are those of the r = 1 training."""
    from drake_polish.feedback.inference import numpy_from_torch

    episodes = synthetic_episodes(6, duration=2.0, target="static", seed=4)
    r = 0.25
    lin1, _ = train(_config("linear", ridge=1e-3), episodes, progress=False)
    residual = ExperimentalTrainingConfig(closed_loop_residual=r)
    lin_r, h = train(_config("linear", ridge=1e-3, experimental=residual), episodes, progress=False)
    assert h["config"]["experimental"]["closed_loop_residual"] == r
    np.testing.assert_allclose(lin_r.K.detach().double().numpy(), lin1.K.detach().double().numpy() / r, rtol=1e-5)
    for arch in ("pmnn", "pmdrnn"):
        kw = dict(epochs=3, dtype="float64", backend="reference")
        m1, h1 = train(_config(arch, **kw), episodes, progress=False)
        m_r, h_r = train(_config(arch, experimental=residual, **kw), episodes, progress=False)
        ep = episodes[0]
        C1 = numpy_from_torch(m1).rollout(ep.dF, ep.s, ep.u)
        C_r = numpy_from_torch(m_r).rollout(r * ep.dF, ep.s, ep.u)
        assert np.abs(C1).max() > 1e-3
        np.testing.assert_allclose(C_r, C1, rtol=1e-6, atol=1e-9)
        assert h_r["final"]["train_error"] == pytest.approx(h1["final"]["train_error"], rel=1e-6)
        C_raw = numpy_from_torch(m_r).rollout(ep.dF, ep.s, ep.u)
        assert np.abs(C_raw - C1).max() > 1e-3  # the raw dF is read as a 1 / r times larger error
    with pytest.raises(InputError, match="experimental.closed_loop_residual"):
        zero = ExperimentalTrainingConfig(closed_loop_residual=0.0)
        train(_config("pmnn", epochs=1, experimental=zero), episodes, progress=False)


@pytest.mark.skipif(not lanes_available(), reason="C kernel not built")
def test_the_history_says_which_kernel_trained_the_pmdrnn(monkeypatch):
    """The C and the numba kernel round differently, and a PMDRNN's training amplifies that
    (docs/experiments.md): the history names the one that ran; the two give different bits."""
    episodes = synthetic_episodes(3, duration=1.0, seed=2)
    model, lanes = train(_config("pmdrnn", epochs=20), episodes, progress=False)
    monkeypatch.setenv("DRAKE_POLISH_NUMBA_KERNEL", "1")
    model, numba = train(_config("pmdrnn", epochs=20), episodes, progress=False)
    assert (lanes["kernel"], numba["kernel"]) == ("lanes", "numba")
    assert lanes["train_error"][-1] != numba["train_error"][-1]
    np.testing.assert_allclose(lanes["train_error"][-1], numba["train_error"][-1], rtol=1e-3)
    assert "kernel" not in train(_config("pmnn", epochs=2), episodes, progress=False)[1]
