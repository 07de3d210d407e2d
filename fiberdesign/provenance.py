"""How a record names the command that made it: the one rule every run, model, study and benchmark record uses.

A recorded command is what a user would type again, from the repository's root, to make the record again:
``fiberdesign run scene.toml --out 'my runs'`` or ``python benchmarks/overhead.py --loading 30``, each
argument quoted by :func:`shlex.join` (so a path with a space reads back as one argument).
"""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Iterable


def cli_command(argv: Iterable[str]) -> str:
    """The ``fiberdesign`` command line of ``argv`` (the arguments after the program's name)."""
    return shlex.join(["fiberdesign", *argv])


def script_command(argv: list[str] | None = None, *, leave_out: Iterable[str] = ()) -> str:
    """The ``python`` command line that ran this script (``sys.argv`` unless ``argv``): its path relative to
    the working directory when it lies inside it, its arguments without the flags in ``leave_out`` (flags of
    no value, such as ``--tables-only``, that change how a record is written, not what it holds)."""
    argv = sys.argv if argv is None else argv
    script, skipped = argv[0], set(leave_out)
    relative = os.path.relpath(os.path.abspath(script))
    if not relative.startswith(os.pardir):
        script = relative
    return shlex.join(["python", script, *(a for a in argv[1:] if a not in skipped)])
