"""Model files: a torch file holding {"meta": <JSON text>, "state_dict": {name: tensor}}.

Loaded with torch.load(weights_only=True): only tensors and plain containers can come out
of the file, never code. The JSON metadata says what the tensors are:

    {"format": "drake_polish.feedback_model", "version": 1, "arch": "pmdrnn",
     "config": {arch, hidden_size, n_hidden, n_basis, alpha_s, recurrence},  (FeedbackConfig)
     "sizes": {"input": 6, "output": 3, "hidden_size", "hidden_layers", "n_basis",
               "state_size", "n_parameters"},
     "phase": {"n_basis": M, "alpha_s": alpha_s, "kernels": "PhaseKernels.evenly_in_time"},
     "normalization": {"dF_mean": [6], "dF_std": [6], "C_scale": [3]},
     "package_version", "torch_version", "dtype", "training": {...} (config, errors, split),
     "output_integral": {"rate_per_s": [3], "period_s"[, "force_map": [3][6]]}  (only a model
                        with integral action beside its output, feedback/gain_search.py: on
                        its output, or with force_map on the force error; the loop's model
                        is then inference.NumpyOutputIntegral around the network)}

A missing, unreadable, foreign or mismatched file raises InputError naming it. Files written
before FeedbackConfig.recurrence existed have no "recurrence" key: they load as "full" (the
only recurrence there was; their gru.U is (3H, H)).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import torch

from drake_polish import __version__
from drake_polish.errors import InputError
from drake_polish.feedback.config import ARCHS, RECURRENCES, FeedbackConfig
from drake_polish.feedback.models import N_INPUT, N_OUTPUT, FeedbackModel, build_model
from drake_polish.fileio import atomic_path

FORMAT = "drake_polish.feedback_model"
VERSION = 1


def model_metadata(model: FeedbackModel, training: dict | None = None) -> dict:
    c = model.config
    return {
        "format": FORMAT,
        "version": VERSION,
        "arch": model.arch,
        "config": dataclasses.asdict(c),
        "sizes": {
            "input": N_INPUT,
            "output": N_OUTPUT,
            "hidden_size": c.hidden_size,
            "hidden_layers": c.hidden_layers,
            "n_basis": c.n_basis,
            "state_size": model.state_size,
            "n_parameters": model.n_parameters(),
        },
        "phase": {"n_basis": c.n_basis, "alpha_s": c.alpha_s, "kernels": "PhaseKernels.evenly_in_time"},
        "normalization": {
            "dF_mean": model.dF_mean.tolist(),
            "dF_std": model.dF_std.tolist(),
            "C_scale": model.C_scale.tolist(),
        },
        "package_version": __version__,
        "torch_version": torch.__version__,
        "dtype": str(model.dtype).removeprefix("torch."),
        "training": training or {},
        **({"output_integral": model.output_integral} if getattr(model, "output_integral", None) else {}),
    }


INTEGRAL_KEYS = {"rate_per_s", "period_s", "force_map"}  # meta["output_integral"]'s


def check_output_integral(path, value) -> dict:
    """meta["output_integral"] as {"rate_per_s": [3 finite], "period_s": > 0[, "force_map":
    3 x 6 finite]}, or InputError."""
    key = "meta.output_integral"
    if not isinstance(value, dict) or not {"rate_per_s", "period_s"} <= set(value) <= INTEGRAL_KEYS:
        raise InputError(path, f"must be {{rate_per_s, period_s[, force_map]}}, got {value!r}", key=key)
    try:
        rate = [float(r) for r in value["rate_per_s"]]
        period = float(value["period_s"])
        force_map = [[float(x) for x in row] for row in value["force_map"]] if "force_map" in value else None
    except (TypeError, ValueError):
        raise InputError(
            path,
            f"rate_per_s must be 3 numbers, period_s a number and force_map rows of numbers, got {value!r}",
            key=key,
        ) from None
    if len(rate) != N_OUTPUT or not all(math.isfinite(r) for r in rate) or not (math.isfinite(period) and period > 0):
        raise InputError(path, f"rate_per_s must be 3 finite numbers and period_s > 0, got {value!r}", key=key)
    out = {"rate_per_s": rate, "period_s": period}
    if force_map is not None:
        if len(force_map) != N_OUTPUT or any(len(r) != N_INPUT or not all(map(math.isfinite, r)) for r in force_map):
            raise InputError(path, f"force_map must be {N_OUTPUT} rows of {N_INPUT} finite numbers", key=key)
        out["force_map"] = force_map
    return out


# Wall-clock timings are left out of a model file (they stay in the training history), so
# the same training run gives a byte-identical file.
WALL_CLOCK_KEYS = ("wall_time_s", "epoch_time_s")


def save_checkpoint(path: str | os.PathLike, model: FeedbackModel, training: dict | None = None) -> Path:
    """Writes the model atomically; `training` (JSON-able, less WALL_CLOCK_KEYS) goes into
    meta["training"]. The same model and metadata give the same bytes."""
    path = Path(path)
    training = {k: v for k, v in (training or {}).items() if k not in WALL_CLOCK_KEYS}
    meta = model_metadata(model, training)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        # Through a file object: given a path, torch.save names the archive's root folder
        # after the (random, temporary) file name.
        with open(tmp, "wb") as fh:
            torch.save({"meta": json.dumps(meta), "state_dict": state}, fh)
    return path


def read_checkpoint(path: str | os.PathLike) -> tuple[dict, dict]:
    """(meta, state_dict) of a model file, checked for format and version."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such model file")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a bad file; all mean "unreadable"
        raise InputError(
            path, f"not a readable model file ({type(err).__name__}: {str(err).splitlines()[0][:200]})"
        ) from None
    if not isinstance(obj, dict) or not {"meta", "state_dict"} <= set(obj):
        raise InputError(path, "not a drake_polish model file (no meta / state_dict)")
    try:
        meta = json.loads(obj["meta"])
    except (TypeError, ValueError) as err:
        raise InputError(path, f"metadata is not JSON ({err})", key="meta") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(
            path,
            f"not a drake_polish model file (format {meta.get('format') if isinstance(meta, dict) else None!r})",
            key="meta.format",
        )
    if meta.get("version") != VERSION:
        raise InputError(
            path, f"unsupported model file version {meta.get('version')!r} (this is {VERSION})", key="meta.version"
        )
    if meta.get("arch") not in ARCHS:
        raise InputError(path, f"unknown architecture {meta.get('arch')!r}", key="meta.arch")
    state = obj["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputError(path, "state_dict is not a mapping of tensors", key="state_dict")
    return meta, state


def load_checkpoint(path: str | os.PathLike, arch: str | None = None) -> FeedbackModel:
    """The torch model of a file; `arch` (if given) must match the file's."""
    meta, state = read_checkpoint(path)
    if arch is not None and meta["arch"] != arch:
        raise InputError(path, f"is a {meta['arch']} model, expected {arch}", key="meta.arch")
    try:
        config = FeedbackConfig(**meta["config"])  # no "recurrence" (older files): "full"
    except TypeError as err:
        raise InputError(path, f"bad model config ({err})", key="meta.config") from None
    if config.recurrence not in RECURRENCES:
        raise InputError(
            path,
            f"unknown recurrence {config.recurrence!r} (one of {', '.join(RECURRENCES)})",
            key="meta.config.recurrence",
        )
    if config.arch != meta["arch"]:
        raise InputError(path, f"config says {config.arch}, file says {meta['arch']}", key="meta.config.arch")
    model = build_model(config)
    dtype = state.get("C_scale", torch.empty(0)).dtype
    if dtype in (torch.float32, torch.float64):
        model.to(dtype)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as err:
        detail = " ".join(str(err).split())[:300]
        raise InputError(
            path, f"weights do not fit a {config.arch} of the stated sizes ({detail})", key="state_dict"
        ) from None
    model.eval()
    model.meta = meta
    if "output_integral" in meta:
        model.output_integral = check_output_integral(path, meta["output_integral"])
    return model
