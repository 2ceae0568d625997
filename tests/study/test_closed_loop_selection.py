"""The selection every closed-loop study of a run validates alike (study/dagger.py's
check_study_selection, used by DaggerConfig and GainStudyConfig): a bad model, dataset,
episode count, seed or epoch count is refused with its key; the defaults pass."""

import pytest

from drake_polish.errors import InputError
from drake_polish.study.dagger import DaggerConfig
from drake_polish.study.gain_search import GainStudyConfig

BAD = [
    ("archs", []),
    ("archs", ["pmnn", "lstm"]),
    ("dataset", "dataset3"),
    ("episodes", 1),
    ("seed", -1),
    ("epochs", -1),
]


@pytest.mark.parametrize("config", [DaggerConfig, GainStudyConfig], ids=["dagger", "gain_search"])
def test_the_defaults_pass(config):
    config().validate()


@pytest.mark.parametrize("config", [DaggerConfig, GainStudyConfig], ids=["dagger", "gain_search"])
@pytest.mark.parametrize("key, value", BAD, ids=[f"{k}={v}" for k, v in BAD])
def test_a_bad_selection_is_refused_with_its_key(config, key, value):
    with pytest.raises(InputError) as err:
        config(**{key: value}).validate("study.yaml")
    assert err.value.key == key and err.value.source == "study.yaml"
