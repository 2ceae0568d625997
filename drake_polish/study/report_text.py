"""The report's prose: report.md from the report's dict (render_markdown), and the "what
differs from the paper" statements (differences), each generated from the numbers;
study/report.py builds the dict."""

from __future__ import annotations

import math

from drake_polish.feedback.gain_search import LAWS
from drake_polish.study.layout import CONTROLLERS, DATASETS
from drake_polish.study.report_data import (
    ALIGN_SHIFT_M,
    ARCH_LABELS,
    DATASET_LABELS,
    DIAGNOSTICS,
    NOT_SIMULATED,
    PAPER,
    controller_label,
    perturbation_text,
)


def _pct_lower(ratio):
    return None if ratio is None else 100.0 * (1.0 - ratio)


def differences(r: dict) -> list[str]:
    """What differs from the paper and why, one statement per finding, from the numbers."""
    out = []
    te, paper_te = r["training_error"], PAPER["training_error"]
    cfg = r.get("config") or {}
    for d in DATASETS:
        pm, pd = te[d]["pmnn"], te[d]["pmdrnn"]
        label = DATASET_LABELS[d].split(" (")[0]
        diverged = (r.get("training_diverged") or {}).get(d, {})
        if diverged:
            out.append(
                f"Training on {label}: "
                + "; ".join(f"{ARCH_LABELS[a]}'s {v['error']}" for a, v in diverged.items())
                + ", at the paper's settings; so the paper's training comparison cannot be checked on it."
            )
            continue
        if pm is None or pd is None:
            out.append(
                f"Training on {label}: not measured (missing history files), so the paper's "
                f"training comparison cannot be checked here."
            )
            continue
        ratio = pd / pm if pm else float("nan")
        paper_ratio = paper_te[d]["pmdrnn"] / paper_te[d]["pmnn"]
        if pd < pm:
            out.append(
                f"Training on {label}: PMDRNN's final training error is below PMNN's, as in the paper "
                f"({pd:.4g} vs {pm:.4g}, {100 * (1 - ratio):.0f} % lower; paper {100 * (1 - paper_ratio):.0f} % "
                f"lower). "
                + (
                    "The difference is marginal (under 10 %), far from the paper's."
                    if ratio > 0.9
                    else "The reduction is smaller than the paper's."
                    if ratio > paper_ratio
                    else "The reduction is at least the paper's."
                )
            )
        else:
            out.append(
                f"Training on {label}: PMDRNN is NOT better than PMNN here: final training error "
                f"{pd:.4g} vs {pm:.4g} (ratio {ratio:.2f}; the paper reports {paper_ratio:.2f}). "
                f"The paper's claim is not reproduced on this data."
            )
    details = r.get("training_details", {})
    for d in DATASETS:
        pm, pd = details.get(d, {}).get("pmnn", {}), details.get(d, {}).get("pmdrnn", {})
        a, b = pd.get("train_free_running"), pm.get("train_free_running")
        va, vb = pd.get("validation"), pm.get("validation")
        if a is not None and b is not None:
            out.append(
                f"Free-running on {d} (as deployed): PMDRNN {a:.4g} vs PMNN {b:.4g} on the training "
                f"trajectories"
                + (f", {va:.4g} vs {vb:.4g} on validation" if va is not None and vb is not None else "")
                + (
                    ": PMDRNN stays better when it feeds back its own outputs."
                    if a < b and (va is None or vb is None or va < vb)
                    else ": PMDRNN is NOT better once it feeds back its own outputs (teacher forcing "
                    "hides the error its recurrence accumulates)."
                    if a >= b
                    else ": better on training trajectories but NOT on validation (overfitting the few episodes)."
                )
            )
    for d in DATASETS:
        out.extend(_generalisation(d, details.get(d, {})))
    for d, row in (r.get("datasets") or {}).items():
        share = row.get("target_coupling_first_second_share") or []
        spiky = [axis for axis, v in zip("xyz", share) if v is not None and math.isfinite(v) and v > 0.5]
        if spiky:
            out.append(
                f"Data ({d}): most of the target coupling's energy in {', '.join(spiky)} lies in the first "
                "second of the pass ("
                + ", ".join(f"{axis} {100 * v:.0f} %" for axis, v in zip("xyz", share) if axis in spiky)
                + "): a start transient, not the correction of the perturbation. The target formula "
                "assumes the corrected and nominal runs start at rest, and a few micrometres of "
                "difference in the first step, times tau^2/dt^2, give a spike that dominates the "
                "sum-of-squares loss and the normalising scale. A smoothing filter fitted over the "
                "first window keeps it; computing the target without the rest-start assumption, or "
                "leaving the first samples out of the loss and the scale, is the fix to try."
            )
        # Noise is judged away from the ends of the pass, where a start transient cannot pose as noise.
        rough = row.get("target_coupling_inner_roughness") or row.get("target_coupling_roughness") or []
        noisy = [axis for axis, v in zip("xyz", rough) if v is not None and math.isfinite(v) and v > 0.5]
        if noisy:
            out.append(
                f"Data ({d}): the target coupling's {', '.join(noisy)} channel(s) are noise-like (roughness "
                + ", ".join(f"{axis} {v:.2f}" for axis, v in zip("xyz", rough) if axis in noisy)
                + "; white noise is about 1.4): no feedback model can predict them from dF, and the error "
                f"measure weights each channel equally, so they put a floor of about {len(noisy)}/3 under "
                "the normalised training and validation errors (and a model fitting them injects noise "
                "into the closed loop). Its RMS away from the ends is "
                + ", ".join(
                    f"{axis} {v:.2f}"
                    for axis, v in zip("xyz", row.get("target_coupling_inner_rms") or [])
                    if axis in noisy
                )
                + ": with a per-channel scale (training's target_scale 'channel') such a channel's noise "
                "would weigh like the other channels' signal; the default common scale (the paper's plain "
                "sum of squares) weighs it by its size. The paper's targets (real demonstrations) are not "
                "published, so whether its data had this is unknown."
            )
        fit = row.get("normal_coupling_fit") or {}
        if fit.get("static") and fit.get("lead"):
            st, ld = fit["static"], fit["lead"]
            out.append(
                f"Data ({d}): the normal target coupling follows the force error with a lead: C_z = "
                f"{st['kp']:.3g} dF_z explains {100 * st['r2']:.0f} % of its variance, C_z = {ld['kp']:.3g} dF_z "
                f"+ {ld['kd']:.3g} s x d(dF_z)/dt {100 * ld['r2']:.0f} % (least squares over the perturbed "
                "episodes, ends left out). The DMP's transformation system lags a coupling by about a "
                "second at tau = 25 s, so the correction must lead the error: this is the temporal "
                "structure a recurrent model can represent and a feed-forward map of dF cannot "
                "(experiments/coupling_dynamics.py runs both hand-fitted maps in closed loop)."
            )
    epochs = sorted({a.get("epochs") for d in details.values() for a in d.values() if a.get("epochs")})
    if epochs and max(epochs) < PAPER["epochs"]:
        out.append(
            f"Training length: {', '.join(map(str, epochs))} epochs instead of the paper's "
            f"{PAPER['epochs']} (a reduced run); errors may not have converged."
        )
    losses = sorted({a.get("loss") for d in details.values() for a in d.values() if a.get("loss")})
    out.append(
        "Absolute training errors are not comparable with the paper's: the paper's error is a sum of "
        "squares over its own (unpublished) real-robot data and scaling; ours is "
        + (f"'{losses[0]}'" if len(losses) == 1 else "the trainer's loss")
        + " over simulated episodes. Compare the PMDRNN/PMNN ratios."
    )

    rm, rf = r["force_rmse_n"], r["force_rmse_first_half_n"]
    if rm.get("pmnn") is not None and rm.get("pmdrnn") is not None:
        n_env = len(r["held_out_environments"])
        order = sorted((c for c in r.get("controllers", CONTROLLERS) if rm.get(c) is not None), key=lambda c: rm[c])
        out.append(
            "Closed loop, mean force RMSE over "
            f"{n_env} held-out environment(s), best first: " + ", ".join(f"{c} {rm[c]:.2f} N" for c in order) + "."
        )
        if rm["pmdrnn"] < rm["pmnn"]:
            out.append(
                f"PMDRNN-DMP tracks the force better than PMNN-DMP, as in the paper: {rm['pmdrnn']:.2f} vs "
                f"{rm['pmnn']:.2f} N ({_pct_lower(rm['pmdrnn'] / rm['pmnn']):.0f} % lower; paper 19.7 %); "
                f"PMDRNN won in {r['checks']['pmdrnn_beats_pmnn_environments']} environments."
            )
        else:
            out.append(
                f"PMDRNN-DMP does NOT track the force better than PMNN-DMP here: {rm['pmdrnn']:.2f} vs "
                f"{rm['pmnn']:.2f} N (paper: 1.47 vs 1.83 N); PMDRNN won in "
                f"{r['checks']['pmdrnn_beats_pmnn_environments']} environments."
            )
        if rf.get("pmdrnn") is not None and rf.get("pmnn") is not None:
            whole_gain = _pct_lower(rm["pmdrnn"] / rm["pmnn"])
            first_gain = _pct_lower(rf["pmdrnn"] / rf["pmnn"])
            out.append(
                f"First half of the pass: PMDRNN {rf['pmdrnn']:.2f} N vs PMNN {rf['pmnn']:.2f} N "
                f"({first_gain:.0f} % lower vs {whole_gain:.0f} % over the whole pass; the paper found "
                f"the advantage larger in the first half, 29.4 % vs 19.7 %): "
                + ("the same pattern." if first_gain > whole_gain and first_gain > 0 else "not the same pattern.")
            )
        if rm.get("none") is not None:
            if rm["pmnn"] < rm["none"] and rm["pmdrnn"] < rm["none"]:
                out.append(
                    f"Both learned feedback models improve on the nominal skill without feedback ({rm['none']:.2f} N)."
                )
            else:
                worse = [c for c in ("pmnn", "pmdrnn") if rm[c] >= rm["none"]]
                out.append(
                    f"{' and '.join(ARCH_LABELS[c] for c in worse)} {'do' if len(worse) > 1 else 'does'} NOT improve on the nominal skill "
                    f"without feedback ({rm['none']:.2f} N): the learned coupling does not correct the "
                    f"perturbation in closed loop."
                )
        if rm.get("linear") is not None:
            out.append(
                f"Linear feedback (not in the paper's comparison): {rm['linear']:.2f} N"
                + (", better than both networks." if rm["linear"] < min(rm["pmnn"], rm["pmdrnn"]) else ".")
            )
        if rm.get("force_pi") is not None:
            best = min(rm["pmnn"], rm["pmdrnn"])
            out.append(
                f"Direct force PI (the demonstrator's controller, not in the paper): {rm['force_pi']:.2f} N, "
                + (
                    "better than the learned feedback: in this simulation a force controller tracks the "
                    "desired force more closely than a learned DMP coupling."
                    if rm["force_pi"] < best
                    else "worse than the best learned feedback model."
                )
            )
        out.append(
            "Why a better fit need not track better: every model learns from open-loop pairs (the nominal "
            "run's dF, the demonstrator's C), while deployed its own coupling shrinks the dF it reads. "
            "Through the DMP's transformation system (C = alpha beta dy + alpha tau dy' + tau^2 dy'') a "
            "map exact on those pairs closes a loop of gain about 1 at low frequency, so it can at most "
            "halve the error; none of them has the integral action of the force PI. Training on "
            "closed-loop-consistent pairs (r dF, C) (TrainingConfig.experimental.closed_loop_residual r < 1, not the "
            "paper's) moves that fixed point to C*/(1 + r); fine-tuning in a linear surrogate of the "
            "loop (TrainingConfig.experimental.surrogate, BPTT of the normal force error the model leaves, not the "
            "paper's either) trains on the closed-loop objective itself; ablations with them are "
            "listed under Training variants when they were run."
        )
        out += _variant_comparison(r.get("ablations") or {})
        pm_abs = PAPER["force_rmse_n"]
        out.append(
            f"Absolute RMSEs differ from the paper's ({pm_abs['pmnn']} / {pm_abs['pmdrnn']} N) because the "
            f"environment is a simulated hydroelastic felt wheel with sampled workpiece perturbations, "
            f"not the paper's real UR16e and workpiece; the desired force profile is this run's "
            f"demonstration's F_expected."
        )
    else:
        out.append("Closed loop: PMNN/PMDRNN force RMSE not measured (missing logs).")
    q = cfg.get("quick")
    if q:
        out.append(
            "This is a --quick run: fewer episodes and epochs than the full reproduction; numbers are indicative only."
        )
    return out


def _variant_comparison(ablations: dict) -> list[str]:
    """Which training variants (analysis/ablation.py) have PMDRNN-DMP tracking better than
    PMNN-DMP, on average and seed by seed: the paper's closed-loop claim, variant by variant."""
    better, worse = [], []
    for name, a in ablations.items():
        s = a.get("summary") or {}
        pd, pm = s.get("pmdrnn") or {}, s.get("pmnn") or {}
        if not (pd.get("force_rmse_n") and pm.get("force_rmse_n")):
            continue
        seeds = sorted(set(pd.get("seeds", {})) & set(pm.get("seeds", {})))
        wins = sum(pd["seeds"][k]["force_rmse_n"] < pm["seeds"][k]["force_rmse_n"] for k in seeds)
        text = (
            f"{name} ({pd['force_rmse_n']['mean']:.2f} vs {pm['force_rmse_n']['mean']:.2f} N, "
            f"better on {wins} of {len(seeds)} seeds)"
        )
        (better if pd["force_rmse_n"]["mean"] < pm["force_rmse_n"]["mean"] else worse).append(text)
    if not (better or worse):
        return []
    return [
        f"Training variants (mean over training seeds): PMDRNN-DMP tracks better than PMNN-DMP in "
        f"{'; '.join(better) or 'none'}; not in {'; '.join(worse) or 'none'}."
    ]


def _generalisation(dataset: str, archs: dict) -> list[str]:
    """How far the networks' fit carries to trajectories they were not trained on."""
    nets = {a: archs[a] for a in ("pmnn", "pmdrnn") if archs.get(a, {}).get("validation") is not None}
    if not nets:
        return []
    parts = [
        f"{ARCH_LABELS[a]} {x['validation']:.3g} (training {x['train']:.3g}"
        + (f", {x['n_parameters']} parameters" if x.get("n_parameters") else "")
        + ")"
        for a, x in nets.items()
    ]
    n = next((x.get("n_train_episodes") for x in nets.values() if x.get("n_train_episodes")), None)
    lin = archs.get("linear", {})
    text = (
        f"Generalisation ({dataset}): free-running validation error "
        + ", ".join(parts)
        + (f" from {n} training episodes" if n else "")
    )
    if lin.get("validation") is not None:
        text += f"; linear feedback {lin['validation']:.3g}" + (
            f" (ridge {lin['ridge']:.0e}, chosen on the validation episodes)" if lin.get("ridge") else ""
        )
    worst = max(x["validation"] for x in nets.values())
    if worst > 1.0:
        text += (
            ". An error above 1 is worse than predicting C = 0: the networks fit their training "
            "environments almost exactly and do not carry that fit to new ones (too few environments "
            "for the parameters); in closed loop they apply a memorised, phase-keyed correction."
        )
    elif lin.get("validation") is not None and lin["validation"] < min(x["validation"] for x in nets.values()):
        text += ": the linear map generalises better than either network on this data."
    else:
        text += "."
    return [text]


def closed_loop_section(r: dict) -> list[str]:
    """Learning in the loop (reproduce --closed-loop): each method's controllers beside the
    paper's models of the same arch, its learning curve, and the ILC ceiling."""
    cl = r.get("closed_loop") or {}
    methods = {m: v for m, v in cl.items() if m != "ilc_ceiling"}
    if not cl:
        return []
    rm, rf = r["force_rmse_n"], r["force_rmse_first_half_n"]
    L = ["## Learning in the loop (closed-loop training)\n"]
    for method, v in methods.items():
        e = v["environments"]
        where = (
            f"{len(e['train'])} training and {len(e['val'])} validation environments of {r.get('closed_loop_dataset')}"
        )
        if v.get("labels"):
            how = (
                f"every iteration rolls the model out in closed loop in the {where}, labels its visited states with "
                f"the expert's coupling ({v['labels']}) and retrains on the aggregate"
            )
        else:
            how = (
                f"PI2 over {LAWS[method]}: every iteration rolls each sample out in the training environments ({where}) and "
                "moves the parameters by their mean squared force error"
            )
        L.append(
            f"{method}: {how}; the iteration kept is the best on the validation environments, chosen before any "
            "held-out pass. Held-out force RMSE [N], whole pass / first half:\n"
        )
        L.append("| arch | paper's training | " + method + " (kept iteration) | rollouts used |")
        L.append("|---|---|---|---|")
        for arch, a in v["archs"].items():
            c = f"{arch}_{method}"
            kept = a["iterations"][a["kept"]]
            L.append(
                f"| {arch} | {_fmt(rm.get(arch), 3)} / {_fmt(rf.get(arch), 3)} | {_fmt(rm.get(c), 3)} / "
                f"{_fmt(rf.get(c), 3)} ({a['kept']}) | {kept['rollouts_used']} |"
            )
        fig = r["figures"].get(f"closed_loop_{method}")
        if fig:
            L.append(f"\n![{method} learning curves]({fig})\n")
    ceiling = cl.get("ilc_ceiling")
    if ceiling:
        m = ceiling["mean"]
        L.append(
            f"ILC ceiling (per environment, not a controller that generalises: the coupling learnt over "
            f"{len(m) - 1} trials in each held-out environment itself): mean force RMSE "
            + " -> ".join(f"{row['force_rmse_n']:.3f}" for row in m)
            + f" N (first half {m[0]['force_rmse_first_half_n']:.3f} -> {m[-1]['force_rmse_first_half_n']:.3f} N).\n"
        )
    return L


def render_markdown(r: dict) -> str:
    """report.md from the report dict."""
    L = []
    cfg = r.get("config") or {}
    L.append("# Reproduction report: PMDRNN vs PMNN force-feedback polishing skills\n")
    L.append(
        f"Run directory `{r['run_dir']}`" + (" (quick run)" if cfg.get("quick") else "") + ". "
        'Paper: Wang et al., "Adaptive Tuning of Robotic Polishing Skills based on Force Feedback '
        'Model" (real UR16e). Here: Drake simulation (UR16e, hydroelastic felt wheel, aluminium plate).\n'
    )
    effects = r.get("station_effects")
    if effects is not None:
        scenario = cfg.get("scenario") or "models/scenarios/nominal.yaml"
        L.append(
            f"Scenario `{scenario}`"
            + (f" with `{'`, `'.join(cfg['scenario_overrides'])}`" if cfg.get("scenario_overrides") else "")
            + ": "
            + (
                "; ".join(effects) + f". Not simulated: {NOT_SIMULATED}."
                if effects
                else "the ideal station (quasi-static felt, round wheel, ideal F/T sensor, no latency)."
            )
            + "\n"
        )

    data = r.get("datasets") or {}
    if data:
        L.append("## Data\n")
        L.append(
            "Training episodes per dataset (each: the nominal skill without feedback and the force-tracking "
            "demonstrator in one perturbed environment; the target coupling is the demonstrator's "
            "correction under the nominal skill). Force RMSEs are means over the perturbed episodes.\n"
        )
        L.append(
            "Target coupling C per channel x, y, z: RMS and roughness (RMS of the sample-to-sample change "
            "over the RMS: about 1.4 for white noise, well below 1 for a signal smooth at 50 Hz).\n"
        )
        L.append(
            "| dataset | episodes | nominal-environment episodes | seeds | nominal skill's force RMSE [N] | demonstrator's force RMSE [N] | C RMS x, y, z | C roughness x, y, z | without first/last second: C RMS, roughness | share of C energy in the first second |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        for d, row in data.items():
            L.append(
                f"| {DATASET_LABELS[d]} | {row['episodes']} | {row['nominal_episodes']} | {_seed_range(row['seeds'])} | "
                f"{_fmt(row['nominal_run_force_rmse_n'], 2)} | {_fmt(row['demonstrator_force_rmse_n'], 2)} | "
                f"{', '.join(_fmt(v, 2) for v in row['target_coupling_rms'])} | "
                f"{', '.join(_fmt(v, 2) for v in row['target_coupling_roughness'])} | "
                f"{', '.join(_fmt(v, 2) for v in row.get('target_coupling_inner_rms', []))}; "
                f"{', '.join(_fmt(v, 2) for v in row.get('target_coupling_inner_roughness', []))} | "
                f"{', '.join(_fmt(100 * v, 0) + ' %' for v in row.get('target_coupling_first_second_share', []))} |"
            )
        L.append("")

    L.append("## Training error (paper Fig. 6)\n")
    L.append(
        'Errors after the last epoch, in the trainer\'s measure (below). "Training" is '
        "teacher-forced (PMDRNN reads the target C_{t-1}, C_{t-2}: the loss curve of Fig. 6, the "
        'paper\'s measure); "free-running" feeds the model its own outputs, as in closed loop. '
        "Validation: whole held-out training trajectories, free-running.\n"
    )
    L.append(
        "| dataset | model | training error | training, free-running | validation, free-running | epochs | paper |"
    )
    L.append("|---|---|---|---|---|---|---|")
    for d in DATASETS:
        for a in ("pmnn", "pmdrnn", "linear"):
            det = r["training_details"].get(d, {}).get(a)
            bad = (r.get("training_diverged") or {}).get(d, {}).get(a)
            if det is None and bad is not None:
                L.append(
                    f"| {DATASET_LABELS[d]} | {ARCH_LABELS[a]} | diverged at epoch {bad['epoch']} | - | - | - | - |"
                )
            if det is None:
                continue
            paper = PAPER["training_error"][d].get(a)
            L.append(
                f"| {DATASET_LABELS[d]} | {ARCH_LABELS[a]} | {_fmt(det['train'], 4)} | "
                f"{_fmt(det['train_free_running'], 4)} | {_fmt(det['validation'], 4)} | {det['epochs']} | "
                f"{_fmt(paper, 3) if paper else '-'} |"
            )
    L.append("")
    L.append("| dataset | PMDRNN / PMNN measured | reduction measured | PMDRNN / PMNN paper | reduction paper |")
    L.append("|---|---|---|---|---|")
    for d in DATASETS:
        m = r["training_error_ratio_pmdrnn_over_pmnn"][d]
        p = r["paper"]["training_error_ratio_pmdrnn_over_pmnn"][d]
        L.append(f"| {d} | {_fmt(m, 3)} | {_fmt(_pct_lower(m), 0)} % | {p:.3f} | {100 * (1 - p):.0f} % |")
    losses = sorted({a.get("loss") for d in r["training_details"].values() for a in d.values() if a.get("loss")})
    if losses:
        L.append(f"\nError definition (from the trainer): {'; '.join(losses)}.")
    L.append("\n![training curves](figures/training_curves.png)\n")

    L.append("## Closed-loop force tracking (paper Fig. 7)\n")
    L.append(
        f"Normal contact force RMSE against the desired force F_expected, mean over the "
        f"{len(r['held_out_environments'])} held-out environment(s); the learned models are the ones "
        f'trained on {r.get("closed_loop_dataset")}. "First half": before the middle of the pass '
        f"(the paper's first 12.5 s of a 25 s pass).\n"
    )
    controllers = r.get("controllers", CONTROLLERS)
    L.append("| controller | RMSE [N] | RMSE first half [N] | paper RMSE [N] | paper first 12.5 s [N] |")
    L.append("|---|---|---|---|---|")
    for c in controllers:
        L.append(
            f"| {controller_label(c)} | {_fmt(r['force_rmse_n'].get(c), 3)} | "
            f"{_fmt(r['force_rmse_first_half_n'].get(c), 3)} | {_fmt(PAPER['force_rmse_n'].get(c), 2)} | "
            f"{_fmt(PAPER['force_rmse_first_half_n'].get(c), 2)} |"
        )
    rr, pr = r["force_rmse_ratio_pmdrnn_over_pmnn"], r["paper"]["force_rmse_ratio_pmdrnn_over_pmnn"]
    L.append("")
    L.append("| PMDRNN / PMNN | measured | reduction measured | paper | reduction paper |")
    L.append("|---|---|---|---|---|")
    for k, name in (("whole", "whole pass"), ("first_half", "first half")):
        L.append(
            f"| {name} | {_fmt(rr[k], 3)} | {_fmt(_pct_lower(rr[k]), 0)} % | {pr[k]:.3f} | {100 * (1 - pr[k]):.1f} % |"
        )
    L.append("\nPer held-out environment, RMSE whole pass / first half [N]:\n")
    L.append("| environment | " + " | ".join(controllers) + " |")
    L.append("|---|" + "---|" * len(controllers))
    for e, rows in r["per_environment"].items():
        cells = [
            f"{_fmt(rows[c]['force_rmse_n'], 2)} / {_fmt(rows[c]['force_rmse_first_half_n'], 2)}" if c in rows else "-"
            for c in controllers
        ]
        L.append(f"| {e} | " + " | ".join(cells) + " |")
    extra = r.get("closed_loop_metrics_mean") or {}
    if extra:
        L.append(
            "\nOther closed-loop numbers (mean over the held-out environments): mean signed force error "
            "(> 0: pressing too hard), largest force error, time out of contact, real-time factor "
            "of the simulation.\n"
        )
        L.append("| controller | mean error [N] | max error [N] | contact lost [s] | real-time factor |")
        L.append("|---|---|---|---|---|")
        for c in controllers:
            m = extra.get(c, {})
            L.append(
                f"| {controller_label(c)} | {_fmt(m.get('force_mean_error_n'), 2)} | "
                f"{_fmt(m.get('force_max_error_n'), 2)} | {_fmt(m.get('contact_lost_s'), 2)} | "
                f"{_fmt(m.get('real_time_factor'), 2)} |"
            )
    L.append("")
    for name, rel in r["figures"].items():
        if name.startswith("force_tracking"):
            L.append(f"![{name}]({rel})\n")
    L += closed_loop_section(r)

    cd = r.get("coupling_dynamics")
    if cd and cd.get("mean_force_rmse_n"):
        fit, mean = cd["fit"], cd["mean_force_rmse_n"]
        L.append("## Does the correction need dynamics? (experiments/coupling_dynamics.py)\n")
        L.append(
            f"Two hand-fitted normal couplings, least squares on {cd.get('dataset')}'s perturbed episodes: "
            f"static C_z = {fit['static']['kp']:.3g} dF_z (r2 {fit['static']['r2']:.2f}) and lead C_z = "
            f"{fit['lead']['kp']:.3g} dF_z + {fit['lead']['kd']:.3g} s d(dF_z)/dt (r2 {fit['lead']['r2']:.2f}), "
            "run in closed loop on the same held-out environments. Mean force RMSE [N]:\n"
        )
        names = [n for n in ("none", "static", "lead", "linear", "pmnn", "pmdrnn", "force_pi") if n in mean]
        L.append("| " + " | ".join(names) + " |")
        L.append("|" + "---|" * len(names))
        L.append("| " + " | ".join(_fmt(mean[n], 2) for n in names) + " |")
        L.append(
            "\nStatic stands for what a memoryless map of dF can do (PMNN's class), lead for what reading "
            "dF's history adds (within PMDRNN's class).\n"
        )

    ablations = r.get("ablations") or {}
    if ablations:
        L.append("## Training variants (analysis/ablation.py)\n")
        L.append(
            "The feedback models retrained with other data, settings or training seeds and run on the same "
            "held-out environments; mean over seeds [min, max]. Each variant's own table: "
            "ablation/NAME/ablation.md.\n"
        )
        L.append(
            "| variant | episodes | epochs | overrides | seeds | model | force RMSE [N] | first half [N] | validation error |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|")

        def spread(x, digits):
            return "-" if not x else f"{x['mean']:.{digits}f} [{x['min']:.{digits}f}, {x['max']:.{digits}f}]"

        for name, a in ablations.items():
            meta = a.get("meta", {})
            for arch, row in (a.get("summary") or {}).items():
                L.append(
                    f"| {name} | {meta.get('episodes', '-')} | {meta.get('epochs', '-')} | `{meta.get('overrides') or '-'}` | "
                    f"{len(row.get('seeds', {}))} | {ARCH_LABELS.get(arch, arch)} | "
                    f"{spread(row.get('force_rmse_n'), 2)} | {spread(row.get('force_rmse_first_half_n'), 2)} | "
                    f"{spread(row.get('val_error'), 3)} |"
                )
        L.append("")

    for name, text in (r.get("diagnostics") or {}).items():
        L.append(f"## {DIAGNOSTICS[name]}\n")
        L.append(text.rstrip() + "\n")

    rm = r.get("removal")
    if rm:
        L.append("## Material removal (Preston, issue 20)\n")
        ref = rm.get("reference")
        L.append(
            "Preston removal dh/dt = k_p p v on the plate, per controller, mean over the held-out "
            "environments: the removed volume, the coefficient of variation of the depth along the "
            "track's centreline (lower is more even), and the depth error against the nominal skill's "
            "removal in the nominal environment "
            + (
                f"(`{ref}`)"
                if ref
                else "(absent: rerun `drake-polish reproduce` on this run: its `nominal` stage makes it)"
            )
            + ", the RMS of the depth difference over its RMS; the same after the environment's rigid "
            f"shift (within +-{ALIGN_SHIFT_M * 1e3:g} mm, the one that best fits the nominal skill's "
            "track there: the plate's offset under the path, the same for every controller); and "
            "after each map's own best shift (which also forgives a controller's lag along the path).\n"
        )
        L.append(
            "| controller | volume [mm^3] | centreline CoV | depth error | after the environment's shift "
            "| after its own best shift |"
        )
        L.append("|---|---|---|---|---|---|")
        for c, row in rm["mean"].items():
            vol = row["volume_m3"]
            L.append(
                f"| {controller_label(c)} | {_fmt(vol * 1e9 if vol is not None else None, 4)} | "
                f"{_fmt(row['centreline_cov'], 3)} | {_fmt(row['depth_error_rel'], 3)} | "
                f"{_fmt(row.get('depth_error_env_shifted_rel'), 3)} | {_fmt(row.get('depth_error_shifted_rel'), 3)} |"
            )
        L.append("")
        for name, rel in r["figures"].items():
            if name.startswith("removal_profiles"):
                L.append(f"![{name}]({rel})\n")

    L.append("## Held-out environments\n")
    L.append(
        "Perturbed environments no training episode used (their seeds are disjoint from every "
        "training episode's seed).\n"
    )
    L.append("| id | seed | perturbation |")
    L.append("|---|---|---|")
    for env in r["held_out_environments"]:
        L.append(f"| {env['id']} | {env.get('seed')} | {perturbation_text(env.get('perturbation', {}))} |")
    seeds = r.get("training_seeds") or {}
    if seeds:
        L.append("\nTraining episode seeds: " + "; ".join(f"{d}: {_seed_range(s)}" for d, s in seeds.items()) + ".")
    L.append("")

    L.append("## Checks against the paper's claims\n")
    for k, v in r["checks"].items():
        L.append(f"- {k}: {v}")
    L.append("")

    L.append("## What differs from the paper and why\n")
    for line in r["differences"]:
        L.append(f"- {line}")
    L.append("")

    timings = r.get("timings_s") or {}
    if timings:
        L.append("## Timings\n")
        L.append("| stage | wall time [s] |")
        L.append("|---|---|")
        order = ["demonstrate", "collect", "train", "evaluate", "report"]
        for k in sorted(timings, key=lambda k: (order.index(k) if k in order else len(order), k)):
            L.append(f"| {k} | {_fmt(timings[k], 1)} |")
        L.append("")

    L.append("## How this was made\n")
    L.append(
        "The configuration of this run (`reproduce.yaml`) and the nominal scenario (`scenario.yaml`) "
        "are in the run directory, and every held-out environment's scenario is under `eval/<env>/`. "
        "Rebuild this report from the artefacts with `python analysis/report.py " + r["run_dir"] + "`.\n"
    )
    if r.get("config_yaml"):
        L.append("```yaml")
        L.append(r["config_yaml"].rstrip())
        L.append("```\n")
    return "\n".join(L)


def _seed_range(seeds) -> str:
    seeds = sorted(int(s) for s in seeds)
    if not seeds:
        return "none"
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def _fmt(v, digits) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}" if digits > 0 else f"{v:.0f}"
