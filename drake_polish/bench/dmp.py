"""Benchmark: drake_polish.dmp.CartesianDmp side by side with movement_primitives' CartesianDMP.

Same demonstration (drake_polish.dmp.examples.rest_to_rest_demo: 10 s at 50 Hz, 3-D path and
a ~74 degree rotation about a changing axis), M = 50 weights per dimension, in one run:
fit time, a 500-step rollout at dt = 0.02 s, the per-step cost of the online `step`, and the
reproduction accuracy (RMS over the demonstration, and the largest goal error up to 2 tau), at
dt = 0.02 s and again at a 10x finer step (so the accuracy is not just the fit and the rollout
sharing one discretisation).
Timings are the median of repeats (`--repeat`); they are wall-clock on a shared machine.

    .venv/bin/python drake_polish/bench/dmp.py --out runs/bench_dmp.json

movement_primitives is the optional `bench` extra (pip install movement_primitives
pytransform3d scipy); it is used with its defaults (RK4 / cython steps, int_dt = 1 ms).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time

import numpy as np

from drake_polish.dmp import CartesianDmp
from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.examples import rest_to_rest_demo
from drake_polish.fileio import write_json

DT = 0.02
FINE_DT = 0.002  # accuracy also at a step 10x finer than the demonstration's sampling
N_BASIS = 50


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def accuracy(t, p, q, tr, pr, qr, tau):
    """RMS position (m) and angle (deg) over the demonstration; max goal errors for t >= tau."""
    k = min(len(t), len(tr))
    assert np.allclose(tr[:k], t[:k])
    ep = np.linalg.norm(pr[:k] - p[:k], axis=1)
    ea = np.rad2deg(quat.angle_between(qr[:k], q[:k]))
    late = tr >= tau - 1e-9
    return {
        "position_rms_m": float(np.sqrt(np.mean(ep**2))),
        "position_max_m": float(ep.max()),
        "angle_rms_deg": float(np.sqrt(np.mean(ea**2))),
        "angle_max_deg": float(ea.max()),
        "goal_position_max_m_tau_to_2tau": float(np.linalg.norm(pr[late] - p[-1], axis=1).max()),
        "goal_angle_max_deg_tau_to_2tau": float(np.rad2deg(quat.angle_between(qr[late], q[-1])).max()),
    }


def bench_ours(t, p, q, repeat):
    tau = t[-1] - t[0]
    fit_s, dmp = timed(lambda: CartesianDmp.fit(t, p, q, n_basis=N_BASIS), repeat)
    roll_s, (tr, pr, qr) = timed(lambda: dmp.rollout(dt=DT), repeat)
    zero = np.zeros(3)

    def steps():
        dmp.reset()
        for _ in range(500):
            dmp.step(DT, zero)

    step_s, _ = timed(steps, repeat)
    long = dmp.rollout(dt=DT, duration=2 * tau)
    fine = dmp.rollout(dt=FINE_DT, duration=2 * tau)
    every = int(round(DT / FINE_DT))
    return {
        "fit_s": fit_s,
        "rollout_500_s": roll_s,
        "step_s": step_s / 500,
        "accuracy": accuracy(t, p, q, long.t, long.p, long.q, tau),
        "accuracy_at_fine_dt": accuracy(t, p, q, fine.t[::every], fine.p[::every], fine.q[::every], tau),
        "settings": {
            "n_basis": N_BASIS,
            "alpha_p": dmp.alpha_p,
            "alpha_e": dmp.alpha_e,
            "alpha_s": dmp.alpha_s,
            "integrator": "central differences at dt (no sub-steps)",
        },
    }


def bench_movement_primitives(t, p, q, repeat):
    from movement_primitives.dmp import CartesianDMP

    tau = float(t[-1] - t[0])
    Y = np.hstack([p, q])

    def fit():
        d = CartesianDMP(execution_time=tau, dt=DT, n_weights_per_dim=N_BASIS)
        d.imitate(t, Y)
        return d

    fit_s, dmp = timed(fit, repeat)
    dmp.configure(start_y=Y[0], goal_y=Y[-1])
    roll_s, (tr, Yr) = timed(lambda: dmp.open_loop(), repeat)

    def steps():
        dmp.reset()
        y, yd = Y[0].copy(), np.zeros(6)
        for _ in range(500):
            y, yd = dmp.step(y, yd)

    step_s, _ = timed(steps, repeat)
    # Up to 2 tau for the goal check: run_t extends the open loop past the execution time.
    tl, Yl = dmp.open_loop(run_t=2 * tau)
    fine = CartesianDMP(execution_time=tau, dt=FINE_DT, n_weights_per_dim=N_BASIS)
    fine.imitate(t, Y)
    fine.configure(start_y=Y[0], goal_y=Y[-1])
    tf, Yf = fine.open_loop(run_t=2 * tau)
    every = int(round(DT / FINE_DT))
    import movement_primitives

    return {
        "fit_s": fit_s,
        "rollout_500_s": roll_s,
        "step_s": step_s / 500,
        "accuracy": accuracy(t, p, q, np.asarray(tl), Yl[:, :3], Yl[:, 3:], tau),
        "accuracy_at_fine_dt": accuracy(t, p, q, np.asarray(tf)[::every], Yf[::every, :3], Yf[::every, 3:], tau),
        "settings": {
            "version": getattr(movement_primitives, "__version__", "?"),
            "n_weights_per_dim": N_BASIS,
            "int_dt": dmp.int_dt,
            "alpha_y": 25.0,
            "beta_y": 6.25,
            "step_function": "rk4-cython / quaternion cython (defaults)",
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/bench_dmp.json")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    t, p, q = rest_to_rest_demo(10.0, 50.0)
    ours = bench_ours(t, p, q, args.repeat)
    try:
        theirs = bench_movement_primitives(t, p, q, args.repeat)
    except ImportError as err:
        print(
            f"movement_primitives not installed ({err}): pip install movement_primitives pytransform3d scipy",
            file=sys.stderr,
        )
        theirs = None
    result = {
        "demonstration": {"duration_s": 10.0, "rate_hz": 50.0, "samples": len(t)},
        "drake_polish": ours,
        "movement_primitives": theirs,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor(),
            "note": "wall-clock, shared machine",
        },
    }
    rows = [
        ("fit", "fit_s", 1e3, "ms"),
        ("rollout (500 steps)", "rollout_500_s", 1e3, "ms"),
        ("step", "step_s", 1e6, "us"),
    ]
    print(f"{'':22s} {'drake_polish':>14s} {'movement_prim.':>14s} {'ratio mp/ours':>14s}")
    ratios = {}
    for name, key, scale, unit in rows:
        a = ours[key]
        b = theirs[key] if theirs else float("nan")
        ratios[key] = b / a
        print(f"{name + ' [' + unit + ']':22s} {a * scale:14.3f} {b * scale:14.3f} {b / a:14.1f}")
    for key, scale, unit in (
        ("position_rms_m", 1e3, "mm"),
        ("angle_rms_deg", 1.0, "deg"),
        ("goal_position_max_m_tau_to_2tau", 1e3, "mm"),
        ("goal_angle_max_deg_tau_to_2tau", 1.0, "deg"),
    ):
        a = ours["accuracy"][key]
        b = theirs["accuracy"][key] if theirs else float("nan")
        ratios[key] = b / a
        print(f"{key + ' [' + unit + ']':22s} {a * scale:14.3g} {b * scale:14.3g} {b / a:14.1f}")
    for key, scale, unit in (("position_rms_m", 1e3, "mm"), ("angle_rms_deg", 1.0, "deg")):
        a = ours["accuracy_at_fine_dt"][key]
        b = theirs["accuracy_at_fine_dt"][key] if theirs else float("nan")
        ratios["fine_dt_" + key] = b / a
        print(f"{key + ' dt=2ms [' + unit + ']':22s} {a * scale:14.3g} {b * scale:14.3g} {b / a:14.1f}")
    result["ratios_movement_primitives_over_ours"] = ratios
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
