"""The ``fiberdesign`` command line: a thin layer over the Python API.

One subcommand per job; heavy imports happen inside the command; an error is
one readable line on stderr and a non-zero exit (2 for bad input, 1 for an
engine failure or an unstable run, 3 for a fault of fiberdesign's own, which is
a bug to report); ``--json`` prints machine-readable output; output that is cut
off (``fiberdesign check --json | head``) ends quietly. No command deletes or
replaces what it did not write (:mod:`fiberdesign.outputs`).

Answers go to stdout; notes, warnings and progress to stderr through
:mod:`logging` (the logger ``fiberdesign``, one line each: ``note: ...``,
``warning: ...``; Python warnings such as ``FlowRegimeWarning`` among them).
``--quiet`` keeps warnings and errors only (no notes, no progress bars),
``--verbose`` adds the debug notes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import warnings
from pathlib import Path

from .errors import FiberDesignError, InputError
from .provenance import cli_command
from .scene import PRESETS

log = logging.getLogger(__name__)

PRESET_HELP = ("numerics preset: its time step, drag interval, contact softening and flow grid "
               "(measured cost and error: docs/numerics.md), as if the scene's [numerics] named it; "
               "default: as the scene says")
OVERWRITE_HELP = "replace an earlier output of this command there (never a folder or file fiberdesign did not write)"


def parse_moduli(tokens: list[str] | None) -> list[float] | None:
    """Moduli from the command line, with a unit ("3.7 MPa", "500 kPa"); a bare number is Pa (SI), and one
    more than ten times outside the paper's moduli is refused as a unit slip (:mod:`fiberdesign.units`)."""
    if tokens is None:
        return None
    from .calibration import PAPER_MODULI
    from .units import refuse_unit_slip, to_si

    values = []
    for token in tokens:
        value = to_si(token, "pressure", "--moduli")
        if not value > 0:
            raise InputError("--moduli", "moduli > 0", token)
        refuse_unit_slip(token, value, (min(PAPER_MODULI), max(PAPER_MODULI)), "--moduli", "Pa", "MPa",
                         "the paper's fiber moduli")
        values.append(value)
    return values


def _positive_ints(tokens: list[str], name: str) -> list[int]:
    out = []
    for token in tokens:
        try:
            value = int(token)
        except ValueError:
            raise InputError(name, "whole numbers", token) from None
        if value < 1:
            raise InputError(name, "whole numbers >= 1", value)
        out.append(value)
    return out


def _floats(tokens: list[str] | None, name: str) -> list[float] | None:
    if tokens is None:
        return None
    values = []
    for token in tokens:
        try:
            values.append(float(token))
        except ValueError:
            raise InputError(name, "numbers", token) from None
        if not (values[-1] > 0 and values[-1] < float("inf")):
            raise InputError(name, "finite numbers > 0", token)
    return values


def cmd_calibrate(args) -> int:
    from fiberdesign.version import __version__
    from .calibration import calibrate_bending
    from .outputs import begin_folder, commit_folder
    from .scene import Scene

    scene = Scene.from_toml(args.scene) if args.scene else Scene()
    moduli = parse_moduli(args.moduli)
    spheres = None if args.spheres is None else _positive_ints(args.spheres, "--spheres")
    multipliers = _floats(args.multipliers, "--multipliers")
    final = Path(args.out)
    out = begin_folder(final, "calibration", overwrite=args.overwrite, where="--out", version=__version__)

    def progress(done, total, point):
        log.info("[%d/%d] %d spheres, E target %.4g MPa: measured %.6g MPa (%+.4f %%), %d steps in %.2f s",
                 done, total, point.spheres, point.target_modulus / 1e6, point.measured_modulus / 1e6,
                 100 * point.relative_error, point.steps, point.wall_time)

    result = calibrate_bending(scene.fiber, moduli, spheres=spheres, multipliers=multipliers,
                               folder=out / "runs", progress=progress)
    table = result.table()
    table.to_csv(out / "bending.csv", index=False)
    result.to_json(out / "bending.json")
    result.plot(out / "bending.png")
    commit_folder(out, final)
    out = final
    png = out / "bending.png"
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(table.to_string(index=False, float_format=lambda v: f"{v:.6g}"))
        print(f"\nlargest |E_measured/E_target - 1| = {100 * result.max_abs_error:.4f} %")
        print(f"wrote {png}, {out / 'bending.csv'}, {out / 'bending.json'} (LAMMPS logs in {out / 'runs'})")
    return 0


def cmd_scene(args) -> int:
    from .run import runnable_steps
    from .scene import Scene
    from .timestep import limits_for_scene

    if args.action == "new":
        from .outputs import check_file

        path = Scene().to_toml(check_file(args.path, overwrite=args.overwrite, where="scene new PATH"))
        print(f"wrote the default scene (the paper's Table 4) to {path}")
        return 0
    scene = Scene.from_toml(args.path, preset=args.preset)
    limits = limits_for_scene(scene)
    dt, sink_every = runnable_steps(scene)  # what `run` checks before its engine starts
    summary = {"scene": scene.to_dict(), "timestep_s": dt, "timestep_limits_s": limits.as_dict(),
               "controlling_limit": limits.controlling, "removal_interval_steps": sink_every}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{args.path}: valid (numerics preset {scene.numerics.preset!r})")
        print(f"automatic time step {dt:.4g} s = {scene.numerics.timestep_safety:g} x {limits.critical:.4g} s "
              f"({limits.controlling})")
        for name, value in limits.as_dict().items():
            print(f"  {name:14s} {value:.4g} s")
        print(f"spheres that left are removed every {sink_every} steps")
    return 0


def cmd_flow(args) -> int:
    import warnings

    from fiberdesign import flowfield
    from fiberdesign.flowfield.plot import plot_field

    from .outputs import check_file, plain_name
    from .scene import Scene

    scene = Scene.from_toml(args.scene)
    name = plain_name(args.name, "--name")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out", "a folder (or a name for a new one), not a file", args.out)
    for suffix in (".npz", ".png"):
        check_file(out / f"{name}{suffix}", overwrite=args.overwrite, where="--name")
    if args.resolution is not None and not 0.05 <= args.resolution <= 8:
        raise InputError("--resolution", "a grid refinement factor in [0.05, 8]", args.resolution)
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", flowfield.FlowRegimeWarning)
        field = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate,
                                resolution=args.resolution, cache=not args.no_cache)
    from fiberdesign.version import __version__

    meta = field.metadata
    meta["made_by"] = {"command": cli_command(args.argv), "fiberdesign_version": __version__,
                       "scene": scene.to_dict()}
    field.save(out / f"{name}.npz")
    png = out / f"{name}.png"
    plot_field(field, png, title=f"{args.scene}: {scene.operation.mass_flow_rate:g} kg/s, "
                     f"{scene.fluid.viscosity * 1e3:g} cP")
    summary = {"pressure_drop_Pa": field.pressure_drop, **field.reynolds, "cells": meta["cells"],
               "iterations": meta["iterations"], "solve_wall_time_s": meta["wall_time_s"],
               "cache": meta.get("cache"), "regime": meta.get("regime"),
               "scaled_from": meta.get("scaled_from"), "warnings": [str(w.message) for w in caught],
               "files": [str(out / f"{name}.npz"), str(png)]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for w in caught:
            log.warning("%s", w.message)
        cached = " (from the cache)" if (meta.get("cache") or {}).get("hit") else ""
        print(f"pressure drop {field.pressure_drop / 1e3:.4g} kPa; Re pipe {meta['reynolds_pipe']:.4g}, "
              f"throat {meta['reynolds_throat']:.4g}; {meta['regime']} solve on {meta['cells']} cells, "
              f"{meta['iterations']} iterations, {meta['wall_time_s']:.2f} s{cached}")
        print(f"wrote {out / (name + '.npz')} and {png}")
    return 0


def _max_time_option(value: str) -> float:
    """--max-time in s: a bare number is seconds, else a time with its unit."""
    from .scene import check_quantity
    from .units import to_si

    try:
        given = float(value)
    except ValueError:
        given = value
    return check_quantity(to_si(given, "time", "--max-time"), "time", "positive", "--max-time")


def cmd_run(args) -> int:
    import subprocess

    from .run import runnable_steps
    from .scene import Scene

    from .outputs import check_folder

    scene = Scene.from_toml(args.scene, preset=args.preset)  # bad input fails here, before any engine
    runnable_steps(scene)  # and what simulate checks before its engine, before the progress bar (= scene check)
    if not 1 <= args.np <= 1024:
        raise InputError("--np", "a whole number in [1, 1024]", args.np)
    max_time = None if args.max_time is None else _max_time_option(args.max_time)
    check_folder(args.out, "run", overwrite=args.overwrite, where="--out")
    if args.np > 1:  # the same command under the mpich wheel's mpiexec, one rank per process
        from .runtime import mpiexec

        argv = [a for i, a in enumerate(args.argv) if a != "--np" and (i == 0 or args.argv[i - 1] != "--np")
                and not a.startswith("--np=")]
        return subprocess.call([mpiexec(), "-n", str(args.np), sys.executable, "-m", "fiberdesign", *argv])
    from .run import simulate

    from .runtime import mpi_rank

    rank = mpi_rank()
    bar = None
    if rank == 0 and not args.json and not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=1.0, unit="s", desc="simulated", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s "
                   "[{elapsed}<{remaining}] {postfix}", file=sys.stderr)

    def progress(row):
        if bar is None:
            return
        if bar.total != row["max_time"]:
            bar.total = row["max_time"]
        bar.n = row["time"]
        bar.set_postfix_str(f"injected {row['fibers_injected']}, passed {row['fibers_passed']}, "
                            f"held {row['fibers_held']}")

    from .runtime import finalize_ranks

    result = simulate(scene, args.out, dump=args.dump, early_stop=not args.no_early_stop,
                      max_time=max_time, progress=progress, overwrite=args.overwrite)
    if bar is not None:
        bar.close()
    if rank == 0:
        _print_run_summary(result, args)
    # under mpiexec every rank ends here together, so no rank is killed for leaving early; after an error
    # the launcher ends the others (no rank waits here for one that failed)
    finalize_ranks()
    return 0


def _print_run_summary(result, args) -> None:
    m = result.metadata
    summary = {"outcome": result.outcome, "time_to_bridge_s": result.time_to_bridge,
               "fibers_in_plug": result.fibers_in_plug, "fibers_injected": m["fibers_injected"],
               "fibers_passed": m["fibers_passed"], "simulated_time_s": m["simulated_time_s"],
               "wall_time_s": m["wall_time_s"], "atom_steps_per_s": m["atom_steps_per_s"], "folder": str(args.out)}
    if "verdict" in (m.get("two_way") or {}):  # a two-way run: both readings beside the one verdict
        summary["two_way_verdict"] = m["two_way"]["verdict"]
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(result.summary())
        print(f"wrote {args.out}/ (scene.toml, result.json, series.csv, summary.png, log.lammps"
              f"{', fibers.dump' if args.dump else ''})")


def build_parser() -> argparse.ArgumentParser:
    """The ``fiberdesign`` parser: one subcommand per job (this module's and the surrogate's), each with
    ``--quiet`` and ``--verbose``."""
    from fiberdesign.version import __version__

    parser = argparse.ArgumentParser(prog="fiberdesign", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"fiberdesign {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    _add_calibrate(sub)
    _add_flow(sub)
    _add_run(sub)
    _add_scene(sub)

    from fiberdesign.surrogate.cli import add_commands

    add_commands(sub)
    for command in sub.choices.values():
        talk = command.add_mutually_exclusive_group()
        talk.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only: no notes, no "
                          "progress bars")
        talk.add_argument("-v", "--verbose", action="store_true", help="also the debug notes")
    return parser


def _add_calibrate(sub) -> None:
    """The ``calibrate`` command and its options."""
    p = sub.add_parser("calibrate", help="three-point bending calibration of the fiber model (paper Fig. 11)")
    p.add_argument("--scene", help="scene TOML whose fiber is calibrated (default: Table 4 fiber)")
    p.add_argument("--moduli", nargs="+", metavar="E",
                   help="target Young's moduli with a unit, e.g. 3.7MPa (a bare number is Pa; default: 0.5 1 3.7 5 50 MPa)")
    p.add_argument("--multipliers", nargs="+", metavar="LAMBDA",
                   help="bond-radius multipliers instead of moduli: E = E_contact * lambda^4 (Fig. 11b)")
    p.add_argument("--spheres", nargs="+", metavar="N",
                   help="spheres per fiber to try (default: the fiber's own; the paper's Table 1 uses 25)")
    p.add_argument("--out", default="out/calibration", help="output folder (default: out/calibration)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_calibrate)


def _add_flow(sub) -> None:
    """The ``flow`` command and its options."""
    p = sub.add_parser("flow", help="solve the flow of a scene's pipe (FiPy), write flow.npz and flow.png")
    p.add_argument("scene", help="scene TOML")
    p.add_argument("--out", default="out/flow", help="output folder (default: out/flow)")
    p.add_argument("--resolution", type=float, default=None, help="grid refinement factor (default grid = 1)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor fill the flow cache")
    p.add_argument("--name", default="flow", help="file stem of the outputs, a plain name (default: flow)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_flow)


def _add_run(sub) -> None:
    """The ``run`` command and its options."""
    p = sub.add_parser("run", help="simulate a scene (coupling as its numerics say: one-way, two-way, auto): "
                                   "bridging outcome, time series, PNG")
    p.add_argument("scene", help="scene TOML")
    p.add_argument("--out", default="out/run", help="run folder: new, empty, or an earlier run folder with "
                   "--overwrite (default: out/run)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.add_argument("--dump", action="store_true", help="also write fibers.dump (LAMMPS dump; OVITO reads it)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks (LAMMPS domain decomposition; default 1)")
    p.add_argument("--max-time", default=None, help="simulated time limit, a time with a unit (\"50 ms\") or s")
    p.add_argument("--preset", choices=list(PRESETS), help=PRESET_HELP)
    p.add_argument("--no-early-stop", action="store_true", help="run to the end even once the outcome is decided")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_run)


def _add_scene(sub) -> None:
    """The ``scene`` command and its options."""
    p = sub.add_parser("scene", help="write a default scene, or check one and show its time step")
    p.add_argument("action", choices=["new", "check"])
    p.add_argument("path")
    p.add_argument("--preset", choices=list(PRESETS), help=PRESET_HELP)
    p.add_argument("--overwrite", action="store_true", help="new: replace an existing file at PATH")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_scene)


class OneLine(logging.Formatter):
    """``note: ...`` (info and debug) or ``warning: ...``, one line per record."""

    def format(self, record: logging.LogRecord) -> str:
        kind = "note" if record.levelno < logging.WARNING else record.levelname.lower()
        return f"{kind}: " + " ".join(record.getMessage().split())


@contextlib.contextmanager
def command_log(quiet: bool, verbose: bool):
    """While a command runs: the ``fiberdesign`` logger writes to this call's stderr (tests and the fuzzer
    replace it), one line per record, at the level ``--quiet`` / ``--verbose`` choose, and Python's warnings
    go to it; afterwards the logger and ``warnings.showwarning`` are as they were (a program that calls
    :func:`main` keeps its own logging)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(OneLine())
    root = logging.getLogger("fiberdesign")
    before = root.level, root.propagate, warnings.showwarning
    root.addHandler(handler)
    root.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    root.propagate = False
    warnings.showwarning = lambda message, category, *_, **__: log.warning("%s", message)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.level, root.propagate, warnings.showwarning = before


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit code (0 done, 1 engine failure or unstable run, 2 bad input, 3 a fault of
    fiberdesign's own, 130 interrupted). Set ``FIBERDESIGN_TRACEBACK=1`` to see a fault's traceback."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        with command_log(args.quiet, args.verbose):
            code = args.func(args)
            sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except InputError as err:
        return _fail(f"fiberdesign: error: {err}", 2)
    except FiberDesignError as err:
        return _fail(f"fiberdesign: error: {err}", 1)
    except KeyboardInterrupt:
        return _fail("fiberdesign: interrupted", 130)
    except BrokenPipeError:  # the reader went away (``| head``): nothing more to say to it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as err:  # a fault of ours, never a traceback for the user
        if os.environ.get("FIBERDESIGN_TRACEBACK"):
            raise
        text = str(err).splitlines()[0][:200] if str(err) else ""
        return _fail(f"fiberdesign: internal error: {type(err).__name__}: {text} (a bug of fiberdesign's: please "
                     "report it with the command; FIBERDESIGN_TRACEBACK=1 shows where it happened)", 3)


def _fail(message: str, code: int) -> int:
    print(message, file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
