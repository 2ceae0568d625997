"""Fixtures shared by the closed-loop studies' tests (DAgger, the gain search)."""

import pytest

TINY = dict(quick=True, dataset1_episodes=3, dataset2_episodes=2, epochs=3, held_out_environments=1, duration=2.0)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A run directory as a reproduction leaves it after its collection: skill, dataset1's
    3 episodes, one held-out environment."""
    from drake_polish.study import collect
    from drake_polish.study.layout import ReproduceConfig, dataset_config, held_out_environments
    from drake_polish.study.reproduce import prepare, stage_demonstrate, write_environments

    out = tmp_path_factory.mktemp("run")
    config = ReproduceConfig(**TINY)
    layout, scenario = prepare(config, out)
    stage_demonstrate(config, layout, scenario, lambda *a: None)
    write_environments(config, layout, scenario, held_out_environments(config))
    specs = collect.make_specs(dataset_config(config, "dataset1"), scenario, layout.skill, layout.dataset("dataset1"))
    assert not collect.run_collection(specs, workers=1, progress=False).failures
    return out
