"""TrainingConfig's layout: the method's keys on top, the options measured and not adopted in
`experimental`, both loadable from YAML; a key given where it no longer is says where it went."""

import dataclasses

import pytest

from drake_polish.errors import InputError
from drake_polish.feedback.config import (
    ExperimentalTrainingConfig,
    FeedbackConfig,
    SurrogateConfig,
    TrainingConfig,
    load_training_config,
)


def test_experimental_section_loads_from_a_file(tmp_path):
    f = tmp_path / "train.yaml"
    f.write_text("epochs: 7\nexperimental: {keep_best: true, surrogate: {epochs: 3}}\n")
    config = load_training_config(f)
    assert config.epochs == 7 and config.experimental.keep_best and config.experimental.surrogate.epochs == 3
    # the keys not given keep their defaults
    assert config.experimental.weight_decay == 0.0 and config.experimental.surrogate.alpha == 48.0
    assert config.learning_rate == TrainingConfig().learning_rate


def test_set_merges_into_the_defaults_experimental_section():
    """analysis/ablation.py's --set over the run's config: a nested key changes only itself
    (the surrogate's alpha, set from the scenario, stays)."""
    base = TrainingConfig(
        model=FeedbackConfig(n_basis=10),
        experimental=ExperimentalTrainingConfig(surrogate=SurrogateConfig(alpha=25.0)),
    )
    config = load_training_config(data="{experimental: {surrogate: {epochs: 60}}}", defaults=base)
    assert config.experimental.surrogate == SurrogateConfig(epochs=60, alpha=25.0)
    assert config.model.n_basis == 10 and base.experimental.surrogate.epochs == 0


@pytest.mark.parametrize("key", [f.name for f in dataclasses.fields(ExperimentalTrainingConfig)])
def test_a_top_level_experimental_key_names_the_file_and_where_it_went(tmp_path, key):
    f = tmp_path / "old.yaml"
    f.write_text(f"epochs: 5\n{key}: 1\n")
    with pytest.raises(InputError) as err:
        load_training_config(f)
    message = str(err.value)
    assert "old.yaml" in message and key in message and f"experimental: {{{key}: ...}}" in message
    with pytest.raises(InputError, match=f"--set: {key}: moved into the experimental section"):
        load_training_config(data=f"{{{key}: 1}}")


def test_an_unknown_key_is_still_reported_as_such():
    with pytest.raises(InputError, match="--set.*epochz"):
        load_training_config(data="{epochz: 3}")
    with pytest.raises(InputError, match="--set.*keep_bset"):
        load_training_config(data="{experimental: {keep_bset: true}}")


def test_the_defaults_leave_the_experimental_options_off():
    x = TrainingConfig().experimental
    assert x == ExperimentalTrainingConfig()
    assert not x.keep_best and x.weight_decay == 0.0 and x.finetune_epochs == 0
    assert x.skip_start_s == 0.0 and x.closed_loop_residual == 1.0 and x.surrogate.epochs == 0
    names = {f.name for f in dataclasses.fields(TrainingConfig)}
    assert names.isdisjoint(f.name for f in dataclasses.fields(ExperimentalTrainingConfig))
