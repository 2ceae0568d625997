"""drake-polish bench --quick: every figure of issue #8 present and finite (no time asserted)."""

from __future__ import annotations

import importlib
import json
import math
import statistics

import pytest

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import figure
from drake_polish.bench.runner import reproduction_wall_time, run_bench
from drake_polish.cli import main

FIGURES = (
    "plant_only_rtf",
    "plant_only_rtf_pressed",
    "plant_only_rtf_following",
    "closed_loop_rtf",
    "closed_loop_rtf_no_feedback",
    "closed_loop_rtf_coarse_contact",
    "dmp_fit_ms",
    "dmp_rollout_ms",
    "dmp_step_us",
    "pmnn_train_s",
    "pmdrnn_train_s",
    "pmnn_epoch_ms",
    "pmdrnn_epoch_ms",
)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    json_path, md_path = out / "bench.json", out / "performance.md"
    run = out / "run"  # a reproduction's run directory: bench reads its timings.json, runs nothing
    run.mkdir()
    (run / "timings.json").write_text(
        json.dumps({"demonstrate": 40.0, "collect": 1270.0, "train": 50.0, "total (this invocation)": 1360.0})
    )
    rc = main(["bench", "--quick", "--out", str(json_path), "--markdown", str(md_path), "--reproduction", str(run)])
    assert rc == 0
    return json.loads(json_path.read_text()), md_path.read_text()


def check_figure(name, fig):
    assert isinstance(fig, dict), name
    assert fig.get("status") != "error", f"{name}: {fig.get('why')}"
    if fig.get("status") == "unavailable":
        assert fig["why"], name
        return
    for x in (fig["median"], fig["spread"]["min"], fig["spread"]["max"]):
        assert math.isfinite(x), name
    assert fig["spread"]["min"] <= fig["median"] <= fig["spread"]["max"], name
    assert fig["repeats"] == len(fig["samples"]) >= 1, name
    assert fig["unit"], name


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_every_figure_present_and_finite(quick):
    results, _md = quick
    assert results["format"] == "drake_polish.bench" and results["quick"] is True
    figures = results["figures"]
    for name in FIGURES:
        check_figure(name, figures[name])
    inference = figures["inference_us_per_step"]
    for name in ("pmdrnn", "pmnn", "torch_pmdrnn", "torch_pmnn"):
        check_figure(f"inference.{name}", inference[name])
    collect = figures["collect_episodes_per_min"]
    for workers in ("1", "2"):
        check_figure(f"collect.{workers}", collect[workers])
    assert math.isfinite(collect["speedup_2_over_1"]) and collect["speedup_2_over_1"] > 0
    per_cpu_hour = figures["collect_episodes_per_cpu_hour"]
    for station in ("nominal", "realistic"):
        check_figure(f"collect per CPU-hour, {station}", per_cpu_hour[station])
    for workers in ("1", "2"):
        dask = figures["collect_dask_episodes_per_min"][workers]
        check_figure(f"collect on dask, {workers}", dask)
        assert dask["over_local_pool"] == pytest.approx(dask["median"] / collect[workers]["median"])
    for name in ("dmp_fit_ms", "dmp_rollout_ms", "dmp_step_us"):
        mp = figures[name]["movement_primitives"]
        check_figure(f"{name}.movement_primitives", mp)
        if "median" in mp:
            assert figures[name]["ratio_movement_primitives_over_ours"] == pytest.approx(
                mp["median"] / figures[name]["median"]
            )


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_side_by_side_figures(quick):
    """The plant-only limit (felt pressed, the scenario's settings), the closed loop with and
    without feedback and their ratio, from one run; the reproduction's wall time as recorded."""
    results, md = quick
    figures = results["figures"]
    plant, loop = figures["plant_only_rtf_pressed"], figures["closed_loop_rtf"]
    assert plant["time_step"] == loop["time_step"] and plant["resolution_hint_m"] == loop["resolution_hint_m"]
    assert plant["contacts"] >= 1  # pressed
    following = figures["plant_only_rtf_following"]
    assert following["contacts"] >= 1 and following["time_step"] == loop["time_step"]  # in contact along the path
    ratio = figures["closed_loop_vs_plant"]
    for key in (
        "with_feedback_over_plant_cpu",
        "no_feedback_over_plant_cpu",
        "with_feedback_over_plant",
        "no_feedback_over_plant",
        "plant_only_rtf_pressed_cpu",
        "with_feedback_rtf_cpu",
        "plant_only_rtf_following_cpu",
        "with_feedback_over_following_cpu",
    ):
        assert math.isfinite(ratio[key]) and ratio[key] > 0, key
    # The CPU-time fraction: the median of each repeat's loop against the rigs run right after it.
    pairs = figures["closed_loop_pairs"]
    paired_plant, following = figures["plant_only_rtf_pressed_paired"], figures["plant_only_rtf_following"]
    expected = sorted(
        c / p for c, p in zip(loop["cpu_time"]["samples"], paired_plant["cpu_time"]["samples"], strict=True)
    )
    assert ratio["with_feedback_over_plant_cpu"] == pairs["with_feedback_over_plant_cpu"]["median"]
    assert pairs["with_feedback_over_plant_cpu"]["median"] == pytest.approx(statistics.median(expected))
    assert len(following["cpu_time"]["samples"]) == len(loop["cpu_time"]["samples"])
    rep = figures["reproduction_wall_s"]
    assert rep["stages_sum_s"] == pytest.approx(1360.0) and rep["last_invocation_s"] == pytest.approx(1360.0)
    goals = {g["goal"]: g for g in results["goals"]}
    assert (
        goals["closed loop (feedback) / plant-only limit, CPU time"]["value"] == ratio["with_feedback_over_plant_cpu"]
    )
    assert "The closed loop against its limit" in md and "Reproduction wall time: 1360 s" in md


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_removal_map_on_against_off(quick):
    """The closed loop's time with the removal map off and on, one run, the same pass, and
    their ratio; in the table and the goals."""
    results, md = quick
    fig = results["figures"]["closed_loop_removal_map"]
    for name in ("map_off_s", "map_on_s"):
        check_figure(f"closed_loop_removal_map.{name}", fig[name])
        check_figure(f"closed_loop_removal_map.{name}.cpu_time", fig[name]["cpu_time"])
        assert fig[name]["repeats"] == results["config"]["repeats"]
    for key in ("ratio_on_over_off", "ratio_on_over_off_cpu", "sim_s", "rate_hz", "cell_m", "removal_volume_m3"):
        assert math.isfinite(fig[key]) and fig[key] > 0, key
    on, off = fig["map_on_s"], fig["map_off_s"]  # repeat r's pair: samples[r] on both sides
    for key, a, b in (
        ("ratio_on_over_off", on["samples"], off["samples"]),
        ("ratio_on_over_off_cpu", on["cpu_time"]["samples"], off["cpu_time"]["samples"]),
    ):
        ratios = [x / y for x, y in zip(a, b, strict=True)]
        assert min(ratios) <= fig[key] <= max(ratios), key  # a pair's ratio (paired_ratio: tested below)
    assert fig["sim_s"] == results["figures"]["closed_loop_rtf"]["sim_s"]
    goals = {g["goal"]: g for g in results["goals"]}
    assert goals["closed loop with the removal map / without, CPU time"]["value"] == fig["ratio_on_over_off_cpu"]
    assert (
        "closed loop, removal map off: time of the pass" in md and "Removal map: the closed loop's time on / off" in md
    )


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_quick_training_is_extrapolated_and_says_so(quick):
    figures = quick[0]["figures"]
    for arch in ("pmnn", "pmdrnn"):
        fig = figures[f"{arch}_train_s"]
        assert fig["extrapolated"] is True and fig["epochs"] == 3000
        assert "extrapolated" in fig["note"]
        assert fig["settings"]["epochs_run"] < 3000
        # one training per model in quick mode: estimate = fixed cost + 3000 x time per epoch
        epoch_s = figures[f"{arch}_epoch_ms"]["median"] * 1e-3
        assert fig["median"] == pytest.approx(fig["fixed_s"] + 3000 * epoch_s, rel=1e-9)
        assert fig["first_call_s"] > 0 and fig["fixed_s"] >= 0


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_profile_shares_cover_the_loop(quick):
    prof = quick[0]["figures"]["closed_loop_profile"]
    shares = {k: v["share"] for k, v in prof["systems"].items()}
    assert all(0.0 <= s <= 1.0 for s in shares.values())
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-6)
    names = " ".join(shares)
    for system in ("CartesianImpedanceController", "WheelFriction", "FeedbackCoupling", "C++"):
        assert system in names
    per_call = prof["per_call_us"]
    for name in ("CartesianImpedanceController.compute_torque", "WheelFriction._calc_friction"):
        assert per_call[name]["cold_us"] > 0 and math.isfinite(per_call[name]["cold_us"])
        assert per_call[name]["warm_us"] > 0 and math.isfinite(per_call[name]["warm_us"])


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_coarse_contact_figure_says_what_it_compares(quick):
    figures = quick[0]["figures"]
    fine, coarse = figures["closed_loop_rtf"], figures["closed_loop_rtf_coarse_contact"]
    assert coarse["resolution_hint_m"] == pytest.approx(2.0 * fine["resolution_hint_m"])
    dev = coarse["force_vs_default_hint"]
    assert math.isfinite(dev["max_abs_dev_n"]) and 0.0 <= dev["rms_dev_n"] <= dev["max_abs_dev_n"]


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_goals_agree_with_the_figures(quick):
    results = quick[0]
    goals = {g["goal"]: g for g in results["goals"]}
    rtf = results["figures"]["closed_loop_rtf"]["median"]
    assert goals["closed loop real-time factor"]["met"] == (rtf >= 3.0)
    assert goals["closed loop real-time factor (stretch)"]["met"] == (rtf >= 5.0)
    inf = results["figures"]["inference_us_per_step"]["pmdrnn"]["median"]
    assert goals["numpy PMDRNN inference"]["met"] == (inf <= 50.0)
    speedup = results["figures"]["collect_episodes_per_min"]["speedup_2_over_1"]
    assert goals["collection, 2 workers vs 1"]["met"] == (speedup >= 1.7)


@pytest.mark.slow  # the quick bench run (the module fixture) takes ~60 s
def test_markdown_table(quick):
    results, md = quick
    assert "| figure | median | spread (min - max) | n | goal | CPU-time figure |" in md
    assert results["machine"]["cpu"] in md and results["machine"]["versions"]["drake"] in md
    assert "Quick run" in md and "Where the closed loop's time goes" in md
    for label in (
        "closed loop, PMDRNN feedback",
        "PMDRNN training, 3000 epochs (extrapolated)",
        "collection, 2 workers",
    ):
        assert label in md


def test_figure_median_and_spread():
    fig = figure([3.0, 1.0, 2.0, 10.0], "s")
    assert fig["median"] == 2.5 and fig["spread"]["min"] == 1.0 and fig["spread"]["max"] == 10.0
    assert fig["spread"]["rel"] == pytest.approx(9.0 / 2.5) and fig["repeats"] == 4


def test_missing_piece_is_unavailable_not_a_crash(monkeypatch, tmp_path):
    real = importlib.import_module

    def no_station_contact(name, *args):
        if name == "drake_polish.bench.station_contact":
            raise ImportError("an optional package is missing")
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", no_station_contact)
    results = run_bench(BenchConfig.quick(only=("plant",)))
    fig = results["figures"]["plant_only_rtf"]
    assert fig["status"] == "unavailable" and "drake_polish.bench.station_contact" in fig["why"]
    assert results["runs"]["plant"]["status"] == "unavailable"


def test_reproduction_source_is_relative_to_the_checkout(tmp_path):
    """A run inside the checkout is named from the checkout (runs/demo/timings.json, as the docs
    name runs), however it was given; one outside it as given."""
    run = tmp_path / "runs" / "demo"
    run.mkdir(parents=True)
    (run / "timings.json").write_text(json.dumps({"collect": 2.0, "train": 1.0}))
    rep = reproduction_wall_time(str(run.resolve()), root=tmp_path)
    assert rep["source"] == "runs/demo/timings.json" and rep["stages_sum_s"] == 3.0
    elsewhere = reproduction_wall_time(str(run), root=tmp_path / "other")
    assert elsewhere["source"] == str(run / "timings.json")


def test_bad_input_exit_2(tmp_path, capsys):
    rc = main(["bench", "--quick", "--out", str(tmp_path / "b.json"), "--skill", str(tmp_path / "nope")])
    assert rc == 2
    assert "skill" in capsys.readouterr().err


def test_paired_ratio_is_the_median_of_the_pairs_ratios():
    """Hand-computed: pairs (1, 1), (2, 1), (3, 2) have ratios 1, 2, 1.5, median 1.5, where
    the ratio of the medians is 2 / 1 = 2; a drifting machine's slow repeat (10, 10) moves
    the ratio of medians, not the paired median."""
    from drake_polish.bench.figures import paired_ratio

    assert paired_ratio([1.0, 2.0, 3.0], [1.0, 1.0, 2.0]) == 1.5
    assert paired_ratio([1.0, 2.0, 3.0, 10.0], [1.0, 1.0, 2.0, 10.0]) == 1.25  # median of 1, 1, 1.5, 2
    with pytest.raises(ValueError):
        paired_ratio([1.0, 2.0], [1.0])
