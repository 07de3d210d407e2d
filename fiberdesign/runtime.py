"""Find and start the LAMMPS library of the ``lammps[mpi]`` wheel.

``liblammps.so`` of that wheel links ``libmpi.so.12`` from the ``mpich``
wheel but does not find it by itself. This module preloads it with
``RTLD_GLOBAL`` so that neither users nor CI set ``LD_LIBRARY_PATH``.
"""

from __future__ import annotations

import ctypes
import functools
import os
import shutil
import sys
from pathlib import Path

from .errors import EngineError

INSTALL_HINT = (
    "install the pinned engine with `pip install 'lammps[mpi]==2025.7.22.4.0'` "
    "(or `make test`, which builds the project's virtual environment)"
)
REQUIRED_STYLES = {
    "atom": ["bpm/sphere"],
    "bond": ["bpm/rotational"],
    "pair": ["granular"],
    "fix": ["nve/bpm/sphere", "external", "wall/gran/region", "viscous"],
}


def _candidate_mpi_libraries() -> list[Path]:
    """Places where the mpich wheel puts ``libmpi.so.12``."""
    prefixes = [Path(sys.prefix), Path(sys.base_prefix)]
    found = []
    for prefix in prefixes:
        found += [prefix / "lib" / "libmpi.so.12", prefix / "lib64" / "libmpi.so.12"]
    try:
        from importlib import metadata

        for file in metadata.files("mpich") or []:
            if file.name == "libmpi.so.12":
                found.append(Path(file.locate()).resolve())
    except Exception:  # mpich not installed as a distribution: fall through
        pass
    return found


@functools.lru_cache(maxsize=1)
def preload_mpi() -> Path | None:
    """Load ``libmpi.so.12`` into the global symbol namespace; return its path.

    Returns None when the library is found nowhere; LAMMPS will then fail to
    load and :func:`lammps_module` explains why.
    """
    for path in _candidate_mpi_libraries():
        if path.is_file():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            return path
    return None


@functools.lru_cache(maxsize=1)
def lammps_module():
    """Import and return the ``lammps`` Python module, after preloading MPI.

    Raises
    ------
    EngineError
        When the module or its shared library cannot be loaded, or the build
        lacks a style fiberdesign needs; the message names what to install.
    """
    mpi = preload_mpi()
    try:
        import lammps
    except ImportError as err:
        raise EngineError(f"the LAMMPS Python module is not installed: {err}; {INSTALL_HINT}") from err
    try:
        probe = lammps.lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    except Exception as err:  # OSError from ctypes, or LAMMPS's own
        where = f"MPI library preloaded from {mpi}" if mpi else "no libmpi.so.12 found (the mpich wheel is missing)"
        raise EngineError(f"LAMMPS could not start ({err}); {where}; {INSTALL_HINT}") from err
    try:
        missing = [f"{kind} {style}" for kind, styles in REQUIRED_STYLES.items()
                   for style in styles if not probe.has_style(kind, style)]
    finally:
        probe.close()
    if missing:
        raise EngineError(f"this LAMMPS build lacks {', '.join(missing)}; {INSTALL_HINT}")
    return lammps


def mpi_rank() -> int:
    """This process's rank in an ``mpiexec`` run (PMI_RANK), 0 when it runs alone: rank 0 writes the files."""
    return int(os.environ.get("PMI_RANK", "0"))


def mpi_ranks() -> int:
    """How many ranks the ``mpiexec`` run has (PMI_SIZE), 1 when it runs alone."""
    return int(os.environ.get("PMI_SIZE", "1"))


FORCE_PATHS = ("hook", "fix")  # the fluid forces from the Python hook (fix external) or the compiled fix


def force_path() -> str:
    """Where a run computes its fluid forces: ``FIBERDESIGN_FORCES``, default ``fix``, the compiled
    ``fiberdesign/fluid`` fix (:mod:`fiberdesign.plugin`); ``hook``, the Python hook over the numba kernels
    (the reference the fix is tested against, and the path of flows the fix cannot take: analytic ones)."""
    from .errors import InputError

    path = os.environ.get("FIBERDESIGN_FORCES", "fix")
    if path not in FORCE_PATHS:
        raise InputError("FIBERDESIGN_FORCES", f"one of {', '.join(FORCE_PATHS)}", path)
    return path


def check_ranks(scene) -> None:
    """The MPI policy of a run, before any engine starts: on several ranks the Python hook sees only each
    rank's own spheres, so with it a two-way exchange (it deposits every sphere on the flow grid) and the
    flocculation zone (it pulls toward the centre of every sphere inside) are refused there; the compiled
    fix sums both over the ranks, and one-way runs of dispersed or pre-formed flocs decompose freely. A scaled
    rotational inertia needs the fix too."""
    from .errors import InputError

    if force_path() != "fix" and scene.numerics.rotational_inertia != 1:  # (read before any engine starts)
        raise InputError("Numerics.rotational_inertia", "1 with the Python hook (a scaled inertia is the compiled "
                         "fix's: FIBERDESIGN_FORCES=fix)", scene.numerics.rotational_inertia)
    if force_path() == "fix" or mpi_ranks() <= 1:
        return
    if scene.numerics.coupling != "one-way":
        raise InputError("Numerics.coupling", "'one-way' on several MPI ranks with the Python hook (it deposits "
                         "the spheres of one rank; FIBERDESIGN_FORCES=fix sums them over the ranks)",
                         scene.numerics.coupling)
    if scene.operation.injection_mode == "flocculation-zone":
        raise InputError("Operation.injection_mode", "'dispersed' or 'flocs' on several MPI ranks with the Python "
                         "hook (the zone gathers the spheres of one rank; FIBERDESIGN_FORCES=fix sums them over the "
                         "ranks)", scene.operation.injection_mode)


def finalize_ranks() -> None:
    """End MPI on every rank of an ``mpiexec`` run (PMI_SIZE > 1) once its work is done; elsewhere nothing.

    A rank that leaves without MPI_Finalize is a failed process to mpich's launcher, which then kills the
    ranks still running with SIGKILL (rank 0 printing its summary, for one) and exits non-zero. MPI_Finalize
    waits for every rank, so the job ends together. No LAMMPS instance can start after it in this process.
    """
    if mpi_ranks() <= 1:
        return
    lammps = lammps_module()
    instance = lammps.lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    instance.finalize()


def mpiexec() -> str:
    """Path of the ``mpiexec`` that matches the preloaded MPI (mpich wheel)."""
    for candidate in (Path(sys.prefix) / "bin" / "mpiexec", Path(sys.executable).parent / "mpiexec"):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    found = shutil.which("mpiexec")
    if found:
        return found
    raise EngineError(f"no mpiexec found for a multi-rank run; {INSTALL_HINT}")
