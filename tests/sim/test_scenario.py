import pytest

from drake_polish.errors import InputError
from drake_polish.scenario import Scenario, load_scenario, save_scenario, scenario_to_yaml


def test_round_trip(tmp_path):
    s = load_scenario(data="wheel: {hydroelastic_modulus: 2.0e6}\nperturbation: {normal_offset: 0.001}")
    path = tmp_path / "s.yaml"
    save_scenario(s, path)
    back = load_scenario(path)
    # Drake's bound configs have no __eq__: compare what a file would hold.
    assert scenario_to_yaml(back) == scenario_to_yaml(s)
    assert back.wheel.hydroelastic_modulus == 2.0e6
    assert back.perturbation.normal_offset == 0.001


def test_override_keeps_other_keys():
    base = load_scenario(data="wheel: {radius: 0.02}")
    s = load_scenario(data="sensor: {rate_hz: 100}", defaults=base)
    assert s.wheel.radius == 0.02 and s.sensor.rate_hz == 100


@pytest.mark.parametrize(
    "text, needle",
    [
        ("wheel: {radiuss: 0.01}", "radiuss"),
        ("wheel: {radius: abc}", "wheel.radius"),
        ("plant_config: {time_step: fast}", "plant_config.time_step"),
        ("random_seed: 1.5", "random_seed"),
        ("wheel: [1", "not valid YAML"),
        ("plant_config: {time_step: -0.001}", "plant_config.time_step"),
        ("sensor: {bias: [1, 2]}", "sensor.bias"),
        ("sensor: {dropout_probability: 1.5}", "sensor.dropout_probability"),
        ("skill: {n_basis: 1}", "skill.n_basis"),
    ],
)
def test_bad_scenario_names_file_and_key(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and needle in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")


def test_defaults_are_valid():
    import copy

    from drake_polish.scenario import validate_scenario

    defaults = Scenario()
    validate_scenario(defaults)  # raises InputError on an impossible value
    # An empty override is the defaults, and it passed the same validation on load.
    assert scenario_to_yaml(load_scenario(data="{}")) == scenario_to_yaml(defaults)
    # The validation does look at the values: one impossible value in the defaults is refused.
    for edit, key in [
        (lambda s: setattr(s.plant_config, "time_step", 0.0), "plant_config.time_step"),
        (lambda s: setattr(s.wheel, "radius", -0.01), "wheel.radius"),
        (lambda s: setattr(s.sensor, "rate_hz", 0.0), "sensor.rate_hz"),
        (lambda s: setattr(s.skill, "n_basis", 1), "skill.n_basis"),
    ]:
        bad = copy.deepcopy(defaults)
        edit(bad)
        with pytest.raises(InputError, match=key.replace(".", r"\.")):
            validate_scenario(bad)
