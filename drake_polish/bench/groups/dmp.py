"""The DMP group: fit, rollout and step, ours beside movement_primitives'."""

from __future__ import annotations

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import bench_module, figure, unavailable
from drake_polish.dmp.examples import rest_to_rest_demo

DMP_FIGURES = (
    ("dmp_fit_ms", "fit_s", 1e3, "ms"),
    ("dmp_rollout_ms", "rollout_500_s", 1e3, "ms"),
    ("dmp_step_us", "step_s", 1e6, "us"),
)


def bench_dmp(config: BenchConfig) -> dict:
    """dmp_fit_ms, dmp_rollout_ms (500 steps at 20 ms), dmp_step_us, ours and
    movement_primitives' on the same demonstration (drake_polish/bench/dmp.py). Each of the
    `dmp_rounds` samples is one bench_dmp round, itself the median of `dmp_repeat` timings."""
    dmp = bench_module("dmp")
    t, p, q = rest_to_rest_demo(10.0, 50.0)
    ours = [dmp.bench_ours(t, p, q, config.dmp_repeat) for _ in range(config.dmp_rounds)]
    try:
        theirs = [dmp.bench_movement_primitives(t, p, q, config.dmp_repeat) for _ in range(config.dmp_rounds)]
        import movement_primitives

        mp_version = getattr(movement_primitives, "__version__", "?")
    except ImportError as err:
        theirs, why = None, (f"movement_primitives not installed ({err}): pip install -e '.[bench]' for the comparison")
    out = {}
    for name, key, scale, unit in DMP_FIGURES:
        fig = figure(
            [r[key] * scale for r in ours],
            unit,
            accuracy=ours[0]["accuracy"],
            demonstration="dmp.examples.rest_to_rest_demo(10 s, 50 Hz), 50 kernels",
        )
        if theirs is None:
            fig["movement_primitives"] = unavailable(why)
        else:
            mp = figure([r[key] * scale for r in theirs], unit, version=mp_version, settings=theirs[0]["settings"])
            fig["movement_primitives"] = mp
            fig["ratio_movement_primitives_over_ours"] = mp["median"] / fig["median"]
        out[name] = fig
    return out
