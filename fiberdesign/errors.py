"""Exceptions of fiberdesign.

All errors derive from :class:`FiberDesignError`, so a caller can catch the
project's failures without catching programming errors.
"""

from __future__ import annotations

import reprlib

# A value shown in an error is cut short: a file can hold a string of a million characters or a list nested
# a thousand deep, and the message must stay one line (reprlib bounds the depth, so no RecursionError either).
_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother, _SHORT.maxlist, _SHORT.maxdict = 2, 80, 80, 4, 4


def short_repr(value: object) -> str:
    """``repr(value)`` at most about 80 characters long and two levels deep, on one line."""
    return _SHORT.repr(value).replace("\n", "\\n")


def one_line(text: str, limit: int = 160) -> str:
    """``text`` as one printable line (control characters escaped, cut at ``limit`` characters): parts of
    a message that can hold what a file said, such as a key's name."""
    if not text.isprintable():
        text = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class FiberDesignError(Exception):
    """Base class of every error raised on purpose by fiberdesign."""


class InputError(FiberDesignError, ValueError):
    """A scene, option or file value breaks a constraint.

    The message follows one template, ``"<Class>.<field> must be
    <constraint>; got <value>"``, and is raised before any engine starts.
    """

    def __init__(self, where: str, constraint: str, value: object, hint: str = ""):
        self.where = where
        self.constraint = constraint
        self.value = value
        self.hint = hint
        message = f"{one_line(where)} must be {one_line(constraint, 400)}; got {short_repr(value)}"
        if hint:
            message += f" ({one_line(hint, 400)})"
        super().__init__(message)


class EngineError(FiberDesignError, RuntimeError):
    """The simulation engine (LAMMPS) is missing, cannot start, or failed.

    The message says why and what to install or where the log is.
    """


class SimulationUnstable(FiberDesignError, RuntimeError):
    """A run became numerically unstable and was stopped.

    Attributes
    ----------
    step : int
        Time step (LAMMPS step counter) at or before which it was detected.
    cause : str
        What was seen (NaN positions, runaway kinetic energy, bond strain...).
    remedy : str
        The change most likely to cure it.
    """

    def __init__(self, step: int, cause: str, remedy: str, log_path: str | None = None):
        self.step = step
        self.cause = cause
        self.remedy = remedy
        self.log_path = log_path
        message = f"simulation unstable at step {step}: {cause}. Remedy: {remedy}"
        if log_path:
            message += f" (LAMMPS log: {log_path})"
        super().__init__(message)
