"""The LAMMPS engine: the only module that drives LAMMPS.

:class:`Engine` wraps one LAMMPS instance as a context manager: it fills the
templates of ``lammps_inputs/`` (plain LAMMPS script with ``${variables}``),
runs in chunks, exposes numpy views of the per-sphere state, calls a Python
force provider through ``fix external`` (``pf/callback``), keeps the LAMMPS
log in the run folder, and turns LAMMPS failures into
:class:`~fiberdesign.errors.SimulationUnstable` or
:class:`~fiberdesign.errors.EngineError`.

:func:`build_fiber_system` sets up the fiber model of a :class:`Scene`: bonds
from Euler-Bernoulli, Hertz-Mindlin contacts, the pipe walls, the integrator,
the hook and the automatic time step. Under ``mpiexec -n N`` every rank builds
the same system and LAMMPS decomposes the domain.

Example
-------
>>> with Engine("runs/demo") as engine:                      # doctest: +SKIP
...     system = build_fiber_system(engine, Scene())
...     engine.add_fibers(system, [[0.05, 0, 0]], [[1, 0, 0]])
...     engine.run(1000)
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable, Iterable, Protocol

import numpy as np

from . import fibers as fiber_geometry
from .errors import EngineError, SimulationUnstable
from .mechanics import BondStiffness, viscoelastic_damping
from .runtime import lammps_module
from .scene import Scene
from .stability import REDUCE_STEP, broken_bonds_error
from .timestep import (HELD_FORCE_RESONANCE, TimestepLimits, automatic_timestep, held_force_phase,
                       limits_for_scene)

TEMPLATE_PACKAGE = "fiberdesign.lammps_inputs"
COLLISION_SPEED = 1.0  # m/s: relative speed at which cohesive contacts have the scene's restitution
_VARIABLE = re.compile(r"\$\{(\w+)\}")
# LAMMPS substitutes $x and cuts at # even inside quotes (measured with this wheel: a folder named
# 'a $HOME #x' fails with "Substitution for illegal variable H" however it is quoted), so no path a user
# chose is ever written into a command: LAMMPS sees paths of these characters only (see safe_alias)
_LAMMPS_SAFE_PATH = re.compile(r"[A-Za-z0-9_./+-]+")


def safe_alias(folder: Path) -> Path:
    """A new temporary folder with a LAMMPS-safe path holding ``run``, a symbolic link to ``folder``:
    files in ``folder`` are named to LAMMPS through it. The caller removes it (never ``folder``)."""
    for parent in (tempfile.gettempdir(), "/tmp", "/dev/shm"):
        if _LAMMPS_SAFE_PATH.fullmatch(parent) and os.path.isdir(parent) and os.access(parent, os.W_OK):
            alias = Path(tempfile.mkdtemp(prefix="fiberdesign-", dir=parent))
            (alias / "run").symlink_to(os.path.abspath(folder), target_is_directory=True)
            return alias
    raise EngineError("no temporary folder with a plain path (letters, digits, _ . / + -) to name the run's "
                      f"files to LAMMPS: set TMPDIR to one (it is {tempfile.gettempdir()!r})")


class ForceProvider(Protocol):
    """External forces on the local spheres (the fluid's: :mod:`fiberdesign.forces`).

    ``apply`` is called with (N, 3) arrays of positions (m), velocities (m/s) and angular velocities (rad/s),
    an (N,) array of radii (m), LAMMPS's force array ``fext`` (N, 3) and its torque array, and the steps the
    force is held for: it writes the force into ``fext`` and adds the torque times ``torque_scale`` into
    ``torque``, in place. A plain function of (x, v, omega, radius) -> (force, torque or None) becomes one with
    :class:`ForceFunction`.
    """

    def apply(self, x: np.ndarray, v: np.ndarray, omega: np.ndarray, radius: np.ndarray, fext: np.ndarray,
              torque: np.ndarray, torque_scale: float) -> None: ...


class ForceFunction:
    """A force provider from a function ``(x, v, omega, radius) -> (force (N, 3), torque (N, 3) or None)``."""

    def __init__(self, function):
        self.function = function

    def apply(self, x, v, omega, radius, fext, torque, torque_scale: float) -> None:
        force, spin = self.function(x, v, omega, radius)
        fext[:] = force
        if spin is not None:
            torque += spin * torque_scale


def template_text(name: str) -> str:
    """Text of template ``name`` (e.g. ``"system.lmp"``) from ``lammps_inputs/``."""
    return resources.files(TEMPLATE_PACKAGE).joinpath(name).read_text()


def template_variables(name: str) -> set[str]:
    """Names of the ``${variables}`` a template uses."""
    return set(_VARIABLE.findall(template_text(name)))


@dataclass
class FiberSystem:
    """What :func:`build_fiber_system` set up, for metadata and later commands."""

    scene: Scene
    timestep: float  # s
    limits: TimestepLimits
    bonds: BondStiffness | None
    hook_every: int  # 0 when built without the hook
    walls: bool
    molecule_file: Path
    # the molecule template of each species: its name -> (LAMMPS atom type, body); "fiber" is type 1
    templates: dict = None
    fibers_added: int = 0
    bonds_expected: int = 0
    atoms_created: int = 0  # atom IDs run from 1 to this (deleted atoms' IDs are not reused)

    def __post_init__(self):
        if self.templates is None:
            self.templates = {"fiber": (1, self.scene.fiber)}

    def broken_bonds(self, bond_count: int) -> int:
        """Bonds missing from ``bond_count`` against those created (0 for particles)."""
        return 0 if self.bonds is None else max(0, self.bonds_expected - bond_count)

    def describe_timestep(self) -> str:
        """One sentence: the step, its ratio to the critical step, and what sets it; and, when the fluid
        forces are held for several steps past :data:`~fiberdesign.timestep.HELD_FORCE_RESONANCE`, that the
        held drag can pump the fastest mode (fewer steps between evaluations: Numerics.drag_interval)."""
        critical = self.limits.critical
        text = (f"the step is {self.timestep:.3g} s, {self.timestep / critical:.3g}x the critical "
                f"{critical:.3g} s set by {self.limits.controlling}")
        phase = held_force_phase(self.timestep, critical, self.hook_every) if self.hook_every > 1 else 0.0
        if phase > HELD_FORCE_RESONANCE:
            text += (f"; the fluid forces are held for {self.hook_every} steps, {phase:.2g} rad of the fastest "
                     f"mode (past {HELD_FORCE_RESONANCE:g} a held drag pumps it: a smaller "
                     "Numerics.drag_interval, or timestep_safety, keeps it damped)")
        return text

    def metadata(self) -> dict:
        """Time step, its limits and the bond stiffness, for the run metadata."""
        return {
            "timestep_s": self.timestep,
            "timestep_limits_s": self.limits.as_dict(),
            "timestep_controlling_limit": self.limits.controlling,
            "timestep_safety": self.timestep / self.limits.critical,
            "bond_stiffness": None if self.bonds is None else vars(self.bonds),
            "hook_every": self.hook_every,
            "held_force_phase_rad": (held_force_phase(self.timestep, self.limits.critical, self.hook_every)
                                     if self.hook_every else None),  # None: no fluid forces
        }


class Engine:
    """One LAMMPS instance, its run folder and its log.

    Parameters
    ----------
    folder : path
        Run folder; created if missing. The LAMMPS log is ``folder/log_name``.
    log_name : str
        File name of the LAMMPS log.
    """

    def __init__(self, folder: str | Path, log_name: str = "log.lammps"):
        lammps = lammps_module()
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.log_path = self.folder / log_name
        self._alias = safe_alias(self.folder)
        try:
            self._lmp = lammps.lammps(cmdargs=["-nocite", "-log", self.lammps_path(log_name), "-screen", "none"])
        except Exception as err:
            shutil.rmtree(self._alias, ignore_errors=True)
            raise EngineError(f"LAMMPS could not start: {err}") from err
        self._provider: ForceProvider | None = None
        self._fluid_fix = None  # the compiled fluid fix, when it replaces the hook (set_fluid_fix)
        self._fluid_inertia = 1.0  # the spheres' rotational inertia scale (Numerics.rotational_inertia)
        self._inertia_alone = False  # that scale kept by an inertia-only fix (forces no), beside the hook or bare
        self._sinks: dict[str, tuple[str, str, int]] = {}  # fix -> (its region, species, bodies removed)
        self._provider_every = 1
        self._needs_setup = True
        self._closed = False
        self.system: FiberSystem | None = None
        # wall seconds inside LAMMPS runs, and the part of them spent in the force provider (the hook)
        self.timings = {"run_s": 0.0, "hook_s": 0.0}
        self._raw_callback = None  # (ctypes callback, setter): kept alive while LAMMPS may call it
        self._hook_views = None  # (key, views): see _views_for
        self._hook_rows = None  # (key, the first nlocal rows of those views): see _callback

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the LAMMPS instance (the log is flushed and closed)."""
        if not self._closed:
            self._closed = True
            self._lmp.close()
            shutil.rmtree(self._alias, ignore_errors=True)  # the link and the templates, not the run folder

    def lammps_path(self, name: str) -> str:
        """The path by which LAMMPS commands name file ``name`` of the run folder (:func:`safe_alias`)."""
        from .outputs import plain_name

        return str(self._alias / "run" / plain_name(name, "LAMMPS file name"))

    def flush_log(self) -> None:
        """Write LAMMPS's buffered output to the log now (to read it while the instance is open)."""
        self._lmp.flush_buffers()

    @property
    def rank(self) -> int:
        """MPI rank of this process (0 on a serial run)."""
        return int(self._lmp.extract_setting("world_rank"))

    @property
    def nranks(self) -> int:
        """Number of MPI ranks LAMMPS runs on."""
        return int(self._lmp.extract_setting("world_size"))

    # -------------------------------------------------------------- commands
    def command(self, text: str) -> None:
        """Run one LAMMPS command; failures become fiberdesign errors."""
        try:
            self._lmp.command(text)
        except Exception as err:
            raise self._translate(err, text) from err
        if not text.lstrip().startswith(("run", "print", "#")):
            self._needs_setup = True

    def commands(self, lines: Iterable[str]) -> None:
        for line in lines:
            self.command(line)

    def include(self, name: str, **variables) -> None:
        """Set the template's variables (as LAMMPS string variables) and include it.

        Raises
        ------
        EngineError
            When a variable the template uses is not given.
        """
        missing = template_variables(name) - set(variables)
        if missing:
            raise EngineError(f"template {name} needs variables {sorted(missing)}")
        for key, value in variables.items():
            self.command(f'variable {key} string "{_lammps_value(value)}"')
        copy = self._alias / name  # the installed package's path may hold any character: LAMMPS reads a copy
        if not copy.exists():
            copy.write_text(template_text(name))
        self.command(f"include {copy}")

    # ------------------------------------------------------------- hook
    @contextmanager
    def bare(self):
        """Steps run inside are bare LAMMPS: the fluid forces (``fix hook`` or the compiled ``fix fluid``)
        removed, then put back with their provider (for measuring what they cost on the same atoms, bonds
        and walls)."""
        provider, compiled = self._provider, self._remove_forces()
        try:
            yield self
        finally:
            self._put_forces(provider, compiled)

    def use_forces(self, path: str) -> None:
        """Compute the fluid forces of the provider in place with the Python hook (``hook``) or the compiled
        fix (``fix``), from the next step on (for timing both on one state)."""
        compiled = path == "fix"
        if compiled != (self._fluid_fix is not None):
            provider = self._provider
            self._remove_forces()
            self._put_forces(provider, compiled)

    def _remove_forces(self) -> bool:
        """Remove the fix that computes the fluid forces; return whether it was the compiled one. A scaled
        rotational inertia stays (an inertia-only fix): the time step was chosen for it."""
        compiled = self._fluid_fix is not None
        self._drop_inertia_alone()
        self.command("unfix fluid" if compiled else "unfix hook")
        self._fluid_fix, self._needs_setup = None, True
        self.scale_rotational_inertia(self._fluid_inertia)
        return compiled

    def _put_forces(self, provider, compiled: bool) -> None:
        """Compute ``provider``'s fluid forces again, with the compiled fix or with the hook (and the spheres'
        scaled rotational inertia, if any)."""
        self._drop_inertia_alone()
        self.include("hook.lmp", hook_every=self.system.hook_every)  # (set_fluid_fix replaces it)
        if compiled:
            self.set_fluid_fix(provider, self._fluid_inertia)
        else:
            self.set_force_provider(provider)
            self.scale_rotational_inertia(self._fluid_inertia)
        self._needs_setup = True

    def _drop_inertia_alone(self) -> None:
        if self._inertia_alone:
            self.command("unfix inertia")
            self._inertia_alone = False

    def set_fluid_fix(self, provider, inertia: float = 1.0) -> None:
        """Compute ``provider``'s fluid forces inside LAMMPS with the compiled ``fiberdesign/fluid`` fix instead
        of the Python hook, on each rank's own spheres: a
        :class:`fiberdesign.forces.FluidForces` over a tabulated flow behind the outlet jet, a
        :class:`fiberdesign.two_way.TwoWayForces` (its exchanges called back from the fix), or the
        flocculation zone wrapping either. ``inertia``: the spheres' rotational inertia, x (2/5) m a²
        (``Numerics.rotational_inertia``)."""
        from .plugin import FluidFix, compiles

        system = self._require_system()
        inner = getattr(provider, "provider", provider)
        if not compiles(provider):
            raise EngineError("the fiberdesign/fluid fix computes the forces of a tabulated flow (FluidForces behind "
                              "an OutletJet, TwoWayForces, or the zone around either); got a "
                              f"{type(inner).__name__}")
        self._drop_inertia_alone()  # the fix divides the torques itself
        self.command("unfix hook")
        fix = FluidFix(self._lmp, fix_id="fluid", every=system.hook_every, inertia=inertia)
        self._fluid_inertia = inertia
        if callable(getattr(inner, "attach", None)):  # the two-way exchange hands over its own field
            inner.attach(fix, system.timestep)
        else:
            fix.set_field(inner.compiled_jet)
            fix.set_terms(inner.terms)
            for atom_type, terms in getattr(inner, "species_terms", {}).items():  # a blend's particles
                fix.set_species_terms(atom_type, terms)
        fix.set_zone(getattr(provider, "pull", None))
        self._provider, self._fluid_fix, self._needs_setup = provider, fix, True

    def scale_rotational_inertia(self, inertia: float) -> None:
        """Give the spheres ``inertia`` times their rotational inertia (2/5) m a² beside the Python hook's forces:
        the compiled fix with ``forces no`` divides every torque by it at every step, after every other fix
        (call it after the forces are plugged; with the compiled fix's own forces pass ``inertia`` to
        :meth:`set_fluid_fix` instead)."""
        from .plugin import FluidFix

        self._require_system()
        if self._fluid_fix is not None:
            raise EngineError("the compiled fix computes the forces here: pass the inertia to set_fluid_fix")
        self._drop_inertia_alone()
        self._fluid_inertia = inertia
        if inertia != 1.0:
            FluidFix(self._lmp, fix_id="inertia", every=1, inertia=inertia, forces=False)
            self._inertia_alone, self._needs_setup = True, True

    def set_force_provider(self, provider: ForceProvider | None) -> None:
        """Plug ``provider`` into ``fix hook`` (called every ``system.hook_every`` steps).

        The force it writes is held and applied at every step; its torque
        acts on call steps only, so it is scaled by the interval (the same
        angular impulse). ``None`` unplugs it (zero force).
        """
        system = self._require_system()
        if system.hook_every == 0:
            raise EngineError("this fiber system was built without the hook (build_fiber_system(hook=False))")
        if provider is not None and not callable(getattr(provider, "apply", None)):
            raise EngineError(f"a force provider has apply(x, v, omega, radius, fext, torque, torque_scale); got a "
                              f"{type(provider).__name__} (wrap a function of (x, v, omega, radius) in ForceFunction)")
        self._provider = provider
        self._provider_every = system.hook_every
        if provider is None:
            self._lmp.set_fix_external_callback("hook", _zero_callback, None)
            return
        lmp = self._lmp
        if self._raw_callback is None:
            # our own ctypes callback: the pointers arrive as integers and the numpy views over them are
            # kept while LAMMPS keeps its arrays (atom->nmax unchanged), instead of three new arrays a call
            kind = ctypes.CFUNCTYPE(None, ctypes.py_object, lmp.c_bigint, ctypes.c_int, ctypes.c_void_p,
                                    ctypes.c_void_p, ctypes.c_void_p)
            setter = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, kind, ctypes.py_object)(
                ("lammps_set_fix_external_callback", lmp.lib))
            address_of = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p)(
                ("lammps_extract_global", lmp.lib))
            self._nmax = ctypes.cast(address_of(lmp.lmp, b"nmax"), ctypes.POINTER(ctypes.c_int))  # &atom->nmax
            self._raw_callback = (kind(self._callback), setter)
        self._hook_views = self._hook_rows = None
        self._raw_callback[1](lmp.lmp, b"hook", self._raw_callback[0], None)

    def _views_for(self, x_address: int, fext_address: int) -> dict[str, np.ndarray]:
        """numpy views (all nmax rows) of x, the hook's force, v, omega, radius and torque.

        Made again only when LAMMPS has reallocated its per-atom arrays: nmax or the addresses of
        the x and force arrays changed.
        """
        nmax = self._nmax.contents.value
        key = (nmax, x_address, fext_address)
        if self._hook_views is None or self._hook_views[0] != key:
            numpy = self._lmp.numpy

            def rows(address):
                first = ctypes.c_void_p.from_address(address).value  # double** -> its contiguous data
                return np.ctypeslib.as_array(ctypes.cast(first, ctypes.POINTER(ctypes.c_double)), shape=(nmax, 3))

            views = {"x": rows(x_address), "fext": rows(fext_address)}
            for name in ("v", "omega", "torque", "radius"):
                views[name] = numpy.extract_atom(name, nelem=nmax)
            self._hook_views = (key, views)
        return self._hook_views[1]

    def _callback(self, caller, ntimestep, nlocal, tag_address, x_address, fext_address) -> None:
        start = time.perf_counter()
        key = (self._nmax.contents.value, x_address, fext_address, nlocal)
        if self._hook_rows is None or self._hook_rows[0] != key:  # the first nlocal rows, kept while they hold
            views = self._views_for(x_address, fext_address)
            names = ("x", "v", "omega", "radius", "fext", "torque")
            self._hook_rows = (key, tuple(views[k][:nlocal] for k in names))
        self._provider.apply(*self._hook_rows[1], self._provider_every)
        self.timings["hook_s"] += time.perf_counter() - start

    # ----------------------------------------------------------------- run
    def run(self, steps: int, chunk: int = 1000,
            check: Callable[["Engine"], None] | None = None) -> None:
        """Advance ``steps`` time steps in chunks of ``chunk``, calling ``check`` after each.

        A chunk is a whole multiple of the hook interval, so newly created
        atoms get their external force at the next set-up.
        """
        every = max(1, self.system.hook_every) if self.system else 1
        chunk = max(every, (chunk // every) * every)
        done = 0
        while done < steps:
            n = min(chunk, steps - done)
            pre = "yes" if self._needs_setup else "no"
            start = time.perf_counter()
            self.command(f"run {n} pre {pre} post no")
            self.timings["run_s"] += time.perf_counter() - start
            self._needs_setup = False
            done += n
            if self._sinks:
                self._count_sinks()
            if check is not None:
                check(self)

    # --------------------------------------------------------------- state
    @property
    def step(self) -> int:
        """Current LAMMPS time step."""
        return int(self._lmp.get_thermo("step"))

    @property
    def neighbor_builds(self) -> int:
        """Neighbour-list builds during the last ``run`` command (LAMMPS's ``nbuild``)."""
        return int(self._lmp.get_thermo("nbuild"))

    @property
    def natoms(self) -> int:
        """Number of spheres in the whole system (all ranks)."""
        return int(self._lmp.get_natoms())

    def _atom(self, name: str) -> np.ndarray:
        nlocal = self._lmp.extract_setting("nlocal")
        array = self._lmp.numpy.extract_atom(name)
        if array is None:
            return np.empty((0, 3))
        return array[:nlocal]

    def positions(self) -> np.ndarray:
        """(n_local, 3) view of the sphere positions on this rank, m."""
        return self._atom("x")

    def velocities(self) -> np.ndarray:
        """(n_local, 3) view of the velocities, m/s."""
        return self._atom("v")

    def angular_velocities(self) -> np.ndarray:
        """(n_local, 3) view of the spins, rad/s."""
        return self._atom("omega")

    def quaternions(self) -> np.ndarray:
        """(n_local, 4) view of the orientations (w, x, y, z)."""
        return self._atom("quat")

    def radii(self) -> np.ndarray:
        """(n_local,) view of the sphere radii, m."""
        return self._atom("radius")

    def masses(self) -> np.ndarray:
        """(n_local,) view of the sphere masses, kg."""
        return self._atom("rmass")

    def ids(self) -> np.ndarray:
        """(n_local,) view of the atom IDs."""
        return self._atom("id")

    def fiber_ids(self) -> np.ndarray:
        """(n_local,) view of the molecule (fiber) IDs."""
        return self._atom("molecule")

    def gather(self, name: str, columns: int = 3, integer: bool = False) -> np.ndarray:
        """A per-atom property of the whole system on every rank, ordered by atom ID.

        Collective under MPI: every rank must call it. ``name`` is a LAMMPS
        per-atom property (``"x"``, ``"v"``, ``"omega"``, ``"quat"``; integer
        ones such as ``"molecule"`` with ``integer=True``).
        """
        n = self.natoms
        if n == 0:
            return np.zeros((0, columns), dtype=np.int64 if integer else float)
        # gather_atoms needs consecutive IDs, which deleting fibers ends; concat + sort by ID does not
        data = np.ctypeslib.as_array(self._lmp.gather_atoms_concat(name, 0 if integer else 1, columns))
        ids = np.ctypeslib.as_array(self._lmp.gather_atoms_concat("id", 0, 1))
        return data.reshape(-1, columns)[np.argsort(ids, kind="stable")].copy()

    def barrier(self) -> None:
        """Wait until every rank gets here (count(all) is an MPI_Allreduce in LAMMPS on every call)."""
        self._lmp.command("variable fd_barrier equal count(all)")
        self._lmp.extract_variable("fd_barrier", None, 0)

    def diagnostics(self) -> dict[str, float]:
        """Global kinetic energy (J), rotational energy (J), fastest speed (m/s), atom count."""
        lmp = self._lmp
        return {
            "step": int(lmp.get_thermo("step")),
            "atoms": int(lmp.get_natoms()),
            "kinetic_energy": float(lmp.get_thermo("ke")),
            "rotational_energy": float(lmp.extract_compute("erot", 0, 0)),
            "max_speed": float(lmp.extract_compute("vmax", 0, 0)),
            "bonds": int(lmp.get_thermo("bonds")),
        }

    def add_fibers(self, centres, directions, velocities=None, template: str = "fiber") -> int:
        """Create straight fibers with midpoints ``centres`` (m) along ``directions``; return how many.

        ``velocities`` (m/s, one per fiber) sets each new fiber moving (default at rest); ``template`` names
        the species (:attr:`FiberSystem.templates`: "fiber", or a blend's "particles_1", ...).
        """
        system = self._require_system()
        spheres = system.templates[template][1].spheres
        centres = np.atleast_2d(np.asarray(centres, dtype=float))
        directions = np.atleast_2d(np.asarray(directions, dtype=float))
        first_new = system.atoms_created + 1
        for centre, direction in zip(centres, directions):
            angle, axis = fiber_geometry.rotation_to(direction)
            system.fibers_added += 1
            system.bonds_expected += spheres - 1
            system.atoms_created += spheres
            self.command(
                f"create_atoms 0 single {centre[0]:.17g} {centre[1]:.17g} {centre[2]:.17g} "
                f"mol {template} {system.scene.seed + system.fibers_added} "
                f"rotate {angle:.17g} {axis[0]:.17g} {axis[1]:.17g} {axis[2]:.17g} units box")
        if len(system.templates) > 1 and len(centres):  # a blend's sinks act on each species' group, and a
            atom_type = system.templates[template][0]  # LAMMPS group holds the atoms it was given: give it these
            self.command(f"group {template} type {atom_type}")
        if velocities is not None and len(centres):
            # new atoms take consecutive IDs, fiber after fiber; set those held on this rank
            v = np.atleast_2d(np.asarray(velocities, dtype=float))
            ids = self.ids()
            new = np.nonzero(ids >= first_new)[0]
            self.velocities()[new] = v[(ids[new] - first_new) // spheres]
        return len(centres)

    def add_sink(self, name: str, x_min: float, x_max: float, every: int) -> None:
        """Remove whole fibers with a sphere in x_min < x < x_max every ``every`` steps (LAMMPS
        ``fix evaporate ... molecule yes``), so fibers leave before they reach the box edge."""
        system = self._require_system()
        lo = "INF" if math.isinf(x_min) else f"{x_min:.17g}"
        hi = "INF" if math.isinf(x_max) else f"{x_max:.17g}"
        self.command(f"region {name} block {lo} {hi} INF INF INF INF units box")
        if len(system.templates) == 1:  # one species: one sink on every atom
            self._add_evaporate(name, "all", every, name, "fiber")
            return
        for template, (atom_type, _) in system.templates.items():  # a blend: one per species, counted apart
            self.command(f"group {template} type {atom_type}")
            self._add_evaporate(f"{name}_{template}", template, every, name, template)

    def _add_evaporate(self, fix: str, group: str, every: int, region: str, template: str) -> None:
        seed = self.system.scene.seed + len(self._sinks) + 1
        self.command(f"fix {fix} {group} evaporate {every} 1000000 {region} {seed} molecule yes")
        self._sinks[fix] = (region, template, 0)

    def removed_fibers(self, name: str) -> int:
        """Fibers (bodies of every species) removed by sink ``name`` so far."""
        return sum(self.removed_by_species(name).values())

    def removed_by_species(self, name: str) -> dict[str, int]:
        """Bodies of each species removed by sink ``name`` so far, by template name."""
        return {template: count for region, template, count in self._sinks.values() if region == name}

    def _count_sinks(self) -> None:
        """Update the sinks' counts and the bonds expected (after a run)."""
        system = self.system
        for fix, (region, template, before) in self._sinks.items():
            spheres = system.templates[template][1].spheres
            atoms = int(round(self._lmp.extract_fix(fix, 0, 0)))  # cumulative atoms deleted
            fibers = atoms // spheres
            new = fibers - before
            if new:
                system.bonds_expected -= new * (spheres - 1)
                self._sinks[fix] = (region, template, fibers)

    def balance(self, threshold: float = 1.05) -> None:
        """Even out the atoms per rank by shifting the cuts along the pipe (x); no-op on one rank.

        LAMMPS's ``balance`` with ``shift x``: cuts move until the most loaded
        rank holds at most ``threshold`` times the mean.
        """
        if self.nranks > 1:
            self.command(f"balance {threshold} shift x 20 1.01")

    def _broken_bonds(self) -> int:
        """Bonds missing against those created (0 when unknown)."""
        if self.system is None:
            return 0
        try:
            return self.system.broken_bonds(int(self._lmp.get_thermo("bonds")))
        except Exception:  # the instance may be unusable after an error
            return 0

    def _require_system(self) -> FiberSystem:
        if self.system is None:
            raise EngineError("build_fiber_system() must come first")
        return self.system

    # -------------------------------------------------------------- errors
    def _translate(self, err: Exception, text: str) -> Exception:
        lines = str(err).strip().splitlines() or ["(no message)"]
        message = lines[0]  # LAMMPS adds the echoed input line and a caret below
        try:
            step = int(self._lmp.get_thermo("step"))
        except Exception:
            step = -1
        dt_hint = _timestep_hint(self.system)
        broken = self._broken_bonds()
        if broken:
            return broken_bonds_error(step, broken, dt_hint, self.log_path, detail=f"LAMMPS then said: {message}")
        for pattern, cause, remedy in _UNSTABLE_PATTERNS:
            if re.search(pattern, message, re.IGNORECASE):
                return SimulationUnstable(step, f"{cause} (LAMMPS: {message})", remedy + dt_hint,
                                          str(self.log_path))
        return EngineError(f"LAMMPS failed on `{text.strip()}`: {message} (log: {self.log_path})")


_UNSTABLE_PATTERNS = [
    (r"lost atoms|out of range atoms|atom.*outside",
     "spheres were lost (they crossed a wall or left the box within a step)", REDUCE_STEP),
    (r"bond atoms .* missing|atom missing in bpm bond",
     "a bond partner was lost (a sphere moved too far within a step)", REDUCE_STEP),
    (r"\bnan\b|not a number|inf\b", "non-finite numbers appeared", REDUCE_STEP),
]


def _timestep_hint(system: FiberSystem | None) -> str:
    return "" if system is None else "; " + system.describe_timestep()


def _lammps_value(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _zero_callback(caller, ntimestep, nlocal, tag, x, fext):
    fext[:nlocal] = 0.0


def bond_variables(bonds: BondStiffness, strain_limit: float, mass: float | None = None,
                   damping: float = 0.0) -> dict[str, float]:
    """Variables of ``fiber_bonds.lmp`` (no bond damping).

    A bond of bpm/rotational breaks when eps_r/e_r + gamma_s/e_s + theta_b/e_b
    + psi_t/e_t reaches 1 (stretch, shear strain, bend and twist angles in
    rad). Breaking here is the stability guard's signal, not fracture: the
    stretch limit e_r is ``Numerics.bond_strain_limit`` (a chain stretched by
    50 % has blown up), while bending, twist and shear are given room a
    flexible fiber needs to fold (e_b = e_t = 10 rad, e_s = 2): with the
    tighter limits of the stretch, fibers folding into the Table 4 throat
    broke at once.
    """
    k, eps = bonds, strain_limit
    return {"kr": k.axial, "ks": k.shear, "kt": k.twist, "kb": k.bending,
            "fr_c": k.axial * eps * k.rest_length, "fs_c": k.shear * FOLD_SHEAR * k.rest_length,
            "tt_c": k.twist * FOLD_ANGLE, "tb_c": k.bending * FOLD_ANGLE,
            **_damping(bonds, mass, damping)}


def _damping(k: BondStiffness, mass: float | None, ratio: float) -> dict[str, float]:
    """Bond damping coefficients at ``ratio`` of critical for each mode of two spheres of ``mass``."""
    if not ratio or mass is None:
        return {"gn": 0.0, "gs": 0.0, "gr": 0.0, "gt": 0.0}
    inertia = 0.4 * mass * (k.rest_length / 2) ** 2  # a sphere's moment of inertia (spacing ~ diameter)
    reduced, reduced_inertia = mass / 2, inertia / 2
    return {"gn": 2 * ratio * math.sqrt(k.axial * reduced), "gs": 2 * ratio * math.sqrt(k.shear * reduced),
            "gr": 2 * ratio * math.sqrt(k.bending * reduced_inertia),
            "gt": 2 * ratio * math.sqrt(k.twist * reduced_inertia)}


FOLD_ANGLE = 10.0  # rad: bend and twist contribute theta / 10 to the breaking sum
FOLD_SHEAR = 2.0  # shear strain contributing gamma / 2


def build_fiber_system(engine: Engine, scene: Scene, *, walls: bool = True, hook: bool = True,
                       hook_every: int = 1,
                       max_speed: float | None = None, viscosity: float | None | str = "scene",
                       timestep: float | None = None, timestep_multiplier: float = 1.0,
                       box_margin: float | None = None, radial_margin: float | None = None,
                       domain_start: float = 0.0) -> FiberSystem:
    """Set up the fiber model of ``scene`` in ``engine`` (no fibers yet).

    Parameters
    ----------
    walls : bool
        Build the pipe, taper and throat walls.
    hook : bool
        Build the external-force hook (``fix external``); False gives bare LAMMPS.
    hook_every : int
        Steps between calls of the force provider.
    max_speed : float, optional
        Fastest speed expected (m/s), for the travel limit of the time step;
        default: :func:`fiberdesign.timestep.peak_flow_speed`.
    viscosity : float, None or "scene"
        Viscosity for the hydrodynamic limit (Pa s); None in vacuum.
    timestep : float, optional
        Force this step (s) instead of the automatic one.
    timestep_multiplier : float
        Multiplies the automatic step (stability studies).
    box_margin : float, optional
        Space around the pipe inside the LAMMPS box, m (default: :func:`fiberdesign.fibers.box_margin`).
    radial_margin : float, optional
        The same across the pipe (default: ``box_margin``); with walls,
        nothing leaves the pipe sideways, and a slim box has fewer bins.
    domain_start : float
        x where the simulated pipe begins, m (the pipe upstream of it is not simulated).
    """
    fiber, numerics = scene.fiber, scene.numerics
    limits = limits_for_scene(scene, viscosity=viscosity, max_speed=max_speed)
    dt = timestep if timestep is not None else automatic_timestep(limits, numerics.timestep_safety)
    dt *= timestep_multiplier

    margin = box_margin if box_margin is not None else fiber_geometry.box_margin(fiber)
    _include_box(engine, scene, domain_start, margin, margin if radial_margin is None else radial_margin)
    bonds = _include_bonds(engine, scene)
    _include_contacts(engine, scene)
    if walls:
        _include_walls(engine, scene, domain_start)
    templates = _include_molecules(engine, scene)
    molecule_file = engine.folder / "fiber.mol"
    engine.include("integrate.lmp", dt=dt, thermo_every=10000)
    if hook:
        engine.include("hook.lmp", hook_every=hook_every)
    system = FiberSystem(scene=scene, timestep=dt, limits=limits, bonds=bonds,
                         hook_every=hook_every if hook else 0, walls=walls, molecule_file=molecule_file,
                         templates=templates)
    engine.system = system
    if hook:
        engine._lmp.set_fix_external_callback("hook", _zero_callback, None)
    return system


NEIGHBOR_SKIN = 0.3  # the neighbour lists' skin, sphere diameters (a list is rebuilt once a sphere moved half of it)


def _include_molecules(engine: Engine, scene: Scene) -> dict:
    """Each species' molecule file (fiber.mol, a blend's particles_1.mol, ...), read on rank 0 and broadcast;
    returns :func:`fiberdesign.fibers.species_templates`."""
    templates = fiber_geometry.species_templates(scene)
    for template, (atom_type, body) in templates.items():
        path = engine.folder / f"{template}.mol"
        if engine.rank == 0:
            path.write_text(fiber_geometry.molecule_text(body, atom_type))
        engine.command(f"molecule {template} {engine.lammps_path(path.name)}")
    return templates


def _include_box(engine: Engine, scene: Scene, domain_start: float, margin: float, side: float) -> None:
    """The LAMMPS box around the simulated pipe (``margin`` beyond its ends, ``side`` beyond its wall), the
    atom style, neighbour lists and communication cut-off (system.lmp)."""
    fiber, geometry = scene.fiber, scene.geometry
    R = geometry.pipe_diameter / 2
    bodies = [body for _, body in fiber_geometry.species_templates(scene).values()]
    largest = max(body.diameter for body in bodies)  # the fiber's diameter but in a blend
    reach = max(max(body.diameter, body.bond_length) for body in bodies)
    engine.include("system.lmp", xlo=domain_start - margin, xhi=geometry.length + margin, ylo=-R - side, yhi=R + side,
                   zlo=-R - side, zhi=R + side, skin=NEIGHBOR_SKIN * largest, atom_types=len(bodies),
                   bonds_per_atom=2, specials_per_atom=8,
                   intra_neighbors=("one 2000" if fiber.spheres > 1 and 2 * fiber.bond_length >= fiber.diameter * 1.02
                                    else "exclude molecule/intra all"),
                   comm_cutoff=2 * (reach + NEIGHBOR_SKIN * largest))


def _include_bonds(engine: Engine, scene: Scene) -> BondStiffness | None:
    """The fiber's BPM bonds (fiber_bonds.lmp), or none for a one-sphere particle; returns their stiffness."""
    fiber, numerics = scene.fiber, scene.numerics
    if fiber.spheres == 1:
        engine.command("bond_style zero")
        engine.command("bond_coeff *")
        return None
    bonds = BondStiffness.for_fiber(fiber, shear_softening=numerics.bond_shear_softening)
    engine.include("fiber_bonds.lmp", **bond_variables(bonds, numerics.bond_strain_limit, fiber.sphere_mass,
                                                       numerics.bond_damping))
    return bonds


def _include_contacts(engine: Engine, scene: Scene) -> None:
    """Granular contacts: Hertz-Mindlin, or JKR with the fiber's cohesion (only a cohesive scene pays for
    the adhesion terms)."""
    fiber = scene.fiber
    contact_modulus = fiber.contact_modulus * scene.numerics.contact_softening
    if fiber.cohesion > 0:  # JKR: adhesion; the damping gives the scene's restitution at COLLISION_SPEED
        damping = viscoelastic_damping(fiber.restitution, contact_modulus, fiber.poisson_ratio, fiber.diameter,
                                       fiber.sphere_mass, COLLISION_SPEED)
        engine.include("contacts_cohesive.lmp", contact_modulus=contact_modulus, damping=damping,
                       poisson=fiber.poisson_ratio, surface_energy=fiber.cohesion / 2,  # LAMMPS: gamma = w / 2
                       friction=fiber.friction)
    else:
        engine.include("contacts.lmp", contact_modulus=contact_modulus, restitution=fiber.restitution,
                       poisson=fiber.poisson_ratio, friction=fiber.friction)


def _include_walls(engine: Engine, scene: Scene, domain_start: float) -> None:
    """The pipe, taper and throat walls from ``domain_start`` to the outlet (pipe_walls.lmp)."""
    fiber, geometry = scene.fiber, scene.geometry
    engine.include("pipe_walls.lmp", pipe_r=geometry.pipe_diameter / 2, throat_r=geometry.restriction_diameter / 2,
                   pipe_x0=domain_start, taper_x0=geometry.taper_start, throat_x0=geometry.throat_start,
                   outlet_x=geometry.length, wall_modulus=fiber.contact_modulus * scene.numerics.contact_softening,
                   wall_restitution=fiber.wall_restitution, poisson=fiber.poisson_ratio,
                   wall_friction=fiber.wall_friction)

