"""docs/results.md from the reproductions' report.json and their ablations' ablation.json.

    .venv/bin/python analysis/results_md.py --quick runs/demo --full runs/full \
        --sweep runs/sweep_quick --realistic-full runs/realistic_full --out docs/results.md

With only --scaling, --ilc, --dagger, --gain-search, --loop-pi, --overview and/or --curved-passes /
--curved / --curved-ilc (no --quick / --full), those sections are replaced in place in the existing
--out page (a new one before the ILC or DAgger section or at the end), the rest kept as it is.

Every number in the page comes from a run directory (RUN/report.json, written by
`drake-polish reproduce` or analysis/report.py, and RUN/ablation/NAME/ablation.json, written by
analysis/ablation.py) and SWEEP/sweep.json (`drake-polish sweep`), except the column of the reproduction before the issue-16 fixes, which
is quoted from docs/results_before_issue16.md (BEFORE_FIX below) so that old and new stand
side by side.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_polish.errors import InputError, exit_code
from drake_polish.feedback.gain_search import ARGUMENTS, LABELS, METHODS
from drake_polish.fileio import read_json, write_text
from drake_polish.study.dagger import parameter_cell, parameter_columns
from drake_polish.study.ilc import ceiling_structure, ceiling_table_lines
from drake_polish.study.layout import CONTROLLERS, RunLayout
from drake_polish.study.scaling import closed_loop_lines
from drake_polish.study.sweep import SWEEP_POINTS

# The reproduction before the fixes of issue 16 (fake first force sample, two samples of
# loop delay): docs/results_before_issue16.md's headline table and seed spreads.
BEFORE_FIX = {
    "quick": {
        "train": {"dataset1": (0.0182, 0.0182), "dataset2": (0.0194, 0.0145)},
        "validation": (1.30, 2.03, 0.49),
        "force": {"none": 1.86, "linear": 1.40, "pmnn": 1.70, "pmdrnn": 2.48, "force_pi": 0.08},
        "first_half": (1.85, 2.43),
        "seeds": {"pmnn": "1.78 [1.63, 2.01]", "pmdrnn": "3.33 [2.48, 3.96]", "linear": "1.60 [1.40, 1.70]"},
    },
    "full": {
        "train": {"dataset1": (0.0153, 0.0144), "dataset2": (0.0185, 0.0391)},
        "validation": (0.61, 0.59, 0.46),
        "force": {"none": 1.86, "linear": 1.40, "pmnn": 1.44, "pmdrnn": 1.53, "force_pi": 0.08},
        "first_half": (1.54, 1.70),
        "seeds": {"pmnn": "1.62 [1.44, 1.87]", "pmdrnn": "2.24 [1.53, 3.16]", "linear": "1.41 [1.40, 1.43]"},
    },
}
PAPER = {
    "train": {"dataset1": (0.16, 0.025), "dataset2": (0.202, 0.042)},
    "force": {"pmnn": 1.83, "pmdrnn": 1.47},
    "first_half": (2.14, 1.51),
}


def _f(v, digits=2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _pair(a, b, digits=4) -> str:
    if a is None or b is None:
        return "-"
    return f"{a:.{digits}g} / {b:.{digits}g} ({100 * (b / a - 1):+.0f} %)"


def _read_report(run: Path) -> dict:
    path = RunLayout(run).report_json
    if not path.is_file():
        raise InputError(path, "no report.json: run `drake-polish reproduce` (or analysis/report.py) on it first")
    return read_json(path)


def _spread(row) -> str:
    if not row:
        return "-"
    return f"{row['mean']:.2f} [{row['min']:.2f}, {row['max']:.2f}]"


def _stats(values) -> dict:
    return {"mean": sum(values) / len(values), "min": min(values), "max": max(values)}


def headline(reports: dict) -> list[str]:
    """The paper's numbers beside each run, new (after the fixes) and before them."""
    cols = [name for name in ("quick", "full") if name in reports]
    head = "| | " + " | ".join(f"{c} (now) | {c} (before the fix)" for c in cols) + " | paper (real UR16e) |"
    L = [head, "|---|" + "---|---|" * len(cols) + "---|"]

    def row(label, now, before, paper):
        cells = []
        for c in cols:
            cells += [now(reports[c]), before(BEFORE_FIX[c])]
        L.append(f"| {label} | " + " | ".join(cells) + f" | {paper} |")

    for d in ("dataset1", "dataset2"):
        row(
            f"training error, {d}: PMNN / PMDRNN",
            lambda r, d=d: _pair(r["training_error"][d]["pmnn"], r["training_error"][d]["pmdrnn"]),
            lambda b, d=d: _pair(*b["train"][d]),
            _pair(*PAPER["train"][d], digits=3),
        )
    row(
        "validation error (free-running), dataset 1: PMNN / PMDRNN / linear",
        lambda r: " / ".join(_f(r["validation_error"]["dataset1"][a]) for a in ("pmnn", "pmdrnn", "linear")),
        lambda b: " / ".join(_f(v) for v in b["validation"]),
        "",
    )
    row(
        "force RMSE [N]: none / linear / PMNN / PMDRNN / force PI",
        lambda r: " / ".join(_f(r["force_rmse_n"].get(c)) for c in CONTROLLERS),
        lambda b: " / ".join(_f(b["force"][c]) for c in CONTROLLERS),
        f"PMNN {PAPER['force']['pmnn']}, PMDRNN {PAPER['force']['pmdrnn']}",
    )
    row(
        "force RMSE, first half [N]: PMNN / PMDRNN",
        lambda r: " / ".join(_f(r["force_rmse_first_half_n"].get(a)) for a in ("pmnn", "pmdrnn")),
        lambda b: " / ".join(_f(v) for v in b["first_half"]),
        " / ".join(str(v) for v in PAPER["first_half"]),
    )
    return L


def ablations(name: str, run: Path) -> list[str]:
    """One table of every RUN/ablation/*/ablation.json: the mean [min, max] over seeds."""
    files = sorted((run / "ablation").glob("*/ablation.json"))
    if not files:
        return []
    L = [
        f"### {name}: variants over training seeds (`{run}/ablation/`)\n",
        "| variant | training overrides | evaluation scenario overrides | seeds | PMNN [N] | PMDRNN [N] | linear [N] "
        "| validation PMNN / PMDRNN |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in files:
        data = read_json(f)
        meta, summary = data["meta"], data["summary"]
        val = " / ".join(_spread((summary.get(a) or {}).get("val_error")) for a in ("pmnn", "pmdrnn"))
        L.append(
            f"| {f.parent.name} | `{meta.get('overrides') or '-'}` | `{meta.get('scenario_overrides') or '-'}` "
            f"| {', '.join(str(s) for s in meta.get('seeds', []))} | "
            + " | ".join(_spread((summary.get(a) or {}).get("force_rmse_n")) for a in ("pmnn", "pmdrnn", "linear"))
            + f" | {val} |"
        )
    L.append("")
    before = BEFORE_FIX.get(name, {}).get("seeds")
    if before:
        L.append(
            f"Before the fix, at the paper's settings over seeds 0, 1, 2: PMNN {before['pmnn']} N, "
            f"PMDRNN {before['pmdrnn']} N, linear {before['linear']} N.\n"
        )
    return L


def _report_numbers(r: dict, datasets=("dataset1", "dataset2")) -> str:
    """A run's report.json in one sentence's tail: training errors, validation, force RMSEs."""
    training = ", ".join(
        f"{d.replace('dataset', 'dataset ')} "
        + ("PMNN / PMDRNN " if k == 0 else "")
        + _pair(r["training_error"][d]["pmnn"], r["training_error"][d]["pmdrnn"])
        for k, d in enumerate(datasets)
    )
    return (
        f"training error {training}"
        + "; validation (free-running, dataset 1) PMNN / PMDRNN / linear "
        + " / ".join(_f(r["validation_error"]["dataset1"][a]) for a in ("pmnn", "pmdrnn", "linear"))
        + "; force RMSE [N] "
        + ", ".join(f"{c} {_f(r['force_rmse_n'].get(c))}" for c in CONTROLLERS)
        + "; first half PMNN / PMDRNN "
        + " / ".join(_f(r["force_rmse_first_half_n"].get(a)) for a in ("pmnn", "pmdrnn"))
        + ". Its report: the run's report.md.\n"
    )


def realistic_run(run: Path, sizes: str) -> str:
    """One paragraph: a reproduction on models/scenarios/realistic.yaml, from its report.json."""
    return (
        f"The reproduction on models/scenarios/realistic.yaml (`{run}`, the {sizes} run's sizes, "
        "training seed 0): " + _report_numbers(_read_report(run))
    )


def sweep_section(sweep: Path, realistic_full: Path | None = None) -> list[str]:
    """The realistic station's reproductions (SWEEP/all, and the full one when given) and the
    sweep's table and figure."""
    path = sweep / "sweep.json"
    if not path.is_file():
        raise InputError(path, "no sweep.json: run `drake-polish sweep` on it first")
    table = read_json(path)
    L = ["## The realistic station and the sweep over its effects\n"]
    if "all" in table:
        L.append(realistic_run(sweep / "all", "quick"))
    if realistic_full is not None:
        L.append(realistic_run(realistic_full, "full"))
    L += [
        f"`drake-polish sweep --out {sweep}` (the quick run's sizes at every point): force RMSE [N], mean "
        "over the 4 held-out environments; PMNN, PMDRNN and linear as mean [min, max] over training seeds "
        "0, 1, 2 (seed 0 the run's own), none and force PI from the run. Figure: "
        f"[sweep.png](sweep.png) (`cp {sweep}/sweep.png docs/sweep.png`).\n",
        "| point | effects | " + " | ".join(CONTROLLERS) + " |",
        "|---|---|" + "---|" * len(CONTROLLERS),
    ]
    for name in sorted(table, key=lambda n: list(SWEEP_POINTS).index(n) if n in SWEEP_POINTS else len(SWEEP_POINTS)):
        row = table[name]
        cells = [_f(row[c]["mean"]) if row[c]["n_seeds"] == 1 else _spread(row[c]) for c in CONTROLLERS if c in row]
        L.append(f"| {name} | {row['effects']} | " + " | ".join(cells) + " |")
    return L + ["", "![force RMSE per controller against the sweep point](sweep.png)", ""]


SCALING_HEADER = "## Force tracking against the amount of training data"


def scaling_section(study: Path) -> list[str]:
    """`drake-polish scaling`'s table (STUDY/scaling.json, all its sizes or those finished:
    `--table-only`) and its figure, copied to docs/scaling.png."""
    path = study / "scaling.json"
    if not path.is_file():
        raise InputError(path, "no scaling.json: run `drake-polish scaling` (or `--table-only`) on it first")
    t = read_json(path)
    archs = list(t["archs"])
    closed = (t.get("closed_loop") or {}).get("columns") or []
    open_loop = [a for a in archs if a not in closed]  # the closed-loop columns have no open-loop validation error
    option = ""
    if closed:
        c = t["closed_loop"]
        option = f" --closed-loop {' '.join(c['methods'])} --closed-loop-environments {c['environments']}"
        option += f" --closed-loop-archs {' '.join(c['archs'])}"
        settings = {"closed_loop_iterations": c["iterations"], "closed_loop_samples": c["samples"]}
        settings = ", ".join(f"{k}: {v}" for k, v in settings.items() if v is not None)
        option += f' --config-set "{{{settings}}}"'
    L = [
        f"{SCALING_HEADER}\n",
        f"`drake-polish scaling --out {study} --episodes {' '.join(map(str, t.get('planned_sizes') or t['sizes']))} "
        f"--seeds {' '.join(map(str, t['seeds']))}{option}` ({t['dataset']}, the ideal station, {t['epochs']} epochs, "
        "the paper's other settings): one collection, nested training sets (each size holds the smaller), "
        "force RMSE [N] on the same 4 held-out environments, mean [min, max] over the training seeds; "
        "validation error free-running on the held-out training episodes. Figure: [scaling.png](scaling.png) "
        f"(`cp {study}/scaling.png docs/scaling.png`).\n",
        "| episodes | "
        + " | ".join(archs)
        + " | "
        + " | ".join(f"{a}, first half" for a in archs)
        + " | "
        + " | ".join(f"{a}, validation" for a in open_loop)
        + " |",
        "|---|" + "---|" * (2 * len(archs) + len(open_loop)),
    ]
    for n in t["sizes"]:
        rows = {a: t["archs"][a].get(str(n)) or {} for a in archs}
        L.append(
            f"| {n} | "
            + " | ".join(_spread(rows[a].get("force_rmse_n")) for a in archs)
            + " | "
            + " | ".join(_spread(rows[a].get("force_rmse_first_half_n")) for a in archs)
            + " | "
            + " | ".join(_spread(rows[a].get("val_error")) for a in open_loop)
            + " |"
        )
    L += closed_loop_lines(t)
    later = [n for n in t.get("planned_sizes") or [] if n not in t["sizes"]]
    b = t["baselines"]
    L += [
        "",
        f"Without training data: none {b['none']['force_rmse_n']:.2f} N, force PI {b['force_pi']['force_rmse_n']:.2f} N."
        + (f" Sizes not run yet: {', '.join(map(str, later))}." if later else ""),
        "",
        "![force RMSE and validation error against training episodes](scaling.png)",
        "",
    ]
    return L


def ilc_section(ceilings: list[Path]) -> list[str]:
    """`drake-polish ilc --run` ceilings (DIR/ilc_ceiling.json): per ceiling its command and
    learning curves, environment by environment."""
    L = [
        f"{ILC_HEADER}\n",
        "Iterative learning control per held-out environment (trial 0: the nominal skill): the ceiling of "
        "the structure it learns, not a controller that generalises. Force RMSE [N].\n",
    ]
    for ilc in ceilings:
        path = ilc / "ilc_ceiling.json"
        if not path.is_file():
            raise InputError(path, "no ilc_ceiling.json: run `drake-polish ilc --run RUN --out DIR` first")
        c = read_json(path)
        residual = bool(c["config"].get("residual"))
        L += [
            f"`drake-polish ilc --run runs/{c['run']} --iterations {c['config']['iterations']}"
            + (" --residual" if residual else "")
            + f" --out {ilc}` (the DMP + {ceiling_structure(c)}, gain {c['config']['gain']}):\n",
            *ceiling_table_lines(c),
            "",
        ]
    return L


def closed_loop_section(studies: list[Path]) -> list[str]:
    """`drake-polish dagger` studies (DIR/dagger.json): per arch the paper's training
    (iteration 0) and the kept DAgger iteration on the held-out environments."""
    L = [f"{DAGGER_HEADER}\n"]
    for study in studies:
        path = study / "dagger.json"
        if not path.is_file():
            raise InputError(path, "no dagger.json: run `drake-polish dagger` on it first")
        t = read_json(path)
        c, e = t["config"], t["environments"]
        L += [
            f"`drake-polish dagger --run runs/{t['run']} --out {study} --labels {c['labels']} --iterations {c['iterations']}"
            + (f" --episodes {c['episodes']}" if c.get("episodes") else "")
            + f"` ({c['dataset']}, {len(e['train'])} training and {len(e['val'])} validation environments, "
            f"training seed {c['seed']}): held-out force RMSE [N], whole pass / first half.\n",
            "| arch | paper's training (iteration 0) | DAgger, kept iteration | kept | rollouts used |",
            "|---|---|---|---|---|",
        ]
        for arch, a in t["archs"].items():
            first, kept = a["iterations"][0], a["iterations"][a["kept"]]
            L.append(
                f"| {arch} | {_f(first['held_out_force_rmse_n'])} / {_f(first['held_out_force_rmse_first_half_n'])} "
                f"| {_f(kept['held_out_force_rmse_n'])} / {_f(kept['held_out_force_rmse_first_half_n'])} "
                f"| {a['kept']} | {kept['rollouts_used']} |"
            )
        if t.get("expert_passes"):
            L.append(
                f"\nThe labels took {t['expert_passes']} closed-loop passes more (the expert's, once for every arch)."
            )
        L += _baselines_line(t)
    return L


def _baselines_line(table: dict) -> list[str]:
    b = table.get("baselines") or {}
    if not b:
        return []
    return ["\nOn the same environments: " + ", ".join(f"{k} {v['force_rmse_n']:.2f} N" for k, v in b.items()) + ".\n"]


ILC_HEADER = "## Learning in the loop: the ILC ceiling"
GAIN_HEADER = "## Learning in the loop: the loop gain"
LOOP_PI_HEADER = "## Learning in the loop: the loop PI"
DAGGER_HEADER = "## Learning in the loop: DAgger"


def _iteration_0(method: str) -> str:
    """What a study's iteration 0 is: the paper's model, or for the integrator alone (pi2_i,
    the map zeroed and the rate 0) no feedback, for pi2_np the static normal-force map."""
    settings = METHODS[method]
    if settings.get("zero_map"):
        return "no feedback, map zeroed"
    return "the static map N, rate 0" if settings.get("static_map") else "paper's training"


def gain_search_section(studies: list[Path], header: str = GAIN_HEADER) -> list[str]:
    """`drake-polish gain-search [--integral]` studies (DIR/gain_search.json): first one table
    over the training seeds of each experiment (seed_overview), then per study and arch the
    paper's model (iteration 0) and the kept gains (and integral rates) on the held-out
    environments."""
    tables = []
    for study in studies:
        path = study / "gain_search.json"
        if not path.is_file():
            raise InputError(path, "no gain_search.json: run `drake-polish gain-search` on it first")
        tables.append(read_json(path))
    L = [f"{header}\n", *seed_overview(studies, tables)]
    for study, t in zip(studies, tables):
        c, e = t["config"], t["environments"]
        method = _method(t)
        label = LABELS[method]
        parameters = parameter_columns([a["iterations"][a["kept"]] for a in t["archs"].values()])
        L += [
            f"`drake-polish gain-search --run runs/{t['run']} --out {study} --iterations {c['search']['iterations']} "
            f"--samples {c['search']['samples']}"
            + "".join(f" {flag}" for flag in ARGUMENTS[method])
            + (f" --episodes {c['episodes']}" if c.get("episodes") else "")
            + (f" --epochs {c['epochs']}" if c.get("epochs") else "")
            + (f" --archs {' '.join(c['archs'])}" if 0 < len(c.get("archs") or ()) < 3 else "")
            + (f" --rollout-environments {c['rollout_environments']}" if c.get("rollout_environments") else "")
            + f" --seed {c['seed']}` ({c['dataset']}, {len(e['train'])} training and {len(e['val'])} validation "
            "environments): held-out force RMSE [N], whole pass / first half.\n",
            f"| arch | {_iteration_0(method)} (iteration 0) | {label}, kept iteration | kept | "
            + "".join(f"{h} | " for h, _ in parameters)
            + "rollouts used |",
            "|---|---|---|---|" + "---|" * len(parameters) + "---|",
        ]
        for arch, a in t["archs"].items():
            first, kept = a["iterations"][0], a["iterations"][a["kept"]]
            L.append(
                f"| {arch} | {_f(first['held_out_force_rmse_n'])} / {_f(first['held_out_force_rmse_first_half_n'])} "
                f"| {_f(kept['held_out_force_rmse_n'])} / {_f(kept['held_out_force_rmse_first_half_n'])} "
                f"| {a['kept']} | "
                + "".join(f"{parameter_cell(kept, key)} | " for _, key in parameters)
                + f"{kept['rollouts_used']} |"
            )
        L += _baselines_line(t)
    first = Path(studies[0]).name
    L.append(
        f"Learning curves of the first (`cp {studies[0]}/gain_search.png docs/{first}.png`):\n\n"
        f"![held-out force RMSE against the closed-loop rollouts used]({first}.png)\n"
    )
    return L


def _method(table: dict) -> str:
    """A gain search's method; tables written before the methods were named are the loop gain's."""
    return table.get("method", "pi2_gain")


def _settings(table: dict) -> tuple:
    """What makes studies the same experiment but for the training seed: the method, the run
    and dataset, the size, the training epochs and the search's budget (_budget)."""
    c = table["config"]
    return (
        _method(table),
        table["run"],
        c["dataset"],
        c.get("episodes"),
        c.get("epochs"),
        _budget(c),
    )


def _budget(config: dict) -> str:
    """A gain search's budget: samples x iterations, and its cap on the rollout environments."""
    s, k = config["search"], config.get("rollout_environments") or 0
    return f"{s['samples']} x {s['iterations']}" + (f", {k} rollout environments" if k else "")


def _force_pi(table: dict) -> float | None:
    """The direct force PI's held-out force RMSE on a closed-loop study's environments (None:
    the study ran no baselines)."""
    return (table.get("baselines") or {}).get("force_pi", {}).get("force_rmse_n")


def seed_groups(studies: list[Path], tables: list[dict]) -> tuple[dict, dict]:
    """({settings: {arch: {seed: arch's table}}}, {settings: the force PI's held-out force RMSE
    or None}): the studies of one experiment by arch and training seed (an arch may have been
    run on fewer seeds, or in a study of its own), and the baseline on their environments. Two
    studies of one arch, seed and the same settings are refused by name (one of them would
    count twice)."""
    groups: dict = {}
    force_pi: dict = {}
    where: dict = {}
    for study, t in zip(studies, tables):
        force_pi[_settings(t)] = _force_pi(t)
        for arch, row in t["archs"].items():
            key = (_settings(t), arch, t["config"]["seed"])
            if key in where:
                raise InputError(
                    Path(study) / "gain_search.json",
                    f"{arch} with the same settings and training seed {key[2]} as in {where[key]}: give one of the two",
                )
            where[key] = study
            groups.setdefault(key[0], {}).setdefault(arch, {})[key[2]] = row
    return groups, force_pi


SEED_COLUMNS = ["mean [min, max]", "first half"]  # after the seeds, in every seed table


def _seed_header(lead: list[str], seeds: list, tail: list[str]) -> list[str]:
    """A seed table's header and rule: the lead columns, seed k for each seed, SEED_COLUMNS,
    the tail columns (the cells of a row: _seed_columns between the lead and the tail)."""
    cells = [*lead, *(f"seed {k}" for k in seeds), *SEED_COLUMNS, *tail]
    return ["| " + " | ".join(cells) + " |", "|" + "---|" * len(cells)]


def _seed_columns(by_seed: dict, seeds: list) -> str:
    """The seed cells of an overview row: each seed's held-out force RMSE ('-' where it was not
    run), their mean [min, max] and the first half's mean; by_seed: {seed: {force_rmse_n,
    force_rmse_first_half_n}}. The header's cells: seed k for each seed, then SEED_COLUMNS."""
    kept = [r["force_rmse_n"] for r in by_seed.values()]
    half = [r["force_rmse_first_half_n"] for r in by_seed.values()]
    return (
        "".join(f"{_f(by_seed[seed]['force_rmse_n']) if seed in by_seed else '-'} | " for seed in seeds)
        + f"{_spread(_stats(kept)) if len(kept) > 1 else _f(kept[0])} | {_f(_stats(half)['mean'])} | "
    )


def _search_rollouts(arch_table: dict) -> int:
    """The closed-loop rollouts a whole search (or DAgger run) used, not just to its kept iteration."""
    return max(r["rollouts_used"] for r in arch_table["iterations"])


def seed_overview(studies: list[Path], tables: list[dict]) -> list[str]:
    """One table over the studies: per method, arch and experiment (run, size, budget) the
    kept iteration's held-out force RMSE on each training seed, their mean [min, max], the
    first half's mean, iteration 0's mean, the rollouts a search used and the force PI on the
    same environments: the numbers a reader compares methods and archs by."""
    groups, force_pi = seed_groups(studies, tables)
    seeds = sorted({seed for by_arch in groups.values() for rows in by_arch.values() for seed in rows})
    L = [
        "Over the studies below, held-out force RMSE [N] of the kept iteration per training seed "
        "(first half: mean over seeds; iteration 0: the method's starting point, mean over seeds; "
        "rollouts: a whole search's, mean over seeds; force PI: the direct force PI on the same environments):\n",
        *_seed_header(
            ["method", "arch", "run, episodes, samples x iterations"], seeds, ["iteration 0", "rollouts", "force PI"]
        ),
    ]
    for settings, by_arch in groups.items():
        method, run, _, episodes, _, budget = settings
        for arch, rows in sorted(by_arch.items()):
            first = [a["iterations"][0]["held_out_force_rmse_n"] for a in rows.values()]
            used = [_search_rollouts(a) for a in rows.values()]
            L.append(
                f"| {LABELS[method]} | {arch} | runs/{run}, {episodes or 'all'}, {budget} | "
                + _seed_columns(rows, seeds)
                + f"{_f(_stats(first)['mean'])} ({_iteration_0(method)}) | {sum(used) / len(used):.0f} | "
                f"{_f(force_pi[settings])} |"
            )
    return L + [""]


OVERVIEW_HEADER = "## Learning in the loop: overview"


def _closed_loop_table(study: Path) -> dict:
    """A closed-loop study's table: a gain search's (gain_search.json) or DAgger's (dagger.json)."""
    for name in ("gain_search.json", "dagger.json"):
        if (study / name).is_file():
            return read_json(study / name)
    raise InputError(study, "no gain_search.json or dagger.json: run `drake-polish gain-search` or `dagger` on it")


DAGGER_LABELS = {"demonstrator": "demonstrator", "ilc": "ILC", "pi2": "PI2"}  # the experts, as the docs name them


def _overview_method(t: dict) -> tuple[str, str]:
    """(the method's label, its budget) of a gain search's or DAgger's table."""
    c = t["config"]
    if "search" in c:
        return LABELS[_method(t)], _budget(c)
    return f"DAgger, {DAGGER_LABELS[c['labels']]} labels", f"{c['iterations']} iterations"


def overview_section(studies: list[Path]) -> list[str]:
    """One table over every closed-loop study (gain searches and DAgger): per experiment (run,
    episodes, epochs), arch and method the kept iteration's held-out force RMSE per training
    seed, their mean [min, max], the first half's mean, the rollouts a study used and the
    force PI; first, per experiment and arch, the paper's method itself (the studies' iteration
    0 where it is the paper's training: every method but the integrator alone and the static
    map), the same models on the same environments. Experiments by run in the order the studies
    come, then by size."""
    experiments: dict = {}  # (run, dataset, episodes, epochs) -> {(label, budget): {arch: {seed: row}}}
    force_pi: dict = {}
    for study in studies:
        t = _closed_loop_table(study)
        c = t["config"]
        key = (t["run"], c["dataset"], c.get("episodes") or 0, c.get("epochs") or 0)
        force_pi.setdefault(key, _force_pi(t))
        label, budget = _overview_method(t)
        paper = "search" not in c or _iteration_0(_method(t)) == "paper's training"
        for arch, a in t["archs"].items():
            kept = a["iterations"][a["kept"]]
            row = {
                "force_rmse_n": kept["held_out_force_rmse_n"],
                "force_rmse_first_half_n": kept["held_out_force_rmse_first_half_n"],
                "rollouts": _search_rollouts(a),
                "expert_passes": t.get("expert_passes", 0),
            }
            rows = experiments.setdefault(key, {}).setdefault((label, budget), {}).setdefault(arch, {})
            if c["seed"] in rows:
                raise InputError(study, f"{label} {arch} with training seed {c['seed']} twice: give one of the two")
            rows[c["seed"]] = row
            if paper:
                first = a["iterations"][0]
                own = {"force_rmse_n": first["held_out_force_rmse_n"], "rollouts": 0}
                own["force_rmse_first_half_n"] = first["held_out_force_rmse_first_half_n"]
                experiments[key].setdefault(("the paper's method", "open-loop"), {}).setdefault(arch, {}).setdefault(
                    c["seed"], own
                )
    seeds = sorted({k for e in experiments.values() for m in e.values() for a in m.values() for k in a})
    L = [
        f"{OVERVIEW_HEADER}\n",
        "Every closed-loop study of the sections below in one table: held-out force RMSE [N] of the kept "
        "iteration per training seed, their mean [min, max], the first half's mean over seeds, the "
        "closed-loop rollouts a study used (mean over seeds; DAgger's with ILC or PI2 labels: + the labels' "
        "passes) and the direct force PI on the same held-out "
        "environments; runs/scaling is the ideal station, runs/realistic_full the realistic one; 8 episodes "
        "are the quick size, 24 the full one. The paper's method is the studies' own starting point (their "
        "iteration 0: the paper's training on the same environments). The ILC ceiling, per environment: "
        "[below](#learning-in-the-loop-the-ilc-ceiling).\n",
        *_seed_header(["run, episodes", "arch", "method", "budget"], seeds, ["rollouts", "force PI"]),
    ]
    runs = list(dict.fromkeys(k[0] for k in experiments))  # the runs in the order given: ideal, then realistic
    for key in sorted(experiments, key=lambda k: (runs.index(k[0]), k[2], k[3])):
        run, _, episodes, epochs = key
        methods = experiments[key]
        order = sorted(methods, key=lambda m: (m[0] != "the paper's method", m))
        for arch in sorted({a for m in methods.values() for a in m}):
            for method in order:
                rows = methods[method].get(arch)
                if not rows:
                    continue
                L.append(
                    f"| runs/{run}, {episodes or 'all'}{f', {epochs} epochs' if epochs else ''} | {arch} | "
                    f"{method[0]} | {method[1]} | "
                    + _seed_columns(rows, seeds)
                    + f"{_rollouts_cell(rows)} | {_f(force_pi[key])} |"
                )
    return L + [""]


def _rollouts_cell(rows: dict) -> str:
    """The rollouts a study used, mean over seeds, and its expert's passes (DAgger's labels) after a +."""
    mean = {k: sum(r.get(k, 0) for r in rows.values()) / len(rows) for k in ("rollouts", "expert_passes")}
    return f"{mean['rollouts']:.0f}" + (f" + {mean['expert_passes']:.0f}" if mean["expert_passes"] else "")


CURVED_HEADER = "## Curved workpieces"


def curved_section(passes: Path | None = None, study: Path | None = None, ilc: Path | None = None) -> list[str]:
    """The nominal passes on the curved parts (experiments/curved_passes.py's passes.json),
    the quick reproduction on models/scenarios/curved_convex.yaml (its report.json) and the
    ILC ceiling on its held-out environments (`drake-polish ilc --run`'s ilc_ceiling.json)."""
    L = [f"{CURVED_HEADER}\n"]
    if passes is not None:
        rows = read_json(passes)["passes"]
        L += [
            f"Nominal passes, no feedback, nominal environment (`python experiments/curved_passes.py --out "
            f"{passes.parent}`; {rows[0]['duration_s']:.0f} s passes): the demonstrator's normal-force RMSE against "
            "its F_desired, the skill's against F_expected along the local normal, the largest angle between the "
            "tool's pressing direction and the local normal in contact (goals: 0.1 N, 1 deg; the plate: 0.03 N).\n",
            "| arm | part | normal turns [deg] | demonstrator [N] | skill, no feedback [N] (first half) "
            "| tool to normal, max [deg] | removal volume / Preston integral |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            ratio = r["removal_volume_m3"] / r["removal_preston_integral_m3"]
            L.append(
                f"| {r['robot']} | {r['part']} | {r['normal_turn_max_deg']:.1f} | {r['demonstrator_force_rmse_n']:.3f} "
                f"| {r['force_rmse_n']:.3f} ({r['force_rmse_first_half_n']:.3f}) | {r['tool_to_normal_max_deg']:.2f} "
                f"| {ratio:.4f} |"
            )
        L.append("")
    if study is not None:
        L.append(
            f"The quick reproduction on models/scenarios/curved_convex.yaml (`drake-polish reproduce --quick "
            f"--scenario models/scenarios/curved_convex.yaml --out {study}`; the paper's position-only coupling, "
            "the plate's sizes and settings): " + _report_numbers(_read_report(study), ("dataset1",))
        )
    if ilc is not None:
        c = read_json(ilc / "ilc_ceiling.json")
        mean = c["mean"]
        L.append(
            f"The ILC ceiling there (`drake-polish ilc --run {study or 'RUN'} --out {ilc}`: the paper's position-only "
            f"coupling, learned per environment along the local normals, {len(c['environments'])} held-out "
            "environments; a per-environment result, not a controller that generalises): mean force RMSE "
            + " -> ".join(f"{t['force_rmse_n']:.3f}" for t in mean)
            + " N over trials 0-"
            + f"{mean[-1]['trial']}, first half "
            + " -> ".join(f"{t['force_rmse_first_half_n']:.3f}" for t in mean)
            + " N.\n"
        )
    return L


def replace_section(text: str, header: str, lines: list[str], before: str | None = None) -> str:
    """`text` (a Markdown page) with its `header` section (to the next "## " heading) replaced
    by `lines`; where it has none, inserted before the `before` section, or else appended."""
    block = "\n".join(lines).rstrip("\n") + "\n"
    start = text.find(f"\n{header}\n")
    if start < 0:
        at = text.find(f"\n{before}\n") if before else -1
        if at >= 0:
            return text[: at + 1] + block + "\n" + text[at + 1 :]
        return text.rstrip("\n") + "\n\n" + block
    end = text.find("\n## ", start + 1)
    return text[: start + 1] + block + ("\n" + text[end + 1 :] if end >= 0 else "")


def page(
    runs: dict[str, Path],
    sweep: Path | None = None,
    realistic_full: Path | None = None,
    scaling: Path | None = None,
    dagger: tuple = (),
    ilc: tuple = (),
    gain_search: tuple = (),
    loop_pi: tuple = (),
    curved_passes: Path | None = None,
    curved: Path | None = None,
    curved_ilc: Path | None = None,
    overview: tuple = (),
) -> str:
    reports = {name: _read_report(run) for name, run in runs.items()}
    cmd = " ".join(f"--{name} {run}" for name, run in runs.items()) + (f" --sweep {sweep}" if sweep else "")
    cmd += f" --realistic-full {realistic_full}" if realistic_full else ""
    cmd += f" --scaling {scaling}" if scaling else ""
    cmd += (" --ilc " + " ".join(str(d) for d in ilc)) if ilc else ""
    cmd += "".join(f" --dagger {d}" for d in dagger)
    cmd += (" --gain-search " + " ".join(str(d) for d in gain_search)) if gain_search else ""
    cmd += (" --loop-pi " + " ".join(str(d) for d in loop_pi)) if loop_pi else ""
    cmd += f" --curved-passes {curved_passes}" if curved_passes else ""
    cmd += f" --curved {curved}" if curved else ""
    cmd += f" --curved-ilc {curved_ilc}" if curved_ilc else ""
    cmd += (" --overview " + " ".join(str(d) for d in overview)) if overview else ""
    L = [
        "# Measured results\n",
        f"Generated by `python analysis/results_md.py {cmd} --out docs/results.md` from the runs' "
        'report.json and ablation.json; the "before the fix" columns are the reproduction before '
        "issue 16's fixes (a fake force error in every episode's first sample, two samples of loop "
        "delay), quoted from [results_before_issue16.md](results_before_issue16.md). How each "
        "variant was measured and what the investigations found: [experiments.md](experiments.md).\n",
        "Force RMSE: the normal force against F_expected's normal part, mean over the 4 held-out "
        "environments. Training errors: the trainer's normalised MSE (teacher-forced, the paper's "
        "training curve); validation: free-running on the held-out training episodes; 1.0 = "
        "predicting zero.\n",
        "## The reproduction at the paper's settings\n",
        *headline(reports),
        "",
    ]
    for name, r in reports.items():
        t = r.get("timings_s") or {}
        if t:
            L.append(
                f"{name} run time: "
                + ", ".join(f"{k} {v:.0f} s" for k, v in t.items() if isinstance(v, (int, float)))
                + ".\n"
            )
    L.append(
        "Stage times are wall times as measured, on the machine as it was (other jobs may have "
        "shared its 2 cores); docs/performance.md has the quiet-machine benchmarks.\n"
    )
    L.append("## Training seeds and variants\n")
    for name, run in runs.items():
        L += ablations(name, run)
    if sweep is not None:
        L += sweep_section(sweep, realistic_full)
    if scaling is not None:
        L += scaling_section(scaling)
    if overview:
        L += overview_section(list(overview))
    if ilc:
        L += ilc_section(list(ilc))
    if dagger:
        L += closed_loop_section(list(dagger))
    if gain_search:
        L += gain_search_section(list(gain_search))
    if loop_pi:
        L += gain_search_section(list(loop_pi), LOOP_PI_HEADER)
    if curved_passes is not None or curved is not None or curved_ilc is not None:
        L += curved_section(curved_passes, curved, curved_ilc)
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="write docs/results.md from reproduction runs")
    p.add_argument("--quick", type=Path, default=None, help="the quick run directory (runs/demo)")
    p.add_argument("--full", type=Path, default=None, help="the full run directory (runs/full)")
    p.add_argument("--sweep", type=Path, default=None, help="a drake-polish sweep directory (runs/sweep_quick)")
    p.add_argument(
        "--realistic-full", type=Path, default=None, help="with --sweep: the full reproduction on realistic.yaml"
    )
    p.add_argument("--scaling", type=Path, default=None, help="a drake-polish scaling directory")
    p.add_argument("--dagger", type=Path, nargs="+", default=(), help="drake-polish dagger directories")
    p.add_argument("--ilc", type=Path, nargs="+", default=(), help="`drake-polish ilc --run` OUT directories")
    p.add_argument(
        "--gain-search", type=Path, nargs="+", default=(), help="drake-polish gain-search directories (seeds)"
    )
    p.add_argument(
        "--loop-pi", type=Path, nargs="+", default=(), help="drake-polish gain-search --integral directories (seeds)"
    )
    p.add_argument(
        "--overview",
        type=Path,
        nargs="+",
        default=(),
        help="every closed-loop study (gain-search and dagger directories): one table before the ILC ceiling",
    )
    p.add_argument("--curved-passes", type=Path, default=None, help="experiments/curved_passes.py's passes.json")
    p.add_argument("--curved", type=Path, default=None, help="the quick reproduction on curved_convex.yaml")
    p.add_argument("--curved-ilc", type=Path, default=None, help="`drake-polish ilc --run` on it: the OUT directory")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    runs = {k: v for k, v in (("quick", args.quick), ("full", args.full)) if v is not None}
    curved = (args.curved_passes, args.curved, args.curved_ilc)
    alone = (args.scaling, args.ilc, args.dagger, args.gain_search, args.loop_pi, args.overview)
    if not runs and (any(curved) or any(alone)):
        # Those sections alone, in place in an existing page (the other runs' kept as they are).
        if not args.out.is_file():
            raise InputError(args.out, "no page to update: give --quick/--full to write one")
        text = args.out.read_text()
        if args.scaling:
            text = replace_section(text, SCALING_HEADER, scaling_section(args.scaling))
        if args.ilc:
            text = replace_section(text, ILC_HEADER, ilc_section(list(args.ilc)), before=DAGGER_HEADER)
        if args.overview:
            text = replace_section(text, OVERVIEW_HEADER, overview_section(list(args.overview)), before=ILC_HEADER)
        if args.dagger:
            text = replace_section(text, DAGGER_HEADER, closed_loop_section(list(args.dagger)))
        if args.gain_search:
            text = replace_section(text, GAIN_HEADER, gain_search_section(list(args.gain_search)))
        if args.loop_pi:
            text = replace_section(text, LOOP_PI_HEADER, gain_search_section(list(args.loop_pi), LOOP_PI_HEADER))
        if any(curved):
            text = replace_section(text, CURVED_HEADER, curved_section(*curved))
        write_text(args.out, text)
        print(args.out)
        return 0
    if not runs:
        raise InputError(
            "--quick/--full",
            "give at least one run directory (or only --scaling, --ilc, --dagger, --gain-search, --loop-pi, --overview, "
            "--curved-passes, --curved, --curved-ilc)",
        )
    write_text(
        args.out,
        page(
            runs,
            args.sweep,
            args.realistic_full,
            args.scaling,
            tuple(args.dagger),
            tuple(args.ilc),
            tuple(args.gain_search),
            tuple(args.loop_pi),
            *curved,
            tuple(args.overview),
        ),
    )
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(exit_code("results_md.py", main))
