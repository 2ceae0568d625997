"""The performance table (Markdown) from `drake-polish bench` results.

    .venv/bin/python drake_polish/bench/perf_table.py runs/bench.json --out docs/performance.md

Date, CPU, load and versions of the run; each figure with its median, spread (min - max
over the repeats) and, where the issue sets one, the goal and whether it was met; then
where the closed loop's wall time goes (the profile) and the DMP side by side with
movement_primitives. Nothing here is measured: it only formats the JSON.

If the output file already holds the markers `<!-- bench:begin -->` and `<!-- bench:end -->`,
only the text between them is replaced: hand-written analysis around the table survives a
rerun.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from drake_polish.fileio import write_text

ROWS = (  # (figure path, label)
    (("plant_only_rtf",), "plant only, no contact, no Python systems: real-time factor"),
    (("plant_only_rtf_pressed",), "plant only, felt pressed, no Python systems: real-time factor"),
    (
        ("plant_only_rtf_pressed_paired",),
        "plant only, felt pressed, run right after each closed-loop repeat: real-time factor",
    ),
    (
        ("plant_only_rtf_following",),
        "plant only, following the closed loop's joint path in contact, no Python systems: real-time factor",
    ),
    (("closed_loop_rtf",), "closed loop, PMDRNN feedback: real-time factor"),
    (("closed_loop_rtf_no_feedback",), "closed loop, no feedback: real-time factor"),
    (("closed_loop_removal_map", "map_off_s"), "closed loop, removal map off: time of the pass"),
    (("closed_loop_removal_map", "map_on_s"), "closed loop, removal map on: time of the pass"),
    (("dmp_fit_ms",), "DMP fit (10 s demonstration, 50 kernels)"),
    (("dmp_rollout_ms",), "DMP rollout, 500 steps"),
    (("dmp_step_us",), "DMP online step"),
    (("pmnn_train_s",), "PMNN training, 3000 epochs"),
    (("pmdrnn_train_s",), "PMDRNN training, 3000 epochs"),
    (("pmnn_epoch_ms",), "PMNN time per epoch"),
    (("pmdrnn_epoch_ms",), "PMDRNN time per epoch"),
    (("inference_us_per_step", "pmdrnn"), "PMDRNN inference per 50 Hz step (numpy)"),
    (("inference_us_per_step", "pmnn"), "PMNN inference per 50 Hz step (numpy)"),
    (("inference_us_per_step", "torch_pmdrnn"), "PMDRNN inference per step (torch, for contrast)"),
    (("inference_us_per_step", "torch_pmnn"), "PMNN inference per step (torch, for contrast)"),
    (("collect_episodes_per_min", "1"), "collection, 1 worker"),
    (("collect_episodes_per_min", "2"), "collection, 2 workers"),
    (("collect_episodes_per_cpu_hour", "nominal"), "collection, episodes per CPU-hour, nominal station"),
    (("collect_episodes_per_cpu_hour", "realistic"), "collection, episodes per CPU-hour, realistic station"),
    (("collect_dask_episodes_per_min", "1"), "collection, localhost Dask scheduler, 1 worker"),
    (("collect_dask_episodes_per_min", "2"), "collection, localhost Dask scheduler, 2 workers"),
)
# goal figure paths as evaluate_goals names them -> the row they belong to
GOAL_ROW = {
    "closed_loop_rtf": ("closed_loop_rtf",),
    "closed_loop_rtf.cpu_time": ("closed_loop_rtf",),
    "closed_loop_removal_map.ratio_on_over_off_cpu": ("closed_loop_removal_map", "map_on_s"),
    "pmdrnn_train_s": ("pmdrnn_train_s",),
    "inference_us_per_step.pmdrnn": ("inference_us_per_step", "pmdrnn"),
    "inference_us_per_step.pmnn": ("inference_us_per_step", "pmnn"),
    "dmp_fit_ms.ratio_movement_primitives_over_ours": ("dmp_fit_ms",),
    "dmp_rollout_ms.ratio_movement_primitives_over_ours": ("dmp_rollout_ms",),
    "dmp_step_us.ratio_movement_primitives_over_ours": ("dmp_step_us",),
    "collect_episodes_per_min.speedup_2_over_1": ("collect_episodes_per_min", "2"),
}


def _get(figures: dict, path):
    node = figures
    for key in path:
        if not isinstance(node, dict):
            return None
        if "status" in node and "median" not in node:
            return node  # a whole group unavailable / in error
        node = node.get(key)
    return node


def _num(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _goal_text(goals: list, path) -> str:
    parts = []
    for g in goals:
        if GOAL_ROW.get(g["figure"]) != tuple(path):
            continue
        state = {True: "met", False: "**missed**", None: "not measured"}[g["met"]]
        what = g["target"]
        if g["figure"].endswith("ratio_movement_primitives_over_ours"):
            what = "faster than movement_primitives"
            if g["value"] is not None:
                what += f" ({_num(g['value'])}x)"
        elif g["figure"].endswith("ratio_on_over_off_cpu"):
            what = "<= 1.10x of off, CPU time"
            if g["value"] is not None:
                what += f" ({_num(g['value'])}x)"
        elif g["figure"].endswith("speedup_2_over_1"):
            what = ">= 1.7x of 1 worker"
            if g["value"] is not None:
                what += f" ({_num(g['value'])}x)"
        if "met_on_cpu_time" in g:
            state += f" (on CPU time {_num(g['cpu_time_value'])}: {'met' if g['met_on_cpu_time'] else 'missed'})"
        parts.append(f"{what}: {state}")
    return "; ".join(parts)


def render(results: dict, source: str = "runs/bench.json") -> str:
    m = results.get("machine", {})
    v = m.get("versions", {})
    figures = results.get("figures", {})
    goals = results.get("goals", [])
    lines = ["# Performance", ""]
    lines.append(
        f"Generated by `drake_polish/bench/perf_table.py` from `{source}` (`drake-polish bench`"
        f"{' --quick' if results.get('quick') else ''}); this part, between the bench markers, is "
        "regenerated by `drake-polish bench --out runs/bench.json --markdown docs/performance.md` "
        "(or `python drake_polish/bench/perf_table.py runs/bench.json --out docs/performance.md`)."
    )
    lines.append("")
    if results.get("quick"):
        lines += [
            "> **Quick run**: tiny simulations and a few training epochs extrapolated to 3000; the "
            "figures show the command works, not the project's speed.",
            "",
        ]
    load0, load1 = m.get("load_average_start"), m.get("load_average_end")
    lines += [
        f"- date (UTC): {m.get('date_utc', '-')}, commit {m.get('git_commit') or '-'}",
        f"- CPU: {m.get('cpu', '-')}, {m.get('cpu_count', '-')} cores; load average (1, 5, 15 min) "
        f"at start {', '.join(_num(x) for x in load0) if load0 else '-'}, at end "
        f"{', '.join(_num(x) for x in load1) if load1 else '-'}",
        "- versions: "
        + ", ".join(
            f"{k} {v[k]}" for k in ("python", "drake", "torch", "numpy", "numba", "movement_primitives") if v.get(k)
        ),
        "- wall-clock times; the median of the repeats, the spread is min - max over them. The "
        "CPU-time figure (the same measure on the process's CPU time instead of the wall clock) is "
        "what the run would give on an idle core, up to cache effects: on a shared machine it is "
        "the steadier number.",
        "",
        "| figure | median | spread (min - max) | n | goal | CPU-time figure |",
        "|---|---:|---:|---:|---|---:|",
    ]
    for path, label in ROWS:
        fig = _get(figures, path)
        goal = _goal_text(goals, path)
        if fig is None:
            lines.append(f"| {label} | not run | | | {goal} | |")
            continue
        if "median" not in fig:
            lines.append(f"| {label} | {fig.get('status', '?')}: {fig.get('why', '')} | | | {goal} | |")
            continue
        sp = fig["spread"]
        unit = fig["unit"]
        note = " (extrapolated)" if fig.get("extrapolated") else ""
        cpu = fig.get("cpu_time")
        cpu_text = ""
        if isinstance(cpu, dict) and "median" in cpu:
            cpu_unit = cpu["unit"].replace(" (CPU time)", "").replace(" real time", "")
            cpu_text = f"{_num(cpu['median'])} {cpu_unit}"
        lines.append(
            f"| {label}{note} | {_num(fig['median'])} {unit} | {_num(sp['min'])} - {_num(sp['max'])} "
            f"| {fig['repeats']} | {goal} | {cpu_text} |"
        )
    lines.append("")

    notes = []
    cl = figures.get("closed_loop_rtf", {})
    if isinstance(cl, dict) and "median" in cl:
        notes.append(
            f"Closed loop: {_num(cl.get('sim_s'))} s simulated at a {1e3 * cl.get('time_step', 0):g} ms "
            f"plant step; feedback: {cl.get('feedback')}."
        )
    rm = figures.get("closed_loop_removal_map", {})
    if isinstance(rm, dict) and "ratio_on_over_off" in rm:
        notes.append(
            f"Removal map: the closed loop's time on / off {_num(rm['ratio_on_over_off'])} (wall), "
            f"{_num(rm['ratio_on_over_off_cpu'])} (CPU time), {_num(rm.get('sim_s'))} s simulated, "
            f"{_num(rm.get('rate_hz'))} Hz, cell {_num(1e3 * rm.get('cell_m', float('nan')))} mm; "
            "off and on interleaved in this run, the same skill, feedback and settings; the median of "
            "the pairs' ratios."
        )
    dask = figures.get("collect_dask_episodes_per_min", {})
    if isinstance(dask, dict) and "status" not in dask and dask:
        notes.append(
            "Collection on a localhost Dask scheduler (LocalCluster, one thread a worker process) over "
            "the local process pool of as many workers, episodes per minute (the scheduler's scaling "
            "efficiency on this machine): "
            + ", ".join(f"{w} worker(s) {_num(f.get('over_local_pool'))}" for w, f in dask.items())
            + "."
        )
    for key in ("pmnn_train_s", "pmdrnn_train_s"):
        f = figures.get(key, {})
        if isinstance(f, dict) and "median" in f:
            s = f.get("settings", {})
            notes.append(
                f"{key}: {f.get('note')}; {s.get('episodes')} episodes x {s.get('samples_per_episode')} "
                f"samples ({s.get('train_episodes')} for training), {s.get('paper_settings')}, "
                f"backend {s.get('backend')}; one-time first-call cost {_num(f.get('first_call_s'))} s "
                "not included."
            )
    if notes:
        lines += ["Notes:", ""] + [f"- {n}" for n in notes] + [""]

    ratio = figures.get("closed_loop_vs_plant")
    rep = figures.get("reproduction_wall_s")
    if isinstance(ratio, dict) or isinstance(rep, dict):
        lines += [
            "## The closed loop against its limit",
            "",
            "Same run, same plant step and felt resolution hint: the plant alone pressing the felt "
            "(no Python system) against the closed loop. The CPU-time fractions pair each repeat's "
            "loop with the plant-only rigs run right after it (the machine's speed drifts over a run) "
            "and give the median of the repeats' ratios.",
            "",
            "| | with feedback | no feedback |",
            "|---|---:|---:|",
        ]
        if isinstance(ratio, dict):
            for what, suffix in (
                ("real-time factor, CPU time", "_rtf_cpu"),
                ("real-time factor, wall", "_rtf"),
                ("fraction of the plant-only limit, CPU time (paired)", "_over_plant_cpu"),
                ("fraction of the plant-only limit, wall (medians)", "_over_plant"),
                ("fraction of the plant following the loop's path, CPU time (paired)", "_over_following_cpu"),
            ):
                lines.append(
                    f"| {what} | {_num(ratio.get('with_feedback' + suffix))} "
                    f"| {_num(ratio.get('no_feedback' + suffix))} |"
                )
            lines += [
                "",
                f"Plant only, felt pressed: {_num(ratio.get('plant_only_rtf_pressed_cpu'))}x real time "
                f"(CPU time), {_num(ratio.get('plant_only_rtf_pressed'))}x (wall); following the "
                f"loop's joint path: {_num(ratio.get('plant_only_rtf_following_cpu'))}x (CPU time).",
            ]
        if isinstance(rep, dict):
            if "stages_sum_s" in rep:
                stages = ", ".join(f"{k} {_num(v)} s" for k, v in rep["stages_s"].items())
                lines += ["", f"Reproduction wall time: {_num(rep['stages_sum_s'])} s ({stages}; `{rep['source']}`)."]
            else:
                lines += ["", f"Reproduction wall time: {rep.get('status')} ({rep.get('why')})."]
        lines.append("")

    prof = figures.get("closed_loop_profile")
    if isinstance(prof, dict) and "systems" in prof:
        lines += [
            "## Where the closed loop's time goes",
            "",
            f"Profile of {_num(prof['profiled_sim_s'])} simulated s of the loop with feedback "
            f"({_num(prof['profiled_wall_s'])} s wall): {prof.get('method', '')}. The hook slows "
            "Python calls a little, so the Python shares are upper bounds.",
            "",
            "| system | share of wall time | s per simulated s | entries per simulated s |",
            "|---|---:|---:|---:|",
        ]
        for name, row in sorted(prof["systems"].items(), key=lambda kv: -kv[1]["share"]):
            calls = row.get("entries_per_sim_s", row.get("callbacks_per_sim_s"))
            calls = _num(calls) if calls else "-"
            lines.append(f"| {name} | {100 * row['share']:.1f} % | {_num(row['s_per_sim_s'])} | {calls} |")
        lines.append("")

    dmp_rows = [(k, figures.get(k)) for k in ("dmp_fit_ms", "dmp_rollout_ms", "dmp_step_us")]
    if any(isinstance(f, dict) and "median" in f for _k, f in dmp_rows):
        lines += [
            "## DMP side by side with movement_primitives",
            "",
            "Same demonstration (`dmp.examples.rest_to_rest_demo`, 10 s at 50 Hz, 50 kernels), "
            "drake_polish/bench/dmp.py; movement_primitives with its defaults.",
            "",
            "| figure | drake_polish | movement_primitives | ratio (mp / ours) |",
            "|---|---:|---:|---:|",
        ]
        for key, f in dmp_rows:
            if not (isinstance(f, dict) and "median" in f):
                continue
            mp = f.get("movement_primitives", {})
            mp_text = f"{_num(mp['median'])} {mp['unit']}" if "median" in mp else f"{mp.get('status')}: {mp.get('why')}"
            lines.append(
                f"| {key} | {_num(f['median'])} {f['unit']} | {mp_text} "
                f"| {_num(f.get('ratio_movement_primitives_over_ours'))} |"
            )
        lines.append("")
    missed = [g for g in goals if g["met"] is False]
    if missed:
        lines += ["## Goals missed", ""]
        for g in missed:
            cpu = (
                f"; on CPU time {_num(g['cpu_time_value'])}: {'met' if g['met_on_cpu_time'] else 'missed'}"
                if "met_on_cpu_time" in g
                else ""
            )
            lines.append(f"- {g['goal']}: {_num(g['value'])} (goal {g['target']}{cpu})")
        lines.append("")
    return "\n".join(lines)


BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def update_file(path, text: str) -> None:
    """Writes the generated text into `path` between the markers (the whole file if it
    has none yet: then the markers are added, with the title outside them)."""
    path = Path(path)
    old = path.read_text() if path.is_file() else ""
    if BEGIN in old and END in old and old.index(BEGIN) < old.index(END):
        head, rest = old.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        body = text.split("\n", 2)[2] if text.startswith("# ") else text  # the title stays outside
        new = f"{head}{BEGIN}\n{body.strip()}\n{END}{tail}"
    else:
        title, _, body = text.partition("\n")
        new = f"{title}\n\n{BEGIN}\n{body.strip()}\n{END}\n"
    write_text(path, new)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="JSON written by drake-polish bench --out")
    ap.add_argument("--out", default=None, help="Markdown file (default: stdout)")
    args = ap.parse_args(argv)
    try:
        results = json.loads(Path(args.results).read_text())
    except (OSError, ValueError) as err:
        print(f"perf_table: error: {args.results}: {err}", file=sys.stderr)
        return 2
    if results.get("format") != "drake_polish.bench":
        print(f"perf_table: error: {args.results}: not drake-polish bench results", file=sys.stderr)
        return 2
    text = render(results, source=args.results)
    if args.out:
        update_file(args.out, text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
