"""Fuzz the ``fiberdesign`` command line: every case ends in the project's own error or a valid answer.

The issue's goal: generated scene files, CLI arguments for ``scene check``, ``check``, ``envelope``,
``run --out``, ``flow --name`` and sampling plans, each ending in the project's own error or a valid
answer, never a traceback or a hang (each case under a time limit).

How one case runs
-----------------
A case is an argv list plus the files it needs, written into a fresh folder (the case's *root*). It runs
in a child forked from this process, which has already imported the CLI and its heavy dependencies, so
that a case costs milliseconds rather than a second of imports. The child redirects stdout/stderr to
files, calls ``fiberdesign.cli.main(argv)`` and always leaves with ``os._exit``: an exception escaping
``main`` is written to stderr as a traceback (exit 99), argparse's ``SystemExit`` keeps its code. The
parent kills the child (SIGKILL, its whole process group) after the wall-time limit: a C-level loop (pint
evaluating ``9**9**9``) ignores signal handlers, so only the parent can end it. ``run`` starts LAMMPS
under MPI, which must not be forked from a parent: those cases are real subprocesses with a timeout.

Outcomes: exit 0 -> valid answer; exit 1 or 2 with a last stderr line ``fiberdesign: error: ...`` (or
argparse's ``fiberdesign CMD: error: ...`` / ``usage:``) -> clean error; exit 99 or any
``Traceback (most recent call last)`` -> traceback; killed at the limit -> hang; anything else -> other.
An exit 0 for a case whose generator marked an input as physically impossible (the oracle below, written
here independently of the source) -> impossible answered. A planted user's file that is gone or changed
afterwards -> data lost; a file written or removed in the case's folder outside the command's output
folder -> wrote outside. At the end of each test tracebacks, hangs, impossible answered, data lost, wrote
outside and other must all be 0.

Environment
-----------
``FIBERDESIGN_FUZZ_EXAMPLES``      generated cases per command (default 60; envelope gets half of them and
                                   flow a third: a valid case of theirs draws a PNG, 1-2.5 s)
``FIBERDESIGN_FUZZ_RUN_EXAMPLES``  generated ``run`` cases (default 8; each starts LAMMPS, about 3 s)
``FIBERDESIGN_FUZZ_TIMEOUT``       wall-time limit of one case, s (default 10: a valid case takes < 2 s)
``FIBERDESIGN_FUZZ_REPORT``        a file to which each test appends its counts as one JSON line

``benchmarks/fuzz_cli.py`` runs the same generators with many more cases and prints the count table.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import io
import json
import math
import os
import re
import resource
import select
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402,F401  (imported before forking: a case then costs milliseconds)
import numpy  # noqa: E402,F401
import pandas  # noqa: E402,F401
import pytest  # noqa: E402
import tomli_w  # noqa: E402
from hypothesis import HealthCheck, Phase, example, given, settings  # noqa: E402
from hypothesis import seed as hypothesis_seed  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import fiberdesign.cli  # noqa: E402
import fiberdesign.surrogate.cli  # noqa: E402,F401

EXAMPLES = int(os.environ.get("FIBERDESIGN_FUZZ_EXAMPLES", "60"))
RUN_EXAMPLES = int(os.environ.get("FIBERDESIGN_FUZZ_RUN_EXAMPLES", "8"))
TIMEOUT = float(os.environ.get("FIBERDESIGN_FUZZ_TIMEOUT", "10"))
# a `run` case is a real LAMMPS run (3-4 s on an idle machine): on a loaded one it took 10 s, so it gets 30 s
# before it counts as a hang (a hang never ends, so the longer limit still finds one)
RUN_TIMEOUT = float(os.environ.get("FIBERDESIGN_FUZZ_RUN_TIMEOUT", "30"))
MEMORY_HEADROOM = 3 << 30  # bytes a forked case may map beyond what the parent has (a huge grid fails fast)
TRACEBACK = "Traceback (most recent call last)"
ROOT = "@@CASE@@"  # placeholder for the case's folder (absolute) in argv and in the files a case writes
COLUMNS = ("tried", "clean", "valid", "traceback", "hang", "impossible", "data_lost", "outside", "other")
FAILURES = ("traceback", "hang", "impossible", "data_lost", "outside", "other")
HEADERS = {"tried": "tried", "clean": "clean errors", "valid": "valid answers", "traceback": "tracebacks",
           "hang": "hangs", "impossible": "impossible answered", "data_lost": "data lost",
           "outside": "wrote outside", "other": "other"}


# ---------------------------------------------------------------------------------------------- the oracle
# Units with their factor to SI, by kind; written here, not taken from the source.
UNITS = {
    "length": [("m", 1.0), ("mm", 1e-3), ("cm", 1e-2), ("in", 0.0254), ("ft", 0.3048), ("um", 1e-6)],
    "density": [("kg/m**3", 1.0), ("g/L", 1.0), ("g/cm**3", 1e3), ("kg/m^3", 1.0), ("lb/ft**3", 16.01846337)],
    "loading": [("g/L", 1.0), ("kg/m**3", 1.0), ("mg/mL", 1.0), ("lb/gal", 119.8264273)],
    "viscosity": [("cP", 1e-3), ("Pa*s", 1.0), ("mPa*s", 1e-3), ("poise", 0.1), ("Pa s", 1.0)],
    "pressure": [("MPa", 1e6), ("Pa", 1.0), ("kPa", 1e3), ("GPa", 1e9), ("psi", 6894.757293)],
    "mass_flow_rate": [("kg/s", 1.0), ("g/s", 1e-3), ("kg/min", 1 / 60), ("lb/s", 0.45359237)],
    "time": [("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("min", 60.0)],
    "surface_energy": [("J/m**2", 1.0), ("mJ/m**2", 1e-3), ("N/m", 1.0), ("erg/cm**2", 1e-3)],
    "dimensionless": [("", 1.0)],
}
DIMENSION = {"length": "L", "density": "M/L3", "loading": "M/L3", "viscosity": "M/LT", "pressure": "M/LT2",
             "mass_flow_rate": "M/T", "time": "T", "surface_energy": "M/T2", "dimensionless": "1"}
GARBAGE_UNITS = ["parsecs/fortnight", "g/L/", "**", "kg/s)", "(", "$", "\U0001f642", "nan", "'", "\\", "e",
                 "1e", "m/", "/", "gL", "kilo", "%", "\u00b0", "g/L g/L", "cP cP", "furlong", "__import__",
                 "g/L # comment", "m; rm -rf", "\u00b5m", "m\u00b2"]
# Magnitude texts pint may evaluate, with the value they stand for (nan: none).
EXPRESSIONS = [("9**9**9", math.inf), ("2**64**2", math.inf), ("10**400", math.inf), ("1e999", math.inf),
               ("-1e999", -math.inf), ("2**10", 1024.0), ("3*4", 12.0), ("(2+3)", 5.0), ("1/0", math.nan),
               ("0/0", math.nan), ("2**0.5", 2**0.5), ("1e-999", 0.0), ("-(5)", -5.0), ("10**-3", 1e-3),
               ("9**9", 9.0**9), ("1_000", 1000.0), ("0x10", 16.0), ("+5", 5.0), (".5", 0.5), ("5.", 5.0),
               ("inf", math.inf), ("-inf", -math.inf), ("nan", math.nan), ("NaN", math.nan),
               ("Infinity", math.inf)]
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, -5.0, 1e308, -1e308, 1e-308, 5e-324, 1e300,
                  1.7976931348623157e308, 1e-30, 1.0, 2.0**53]

# The design variables of check, envelope and plans: kind, rule and a typical SI range for valid answers.
VARIABLE_KIND = {"loading": "loading", "stiffness": "pressure", "rate": "mass_flow_rate",
                 "viscosity": "viscosity", "cohesion": "surface_energy", "fiber_length": "length",
                 "restriction_diameter": "length"}
VARIABLE_RULE = {"loading": "loading", "stiffness": "positive", "rate": "positive", "viscosity": "positive",
                 "cohesion": "nonnegative", "fiber_length": "positive", "restriction_diameter": "positive"}
VARIABLE_TYPICAL = {"loading": (2.0, 30.0), "stiffness": (1e6, 5e7), "rate": (0.1, 2.0),
                    "viscosity": (0.01, 0.2), "cohesion": (0.0, 100.0), "fiber_length": (0.006, 0.025),
                    "restriction_diameter": (0.004, 0.012)}
VARIABLE_NAMES = list(VARIABLE_KIND)
FIBER_DIAMETER, FIBER_LENGTH, FIBER_DENSITY = 1.6e-3, 0.015, 1400.0  # the default fiber (Table 4)


def packing_limit(length: float = FIBER_LENGTH, diameter: float = FIBER_DIAMETER,
                  density: float = FIBER_DENSITY) -> float:
    """Loading, kg/m^3, at the random packing limit of rods: min(0.64, 5.4 d/L) x fiber density (Philipse)."""
    return min(0.64, 5.4 * diameter / length) * density


def rule_breach(rule, si) -> str | None:
    """Why the SI value ``si`` breaks ``rule`` (None: it does not, or the value is unknown)."""
    if si is None:
        return None
    if isinstance(rule, tuple) and rule[0] == "choice":
        return None if si in rule[1] else f"not one of {', '.join(rule[1])}"
    if isinstance(si, bool) or not isinstance(si, (int, float)):
        return None
    if isinstance(rule, tuple) and rule[0] == "int":
        if not ((isinstance(si, int) or math.isfinite(si)) and si >= rule[1]):
            return f"{_short(si)} < {rule[1]}"
        return None
    if isinstance(si, int) and abs(si) > 1e308:  # beyond any float
        return f"not finite ({_short(si)})"
    if not math.isfinite(si):
        return f"not finite ({si!r})"
    checks = {"positive": (si > 0, "<= 0"), "nonnegative": (si >= 0, "< 0"), "loading": (si >= 0, "< 0"),
              "fraction": (0 < si <= 1, "outside (0, 1]"), "unit_interval": (0 <= si <= 1, "outside [0, 1]"),
              "poisson": (-1 < si < 0.5, "outside (-1, 0.5)")}
    ok, what = checks.get(rule, (True, ""))
    return None if ok else f"{si!r} {what}"


# Most cases are valid but for one generated input ("one wild"): those find an impossible value that is
# answered; some are valid throughout ("tame"), some wild throughout.
MODES = st.sampled_from(["tame", "one wild", "one wild", "one wild", "wild", "wild"])


def wild_flags(draw, mode: str, n: int) -> list[bool]:
    """Which of ``n`` inputs are drawn wild in ``mode``."""
    if mode == "wild":
        return [True] * n
    j = draw(st.integers(0, max(0, n - 1))) if mode == "one wild" and n else -1
    return [i == j for i in range(n)]


@dataclasses.dataclass
class Quantity:
    """A generated value: its text (or TOML value), its SI value when known, why it is impossible."""

    value: object
    si: float | None = None
    why: str | None = None  # set for a known wrong dimension


def _typical_text(draw, kind, low, high):
    si = draw(st.floats(low, high)) if low < high else low
    unit, factor = draw(st.sampled_from(UNITS[kind]))
    magnitude = float(f"{si / factor:.6g}")
    sep = draw(st.sampled_from([" ", "", "  "])) if unit else ""
    return Quantity(f"{magnitude:.6g}{sep}{unit}", magnitude * factor)


@st.composite
def quantity_texts(draw, kind: str, typical: tuple[float, float], wild: bool = True):
    """A value as a CLI user types it: magnitude and unit, right, wrong or garbage (a Quantity)."""
    if not wild:
        return _typical_text(draw, kind, *typical)
    branch = draw(st.sampled_from(["typical"] * 6 + ["edge"] * 3 + ["float"] * 2 + [
        "expression", "garbage unit", "wrong unit", "bare", "text", "long"]))
    if branch == "typical":
        return _typical_text(draw, kind, *typical)
    if branch in ("edge", "float", "expression"):
        if branch == "expression":
            text, magnitude = draw(st.sampled_from(EXPRESSIONS))
        else:
            magnitude = draw(st.sampled_from(SPECIAL_FLOATS) if branch == "edge" else st.floats())
            text = draw(st.sampled_from([repr(magnitude), f"{magnitude:g}", f"{magnitude:.17g}"]))
        unit, factor = draw(st.sampled_from(UNITS[kind]))
        sep = draw(st.sampled_from([" ", ""])) if unit else ""
        if kind == "dimensionless" and not unit:
            sep = ""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            si = magnitude * factor
        return Quantity(f"{text}{sep}{unit}", si)
    if branch == "garbage unit":
        base = _typical_text(draw, kind, *typical).value.split(" ")[0]
        unit = draw(st.one_of(st.sampled_from(GARBAGE_UNITS), st.text(max_size=12)))
        return Quantity(f"{base} {unit}")
    if branch == "wrong unit":
        others = [u for k, units in UNITS.items() if DIMENSION[k] != DIMENSION[kind] for u, _ in units if u]
        unit = draw(st.sampled_from(others))
        magnitude = draw(st.sampled_from([1.0, 12.0, 0.5, 60.0]))
        return Quantity(f"{magnitude:g} {unit}", why=f"unit {unit!r} is not a {kind.replace('_', ' ')}")
    if branch == "bare":  # a number without a unit is SI, and refused far outside a known range: not judged here
        return Quantity(repr(draw(st.floats(allow_nan=False, allow_infinity=False))))
    if branch == "text":
        return Quantity(draw(st.text(max_size=30)))
    long = draw(st.sampled_from(["9" * 5000 + " m", "m" * 5000, "1 " + "m*" * 2000 + "m", "(" * 3000 + "1",
                                 "0." + "0" * 10000 + "1", "1" + " " * 10000 + "g/L", "-" * 5000 + "1"]))
    si = None
    if long.startswith("9" * 10):
        si = math.inf  # a 5000-digit magnitude: no finite value
    return Quantity(long, si)


def variable_reasons(values: dict[str, Quantity]) -> list[str]:
    """Why a set of design-variable values is impossible (empty: it is not known to be)."""
    reasons = []
    for name, q in values.items():
        if q.why:
            reasons.append(f"{name}: {q.why}")
        elif (why := rule_breach(VARIABLE_RULE[name], q.si)) is not None:
            reasons.append(f"{name} = {q.value!r}: {why}")
    loading = values.get("loading")
    if loading is not None and loading.si is not None and math.isfinite(loading.si):
        length = values.get("fiber_length")
        L = length.si if length is not None else FIBER_LENGTH
        if L is not None and math.isfinite(L) and L > 0 and loading.si >= packing_limit(L):
            reasons.append(f"loading {loading.si:g} kg/m^3 >= the packing limit {packing_limit(L):.4g} kg/m^3")
    return reasons


# ------------------------------------------------------------------------------------------------ cases
@dataclasses.dataclass
class Case:
    command: str  # row of the count table
    argv: list[str]
    files: dict = dataclasses.field(default_factory=dict)  # path in the case's folder -> bytes, or None: a folder
    impossible: list = dataclasses.field(default_factory=list)  # why the oracle knows the input impossible
    cwd: str = "."  # working directory, in the case's folder
    out: str | None = None  # folder (from cwd) the command may write into; None: nowhere
    keep: dict = dataclasses.field(default_factory=dict)  # user's files (path -> bytes) that must survive
    spawn: bool = False  # a real subprocess (run: LAMMPS with MPI is not forked)
    stub_campaign: bool = False  # sample: the campaign's runs are not started (see plan_cases)
    check_outside: bool = True

    def show(self) -> str:
        text = "fiberdesign " + shlex.join(self.argv)
        text = text.replace(ROOT, "<case>")
        contents = [f"{p}={'<folder>' if b is None else _preview(b)}" for p, b in self.files.items()
                    if p not in self.keep]
        text += f"   [{'; '.join(contents)}]" if contents else ""
        return text.encode("utf-8", "backslashreplace").decode("utf-8")  # a name may hold lone surrogates


def _preview(data: bytes, n: int = 160) -> str:
    text = repr(data[:n]) + ("..." if len(data) > n else "")
    return text + (f" ({len(data)} bytes)" if len(data) > n else "")


@dataclasses.dataclass
class Outcome:
    kind: str
    code: int | None
    stdout: str
    stderr: str
    seconds: float
    data_lost: list = dataclasses.field(default_factory=list)
    outside: list = dataclasses.field(default_factory=list)
    trace: str = ""  # the traceback behind an internal error (the case run again with FIBERDESIGN_TRACEBACK=1)


_ERROR_LINE = re.compile(r"^(fiberdesign(?: [\w-]+)?: error: |usage: )")
# the CLI's stand-in for a traceback ("a fault of fiberdesign's own", exit 3): counted as one; the case is
# then run again with FIBERDESIGN_TRACEBACK=1 to find where it happened
_INTERNAL = re.compile(r"^fiberdesign: internal error: ", re.M)


def _progress_line(line: str) -> bool:
    # run's tqdm bar ("simulated: ...") is redrawn when the interpreter exits, after the error line
    return line.lstrip().startswith("simulated:")


def classify(code: int | None, hung: bool, stdout: str, stderr: str, impossible: bool) -> str:
    if hung:
        return "hang"
    if code == 99 or TRACEBACK in stdout or TRACEBACK in stderr or _INTERNAL.search(stderr):
        return "traceback"
    if code == 0:
        return "impossible" if impossible else "valid"
    if code in (1, 2):
        lines = [ln for ln in stderr.replace("\r", "\n").splitlines() if ln.strip() and not _progress_line(ln)]
        if lines and _ERROR_LINE.match(lines[-1]):
            return "clean"
    return "other"


@functools.lru_cache(maxsize=1)
def session_dir() -> Path:
    path = Path(tempfile.mkdtemp(prefix="fiberdesign-fuzz-"))
    parent = os.getpid()
    atexit.register(lambda: os.getpid() == parent and shutil.rmtree(path, ignore_errors=True))
    (path / "cache").mkdir()
    return path


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """Import what the commands import lazily and build pint's registry, once, before any fork."""
    import contourpy  # noqa: F401
    import skops.io  # noqa: F401
    import sklearn  # noqa: F401
    import tqdm  # noqa: F401

    import fiberdesign.timestep  # noqa: F401
    from fiberdesign import flowfield  # noqa: F401
    import fiberdesign.flowfield.plot  # noqa: F401
    import fiberdesign.surrogate.campaign  # noqa: F401
    import fiberdesign.surrogate.envelope  # noqa: F401
    import fiberdesign.surrogate.model  # noqa: F401
    import fiberdesign.surrogate.plan  # noqa: F401
    import fiberdesign.surrogate.table  # noqa: F401
    from fiberdesign.units import registry

    registry()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _child(case: Case, argv: list[str], cwd: Path, out_path: Path, err_path: Path, env: dict | None = None) -> None:
    """In the forked child: run ``main(argv)`` as the console script would, then ``os._exit``."""
    code = 98
    try:
        os.setsid()  # its own process group: the parent kills it with everything it started
        for fd, path, flags in ((0, os.devnull, os.O_RDONLY), (1, out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
                                (2, err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)):
            opened = os.open(path, flags, 0o644)
            os.dup2(opened, fd)
            os.close(opened)
        real = sys.__stdout__
        encoding = getattr(real, "encoding", None) or "utf-8"
        sys.stdin = io.TextIOWrapper(io.FileIO(0, "r", closefd=False), encoding=encoding)
        sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding=encoding,
                                      errors=getattr(real, "errors", None) or "strict")
        sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding=encoding,
                                      errors="backslashreplace", line_buffering=True)
        # warnings as the interpreter's defaults show them (pytest records them instead)
        warnings.resetwarnings()
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", category)
        warnings.showwarning = _show_warning
        try:
            with open("/proc/self/status") as status:
                vm = next(int(ln.split()[1]) * 1024 for ln in status if ln.startswith("VmSize:"))
            resource.setrlimit(resource.RLIMIT_AS, (vm + MEMORY_HEADROOM, resource.RLIM_INFINITY))
        except (OSError, StopIteration, ValueError):
            pass
        os.environ["FIBERDESIGN_CACHE"] = str(session_dir() / "cache")
        os.environ["MPLBACKEND"] = "Agg"
        os.environ.update(env or {})
        sys.argv = ["fiberdesign", *argv]
        os.chdir(cwd)
        if case.stub_campaign:
            from fiberdesign.surrogate import campaign

            campaign.run_scenes = lambda scenes, out, **kwargs: []  # no simulation starts
        try:
            code = fiberdesign.cli.main(argv)
            code = 0 if code is None else code if isinstance(code, int) else 97
        except SystemExit as err:
            if err.code is None or isinstance(err.code, int):
                code = err.code or 0
            else:
                print(err.code, file=sys.stderr)
                code = 1
        except BaseException:  # noqa: BLE001  (whatever escapes main is the finding)
            sys.stderr.write(traceback.format_exc())
            code = 99
        try:
            sys.stdout.flush()
        except BaseException:  # noqa: BLE001
            sys.stderr.write(traceback.format_exc())
            code = 99
        sys.stderr.flush()
    except BaseException:  # noqa: BLE001
        try:
            os.write(2, traceback.format_exc().encode("utf-8", "backslashreplace"))
        except BaseException:  # noqa: BLE001
            pass
        code = 98
    finally:
        os._exit(code if 0 <= code < 256 else 97)


def _wait_or_kill(pid: int, timeout: float) -> tuple[int | None, bool]:
    """(exit code, hung): the child's exit code, or SIGKILL to its process group after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    try:
        pidfd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        pidfd = None
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                code = os.waitstatus_to_exitcode(status)
                hung = False
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                _kill_group(pid)
                os.waitpid(pid, 0)
                code, hung = None, True
                break
            if pidfd is not None:
                select.select([pidfd], [], [], remaining)
            else:
                time.sleep(min(0.005, remaining))
    finally:
        if pidfd is not None:
            os.close(pidfd)
    _kill_group(pid)  # whatever the case started and left behind
    return code, hung


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _tree(root: Path, skip: Path | None) -> dict[str, tuple]:
    """Every entry under ``root`` but ``skip`` and what is inside it: path -> (size, mtime) or 'dir'."""
    skip = os.path.normpath(skip) if skip is not None else None
    entries = {}
    for folder, dirs, files in os.walk(root):
        if skip is not None and (folder == skip or folder.startswith(skip + os.sep)):
            dirs[:] = []
            continue
        for name in dirs:
            path = os.path.join(folder, name)
            if path != skip:
                entries[os.path.relpath(path, root)] = "dir"
        for name in files:
            path = os.path.join(folder, name)
            if path == skip:
                continue
            try:
                info = os.lstat(path)
                entries[os.path.relpath(path, root)] = (info.st_size, info.st_mtime_ns)
            except OSError:
                pass
    return entries


def _read(path: Path, limit: int = 200_000) -> str:
    """The file's text; of a long one (a RecursionError's traceback) its start and its end."""
    try:
        with open(path, "rb") as f:
            data = f.read(limit)
            if len(data) == limit:
                f.seek(max(limit, os.fstat(f.fileno()).st_size - limit // 4))
                data += b"\n[...]\n" + f.read()
    except OSError:
        return ""
    return data.decode("utf-8", "backslashreplace")


def _materialise(case: Case, root: Path) -> None:
    """Write the case's files (and the user's files it plants) into ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    for rel, data in {**case.files, **case.keep}.items():
        path = root / rel
        if data is None:
            path.mkdir(parents=True, exist_ok=True)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data.replace(ROOT.encode(), str(root).encode()))
    (root / case.cwd).mkdir(parents=True, exist_ok=True)


def run_case(case: Case, timeout: float = TIMEOUT) -> Outcome:
    """Run one case in a fresh folder and classify how it ended."""
    warm_up()
    base = Path(tempfile.mkdtemp(prefix="case-", dir=session_dir()))
    root = base / "root"
    out_path, err_path = base / "stdout", base / "stderr"
    argv = [a.replace(ROOT, str(root)) for a in case.argv]
    try:
        _materialise(case, root)
        cwd = root / case.cwd
        skip = os.path.normpath(cwd / case.out.replace(ROOT, str(root))) if case.out is not None else None
        before = _tree(root, skip) if case.check_outside else {}
        start = time.monotonic()
        if case.spawn:
            code, hung = _spawn(argv, cwd, out_path, err_path, timeout)
        else:
            pid = os.fork()
            if pid == 0:
                _child(case, argv, cwd, out_path, err_path)  # never returns
                os._exit(98)
            code, hung = _wait_or_kill(pid, timeout)
        seconds = time.monotonic() - start
        stdout, stderr = _read(out_path), _read(err_path)
        lost = []
        for rel, data in case.keep.items():
            path = root / rel
            try:
                if path.read_bytes() != data:
                    lost.append(f"{rel} changed")
            except OSError as err:
                lost.append(f"{rel}: {type(err).__name__}")
        outside = []
        if case.check_outside:
            after = _tree(root, skip)
            parents = {os.path.relpath(p, root) for p in Path(skip).parents} if skip is not None else set()
            outside = [f"wrote {p}" for p in sorted(after) if after[p] != before.get(p)
                       and not (after[p] == "dir" and p in parents)]  # the output folder's own parents
            outside += [f"removed {p}" for p in sorted(before) if p not in after]
        kind = classify(code, hung, stdout, stderr, bool(case.impossible))
        trace = ""
        if kind == "traceback" and TRACEBACK not in stderr and not case.spawn:
            trace = _traceback_of(case, argv, root, timeout)
        return Outcome(kind, code, stdout, stderr, seconds, lost, outside, trace)
    finally:
        shutil.rmtree(base, ignore_errors=True)


def _traceback_of(case: Case, argv: list[str], root: Path, timeout: float) -> str:
    """The traceback behind an internal error: the case run again, in a fresh copy of its files."""
    again = Path(tempfile.mkdtemp(prefix="again-", dir=session_dir()))
    try:
        folder = again / "root"
        _materialise(case, folder)
        argv = [a.replace(str(root), str(folder)) for a in argv]
        pid = os.fork()
        if pid == 0:
            _child(case, argv, folder / case.cwd, again / "stdout", again / "stderr",
                   env={"FIBERDESIGN_TRACEBACK": "1"})
            os._exit(98)
        _wait_or_kill(pid, timeout)
        return _read(again / "stderr")
    finally:
        shutil.rmtree(again, ignore_errors=True)


def _spawn(argv, cwd, out_path, err_path, timeout) -> tuple[int | None, bool]:
    env = {**os.environ, "MPLBACKEND": "Agg", "FIBERDESIGN_CACHE": str(session_dir() / "cache")}
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "fiberdesign", *argv], cwd=cwd, stdout=out, stderr=err,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        try:
            code, hung = proc.wait(timeout), False
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            proc.wait()
            code, hung = None, True
    _kill_group(proc.pid)
    return code, hung


# ------------------------------------------------------------------------------------------------ counts
_FRAME = re.compile(r'File "([^"]+)", line (\d+), in (\S+)')
_EXCEPTION_LINE = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt)\b")


def where(stderr: str) -> str:
    """The innermost frame of the project's own code in a traceback, and the exception's last line."""
    text = stderr[stderr.find(TRACEBACK):] if TRACEBACK in stderr else stderr
    text = text.split("\nException ignored", 1)[0]  # what the interpreter reports at exit comes after
    frames = _FRAME.findall(text)
    own = [f for f in frames if re.search(r"/(fiberdesign|surrogate|flowfield)/", f[0]) and "/tests/" not in f[0]]
    frame = (own or frames or [None])[-1]
    lines = [ln for ln in text.replace("\r", "\n").splitlines() if ln.strip() and not _progress_line(ln)]
    errors = [ln for ln in lines if _EXCEPTION_LINE.match(ln)]
    last = (errors or lines or [""])[-1]
    at = ""
    if frame is not None:
        path = frame[0]
        for package in ("fiberdesign/", "surrogate/", "flowfield/"):
            if f"/{package}" in path:
                path = package + path.rsplit(f"/{package}", 1)[1]
                break
        at = f"{path}:{frame[1]} ({frame[2]})"
    return f"{at}: {last[:200]}" if at else last[:200]


class Tally:
    """Counts of one command's cases and the failing ones."""

    def __init__(self, command: str):
        self.command = command
        self.counts = dict.fromkeys(COLUMNS, 0)
        self.failures: list[dict] = []
        self.seconds = 0.0

    def add(self, case: Case, outcome: Outcome) -> None:
        self.counts["tried"] += 1
        self.counts[outcome.kind] += 1
        self.seconds += outcome.seconds
        kinds = [outcome.kind] if outcome.kind in FAILURES else []
        if outcome.data_lost:
            self.counts["data_lost"] += 1
            kinds.append("data_lost")
        if outcome.outside:
            self.counts["outside"] += 1
            kinds.append("outside")
        if not kinds:
            return
        tail = [ln[:300] for ln in outcome.stderr.replace("\r", "\n").strip().splitlines()[-4:]]
        detail = {"traceback": where(outcome.trace or outcome.stderr), "hang": f"killed after {outcome.seconds:.1f} s",
                  "impossible": "; ".join(case.impossible)[:300], "other": f"exit {outcome.code}"}
        self.failures.append({
            "kinds": kinds, "case": case.show()[:600], "exit": outcome.code, "seconds": round(outcome.seconds, 3),
            "why": detail.get(kinds[0], ""), "data_lost": outcome.data_lost[:5], "outside": outcome.outside[:5],
            "stderr_tail": tail})

    @property
    def failed(self) -> int:
        return sum(self.counts[k] for k in FAILURES)

    def distinct(self) -> list[dict]:
        """One failing case per cause (kind and where it went wrong)."""
        seen, out = set(), []
        for f in self.failures:
            key = (tuple(f["kinds"]), re.sub(r"\d+(\.\d+)?", "#", f["why"] if f["kinds"][0] != "hang" else
                                              f["case"].split("   [")[0][:40]),
                   tuple(re.sub(r"\s.*", "", x) for x in f["data_lost"] + f["outside"])[:1])
            if key not in seen:
                seen.add(key)
                out.append(f)
        return out

    def message(self, n: int = 8) -> str:
        lines = [f"{self.command}: {self.failed} failing of {self.counts['tried']} cases "
                 f"({', '.join(f'{HEADERS[k]} {self.counts[k]}' for k in FAILURES if self.counts[k])}); "
                 f"first distinct causes:"]
        for f in self.distinct()[:n]:
            lines.append(f"- [{'+'.join(f['kinds'])}] {f['case']}")
            if f["why"]:
                lines.append(f"    {f['why']}")
            for x in f["data_lost"] + f["outside"]:
                lines.append(f"    {x}")
            for ln in f["stderr_tail"][-3:]:
                lines.append(f"    | {ln}")
        return "\n".join(lines)

    def as_dict(self, failures: int = 20) -> dict:
        return {"command": self.command, **self.counts, "seconds": round(self.seconds, 2),
                "failures": self.distinct()[:failures]}


def table(tallies: list[Tally]) -> str:
    """The count table: one row per command (and a total)."""
    rows = [[t.command, *(str(t.counts[k]) for k in COLUMNS)] for t in tallies]
    if len(tallies) > 1:
        rows.append(["total", *(str(sum(t.counts[k] for t in tallies)) for k in COLUMNS)])
    heads = ["command", *(HEADERS[k] for k in COLUMNS)]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads)]
    fmt = "  ".join("{:<%d}" % widths[0] if i == 0 else "{:>%d}" % w for i, w in enumerate(widths))
    return "\n".join([fmt.format(*heads), *(fmt.format(*r) for r in rows)])


def fuzz(command: str, examples: int | None = None, timeout: float | None = None, seed: int | None = None,
         explicit: bool = True) -> Tally:
    """Run ``examples`` generated cases (and the explicit examples) of one command; their counts."""
    strategy, examples_of, default = FAMILIES[command]
    examples = default() if examples is None else examples
    timeout = TIMEOUT if timeout is None else timeout
    tally = Tally(command)

    def one(case):
        tally.add(case, run_case(case, timeout))

    test = one
    if explicit:
        for case in reversed(examples_of()):
            test = example(case=case)(test)
    test = given(case=strategy())(test)
    test = settings(max_examples=max(1, examples), deadline=None, derandomize=seed is None, database=None,
                    phases=[Phase.explicit, Phase.generate] if explicit else [Phase.generate],
                    suppress_health_check=list(HealthCheck), print_blob=False)(test)
    if seed is not None:
        test = hypothesis_seed(seed)(test)
    test()
    return tally


def finish(tally: Tally) -> None:
    """Print the counts, append them to $FIBERDESIGN_FUZZ_REPORT, and fail on any failing case."""
    print(f"\n{table([tally])}\n({tally.seconds:.1f} s in the cases)")
    report = os.environ.get("FIBERDESIGN_FUZZ_REPORT")
    if report:
        with open(report, "a") as f:
            f.write(json.dumps(tally.as_dict()) + "\n")
    assert tally.failed == 0, tally.message()


# ---------------------------------------------------------------------------------------------- scenes
# The scene's fields as the documentation (fiberdesign/scene.py docstrings) states them: kind, rule, default.
SCENE_FIELDS = {
    "fiber": {"length": ("length", "positive", 0.015), "diameter": ("length", "positive", 1.6e-3),
              "spheres": ("int", ("int", 1), 10), "density": ("density", "positive", 1400.0),
              "youngs_modulus": ("pressure", "positive", 3.7e6), "contact_modulus": ("pressure", "positive", 1e8),
              "poisson_ratio": ("dimensionless", "poisson", 0.35),
              "friction": ("dimensionless", "nonnegative", 0.61),
              "restitution": ("dimensionless", "fraction", 0.5),
              "wall_friction": ("dimensionless", "nonnegative", 0.35),
              "wall_restitution": ("dimensionless", "fraction", 0.01),
              "cohesion": ("surface_energy", "nonnegative", 0.0),
              "stiffness_calibration": ("dimensionless", "positive", 1.0)},
    "fluid": {"density": ("density", "positive", 923.0), "viscosity": ("viscosity", "positive", 0.06)},
    "geometry": {"pipe_diameter": ("length", "positive", 0.0254),
                 "restriction_diameter": ("length", "positive", 0.00635),
                 "length": ("length", "positive", 0.1397), "taper_length": ("length", "positive", 0.02),
                 "throat_length": ("length", "positive", 0.01)},
    "operation": {"mass_flow_rate": ("mass_flow_rate", "positive", 1.0),
                  "fiber_loading": ("loading", "positive", 17.0), "injection_time": ("time", "positive", 1.0),
                  "injection_mode": ("choice", ("choice", ("dispersed", "flocs", "flocculation-zone")), "dispersed"),
                  "flocculation_time": ("time", "positive", 2e-3),
                  "gravity": ("choice", ("choice", ("horizontal", "upward-flow", "downward-flow", "off")),
                              "horizontal")},
    "numerics": {"timestep_safety": ("dimensionless", "fraction", 0.15),
                 "contact_softening": ("dimensionless", "fraction", 1.0),
                 "coupling": ("choice", ("choice", ("one-way", "two-way", "auto")), "one-way"),
                 "coupling_interval": ("int", ("int", 1), 100),
                 "coupling_solid_fraction": ("dimensionless", "fraction", 0.3),
                 "coupling_tolerance": ("dimensionless", "unit_interval", 0.02),
                 "coupling_resolution": ("dimensionless", "positive", 0.5),
                 "preset": ("choice", ("choice", ("custom", "accurate", "balanced", "fast")), "custom"),
                 "bond_strain_limit": ("dimensionless", "fraction", 0.5),
                 "bond_damping": ("dimensionless", "unit_interval", 0.3),
                 "upstream_length": ("length", "positive", 0.03), "drag_interval": ("int", ("int", 1), 1),
                 "flow_resolution": ("dimensionless", "positive", 1.0),
                 "observe_interval": ("time", "positive", 1e-3)},
}
WEIRD_STRINGS = ["", " ", "60 cP", "default", "none", "\u00e9", "\U0001f642", "a" * 10000, "\n", "\"", "'", "\\",
                 "\x7f", "\u202e", "1,5", "1.5.5"]


@st.composite
def scene_values(draw, kind: str, rule, default, wild: bool = True):
    """A TOML value for one scene field, its SI value when known, and why it breaks the field's rule."""
    if not wild:
        if kind == "choice":
            return draw(st.sampled_from(list(rule[1]))), None
        if kind == "int":
            return draw(st.integers(max(rule[1], 2), 20)), None
        typical = (default * 0.9, default * 1.1) if default else (0.0, 10.0)
        if draw(st.booleans()):
            return draw(st.floats(*typical)), None
        return _typical_text(draw, kind, *typical).value, None
    if kind == "choice":
        value = draw(st.one_of(st.sampled_from(list(rule[1])), st.sampled_from(list(rule[1])).map(str.upper),
                               st.sampled_from(WEIRD_STRINGS), st.integers(-3, 3), st.booleans()))
        return value, rule_breach(rule, value)
    if kind == "int":
        value = draw(st.one_of(
            st.integers(rule[1], rule[1] + 20), st.integers(rule[1], rule[1] + 20),
            st.sampled_from([0, -1, -(2**63), 2**63 - 1, 2**64, 10**30, 10**400]),
            st.floats(), st.sampled_from([float(default), math.nan, math.inf]), st.booleans(),
            st.sampled_from([str(default), "10", "ten", ""])))
        return value, rule_breach(rule, value if isinstance(value, (int, float)) else None)
    typical = (default * 0.9, default * 1.1) if default else (0.0, 10.0)
    branch = draw(st.sampled_from(["number"] * 4 + ["text"] * 4 + ["edge"] * 2 + [
        "float", "integer", "bool", "array", "table", "datetime", "string"]))
    if branch == "number":
        value = draw(st.floats(*typical))
        return value, rule_breach(rule, value)
    if branch == "text":
        q = draw(quantity_texts(kind, typical))
        return q.value, q.why or rule_breach(rule, q.si)
    if branch in ("edge", "float"):
        value = draw(st.sampled_from(SPECIAL_FLOATS) if branch == "edge" else st.floats())
        return value, rule_breach(rule, value)
    if branch == "integer":
        value = draw(st.one_of(st.integers(-5, 5), st.sampled_from([10**400, -(10**400), 2**63 - 1, 2**64])))
        si = float(value) if abs(value) < 1e308 else math.inf if value > 0 else -math.inf
        return value, rule_breach(rule, si)
    if branch == "bool":
        return draw(st.booleans()), None
    if branch == "array":
        return draw(st.lists(st.one_of(st.floats(*typical), st.text(max_size=5)), max_size=3)), None
    if branch == "table":
        return {"value": draw(st.floats(*typical)), "unit": draw(st.sampled_from(UNITS[kind]))[0]}, None
    if branch == "datetime":
        return draw(st.datetimes()), None
    return draw(st.one_of(st.sampled_from(WEIRD_STRINGS), st.text(max_size=40))), None


@st.composite
def scene_docs(draw):
    """A scene as a TOML document (dict), with the reasons the oracle marks it impossible."""
    doc, reasons, si = {}, [], {}
    mode = draw(MODES)
    parts = draw(st.lists(st.sampled_from(list(SCENE_FIELDS)), unique=True, max_size=5))
    fields = {part: draw(st.lists(st.sampled_from(list(SCENE_FIELDS[part])), unique=True, max_size=5))
              for part in parts}
    flags = iter(wild_flags(draw, mode, sum(map(len, fields.values()))))
    for part in parts:
        if mode == "wild" and draw(st.integers(0, 19)) == 0:  # a part that is not a table
            doc[part] = draw(st.sampled_from([3, "fiber", [1, 2], True, 1.5, []]))
            continue
        table_ = {}
        for name in fields[part]:
            kind, rule, default = SCENE_FIELDS[part][name]
            value, why = draw(scene_values(kind, rule, default, wild=next(flags)))
            table_[name] = value
            if why:
                reasons.append(f"{part}.{name} = {_short(value)}: {why}")
            if kind not in ("choice", "int"):
                si[(part, name)] = _si_of(value, kind)
        if mode == "wild" and draw(st.integers(0, 9)) == 0:
            table_[draw(st.one_of(st.sampled_from(["lenght", "viscocity", "foo", "", "Length", "length "]),
                                  st.text(max_size=10)))] = 1.0
        doc[part] = table_
    if draw(st.integers(0, 4)) == 0:
        seed = draw(st.one_of(st.integers(-3, 2**64), st.floats(), st.text(max_size=5), st.booleans())
                    if mode == "wild" else st.integers(0, 2**32))
        doc["seed"] = seed
        if (why := rule_breach(("int", 0), seed if isinstance(seed, (int, float)) else None)) is not None:
            reasons.append(f"seed = {_short(seed)}: {why}")
    if mode == "wild" and draw(st.integers(0, 14)) == 0:
        doc[draw(st.sampled_from(["fibre", "flow", "run", "scene", "x"]))] = {"a": 1}
    L = si.get(("fiber", "length"), FIBER_LENGTH)
    d = si.get(("fiber", "diameter"), FIBER_DIAMETER)
    rho = si.get(("fiber", "density"), FIBER_DENSITY)
    loading = si.get(("operation", "fiber_loading"), 17.0)
    if all(isinstance(v, float) and math.isfinite(v) and v > 0 for v in (L, d, rho, loading)) and \
            loading >= packing_limit(L, d, rho):
        reasons.append(f"loading {loading:g} kg/m^3 >= the packing limit {packing_limit(L, d, rho):.4g} kg/m^3")
    return doc, reasons


def _short(value) -> str:
    text = repr(value)
    return text if len(text) < 60 else text[:57] + "..."


def _si_of(value, kind) -> float | None:
    """SI value of a generated field value, as far as the oracle knows it (None: unknown)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:
            return math.inf if value > 0 else -math.inf
    if isinstance(value, str):
        for unit, factor in sorted(UNITS[kind], key=lambda u: -len(u[0])):
            if unit and value.endswith(unit):
                try:
                    return float(value[: -len(unit)].strip()) * factor
                except ValueError:
                    return None
    return None


def toml_bytes(doc: dict) -> bytes:
    try:
        return tomli_w.dumps(doc).encode()
    except Exception:  # noqa: BLE001  (tomli_w refuses some values: write them by hand)
        return "\n".join(f"{k} = {json.dumps(str(v))}" for k, v in doc.items() if not isinstance(v, dict)).encode()


def nested(depth: int, inline: bool = False) -> bytes:
    if inline:
        return b"x = " + b"{a = " * depth + b"1" + b"}" * depth + b"\n"
    return b"x = " + b"[" * depth + b"]" * depth + b"\n"


@st.composite
def scene_files(draw, allow_folder: bool = True):
    """(files to write, path to give, reasons): a scene file as bytes, valid or not; or a folder; or none."""
    name = draw(st.sampled_from(["scene.toml"] * 6 + ["my scene.toml", "sc\u00e8ne.toml", "-scene.toml",
                                                      "scene", ".toml"]))
    branch = draw(st.sampled_from(["doc"] * 10 + ["mutated", "deep", "empty", "binary", "text"] +
                                  (["folder", "missing"] if allow_folder else [])))
    reasons: list[str] = []
    if branch in ("doc", "mutated"):
        doc, reasons = draw(scene_docs())
        data = toml_bytes(doc)
        if branch == "mutated":
            how = draw(st.sampled_from(["non-utf8", "truncate", "duplicate", "bom", "crlf", "nul"]))
            if how == "non-utf8":
                data = data + draw(st.sampled_from([b"# \xff\xfe\n", b"x = \"\xc3\x28\"\n", b"\x80"]))
            elif how == "truncate":
                data = data[: draw(st.integers(0, max(0, len(data) - 1)))]
            elif how == "duplicate":
                data = data + data
            elif how == "bom":
                data = b"\xef\xbb\xbf" + data
            elif how == "crlf":
                data = data.replace(b"\n", b"\r\n")
            else:
                data = data + b"\x00"
            reasons = reasons if how in ("crlf",) else []
    elif branch == "deep":
        depth = draw(st.one_of(st.integers(1, 50), st.integers(50, 3000)))
        where = draw(st.sampled_from([b"[fiber]\n", b"", b"[fiber]\nlength = 0.015\n"]))
        data = where + nested(depth, inline=draw(st.booleans()))
    elif branch == "empty":
        data = draw(st.sampled_from([b"", b"\n", b"# only a comment\n", b"   \t\n"]))
    elif branch == "binary":
        data = draw(st.binary(max_size=200))
    elif branch == "text":
        data = draw(st.text(max_size=200)).encode("utf-8", "surrogatepass")
    if branch == "folder":
        return {name: None}, name, []
    if branch == "missing":
        return {}, name, []
    return {name: data}, name, reasons


def _path_arg(path: str) -> list[str]:
    return ["--", path] if path.startswith("-") else [path]


@st.composite
def scene_file_cases(draw):
    files, path, reasons = draw(scene_files())
    if draw(st.booleans()):
        argv = ["scene", "check"]
        if draw(st.integers(0, 3)) == 0:
            argv += ["--preset", draw(st.sampled_from(["fast", "accurate", "balanced", "custom", "quick"]))]
        if draw(st.booleans()):
            argv.append("--json")
        argv += _path_arg(path)
    else:
        argv = ["check", *(["--json"] if draw(st.booleans()) else []), *_path_arg(path)]
    return Case("scene files", argv, files=files, impossible=reasons)


def _scene_case(data, argv_head=("scene", "check"), reasons=(), name="scene.toml", folder=False):
    files = {name: None if folder else data}
    return Case("scene files", [*argv_head, name], files=files, impossible=list(reasons))


def scene_file_examples() -> list[Case]:
    return [
        _scene_case(b'[fiber]\nlength = "9**9**9 m"\n', reasons=["fiber.length = 9**9**9 m: not finite"]),
        _scene_case(b"[fiber]\nlength = 1e308\n"),
        _scene_case(b"[geometry]\nlength = 1e308\n"),
        _scene_case(b'[fiber]\nlength = "15 mm"\n# \xff\xfe not UTF-8\n'),
        _scene_case(b'[fluid]\nviscosity = "60 cP"  # \xe9\n', argv_head=("check",)),
        _scene_case(None, folder=True),
        _scene_case(None, argv_head=("check",), folder=True),
        _scene_case(b"[fiber]\n" + nested(5000)),
        _scene_case(b"[fiber]\n" + nested(5000, inline=True), argv_head=("check",)),
        _scene_case(b'[operation]\nfiber_loading = "1e999 g/L"\n', reasons=["fiber_loading: not finite"]),
        _scene_case(b"[fluid]\nviscosity = -0.06\n", argv_head=("check",), reasons=["fluid.viscosity < 0"]),
        _scene_case(b"[fiber]\nspheres = " + b"9" * 400 + b"\n"),
        _scene_case(b"[fiber]\nlength = " + b"9" * 400 + b"\n", reasons=["fiber.length: not finite"]),
        _scene_case(b'[fiber]\n"len\\ngth" = 1.0\n'),  # an unknown key holding a newline: still a one-line error
    ]


# ---------------------------------------------------------------------------------------------- check
def _option(draw, name: str, text: str) -> list[str]:
    opt = "--" + name.replace("_", "-")
    return [f"{opt}={text}"] if draw(st.booleans()) else [opt, text]


@st.composite
def check_cases(draw):
    names = draw(st.lists(st.sampled_from(VARIABLE_NAMES), unique=True, max_size=7))
    flags = wild_flags(draw, draw(MODES), len(names))
    values = {name: draw(quantity_texts(VARIABLE_KIND[name], VARIABLE_TYPICAL[name], wild))
              for name, wild in zip(names, flags)}
    argv = ["check"]
    for name, q in values.items():
        argv += _option(draw, name, q.value)
    if draw(st.booleans()):
        argv.append("--json")
    if draw(st.integers(0, 14)) == 0:
        argv.append(draw(st.sampled_from(["--exact", "--loadingg=12g/L", "--model=missing.skops", "extra.toml"])))
    return Case("check", argv, impossible=variable_reasons(values))


def _check(*options, json_=False, **values) -> Case:
    qs = {name: Quantity(text, si) for name, (text, si) in values.items()}
    return Case("check", ["check", *options, *(["--json"] if json_ else [])], impossible=variable_reasons(qs))


def check_examples() -> list[Case]:
    nan, inf = math.nan, math.inf
    return [
        _check("--loading", "nan g/L", loading=("nan g/L", nan)),
        _check("--loading=-5g/L", loading=("-5g/L", -5.0)),
        _check("--loading", "-5g/L", loading=("-5g/L", -5.0)),
        _check("--viscosity=-60cP", viscosity=("-60cP", -0.06)),
        _check("--viscosity", "0 cP", viscosity=("0 cP", 0.0)),
        _check("--restriction-diameter", "0 in", restriction_diameter=("0 in", 0.0)),
        _check("--rate", "0kg/s", rate=("0kg/s", 0.0)),
        _check("--rate", "inf kg/s", rate=("inf kg/s", inf)),
        _check("--loading", "2000g/L", loading=("2000g/L", 2000.0)),
        _check("--fiber-length=-1mm", fiber_length=("-1mm", -1e-3)),
        _check("--loading", "9**9**9 g/L", loading=("9**9**9 g/L", inf)),
        _check("--viscosity", "2**64**2 cP", viscosity=("2**64**2 cP", inf)),
        _check("--stiffness", "inf MPa", json_=True, stiffness=("inf MPa", inf)),
        _check("--cohesion", "-1 J/m**2", cohesion=("-1 J/m**2", -1.0)),
        _check("--loading", "12g/L", "--json", loading=("12g/L", 12.0)),
    ]


# ---------------------------------------------------------------------------------------------- envelope
GARBAGE_NAMES = ["", "Loading", "load", "x", "fiber-length", "rate ", "__class__", "\u00e9", "loading,rate"]
HUGE_N = 10**5  # n x n grid points: 10^10 from here on, which must be refused rather than allocated


@st.composite
def envelope_cases(draw):
    argv, reasons = ["envelope"], []
    mode = draw(MODES)
    count = draw(st.integers(0, 3))  # --fix items
    wild = iter(wild_flags(draw, mode, 3 + count))  # --x, --y, the --fix items, --n
    axes = []
    for flag, default in (("--x", "loading"), ("--y", "rate")):
        if next(wild):
            name = draw(st.one_of(st.sampled_from(VARIABLE_NAMES), st.sampled_from(GARBAGE_NAMES),
                                  st.text(max_size=8)))
        elif draw(st.booleans()):
            axes.append(default)
            continue
        else:  # the variables the shipped model was trained over
            name = draw(st.sampled_from([n for n in ("loading", "stiffness", "rate", "viscosity") if n not in axes]))
        axes.append(name)
        argv += [f"{flag}={name}"] if draw(st.booleans()) else [flag, name]
    fixed = {}
    items = []
    others = [n for n in VARIABLE_NAMES if n not in axes]
    for _ in range(count):
        is_wild = next(wild)
        name = draw(st.one_of(st.sampled_from(VARIABLE_NAMES), st.sampled_from(GARBAGE_NAMES)) if is_wild and
                    draw(st.booleans()) or not others else st.sampled_from(others))
        if name in fixed:
            continue
        if name in VARIABLE_KIND:
            q = fixed[name] = draw(quantity_texts(VARIABLE_KIND[name], VARIABLE_TYPICAL[name], is_wild))
        else:
            q = _typical_quantity("loading")
        form = draw(st.sampled_from(["{}={}", "{}={}", "{} = {}", "{}{}"]) if is_wild else st.just("{}={}"))
        items.append(form.format(name, q.value))
    if items:
        if draw(st.booleans()):
            argv += ["--fix", *items]
        else:
            for item in items:
                argv += ["--fix", item]
    if mode == "wild" and draw(st.integers(0, 9)) == 0:
        argv.append("--fix")  # nothing after it
    reasons += variable_reasons(fixed)
    if next(wild):
        n = draw(st.one_of(st.sampled_from([0, 1, -1, -100, HUGE_N, 10**6, 10**8, 2**31, 2**63, 10**20]),
                           st.sampled_from(["ten", "1e3", "5.5", "", "0x10", "\u0663", "2"])))
    else:
        n = draw(st.sampled_from([None, 2, 3, 4, 5, 8, 12, 16, 20, 40]))
    if n is not None:
        argv += [f"--n={n}"] if draw(st.booleans()) else ["--n", str(n)]
        if isinstance(n, int) and n >= HUGE_N:
            reasons.append(f"--n {n}: a grid of {n}^2 points")
    if draw(st.integers(0, 3)) == 0:
        argv.append("--json")
    out = draw(st.sampled_from(["env", "env out", "envelope/\u00e9t\u00e9"]))
    argv += ["--out", out]
    return Case("envelope", argv, impossible=reasons, out=out)


def _typical_quantity(name):
    low, high = VARIABLE_TYPICAL[name]
    return Quantity(f"{(low + high) / 2:g} {UNITS[VARIABLE_KIND[name]][0][0]}")


def _envelope(*argv, reasons=()) -> Case:
    return Case("envelope", ["envelope", *argv, "--n", "5", "--out", "env"] if "--n" not in argv else
                ["envelope", *argv, "--out", "env"], impossible=list(reasons), out="env")


def envelope_examples() -> list[Case]:
    return [
        _envelope("--fix", "viscosity=nan cP", reasons=["viscosity nan"]),
        _envelope("--n", "100000000", reasons=["--n 10^8"]),
        _envelope("--fix", "viscosity=0cP", reasons=["viscosity 0"]),
        _envelope("--fix", "stiffness=inf MPa", reasons=["stiffness inf"]),
        _envelope("--fix", "viscosity=-60cP", "stiffness=3.7MPa", reasons=["viscosity < 0"]),
        _envelope("--fix", "viscosity=9**9**9 cP", reasons=["viscosity inf"]),
        _envelope("--fix", "cohesion=-1J/m**2", reasons=["cohesion < 0"]),
        _envelope("--x", "viscosity", "--y", "stiffness", "--fix", "loading=2000g/L", reasons=["loading 2000"]),
        _envelope("--n", "0"),
        _envelope("--n", "-3"),
        _envelope("--x", "rate"),
        _envelope("--fix", "viscosity=60cP", "--json"),
        # a repeated --fix: the first value must count too (or be refused), not vanish unseen
        _envelope("--fix", "viscosity=0cP", "--fix", "stiffness=3.7MPa", reasons=["viscosity 0, given first"]),
    ]


# ---------------------------------------------------------------------------------------------- flow
@functools.lru_cache(maxsize=1)
def default_scene_bytes() -> bytes:
    from fiberdesign import Scene

    return _scene_bytes(Scene())


def _scene_bytes(scene) -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        return scene.to_toml(Path(folder) / "scene.toml").read_bytes()


FLOW_CWD, FLOW_OUT = "w", "D"  # the case runs in <case>/w and writes into <case>/w/D
NAME_SPECIAL = ["../x", "../../x", "a/b", "", ".", "..", "...", ".hidden", "-", "--", "-x", "flow",
                "d\u00e9bit", "\u6d41\u308c", "name with space", "$HOME", "a#b", "it's", 'say "hi"', "tab\tname",
                "new\nline", "x" * 300, "\u00e9" * 200, "a/../b", "./x", "CON", "*", "?", "~", "~/x", "a/",
                "../D/x", "..\\x", ROOT + "/abs", ROOT + "/w/D/inside", "\udcff\udcfe", "\u202eevil", "x.npz"]


def _stays_inside(cwd: str, out: str, name: str) -> bool:
    """True when ``out/name*`` cannot leave the case's folder (lexically; the folder holds no links)."""
    root = "/case"
    path = name.replace(ROOT, root)
    if "\0" in path:
        return False
    full = os.path.normpath(os.path.join(root, cwd, out, path + ".npz"))
    return full == root or full.startswith(root + "/")


@st.composite
def flow_names(draw):
    name = draw(st.one_of(
        st.sampled_from(NAME_SPECIAL), st.sampled_from(NAME_SPECIAL),
        st.text(st.characters(whitelist_categories=("L", "N", "Zs", "Pd")), min_size=1, max_size=20),
        st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"), max_size=30),
        st.lists(st.sampled_from(["..", ".", "a", "b c", "\u00e9"]), min_size=1, max_size=4).map("/".join)))
    return name if _stays_inside(FLOW_CWD, FLOW_OUT, name) else "x" + name.replace("..", "__").lstrip("/")


@st.composite
def flow_cases(draw):
    name = draw(flow_names())
    argv = ["flow", "scene.toml", "--out", FLOW_OUT, f"--name={name}"]
    reasons = []
    # the default grid of the default scene comes from the cache (the shipped field): a case costs ~0.5 s;
    # other resolutions solve (1 s at 0.3) and are kept in the session's cache
    resolution = draw(st.sampled_from([None] * 6 + ["0.3", "0", "-1", "nan", "inf", "-inf", "1e9", "abc"]))
    if resolution is not None:
        argv += ["--resolution", resolution]
        value = float(resolution) if resolution != "abc" else None
        if value is not None and (not math.isfinite(value) or value <= 0 or value > 100):
            reasons.append(f"--resolution {resolution}")
    if draw(st.integers(0, 3)) == 0:
        argv.append("--json")
    files = {f"{FLOW_CWD}/scene.toml": default_scene_bytes()}
    return Case("flow", argv, files=files, impossible=reasons, cwd=FLOW_CWD, out=FLOW_OUT)


def flow_examples() -> list[Case]:
    files = {f"{FLOW_CWD}/scene.toml": default_scene_bytes()}
    return [Case("flow", ["flow", "scene.toml", "--out", FLOW_OUT, "--name", name], files=dict(files),
                 cwd=FLOW_CWD, out=FLOW_OUT) for name in ("../x", "a/b", "", ROOT + "/abs", "x" * 300)]


# ---------------------------------------------------------------------------------------------- sample
# A plan that parses would start a campaign of LAMMPS runs (seconds each). In the forked child the campaign's
# run_scenes is replaced by a stub that runs nothing (Case.stub_campaign), so that `fiberdesign sample PLAN
# --out D` goes through the whole command as a user calls it -- the plan read and checked, every scene of the
# design built and validated (plan.scenes()), the campaign record written -- and stops where the first run
# would start. Calling SamplingPlan.from_toml alone would miss the design's scenes and the CLI's own checks.
PLAN_KEYS = {
    "points": st.one_of(st.integers(1, 6), st.integers(1, 6), st.sampled_from([0, -1, 2**63, 10**30]),
                        st.sampled_from([2.5, math.nan, "8", True, 4.0])),
    "method": st.sampled_from(["sobol", "lhs", "sobol", "random", "Sobol", "", 1]),
    "sampler_seed": st.one_of(st.integers(0, 10), st.sampled_from([-1, 2**64, 1.5, "1"])),
    "seeds_per_point": st.one_of(st.integers(1, 3), st.sampled_from([0, -2, 1.0, True])),
    "first_seed": st.one_of(st.integers(0, 5), st.sampled_from([-1, 2**63, "0"])),
    "fixed_pumped_mass": st.sampled_from([True, False, "yes", 1, 0]),
    "max_throat_reynolds": st.one_of(st.floats(1e3, 1e6), st.sampled_from(
        [15000, 0, -1, math.nan, math.inf, "15000", True, 1e-300])),
    "preset": st.sampled_from(["fast", "balanced", "accurate", "custom", "quick", "", 3]),
}
PLAN_RULES = {"points": ("int", 1), "sampler_seed": ("int", 0), "seeds_per_point": ("int", 1),
              "first_seed": ("int", 0), "method": ("choice", ("sobol", "lhs")),
              "preset": ("choice", ("fast", "balanced", "accurate", "custom"))}


PLAN_TAME = {"points": st.integers(1, 6), "method": st.sampled_from(["sobol", "lhs"]),
             "sampler_seed": st.integers(0, 10), "seeds_per_point": st.integers(1, 3), "first_seed": st.integers(0, 5),
             "fixed_pumped_mass": st.booleans(), "max_throat_reynolds": st.floats(1e4, 1e6),
             "preset": st.sampled_from(["fast", "balanced", "accurate", "custom"])}


@st.composite
def plan_ranges(draw, name, wild: bool = True):
    kind, (lo, hi) = VARIABLE_KIND[name], VARIABLE_TYPICAL[name]
    lo = max(lo, 1.0) if name == "cohesion" else lo
    if not wild or draw(st.integers(0, 2)):  # a plausible range mostly
        low_q = _typical_text(draw, kind, lo, lo + (hi - lo) / 3)
        high_q = _typical_text(draw, kind, lo + (hi - lo) / 2, hi)
    else:
        low_q, high_q = draw(quantity_texts(kind, (lo, hi))), draw(quantity_texts(kind, (lo, hi)))
    spec, reasons = {"low": low_q.value, "high": high_q.value}, []
    for key, q in (("low", low_q), ("high", high_q)):
        reasons += [f"variables.{name}.{key}: {r.split(': ', 1)[-1]}" for r in variable_reasons({name: q})]
    scale = draw(st.sampled_from([None, "log", "linear", "linear", "lin", 3] if wild else [None, "log", "linear"]))
    if scale is not None:
        spec["scale"] = scale
    if scale not in (None, "log", "linear"):
        reasons.append(f"variables.{name}.scale = {scale!r}")
    if low_q.si is not None and high_q.si is not None and high_q.si < low_q.si:
        reasons.append(f"variables.{name}: high < low")
    if scale in (None, "log") and low_q.si is not None and low_q.si <= 0:
        reasons.append(f"variables.{name}.low = {low_q.value!r}: <= 0 on a log scale")
    if wild and draw(st.integers(0, 14)) == 0:
        spec = draw(st.sampled_from([5, "2 g/L", [1, 2], {"low": "1 g/L"}, {**spec, "step": 1}]))
        reasons = []
    return spec, reasons


@st.composite
def plan_cases(draw):
    files, reasons = {}, []
    plan_name = draw(st.sampled_from(["plan.toml", "plan.toml", "my plan.toml"]))
    branch = draw(st.sampled_from(["doc"] * 12 + ["raw", "folder", "missing"]))
    mode = draw(MODES)
    if branch == "doc":
        keys = draw(st.lists(st.sampled_from(list(PLAN_KEYS)), unique=True, max_size=5))
        optional = draw(st.lists(st.sampled_from(["cohesion", "fiber_length", "restriction_diameter"]),
                                 unique=True, max_size=2))
        names = ["loading", "stiffness", "rate", "viscosity", *optional]
        # the inputs one of which is wild in "one wild": each key of [plan], the base, each range, the set of ranges
        wild = iter(wild_flags(draw, mode, len(keys) + 1 + len(names) + 1))
        plan = {}
        for key in keys:
            plan[key] = draw(PLAN_KEYS[key] if next(wild) else PLAN_TAME[key])
            rule = PLAN_RULES.get(key)
            if key == "max_throat_reynolds":
                value = plan[key]
                if isinstance(value, (int, float)) and not isinstance(value, bool) and not value > 0:
                    reasons.append(f"plan.max_throat_reynolds = {value!r}")
            elif rule is not None:
                value = plan[key]
                if rule[0] == "choice" or (isinstance(value, (int, float)) and not isinstance(value, bool)):
                    if (why := rule_breach(rule, value)) is not None:
                        reasons.append(f"plan.{key} = {value!r}: {why}")
        base_kind = draw(st.sampled_from([None, "generated", "missing", "folder"] if next(wild) else
                                         [None, None, "default", "absolute"]))
        if base_kind is not None:
            base = {"default": "base.toml", "generated": "base scene.toml", "missing": "nowhere.toml",
                    "folder": "basedir", "absolute": ROOT + "/base.toml"}[base_kind]
            plan["base"] = base
            if base_kind in ("default", "absolute"):
                files["base.toml"] = default_scene_bytes()
            elif base_kind == "folder":
                files["basedir"] = None
            elif base_kind == "generated":
                scene_files_, _, scene_reasons = draw(scene_files(allow_folder=False))
                files["base scene.toml"] = next(iter(scene_files_.values()))
                reasons += [f"base scene: {r}" for r in scene_reasons]
        variables = {}
        for name in names:
            variables[name], why = draw(plan_ranges(name, next(wild)))
            reasons += why
        if next(wild):  # a required range missing, or one that is no variable
            if draw(st.booleans()):
                del variables[draw(st.sampled_from(["loading", "stiffness", "rate", "viscosity"]))]
            else:
                variables[draw(st.sampled_from(GARBAGE_NAMES[1:]))] = {"low": 1, "high": 2}
        doc = {"plan": plan, "variables": variables}
        if mode == "wild" and draw(st.integers(0, 14)) == 0:
            doc[draw(st.sampled_from(["plans", "variable", "scene"]))] = {"a": 1}
        if mode == "wild" and draw(st.integers(0, 14)) == 0:
            doc["plan"] = draw(st.sampled_from([1, "plan", [1]]))
            reasons = [r for r in reasons if not r.startswith("plan.")]
        if "fiber_length" in variables or base_kind == "generated":  # the packing limit moves with the fiber
            reasons = [r for r in reasons if "packing limit" not in r]
        files[plan_name] = toml_bytes(doc)
    elif branch == "raw":
        files[plan_name] = draw(st.sampled_from([b"", b"[plan]\npoints = 4\n", b"\xff\xfe", nested(3000),
                                                 b"[plan]\n" + nested(5000), b"[variables]\nloading = 3\n"]))
    elif branch == "folder":
        files[plan_name] = None
    argv = ["sample", plan_name, "--out", "camp"]
    workers = draw(st.sampled_from([None] * 5 + (["1", "0", "-3", "x", "1.5"] if mode == "wild" else ["1"])))
    if workers is not None:
        argv += ["--workers", workers]
    if draw(st.integers(0, 3)) == 0:
        argv.append("--json")
    return Case("sample", argv, files=files, impossible=reasons, out="camp", stub_campaign=True)


def plan_examples() -> list[Case]:
    good = (b'[plan]\npoints = 4\n[variables.loading]\nlow = "2 g/L"\nhigh = "30 g/L"\n'
            b'[variables.stiffness]\nlow = "1 MPa"\nhigh = "50 MPa"\n[variables.rate]\nlow = "0.1 kg/s"\n'
            b'high = "2 kg/s"\n[variables.viscosity]\nlow = "10 cP"\nhigh = "200 cP"\n')

    def case(data, reasons=()):
        return Case("sample", ["sample", "plan.toml", "--out", "camp"], files={"plan.toml": data},
                    impossible=list(reasons), out="camp", stub_campaign=True)

    return [
        case(good),
        case(good.replace(b'"0.1 kg/s"', b'"0 kg/s"\nscale = "linear"'), ["rate low 0 kg/s"]),
        case(good.replace(b'"30 g/L"', b'"2000 g/L"'), ["loading high beyond the packing limit"]),
        case(good.replace(b'"200 cP"', b'"nan cP"'), ["viscosity high nan"]),
        case(good.replace(b'"200 cP"', b'"9**9**9 cP"'), ["viscosity high inf"]),
        case(good.replace(b"points = 4", b"points = 0"), ["points 0"]),
        case(good.replace(b"points = 4", b"points = 4\nmax_throat_reynolds = nan"), ["max_throat_reynolds nan"]),
        case(b"[plan]\n" + nested(5000)),
        case(b"plan = 1\n" + good.split(b"\n", 2)[2]),  # [plan] that is not a table
    ]


# ---------------------------------------------------------------------------------------------- run
RUN_CWD = "a/home"  # the case runs in <case>/a/home; user's files lie at every level up to <case>
RUN_KEEP = {"keep.txt": b"the user's notes at the case's top\n", "a/keep.txt": b"one level up\n",
            "a/home/keep.txt": b"beside the scene\n", "a/home/existing/keep.txt": b"inside an existing folder\n",
            "a/home/existing/sub/deep.txt": b"deeper\n"}
OUT_SPECIAL = ["run", "run 1", "$HOME", "#x", "it's", 'q"q', "d\u00e9bit", "\u6d41\u308c", "..", ".", "./", "../",
               "existing", "existing/", "existing/sub", "../sibling", "../..", "../../r", "a b/c d", "-dash",
               "x" * 250, ROOT + "/a/abs run", ROOT + "/a/home/existing", "~", "tiny.toml", "keep.txt",
               "run/", "new/nested/run", "..."]


@functools.lru_cache(maxsize=1)
def tiny_scene_bytes() -> bytes:
    """A valid scene that costs little to run: the default one, 2 ms of injection, numerics preset fast."""
    from fiberdesign import Scene

    return _scene_bytes(Scene().replace(operation__injection_time="0.002 s", numerics__preset="fast"))


def _run_inside(out: str) -> bool:
    root = "/case"
    path = out.replace(ROOT, root)
    full = os.path.normpath(os.path.join(root, RUN_CWD, path))
    return "\0" not in path and (full == root or full.startswith(root + "/"))


@st.composite
def run_outs(draw):
    out = draw(st.one_of(
        st.sampled_from(OUT_SPECIAL), st.sampled_from(OUT_SPECIAL),
        st.lists(st.sampled_from(["..", ".", "existing", "r", "a b", "$x", "#", "\u00e9", "'", '"']),
                 min_size=1, max_size=3).map("/".join),
        st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0/"), min_size=1, max_size=20)))
    return out if _run_inside(out) else "r" + out.replace("..", "__").lstrip("/")


def _run_case(out: str, max_time: str = "0.002", json_: bool = True) -> Case:
    files = {f"{RUN_CWD}/tiny.toml": tiny_scene_bytes()}
    keep = {**RUN_KEEP, f"{RUN_CWD}/tiny.toml": tiny_scene_bytes()}
    argv = ["run", "tiny.toml", f"--out={out}", "--max-time", max_time, *(["--json"] if json_ else [])]
    return Case("run", argv, files=files, cwd=RUN_CWD, keep=keep, spawn=True, check_outside=False)


@st.composite
def run_cases(draw):
    return _run_case(draw(run_outs()), json_=draw(st.booleans()))


def run_examples() -> list[Case]:
    return [_run_case("existing"), _run_case("."), _run_case(".."), _run_case("run 1", json_=False),
            _run_case("ok", max_time="2 ms")]


FAMILIES = {
    "scene files": (scene_file_cases, scene_file_examples, lambda: EXAMPLES),
    "check": (check_cases, check_examples, lambda: EXAMPLES),
    "envelope": (envelope_cases, envelope_examples, lambda: max(1, EXAMPLES // 2)),
    "flow": (flow_cases, flow_examples, lambda: max(1, EXAMPLES // 3)),
    "sample": (plan_cases, plan_examples, lambda: EXAMPLES),
    "run": (run_cases, run_examples, lambda: RUN_EXAMPLES),
}


# ---------------------------------------------------------------------------------------------- the tests
def test_fuzz_scene_files():
    """`scene check FILE` and `check FILE` on generated scene files."""
    finish(fuzz("scene files"))


def test_fuzz_check_options():
    """`check --loading ... --rate ...` with generated values and units."""
    finish(fuzz("check"))


def test_fuzz_envelope():
    """`envelope --x --y --fix --n --out` with generated arguments."""
    finish(fuzz("envelope"))


def test_fuzz_flow_name():
    """`flow SCENE --out D --name NAME`: nothing may be written outside D."""
    finish(fuzz("flow"))


def test_fuzz_sample_plans():
    """`sample PLAN --out D` on generated plans (the campaign's runs stubbed out)."""
    finish(fuzz("sample"))


@pytest.mark.engine
def test_fuzz_run_out():
    """`run SCENE --out OUT` with generated OUT: a tiny LAMMPS run each; the user's files must survive."""
    finish(fuzz("run", timeout=RUN_TIMEOUT))


@pytest.mark.parametrize("read_first", [1, 0], ids=["after-one-byte", "before-any-byte"])
def test_json_into_closed_pipe(read_first):
    """`fiberdesign check --json | head -c1`: the closed pipe ends the command without a traceback."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "fiberdesign", "check", "--loading", "12g/L", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, env=env)
    if read_first:
        proc.stdout.read(read_first)
    proc.stdout.close()
    try:
        err = proc.stderr.read()
        proc.wait(timeout=60)
    finally:
        proc.kill()
    text = err.decode("utf-8", "backslashreplace")
    assert TRACEBACK not in text, f"exit {proc.returncode}; stderr:\n{text[-2000:]}"


def test_every_command_and_subcommand_prints_its_help():
    """--help on the program and on every (nested) subcommand formats without error (argparse reads '%' in a
    help text as a format: '95 % intervals' once ended `fiberdesign --help` in a TypeError)."""
    import argparse

    from fiberdesign.cli import build_parser

    def walk(parser, path):
        yield path, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from walk(sub, path + [name])

    seen = 0
    for path, parser in walk(build_parser(), []):
        assert parser.format_help(), path
        seen += 1
    assert seen >= 10
