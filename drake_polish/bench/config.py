"""What `drake-polish bench` runs and how long (BenchConfig)."""

from __future__ import annotations

from dataclasses import dataclass

from drake_polish.scenario import SHORT_APPROACH

REFERENCE_EPOCHS = 3000  # the paper's training length


@dataclass
class BenchConfig:
    """What to run and how long. The defaults are the full benchmark; quick() the seconds-
    long smoke run (tiny simulations, few epochs extrapolated, few repeats)."""

    quick_mode: bool = False
    repeats: int = 3  # repeats of each timing (closed loop, plant, DMP rounds)
    skill: str | None = None  # a skill directory; None: demonstrate one of skill_duration s
    skill_duration: float | None = None  # None: the scenario's demonstration (25 s nominal)
    feedback: str | None = None  # a PMDRNN checkpoint for the closed loop; None: stand-in
    closed_loop_duration: float | None = None  # None: the whole skill (the 25 s pass)
    profile_seconds: float = 5.0  # simulated seconds under the profile hook
    per_call_samples: int = 300  # timed calls per 500 Hz system (cold and warm), closed_loop_profile
    coarse_contact_repeats: int | None = None  # closed_loop_rtf_coarse_contact's repeats (None: repeats)
    plant_sim_time: float = 2.0
    dmp_rounds: int = 3  # rounds of drake_polish/bench/dmp.py (the figure's repeats)
    dmp_repeat: int = 5  # timings per round inside bench_dmp (its own median)
    train_episodes: int = 24  # datasets.DatasetConfig's default size
    train_episode_duration: float = 25.0
    train_epochs: int = REFERENCE_EPOCHS
    train_repeats: int = 1
    inference_steps: int = 2000
    collect_episodes: int = 4
    collect_duration: float | None = None  # None: the whole skill
    collect_workers: tuple[int, ...] = (1, 2)
    collect_repeats: int = 1
    collect_realistic: bool = True  # also the realistic station's episodes per CPU-hour (1 worker)
    collect_dask: bool = True  # also a localhost Dask cluster of each collect_workers size
    collect_scenario_overrides: str = ""  # YAML over each collection's scenario (quick: a short approach)
    only: tuple[str, ...] = ()  # names of the groups to run (empty: all)
    reproduction: str | None = None  # a run directory whose timings.json gives the reproduction's wall time
    scratch: str | None = None  # where skills and episodes go (default: a temp dir)

    @classmethod
    def quick(cls, **overrides) -> "BenchConfig":
        values = dict(
            quick_mode=True,
            repeats=2,
            skill_duration=1.0,
            closed_loop_duration=0.3,
            profile_seconds=0.1,
            per_call_samples=10,
            coarse_contact_repeats=1,
            plant_sim_time=0.1,
            dmp_rounds=1,
            dmp_repeat=1,
            train_episodes=24,
            train_epochs=10,
            inference_steps=200,
            collect_episodes=2,
            collect_duration=0.3,
            collect_scenario_overrides=SHORT_APPROACH,
        )
        values.update(overrides)
        return cls(**values)
