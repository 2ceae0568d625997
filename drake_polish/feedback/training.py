"""Training of the feedback models: train(config, episodes) -> (model, history).

- Split by whole episodes (never samples of one episode) into training and validation,
  drawn from config.seed; the same seed and data give the same model.
- Standardisation: dF by its mean per channel and one std for the forces, one for the
  torques (config.input_scale "group", the default; "channel": each channel's own std) and
  C by its RMS (no offset; one RMS over the three channels by default,
  config.target_scale), from the training episodes only, stored in the model (models.py).
  Why groups: in simulation the torques at the tcp and the tangential force barely vary
  (std 1e-3 N m, 4e-3 N in a nominal run against 0.66 N for F_z), and a per-channel std
  blew them up to the force's scale, where the networks used them to memorise episodes
  (quick run: free-running validation error PMNN 1.61 / 1.44 -> 1.30 / 1.30, PMDRNN
  3.55 / 3.93 -> 2.03 / 1.22 on datasets 1 / 2; closed loop 1.86 -> 1.70 N and
  2.69 -> 2.48 N). The linear model (LinearFeedback) is fitted by least squares with a ridge
  chosen on the validation episodes (config.ridge < 0, RIDGE_GRID).
- Loss: the paper's sum of squared errors, over all samples and the three channels of a
  batch, of the standardised coupling term C / C_scale. A batch is `batch_size` whole
  episodes (the PMDRNN's sequences; PMNN uses the same batches, so both models take the
  same number of gradient steps). Optimiser: Adam (the paper does not say; Adam is the
  usual choice for PMNN-type models; torch's fused implementation), learning rate
  config.learning_rate.
- Gradient clipping (config.grad_clip): a batch's gradient norm is capped before Adam's
  step (the recurrent model's gradient can explode: docs/experiments.md has the
  measurement); the history's "grad_norm" holds each epoch's largest norm before clipping.
- Teacher forcing: the PMDRNN reads C_{t-1}, C_{t-2} from the target during training (with
  Gaussian noise of config.teacher_noise x C_scale on those inputs only). Backends, all with
  the same gradients (tests): "fused" computes the loss and gradients of a batch in one
  compiled kernel (pmdrnn_kernel.py, the default: the C kernel running the batch's 8
  sequences in lockstep where `pip install -e .` built it, for float32; else numba, one
  sequence at a time); "torch" is torch autograd with only the GRU recurrence compiled
  (gru_kernel.py); "reference" is plain torch. All three serve both GRU recurrences
  (FeedbackConfig.recurrence, "full" or "diagonal"): the C kernel natively, the numba
  kernels on the diagonal written as a full matrix (exact; pmdrnn_kernel.py's docstring),
  so no backend refuses "diagonal" and none is switched for it. Only a C library built
  before the diagonal entry point existed runs a diagonal model's fused steps on numba
  (the same results, slower) until `pip install -e .` rebuilds it.
  Evaluation is free-running as deployed (the model feeds back its own outputs), every
  config.eval_every epochs (by the C kernel where the fused backend runs on it, float32;
  it agrees with numpy to ~1e-8 relative) and at the end (the float64 numpy inference
  model, always).
  An episode that carries `C_fed_back` (n, 3) (a DAgger rollout's pair, dagger.py) is
  read the same way with its own C_{t-1}, C_{t-2} taken from it instead of from the target:
  the model's outputs as they occurred in the loop, while the loss stays on C.
- Why the noise: with pure teacher forcing (teacher_noise 0) the PMDRNN learns the shortcut
  C_t ~ C_{t-1} and diverges once it runs on its own outputs. Synthetic dynamic target
  (16 episodes of 15 s, 300 epochs): validation error teacher-forced 0.075 but free-running
  6.5 with noise 0; 0.42 (noise 0.5) and 0.30 (noise 1.0, the default) free-running;
  PMNN 0.98.
- Error measure ("error" in the history, and what we compare with the paper's "training
  error"): normalised mean squared error, mean over samples and channels of
  ((C_pred - C) / C_scale)^2, C_scale the RMS of the training targets (over all channels:
  the sum of squared errors over the targets' sum of squares; per channel with
  target_scale "channel"). 1.0 is the error of predicting C = 0; the SSE loss is this
  times 3 x the number of samples.
- Experimental options (config.experimental, config.py; measured and not adopted, all off
  by default), where they act:
  - closed_loop_residual r != 1: the models are trained on (r dF, C) (_ScaledForceError).
  - skip_start_s > 0: each episode's first skip_start_s seconds are left out of the loss,
    of the error measure and of C_scale (mask 0 there; the fused kernel weights each
    sample's squared error by it); every model still runs through them from t = 0.
  - keep_best: the returned parameters are those of the epoch with the lowest
    free-running validation error; weight_decay > 0: AdamW instead of Adam.
  - finetune_epochs (PMDRNN): free-running epochs (BPTT through the fed-back outputs, the
    slow torch step loop) after the teacher-forced ones.
  - surrogate.epochs > 0: after the epochs above (and after the linear model's least
    squares), BPTT of the normal force error the model leaves in a linear surrogate of the
    closed loop (surrogate.py; the force response identified from the training episodes),
    on the nominal runs' own dF (whatever closed_loop_residual is), in the same batches,
    Adam at surrogate.learning_rate.
- TensorBoard (train(..., tensorboard=DIR), off by default; tensorboard.TensorBoardLog): event files
  written from the history as it grows, so a training gives the same model and history
  with or without them; the history stays the record.

history = {"error_measure", "arch", "config", "train_episodes", "val_episodes",
           "epoch": [...], "train_error": [...]  (teacher-forced, during the epoch),
           "val_error_teacher": [...], "val_error": [...] (free-running; None when not
           evaluated that epoch), "grad_norm": [...] (the epoch's largest batch gradient norm),
           "best_epoch" (with keep_best), "ridge" and "ridge_search" (linear), "kernel"
           (PMDRNN, fused backend: "lanes" or "numba", pmdrnn_kernel.kernel_name),
           "surrogate" (with the fine-tune: K_G, r2, tau, dt, and the surrogate's
           closed-loop F_z RMSE [N] without feedback, before, per epoch and after),
           "final": {train/val errors teacher-forced and free-running}, "wall_time_s",
           "epoch_time_s"}
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from drake_polish.errors import InputError
from drake_polish.feedback import surrogate as sg
from drake_polish.feedback.config import TrainingConfig, validate_training_config
from drake_polish.feedback.data import Padded, counted
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import FeedbackModel, LinearFeedback, build_model
from drake_polish.feedback.pmdrnn_kernel import (
    kernel_name,
    parameter_arrays,
    pmdrnn_sse_free,
    pmdrnn_sse_grad,
    set_gradients,
)
from drake_polish.feedback.tensorboard import TensorBoardLog

# The linear model's relative ridges tried when TrainingConfig.ridge < 0 (chosen on the
# validation episodes). Why a search: dF's six channels are nearly collinear (friction and
# the patch torques follow the normal force), and the torques barely vary in simulation, so
# plain least squares (1e-9) put gains of ~500 on them (quick run, dataset 1: validation
# error 7.1 against 0.49 at 0.1, where C_z ~ 0.17 dF_z and the rest ~0).
RIDGE_GRID = tuple(10.0**k for k in range(-9, 1))

ERROR_MEASURE = (
    "normalised MSE: mean over samples and channels of ((C_pred - C) / C_scale)^2, "
    "C_scale = RMS of the training targets (target_scale: over all channels, or per "
    "channel; 1.0 = predicting zero)"
)


class TrainingDiverged(FloatingPointError):
    """The loss became non-finite: `epoch` (1-based) is the first epoch whose loss was. Both
    are its args, so it survives the pickle from a pool or Dask worker to the driver."""

    def __init__(self, message: str, epoch: int):
        super().__init__(message, int(epoch))
        self.epoch = int(epoch)

    def __str__(self) -> str:
        return str(self.args[0])


def check_episodes(episodes, source="episodes") -> None:
    if len(episodes) == 0:
        raise InputError(source, "no episodes to train on")
    for i, ep in enumerate(episodes):
        where = getattr(ep, "path", None) or f"{source}[{i}]"
        n = np.shape(ep.dF)[0] if np.ndim(ep.dF) == 2 else -1
        shapes = {"dF": (n, 6), "s": (n,), "u": (n,), "C": (n, 3)}
        for name, shape in shapes.items():
            a = np.asarray(getattr(ep, name))
            if n < 3 or a.shape != shape:
                raise InputError(where, f"{name} has shape {a.shape}, expected {shape} with n >= 3", key=name)
            if not np.all(np.isfinite(a)):
                raise InputError(where, "contains NaN or infinite values", key=name)


def split_episodes(n: int, validation_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, validation) indices of whole episodes; at least one of each when n >= 2."""
    n_val = int(round(validation_fraction * n))
    if validation_fraction > 0 and n >= 2:
        n_val = min(max(n_val, 1), n - 1)
    else:
        n_val = 0
    perm = np.random.default_rng(seed).permutation(n)
    return sorted(perm[n_val:].tolist()), sorted(perm[:n_val].tolist())


def normalization(
    episodes, skip_start_s: float = 0.0, target_scale: str = "common", input_scale: str = "group"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dF mean over all samples and its scale: each channel's std (input_scale "channel"),
    one RMS deviation over the forces and one over the torques ("group"), or one over all
    six channels ("common": forces in N and torques in N m keep their physical ratio); C RMS over the
    samples after skip_start_s, one over all channels (target_scale "common") or per
    channel ("channel")."""
    dF = np.concatenate([np.asarray(ep.dF, dtype=float) for ep in episodes])
    C = np.concatenate([np.asarray(ep.C, dtype=float)[counted(ep, skip_start_s) > 0] for ep in episodes])
    mean, std = dF.mean(axis=0), dF.std(axis=0)
    if input_scale == "group":
        std = np.repeat([np.sqrt((std[:3] ** 2).mean()), np.sqrt((std[3:] ** 2).mean())], 3)
    elif input_scale == "common":
        std = np.full(6, np.sqrt((std**2).mean()))
    std = np.where(std > 1e-9 * max(std.max(), 1e-300), std, 1.0)  # a constant channel
    if target_scale == "common":
        rms = np.full(C.shape[1], np.sqrt((C**2).mean()))
    else:
        rms = np.sqrt((C**2).mean(axis=0))
    rms = np.where(rms > 1e-9 * max(rms.max(), 1e-300), rms, 1.0)
    return mean, std, rms


def normalized_error(pred: np.ndarray, data: Padded, C_scale: np.ndarray) -> float:
    err = ((pred - data.C) / C_scale) ** 2 * data.mask[..., None]
    return float(err.sum() / (3.0 * data.mask.sum()))


class _Tensors:
    """A Padded set as tensors of the model's dtype, with G precomputed once; and as the
    numpy arrays of the compiled PMDRNN kernel (standardised dF and C)."""

    def __init__(self, data: Padded, model: FeedbackModel):
        dtype = model.dtype
        npdt = np.float64 if dtype == torch.float64 else np.float32
        C_scale = model.C_scale.double().numpy()
        G = model.kernels.phase_modulation(data.s, data.u)
        self.dF = torch.as_tensor(data.dF, dtype=dtype)
        self.Cn = torch.as_tensor(data.C / C_scale, dtype=dtype)
        self.C_in = torch.as_tensor(data.C_in, dtype=dtype)
        self.G = torch.as_tensor(G, dtype=dtype)
        self.mask = torch.as_tensor(data.mask, dtype=dtype)[..., None]
        self.W = None if data.mask.all() else np.ascontiguousarray(data.mask, dtype=npdt)
        self.lengths = data.lengths
        mean, std = model.dF_mean.double().numpy(), model.dF_std.double().numpy()
        self.X = np.ascontiguousarray((data.dF - mean) / std, dtype=npdt)
        self.Y = self.Cn.numpy()
        self.Yin = np.ascontiguousarray(data.C_in / C_scale, dtype=npdt)  # the fed-back sequence
        self.Gn = self.G.numpy()
        self.lengths64 = np.ascontiguousarray(data.lengths, dtype=np.int64)

    def batch(self, idx):
        T = int(self.lengths[idx].max())  # trim padding shared by the whole batch
        return (
            self.dF[idx, :T],
            self.C_in[idx, :T],
            self.Cn[idx, :T],
            self.G[idx, :T],
            self.mask[idx, :T],
        )


def _sse(
    model: FeedbackModel,
    batch,
    free_running: bool = False,
    noise: float = 0.0,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    dF, C_in, Cn, G, mask = batch
    if noise > 0.0 and not free_running and model.arch == "pmdrnn":  # only the PMDRNN reads C
        # perturbs only the fed-back inputs C_{t-1}, C_{t-2}, never the target
        C_in = C_in + noise * model.C_scale * torch.randn(C_in.shape, generator=generator, dtype=C_in.dtype)
    pred = model(dF, C_teacher=None if free_running else C_in, G=G)
    return (((pred / model.C_scale - Cn) * mask) ** 2).sum()


def _fused_sse(model, data: _Tensors, idx, Cin=None, with_grad=False):
    Cin = data.Yin[idx] if Cin is None else Cin
    return pmdrnn_sse_grad(
        idx.astype(np.int64),
        data.lengths64,
        data.X,
        Cin,
        data.Gn,
        data.Y,
        *parameter_arrays(model),
        with_grad,
        W=data.W,
    )


def _fused_step(model, data: _Tensors, idx, noise: float, rng) -> float:
    """Teacher-forced SSE and its gradient (written into .grad) by the compiled kernel."""
    Cin = data.Yin[idx]
    if noise > 0.0:  # perturbs only the fed-back inputs, never the target
        Cin = (Cin + noise * rng.standard_normal(Cin.shape)).astype(data.Y.dtype)
    out = _fused_sse(model, data, idx, np.ascontiguousarray(Cin), with_grad=True)
    set_gradients(model, out[1:])
    return float(out[0])


def _fused_free_error(model, data: _Tensors, n_samples: float) -> float | None:
    """The free-running error measure by the C kernel (float32), None where it is not built."""
    sse = pmdrnn_sse_free(
        np.arange(len(data.lengths)), data.lengths64, data.X, data.Gn, data.Y, parameter_arrays(model), W=data.W
    )
    return None if sse is None else sse / (3.0 * n_samples)


def evaluate(model: FeedbackModel, data: Padded, free_running: bool = True) -> float:
    """The error measure on a set; free-running uses the numpy inference model."""
    C_scale = model.C_scale.detach().double().numpy()
    if free_running or model.arch != "pmdrnn":
        pred = numpy_from_torch(model).rollout(data.dF, data.s, data.u)
    else:
        with torch.no_grad():
            pred = (
                model(
                    torch.as_tensor(data.dF, dtype=model.dtype),
                    data.s,
                    data.u,
                    C_teacher=torch.as_tensor(data.C_in, dtype=model.dtype),
                )
                .double()
                .numpy()
            )
    return normalized_error(pred, data, C_scale)


def train(config: TrainingConfig, episodes: Sequence, progress: bool = True, tensorboard=None, validation=None):
    """Trains config.model.arch on `episodes` (objects with dF (n, 6), s, u (n,), C (n, 3),
    e.g. datasets.TrainingEpisode). Returns (model, history); see the module docstring.
    tensorboard: a directory to write TensorBoard event files to (TensorBoardLog).
    validation: the validation episodes, given (then `episodes` are all training ones and no
    split is drawn: a caller that splits by environment, as DAgger's aggregate needs)."""
    validate_training_config(config)
    check_episodes(episodes)
    if validation is not None:
        check_episodes(validation, "validation episodes")
    start = time.perf_counter()
    board = TensorBoardLog(tensorboard) if tensorboard is not None else None
    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        model, history = _train(config, list(episodes), progress, start, board, validation)
        if board is not None:
            board.finish(history)
        return model, history
    finally:
        torch.set_num_threads(threads)
        if board is not None:
            board.close()


class _ScaledForceError:
    """An episode whose dF is scaled by r (config.experimental.closed_loop_residual); all
    else is the episode's own."""

    def __init__(self, episode, r: float):
        self._episode = episode
        self.dF = r * np.asarray(episode.dF, dtype=float)

    def __getattr__(self, name):
        return getattr(self._episode, name)


def _train(config: TrainingConfig, episodes: list, progress: bool, start: float, board=None, validation=None):
    dtype = torch.float64 if config.dtype == "float64" else torch.float32
    x = config.experimental
    if validation is None:
        train_idx, val_idx = split_episodes(len(episodes), config.validation_fraction, config.seed)
    else:
        train_idx = list(range(len(episodes)))
        val_idx = list(range(len(episodes), len(episodes) + len(validation)))
        episodes = episodes + list(validation)
    raw = episodes  # the surrogate fine-tune runs on the nominal runs' own dF
    if x.closed_loop_residual != 1.0:
        episodes = [_ScaledForceError(ep, x.closed_loop_residual) for ep in episodes]
    skip = x.skip_start_s
    train_set = Padded.stack([episodes[i] for i in train_idx], skip)
    val_set = Padded.stack([episodes[i] for i in val_idx], skip) if val_idx else None
    torch.manual_seed(config.seed)
    model = build_model(config.model).to(dtype)
    model.compiled = config.backend != "reference"
    mean, std, C_scale = normalization([episodes[i] for i in train_idx], skip, config.target_scale, config.input_scale)
    model.set_normalization(mean, std, C_scale)
    names = [str(getattr(episodes[i], "path", None) or i) for i in range(len(episodes))]
    history = {
        "error_measure": ERROR_MEASURE,
        "arch": model.arch,
        "config": dataclasses.asdict(config),
        "n_parameters": model.n_parameters(),
        "train_episodes": [names[i] for i in train_idx],
        "val_episodes": [names[i] for i in val_idx],
        "epoch": [],
        "phase": [],
        "train_error": [],
        "val_error_teacher": [],
        "val_error": [],
        "grad_norm": [],
    }

    if isinstance(model, LinearFeedback):
        _fit_linear(model, config.ridge, train_set, val_set, history)
    else:
        _gradient_training(model, config, train_set, val_set, history, progress, board)
    if x.surrogate.epochs > 0:
        _surrogate_finetune(
            model, config, [raw[i] for i in train_idx], [raw[i] for i in val_idx], history, progress, board
        )

    model.eval()
    final = {
        "train_error_teacher": evaluate(model, train_set, free_running=False),
        "train_error": evaluate(model, train_set),
    }
    if val_set is not None:
        final["val_error_teacher"] = evaluate(model, val_set, free_running=False)
        final["val_error"] = evaluate(model, val_set)
    history["final"] = final
    history["wall_time_s"] = time.perf_counter() - start
    return model, history


def _fit_linear(model: LinearFeedback, ridge: float, train_set: Padded, val_set: Padded | None, history: dict) -> None:
    """Least squares K with the given relative ridge, or (ridge < 0) the one of RIDGE_GRID
    with the lowest validation error (the smallest without validation episodes)."""
    mask = train_set.mask.astype(bool)
    dF, C = train_set.dF[mask], train_set.C[mask]
    if ridge < 0.0 and val_set is not None:
        scores = []
        for r in RIDGE_GRID:
            model.fit_least_squares(dF, C, ridge=r)
            scores.append(evaluate(model, val_set))
        history["ridge_search"] = {"ridge": list(RIDGE_GRID), "val_error": scores}
        ridge = RIDGE_GRID[int(np.argmin(scores))]
    elif ridge < 0.0:
        ridge = RIDGE_GRID[0]
    model.fit_least_squares(dF, C, ridge=ridge)
    history["ridge"] = float(ridge)


def _optimizer(model, lr: float, weight_decay: float) -> torch.optim.Optimizer:
    if weight_decay > 0.0:
        return torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay, fused=True)
    return torch.optim.Adam(model.parameters(), lr=lr, fused=True)


def _gradient_training(model, config, train_set, val_set, history, progress, board=None):
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    tr = _Tensors(train_set, model)
    va = _Tensors(val_set, model) if val_set is not None else None
    fused = model.arch == "pmdrnn" and config.backend == "fused"
    if fused:  # which compiled kernel: the C one where built, else numba (they round differently)
        dtype = torch.empty(0, dtype=model.dtype).numpy().dtype
        history["kernel"] = kernel_name(dtype, diagonal=model.config.recurrence == "diagonal")
    n_train, n_samples = len(train_set.lengths), float(train_set.mask.sum())
    x = config.experimental
    schedule = [("teacher", config.learning_rate)] * config.epochs
    if model.arch == "pmdrnn":
        schedule += [("free", x.finetune_learning_rate)] * x.finetune_epochs
    # fused: one kernel over all parameters, 0.12 ms a step against 0.54 ms for torch's
    # per-tensor loop (3 steps an epoch); deterministic, equal to it within float rounding
    optimizer = _optimizer(model, config.learning_rate, x.weight_decay)
    bar = None
    if progress:
        bar = tqdm(total=len(schedule), desc=f"train {model.arch}", unit="epoch", dynamic_ncols=True)
    t0 = time.perf_counter()
    best = None  # (free-running validation error, epoch, parameters) with x.keep_best
    for epoch, (mode, lr) in enumerate(schedule):
        if epoch == config.epochs:  # start of the free-running fine-tune: fresh optimiser
            optimizer = _optimizer(model, lr, x.weight_decay)
        model.train()
        sse, grad_max = 0.0, 0.0
        order = rng.permutation(n_train)
        for k in range(0, n_train, config.batch_size):
            idx = np.sort(order[k : k + config.batch_size])
            if fused and mode == "teacher":
                sse += _fused_step(model, tr, idx, config.teacher_noise, rng)
            else:
                loss = _sse(
                    model,
                    tr.batch(torch.as_tensor(idx)),
                    free_running=(mode == "free"),
                    noise=config.teacher_noise,
                    generator=generator,
                )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                sse += loss.item()
            norm = float(torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip or math.inf))
            grad_max = max(grad_max, norm)
            optimizer.step()
        if not math.isfinite(sse):
            raise TrainingDiverged(f"training diverged at epoch {epoch + 1} (loss {sse})", epoch + 1)
        history["epoch"].append(epoch + 1)
        history["phase"].append(mode)
        history["train_error"].append(sse / (3.0 * n_samples))
        history["grad_norm"].append(grad_max)  # the epoch's largest, before clipping
        val_teacher = val_free = None
        if va is not None:
            model.eval()
            n_val = float(val_set.mask.sum())
            if fused:
                val_teacher = _fused_sse(model, va, np.arange(len(val_set.lengths)))[0] / (3.0 * n_val)
            else:
                with torch.no_grad():
                    val_teacher = _sse(model, va.batch(torch.arange(len(val_set.lengths)))).item() / (3.0 * n_val)
            last = epoch + 1 == len(schedule)
            if model.arch != "pmdrnn":
                val_free = val_teacher  # no fed-back outputs: both are the same
            elif (epoch + 1) % config.eval_every == 0 or last:
                # the compiled kernel where it serves the model's dtype (the numpy rollout
                # took ~120 ms per evaluation at the default size, ~30% of a fast epoch)
                val_free = _fused_free_error(model, va, n_val) if fused else None
                if val_free is None:
                    val_free = evaluate(model, val_set)
        history["val_error_teacher"].append(val_teacher)
        history["val_error"].append(val_free)
        if board is not None:
            board.epoch(history, optimizer.param_groups[0]["lr"])
        if x.keep_best and val_free is not None and (best is None or val_free < best[0]):
            best = (val_free, epoch + 1, copy.deepcopy(model.state_dict()))
        if bar is not None:
            post = {"train": f"{history['train_error'][-1]:.3g}"}
            if val_teacher is not None:
                post["val_tf"] = f"{val_teacher:.3g}"
            fr = [v for v in history["val_error"] if v is not None]
            if fr:
                post["val"] = f"{fr[-1]:.3g}"
            bar.set_postfix(post, refresh=False)
            bar.update(1)
    if bar is not None:
        bar.close()
    if best is not None:
        model.load_state_dict(best[2])
        history["best_epoch"] = best[1]
    history["epoch_time_s"] = (time.perf_counter() - t0) / max(len(schedule), 1)


def _surrogate_finetune(model, config, train_eps, val_eps, history, progress, board=None):
    """config.experimental.surrogate.epochs of BPTT through the linear closed-loop surrogate
    (surrogate.py) on the normal force error (gradients clipped at config.grad_clip as in
    the epochs before); history["surrogate"] gets the identified
    response, and per epoch the surrogate's closed-loop F_z RMSE [N] on the training (as
    trained in the epoch) and validation episodes (every eval_every epochs and the last)."""
    sc, skip = config.experimental.surrogate, config.experimental.skip_start_s
    sg.episode_timing(train_eps + val_eps, model.config.alpha_s)  # one skill: one loop for both sets
    fit = sg.identify_from_episodes(train_eps, sc.alpha, model.config.alpha_s, skip)
    K_G, r2, tau, dt, tr = fit["K_G"], fit["r2"], fit["tau"], fit["dt"], fit["data"]
    sets = {"train": tr}
    if val_eps:
        sets["val"] = Padded.stack(val_eps, skip)
    scale = float(np.sqrt((tr.dF[..., sg.NORMAL_CHANNEL] ** 2 * tr.mask).sum() / tr.mask.sum())) or 1.0
    dtype = model.dtype
    K = torch.as_tensor(K_G, dtype=dtype)
    tensors = {
        name: (
            torch.as_tensor(d.dF, dtype=dtype),
            torch.as_tensor(model.kernels.phase_modulation(d.s, d.u), dtype=dtype),
            torch.as_tensor(d.mask, dtype=dtype),
            float(d.mask.sum()),
        )
        for name, d in sets.items()
    }

    def rmse(name):
        dF, G, mask, n = tensors[name]
        with torch.no_grad():
            out, _ = sg.closed_loop(model, dF, G, K, tau, sc.alpha, dt, sc.delay_samples)
        return math.sqrt(float(sg.normal_force_sse(out, mask, 1.0)) / n)

    record = {
        "K_G": K_G.tolist(),
        "r2": r2.tolist(),
        "tau": tau,
        "dt": dt,
        "loss_scale_n": scale,
        "nominal_rmse_n": {
            name: math.sqrt(float(sg.normal_force_sse(t[0], t[2], 1.0)) / t[3]) for name, t in tensors.items()
        },
        "start_rmse_n": {name: rmse(name) for name in tensors},
        "epoch": [],
        "train_rmse_n": [],
        "val_rmse_n": [],
    }
    rng = np.random.default_rng(config.seed + 1)
    optimizer = _optimizer(model, sc.learning_rate, config.experimental.weight_decay)
    dF_all, G_all, mask_all, n_train = tensors["train"]
    bar = None
    if progress:
        bar = tqdm(total=sc.epochs, desc=f"surrogate {model.arch}", unit="epoch", dynamic_ncols=True)
    model.train()
    for epoch in range(sc.epochs):
        sse = 0.0
        order = rng.permutation(len(train_eps))
        for k in range(0, len(order), config.batch_size):
            idx = torch.as_tensor(np.sort(order[k : k + config.batch_size]))
            T = int(tr.lengths[idx.numpy()].max())
            dF, _ = sg.closed_loop(model, dF_all[idx, :T], G_all[idx, :T], K, tau, sc.alpha, dt, sc.delay_samples)
            loss = sg.normal_force_sse(dF, mask_all[idx, :T], scale)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip or math.inf)
            optimizer.step()
            sse += loss.item()
        if not math.isfinite(sse):
            raise TrainingDiverged(f"surrogate fine-tune diverged at epoch {epoch + 1} (loss {sse})", epoch + 1)
        record["epoch"].append(epoch + 1)
        record["train_rmse_n"].append(scale * math.sqrt(sse / n_train))
        last = epoch + 1 == sc.epochs
        record["val_rmse_n"].append(
            rmse("val") if "val" in tensors and ((epoch + 1) % config.eval_every == 0 or last) else None
        )
        if board is not None:
            board.surrogate_epoch(record)
        if bar is not None:
            bar.set_postfix({"F_z rmse": f"{record['train_rmse_n'][-1]:.3g} N"}, refresh=False)
            bar.update(1)
    if bar is not None:
        bar.close()
    model.eval()
    record["final_rmse_n"] = {name: rmse(name) for name in tensors}
    history["surrogate"] = record
