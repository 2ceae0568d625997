"""drake-polish: the command line. Each subcommand lives in drake_polish/commands/<name>.py
and exposes HELP, add_arguments(parser) and run(args) -> exit code.

A bad input (InputError) ends the command with exit code 2 and one line naming the file and
the problem, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from drake_polish import __version__
from drake_polish.errors import InputError
from drake_polish.study.tasks import shared_pool

# Subcommand name -> module in drake_polish.commands. Add a line to add a command.
COMMANDS = {
    "press": "press",
    "train": "train",
    "collect": "collect",
    "import-rtde": "import_rtde",
    "reproduce": "reproduce",
    "demonstrate": "demonstrate",
    "simulate": "simulate",
    "diagram": "diagram",
    "bench": "bench",
    "sweep": "sweep",
    "ilc": "ilc",
    "scaling": "scaling",
    "dagger": "dagger",
    "gain-search": "gain_search",
}


class _OneLineParser(argparse.ArgumentParser):
    """argparse's usage errors as one line (exit code 2), like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="drake-polish",
        description="Learned force-feedback polishing skills (PMDRNN/PMNN + Cartesian DMP) in Drake.",
    )
    parser.add_argument("--version", action="version", version=f"drake_polish {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"drake_polish.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with shared_pool():  # a command's stages share their local workers (study.tasks)
            return int(args._run(args) or 0)
    except InputError as err:
        print(f"drake-polish {args.command}: error: {err}", file=sys.stderr)
        return 2
    except FloatingPointError as err:  # a training that diverged: a result of its settings, not a bug
        print(f"drake-polish {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"drake-polish {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
