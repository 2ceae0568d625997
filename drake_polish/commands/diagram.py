"""drake-polish diagram: the closed polishing loop as a picture (Drake's GetGraphvizString,
rendered by Graphviz's `dot` for .svg/.png/.pdf; a .dot file needs no Graphviz)."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

from drake_polish.commands import add_scenario_arguments, scenario_from_args
from drake_polish.errors import InputError

HELP = "draw the closed loop (Graphviz) to FILE.svg (or .png, .pdf, .dot)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--out", required=True, metavar="FILE", help="FILE.svg, .png, .pdf or .dot")
    parser.add_argument(
        "--skill",
        default=None,
        metavar="DIR",
        help="skill directory (default: a skill fitted to the demonstrator's path, no simulation)",
    )
    parser.add_argument(
        "--feedback", default="none", metavar="none|FILE", help="draw with a feedback model in the coupling slot"
    )
    parser.add_argument("--depth", type=int, default=1, help="Graphviz max_depth (default 1)")
    parser.add_argument("--loggers", action="store_true", help="draw the log sinks too")


def run(args: argparse.Namespace) -> int:
    from drake_polish.fileio import atomic_path, write_text
    from drake_polish.sim.closed_loop import build_polishing_diagram, drawing_skill

    out = Path(args.out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("svg", "png", "pdf", "dot"):
        raise InputError(out, "the file must end in .svg, .png, .pdf or .dot")
    scenario = scenario_from_args(args)
    if args.skill is not None:
        from drake_polish.dmp import load_skill

        skill = load_skill(args.skill)
    else:
        skill = drawing_skill(scenario)
    feedback = None
    if args.feedback != "none":
        from drake_polish.feedback import load_feedback

        feedback = load_feedback(args.feedback)
    diagram, _ = build_polishing_diagram(scenario, skill, feedback, loggers=args.loggers)
    dot = diagram.GetGraphvizString(max_depth=args.depth)
    if fmt == "dot":
        write_text(out, dot)
    else:
        exe = shutil.which("dot")
        if exe is None:
            raise InputError(
                "dot",
                f"Graphviz is not installed (apt-get install graphviz); write {out.with_suffix('.dot').name} instead",
            )
        with atomic_path(out) as tmp:
            subprocess.run([exe, f"-T{fmt}", "-o", str(tmp)], input=dot.encode(), check=True)
    print(out)
    return 0
