"""User-facing errors: one exception type the CLI turns into exit code 2 and one line."""

from __future__ import annotations

import os
import sys


class InputError(ValueError):
    """A bad input a user gave (file, key or value), with where it came from.

    str(err) is the one line the CLI prints: "<source>: <key>: <problem>".
    It subclasses ValueError so library callers can catch the ordinary type.
    """

    def __init__(self, source: str | os.PathLike | None, problem: str, key: str | None = None):
        self.source = None if source is None else str(source)
        self.key = key
        self.problem = problem
        parts = [p for p in (self.source, key, problem) if p]
        super().__init__(": ".join(parts))

    def __reduce__(self):
        # The default rebuilds from self.args (the one joined line), which this __init__
        # cannot take: unpickling would fail, and a ProcessPoolExecutor whose worker raised
        # one breaks for every episode. Rebuild from the constructor's own arguments, and
        # keep the instance's other attributes (e.g. __notes__).
        state = {k: v for k, v in self.__dict__.items() if k not in ("source", "problem", "key")}
        return type(self), (self.source, self.problem, self.key), state or None


def exit_code(name: str, run, argv=None) -> int:
    """run(argv)'s exit code, or 2 with "<name>: error: <the problem>" on stderr for an
    InputError: the analysis scripts' `main`."""
    try:
        return run(argv)
    except InputError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
