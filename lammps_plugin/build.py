"""Compile the ``fiberdesign/fluid`` LAMMPS fix (``fix_fiberdesign_fluid.cpp``) against the installed lammps wheel.

Used twice, so it imports nothing but the standard library: by ``setup.py`` when ``pip install`` builds the
package (the pinned lammps wheel is in the build environment, ``pyproject.toml``'s ``build-system.requires``),
and by :mod:`fiberdesign.plugin` at run time when the installed build does not match the LAMMPS that runs
(another lammps wheel, or a changed source), into the cache.

The plugin needs only the headers: the wheel's ``lammps/include/lammps`` and ``mpi.h`` from the mpich wheel.
It is not linked to ``liblammps.so`` or ``libmpi.so``; their symbols come from the process that loads it (the
lammps module loads ``liblammps.so`` with ``RTLD_GLOBAL``, :mod:`fiberdesign.runtime` preloads MPI so), so it
does not depend on where either library lies. The build records in the library itself what it was built
for (the source's digest and the lammps version, a string after :data:`MARK`), so that the one file says it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from importlib import metadata
from pathlib import Path

SOURCE = Path(__file__).with_name("fix_fiberdesign_fluid.cpp")
LIBRARY = "fiberdesign_fluid.so"
MARK = b"fiberdesign-built-for:"  # the string the build compiles in: MARK, then what built_for() says, then NUL
NO_COMPILER = ("building the fiberdesign/fluid LAMMPS fix needs a C++17 compiler and none was found (g++ or "
               "c++ on PATH, or CXX): install one (Debian or Ubuntu: apt-get install g++; Fedora: dnf install "
               "gcc-c++; macOS: xcode-select --install; conda: conda install -c conda-forge cxx-compiler)")


class PluginBuildError(RuntimeError):
    """The plugin could not be built: no compiler, no headers, or the compiler's own error."""


def installed_file(distribution: str, name: str) -> Path | None:
    """The installed file ``name`` of a distribution (the first in its RECORD), or None."""
    try:
        files = metadata.files(distribution) or []
    except metadata.PackageNotFoundError:
        return None
    for file in files:
        if file.name == name:
            return Path(file.locate()).resolve()
    return None


def include_dirs() -> list[Path]:
    """The lammps wheel's C++ headers and the mpich wheel's ``mpi.h`` folder."""
    lammps, mpi = installed_file("lammps", "lammps.h"), installed_file("mpich", "mpi.h")
    if lammps is None:
        raise PluginBuildError("building the fiberdesign/fluid LAMMPS fix needs the lammps wheel's headers "
                               "(lammps/include/lammps/lammps.h): pip install 'lammps[mpi]'")
    if mpi is None:
        raise PluginBuildError("building the fiberdesign/fluid LAMMPS fix needs mpi.h from the mpich wheel: "
                               "pip install mpich")
    return [lammps.parent, mpi.parent]


def built_for() -> str:
    """What a build depends on: the source's digest, the lammps version and whether vector math is allowed
    (:func:`vector_math_allowed`) (plain text, no quotes)."""
    return (f"source_sha256={hashlib.sha256(SOURCE.read_bytes()).hexdigest()};lammps={metadata.version('lammps')};"
            f"vector_math={'auto' if vector_math_allowed() else 'off'}")


def vector_math_allowed() -> bool:
    """False when ``FIBERDESIGN_VECTOR_MATH=off``: the fix is then built to take the drag law's powers one at a
    time, as on a machine without libmvec or AVX2, so that runs repeat such a machine's bit for bit."""
    return os.environ.get("FIBERDESIGN_VECTOR_MATH", "auto") != "off"


def recorded_in(target: Path) -> str | None:
    """What the library ``target`` says it was built for, or None (no such file, or no record in it)."""
    try:
        data = Path(target).read_bytes()
    except OSError:
        return None
    at = data.find(MARK)
    return None if at < 0 else data[at + len(MARK):data.index(b"\0", at)].decode(errors="replace")


def matches(target: Path) -> bool:
    """Whether ``target`` was built from today's source for the installed lammps."""
    return recorded_in(target) == built_for()


def compiler() -> str:
    found = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if not found:
        raise PluginBuildError(NO_COMPILER)
    return found


def vector_math() -> list[str]:
    """The flags that let the fix take the drag law's power four at a time from glibc's libmvec: on x86-64
    Linux where libmvec is installed (the fix itself checks at run time that the CPU has AVX2 and FMA), unless
    :func:`vector_math_allowed` says no; else none (the fix takes it one at a time)."""
    import ctypes.util
    import platform

    if vector_math_allowed() and platform.system() == "Linux" and platform.machine() in ("x86_64", "AMD64") and ctypes.util.find_library("mvec"):
        return ["-DFIBERDESIGN_LIBMVEC", "-lmvec"]
    return []


def compile_plugin(target: Path) -> Path:
    """Compile the plugin into ``target`` (a file of this process's own, renamed into place: under mpiexec
    every rank may build, and the last rename wins); returns ``target``. With :func:`vector_math`'s flags where
    they build, else without them."""
    record = MARK.decode() + built_for()
    command = [compiler(), "-O3", "-fno-math-errno", "-fPIC", "-shared", "-std=c++17", "-DLAMMPS_SMALLBIG",
               f'-DFIBERDESIGN_BUILT_FOR="{record}"', *(f"-I{folder}" for folder in include_dirs())]
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{os.getpid()}.partial.so")
    vector = vector_math()
    done = run_compiler([*command, str(SOURCE), "-o", str(partial), *vector])
    if done.returncode != 0 and vector:  # a libmvec that does not link here: the plain build
        done = run_compiler([*command, str(SOURCE), "-o", str(partial)])
    if done.returncode != 0:
        partial.unlink(missing_ok=True)
        raise PluginBuildError(f"building the fiberdesign/fluid LAMMPS fix failed ({command[0]}):\n"
                               f"{done.stderr[-3000:]}")
    partial.replace(target)
    return target


def run_compiler(command: list[str]) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(command, capture_output=True, text=True)
    except OSError as err:
        raise PluginBuildError(f"{NO_COMPILER} ({err})") from err
