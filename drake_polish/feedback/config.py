"""Configs of the feedback models and of their training, as dataclasses.

Loadable with pydrake's yaml_load_typed (so no `from __future__ import annotations` here:
it reads the field types), e.g.

    yaml_load_typed(schema=TrainingConfig, filename="train.yaml")

The defaults are the paper's comparison setting (section V-B): sum-of-squares loss, learning
rate 0.02, batch size 8, 20 neurons per hidden layer, 3000 epochs, 5 layers in both models
(PMNN: 3 regular hidden layers + phase-modulated + output; PMDRNN: input layer + GRU + 1
regular hidden layer + phase-modulated + output).
"""

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_load, yaml_load_typed

from drake_polish.errors import InputError

ARCHS = ("linear", "pmnn", "pmdrnn")
PAPER_HIDDEN_LAYERS = {"pmnn": 3, "pmdrnn": 1, "linear": 0}
DEFAULT_ARCH = "pmdrnn"
BACKENDS = ("fused", "torch", "reference")
TARGET_SCALES = ("common", "channel")
INPUT_SCALES = ("channel", "group", "common")
RECURRENCES = ("full", "diagonal")


@dataclass
class FeedbackConfig:
    """Architecture of one feedback model.

    n_basis, alpha_s: the phase-modulated layer's kernels, which must be the DMP's own
    (skill.n_basis, skill.alpha_s; PhaseKernels.evenly_in_time): N = M, one phase neuron per
    forcing-term kernel, so the feedback is modulated on the same phase grid as the skill.

    recurrence (PMDRNN only; the other archs have no recurrent layer and ignore it): the GRU's
    recurrent weights. "full" (the default): the matrices U_r, U_z, U_h (H, H) of the paper's
    eqs. 12-15, as written. "diagonal": vectors u_r, u_z, u_h (H), elementwise, so every GRU
    unit feeds back only to itself, as in the diagonal recurrent neural network (DRNN) the
    paper names its model after and builds on (cited as RN337 in its sections I and IV), while
    its GRU equations write full U. Why both: the paper is ambiguous between them, and the
    diagonal form has 3 (H^2 - H) fewer parameters (1140 at H = 20: PMDRNN 3200 against
    4340). layers.Gru has the equations and shapes; every training backend serves both.
    """

    arch: str = DEFAULT_ARCH
    hidden_size: int = 20
    n_hidden: int = -1  # regular sigmoid hidden layers; -1: the paper's (PMNN 3, PMDRNN 1)
    n_basis: int = 50
    alpha_s: float = 1.0
    recurrence: str = "full"

    @property
    def hidden_layers(self) -> int:
        return PAPER_HIDDEN_LAYERS[self.arch] if self.n_hidden < 0 else self.n_hidden


def recurrent_shape(config: FeedbackConfig) -> tuple[int, ...]:
    """The shape of the GRU's recurrent weights gru.U for config.recurrence (layers.Gru):
    (3H, H) for "full", (3H,) for "diagonal"; ValueError for another recurrence. The one
    check of a model's recurrence, for the torch model and its numpy twin alike (a config
    file's or checkpoint's bad value is an InputError before it gets here)."""
    H = config.hidden_size
    if config.recurrence not in RECURRENCES:
        raise ValueError(f"recurrence must be one of {', '.join(RECURRENCES)} (got {config.recurrence!r})")
    return (3 * H,) if config.recurrence == "diagonal" else (3 * H, H)


@dataclass
class SurrogateConfig:
    """Fine-tune in a linear surrogate of the closed loop (feedback/surrogate.py), after the
    paper's training: BPTT of the normal force error the model leaves when its coupling
    drives the DMP. epochs 0: off (the default). Not adopted: the linear map gains, the
    networks fit the loop of their training environments rather than the loop
    (docs/experiments.md, "Fine-tuning on the closed-loop objective")."""

    epochs: int = 0
    learning_rate: float = 0.003
    # the skill's alpha_p (the transformation system's gain; beta = alpha / 4); tau comes from
    # the episodes' phase. reproduce.paper_training_config sets it from the scenario.
    alpha: float = 48.0
    # samples between the force error the model reads and the coupling the DMP receives:
    # the Drake loop's scenario.skill.coupling_delay_samples (0: the coupling of row k comes
    # from row k's dF in the same tick, tests/test_loop_timing.py)
    delay_samples: int = 0


@dataclass
class ExperimentalTrainingConfig:
    """Training options that were measured and not adopted (docs/experiments.md has each
    finding and its numbers). Every default is "off", i.e. the method TrainingConfig's own
    keys describe, so a config that leaves this section alone trains exactly as without it.
    They stay to re-run the measurements (analysis/ablation.py --set "{experimental: ...}")."""

    # Early stopping: keep the parameters of the epoch with the lowest free-running
    # validation error (evaluated every eval_every epochs for PMDRNN, every epoch for PMNN)
    # instead of the last epoch's; all epochs still run and are recorded. Not adopted: it
    # does not change the models' ordering, and PMNN's best epoch is a barely trained map.
    keep_best: bool = False
    # Decoupled weight decay (AdamW) of every trained parameter per step, relative to the
    # learning rate; 0 = plain Adam (the paper names no regulariser).
    weight_decay: float = 0.0
    # PMDRNN only: epochs of free-running training (BPTT through the fed-back C) after the
    # teacher-forced ones, with a fresh optimiser at finetune_learning_rate (the slow torch
    # step loop). Not adopted: the free-running training error falls, the closed loop not.
    finetune_epochs: int = 0
    finetune_learning_rate: float = 0.002
    # Leave the first skip_start_s seconds of every episode (by its time stamps t) out of the
    # loss, the error measure and the C_scale statistics; the models still run through them
    # from t = 0 (the recurrence). 0: every sample counts. Not adopted: unconstrained in the
    # unscored start, the networks' outputs grow there and the error persists.
    skip_start_s: float = 0.0
    # Closed-loop-consistent training pairs: train on (r dF, C) instead of the paper's
    # (dF, C), r = closed_loop_residual; dF is the force error of the nominal skill run
    # WITHOUT feedback, C the demonstrator's correction. Why: deployed, the coupling
    # shrinks the dF it reads. If the force error responds linearly to C (C removes dF), a
    # model exact on the paper's pairs settles at half the correction (C*/2, dF/2: a loop
    # gain of 1); one exact on (r dF, C) settles at C*/(1 + r), leaving r/(1 + r) of the
    # force error. 1.0: the paper's pairs. The error measures are unchanged by r (dF is
    # standardised), the deployed model reads the raw dF (the scale is in its normalisation).
    # Not adopted: not the paper's pairs (the linear map gains most, the networks little or
    # erratically; docs/experiments.md, "Closed-loop-consistent training pairs").
    closed_loop_residual: float = 1.0
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)


@dataclass
class TrainingConfig:
    """How to train (train.py): the method the reproduction runs, i.e. the paper's settings
    and the fixes adopted on top of them (teacher_noise, ridge, target_scale, input_scale,
    grad_clip; docs/architecture.md lists why), the implementation's keys (backend, dtype,
    threads), and `experimental`, the options measured and not adopted. Error measure: see
    training.py's module docstring."""

    model: FeedbackConfig = field(default_factory=FeedbackConfig)
    epochs: int = 3000
    learning_rate: float = 0.02
    batch_size: int = 8  # episodes (whole trajectories) per gradient step
    validation_fraction: float = 0.2  # share of whole episodes held out
    seed: int = 0
    eval_every: int = 10  # free-running evaluation every k epochs (and after the last)
    # std of Gaussian noise on the teacher-forced inputs C_{t-1}, C_{t-2}, in units of C_scale.
    # Pure teacher forcing (0) teaches the shortcut C_t ~ C_{t-1}, which diverges when the
    # model runs free on its own outputs (training.py's docstring has the numbers).
    teacher_noise: float = 1.0
    # linear model: relative Tikhonov term of the least squares; < 0: the one of
    # training.RIDGE_GRID (1e-9 .. 1) with the lowest validation error
    ridge: float = -1.0
    # The scale C_scale of the standardised target C / C_scale: "common", one RMS over all
    # three channels, so the loss is the paper's plain sum of squares of C (up to a constant)
    # and a channel weighs by its size; "channel", each channel's own RMS, so every channel
    # weighs alike. Why "common": C_x, C_y are noise-like with a tenth of C_z's RMS, and
    # "channel" spent two thirds of the loss on them and tracked worse in closed loop
    # (docs/experiments.md, "Target formulation").
    target_scale: str = "common"
    # The scale of the standardised input (dF - mean) / scale: "channel", each channel's own
    # std; "group", one for the three forces and one for the three torques, so a channel
    # that barely varies stays small instead of being blown up to unit variance; "common",
    # one for all six, so the torques (N m) keep their physical size against the forces (N).
    # Why "group": "channel" let the networks tell episodes apart by the barely varying
    # torques; "common" stops them keying on the torques but tracks worse
    # (docs/experiments.md, "Training fixes adopted" and "Input sensitivity").
    input_scale: str = "group"
    # Largest L2 norm of a batch's gradient (of the SSE loss of the standardised C, over all
    # parameters) before the optimiser's step; larger ones are scaled down to it. 0: none.
    # Why: at the paper's settings the PMDRNN's gradient exploded once in the full run; 1e4
    # acts on under 1 % of the steps (docs/experiments.md, "Training fixes adopted").
    grad_clip: float = 1e4
    # PMDRNN teacher-forced training: "fused" (the whole model compiled, pmdrnn_kernel.py),
    # "torch" (torch autograd with the compiled GRU recurrence, gru_kernel.py) or
    # "reference" (torch autograd of the step-by-step loop); all give the same gradients, and
    # all serve model.recurrence "full" and "diagonal" (training.py's docstring says how).
    backend: str = "fused"
    dtype: str = "float32"
    threads: int = 1  # torch intra-op threads; 1 is fastest for 20-unit layers
    experimental: ExperimentalTrainingConfig = field(default_factory=ExperimentalTrainingConfig)


def validate_training_config(config: TrainingConfig, source="training config") -> None:
    """Raises InputError naming the bad key."""
    m, x = config.model, config.experimental
    checks = [
        (m.arch in ARCHS, "model.arch", f"must be one of {', '.join(ARCHS)} (got {m.arch!r})"),
        (m.hidden_size >= 1, "model.hidden_size", "must be >= 1"),
        (m.n_hidden >= -1, "model.n_hidden", "must be >= 0 (or -1 for the paper's)"),
        (m.arch != "pmnn" or m.hidden_layers >= 1, "model.n_hidden", "PMNN needs at least 1 hidden layer"),
        (m.n_basis >= 2, "model.n_basis", "must be >= 2"),
        (m.alpha_s > 0, "model.alpha_s", "must be > 0"),
        (
            m.recurrence in RECURRENCES,
            "model.recurrence",
            f"must be one of {', '.join(RECURRENCES)} (got {m.recurrence!r})",
        ),
        (config.epochs >= 0, "epochs", "must be >= 0"),
        (config.learning_rate > 0, "learning_rate", "must be > 0"),
        (config.batch_size >= 1, "batch_size", "must be >= 1"),
        (0 <= config.validation_fraction < 1, "validation_fraction", "must be in [0, 1)"),
        (config.eval_every >= 1, "eval_every", "must be >= 1"),
        (config.teacher_noise >= 0, "teacher_noise", "must be >= 0"),
        (config.dtype in ("float32", "float64"), "dtype", "must be float32 or float64"),
        (config.backend in BACKENDS, "backend", f"must be one of {', '.join(BACKENDS)}"),
        (config.threads >= 1, "threads", "must be >= 1"),
        (config.target_scale in TARGET_SCALES, "target_scale", f"must be one of {', '.join(TARGET_SCALES)}"),
        (config.input_scale in INPUT_SCALES, "input_scale", f"must be one of {', '.join(INPUT_SCALES)}"),
        (config.grad_clip >= 0, "grad_clip", "must be >= 0 (0: no clipping)"),
        (x.weight_decay >= 0, "experimental.weight_decay", "must be >= 0"),
        (x.finetune_epochs >= 0, "experimental.finetune_epochs", "must be >= 0"),
        (x.finetune_learning_rate > 0, "experimental.finetune_learning_rate", "must be > 0"),
        (x.skip_start_s >= 0, "experimental.skip_start_s", "must be >= 0"),
        (x.closed_loop_residual > 0, "experimental.closed_loop_residual", "must be > 0 (1: the paper's pairs)"),
        (x.surrogate.epochs >= 0, "experimental.surrogate.epochs", "must be >= 0 (0: off)"),
        (x.surrogate.learning_rate > 0, "experimental.surrogate.learning_rate", "must be > 0"),
        (x.surrogate.alpha > 0, "experimental.surrogate.alpha", "must be > 0"),
        (x.surrogate.delay_samples >= 0, "experimental.surrogate.delay_samples", "must be >= 0"),
    ]
    for ok, key, problem in checks:
        if not ok:
            raise InputError(source, problem, key=key)


def load_training_config(filename=None, data=None, defaults=None) -> TrainingConfig:
    """A TrainingConfig from a YAML file and/or a YAML string (applied after the file), over
    `defaults` (TrainingConfig() if None); validated. Errors name the file (or "--set") and
    the problem; a key of the experimental section given at the top level says where it
    went."""
    config = defaults if defaults is not None else TrainingConfig()
    if filename is not None and not Path(filename).is_file():
        raise InputError(filename, "no such training config file")
    for source, kwargs in ((filename, {"filename": str(filename)}), ("--set", {"data": data})):
        if source is None or (source == "--set" and not data):
            continue
        try:
            config = yaml_load_typed(schema=TrainingConfig, defaults=config, **kwargs)
        except Exception as err:  # yaml_load_typed raises RuntimeError / ValueError / TypeError
            moved = _moved_keys(kwargs)
            if moved:
                raise InputError(
                    source,
                    "moved into the experimental section (options measured and not adopted): "
                    f"write `experimental: {{{moved[0]}: ...}}`",
                    key=", ".join(moved),
                ) from None
            raise InputError(source, " ".join(str(err).split())[:300]) from None
        validate_training_config(config, source)
    return config


def _moved_keys(kwargs) -> list:
    """The top-level keys of a YAML document that belong in TrainingConfig.experimental."""
    try:
        raw = yaml_load(**kwargs)
    except Exception:
        return []
    experimental = {f.name for f in dataclasses.fields(ExperimentalTrainingConfig)}
    return [k for k in raw if k in experimental] if isinstance(raw, dict) else []


def config_dict(config) -> dict:
    return dataclasses.asdict(config)
