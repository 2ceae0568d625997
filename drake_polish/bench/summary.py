"""The text summary of a bench run: one line per figure and goal, and the loop beside its
limit."""

from __future__ import annotations

from drake_polish.bench.figures import is_figure


def summary_lines(results: dict) -> list[str]:
    """A short text summary: one line per figure (median [min, max]) and per goal."""
    lines = []

    def fmt(name, fig):
        if not is_figure(fig):
            return f"{name}: {fig.get('status')} ({fig.get('why')})"
        sp = fig["spread"]
        return f"{name}: {fig['median']:.4g} {fig['unit']} [{sp['min']:.4g}, {sp['max']:.4g}] (n={fig['repeats']})"

    for name, fig in results["figures"].items():
        if name == "closed_loop_profile":
            if isinstance(fig, dict) and "systems" in fig:
                for sys_name, v in fig["systems"].items():
                    lines.append(f"  profile: {100 * v['share']:5.1f} %  {sys_name}")
            continue
        if name in ("closed_loop_vs_plant", "reproduction_wall_s", "closed_loop_pairs"):
            continue  # in the side-by-side block
        if name == "inference_us_per_step" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}", v) for k, v in fig.items()]
            continue
        if name == "closed_loop_removal_map" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}", fig[k]) for k in ("map_off_s", "map_on_s")]
            lines.append(
                f"{name}: on / off {fig['ratio_on_over_off']:.3g} wall, {fig['ratio_on_over_off_cpu']:.3g} CPU time "
                f"({fig['sim_s']:.3g} s simulated)"
            )
            continue
        if name == "collect_episodes_per_min" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}_workers", v) for k, v in fig.items() if is_figure(v)]
            if "speedup_2_over_1" in fig:
                lines.append(f"{name}.speedup_2_over_1: {fig['speedup_2_over_1']:.3g}")
            continue
        lines.append(fmt(name, fig))
        if is_figure(fig) and is_figure(fig.get("movement_primitives")):
            lines.append(
                f"  movement_primitives: {fig['movement_primitives']['median']:.4g} {fig['unit']}, "
                f"ratio {fig['ratio_movement_primitives_over_ours']:.3g}"
            )
    side = side_by_side_lines(results)
    if side:
        lines += side
    for g in results.get("goals", []):
        state = {True: "met", False: "MISSED", None: "not measured"}[g["met"]]
        value = "-" if g["value"] is None else f"{g['value']:.4g}"
        lines.append(f"goal {g['goal']} ({g['target']}): {value} -> {state}")
    return lines


def side_by_side_lines(results: dict) -> list[str]:
    """The loop against its limit, one run: plant only (pressed), closed loop with and without
    feedback, their ratios (CPU time and wall clock), and the reproduction's wall time."""
    figures = results.get("figures", {})
    lines = []

    def rtf(key):
        f = figures.get(key)
        if not is_figure(f):
            return None
        cpu = f["cpu_time"]["median"] if is_figure(f.get("cpu_time")) else float("nan")
        return f["median"], cpu

    rows = [
        ("plant only, felt pressed", "plant_only_rtf_pressed"),
        ("  ... beside the loops", "plant_only_rtf_pressed_paired"),
        ("plant only, following", "plant_only_rtf_following"),
        ("closed loop, feedback", "closed_loop_rtf"),
        ("closed loop, no feedback", "closed_loop_rtf_no_feedback"),
    ]
    measured = [(label, rtf(key)) for label, key in rows]
    if any(v is not None for _l, v in measured):
        lines.append("side by side (x real time: wall clock / CPU time):")
        for label, v in measured:
            lines.append(f"  {label:28s} " + ("not measured" if v is None else f"{v[0]:.3g} / {v[1]:.3g}"))
    ratio = figures.get("closed_loop_vs_plant")
    if isinstance(ratio, dict):
        for name in ("with_feedback", "no_feedback"):
            if f"{name}_over_plant_cpu" in ratio:
                lines.append(
                    f"  {name.replace('_', ' ')} / plant only: {ratio[name + '_over_plant']:.3g} wall, "
                    f"{ratio[name + '_over_plant_cpu']:.3g} CPU time"
                    + (
                        f"; / plant following: {ratio[name + '_over_following_cpu']:.3g} CPU time"
                        if name + "_over_following_cpu" in ratio
                        else ""
                    )
                )
    rep = figures.get("reproduction_wall_s")
    if isinstance(rep, dict):
        if "stages_sum_s" in rep:
            lines.append(f"  reproduction wall time: {rep['stages_sum_s']:.4g} s (sum of stages, {rep['source']})")
        else:
            lines.append(f"  reproduction wall time: {rep.get('status')} ({rep.get('why')})")
    return lines
