"""Issue 19's must-show measurements of the contact realism options (press --hold traces on
models/scenarios/realistic.yaml, one effect at a time), against what the configured values
predict:

    .venv/bin/python experiments/contact_realism.py step   --hold 60 --out runs/realism_step.json
    .venv/bin/python experiments/contact_realism.py runout --hold 3  --out runs/realism_runout.json
    .venv/bin/python experiments/contact_realism.py noise  --hold 20 --out runs/realism_noise.json
    .venv/bin/python experiments/contact_realism.py loop   --hold 5  --out runs/realism_loop.json
    .venv/bin/python experiments/contact_realism.py start  --dataset runs/realistic_full/dataset1

step: the felt alone (runout off); F(0+) / F(long), the two time constants of a
two-exponential fit of the plant-rate normal force, against the configured ratio and
retardation times and against a 1-D integration of the same stages with the contact law
F = K delta^1.5. runout: the runout alone (felt off); the plant-rate spectrum's peak and
amplitude against the linearised prediction (contact tangent stiffness and Hunt-Crossley
damping in series with the mount), and the 50 Hz samples' peak with the sensor filter on and
off. noise: felt and runout off; the F/T samples' standard deviation per channel in the sensor's
frame against noise_std (with and without quantisation), at 1 ms and 2 ms plant steps. loop: the skill loop on
the realistic station (the demonstrator's path as a kinematic skill, no feedback, handed over
from its approach, noise and quantisation off): the sensor's signal at every plant step
against the configured Butterworth of the weld's wrench computed offline (what the sensor's
filter must give), and the CPU real-time factor of `hold`-second passes on the realistic and
the ideal station, interleaved in one run (no Python per plant step but WeldReaction's).
start (issue 26): a collected dataset's episodes (handed over from their approach): the first
second's largest |dF_z| against the rest's, its time and dF_z at t = 0; a jump of the
runout's set point at the hand-over would put the first second's peak at the start.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from drake_polish.scenario import load_scenario
from drake_polish.sim.felt_mount import mount_parameters
from drake_polish.sim.press import CALIBRATED_DEPTH, press_trace
from drake_polish.sim.station import with_overrides

REALISTIC = "drake_polish/models/scenarios/realistic.yaml"


def one_d_step(m, T: float, h: float = 1e-3):
    """The stages' creep under the contact law F = K delta^1.5 (K from the long-term point),
    RK4: (t, F)."""
    d0, F = m.calibration_depth, m.calibration_force
    dc = d0 * m.modulus_ratio ** (-2.0 / 3.0)
    K = F / dc**1.5
    k, c = np.array(m.stiffness), np.array(m.damping)

    def f(x):
        return (K * max(d0 - x.sum(), 0.0) ** 1.5 - k * x) / c

    n = int(round(T / h))
    x, out = np.zeros(k.size), np.empty(n + 1)
    for i in range(n + 1):
        out[i] = K * max(d0 - x.sum(), 0.0) ** 1.5
        a = f(x)
        b = f(x + 0.5 * h * a)
        cc = f(x + 0.5 * h * b)
        d = f(x + h * cc)
        x = x + h / 6.0 * (a + 2 * b + 2 * cc + d)
    return np.arange(n + 1) * h, out


def fit_two_exponentials(t, y):
    """F_inf + A1 exp(-t/tau1) + A2 exp(-t/tau2), least squares on a log grid of the taus."""
    best = None
    for t1 in np.geomspace(0.02, 1.5, 160):
        for t2 in np.geomspace(1.5, 100.0, 160):
            A = np.vstack([np.ones_like(t), np.exp(-t / t1), np.exp(-t / t2)]).T
            co = np.linalg.lstsq(A, y, rcond=None)[0]
            e = float(np.sum((A @ co - y) ** 2))
            if best is None or e < best[0]:
                best = (e, t1, t2, co)
    return {
        "tau1_s": best[1],
        "tau2_s": best[2],
        "F_inf_n": float(best[3][0]),
        "A1_n": float(best[3][1]),
        "A2_n": float(best[3][2]),
    }


def step(hold: float) -> dict:
    s = with_overrides(load_scenario(REALISTIC), runout={"enabled": False})
    m = mount_parameters(s)
    tr = press_trace(s, CALIBRATED_DEPTH, hold)
    t, F = tr["t"], tr["Fn"]
    tp, Fp = one_d_step(m, hold)
    sel = t > 0.005
    fit = fit_two_exponentials(t[sel], F[sel])
    fit_p = fit_two_exponentials(tp[tp > 0.005], Fp[tp > 0.005])
    F0 = float(F[t < 0.006].max())
    F_long = float(F[t > t[-1] - 1.0].mean())
    diff = F - np.interp(t, tp, Fp)
    return {
        "stiffness_n_per_m": m.stiffness,
        "damping_n_s_per_m": m.damping,
        "configured": {
            "modulus_ratio": m.modulus_ratio,
            "tau_s": m.time_constants,
            "F_long_n": m.calibration_force,
            "F0_n": m.modulus_ratio * m.calibration_force,
        },
        "one_d_prediction_fit": fit_p,
        "measured": {"F0_n": F0, "F_end_n": F_long, "fit": fit, "F0_over_F_inf": F0 / fit["F_inf_n"]},
        "errors_pct": {
            "ratio": 100 * (F0 / fit["F_inf_n"] / m.modulus_ratio - 1),
            "tau1": 100 * (fit["tau1_s"] / m.time_constants[0] - 1),
            "tau2": 100 * (fit["tau2_s"] / m.time_constants[1] - 1),
            "tau1_vs_1d": 100 * (fit["tau1_s"] / fit_p["tau1_s"] - 1),
            "tau2_vs_1d": 100 * (fit["tau2_s"] / fit_p["tau2_s"] - 1),
            "F_end_vs_21.86": 100 * (F_long / 21.86 - 1),
            "F_inf_vs_21.86": 100 * (fit["F_inf_n"] / 21.86 - 1),
        },
        "max_abs_diff_to_1d_n": float(np.abs(diff[t > 0.01]).max()),
        "hold_s": hold,
        "real_time_factor": tr["real_time_factor"],
    }


def _peak(t, x, dt, window):
    x = x - x.mean()
    w = np.hanning(x.size) if window else np.ones(x.size)
    A = 2 * np.abs(np.fft.rfft(x * w)) / w.sum()
    f = np.fft.rfftfreq(x.size, dt)
    i = int(np.argmax(A[1:])) + 1
    return float(f[i]), float(A[i])


def runout(hold: float) -> dict:
    base = with_overrides(load_scenario(REALISTIC), felt={"enabled": False})
    m = mount_parameters(base)
    w = 2 * math.pi * m.spindle_hz
    Zc = m.contact_stiffness + 1j * w * base.wheel.hunt_crossley_dissipation * m.calibration_force
    compliance = 1 / Zc + sum(1 / (k + 1j * w * c) for k, c in zip(m.stiffness, m.damping))
    predicted = m.runout / abs(compliance)
    out = {
        "eccentricity_m": m.runout,
        "spindle_hz": m.spindle_hz,
        "predicted_amplitude_n": predicted,
        "predicted_elastic_only_n": m.runout / abs(1 / m.contact_stiffness + compliance - 1 / Zc),
    }
    for name, sensor in (("filter_on", {}), ("filter_off", {"filter_order": 0})):
        s = with_overrides(base, sensor=sensor) if sensor else base
        tr = press_trace(s, CALIBRATED_DEPTH, hold)
        t, F = tr["t"], tr["Fn"]
        n_periods = int((hold - 0.5) * m.spindle_hz)  # a whole number of periods, no window
        span = n_periods / m.spindle_hz
        sel = t > t[-1] - span + 1e-9
        f_peak, amp = _peak(t[sel], F[sel], t[1] - t[0], window=False)
        ts, Fs = tr["t_samples"], tr["Fn_samples"]
        sel_s = ts > ts[-1] - span + 1e-9
        fs_peak, amps = _peak(ts[sel_s], Fs[sel_s], ts[1] - ts[0], window=True)
        out[name] = {
            "plant_rate_peak_hz": f_peak,
            "plant_rate_amplitude_n": amp,
            "amplitude_error_pct": 100 * (amp / predicted - 1),
            "samples_peak_hz": fs_peak,
            "samples_peak_amplitude_n": amps,
            "real_time_factor": tr["real_time_factor"],
        }
    return out


def noise(hold: float) -> dict:
    """The F/T samples' std per channel in the sensor frame (F_So_S) on a static press, felt
    and runout off, at 1 ms and 2 ms plant steps, against noise_std (with quantisation:
    sqrt(noise_std^2 + resolution^2 / 12))."""
    sensor = load_scenario(REALISTIC).sensor
    sigma, res = np.asarray(sensor.noise_std), np.asarray(sensor.resolution)
    out = {"noise_std": sigma.tolist(), "expected_std_with_quantisation": np.sqrt(sigma**2 + res**2 / 12).tolist()}
    for dt in (0.001, 0.002):
        stepped = load_scenario(REALISTIC, data=f"plant_config: {{time_step: {dt}}}")
        stepped = with_overrides(stepped, felt={"enabled": False}, runout={"enabled": False})
        for name, sensor in (("no_quantisation", {"resolution": [0.0] * 6}), ("quantised", {})):
            s = with_overrides(stepped, sensor=sensor)
            tr = press_trace(s, CALIBRATED_DEPTH, hold)
            keep = tr["t_samples"] > 1.0  # the hold's first second settles
            std = tr["S_samples"][:, keep].std(axis=1)
            ref = sigma if name == "no_quantisation" else np.sqrt(sigma**2 + res**2 / 12)
            out[f"dt_{dt * 1e3:g}ms_{name}"] = {
                "samples": int(keep.sum()),
                "std_F_So_S": std.tolist(),
                "error_pct": (100 * (std / ref - 1)).tolist(),
                "std_F_Tc_B": tr["W_samples"][:, keep].std(axis=1).tolist(),
                "noiseless_plant_rate_Fn_std": float(tr["Fn"][tr["t"] > 1.0].std()),
            }
    return out


def loop(hold: float) -> dict:
    from drake_polish.scenario import NOMINAL_SCENARIO
    from drake_polish.sim.closed_loop import drawing_skill, simulate_pass, start_pass
    from drake_polish.sim.systems.ft_filter import lowpass

    quiet = "sensor: {noise_std: [0, 0, 0, 0, 0, 0], resolution: [0, 0, 0, 0, 0, 0]}"
    s = load_scenario(REALISTIC, data=quiet)
    sim, h, _ = start_pass(s, drawing_skill(s))
    ctx = sim.get_mutable_context()
    ft, dt = h.physics.ft_sensor, s.plant_config.time_step
    true, signal = [], []
    for k in range(1, int(round(2.0 / dt)) + 1):
        sim.AdvanceTo(k * dt)
        c = ft.GetMyContextFromRoot(ctx)
        true.append(ft.true_wrench(c))
        signal.append(ft.signal(c))
    true, signal = np.array(true), np.array(signal)
    ref = lowpass(true, s.sensor.filter_order, s.sensor.filter_cutoff_hz, dt)
    keep = slice(true.shape[0] // 2, None)  # the second second
    out = {
        "channels": ["fx", "fy", "fz", "tx", "ty", "tz"],
        "weld_wrench_std": true[keep].std(axis=0).tolist(),
        "filtered_reference_std": ref[keep].std(axis=0).tolist(),
        "signal_minus_reference_rms": np.sqrt(np.mean((signal[keep] - ref[keep]) ** 2, axis=0)).tolist(),
    }
    rtf = {"ideal": [], "realistic": []}
    for _ in range(2):
        for name, path in (("ideal", NOMINAL_SCENARIO), ("realistic", REALISTIC)):
            sc = load_scenario(path)
            _, m, _ = simulate_pass(sc, drawing_skill(sc), None, duration=hold, progress=False)
            rtf[name].append(m["cpu_real_time_factor"])
    out["cpu_real_time_factor"] = rtf
    out["realistic_over_ideal"] = float(np.mean(rtf["realistic"]) / np.mean(rtf["ideal"]))
    return out


def start(dataset: str) -> dict:
    """Per episode of `dataset` (a directory of training episodes): the first second's
    largest |dF_z| and its time, the rest's, dF_z at t = 0; and how many keep the first
    second's at most the rest's."""
    from drake_polish.data import datasets as ds

    rows = []
    for path in ds.episode_paths(dataset):
        ep = ds.load_episode(path)
        first, dz = ep.t < 1.0, np.abs(ep.dF[:, 2])
        i = int(np.argmax(dz[first]))
        rows.append(
            {
                "episode": path.stem,
                "first_second_max_n": float(dz[first][i]),
                "first_second_max_at_s": float(ep.t[first][i]),
                "rest_max_n": float(dz[~first].max()),
                "dF_z_at_start_n": float(ep.dF[0, 2]),
            }
        )
    above = [r for r in rows if r["first_second_max_n"] > r["rest_max_n"]]
    return {
        "episodes": len(rows),
        "first_second_at_most_the_rest": len(rows) - len(above),
        "above": above,
        "per_episode": rows,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["step", "runout", "noise", "loop", "start"])
    p.add_argument("--hold", type=float, default=None)
    p.add_argument("--dataset", default=None, help="start: a directory of training episodes")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    if a.what == "start":
        if not a.dataset:
            p.error("start needs --dataset DIR")
        result = start(a.dataset)
    else:
        hold = a.hold or {"step": 60.0, "runout": 3.0, "noise": 20.0, "loop": 5.0}[a.what]
        result = {"step": step, "runout": runout, "noise": noise, "loop": loop}[a.what](hold)
    text = json.dumps(result, indent=2, default=float)
    print(text)
    if a.out:
        from drake_polish.fileio import write_text

        write_text(a.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
