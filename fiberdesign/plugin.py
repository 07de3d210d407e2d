"""The ``fiberdesign/fluid`` LAMMPS fix: built against the installed lammps wheel, loaded, handed its field.

The fix (``lammps_plugin/fix_fiberdesign_fluid.cpp``) computes the fluid's one-way forces inside LAMMPS on each
rank's own atoms; this module compiles it once per source and LAMMPS build (g++ against the headers and
``liblammps.so`` the wheel ships, ``mpi.h`` from the mpich wheel) into the cache, loads it into an instance
(``plugin load``) and hands the fix a flow field and the fluid terms through the plugin's C functions, as
named structures (no positional contract).

Work in progress for issue 23: one-way terms and the zone's pull (no two-way exchange yet), not yet used by
:func:`fiberdesign.run.simulate`; the numba kernels of :mod:`fiberdesign.forces` are the reference it is
tested against.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np

from .errors import EngineError

SOURCE = Path(__file__).resolve().parents[1] / "lammps_plugin" / "fix_fiberdesign_fluid.cpp"
STYLE = "fiberdesign/fluid"


class Axis(ctypes.Structure):
    """One axis's interval lookup (:func:`fiberdesign.flowfield.sampling.lookup_table`), by name."""

    _fields_ = [("lo", ctypes.c_double), ("scale", ctypes.c_double), ("table", ctypes.POINTER(ctypes.c_int64)),
                ("table_size", ctypes.c_int64), ("upper", ctypes.POINTER(ctypes.c_double)),
                ("left", ctypes.POINTER(ctypes.c_double)), ("inverse_width", ctypes.POINTER(ctypes.c_double)),
                ("last", ctypes.c_int64)]


class Field(ctypes.Structure):
    """A tabulated field behind the outlet jet, as the fix reads it."""

    _fields_ = [("nodes", ctypes.POINTER(ctypes.c_double)), ("nz_nodes", ctypes.c_int64),
                ("nr_nodes", ctypes.c_int64), ("z_axis", Axis), ("xi_axis", Axis),
                ("wall", ctypes.POINTER(ctypes.c_double)), ("dwall", ctypes.POINTER(ctypes.c_double)),
                ("z_first", ctypes.c_double), ("z_last", ctypes.c_double), ("outlet_x", ctypes.c_double),
                ("outlet_radius", ctypes.c_double)]


class Zone(ctypes.Structure):
    """The flocculation zone's pull (:class:`fiberdesign.forces.ZonePull`), as the fix reads it."""

    _fields_ = [("centre_x", ctypes.c_double), ("centre_y", ctypes.c_double), ("centre_z", ctypes.c_double),
                ("radius_squared", ctypes.c_double), ("gain_per_diameter", ctypes.c_double)]


class Terms(ctypes.Structure):
    """The fluid terms (:class:`fiberdesign.forces.FluidTerms`), as the fix reads them."""

    _fields_ = [("viscosity", ctypes.c_double), ("fluid_density", ctypes.c_double),
                ("pressure_volume", ctypes.c_double), ("buoyant_density", ctypes.c_double),
                ("weight_volume", ctypes.c_double), ("gravity", ctypes.c_double * 3),
                ("rotation_viscosity", ctypes.c_double)]


def lammps_paths() -> dict[str, Path]:
    """The wheel's headers and library, and the mpich wheel's MPI headers."""
    from .runtime import lammps_module, preload_mpi

    lammps = lammps_module()
    root = Path(lammps.__file__).parent
    library = preload_mpi()  # the mpich wheel's lib/libmpi.so.12: its headers are in the include/ beside lib/
    mpi = library.resolve().parent.parent / "include" if library else Path(sysconfig.get_paths()["data"]) / "include"
    return {"include": root / "include" / "lammps", "library": root / "liblammps.so", "mpi_include": mpi}


def build(folder: Path | None = None) -> Path:
    """The compiled plugin (built into the cache on first use, keyed by its source and the LAMMPS build)."""
    from .outputs import cache_root

    from importlib.metadata import version

    paths = lammps_paths()
    built_for = f"lammps {version('lammps')} at {paths['library']}"
    key = hashlib.sha256(SOURCE.read_bytes() + built_for.encode()).hexdigest()[:16]
    target = (folder or cache_root() / "plugin") / key / "fiberdesign_fluid.so"
    if target.exists():
        return target
    compiler = shutil.which("g++") or shutil.which("c++")
    if compiler is None:
        raise EngineError("the fiberdesign/fluid LAMMPS fix needs a C++ compiler: install g++ (Debian: apt-get "
                          "install g++)")
    if not (paths["mpi_include"] / "mpi.h").exists():
        raise EngineError(f"no mpi.h in {paths['mpi_include']}: the mpich wheel's headers are missing "
                          "(pip install mpich)")
    target.parent.mkdir(parents=True, exist_ok=True)
    # a file of this process's own, renamed into place: under mpiexec every rank builds, and the last rename wins
    partial = target.with_name(f".{os.getpid()}.partial.so")
    command = [compiler, "-O2", "-fPIC", "-shared", "-std=c++17", "-DLAMMPS_SMALLBIG", f"-I{paths['include']}", f"-I{paths['mpi_include']}",
               str(SOURCE), f"-L{paths['library'].parent}", "-llammps", f"-Wl,-rpath,{paths['library'].parent}",
               "-o", str(partial)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise EngineError(f"building the fiberdesign/fluid fix failed:\n{done.stderr[-2000:]}")
    partial.replace(target)
    return target


class FluidFix:
    """A ``fix ID group fiberdesign/fluid every N`` in a running LAMMPS instance (``lmp``: the lammps
    module's object), its plugin loaded from :func:`build`."""

    def __init__(self, lmp, fix_id: str = "fluid", group: str = "all", every: int = 1):
        self.path = build()
        self.lmp, self.fix_id = lmp, fix_id
        lmp.command(f"plugin load {self.path}")
        lmp.command(f"fix {fix_id} {group} {STYLE} every {int(every)}")
        self.library = ctypes.CDLL(str(self.path))
        for name in ("fiberdesign_fluid_set_field", "fiberdesign_fluid_set_terms", "fiberdesign_fluid_set_zone",
                     "fiberdesign_fluid_inside_zone"):
            getattr(self.library, name).restype = ctypes.c_int
        self.library.fiberdesign_fluid_largest_coefficient.restype = ctypes.c_double

    def set_field(self, jet) -> None:
        """Hand over a tabulated flow behind an outlet jet (a plain :class:`fiberdesign.forces.CompiledJet`)."""
        tables, outlet_x, outlet_radius = jet
        nodes, z_lut, xi_lut, wall, dwall, z_first, z_last = tables
        keep = [np.ascontiguousarray(nodes, float), np.ascontiguousarray(wall, float),
                np.ascontiguousarray(dwall, float)]
        field = Field(nodes=pointer(keep[0]), nz_nodes=nodes.shape[0], nr_nodes=nodes.shape[1],
                      z_axis=axis(z_lut, keep), xi_axis=axis(xi_lut, keep), wall=pointer(keep[1]),
                      dwall=pointer(keep[2]), z_first=z_first, z_last=z_last, outlet_x=outlet_x,
                      outlet_radius=outlet_radius)
        self.check(self.library.fiberdesign_fluid_set_field(self.lmp.lmp, self.fix_id.encode(), ctypes.byref(field)))

    def set_terms(self, terms) -> None:
        """Hand over the fluid terms (a :class:`fiberdesign.forces.FluidTerms`)."""
        drag, pressure, weight, rotation = terms
        record = Terms(viscosity=drag.viscosity, fluid_density=drag.fluid_density, pressure_volume=pressure.volume,
                       buoyant_density=weight.buoyant_density, weight_volume=weight.volume,
                       gravity=(ctypes.c_double * 3)(*np.asarray(weight.gravity, float)),
                       rotation_viscosity=rotation.viscosity)
        self.check(self.library.fiberdesign_fluid_set_terms(self.lmp.lmp, self.fix_id.encode(), ctypes.byref(record)))

    def set_zone(self, pull) -> None:
        """Hand over the flocculation zone's pull (a :class:`fiberdesign.forces.ZonePull`), or None for none."""
        record = None if pull is None else ctypes.byref(Zone(*pull))
        self.check(self.library.fiberdesign_fluid_set_zone(self.lmp.lmp, self.fix_id.encode(), record))

    @property
    def inside_zone(self) -> int:
        """The spheres inside the zone at the last call, over every rank."""
        return self.library.fiberdesign_fluid_inside_zone(self.lmp.lmp, self.fix_id.encode())

    @property
    def largest_coefficient(self) -> float:
        """The largest drag coefficient b of the last call on this rank, N s/m."""
        return self.library.fiberdesign_fluid_largest_coefficient(self.lmp.lmp, self.fix_id.encode())

    def check(self, code: int) -> None:
        if code != 0:
            raise EngineError(f"fix {self.fix_id} is no {STYLE} fix of this LAMMPS instance")


def pointer(array: np.ndarray, kind=ctypes.c_double):
    return array.ctypes.data_as(ctypes.POINTER(kind))


def axis(lut, keep: list) -> Axis:
    """An :class:`Axis` of a lookup table (its arrays appended to ``keep``, alive until the fix has copied them)."""
    lo, scale, table, upper, left, inverse_width, last = lut
    arrays = [np.ascontiguousarray(table, np.int64), np.ascontiguousarray(upper, float),
              np.ascontiguousarray(left, float), np.ascontiguousarray(inverse_width, float)]
    keep.extend(arrays)
    return Axis(lo=lo, scale=scale, table=pointer(arrays[0], ctypes.c_int64), table_size=arrays[0].size,
                upper=pointer(arrays[1]), left=pointer(arrays[2]), inverse_width=pointer(arrays[3]), last=last)
