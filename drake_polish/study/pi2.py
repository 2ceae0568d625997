"""PI2 trials of one environment's coupling in the Drake loop (feedback/pi2.py holds the
parameterisation and the update): the nominal pass, then per iteration `samples` passes of
sampled weights, the update, and at the end one pass of the final weights. Every pass's
result is a file written atomically, so a stopped run resumes where it stopped:

    OUT/pi2_run.json                      the settings and scenario (a re-run must match)
    OUT/nominal.npz, nominal.json         t, s, n_B, F_n, F_n_expected of the nominal skill
    OUT/iter_JJ/sample_KK.json            theta, cost, force RMSE of one sampled pass
    OUT/final.npz, final.json             t, s, C (the expert's coupling) and the final pass's metrics
    OUT/pi2.json                          the learning curve
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_polish.dmp.basis import PhaseKernels
from drake_polish.errors import InputError
from drake_polish.feedback.ilc import PhaseCoupling
from drake_polish.feedback.pi2 import Pi2Config, cost, coupling_of_weights, draw_samples, pi2_update
from drake_polish.fileio import read_json, to_jsonable, write_json, write_npz
from drake_polish.scenario import scenario_to_yaml
from drake_polish.sim.closed_loop import simulate_polishing

CURVE_KEYS = ("force_rmse_n", "force_rmse_first_half_n")


def _pass(scenario, skill, C, s, duration):
    feedback = None if C is None else PhaseCoupling(s, C)
    log, metrics = simulate_polishing(scenario, skill, feedback=feedback, duration=duration, progress=False)
    return log, {k: metrics.get(k) for k in CURVE_KEYS + ("force_mean_error_n",)}


def run_pi2(scenario, skill, config: Pi2Config, out, duration: float | None = None, log=None) -> dict:
    """The trials into OUT (resumed); returns pi2.json's dict (with the final weights)."""
    config.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    identity = {"config": to_jsonable(config), "scenario": scenario_to_yaml(scenario), "duration": duration}
    path = out / "pi2_run.json"
    if path.is_file() and read_json(path) != to_jsonable(identity):
        raise InputError(path, "this directory holds PI2 trials of other settings; use another --out")
    if not path.is_file():
        write_json(path, identity)

    if not (out / "nominal.json").is_file():
        run_log, metrics = _pass(scenario, skill, None, None, duration)
        keys = {"t": run_log["t"], "s": run_log["phase"][:, 0], "n_B": run_log["n_B"]}
        write_npz(out / "nominal.npz", {**keys, "F_n": run_log["F_n"], "F_n_expected": run_log["F_n_expected"]})
        write_json(out / "nominal.json", metrics)
    with np.load(out / "nominal.npz") as d:
        t, s, n_B = d["t"], d["s"], d["n_B"]
        nominal_cost = cost(d["F_n"], d["F_n_expected"])
    kernels = PhaseKernels.evenly_in_time(int(config.n_basis), skill.dmp.alpha_s)
    M = int(config.n_basis)
    theta, Sigma = np.zeros(M), config.sigma_m**2 * np.eye(M)
    curve = [{"iteration": 0, "cost": nominal_cost, **read_json(out / "nominal.json")}]

    def coupling(th):
        return coupling_of_weights(skill.dmp, kernels, t, s, th, n_B, config.ramp_s)

    for j in range(int(config.iterations)):
        samples = draw_samples(theta, Sigma, config, j)
        results = []
        for k, th in enumerate(samples):
            f = out / f"iter_{j:02d}" / f"sample_{k:02d}.json"
            if not f.is_file():
                run_log, metrics = _pass(scenario, skill, coupling(th), s, duration)
                write_json(f, {"theta": th, "cost": cost(run_log["F_n"], run_log["F_n_expected"]), **metrics})
            results.append(read_json(f))
        costs = np.array([r["cost"] for r in results])
        theta, Sigma, w = pi2_update(theta, Sigma, samples, costs, config)
        best = int(np.argmin(costs))
        curve.append(
            {
                "iteration": j + 1,
                "cost_mean": float(costs.mean()),
                "cost_best": float(costs[best]),
                "force_rmse_best_n": results[best]["force_rmse_n"],
                "weights_max": float(w.max()),
                "sigma_mean_m": float(np.sqrt(np.diag(Sigma)).mean()),
            }
        )
        if log is not None:
            log(f"[pi2] iteration {j + 1}: best sample's force RMSE {results[best]['force_rmse_n']:.3f} N")
    C = coupling(theta)
    if not (out / "final.json").is_file():
        run_log, metrics = _pass(scenario, skill, C, s, duration)
        write_npz(out / "final.npz", {"t": t, "s": s, "C": C})
        write_json(out / "final.json", {"cost": cost(run_log["F_n"], run_log["F_n_expected"]), **metrics})
    result = {**identity, "curve": curve, "final": read_json(out / "final.json"), "theta": theta}
    write_json(out / "pi2.json", result)
    return result
